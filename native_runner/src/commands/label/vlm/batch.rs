//! `volt label --method volt` through offline batches: `--write-batch FILE.jsonl` writes one
//! request per episode (or chunk) for `vllm run-batch` and a manifest beside it;
//! `--read-batch RESULTS.jsonl` turns its results into label files.

use std::collections::BTreeMap;

use serde_json::Value;
use volt_core::episode::Episode;
use volt_core::vlm::chunks::ChunkSpan;
use volt_core::vlm::request::batch_line;

use super::{assemble, chunk_index, labels_from_response, manifest_path, span_of, Pending, RequestPlan};
use crate::commands::label::LabelArgs;
use crate::commands::prelude::*;
use volt_datasets::output_dir::OutputDir;
use volt_datasets::Dataset;

/// `--write-batch`: one request line per episode (or chunk), and the manifest.
pub(crate) fn write_batch(
    args: &LabelArgs,
    batch: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let plan = RequestPlan::new(args)?;
    let mut lines = String::new();
    let mut manifest = BTreeMap::new();
    let mut failures = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        match plan.prepare(args, &dataset, number, episode, err) {
            Ok(requests) => {
                for r in requests {
                    lines.push_str(&batch_line(&r.custom_id, &r.body));
                    lines.push('\n');
                    manifest.insert(r.custom_id, r.entry);
                }
            }
            Err(e) => {
                failures += 1;
                let _ = writeln!(err, "error: {}: episode {}: {e}", args.path.display(), episode.id);
            }
        }
    }
    if manifest.is_empty() {
        return Err(CliError::file(&args.path, "no episode could be prepared; nothing written"));
    }
    write_atomic(batch, lines.as_bytes())?;
    write_json_atomic(&manifest_path(batch), &json!({"dataset": args.path, "episodes": manifest}))?;
    let _ = writeln!(
        out,
        "{}: {} requests for vllm run-batch ({} episodes failed); then: volt label {} --method volt --read-batch RESULTS.jsonl --out DIR",
        batch.display(),
        manifest.len(),
        failures,
        args.path.display()
    );
    Ok(if failures > 0 { 1 } else { 0 })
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

/// `--read-batch`: the results of `vllm run-batch` as label files.
pub(crate) fn read_batch(
    args: &LabelArgs,
    results: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    crate::commands::label::out_dir(args)?;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let beside = manifest_path(results);
    let manifest =
        match (&args.volt.manifest, beside.is_file()) {
            (Some(path), _) => volt_files::output::read_json(path)?,
            (None, true) => volt_files::output::read_json(&beside)?,
            (None, false) => return Err(CliError::file(
                results,
                "has no manifest beside it; give the one --write-batch wrote with --manifest FILE.jsonl.manifest.json",
            )),
        };
    let text = std::fs::read_to_string(results).map_err(|e| CliError::file(results, format!("cannot read: {e}")))?;
    let episodes: BTreeMap<&str, &Episode> = dataset.episodes().into_iter().map(|e| (e.id.as_str(), e)).collect();
    let now = now();
    let mut pending: BTreeMap<String, Pending> = BTreeMap::new();
    let mut report = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let result = (|| -> Result<Answer, String> {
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
            let (labels, warnings) = labels_from_response(episode, body, entry, args.volt.gap_tolerance, &now)
                .map_err(|e| format!("{custom_id}: {e}"))?;
            let span = span_of(entry, episode);
            Ok(Answer { episode: id.to_string(), chunk: chunk_index(entry), span, labels, warnings })
        })();
        match result {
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
    let output = OutputDir::create(crate::commands::label::out_dir(args)?, args.force)?;
    for labels in &labelled {
        let name = labels_file_name(&labels.episode_id).map_err(|e| CliError::file(results, e))?;
        write_atomic(&output.path().join(name), labels.to_json().as_bytes())?;
    }
    write_json_atomic(
        &output.path().join(volt_datasets::labels_input::LABEL_REPORT),
        &json!({"method": "volt", "batch": results, "episodes": report}),
    )?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled, {failed} failed", target.display(), labelled.len());
    Ok(if failed > 0 { 1 } else { 0 })
}
