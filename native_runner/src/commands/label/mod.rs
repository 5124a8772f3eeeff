//! `volt label --method sail|demospeedup|uniform|all-maintain`: the baseline labellers over
//! every episode of a dataset, one `<episode id>.labels.json` per episode (`--method volt`
//! is in `vlm/`).

pub(crate) mod vlm;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use volt_core::baselines::constant::constant_labels;
use volt_core::baselines::demospeedup::{demospeedup_labels, DemoSpeedupParams, Samples};
use volt_core::baselines::sail::{sail_labels, tcp_rows_from_joints, SailParams, SpanRule};
use volt_core::episode::Episode;
use volt_core::robot::JOINTS;

use super::dataset::read_episodes;
use super::dataset::RecordingArgs;
use super::prelude::*;
use super::prompt::{ExamplesChoice, PromptChoice};
use volt_datasets::labels_input::LABEL_REPORT;
use volt_datasets::output_dir::OutputDir;

/// The labellers.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelMethod {
    /// The paper's method: a VLM labels each demo video (through offline batches for now:
    /// --write-batch, then vllm run-batch, then --read-batch).
    Volt,
    /// AWE waypoints of the end-effector poses, DBSCAN on their positions (Arachchige et al. 2025).
    Sail,
    /// Entropy of a proxy policy's action samples, HDBSCAN (Guo et al. 2025); needs --samples.
    Demospeedup,
    /// Every frame speed-up (with one rate: plain Demo-D).
    Uniform,
    /// Every frame maintain-speed (no acceleration).
    AllMaintain,
}

/// How the VLM labeller sends a video.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VideoChoice {
    /// JPEG frames in one data URL, with their rate in media_io_kwargs.
    Jpeg,
    /// One H.264 mp4 (encoded with ffmpeg).
    Mp4,
}

/// SAIL's rule for the stretch between two waypoints.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpanRuleChoice {
    /// Precise between consecutive waypoints that are both in clusters (SAIL's rule).
    AnyCluster,
    /// Precise only between consecutive waypoints of the same cluster.
    SameCluster,
}

