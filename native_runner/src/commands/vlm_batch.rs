//! `volt label --method volt` through offline batches: `--write-batch FILE.jsonl` writes one
//! chat-completion request per episode for `vllm run-batch` (the paper labelled with batch
//! inference), and `--read-batch RESULTS.jsonl` turns its results into label files with the
//! same parsing, repair and provenance as any VLM reply. The live client (`--endpoint`) is
//! not written yet.
//!
//! Each episode's video is its camera (default: the first fixed one) sampled at `--fps`
//! (default 2), scaled down to `--max-side` pixels, sent as JPEG frames. A manifest beside the
//! batch file (`FILE.jsonl.manifest.json`) keeps what the read side needs: the rate of the
//! frames sent, the prompt hash, the model and the parameters.

use std::collections::BTreeMap;
use std::path::PathBuf;

use base64::Engine;
use serde_json::Value;
use volt_core::episode::{CameraRole, Episode};
use volt_core::normalize::NormalizeOptions;
use volt_core::prompts::{examples_for, PromptSet, RenderedPrompt};
use volt_core::schema::Provenance;
use volt_core::vlm::{completion_content, parse_reply, ReplyContext};
use volt_core::vlm_request::{batch_line, chat_request, request_key, RequestOptions, Sampling, Video};

use super::prelude::*;
use crate::dataset::frames::{jpeg_frames, picks_at};
use crate::dataset::output_dir::OutputDir;
use crate::dataset::Dataset;

fn manifest_path(batch: &Path) -> PathBuf {
    PathBuf::from(format!("{}.manifest.json", batch.display()))
}

fn sampling(args: &LabelArgs) -> Sampling {
    let d = Sampling::default();
    Sampling {
        seed: args.seed.unwrap_or(d.seed),
        top_p: args.top_p.unwrap_or(d.top_p),
        top_k: args.top_k.unwrap_or(d.top_k),
        temperature: args.temperature.unwrap_or(d.temperature),
        repetition_penalty: args.repetition_penalty.unwrap_or(d.repetition_penalty),
        presence_penalty: args.presence_penalty.unwrap_or(d.presence_penalty),
        max_tokens: args.max_tokens.unwrap_or(d.max_tokens),
    }
}

/// A JPEG no larger than `max_side` pixels on its longer side.
fn fit(jpeg: Vec<u8>, max_side: u32) -> Result<Vec<u8>, String> {
    let image =
        image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg).map_err(|e| format!("bad JPEG: {e}"))?;
    if image.width().max(image.height()) <= max_side {
        return Ok(jpeg);
    }
    let scaled = image.resize(max_side, max_side, image::imageops::FilterType::Triangle).to_rgb8();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
        .encode_image(&scaled)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

fn camera_of<'a>(episode: &'a Episode, wanted: Option<&str>) -> Result<&'a str, String> {
    let names = || episode.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
    match wanted {
        Some(name) => episode
            .cameras
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.name.as_str())
            .ok_or_else(|| format!("has no camera {name} (cameras: {})", names())),
        None => episode
            .cameras
            .iter()
            .find(|c| c.role == CameraRole::Fixed)
            .or(episode.cameras.first())
            .map(|c| c.name.as_str())
            .ok_or_else(|| "has no camera".to_string()),
    }
}

/// `--write-batch`: one request line per episode, and the manifest.
pub(crate) fn write_batch(
    args: &LabelArgs,
    batch: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let fps = args.fps;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(CliError::usage("--fps must be a positive frame rate, e.g. 2"));
    }
    let set = match (&args.prompts, args.prompt) {
        (Some(dir), _) => crate::prompt_dir::load_prompt_set(dir)?,
        (None, PromptChoice::Paper) => PromptSet::paper(),
        (None, PromptChoice::Simple) => PromptSet::simple(),
    };
    let examples = match args.examples {
        ExamplesChoice::Text => crate::prompt_dir::load_examples(args.prompts.as_deref())?,
        ExamplesChoice::None => Vec::new(),
    };
    let options = RequestOptions { model: args.model.clone(), sampling: sampling(args), structured: args.structured };
    let mut lines = String::new();
    let mut manifest = BTreeMap::new();
    let mut failures = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        let task = if episode.task.is_empty() { args.task.clone() } else { Some(episode.task.clone()) };
        let prepared = (|| -> Result<(String, Value), String> {
            let task = task.ok_or("has no task description; give one with --task")?;
            let camera = camera_of(episode, args.camera.as_deref())?;
            let picks = picks_at(episode.frame_count(), episode.fps, fps);
            let jpegs = jpeg_frames(&dataset, number, camera, &picks, 90).map_err(|e| e.message)?;
            let frames_base64 = jpegs
                .into_iter()
                .map(|j| fit(j, args.max_side).map(|j| base64::engine::general_purpose::STANDARD.encode(j)))
                .collect::<Result<Vec<_>, _>>()?;
            let (kept, left_out) = examples_for(&examples, &task);
            for name in &left_out {
                let _ = writeln!(err, "note: {}: example {name} is of the episode's own task; left out", episode.id);
            }
            let duration_s = episode.frame_count() as f64 / episode.fps;
            let prompt = RenderedPrompt::new(&set, &kept, &task, duration_s);
            let video = Video::JpegFrames { indices: (0..frames_base64.len() as u64).collect(), frames_base64, fps };
            let body = chat_request(&prompt, &vec![None; prompt.examples.len()], &video, &options);
            let entry = json!({
                "episode": episode.id, "camera": camera, "video_fps": fps, "frames_sent": picks.len(),
                "prompt": set.name, "prompt_hash": prompt.hash(), "task": task, "model": args.model,
                "sampling": options.sampling, "structured": args.structured, "request_key": request_key(&body),
            });
            Ok((batch_line(&episode.id, &body), entry))
        })();
        match prepared {
            Ok((line, entry)) => {
                lines.push_str(&line);
                lines.push('\n');
                manifest.insert(episode.id.clone(), entry);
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
        "{}: {} requests for vllm run-batch ({} failed); then: volt label {} --method volt --read-batch RESULTS.jsonl --out DIR",
        batch.display(),
        manifest.len(),
        failures,
        args.path.display()
    );
    Ok(if failures > 0 { 1 } else { 0 })
}

