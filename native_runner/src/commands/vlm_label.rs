//! `volt label --method volt`: the VLM labeller.
//!
//! - `--endpoint URL` (repeatable): live requests to vLLM servers, `--concurrency` at a time,
//!   each reply parsed and repaired; a reply that cannot be used is asked again once with the
//!   parser's message, then recorded as a failure. Every reply and label file is written as
//!   it arrives (atomically), so a rerun skips what is done and Ctrl-C loses nothing.
//! - `--write-batch FILE.jsonl` writes one request per episode for `vllm run-batch` (the paper
//!   labelled with batch inference), and `--read-batch RESULTS.jsonl` turns its results into
//!   label files with the same parsing, repair and provenance.
//!
//! Each episode's video is its camera (default: the first fixed one) sampled at `--fps`
//! (default 2), scaled down to `--max-side` pixels, sent as JPEG frames. A manifest beside the
//! batch file (`FILE.jsonl.manifest.json`) keeps what the read side needs: the rate of the
//! frames sent, the prompt hash, the model and the parameters.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::Value;
use volt_core::episode::{CameraRole, Episode};
use volt_core::normalize::NormalizeOptions;
use volt_core::prompts::{examples_for, PromptSet, RenderedPrompt};
use volt_core::schema::Provenance;
use volt_core::vlm::{completion_content, parse_reply, ReplyContext};
use volt_core::vlm_chunks::{chunk_spans, merge_chunks, ChunkSpan};
use volt_core::vlm_request::{batch_line, chat_request, request_key, RequestOptions, Sampling, Video};

use indicatif::{ProgressBar, ProgressStyle};

use super::prelude::*;
use crate::dataset::frames::{jpeg_frames, picks_at};
use crate::dataset::output_dir::OutputDir;
use crate::dataset::Dataset;
use crate::vlm_client::{ClientOptions, VlmClient};

fn manifest_path(batch: &Path) -> PathBuf {
    PathBuf::from(format!("{}.manifest.json", batch.display()))
}

