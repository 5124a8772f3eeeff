//! The VLM labeller (`volt label --method volt`).
//!
//! - [`live`]: live requests to vLLM servers, each reply parsed and repaired, asked again
//!   when it cannot be used; every reply and label file is written as it arrives, so a rerun
//!   skips what is done and Ctrl-C loses nothing.
//! - [`batch`]: request files for `vllm run-batch` (the paper labelled with batch inference)
//!   and their results read back, with the same parsing, repair and provenance.
//!
//! This module prepares an episode's requests, which both share: its camera (or several
//! tiled, [`video`]), sampled at the video rate, scaled down, as JPEG frames or an mp4;
//! episodes over the chunk length split into overlapping chunks. [`answers`] reads responses
//! into labels and merges chunks.

mod answers;
mod batch;
mod live;
pub(crate) mod video;

pub use batch::{read_batch, write_batch};
pub use live::{Live, LiveSettings};

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine;
use serde_json::{json, Value};
use volt_core::episode::Episode;
use volt_core::vlm::chunks::{chunk_spans, ChunkSpan};
use volt_core::vlm::prompts::{examples_for, Example, PromptSet, RenderedPrompt};
use volt_core::vlm::request::{chat_request, request_key, RequestOptions, Sampling, Video};
use volt_datasets::frames::{jpeg_frames, picks_at};
use volt_datasets::Dataset;

use crate::prompts::{ExamplesChoice, PromptSource};
use crate::{check_video_fps, LabelError};
use video::{cameras_of, fit, mp4_of, tile};

/// How the VLM labeller sends a video.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VideoChoice {
    /// JPEG frames in one data URL, with their rate in media_io_kwargs.
    Jpeg,
    /// One H.264 mp4 (encoded with ffmpeg).
    Mp4,
}

/// What the VLM is sent, and how its replies are read.
#[derive(Clone, Debug)]
pub struct VlmSettings {
    /// The model the server serves.
    pub model: String,
    /// The cameras the VLM sees, comma-separated and tiled side by side (`None`: the first
    /// fixed camera).
    pub camera: Option<String>,
    /// Frames per second sent.
    pub video_fps: f64,
    pub video: VideoChoice,
    /// Frames are scaled down to at most this many pixels on their longer side.
    pub max_side_px: u32,
    pub prompt: PromptSource,
    /// The task description of episodes that have none.
    pub task: Option<String>,
    /// A JSON object {"<episode id>": "<task>"}, before the dataset's own tasks and `task`.
    pub tasks_file: Option<PathBuf>,
    /// Episodes longer than this are labelled in overlapping chunks whose labels are merged.
    pub chunk_frames: u64,
    /// Frames shared by consecutive chunks.
    pub chunk_overlap_frames: u64,
    /// Ask for structured output (response_format json_schema).
    pub structured: bool,
    pub sampling: Sampling,
    /// Gaps in a reply up to this long are closed silently.
    pub gap_tolerance_s: f64,
}

/// The manifest `write_batch` writes beside its batch file.
fn manifest_path(batch: &Path) -> PathBuf {
    PathBuf::from(format!("{}.manifest.json", batch.display()))
}

/// What every request of a run shares.
struct RequestPlan<'a> {
    settings: &'a VlmSettings,
    set: PromptSet,
    examples: Vec<(String, Example)>,
    options: RequestOptions,
    /// The tasks file: task text per episode id.
    tasks: BTreeMap<String, String>,
    /// The video of each example that has one (unless examples go as text), by example name.
    example_videos: BTreeMap<String, Video>,
}

impl<'a> RequestPlan<'a> {
    fn new(settings: &'a VlmSettings) -> Result<Self, LabelError> {
        check_video_fps(settings.video_fps)?;
        let set = settings.prompt.prompt_set()?;
        let examples = settings.prompt.examples()?;
        let example_videos = example_videos(&settings.prompt, &examples, settings.video_fps)?;
        let options = RequestOptions {
            model: settings.model.clone(),
            sampling: settings.sampling.clone(),
            structured: settings.structured,
        };
        let tasks = match &settings.tasks_file {
            None => BTreeMap::new(),
            Some(path) => read_tasks(path)?,
        };
        Ok(RequestPlan { settings, set, examples, options, tasks, example_videos })
    }

