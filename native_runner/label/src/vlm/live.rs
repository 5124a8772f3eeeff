//! Live labelling against vLLM servers, with every reply and label file written as it
//! arrives, so that a rerun resumes: episodes labelled before with the same requests are
//! skipped, and saved replies are parsed again instead of asked for.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use volt_core::episode::Episode;
use volt_core::labels::schema::{labels_file_name, Labels};
use volt_core::vlm::chunks::ChunkSpan;
use volt_core::vlm::reply::completion_content;
use volt_datasets::labels_input::{read_label_file, LABEL_REPORT};
use volt_datasets::Dataset;
use volt_files::output::{write_atomic, write_json_atomic};
use volt_vlm::client::{ClientOptions, VlmClient};

use super::answers::{assemble, chunk_index, episode_key, labels_from_response, Pending};
use super::{Request, RequestPlan, VlmSettings};
use crate::report::episode_summary;
use crate::{LabelError, LabelSpec};

/// The servers and how they are asked.
#[derive(Clone, Debug)]
pub struct LiveSettings {
    /// OpenAI-compatible URLs; requests go to the one with the fewest in flight.
    pub endpoints: Vec<String>,
    /// Requests in flight at once, over all endpoints.
    pub concurrency: usize,
    /// How long one request may take.
    pub timeout_s: f64,
    /// Retries of a request after connection errors, timeouts, 429 and 5xx.
    pub retries: u32,
    /// How often a reply that cannot be used is asked for again.
    pub reasks: u32,
}

/// Servers that answered and serve the model, ready to label.
pub struct Live {
    settings: LiveSettings,
    client: Arc<VlmClient>,
    runtime: tokio::runtime::Runtime,
    /// When the servers had answered: the run's time counts from here.
    started: Instant,
}

impl Live {
    /// Checks that the servers answer and serve `model`, before any work. The API key, if
    /// the servers want one, comes from VOLT_API_KEY or OPENAI_API_KEY.
    pub fn connect(settings: &LiveSettings, model: &str) -> Result<Self, LabelError> {
        if settings.concurrency == 0 {
            return Err(LabelError::invalid("--concurrency must be at least 1"));
        }
        let api_key = std::env::var("VOLT_API_KEY").or_else(|_| std::env::var("OPENAI_API_KEY")).ok();
        let options = ClientOptions {
            api_key,
            timeout: Duration::from_secs_f64(settings.timeout_s),
            retries: settings.retries,
            ..ClientOptions::default()
        };
        let client = Arc::new(VlmClient::new(&settings.endpoints, options).map_err(LabelError::invalid)?);
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .map_err(|e| LabelError::invalid(format!("cannot start the async runtime: {e}")))?;
        runtime.block_on(client.check(model)).map_err(LabelError::invalid)?;
        Ok(Live { settings: settings.clone(), client, runtime, started: Instant::now() })
    }

    /// Labels every episode of `dataset` into `spec.out_dir` (resuming what is there), prints
    /// a summary on `out` and the failures on `err`, and writes the report once every episode
    /// is labelled. Returns how many episodes failed.
    pub fn label(
        self,
        dataset: &Dataset,
        spec: &LabelSpec,
        settings: &VlmSettings,
        out: &mut dyn Write,
        err: &mut dyn Write,
    ) -> Result<usize, LabelError> {
        let plan = RequestPlan::new(settings)?;
        let episodes = dataset.episodes();
        let mut recorder = Recorder::open(&spec.out_dir, &episodes)?;
        let now = volt_files::now_rfc3339();
        let queue = recorder.queue(&plan, dataset, &spec.dataset, &now, err)?;
        for outcome in queue.from_saved {
            recorder.record(outcome)?;
        }
        let tokens = self.send_all(queue.to_send, &mut recorder, settings.gap_tolerance_s, &now)?;
        for failure in &recorder.failed {
            let _ = writeln!(err, "error: {failure}");
        }
        let r = &recorder;
        let endpoints = self.settings.endpoints.len();
        let _ = writeln!(
            out,
            "{}: volt labelling with {} on {endpoints} endpoint(s)",
            spec.out_dir.display(),
            settings.model
        );
        let _ = writeln!(out, "  episodes   {:>6}", episodes.len());
        let _ =
            writeln!(out, "  labelled   {:>6}  ({} repaired, {} from saved replies)", r.labelled, r.repaired, r.cached);
        let _ = writeln!(out, "  done before{:>6}", queue.done_before);
        let _ = writeln!(out, "  failed     {:>6}", r.failed.len());
        let _ = writeln!(out, "  tokens     {} prompt, {} completion", tokens.prompt, tokens.completion);
        let (frames, prepare_s) = (queue.frames_prepared, queue.prepare_s);
        let rate = frames as f64 / prepare_s.max(1e-9);
        let _ = writeln!(out, "  prepared   {frames} frames in {prepare_s:.2} s ({rate:.0} frames/s)");
        let _ = writeln!(out, "  time       {:.2} s", self.started.elapsed().as_secs_f64());
        if r.failed.is_empty() {
            write_report(&episodes, spec, &settings.model)?;
        }
        Ok(r.failed.len())
    }