#[derive(Args, Debug)]
pub struct LabelArgs {
    /// The dataset: an .mcap file, a directory of them, or a LeRobot dataset.
    pub path: PathBuf,
    #[arg(long, value_enum)]
    pub method: LabelMethod,
    /// The labels directory to write (whole, or not at all); not needed with --write-batch.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub sail: SailArgs,
    #[command(flatten)]
    pub demospeedup: DemoSpeedupArgs,
    #[command(flatten)]
    pub volt: VoltArgs,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// SAIL's settings.
#[derive(Args, Debug)]
#[command(next_help_heading = "SAIL (--method sail)")]
pub struct SailArgs {
    /// AWE reconstruction threshold on end-effector poses.
    #[arg(long, default_value_t = 0.005)]
    pub awe_threshold: f64,
    /// DBSCAN radius in metres (0.025 in simulation, 0.04 on the real robot).
    #[arg(long, default_value_t = 0.025)]
    pub eps: f64,
    /// DBSCAN core-point neighbourhood size.
    #[arg(long, default_value_t = 3)]
    pub min_samples: usize,
    /// Which stretches between waypoints are precise.
    #[arg(long, value_enum, default_value = "any-cluster")]
    pub span_rule: SpanRuleChoice,
    /// The gripper column whose open/close changes force waypoints (default: the first
    /// column named like gripper or finger, commands first), or "none".
    #[arg(long, value_name = "NAME")]
    pub gripper_column: Option<String>,
}

/// DemoSpeedup's settings.
#[derive(Args, Debug)]
#[command(next_help_heading = "DemoSpeedup (--method demospeedup)")]
pub struct DemoSpeedupArgs {
    /// Proxy-policy action samples, a .npy of shape [T, S, A], or a directory of
    /// <episode id>.npy files.
    #[arg(long, conflicts_with = "policy")]
    pub samples: Option<PathBuf>,
    /// Or the proxy policy itself (a Normal Speed policy from `volt export`), sampled here
    /// along each demo.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Samples drawn per query of the proxy policy.
    #[arg(long, default_value_t = 10)]
    pub samples_per_step: usize,
    /// Query the proxy policy every K-th step (the steps between take the chunk's later actions).
    #[arg(long, default_value_t = 1)]
    pub query_every: usize,
    /// libonnxruntime.so for --policy (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// Kernel bandwidth in normalised action space.
    #[arg(long, default_value_t = 1.0)]
    pub bandwidth: f64,
    /// HDBSCAN minimum cluster size.
    #[arg(long, default_value_t = 5)]
    pub min_cluster_size: usize,
    /// The first steps that are always casual.
    #[arg(long, default_value_t = 50)]
    pub casual_prefix: usize,
}

/// The VOLT labeller's settings.
#[derive(Args, Debug)]
#[command(next_help_heading = "VOLT labeller (--method volt)")]
pub struct VoltArgs {
    /// A vLLM server's OpenAI-compatible URL, e.g. http://127.0.0.1:8000/v1; repeat
    /// it for several servers (requests go to the one with the fewest in flight). The API key,
    /// if the server wants one, comes from VOLT_API_KEY or OPENAI_API_KEY.
    #[arg(long, value_name = "URL")]
    pub endpoint: Vec<String>,
    /// Requests in flight at once, over all endpoints.
    #[arg(long, default_value_t = 8)]
    pub concurrency: usize,
    /// Seconds one request may take.
    #[arg(long, default_value_t = 600.0)]
    pub timeout: f64,
    /// Retries of a request after connection errors, timeouts, 429 and 5xx.
    #[arg(long, default_value_t = 5)]
    pub retries: u32,
    /// How often a reply that cannot be used is asked for again.
    #[arg(long, default_value_t = 1)]
    pub reasks: u32,
    /// Write one request per episode as an OpenAI batch file for `vllm run-batch`
    /// (and FILE.manifest.json beside it) instead of labelling.
    #[arg(long, value_name = "FILE.jsonl")]
    pub write_batch: Option<PathBuf>,
    /// Read the results file of `vllm run-batch` into label files (--out).
    #[arg(long, value_name = "RESULTS.jsonl")]
    pub read_batch: Option<PathBuf>,
    /// The manifest --write-batch wrote, when it is not beside the results file.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// The model the server serves.
    #[arg(long, default_value = "Qwen/Qwen3-VL-32B-Instruct-FP8")]
    pub model: String,
    /// The camera the VLM sees (default: the first fixed camera); several, comma-separated,
    /// are tiled side by side.
    #[arg(long)]
    pub camera: Option<String>,
    /// Frames per second sent to the VLM.
    #[arg(long, default_value_t = 2.0)]
    pub fps: f64,
    /// Send the video as JPEG frames or as an H.264 mp4.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub video: VideoChoice,
    /// Frames are scaled down to at most this many pixels on their longer side.
    #[arg(long, default_value_t = 640)]
    pub max_side: u32,
    /// The prompt wording.
    #[arg(long, value_enum, default_value = "paper")]
    pub prompt: PromptChoice,
    /// A directory laid out like prompts/ to use instead.
    #[arg(long, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// How in-context examples are sent: with their videos, as text, or not at all (default:
    /// video where the examples have videos, as the bundled ones do; else text).
    #[arg(long, value_enum)]
    pub examples: Option<ExamplesChoice>,
    /// The task description of episodes that have none.
    #[arg(long)]
    pub task: Option<String>,
    /// Task texts per episode, a JSON object {"<episode id>": "<task>"} (before the
    /// dataset's own tasks and --task).
    #[arg(long, value_name = "FILE.json")]
    pub tasks: Option<PathBuf>,
    /// Episodes longer than this many frames are labelled in overlapping chunks (sent in
    /// parallel) whose labels are merged.
    #[arg(long, default_value_t = 3000)]
    pub chunk_frames: u64,
    /// Frames shared by consecutive chunks.
    #[arg(long, default_value_t = 200)]
    pub chunk_overlap: u64,
    /// Ask for structured output (response_format json_schema).
    #[arg(long)]
    pub structured: bool,
    /// Sampling (default: the paper's 3047).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sampling (default 0.8).
    #[arg(long)]
    pub top_p: Option<f64>,
    /// Sampling (default 20).
    #[arg(long)]
    pub top_k: Option<i64>,
    /// Sampling (default 0.4).
    #[arg(long)]
    pub temperature: Option<f64>,
    /// Sampling (default 1.0).
    #[arg(long)]
    pub repetition_penalty: Option<f64>,
    /// Sampling (default 0.5).
    #[arg(long)]
    pub presence_penalty: Option<f64>,
    /// The longest reply, in tokens (default 4096).
    #[arg(long)]
    pub max_tokens: Option<u32>,
    /// Gaps in a reply up to this many seconds are closed silently.
    #[arg(long, default_value_t = 0.5)]
    pub gap_tolerance: f64,
}

/// The gripper signal SAIL forces waypoints at: the named (or first gripper-like) column of
/// the commands, else of the state, made binary at the middle of its range (open / closed),
/// since a measured finger width changes a little on every frame.
fn gripper_signal(episode: &Episode, column: Option<&str>) -> Result<Option<Vec<f64>>, String> {
    if column == Some("none") {
        return Ok(None);
    }
    let sources = [episode.commanded.as_ref(), Some(&episode.state)];
    let found = sources.iter().flatten().find_map(|series| {
        let k = match column {
            Some(name) => series.names.iter().position(|n| n == name)?,
            None => series.gripper_column()?,
        };
        Some((0..series.rows()).map(|r| series.row(r)[k]).collect::<Vec<f64>>())
    });
    let Some(values) = found else {
        return match column {
            Some(name) => {
                Err(format!("--gripper-column {name}: no such column (state: {})", episode.state.names.join(", ")))
            }
            None => Ok(None),
        };
    };
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    let middle = (lo + hi) / 2.0;
    Ok(Some(values.iter().map(|v| if hi > lo && *v > middle { 1.0 } else { 0.0 }).collect()))
}

/// The end-effector poses SAIL clusters: the recorded ones (robomimic's `robot0_eef_pos` and
/// `robot0_eef_quat`), else the forward kinematics of the Franka joints; and which it was.
fn tcp_poses(episode: &Episode) -> Result<(Vec<f64>, &'static str), String> {
    if let Some(pose) = &episode.tcp_pose {
        return Ok((pose.data.clone(), "recorded end-effector poses"));
    }
    if episode.state.width() < JOINTS {
        return Err(format!(
            "SAIL needs end-effector poses, or the 7 Franka joint positions as the first state columns; the state has {} ({})",
            episode.state.width(),
            episode.state.names.join(", ")
        ));
    }
    let joints: Vec<Vec<f64>> = (0..episode.frame_count()).map(|r| episode.state.row(r)[..JOINTS].to_vec()).collect();
    Ok((tcp_rows_from_joints(&joints).map_err(|e| e.to_string())?, "forward kinematics of the Franka joints"))
}

fn label_sail(episode: &Episode, args: &LabelArgs, created_at: &str) -> Result<(Labels, serde_json::Value), String> {
    let (poses, pose_source) = tcp_poses(episode)?;
    let gripper = gripper_signal(episode, args.sail.gripper_column.as_deref())?;
    let params = SailParams {
        awe_threshold: args.sail.awe_threshold,
        dbscan_eps_m: args.sail.eps,
        dbscan_min_samples: args.sail.min_samples,
        span_rule: match args.sail.span_rule {
            SpanRuleChoice::AnyCluster => SpanRule::AnyCluster,
            SpanRuleChoice::SameCluster => SpanRule::SameCluster,
        },
    };
    let mut result = sail_labels(&episode.id, episode.fps, &poses, gripper.as_deref(), &params, created_at)
        .map_err(|e| e.to_string())?;
    result.labels.provenance.parameters.insert("poses".into(), json!(pose_source));
    let detail = json!({"waypoints": result.waypoints, "clusters": result.clusters, "poses": pose_source});
    Ok((result.labels, detail))
}

/// The proxy policy of a DemoSpeedup run and the scenes of a simulated dataset.
pub(crate) struct Proxy {
    pub policy: volt_policy::onnx_runtime::OnnxPolicy,
    pub path: std::path::PathBuf,
    pub layouts: std::collections::BTreeMap<String, volt_core::sim::tasks::Layout>,
}

impl Proxy {
    fn open(args: &LabelArgs, path: &Path) -> Result<Self, CliError> {
        let library = volt_policy::onnx_runtime::find_library(args.demospeedup.onnxruntime.as_deref())?;
        let threads = volt_policy::onnx_runtime::default_threads();
        let policy = volt_policy::onnx_runtime::OnnxPolicy::open(path, &library, threads)?;
        let sim = args.path.join(volt_datasets::sim_dir::SIM_FILE);
        let layouts =
            if sim.is_file() { volt_datasets::sim_dir::read_layouts(&args.path)? } else { Default::default() };
        if !policy.spec.obs.objects.is_empty() && layouts.is_empty() {
            return Err(CliError::file(path, "observes simulated object poses but the dataset has no sim.json"));
        }
        Ok(Proxy { policy, path: path.to_path_buf(), layouts })
    }

