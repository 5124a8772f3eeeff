//! `volt label --method volt`: the VLM labeller.
//!
//! - [`live`]: `--endpoint URL` (repeatable), live requests to vLLM servers, each reply parsed
//!   and repaired, asked again once when it cannot be used; every reply and label file is
//!   written as it arrives, so a rerun skips what is done and Ctrl-C loses nothing.
//! - [`batch`]: `--write-batch FILE.jsonl` for `vllm run-batch` (the paper labelled with batch
//!   inference) and `--read-batch RESULTS.jsonl`, with the same parsing, repair and provenance.
//!
//! This module holds what both share: preparing an episode's requests (its camera, or several
//! tiled, sampled at `--fps`, scaled to `--max-side`, as JPEG frames or an mp4; episodes over
//! `--chunk-frames` split into overlapping chunks), reading a response into labels, and
//! merging chunk labels into the episode's.

mod batch;
pub(crate) mod examples;
mod live;

pub(crate) use batch::{read_batch, write_batch};
pub(crate) use live::run_live;

use std::collections::BTreeMap;
use std::path::PathBuf;

use base64::Engine;
use serde_json::Value;
use volt_core::episode::{CameraRole, Episode};
use volt_core::labels::normalize::NormalizeOptions;
use volt_core::labels::schema::Provenance;
use volt_core::vlm::chunks::{chunk_spans, merge_chunks, ChunkSpan};
use volt_core::vlm::prompts::{examples_for, PromptSet, RenderedPrompt};
use volt_core::vlm::reply::{completion_content, parse_reply, ReplyContext};
use volt_core::vlm::request::{chat_request, request_key, RequestOptions, Sampling, Video};

use super::{LabelArgs, VideoChoice};
use crate::commands::prelude::*;
use crate::commands::prompt::ExamplesChoice;
use volt_datasets::frames::{jpeg_frames, picks_at};
use volt_datasets::Dataset;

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
    let mut writer: Option<(volt_datasets::video::FrameWriter, u32, u32)> = None;
    for jpeg in jpegs {
        let image =
            image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).map_err(|e| e.to_string())?.to_rgb8();
        let (w, h) = (image.width() & !1, image.height() & !1);
        let image = image::imageops::crop_imm(&image, 0, 0, w, h).to_image();
        let (writer, width, height) = match &mut writer {
            Some(open) => open,
            None => {
                let open = volt_datasets::video::FrameWriter::create(file.path(), w, h, fps, "h264", "yuv420p")
                    .map_err(|e| e.to_string())?;
                writer.insert((open, w, h))
            }
        };
        if (w, h) != (*width, *height) {
            return Err("the camera's frames change size".into());
        }
        writer.write_frame(image.as_raw()).map_err(|e| e.to_string())?;
    }
    let (writer, _, _) = writer.ok_or("no frames to encode")?;
    writer.finish().map_err(|e| e.to_string())?;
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
    examples: Vec<(String, volt_core::vlm::prompts::Example)>,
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
        let set = match &args.volt.prompts {
            Some(dir) => volt_vlm::prompt_dir::load_prompt_set(dir)?,
            None => args.volt.prompt.embedded(),
        };
        let examples = match args.volt.examples {
            Some(ExamplesChoice::None) => Vec::new(),
            _ => volt_vlm::prompt_dir::load_examples(args.volt.prompts.as_deref())?,
        };
        // Each example's mp4: from the examples folder of --prompts, or the bundled ones.
        let folder = args.volt.prompts.as_ref().map(|d| d.join("examples"));
        let mut example_videos = BTreeMap::new();
        if args.volt.examples != Some(ExamplesChoice::Text) {
            for (name, example) in &examples {
                let Some(file) = &example.video else { continue };
                let bytes = match &folder {
                    Some(folder) => {
                        let path = folder.join(file);
                        std::fs::read(&path).map_err(|e| {
                            CliError::file(&path, format!("cannot read the video of example {name}: {e}"))
                        })?
                    }
                    None => volt_vlm::prompt_dir::bundled_video(file)
                        .ok_or_else(|| CliError::usage(format!("example {name}: no bundled video {file}")))?
                        .to_vec(),
                };
                let base64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                example_videos.insert(name.clone(), Video::Mp4 { base64, sample_fps: args.volt.fps });
            }
            if example_videos.is_empty() && args.volt.examples == Some(ExamplesChoice::Video) {
                return Err(CliError::usage(
                    "--examples video: no example has a video; give --prompts DIR whose examples/*.json name an mp4 in \"video\" (`volt examples` makes them)",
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
                .map(|c| jpeg_frames(dataset, number, c, &picks, 90).map_err(|e| e.to_string()))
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
fn episode_key(request_keys: &[Value]) -> String {
    match request_keys {
        [one] => one.as_str().unwrap_or_default().to_string(),
        many => request_key(&Value::Array(many.to_vec())),
    }
}

fn span_of(entry: &Value, episode: &Episode) -> ChunkSpan {
    let chunk = &entry["chunk"];
    match (chunk["start_frame"].as_u64(), chunk["end_frame"].as_u64()) {
        (Some(start_frame), Some(end_frame)) => ChunkSpan { start_frame, end_frame },
        _ => ChunkSpan { start_frame: 0, end_frame: episode.frame_count() as u64 - 1 },
    }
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
/// `volt_core::vlm::chunks`'s rule.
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
    let shifted: Vec<(ChunkSpan, Vec<volt_core::labels::schema::Segment>)> = parts
        .iter()
        .map(|(span, l)| {
            let segments = l
                .segments
                .iter()
                .map(|s| volt_core::labels::schema::Segment {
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
            .map(|(_, l)| l.provenance.parameters.get("request_key").cloned().unwrap_or(Value::Null))
            .collect();
        episode_key(&keys)
    }
}

fn chunk_index(entry: &Value) -> (usize, usize) {
    (entry["chunk"]["index"].as_u64().unwrap_or(0) as usize, entry["chunk"]["count"].as_u64().unwrap_or(1) as usize)
}
