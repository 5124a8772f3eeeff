//! Labelling through offline batches: [`write_batch`] writes one request per episode (or
//! chunk) for `vllm run-batch` and a manifest beside it; [`read_batch`] turns its results
//! into label files.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde_json::{json, Value};
use volt_core::episode::Episode;
use volt_core::labels::schema::{labels_file_name, Labels};
use volt_core::vlm::chunks::ChunkSpan;
use volt_core::vlm::request::batch_line;
use volt_datasets::labels_input::LABEL_REPORT;
use volt_datasets::output_dir::OutputDir;
use volt_datasets::Dataset;
use volt_files::output::{read_json, write_atomic, write_json_atomic};

use super::answers::{assemble, chunk_index, labels_from_response, span_of, Pending};
use super::{manifest_path, RequestPlan, VlmSettings};
use crate::{LabelError, LabelSpec};

/// One request line per episode (or chunk) of `dataset` (read from `dataset_path`) into
/// `batch`, and the manifest beside it; the episodes that cannot be prepared are named on
/// `err`. Returns how many failed.
pub fn write_batch(
    dataset: &Dataset,
    dataset_path: &Path,
    settings: &VlmSettings,
    batch: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<usize, LabelError> {
    let plan = RequestPlan::new(settings)?;
    let mut lines = String::new();
    let mut manifest = BTreeMap::new();
    let mut failures = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        match plan.prepare(dataset, number, episode, err) {
            Ok(requests) => {
                for r in requests {
                    lines.push_str(&batch_line(&r.custom_id, &r.body));
                    lines.push('\n');
                    manifest.insert(r.custom_id, r.entry);
                }
            }
            Err(e) => {
                failures += 1;
                let _ = writeln!(err, "error: {}: episode {}: {e}", dataset_path.display(), episode.id);
            }
        }
    }
    if manifest.is_empty() {
        return Err(LabelError::file(dataset_path, "no episode could be prepared; nothing written"));
    }
    write_atomic(batch, lines.as_bytes())?;
    write_json_atomic(&manifest_path(batch), &json!({"dataset": dataset_path, "episodes": manifest}))?;
    let _ = writeln!(
        out,
        "{}: {} requests for vllm run-batch ({} episodes failed); then: volt label {} --method volt --read-batch RESULTS.jsonl --out DIR",
        batch.display(),
        manifest.len(),
        failures,
        dataset_path.display()
    );
    Ok(failures)
}

/// One usable line of the results: the labels of one episode or chunk.
struct Answer {
    episode: String,
    /// (index, count) of the chunk.
    chunk: (usize, usize),
    span: ChunkSpan,
    labels: Labels,
    warnings: Vec<String>,
}

/// The results of `vllm run-batch` as label files in `spec.out_dir`, with the manifest
/// `write_batch` wrote (`manifest`, else the one beside `results`); repairs and unusable
/// lines are named on `err`. Returns how many lines and episodes failed.
pub fn read_batch(
    dataset: &Dataset,
    spec: &LabelSpec,
    settings: &VlmSettings,
    results: &Path,
    manifest: Option<&Path>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<usize, LabelError> {
    let manifest = read_manifest(results, manifest)?;
    let text = std::fs::read_to_string(results).map_err(|e| LabelError::file(results, format!("cannot read: {e}")))?;
    let episodes: BTreeMap<&str, &Episode> = dataset.episodes().into_iter().map(|e| (e.id.as_str(), e)).collect();
    let now = volt_files::now_rfc3339();
    let mut pending: BTreeMap<String, Pending> = BTreeMap::new();
    let mut report = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        match answer(line, &manifest, &episodes, settings.gap_tolerance_s, &now) {
            Ok(answer) => {
                for w in &answer.warnings {
                    let _ = writeln!(err, "warning: {}: {w}", answer.episode);
                }
                let (k, count) = answer.chunk;
                let p = pending.entry(answer.episode).or_insert_with(|| Pending::new(count));
                if k < p.parts.len() {
                    p.parts[k] = Some((answer.span, answer.labels));
                }
                p.warnings.extend(answer.warnings);
            }
            Err(e) => {
                let _ = writeln!(err, "error: {}: line {}: {e}", results.display(), n + 1);
                report.push(json!({"line": n + 1, "failed": e}));
            }
        }
    }
    let mut labelled = Vec::new();
    for (id, p) in pending {
        let episode = episodes[id.as_str()];
        if !p.parts.iter().all(Option::is_some) {
            let missing: Vec<usize> = (0..p.parts.len()).filter(|k| p.parts[*k].is_none()).collect();
            report.push(json!({"episode": id, "failed": format!("chunks {missing:?} have no usable answer")}));
            continue;
        }
        let key = p.key();
        let parts: Vec<(ChunkSpan, Labels)> = p.parts.into_iter().flatten().collect();
        let mut labels = assemble(episode, parts, key);
        labels.provenance.parameters.insert("batch_results".into(), json!(results.display().to_string()));
        report.push(json!({"episode": id, "segments": labels.segments.len(), "repairs": p.warnings}));
        labelled.push(labels);
    }
    let failed = report.iter().filter(|r| r.get("failed").is_some()).count();
    let output = OutputDir::create(&spec.out_dir, spec.force)?;
    for labels in &labelled {
        let name = labels_file_name(&labels.episode_id).map_err(|e| LabelError::file(results, e))?;
        write_atomic(&output.path().join(name), labels.to_json().as_bytes())?;
    }
    write_json_atomic(
        &output.path().join(LABEL_REPORT),
        &json!({"method": "volt", "batch": results, "episodes": report}),
    )?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled, {failed} failed", target.display(), labelled.len());
    Ok(failed)
}

/// The manifest given, else the one beside the results file.
fn read_manifest(results: &Path, given: Option<&Path>) -> Result<Value, LabelError> {
    let beside = manifest_path(results);
    match given {
        Some(path) => Ok(read_json(path)?),
        None if beside.is_file() => Ok(read_json(&beside)?),
        None => Err(LabelError::file(
            results,
            "has no manifest beside it; give the one --write-batch wrote with --manifest FILE.jsonl.manifest.json",
        )),
    }
}

/// The labels one line of the results gives.
fn answer(
    line: &str,
    manifest: &Value,
    episodes: &BTreeMap<&str, &Episode>,
    gap_tolerance_s: f64,
    now: &str,
) -> Result<Answer, String> {
    let value: Value = serde_json::from_str(line).map_err(|e| format!("not JSON: {e}"))?;
    let custom_id = value["custom_id"].as_str().ok_or("no custom_id")?.to_string();
    let entry = &manifest["episodes"][&custom_id];
    let id = entry["episode"].as_str().ok_or_else(|| format!("custom_id {custom_id}: not in the manifest"))?;
    let episode = episodes.get(id).ok_or_else(|| format!("{custom_id}: no episode {id} in the dataset"))?;
    if !value["error"].is_null() {
        return Err(format!("{custom_id}: the batch reports an error: {}", value["error"]));
    }
    let status = value.pointer("/response/status_code").and_then(Value::as_u64).unwrap_or(200);
    let body = value.pointer("/response/body").ok_or_else(|| format!("{custom_id}: no response.body"))?;
    if status != 200 {
        return Err(format!("{custom_id}: HTTP {status}: {body}"));
    }
    let (labels, warnings) =
        labels_from_response(episode, body, entry, gap_tolerance_s, now).map_err(|e| format!("{custom_id}: {e}"))?;
    let span = span_of(entry, episode);
    Ok(Answer { episode: id.to_string(), chunk: chunk_index(entry), span, labels, warnings })
}
