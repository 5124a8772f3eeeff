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

/// What every request of a run shares.
struct RequestPlan {
    set: PromptSet,
    examples: Vec<(String, volt_core::prompts::Example)>,
    options: RequestOptions,
    /// `--tasks FILE`: task text per episode id.
    tasks: BTreeMap<String, String>,
}

impl RequestPlan {
    fn new(args: &LabelArgs) -> Result<Self, CliError> {
        if !(args.fps.is_finite() && args.fps > 0.0) {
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
        let options =
            RequestOptions { model: args.model.clone(), sampling: sampling(args), structured: args.structured };
        let tasks = match &args.tasks {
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
        Ok(RequestPlan { set, examples, options, tasks })
    }

    /// The request body of one episode and its manifest entry.
    fn prepare(
        &self,
        args: &LabelArgs,
        dataset: &Dataset,
        number: usize,
        episode: &Episode,
        err: &mut dyn Write,
    ) -> Result<(Value, Value), String> {
        // --tasks first, then the dataset's own task, then --task.
        let task = self
            .tasks
            .get(&episode.id)
            .cloned()
            .or_else(|| Some(episode.task.clone()).filter(|t| !t.is_empty()))
            .or_else(|| args.task.clone());
        let task = task.ok_or("has no task description; give one with --task or --tasks FILE")?;
        let camera = camera_of(episode, args.camera.as_deref())?;
        let picks = picks_at(episode.frame_count(), episode.fps, args.fps);
        let jpegs = jpeg_frames(dataset, number, camera, &picks, 90).map_err(|e| e.message)?;
        let jpegs = jpegs.into_iter().map(|j| fit(j, args.max_side)).collect::<Result<Vec<_>, _>>()?;
        let count = jpegs.len();
        let video = match args.video {
            VideoChoice::Jpeg => Video::JpegFrames {
                indices: (0..count as u64).collect(),
                frames_base64: jpegs.iter().map(|j| base64::engine::general_purpose::STANDARD.encode(j)).collect(),
                fps: args.fps,
            },
            VideoChoice::Mp4 => Video::Mp4 {
                base64: base64::engine::general_purpose::STANDARD.encode(mp4_of(&jpegs, args.fps)?),
                sample_fps: args.fps,
            },
        };
        let (kept, left_out) = examples_for(&self.examples, &task);
        for name in &left_out {
            let _ = writeln!(err, "note: {}: example {name} is of the episode's own task; left out", episode.id);
        }
        let duration_s = episode.frame_count() as f64 / episode.fps;
        let prompt = RenderedPrompt::new(&self.set, &kept, &task, duration_s);
        let body = chat_request(&prompt, &vec![None; prompt.examples.len()], &video, &self.options);
        let entry = json!({
            "episode": episode.id, "camera": camera, "video_fps": args.fps, "frames_sent": count,
            "video": clap::ValueEnum::to_possible_value(&args.video).unwrap().get_name(),
            "prompt": self.set.name, "prompt_hash": prompt.hash(), "task": task, "model": args.model,
            "sampling": self.options.sampling, "structured": args.structured, "request_key": request_key(&body),
            "left_out_examples": left_out,
        });
        Ok((body, entry))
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
    let plan = RequestPlan::new(args)?;
    let mut lines = String::new();
    let mut manifest = BTreeMap::new();
    let mut failures = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        match plan.prepare(args, &dataset, number, episode, err) {
            Ok((body, entry)) => {
                lines.push_str(&batch_line(&episode.id, &body));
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

/// The labels of one episode from a chat-completion response, and the repairs made.
fn labels_from_response(
    episode: &Episode,
    response: &Value,
    entry: &Value,
    gap_tolerance_s: f64,
    now: &str,
) -> Result<(Labels, Vec<String>), String> {
    let normalize = NormalizeOptions { gap_tolerance_s, min_maintain_frames: 0, slowdown_margin_frames: 0 };
    let (reply, finish_reason) = completion_content(response).map_err(|e| e.to_string())?;
    let context = ReplyContext {
        fps: episode.fps,
        frame_count: episode.frame_count() as u64,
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
        frame_count: episode.frame_count() as u64,
        segments: parsed.labels,
        provenance,
    };
    Ok((labels, parsed.warnings.into_iter().map(|w| w.message).collect()))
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
            let entry = &manifest["episodes"][&id];
            let (mut labels, warnings) = labels_from_response(episode, body, entry, args.gap_tolerance, &now)
                .map_err(|e| format!("{id}: {e}"))?;
            labels.provenance.parameters.insert("batch_results".into(), json!(results.display().to_string()));
            Ok((labels, warnings))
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

/// One episode's request, sent live.
struct Job {
    episode: Episode,
    body: Value,
    entry: Value,
}

/// What came back for one episode.
struct Outcome {
    episode_id: String,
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

fn usage_tokens(responses: &[Value], field: &str) -> u64 {
    responses.iter().filter_map(|r| r["usage"][field].as_u64()).sum()
}

/// Sends one episode's request; asks again (up to `reasks` times) when the reply cannot be used.
async fn send(client: Arc<VlmClient>, job: Job, reasks: u32, gap_tolerance_s: f64, now: String) -> Outcome {
    let mut outcome = Outcome {
        episode_id: job.episode.id.clone(),
        labels: None,
        warnings: vec![],
        error: None,
        raw_reply: None,
        responses: vec![],
        attempts: 0,
        reasked: false,
        latency_s: 0.0,
        cached: false,
    };
    let mut body = job.body;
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
        match labels_from_response(&job.episode, &response, &job.entry, gap_tolerance_s, &now) {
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

/// `--endpoint`: live labelling against vLLM servers.
pub(crate) fn run_live(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let out_dir = super::label::out_dir(args)?.to_path_buf();
    if args.concurrency == 0 {
        return Err(CliError::usage("--concurrency must be at least 1"));
    }
    let api_key = std::env::var("VOLT_API_KEY").or_else(|_| std::env::var("OPENAI_API_KEY")).ok();
    let options = ClientOptions {
        api_key,
        timeout: Duration::from_secs_f64(args.timeout),
        retries: args.retries,
        ..ClientOptions::default()
    };
    let client = Arc::new(VlmClient::new(&args.endpoint, options).map_err(CliError::usage)?);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::usage(format!("cannot start the async runtime: {e}")))?;
    // The servers must answer, and serve the model, before any work.
    runtime.block_on(client.check(&args.model)).map_err(CliError::usage)?;

    let started = Instant::now();
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let plan = RequestPlan::new(args)?;
    let replies_dir = out_dir.join("replies");
    std::fs::create_dir_all(&replies_dir).map_err(|e| CliError::file(&replies_dir, format!("cannot create: {e}")))?;
    let log_path = out_dir.join("volt-run.jsonl");
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| CliError::file(&log_path, format!("cannot write: {e}")))?;
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();

    let episodes = dataset.episodes();
    let (mut jobs, mut outcomes, mut done_before) = (Vec::new(), Vec::new(), 0usize);
    let (preparing, mut frames_prepared) = (Instant::now(), 0u64);
    for (number, episode) in episodes.iter().enumerate() {
        let (body, entry) = match plan.prepare(args, &dataset, number, episode, err) {
            Ok(prepared) => prepared,
            Err(e) => {
                outcomes.push(Outcome { error: Some(e), ..failed(&episode.id) });
                continue;
            }
        };
        let key = entry["request_key"].as_str().unwrap_or_default().to_string();
        let name = labels_file_name(&episode.id).map_err(|e| CliError::file(&args.path, e))?;
        // Done before with this very request: skip it.
        let done =
            std::fs::read_to_string(out_dir.join(&name)).ok().and_then(|t| Labels::from_json(&t).ok()).is_some_and(
                |l| l.labels.provenance.parameters.get("request_key").and_then(Value::as_str) == Some(key.as_str()),
            );
        if done {
            done_before += 1;
            continue;
        }
        // Answered before (the reply was saved) but not labelled: parse the saved answer.
        let saved: Option<Value> = std::fs::read_to_string(replies_dir.join(format!("{}.json", episode.id)))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .filter(|v: &Value| v["request_key"] == json!(key) && v["error"].is_null());
        if let Some(saved) = saved {
            let response = saved["responses"].as_array().and_then(|r| r.last()).cloned().unwrap_or(Value::Null);
            if let Ok((labels, warnings)) = labels_from_response(episode, &response, &entry, args.gap_tolerance, &now) {
                outcomes.push(Outcome {
                    labels: Some(labels),
                    warnings,
                    cached: true,
                    responses: vec![response],
                    ..failed(&episode.id)
                });
                continue;
            }
        }
        frames_prepared += entry["frames_sent"].as_u64().unwrap_or(0);
        jobs.push(Job { episode: (*episode).clone(), body, entry });
    }
    let prepare_s = preparing.elapsed().as_secs_f64();

    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("labelling (volt) [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
            .unwrap()
            .progress_chars("=> "),
    );
    let keys: BTreeMap<String, String> = jobs
        .iter()
        .map(|j| (j.episode.id.clone(), j.entry["request_key"].as_str().unwrap_or_default().to_string()))
        .collect();
    let record = |o: &Outcome, log: &mut std::fs::File| -> Result<(), CliError> {
        let key = keys.get(&o.episode_id).cloned().unwrap_or_default();
        if !o.responses.is_empty() && !o.cached {
            let saved = json!({"episode": o.episode_id, "request_key": key, "responses": o.responses, "error": o.error, "raw_reply": o.raw_reply});
            write_json_atomic(&replies_dir.join(format!("{}.json", o.episode_id)), &saved)?;
        }
        if let Some(labels) = &o.labels {
            let name = labels_file_name(&labels.episode_id).expect("checked when prepared");
            write_atomic(&out_dir.join(name), labels.to_json().as_bytes())?;
        }
        let line = json!({
            "episode": o.episode_id, "ok": o.labels.is_some(), "cached": o.cached, "attempts": o.attempts,
            "reasked": o.reasked, "latency_s": o.latency_s, "warnings": o.warnings, "error": o.error,
            "prompt_tokens": usage_tokens(&o.responses, "prompt_tokens"),
            "completion_tokens": usage_tokens(&o.responses, "completion_tokens"), "request_key": key,
        });
        writeln!(log, "{line}").map_err(|e| CliError::file(&log_path, format!("cannot write: {e}")))
    };
    for o in &outcomes {
        record(o, &mut log)?;
    }
    let concurrency = args.concurrency;
    let (reasks, gap) = (args.reasks, args.gap_tolerance);
    let sent: Vec<Outcome> = runtime.block_on(async {
        let semaphore = Arc::new(tokio::sync::Semaphore::new(concurrency));
        let mut tasks = tokio::task::JoinSet::new();
        for job in jobs {
            let permit = semaphore.clone().acquire_owned().await.expect("the semaphore stays open");
            let (client, now) = (client.clone(), now.clone());
            tasks.spawn(async move {
                let outcome = send(client, job, reasks, gap, now).await;
                drop(permit);
                outcome
            });
            // Record what has arrived while the queue fills.
            while let Some(Ok(outcome)) = tasks.try_join_next() {
                bar.inc(1);
                bar.set_message(outcome.episode_id.clone());
                let _ = record(&outcome, &mut log);
                outcomes.push(outcome);
            }
        }
        while let Some(joined) = tasks.join_next().await {
            if let Ok(outcome) = joined {
                bar.inc(1);
                bar.set_message(outcome.episode_id.clone());
                let _ = record(&outcome, &mut log);
                outcomes.push(outcome);
            }
        }
        std::mem::take(&mut outcomes)
    });
    bar.finish_and_clear();

    let labelled = sent.iter().filter(|o| o.labels.is_some()).count();
    let repaired = sent.iter().filter(|o| o.labels.is_some() && !o.warnings.is_empty()).count();
    let cached = sent.iter().filter(|o| o.cached).count();
    let failed: Vec<&Outcome> = sent.iter().filter(|o| o.labels.is_none()).collect();
    for o in &failed {
        let _ = writeln!(err, "error: episode {}: {}", o.episode_id, o.error.as_deref().unwrap_or("no answer"));
    }
    let (prompt_tokens, completion_tokens): (u64, u64) = sent
        .iter()
        .map(|o| (usage_tokens(&o.responses, "prompt_tokens"), usage_tokens(&o.responses, "completion_tokens")))
        .fold((0, 0), |(a, b), (c, d)| (a + c, b + d));
    let seconds = started.elapsed().as_secs_f64();
    let _ = writeln!(
        out,
        "{}: volt labelling with {} on {} endpoint(s)",
        out_dir.display(),
        args.model,
        args.endpoint.len()
    );
    let _ = writeln!(out, "  episodes   {:>6}", episodes.len());
    let _ = writeln!(out, "  labelled   {:>6}  ({repaired} repaired, {cached} from saved replies)", labelled);
    let _ = writeln!(out, "  done before{:>6}", done_before);
    let _ = writeln!(out, "  failed     {:>6}", failed.len());
    let _ = writeln!(out, "  tokens     {prompt_tokens} prompt, {completion_tokens} completion");
    let _ = writeln!(
        out,
        "  prepared   {frames_prepared} frames in {prepare_s:.2} s ({:.0} frames/s)",
        frames_prepared as f64 / prepare_s.max(1e-9)
    );
    let _ = writeln!(out, "  time       {seconds:.2} s");
    Ok(if failed.is_empty() { 0 } else { 1 })
}

fn failed(id: &str) -> Outcome {
    Outcome {
        episode_id: id.to_string(),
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
