//! `volt label`: its arguments, turned into `volt_label`'s settings; the baselines
//! (`--method sail|demospeedup|uniform|all-maintain`) run here, `--method volt` in `vlm/`.

pub(crate) mod vlm;

use clap::Args;
use volt_core::baselines::demospeedup::DemoSpeedupParams;
use volt_core::baselines::sail::{SailParams, SpanRule};
use volt_label::baselines::{Baseline, DemoSpeedupSettings, SailSettings, SampleSource};
use volt_label::prompts::{ExamplesChoice, PromptChoice};
use volt_label::vlm::VideoChoice;
use volt_label::{LabelSpec, ProxySettings};

use super::dataset::{read_episodes, RecordingArgs};
use super::prelude::*;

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

impl LabelArgs {
    /// Where the run reads and writes; runs that write labels need `--out`.
    fn spec(&self) -> Result<LabelSpec, CliError> {
        let out_dir =
            self.out.clone().ok_or_else(|| CliError::usage("give the labels directory to write with --out DIR"))?;
        Ok(LabelSpec { dataset: self.path.clone(), out_dir, force: self.force })
    }
}

impl SailArgs {
    fn settings(&self) -> SailSettings {
        let span_rule = match self.span_rule {
            SpanRuleChoice::AnyCluster => SpanRule::AnyCluster,
            SpanRuleChoice::SameCluster => SpanRule::SameCluster,
        };
        let params = SailParams {
            awe_threshold: self.awe_threshold,
            dbscan_eps_m: self.eps,
            dbscan_min_samples: self.min_samples,
            span_rule,
        };
        SailSettings { params, gripper_column: self.gripper_column.clone() }
    }
}

impl DemoSpeedupArgs {
    fn settings(&self) -> Result<DemoSpeedupSettings, CliError> {
        let samples = match (&self.policy, &self.samples) {
            (Some(policy), _) => SampleSource::Policy(ProxySettings {
                policy: policy.clone(),
                onnxruntime: self.onnxruntime.clone(),
                samples_per_step: self.samples_per_step,
                query_every_steps: self.query_every,
            }),
            (None, Some(samples)) => SampleSource::Files(samples.clone()),
            (None, None) => return Err(CliError::usage(
                "--method demospeedup needs --policy FILE (a Normal Speed policy from `volt export`, sampled along each demo) or --samples: .npy action samples of shape [T, S, A] per episode",
            )),
        };
        let params = DemoSpeedupParams {
            bandwidth: self.bandwidth,
            min_cluster_size: self.min_cluster_size,
            casual_prefix_steps: self.casual_prefix,
        };
        Ok(DemoSpeedupSettings { samples, params })
    }
}

/// `volt label`.
pub(crate) fn run(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let baseline = match args.method {
        LabelMethod::Volt => return vlm::run(args, out, err),
        LabelMethod::Sail => Baseline::Sail(args.sail.settings()),
        LabelMethod::Demospeedup => Baseline::DemoSpeedup(args.demospeedup.settings()?),
        LabelMethod::Uniform => Baseline::Uniform,
        LabelMethod::AllMaintain => Baseline::AllMaintain,
    };
    let spec = args.spec()?;
    let episodes = read_episodes(&args.path, &args.recording)?;
    volt_label::baselines::label_with_baseline(&episodes, &baseline, &spec, out, err)?;
    Ok(0)
}