    /// Sends the requests, `concurrency` at a time, recording each outcome as it arrives.
    fn send_all(
        &self,
        to_send: Vec<Request>,
        recorder: &mut Recorder,
        gap_tolerance_s: f64,
        now: &str,
    ) -> Result<Tokens, LabelError> {
        let bar = ProgressBar::new(to_send.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("labelling (volt) [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
                .unwrap()
                .progress_chars("=> "),
        );
        let reasks = self.settings.reasks;
        let mut tokens = Tokens { prompt: 0, completion: 0 };
        let mut write_error = None;
        self.runtime.block_on(async {
            let semaphore = Arc::new(tokio::sync::Semaphore::new(self.settings.concurrency));
            let mut tasks = tokio::task::JoinSet::new();
            let mut arrived = |outcome: Outcome, recorder: &mut Recorder| {
                bar.inc(1);
                bar.set_message(outcome.custom_id.clone());
                tokens.prompt += usage_tokens(&outcome.responses, "prompt_tokens");
                tokens.completion += usage_tokens(&outcome.responses, "completion_tokens");
                if let Err(e) = recorder.record(outcome) {
                    write_error.get_or_insert(e);
                }
            };
            for request in to_send {
                let permit = semaphore.clone().acquire_owned().await.expect("the semaphore stays open");
                let (client, now) = (self.client.clone(), now.to_string());
                tasks.spawn(async move {
                    let outcome = send(client, request, reasks, gap_tolerance_s, now).await;
                    drop(permit);
                    outcome
                });
                // Record what has arrived while the queue fills.
                while let Some(Ok(outcome)) = tasks.try_join_next() {
                    arrived(outcome, recorder);
                }
            }
            while let Some(joined) = tasks.join_next().await {
                if let Ok(outcome) = joined {
                    arrived(outcome, recorder);
                }
            }
        });
        bar.finish_and_clear();
        match write_error {
            Some(e) => Err(e),
            None => Ok(tokens),
        }
    }
}

/// Tokens the servers reported, over all requests.
struct Tokens {
    prompt: u64,
    completion: u64,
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

/// The work left after what earlier runs did.
struct Queue {
    to_send: Vec<Request>,
    /// Requests whose saved replies give labels.
    from_saved: Vec<Outcome>,
    /// Episodes labelled before with these very requests.
    done_before: usize,
    frames_prepared: u64,
    prepare_s: f64,
}

/// Writes what each request brought (its reply, its log line) and, once every chunk of its
/// episode is in, the episode's labels.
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
    /// The labels directory with its `replies/` and the run log `volt-run.jsonl`.
    fn open(out_dir: &Path, episodes: &[&Episode]) -> Result<Self, LabelError> {
        let replies_dir = out_dir.join("replies");
        std::fs::create_dir_all(&replies_dir)
            .map_err(|e| LabelError::file(&replies_dir, format!("cannot create: {e}")))?;
        let log_path = out_dir.join("volt-run.jsonl");
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| LabelError::file(&log_path, format!("cannot write: {e}")))?;
        Ok(Recorder {
            out_dir: out_dir.to_path_buf(),
            replies_dir,
            log_path,
            log,
            pending: BTreeMap::new(),
            episodes: episodes.iter().map(|e| (e.id.clone(), (*e).clone())).collect(),
            labelled: 0,
            repaired: 0,
            cached: 0,
            failed: vec![],
        })
    }