    /// The requests of one episode, one per chunk, with their manifest entries. The custom id
    /// is the episode id, or `<id>@chunk<k>` when it is split.
    fn prepare(
        &self,
        dataset: &Dataset,
        number: usize,
        episode: &Episode,
        err: &mut dyn Write,
    ) -> Result<Vec<Request>, String> {
        let s = self.settings;
        // The tasks file first, then the dataset's own task, then the default task.
        let task = self
            .tasks
            .get(&episode.id)
            .cloned()
            .or_else(|| Some(episode.task.clone()).filter(|t| !t.is_empty()))
            .or_else(|| s.task.clone());
        let task = task.ok_or("has no task description; give one with --task or --tasks FILE")?;
        let cameras = cameras_of(episode, s.camera.as_deref())?;
        let (kept, left_out) = examples_for(&self.examples, &task);
        for name in &left_out {
            let _ = writeln!(err, "note: {}: example {name} is of the episode's own task; left out", episode.id);
        }
        let spans = chunk_spans(episode.frame_count() as u64, s.chunk_frames, s.chunk_overlap_frames)?;
        let count = spans.len();
        let mut requests = Vec::with_capacity(count);
        for (k, span) in spans.into_iter().enumerate() {
            let length = span.len_frames() as usize;
            let picks: Vec<usize> =
                picks_at(length, episode.fps, s.video_fps).into_iter().map(|p| p + span.start_frame as usize).collect();
            let (video, sent) = self.video(dataset, number, &cameras, &picks)?;
            let prompt = RenderedPrompt::new(&self.set, &kept, &task, length as f64 / episode.fps);
            let example_videos: Vec<Option<Video>> =
                kept.iter().map(|(name, _)| self.example_videos.get(name).cloned()).collect();
            let body = chat_request(&prompt, &example_videos, &video, &self.options);
            let custom_id = if count == 1 { episode.id.clone() } else { format!("{}@chunk{k}", episode.id) };
            let entry = json!({
                "episode": episode.id, "camera": cameras.join(","), "video_fps": s.video_fps, "frames_sent": sent,
                "video": clap::ValueEnum::to_possible_value(&s.video).unwrap().get_name(),
                "prompt": self.set.name, "prompt_hash": prompt.hash(), "task": task, "model": s.model,
                "sampling": self.options.sampling, "structured": s.structured, "request_key": request_key(&body),
                "left_out_examples": left_out,
                "chunk": {"index": k, "count": count, "start_frame": span.start_frame, "end_frame": span.end_frame},
            });
            requests.push(Request { custom_id, episode: episode.clone(), span, body, entry });
        }
        Ok(requests)
    }

    /// The frames `picks` of the cameras (tiled when several), scaled down and encoded, and
    /// how many frames it has.
    fn video(
        &self,
        dataset: &Dataset,
        number: usize,
        cameras: &[String],
        picks: &[usize],
    ) -> Result<(Video, usize), String> {
        let s = self.settings;
        let per_camera = cameras
            .iter()
            .map(|c| jpeg_frames(dataset, number, c, picks, 90).map_err(|e| e.to_string()))
            .collect::<Result<Vec<_>, _>>()?;
        let jpegs = match per_camera.len() {
            1 => per_camera.into_iter().next().unwrap(),
            _ => (0..picks.len())
                .map(|i| tile(&per_camera.iter().map(|frames| frames[i].clone()).collect::<Vec<_>>()))
                .collect::<Result<Vec<_>, _>>()?,
        };
        let jpegs = jpegs.into_iter().map(|j| fit(j, s.max_side_px)).collect::<Result<Vec<_>, _>>()?;
        let video = match s.video {
            VideoChoice::Jpeg => Video::JpegFrames {
                indices: (0..jpegs.len() as u64).collect(),
                frames_base64: jpegs.iter().map(|j| BASE64.encode(j)).collect(),
                fps: s.video_fps,
            },
            VideoChoice::Mp4 => {
                Video::Mp4 { base64: BASE64.encode(mp4_of(&jpegs, s.video_fps)?), sample_fps: s.video_fps }
            }
        };
        Ok((video, jpegs.len()))
    }
}

/// Each example's mp4 (from the examples folder of the prompt directory, or the bundled ones),
/// by example name; none when examples go as text.
fn example_videos(
    source: &PromptSource,
    examples: &[(String, Example)],
    video_fps: f64,
) -> Result<BTreeMap<String, Video>, LabelError> {
    let mut videos = BTreeMap::new();
    if source.examples == Some(ExamplesChoice::Text) {
        return Ok(videos);
    }
    let folder = source.dir.as_ref().map(|d| d.join("examples"));
    for (name, example) in examples {
        let Some(file) = &example.video else { continue };
        let bytes = match &folder {
            Some(folder) => {
                let path = folder.join(file);
                std::fs::read(&path)
                    .map_err(|e| LabelError::file(&path, format!("cannot read the video of example {name}: {e}")))?
            }
            None => volt_vlm::prompt_dir::bundled_video(file)
                .ok_or_else(|| LabelError::invalid(format!("example {name}: no bundled video {file}")))?
                .to_vec(),
        };
        videos.insert(name.clone(), Video::Mp4 { base64: BASE64.encode(bytes), sample_fps: video_fps });
    }
    if videos.is_empty() && source.examples == Some(ExamplesChoice::Video) {
        return Err(LabelError::invalid(
            "--examples video: no example has a video; give --prompts DIR whose examples/*.json name an mp4 in \"video\" (`volt examples` makes them)",
        ));
    }
    Ok(videos)
}

/// The tasks file: a JSON object of episode id → task text.
fn read_tasks(path: &Path) -> Result<BTreeMap<String, String>, LabelError> {
    let text = std::fs::read_to_string(path).map_err(|e| LabelError::file(path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| {
        LabelError::file(
            path,
            format!("must be a JSON object of episode id → task text, e.g. {{\"episode_000000\": \"pick up the cube\"}}: {e}"),
        )
    })
}

/// One request: an episode, or one chunk of it.
struct Request {
    custom_id: String,
    episode: Episode,
    span: ChunkSpan,
    body: Value,
    entry: Value,
}