    /// Samples [T, S, A] along `episode`.
    fn samples(&mut self, episode: &Episode, args: &LabelArgs) -> Result<(Vec<usize>, Vec<f64>), CliError> {
        let spec = self.policy.spec.clone();
        let extra = match self.layouts.get(&episode.id) {
            Some(layout) if !spec.obs.objects.is_empty() => {
                volt_policy::data::object_features(layout, &spec.obs.objects)
                    .map_err(|e| CliError::file(&self.path, e))?
            }
            None if !spec.obs.objects.is_empty() => {
                return Err(CliError::file(&args.path, format!("sim.json has no layout for episode {}", episode.id)))
            }
            _ => Vec::new(),
        };
        let samples = args.demospeedup.samples_per_step.max(2);
        let data = volt_policy::proxy::proxy_samples(
            &mut self.policy,
            &spec,
            episode,
            &extra,
            samples,
            args.demospeedup.query_every,
            0,
        )
        .map_err(|e| CliError::file(&self.path, e))?;
        Ok((vec![episode.frame_count(), samples, spec.model.action_dim], data))
    }
}

fn label_demospeedup(
    episode: &Episode,
    args: &LabelArgs,
    proxy: Option<&mut Proxy>,
    created_at: &str,
) -> Result<(Labels, serde_json::Value), CliError> {
    let (file, (shape, data)) = match (proxy, &args.demospeedup.samples) {
        (Some(proxy), _) => (proxy.path.clone(), proxy.samples(episode, args)?),
        (None, Some(samples_path)) => {
            let file = if samples_path.is_dir() {
                samples_path.join(format!("{}.npy", episode.id))
            } else {
                samples_path.clone()
            };
            let read = volt_datasets::matrix_input::read_npy_array(&file)?;
            (file, read)
        }
        (None, None) => {
            return Err(CliError::usage(
                "--method demospeedup needs --policy FILE (a Normal Speed policy from `volt export`, sampled along each demo) or --samples: .npy action samples of shape [T, S, A] per episode",
            ))
        }
    };
    let [steps, samples, dims] = shape[..] else {
        return Err(CliError::file(&file, format!("has shape {shape:?}; expected [steps, samples, action dims]")));
    };
    if steps != episode.frame_count() {
        return Err(CliError::file(
            &file,
            format!("has {steps} steps but episode {} has {} frames", episode.id, episode.frame_count()),
        ));
    }
    let params = DemoSpeedupParams {
        bandwidth: args.demospeedup.bandwidth,
        min_cluster_size: args.demospeedup.min_cluster_size,
        casual_prefix_steps: args.demospeedup.casual_prefix,
    };
    let result = demospeedup_labels(
        &episode.id,
        episode.fps,
        &Samples { steps, samples, dims, data: &data },
        &params,
        created_at,
    )
    .map_err(|e| CliError::file(&file, e))?;
    let mut labels = result.labels;
    let source = if args.demospeedup.policy.is_some() { "proxy_policy" } else { "samples" };
    labels.provenance.parameters.insert(source.into(), json!(file.display().to_string()));
    Ok((labels, json!({"entropy": result.entropy, "clusters": result.clusters})))
}

/// One episode's entry in the report (`volt-label.json`): its labels file, frames, segments and
/// maintain-speed frames, and what the labeller adds (`detail`).
pub(crate) fn episode_summary(labels: &Labels, file: &str, detail: serde_json::Value) -> serde_json::Value {
    json!({
        "episode": labels.episode_id,
        "file": file,
        "frames": labels.frame_count,
        "segments": labels.segments.len(),
        "maintain_frames": maintain_frames(labels),
        "detail": detail,
    })
}

/// Frames of an episode's maintain-speed segments.
fn maintain_frames(labels: &Labels) -> u64 {
    labels.segments.iter().filter(|s| s.kind == SegmentKind::MaintainSpeed).map(|s| s.len_frames()).sum()
}

/// The labels directory of a run that writes labels.
pub(crate) fn out_dir(args: &LabelArgs) -> Result<&Path, CliError> {
    args.out.as_deref().ok_or_else(|| CliError::usage("give the labels directory to write with --out DIR"))
}

/// `volt label`.
pub(crate) fn run(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    if args.method == LabelMethod::Volt {
        return match (&args.volt.write_batch, &args.volt.read_batch, args.volt.endpoint.is_empty()) {
            (Some(batch), None, true) => vlm::write_batch(args, batch, out, err),
            (None, Some(results), true) => vlm::read_batch(args, results, out, err),
            (None, None, false) => vlm::run_live(args, out, err),
            _ => Err(CliError::usage(
                "--method volt needs one of --endpoint URL (live), --write-batch FILE.jsonl (requests for vllm run-batch) or --read-batch RESULTS.jsonl (its output)",
            )),
        };
    }
    let out_dir = out_dir(args)?;
    let episodes = read_episodes(&args.path, &args.recording)?;
    let created_at = now();
    // Everything is labelled before anything is written.
    let bar = ProgressBar::new(episodes.len() as u64);
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}").unwrap().progress_chars("=> "));
    let method = clap::ValueEnum::to_possible_value(&args.method).expect("no skipped variants").get_name().to_string();
    bar.set_prefix(format!("labelling ({method})"));
    let mut proxy = match (&args.method, &args.demospeedup.policy) {
        (LabelMethod::Demospeedup, Some(path)) => Some(Proxy::open(args, path)?),
        _ => None,
    };
    let mut labelled = Vec::new();
    for episode in &episodes {
        bar.set_message(episode.id.clone());
        let fail = |e: String| CliError::file(&args.path, format!("episode {}: {e}", episode.id));
        let (labels, detail) = match args.method {
            LabelMethod::Uniform | LabelMethod::AllMaintain => {
                let kind =
                    if args.method == LabelMethod::Uniform { SegmentKind::SpeedUp } else { SegmentKind::MaintainSpeed };
                let labels = constant_labels(&episode.id, episode.fps, episode.frame_count() as u64, kind, &created_at)
                    .map_err(|e| fail(e.to_string()))?;
                (labels, serde_json::Value::Null)
            }
            LabelMethod::Sail => label_sail(episode, args, &created_at).map_err(fail)?,
            LabelMethod::Demospeedup => label_demospeedup(episode, args, proxy.as_mut(), &created_at)?,
            LabelMethod::Volt => unreachable!("handled above"),
        };
        labels_file_name(&labels.episode_id).map_err(|e| fail(e.to_string()))?;
        labelled.push((labels, detail));
        bar.inc(1);
    }
    bar.finish_and_clear();

    let output = OutputDir::create(out_dir, args.force)?;
    let mut summary = Vec::new();
    for (labels, detail) in &labelled {
        let name = labels_file_name(&labels.episode_id).expect("checked above");
        write_atomic(&output.path().join(&name), labels.to_json().as_bytes())?;
        let _ = writeln!(
            err,
            "  {}: {} frames, {} segments, {:.0}% maintain-speed",
            labels.episode_id,
            labels.frame_count,
            labels.segments.len(),
            100.0 * maintain_frames(labels) as f64 / labels.frame_count as f64
        );
        summary.push(episode_summary(labels, &name, detail.clone()));
    }
    let report = json!({"method": method, "dataset": args.path, "episodes": summary});
    write_json_atomic(&output.path().join(LABEL_REPORT), &report)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled by {method}", target.display(), labelled.len());
    Ok(0)
}
