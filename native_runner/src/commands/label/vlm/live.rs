//! `volt label --method volt --endpoint URL`: live labelling against vLLM servers, with every
//! reply and label file written as it arrives, so that a rerun resumes.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;
use volt_core::episode::Episode;
use volt_core::vlm::chunks::ChunkSpan;
use volt_core::vlm::reply::completion_content;

use super::{assemble, chunk_index, episode_key, labels_from_response, Pending, Request, RequestPlan};
use crate::commands::label::LabelArgs;
use crate::commands::prelude::*;
use volt_datasets::Dataset;
use volt_vlm::client::{ClientOptions, VlmClient};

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
    let out_dir = crate::commands::label::out_dir(args)?.to_path_buf();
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
    let now = now();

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
        let key = episode_key(&requests.iter().map(|r| r.entry["request_key"].clone()).collect::<Vec<_>>());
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
    if !r.failed.is_empty() {
        return Ok(1);
    }
    // Every episode is labelled: the report the other labellers write, last, so that its
    // presence says the labelling is whole.
    let mut summary = Vec::new();
    for episode in &episodes {
        let name = labels_file_name(&episode.id).map_err(|e| CliError::file(&args.path, e))?;
        let labels = volt_datasets::labels_input::read_label_file(&out_dir.join(&name))?.labels;
        summary.push(crate::commands::label::episode_summary(&labels, &name, Value::Null));
    }
    let report =
        serde_json::json!({"method": "volt", "dataset": args.path, "model": args.volt.model, "episodes": summary});
    write_json_atomic(&out_dir.join(volt_datasets::labels_input::LABEL_REPORT), &report)?;
    Ok(0)
}