    /// Prepares every episode's requests; skips the episodes done before and takes saved
    /// replies. Episodes that cannot be prepared are failures.
    fn queue(
        &mut self,
        plan: &RequestPlan,
        dataset: &Dataset,
        dataset_path: &Path,
        now: &str,
        err: &mut dyn Write,
    ) -> Result<Queue, LabelError> {
        let preparing = Instant::now();
        let mut queue =
            Queue { to_send: vec![], from_saved: vec![], done_before: 0, frames_prepared: 0, prepare_s: 0.0 };
        for (number, episode) in dataset.episodes().into_iter().enumerate() {
            let requests = match plan.prepare(dataset, number, episode, err) {
                Ok(requests) => requests,
                Err(e) => {
                    self.failed.push(format!("episode {}: {e}", episode.id));
                    continue;
                }
            };
            let key = episode_key(&requests.iter().map(|r| r.entry["request_key"].clone()).collect::<Vec<_>>());
            let name = labels_file_name(&episode.id).map_err(|e| LabelError::file(dataset_path, e))?;
            if self.done_before(&name, &key) {
                queue.done_before += 1;
                continue;
            }
            for request in requests {
                queue.frames_prepared += request.entry["frames_sent"].as_u64().unwrap_or(0);
                match self.saved_outcome(&request, plan.settings.gap_tolerance_s, now) {
                    Some(outcome) => queue.from_saved.push(outcome),
                    None => queue.to_send.push(request),
                }
            }
        }
        queue.prepare_s = preparing.elapsed().as_secs_f64();
        Ok(queue)
    }

    /// The label file `name` is there, made by requests of this `key`.
    fn done_before(&self, name: &str, key: &str) -> bool {
        let labels = std::fs::read_to_string(self.out_dir.join(name)).ok().and_then(|t| Labels::from_json(&t).ok());
        labels.is_some_and(|l| l.labels.provenance.parameters.get("request_key").and_then(Value::as_str) == Some(key))
    }

    /// The outcome of a request answered before, from its saved reply, if that gives labels.
    fn saved_outcome(&self, request: &Request, gap_tolerance_s: f64, now: &str) -> Option<Outcome> {
        let saved: Value = serde_json::from_str(
            &std::fs::read_to_string(self.replies_dir.join(format!("{}.json", request.custom_id))).ok()?,
        )
        .ok()?;
        if saved["request_key"] != request.entry["request_key"] || !saved["error"].is_null() {
            return None;
        }
        let response = saved["responses"].as_array()?.last()?.clone();
        let (labels, warnings) =
            labels_from_response(&request.episode, &response, &request.entry, gap_tolerance_s, now).ok()?;
        let mut outcome = Outcome::of(request);
        outcome.labels = Some(labels);
        outcome.warnings = warnings;
        outcome.responses = vec![response];
        outcome.cached = true;
        Some(outcome)
    }

    fn record(&mut self, o: Outcome) -> Result<(), LabelError> {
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
        writeln!(self.log, "{line}").map_err(|e| LabelError::file(&self.log_path, format!("cannot write: {e}")))?;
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

/// Every episode is labelled: the report the other labellers write, last, so that its
/// presence says the labelling is whole.
fn write_report(episodes: &[&Episode], spec: &LabelSpec, model: &str) -> Result<(), LabelError> {
    let mut summary = Vec::new();
    for episode in episodes {
        let name = labels_file_name(&episode.id).map_err(|e| LabelError::file(&spec.dataset, e))?;
        let labels = read_label_file(&spec.out_dir.join(&name))?.labels;
        summary.push(episode_summary(&labels, &name, Value::Null));
    }
    let report = json!({"method": "volt", "dataset": spec.dataset, "model": model, "episodes": summary});
    write_json_atomic(&spec.out_dir.join(LABEL_REPORT), &report)?;
    Ok(())
}