/// `--read-batch`: the results of `vllm run-batch` as label files.
pub(crate) fn read_batch(
    args: &LabelArgs,
    results: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    super::label::out_dir(args)?;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let manifest: Value = match std::fs::read_to_string(manifest_path(results)) {
        Ok(text) => serde_json::from_str(&text)
            .map_err(|e| CliError::file(&manifest_path(results), format!("not JSON: {e}")))?,
        Err(_) => match &args.manifest {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|e| CliError::file(path, format!("cannot read: {e}")))?;
                serde_json::from_str(&text).map_err(|e| CliError::file(path, format!("not JSON: {e}")))?
            }
            None => return Err(CliError::file(
                results,
                "has no manifest beside it; give the one --write-batch wrote with --manifest FILE.jsonl.manifest.json",
            )),
        },
    };
    let text = std::fs::read_to_string(results).map_err(|e| CliError::file(results, format!("cannot read: {e}")))?;
    let episodes: BTreeMap<&str, &Episode> = dataset.episodes().into_iter().map(|e| (e.id.as_str(), e)).collect();
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let normalize =
        NormalizeOptions { gap_tolerance_s: args.gap_tolerance, min_maintain_frames: 0, slowdown_margin_frames: 0 };
    let mut labelled = Vec::new();
    let mut report = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let result = (|| -> Result<(Labels, Vec<String>), String> {
            let value: Value = serde_json::from_str(line).map_err(|e| format!("not JSON: {e}"))?;
            let id = value["custom_id"].as_str().ok_or("no custom_id")?.to_string();
            let episode =
                episodes.get(id.as_str()).ok_or_else(|| format!("custom_id {id}: no such episode in the dataset"))?;
            if !value["error"].is_null() {
                return Err(format!("{id}: the batch reports an error: {}", value["error"]));
            }
            let status = value.pointer("/response/status_code").and_then(Value::as_u64).unwrap_or(200);
            let body = value.pointer("/response/body").ok_or_else(|| format!("{id}: no response.body"))?;
            if status != 200 {
                return Err(format!("{id}: HTTP {status}: {body}"));
            }
            let (reply, finish_reason) = completion_content(body).map_err(|e| format!("{id}: {e}"))?;
            let entry = &manifest["episodes"][&id];
            let context = ReplyContext {
                fps: episode.fps,
                frame_count: episode.frame_count() as u64,
                video_fps: entry["video_fps"].as_f64(),
                finish_reason,
            };
            let parsed = parse_reply(&reply, &context, &normalize).map_err(|e| format!("{id}: {e}"))?;
            let mut provenance = Provenance::new("volt", env!("CARGO_PKG_VERSION"), &now);
            provenance.model =
                body["model"].as_str().map(str::to_string).or(entry["model"].as_str().map(str::to_string));
            provenance.prompt_hash = entry["prompt_hash"].as_str().map(str::to_string);
            for key in ["camera", "video_fps", "prompt", "sampling", "structured", "request_key"] {
                if !entry[key].is_null() {
                    provenance.parameters.insert(key.to_string(), entry[key].clone());
                }
            }
            provenance.parameters.insert("batch_results".into(), json!(results.display().to_string()));
            let labels = Labels {
                episode_id: id,
                fps: episode.fps,
                frame_count: episode.frame_count() as u64,
                segments: parsed.labels,
                provenance,
            };
            Ok((labels, parsed.warnings.into_iter().map(|w| w.message).collect()))
        })();
        match result {
            Ok((labels, warnings)) => {
                for w in &warnings {
                    let _ = writeln!(err, "warning: {}: {}", labels.episode_id, w);
                }
                report.push(
                    json!({"episode": labels.episode_id, "segments": labels.segments.len(), "repairs": warnings}),
                );
                labelled.push(labels);
            }
            Err(e) => {
                let _ = writeln!(err, "error: {}: line {}: {e}", results.display(), n + 1);
                report.push(json!({"line": n + 1, "failed": e}));
            }
        }
    }
    let failed = report.iter().filter(|r| r.get("failed").is_some()).count();
    let output = OutputDir::create(super::label::out_dir(args)?, args.force)?;
    for labels in &labelled {
        let name = labels_file_name(&labels.episode_id).map_err(|e| CliError::file(results, e))?;
        write_atomic(&output.path().join(name), labels.to_json().as_bytes())?;
    }
    write_json_atomic(
        &output.path().join("volt-label.json"),
        &json!({"method": "volt", "batch": results, "episodes": report}),
    )?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled, {failed} failed", target.display(), labelled.len());
    Ok(if failed > 0 { 1 } else { 0 })
}