fn sampling(args: &LabelArgs) -> Sampling {
    let d = Sampling::default();
    Sampling {
        seed: args.volt.seed.unwrap_or(d.seed),
        top_p: args.volt.top_p.unwrap_or(d.top_p),
        top_k: args.volt.top_k.unwrap_or(d.top_k),
        temperature: args.volt.temperature.unwrap_or(d.temperature),
        repetition_penalty: args.volt.repetition_penalty.unwrap_or(d.repetition_penalty),
        presence_penalty: args.volt.presence_penalty.unwrap_or(d.presence_penalty),
        max_tokens: args.volt.max_tokens.unwrap_or(d.max_tokens),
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

/// The frames as an H.264 mp4 at `fps` (sides rounded down to even, as yuv420p needs).
fn mp4_of(jpegs: &[Vec<u8>], fps: f64) -> Result<Vec<u8>, String> {
    let file = tempfile::Builder::new().suffix(".mp4").tempfile().map_err(|e| e.to_string())?;
    let mut writer: Option<(crate::dataset::video::FrameWriter, u32, u32)> = None;
    for jpeg in jpegs {
        let image =
            image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).map_err(|e| e.to_string())?.to_rgb8();
        let (w, h) = (image.width() & !1, image.height() & !1);
        let image = image::imageops::crop_imm(&image, 0, 0, w, h).to_image();
        let (writer, width, height) = match &mut writer {
            Some(open) => open,
            None => {
                let open = crate::dataset::video::FrameWriter::create(file.path(), w, h, fps, "h264", "yuv420p")
                    .map_err(|e| e.message)?;
                writer.insert((open, w, h))
            }
        };
        if (w, h) != (*width, *height) {
            return Err("the camera's frames change size".into());
        }
        writer.write_frame(image.as_raw()).map_err(|e| e.message)?;
    }
    let (writer, _, _) = writer.ok_or("no frames to encode")?;
    writer.finish().map_err(|e| e.message)?;
    std::fs::read(file.path()).map_err(|e| e.to_string())
}

/// The cameras the VLM sees: `--camera a,b` (tiled side by side), else the first fixed one.
fn cameras_of(episode: &Episode, wanted: Option<&str>) -> Result<Vec<String>, String> {
    let names = || episode.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
    match wanted {
        Some(list) => list
            .split(',')
            .map(str::trim)
            .filter(|n| !n.is_empty())
            .map(|name| match episode.cameras.iter().find(|c| c.name == name) {
                Some(c) => Ok(c.name.clone()),
                None => Err(format!("has no camera {name} (cameras: {})", names())),
            })
            .collect(),
        None => episode
            .cameras
            .iter()
            .find(|c| c.role == CameraRole::Fixed)
            .or(episode.cameras.first())
            .map(|c| vec![c.name.clone()])
            .ok_or_else(|| "has no camera".to_string()),
    }
}

/// Frames of several cameras side by side, each scaled to the first one's height.
fn tile(frames: &[Vec<u8>]) -> Result<Vec<u8>, String> {
    let images = frames
        .iter()
        .map(|j| image::load_from_memory_with_format(j, image::ImageFormat::Jpeg).map(|i| i.to_rgb8()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("bad JPEG: {e}"))?;
    let height = images[0].height();
    let scaled: Vec<image::RgbImage> = images
        .into_iter()
        .map(|i| {
            if i.height() == height {
                i
            } else {
                let width = (i.width() as f64 * height as f64 / i.height() as f64).round().max(1.0) as u32;
                image::imageops::resize(&i, width, height, image::imageops::FilterType::Triangle)
            }
        })
        .collect();
    let mut canvas = image::RgbImage::new(scaled.iter().map(|i| i.width()).sum(), height);
    let mut x = 0;
    for i in &scaled {
        image::imageops::replace(&mut canvas, i, x as i64, 0);
        x += i.width();
    }
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
        .encode_image(&canvas)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// What every request of a run shares.
struct RequestPlan {
    set: PromptSet,
    examples: Vec<(String, volt_core::prompts::Example)>,
    options: RequestOptions,
    /// `--tasks FILE`: task text per episode id.
    tasks: BTreeMap<String, String>,
    /// `--examples video`: the video of each example that has one, by example name.
    example_videos: BTreeMap<String, Video>,
}

impl RequestPlan {
    fn new(args: &LabelArgs) -> Result<Self, CliError> {
        if !(args.volt.fps.is_finite() && args.volt.fps > 0.0) {
            return Err(CliError::usage("--fps must be a positive frame rate, e.g. 2"));
        }
        let set = match (&args.volt.prompts, args.volt.prompt) {
            (Some(dir), _) => crate::prompt_dir::load_prompt_set(dir)?,
            (None, PromptChoice::Paper) => PromptSet::paper(),
            (None, PromptChoice::Simple) => PromptSet::simple(),
        };
        let examples = match args.volt.examples {
            ExamplesChoice::Text | ExamplesChoice::Video => {
                crate::prompt_dir::load_examples(args.volt.prompts.as_deref())?
            }
            ExamplesChoice::None => Vec::new(),
        };
        // --examples video: each example's mp4, from the examples folder of --prompts.
        let mut example_videos = BTreeMap::new();
        if args.volt.examples == ExamplesChoice::Video {
            let folder = args.volt.prompts.as_ref().map(|d| d.join("examples"));
            for (name, example) in &examples {
                let (Some(file), Some(folder)) = (&example.video, &folder) else { continue };
                let path = folder.join(file);
                let bytes = std::fs::read(&path)
                    .map_err(|e| CliError::file(&path, format!("cannot read the video of example {name}: {e}")))?;
                let base64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                example_videos.insert(name.clone(), Video::Mp4 { base64, sample_fps: args.volt.fps });
            }
            if example_videos.is_empty() {
                return Err(CliError::usage(
                    "--examples video: no example has a video; give --prompts DIR whose examples/*.json name an mp4 in \"video\"",
                ));
            }
        }
        let options = RequestOptions {
            model: args.volt.model.clone(),
            sampling: sampling(args),
            structured: args.volt.structured,
        };
        let tasks = match &args.volt.tasks {
            None => BTreeMap::new(),
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|e| CliError::file(path, format!("cannot read: {e}")))?;
                serde_json::from_str(&text).map_err(|e| {
                    CliError::file(
                        path,
                        format!("must be a JSON object of episode id → task text, e.g. {{\"episode_000000\": \"pick up the cube\"}}: {e}"),
                    )
                })?
            }
        };
        Ok(RequestPlan { set, examples, options, tasks, example_videos })
    }

    /// The requests of one episode, one per chunk (`--chunk-frames`), with their manifest
    /// entries. The custom id is the episode id, or `<id>@chunk<k>` when it is split.
    fn prepare(
        &self,
        args: &LabelArgs,
        dataset: &Dataset,
        number: usize,
        episode: &Episode,
        err: &mut dyn Write,
    ) -> Result<Vec<Request>, String> {
        // --tasks first, then the dataset's own task, then --task.
        let task = self
            .tasks
            .get(&episode.id)
            .cloned()
            .or_else(|| Some(episode.task.clone()).filter(|t| !t.is_empty()))
            .or_else(|| args.volt.task.clone());
        let task = task.ok_or("has no task description; give one with --task or --tasks FILE")?;
        let cameras = cameras_of(episode, args.volt.camera.as_deref())?;
        let (kept, left_out) = examples_for(&self.examples, &task);
        for name in &left_out {
            let _ = writeln!(err, "note: {}: example {name} is of the episode's own task; left out", episode.id);
        }
        let spans = chunk_spans(episode.frame_count() as u64, args.volt.chunk_frames, args.volt.chunk_overlap)?;
        let count = spans.len();
        let mut requests = Vec::with_capacity(count);
        for (k, span) in spans.into_iter().enumerate() {
            let length = span.len_frames() as usize;
            let picks: Vec<usize> = picks_at(length, episode.fps, args.volt.fps)
                .into_iter()
                .map(|p| p + span.start_frame as usize)
                .collect();
            let per_camera = cameras
                .iter()
                .map(|c| jpeg_frames(dataset, number, c, &picks, 90).map_err(|e| e.message))
                .collect::<Result<Vec<_>, _>>()?;
            let jpegs = match per_camera.len() {
                1 => per_camera.into_iter().next().unwrap(),
                _ => (0..picks.len())
                    .map(|i| tile(&per_camera.iter().map(|frames| frames[i].clone()).collect::<Vec<_>>()))
                    .collect::<Result<Vec<_>, _>>()?,
            };
            let jpegs = jpegs.into_iter().map(|j| fit(j, args.volt.max_side)).collect::<Result<Vec<_>, _>>()?;
            let sent = jpegs.len();
            let video = match args.volt.video {
                VideoChoice::Jpeg => Video::JpegFrames {
                    indices: (0..sent as u64).collect(),
                    frames_base64: jpegs.iter().map(|j| base64::engine::general_purpose::STANDARD.encode(j)).collect(),
                    fps: args.volt.fps,
                },
                VideoChoice::Mp4 => Video::Mp4 {
                    base64: base64::engine::general_purpose::STANDARD.encode(mp4_of(&jpegs, args.volt.fps)?),
                    sample_fps: args.volt.fps,
                },
            };
            let prompt = RenderedPrompt::new(&self.set, &kept, &task, length as f64 / episode.fps);
            let example_videos: Vec<Option<Video>> =
                kept.iter().map(|(name, _)| self.example_videos.get(name).cloned()).collect();
            let body = chat_request(&prompt, &example_videos, &video, &self.options);
            let custom_id = if count == 1 { episode.id.clone() } else { format!("{}@chunk{k}", episode.id) };
            let entry = json!({
                "episode": episode.id, "camera": cameras.join(","), "video_fps": args.volt.fps, "frames_sent": sent,
                "video": clap::ValueEnum::to_possible_value(&args.volt.video).unwrap().get_name(),
                "prompt": self.set.name, "prompt_hash": prompt.hash(), "task": task, "model": args.volt.model,
                "sampling": self.options.sampling, "structured": args.volt.structured, "request_key": request_key(&body),
                "left_out_examples": left_out,
                "chunk": {"index": k, "count": count, "start_frame": span.start_frame, "end_frame": span.end_frame},
            });
            requests.push(Request { custom_id, episode: episode.clone(), span, body, entry });
        }
        Ok(requests)
    }
}

/// One request: an episode, or one chunk of it.
struct Request {
    custom_id: String,
    episode: Episode,
    span: ChunkSpan,
    body: Value,
    entry: Value,
}

/// The request key of a whole episode: its only request's, or a hash of its chunks' keys.
fn episode_key(entries: &[&Value]) -> String {
    match entries {
        [one] => one["request_key"].as_str().unwrap_or_default().to_string(),
        many => request_key(&Value::Array(many.iter().map(|e| e["request_key"].clone()).collect())),
    }
}

fn span_of(entry: &Value, episode: &Episode) -> ChunkSpan {
    let chunk = &entry["chunk"];
    match (chunk["start_frame"].as_u64(), chunk["end_frame"].as_u64()) {
        (Some(start_frame), Some(end_frame)) => ChunkSpan { start_frame, end_frame },
        _ => ChunkSpan { start_frame: 0, end_frame: episode.frame_count() as u64 - 1 },
    }
}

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

/// The labels of one request's span (chunk-local frames) from a chat-completion response, and
/// the repairs made.
fn labels_from_response(
    episode: &Episode,
    response: &Value,
    entry: &Value,
    gap_tolerance_s: f64,
    now: &str,
) -> Result<(Labels, Vec<String>), String> {
    let normalize = NormalizeOptions { gap_tolerance_s, min_maintain_frames: 0, slowdown_margin_frames: 0 };
    let (reply, finish_reason) = completion_content(response).map_err(|e| e.to_string())?;
    let span = span_of(entry, episode);
    let context = ReplyContext {
        fps: episode.fps,
        frame_count: span.len_frames(),
        video_fps: entry["video_fps"].as_f64(),
        finish_reason,
    };
    let parsed = parse_reply(&reply, &context, &normalize).map_err(|e| e.to_string())?;
    let mut provenance = Provenance::new("volt", env!("CARGO_PKG_VERSION"), now);
    provenance.model = response["model"].as_str().or(entry["model"].as_str()).map(str::to_string);
    provenance.prompt_hash = entry["prompt_hash"].as_str().map(str::to_string);
    for key in ["camera", "video_fps", "prompt", "sampling", "structured", "request_key"] {
        if !entry[key].is_null() {
            provenance.parameters.insert(key.to_string(), entry[key].clone());
        }
    }
    let labels = Labels {
        episode_id: episode.id.clone(),
        fps: episode.fps,
        frame_count: span.len_frames(),
        segments: parsed.labels,
        provenance,
    };
    Ok((labels, parsed.warnings.into_iter().map(|w| w.message).collect()))
}

/// The labels of a whole episode from its chunks' (chunk-local) labels, merged by
/// `volt_core::vlm_chunks`'s rule.
fn assemble(episode: &Episode, parts: Vec<(ChunkSpan, Labels)>, key: String) -> Labels {
    if parts.len() == 1 {
        let (_, mut labels) = parts.into_iter().next().unwrap();
        labels.provenance.parameters.insert("request_key".into(), json!(key));
        return labels;
    }
    let chunks: Vec<Value> = parts
        .iter()
        .map(|(span, l)| json!({"start_frame": span.start_frame, "end_frame": span.end_frame, "request_key": l.provenance.parameters.get("request_key")}))
        .collect();
    let shifted: Vec<(ChunkSpan, Vec<volt_core::schema::Segment>)> = parts
        .iter()
        .map(|(span, l)| {
            let segments = l
                .segments
                .iter()
                .map(|s| volt_core::schema::Segment {
                    start_frame: s.start_frame + span.start_frame,
                    end_frame: s.end_frame + span.start_frame,
                    ..s.clone()
                })
                .collect();
            (*span, segments)
        })
        .collect();
    let mut provenance = parts[0].1.provenance.clone();
    provenance.parameters.insert("request_key".into(), json!(key));
    provenance.parameters.insert("chunks".into(), Value::Array(chunks));
    Labels {
        episode_id: episode.id.clone(),
        fps: episode.fps,
        frame_count: episode.frame_count() as u64,
        segments: merge_chunks(&shifted),
        provenance,
    }
}

/// The parts of an episode, collected until all its chunks are in.
struct Pending {
    parts: Vec<Option<(ChunkSpan, Labels)>>,
    warnings: Vec<String>,
    /// Chunks that came back without usable labels, and why.
    failed: usize,
    errors: Vec<String>,
    /// Every part came from a saved reply.
    cached_all: bool,
}

impl Pending {
    fn new(count: usize) -> Self {
        Pending { parts: vec![None; count], warnings: vec![], failed: 0, errors: vec![], cached_all: true }
    }

    /// Every chunk has come back, with labels or not.
    fn finished(&self) -> bool {
        self.parts.iter().filter(|p| p.is_some()).count() + self.failed == self.parts.len()
    }

    /// The key of the whole episode from its parts' request keys.
    fn key(&self) -> String {
        let keys: Vec<Value> = self
            .parts
            .iter()
            .flatten()
            .map(|(_, l)| json!({"request_key": l.provenance.parameters.get("request_key").cloned().unwrap_or(Value::Null)}))
            .collect();
        episode_key(&keys.iter().collect::<Vec<_>>())
    }
}

fn chunk_index(entry: &Value) -> (usize, usize) {
    (entry["chunk"]["index"].as_u64().unwrap_or(0) as usize, entry["chunk"]["count"].as_u64().unwrap_or(1) as usize)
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
        Err(_) => match &args.volt.manifest {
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
    let mut pending: BTreeMap<String, Pending> = BTreeMap::new();
    let mut report = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let result = (|| -> Result<(String, usize, ChunkSpan, Labels, Vec<String>), String> {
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
            Ok((id.to_string(), chunk_index(entry).0, span_of(entry, episode), labels, warnings))
        })();
        match result {
            Ok((id, k, span, labels, warnings)) => {
                for w in &warnings {
                    let _ = writeln!(err, "warning: {id}: {w}");
                }
                let count = manifest["episodes"]
                    .as_object()
                    .map(|m| m.values().filter(|e| e["episode"] == json!(id)).count())
                    .unwrap_or(1);
                let p = pending.entry(id).or_insert_with(|| Pending::new(count));
                if k < p.parts.len() {
                    p.parts[k] = Some((span, labels));
                }
                p.warnings.extend(warnings);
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

/// What came back for one request.
struct Outcome {
    custom_id: String,
    episode_id: String,
    span: ChunkSpan,
    chunk: (usize, usize),
    request_key: String,
    /// Examples left out because they are of the episode's own task.
    left_out: Value,
    labels: Option<Labels>,
    warnings: Vec<String>,
    error: Option<String>,
    /// The last reply's text, kept for failures.
    raw_reply: Option<String>,
    responses: Vec<Value>,
    attempts: u32,
    reasked: bool,
    latency_s: f64,
    cached: bool,
}

impl Outcome {
    fn of(request: &Request) -> Self {
        Outcome {
            custom_id: request.custom_id.clone(),
            episode_id: request.episode.id.clone(),
            span: request.span,
            chunk: chunk_index(&request.entry),
            request_key: request.entry["request_key"].as_str().unwrap_or_default().to_string(),
            left_out: request.entry["left_out_examples"].clone(),
            labels: None,
            warnings: vec![],
            error: None,
            raw_reply: None,
            responses: vec![],
            attempts: 0,
            reasked: false,
            latency_s: 0.0,
            cached: false,
        }
    }
}

fn usage_tokens(responses: &[Value], field: &str) -> u64 {
    responses.iter().filter_map(|r| r["usage"][field].as_u64()).sum()
}

/// Sends one request; asks again (up to `reasks` times) when the reply cannot be used.
async fn send(client: Arc<VlmClient>, request: Request, reasks: u32, gap_tolerance_s: f64, now: String) -> Outcome {
    let mut outcome = Outcome::of(&request);
    let mut body = request.body;
    for ask in 0..=reasks {
        let completion = match client.complete(&body).await {
            Ok(c) => c,
            Err(e) => {
                outcome.error = Some(e.to_string());
                return outcome;
            }
        };
        outcome.attempts += completion.attempts;
        outcome.latency_s += completion.latency.as_secs_f64();
        let response = completion.response;
        outcome.raw_reply = completion_content(&response).ok().map(|(text, _)| text);
        outcome.responses.push(response.clone());
        match labels_from_response(&request.episode, &response, &request.entry, gap_tolerance_s, &now) {
            Ok((labels, warnings)) => {
                outcome.labels = Some(labels);
                outcome.warnings = warnings;
                outcome.error = None;
                return outcome;
            }
            Err(e) => {
                outcome.error = Some(format!("the reply cannot be used: {e}"));
                if ask < reasks {
                    // Ask again in the same conversation, with the parser's message.
                    outcome.reasked = true;
                    let messages = body["messages"].as_array_mut().expect("requests have messages");
                    messages
                        .push(json!({"role": "assistant", "content": outcome.raw_reply.clone().unwrap_or_default()}));
                    messages.push(json!({"role": "user", "content": format!(
                        "Your answer could not be used: {e}. Answer again with only the JSON list of segments, covering the whole video."
                    )}));
                }
            }
        }
    }
    outcome
}

/// Writes what one request brought (its reply, its log line) and, once every chunk of its
/// episode is in, the episode's labels. Returns whether the episode finished, and with labels.
struct Recorder {
    out_dir: PathBuf,
    replies_dir: PathBuf,
    log_path: PathBuf,
    log: std::fs::File,
    pending: BTreeMap<String, Pending>,
    episodes: BTreeMap<String, Episode>,
    labelled: usize,
    repaired: usize,
    cached: usize,
    failed: Vec<String>,
}

impl Recorder {
    fn record(&mut self, o: Outcome) -> Result<(), CliError> {
        if !o.responses.is_empty() && !o.cached {
            let saved = json!({
                "custom_id": o.custom_id, "episode": o.episode_id, "request_key": o.request_key,
                "responses": o.responses, "error": o.error, "raw_reply": o.raw_reply,
            });
            write_json_atomic(&self.replies_dir.join(format!("{}.json", o.custom_id)), &saved)?;
        }
        let line = json!({
            "episode": o.episode_id, "request": o.custom_id, "ok": o.labels.is_some(), "cached": o.cached,
            "attempts": o.attempts, "reasked": o.reasked, "latency_s": o.latency_s, "warnings": o.warnings,
            "error": o.error, "prompt_tokens": usage_tokens(&o.responses, "prompt_tokens"),
            "completion_tokens": usage_tokens(&o.responses, "completion_tokens"), "request_key": o.request_key,
            "left_out_examples": o.left_out,
        });
        writeln!(self.log, "{line}").map_err(|e| CliError::file(&self.log_path, format!("cannot write: {e}")))?;
        let p = self.pending.entry(o.episode_id.clone()).or_insert_with(|| Pending::new(o.chunk.1));
        p.warnings.extend(o.warnings);
        p.cached_all &= o.cached;
        match o.labels {
            Some(labels) if o.chunk.0 < p.parts.len() => p.parts[o.chunk.0] = Some((o.span, labels)),
            _ => {
                p.failed += 1;
                p.errors.push(o.error.unwrap_or_else(|| "no answer".into()));
            }
        }
        if !p.finished() {
            return Ok(());
        }
        let p = self.pending.remove(&o.episode_id).unwrap();
        if p.failed > 0 {
            self.failed.push(format!("episode {}: {}", o.episode_id, p.errors.join("; ")));
            return Ok(());
        }
        let key = p.key();
        let episode = &self.episodes[&o.episode_id];
        let labels = assemble(episode, p.parts.into_iter().flatten().collect(), key);
        let name = labels_file_name(&labels.episode_id).expect("checked when prepared");
        write_atomic(&self.out_dir.join(name), labels.to_json().as_bytes())?;
        self.labelled += 1;
        self.repaired += usize::from(!p.warnings.is_empty());
        self.cached += usize::from(p.cached_all);
        Ok(())
    }
}

/// `--endpoint`: live labelling against vLLM servers.
pub(crate) fn run_live(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let out_dir = super::label::out_dir(args)?.to_path_buf();
    if args.volt.concurrency == 0 {
        return Err(CliError::usage("--concurrency must be at least 1"));
    }
    let api_key = std::env::var("VOLT_API_KEY").or_else(|_| std::env::var("OPENAI_API_KEY")).ok();
    let options = ClientOptions {
        api_key,
        timeout: Duration::from_secs_f64(args.volt.timeout),
        retries: args.volt.retries,
        ..ClientOptions::default()
    };
    let client = Arc::new(VlmClient::new(&args.volt.endpoint, options).map_err(CliError::usage)?);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::usage(format!("cannot start the async runtime: {e}")))?;
    // The servers must answer, and serve the model, before any work.
    runtime.block_on(client.check(&args.volt.model)).map_err(CliError::usage)?;

    let started = Instant::now();
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let plan = RequestPlan::new(args)?;
    let replies_dir = out_dir.join("replies");
    std::fs::create_dir_all(&replies_dir).map_err(|e| CliError::file(&replies_dir, format!("cannot create: {e}")))?;
    let log_path = out_dir.join("volt-run.jsonl");
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| CliError::file(&log_path, format!("cannot write: {e}")))?;
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();

    let episodes = dataset.episodes();
    let mut recorder = Recorder {
        out_dir: out_dir.clone(),
        replies_dir: replies_dir.clone(),
        log_path,
        log,
        pending: BTreeMap::new(),
        episodes: episodes.iter().map(|e| (e.id.clone(), (*e).clone())).collect(),
        labelled: 0,
        repaired: 0,
        cached: 0,
        failed: vec![],
    };
    let (mut to_send, mut from_saved, mut done_before) = (Vec::new(), Vec::new(), 0usize);
    let (preparing, mut frames_prepared) = (Instant::now(), 0u64);
    for (number, episode) in episodes.iter().enumerate() {
        let requests = match plan.prepare(args, &dataset, number, episode, err) {
            Ok(requests) => requests,
            Err(e) => {
                recorder.failed.push(format!("episode {}: {e}", episode.id));
                continue;
            }
        };
        let key = episode_key(&requests.iter().map(|r| &r.entry).collect::<Vec<_>>());
        let name = labels_file_name(&episode.id).map_err(|e| CliError::file(&args.path, e))?;
        // Done before with these very requests: skip the episode.
        let done =
            std::fs::read_to_string(out_dir.join(&name)).ok().and_then(|t| Labels::from_json(&t).ok()).is_some_and(
                |l| l.labels.provenance.parameters.get("request_key").and_then(Value::as_str) == Some(key.as_str()),
            );
        if done {
            done_before += 1;
            continue;
        }
        for request in requests {
            frames_prepared += request.entry["frames_sent"].as_u64().unwrap_or(0);
            // Answered before (the reply was saved): parse the saved answer instead.
            let saved: Option<Value> = std::fs::read_to_string(replies_dir.join(format!("{}.json", request.custom_id)))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .filter(|v: &Value| v["request_key"] == request.entry["request_key"] && v["error"].is_null());
            let response = saved.and_then(|s| s["responses"].as_array().and_then(|r| r.last()).cloned());
            let parsed = response.as_ref().and_then(|r| {
                labels_from_response(&request.episode, r, &request.entry, args.volt.gap_tolerance, &now).ok()
            });
            match (parsed, response) {
                (Some((labels, warnings)), Some(response)) => {
                    let mut outcome = Outcome::of(&request);
                    outcome.labels = Some(labels);
                    outcome.warnings = warnings;
                    outcome.responses = vec![response];
                    outcome.cached = true;
                    from_saved.push(outcome);
                }
                _ => to_send.push(request),
            }
        }
    }
    let prepare_s = preparing.elapsed().as_secs_f64();
    for outcome in from_saved {
        recorder.record(outcome)?;
    }

    let bar = ProgressBar::new(to_send.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("labelling (volt) [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
            .unwrap()
            .progress_chars("=> "),
    );
    let concurrency = args.volt.concurrency;
    let (reasks, gap) = (args.volt.reasks, args.volt.gap_tolerance);
    let (mut prompt_tokens, mut completion_tokens) = (0u64, 0u64);
    let mut write_error = None;
    runtime.block_on(async {
        let semaphore = Arc::new(tokio::sync::Semaphore::new(concurrency));
        let mut tasks = tokio::task::JoinSet::new();
        let mut arrived = |outcome: Outcome, recorder: &mut Recorder| {
            bar.inc(1);
            bar.set_message(outcome.custom_id.clone());
            prompt_tokens += usage_tokens(&outcome.responses, "prompt_tokens");
            completion_tokens += usage_tokens(&outcome.responses, "completion_tokens");
            if let Err(e) = recorder.record(outcome) {
                write_error.get_or_insert(e);
            }
        };
        for request in to_send {
            let permit = semaphore.clone().acquire_owned().await.expect("the semaphore stays open");
            let (client, now) = (client.clone(), now.clone());
            tasks.spawn(async move {
                let outcome = send(client, request, reasks, gap, now).await;
                drop(permit);
                outcome
            });
            // Record what has arrived while the queue fills.
            while let Some(Ok(outcome)) = tasks.try_join_next() {
                arrived(outcome, &mut recorder);
            }
        }
        while let Some(joined) = tasks.join_next().await {
            if let Ok(outcome) = joined {
                arrived(outcome, &mut recorder);
            }
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(e);
    }
    for failure in &recorder.failed {
        let _ = writeln!(err, "error: {failure}");
    }
    let seconds = started.elapsed().as_secs_f64();
    let r = &recorder;
    let _ = writeln!(
        out,
        "{}: volt labelling with {} on {} endpoint(s)",
        out_dir.display(),
        args.volt.model,
        args.volt.endpoint.len()
    );
    let _ = writeln!(out, "  episodes   {:>6}", episodes.len());
    let _ = writeln!(out, "  labelled   {:>6}  ({} repaired, {} from saved replies)", r.labelled, r.repaired, r.cached);
    let _ = writeln!(out, "  done before{:>6}", done_before);
    let _ = writeln!(out, "  failed     {:>6}", r.failed.len());
    let _ = writeln!(out, "  tokens     {prompt_tokens} prompt, {completion_tokens} completion");
    let _ = writeln!(
        out,
        "  prepared   {frames_prepared} frames in {prepare_s:.2} s ({:.0} frames/s)",
        frames_prepared as f64 / prepare_s.max(1e-9)
    );
    let _ = writeln!(out, "  time       {seconds:.2} s");
    Ok(if r.failed.is_empty() { 0 } else { 1 })
}
