//! The `volt` command line: argument parsing (clap) and dispatch to `crate::commands`.
//!
//! Exit status: 0 success; 1 a check or batch found problems (`labels check` repairs to make,
//! `label` episodes that failed, `export --check` over its tolerance, `sim calibrate` failures);
//! 2 bad input or usage (one line on stderr naming the file and the problem; nothing written);
//! 3 `deploy` on the fake or real arm ended in a safety stop.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use volt_core::normalize::NormalizeOptions;

use crate::commands::{dataset, label, labels, plan, prompt, resample, serve, sim, waypoints};
use crate::error::CliError;
use volt_datasets::labels_input::ReplyOptions;
pub use volt_datasets::mcap_read::TimeBase;

#[derive(Parser, Debug)]
#[command(name = "volt", version, about = "VOLT: faster-than-demonstration robot policies from speed-labelled demos")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check, repair and show label files and raw VLM replies.
    #[command(subcommand)]
    Labels(LabelsCommand),
    /// Print the resampling plan of a labelling as JSON: versions, durations, speed-up.
    Plan(PlanArgs),
    /// Render the VLM prompt for a task, as it would be sent, with its hash.
    Prompt(PromptArgs),
    /// Make in-context examples for the VLM from labelled episodes (task, video, answer), laid
    /// out like prompts/examples/ for --prompts DIR.
    Examples(ExamplesArgs),
    /// AWE waypoints of a trajectory, printed as JSON {"waypoints": [...], "max_error": e}.
    Waypoints(WaypointsArgs),
    /// The main job on the bundled simulated demos: label them (SAIL, and the VLM with
    /// --endpoint), compare with the ground truth, resample, replay in physics, write a report,
    /// then serve the label editor.
    Demo(DemoArgs),
    /// Open the label editor in a desktop window on a dataset or label files.
    App(AppArgs),
    /// Episodes, frames, rate, cameras and topics of a dataset (MCAP file or directory).
    Info(InfoArgs),
    /// Write the dataset resampled by its labels: speed-up segments downsampled harder.
    Resample(ResampleArgs),
    /// Export one camera of one episode as JPEG frames at a chosen rate (what the VLM sees).
    Frames(FramesArgs),
    /// Label every episode of a dataset: with the VLM (volt) or a baseline (SAIL, DemoSpeedup,
    /// uniform, all-maintain); one <episode id>.labels.json per episode.
    Label(Box<LabelArgs>),
    /// The simulated Franka tabletop (rapier): record human-paced demos of the paper's tasks,
    /// replay them sped up in physics, tune per-segment rates, check the calibration.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Serve the label editor (the built web app) and an API over a dataset and its labellings.
    Serve(ServeArgs),
    /// Train the diffusion policy on a dataset (optionally resampled on the fly by labels or
    /// uniformly): checkpoints, loss curve, the EMA model in RUN/model.bpk.
    Train(Box<TrainArgs>),
    /// Export a trained run's denoising network to ONNX (the DDIM loop stays in Rust).
    Export(ExportArgs),
    /// Run an exported policy on an arm: the simulated Franka in a task's scene, the fake arm,
    /// or the real Franka (franka://IP).
    Deploy(Box<DeployArgs>),
    /// Benchmarks: the policy's inference, training and control-loop figures.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Chunk latency through ONNX Runtime and burn for the paper's model, training throughput
    /// of both presets, and the 1 kHz control tick.
    Inference(BenchInferenceArgs),
    /// The paper's comparison in simulation: policies trained on Normal Speed, Demo-D, each
    /// labelling and VOLT xLarge, Action-D at execution time; success, completion time, ANOVA.
    Policies(Box<BenchPoliciesArgs>),
}

#[derive(Args, Debug)]
pub struct BenchPoliciesArgs {
    /// Simulated tasks, comma-separated (push-cup first: the task where the cpu preset's Normal
    /// Speed policy succeeds often enough for the comparison to mean something).
    #[arg(long, default_value = "push-cup,pick-and-place")]
    pub tasks: String,
    /// cpu (2 cores) or paper (a GPU).
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Demos recorded per task.
    #[arg(long, default_value_t = 100)]
    pub demos: usize,
    /// Training seeds per row.
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Seeded rollouts per trained policy.
    #[arg(long, default_value_t = 20)]
    pub rollouts: usize,
    /// Optimiser steps per policy (default with cpu: what each task's Normal Speed policy of 100
    /// demos needed to pass 70 % here — 12000 for pick-and-place, which also learns Cartesian
    /// targets, 6000 for the others; with paper: the preset's epochs).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Periods (20 Hz) before a rollout is stopped.
    #[arg(long, default_value_t = 900)]
    pub max_steps: usize,
    /// `volt deploy --smooth-sigma` for every row's rollouts (the default lifted a cpu-preset
    /// pick-and-place policy from 0 to 4 of 20 successes); rollouts at another value are kept
    /// in their own files. Several values, comma-separated (e.g. 1,2,4,6): each policy first
    /// runs every one on the validation scenes (`--validation-rollouts`, none of them an
    /// evaluation scene) and is evaluated at the one that succeeded most often there (then the
    /// fastest, then the first listed).
    #[arg(long, value_delimiter = ',', default_value = "2")]
    pub smooth_sigma: Vec<f64>,
    /// Seeded validation scenes per policy and smoothing width when --smooth-sigma lists several.
    #[arg(long, default_value_t = 10)]
    pub validation_rollouts: usize,
    /// `volt deploy --blend-steps` for every row's rollouts.
    #[arg(long, default_value_t = 3)]
    pub blend_steps: usize,
    /// A vLLM endpoint: adds the VLM's labels as a row.
    #[arg(long)]
    pub endpoint: Option<String>,
    #[arg(long)]
    pub model: Option<String>,
    /// The output directory (demos, labels, runs, report.md, report.json, one PNG per task);
    /// what it already holds is reused: demos in <task>/demos (your own `volt sim demos`
    /// recording works), finished runs in <task>/runs.
    #[arg(long, default_value = "bench-policies")]
    pub out: PathBuf,
    /// Policies trained (then evaluated) at once, as child processes of about one core each.
    /// Default: the cores.
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    pub jobs: usize,
    /// The rows to train and report, comma-separated, of: normal, demo-d2, demo-d4, sail, vlm
    /// (with --endpoint), gt, xlarge, demospeedup, action-d2, action-d4 (default: all). Normal
    /// Speed is always in: the other rows are compared with it, Action-D runs it and
    /// DemoSpeedup's proxy is it.
    #[arg(long)]
    pub rows: Option<String>,
    /// libonnxruntime.so for the rollouts and DemoSpeedup's proxy (default: $ORT_DYLIB_PATH, else
    /// .tools/onnxruntime/ of the checkout); looked for before anything is trained.
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// The burn device every policy trains on: cpu (flex), wgpu or cuda (a volt built with
    /// `--features wgpu|cuda`; checked before anything is trained).
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

#[derive(Args, Debug)]
pub struct BenchInferenceArgs {
    /// Chunks timed per model (burn runs a quarter as many).
    #[arg(long, default_value_t = 40)]
    pub chunks: usize,
    /// ONNX Runtime intra-op threads (default: every core, as `volt deploy`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Training steps timed per preset.
    #[arg(long, default_value_t = 5)]
    pub train_steps: usize,
    /// Control ticks timed.
    #[arg(long, default_value_t = 200_000)]
    pub ticks: usize,
    /// Also write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct DeployArgs {
    /// The exported policy (volt export RUN --onnx FILE).
    #[arg(long)]
    pub policy: PathBuf,
    /// sim (the rapier Franka in --task's scene), fake (a fake arm) or franka://IP.
    #[arg(long, default_value = "sim")]
    pub robot: String,
    /// The simulated task (default: the policy's, from its training demos).
    #[arg(long)]
    pub task: Option<String>,
    /// Seeds of the simulated scenes: one rollout each, e.g. 0..20 or 3,5,8.
    #[arg(long, default_value = "0")]
    pub seeds: String,
    /// Periods (20 Hz) before a rollout is stopped.
    #[arg(long, default_value_t = 1200)]
    pub max_steps: usize,
    /// Actions of each chunk executed (default: the policy's action horizon).
    #[arg(long)]
    pub executed_steps: Option<usize>,
    /// Request the next chunk this many periods before the running one ends (the inference
    /// time it hides; SAIL's 4 + 8 is --executed-steps 12 --request-lead 4).
    #[arg(long, default_value_t = 4)]
    pub request_lead: usize,
    /// With the simulated arm: the periods a chunk takes to arrive (the world waits for it).
    /// Default: this policy's measured chunk latency on this machine at the 20 Hz clock,
    /// rounded up (at least 1; a few chunks timed before the first rollout, with EAG's two
    /// passes where the run guides).
    #[arg(long)]
    pub inference_delay_steps: Option<usize>,
    /// EAG's guidance weight towards the previous chunk's next actions.
    #[arg(long, default_value_t = 0.5)]
    pub guidance: f32,
    /// No conditioning on the previous chunk.
    #[arg(long)]
    pub no_eag: bool,
    /// Action-D: execute every N-th action of each chunk (unguided: EAG needs the previous chunk's
    /// actions at the policy's own rate).
    #[arg(long, default_value_t = 1)]
    pub action_d: usize,
    /// Cross-fade over this many periods from the replaced chunk's actions to the new one's
    /// (0: switch at once).
    #[arg(long, default_value_t = 0)]
    pub blend_steps: usize,
    /// Smooth each chunk's joint targets along time: a local linear fit with Gaussian weights
    /// of this width in periods (0: as sampled).
    #[arg(long, default_value_t = 0.0)]
    pub smooth_sigma: f64,
    /// A Cartesian policy's inverse kinematics: the damping (m) of its damped least-squares
    /// steps from the previous target (at most 20 per period). Near a singularity a larger
    /// value moves the joints less and leaves the hand a little short of its target.
    #[arg(long, default_value_t = crate::policy::deploy::DEFAULT_IK_DAMPING_M)]
    pub ik_damping: f64,
    /// The hand's command: binary (grasp below 35 % of the way from the training actions'
    /// narrowest to widest width, open above 65 %, else keep the last command) or continuous
    /// (the predicted width as the target).
    #[arg(long, default_value = "binary", value_parser = ["binary", "continuous"])]
    pub gripper: String,
    /// Stop when a joint lags its target by more than this (rad).
    #[arg(long, default_value_t = 0.5)]
    pub tracking_stop_rad: f64,
    /// Stop after this many periods without a fresh chunk (0: hold and wait).
    #[arg(long, default_value_t = 0)]
    pub watchdog_stop: usize,
    /// The fake arm: latency per period (ms), jitter (ms), probability a command is lost.
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// The fake arm: joint 1 blocks after N periods / the link fails after N periods.
    #[arg(long)]
    pub stuck_after: Option<usize>,
    #[arg(long)]
    pub unreachable_after: Option<usize>,
    /// libonnxruntime.so (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/ of the checkout).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// ONNX Runtime's intra-op threads (default: every core).
    #[arg(long)]
    pub inference_threads: Option<usize>,
    /// Write every period's measured state and sent target as CSV (one row per period, all
    /// rollouts, with their seed).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// The dataset: MCAP (a file or a directory of them), LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    /// The run directory (run.json, checkpoints/, loss.csv, loss.png, model.bpk).
    #[arg(long)]
    pub out: PathBuf,
    /// paper (the paper's policy, for a GPU) or cpu (small, trains on 2 cores in minutes).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Optimiser steps (default: the preset's: 1000 epochs for paper, 3000 steps for cpu).
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub learning_rate: Option<f64>,
    /// What the network predicts: epsilon (the noise, the paper's) or sample (the clean action
    /// window); default: the preset's.
    #[arg(long, value_parser = ["epsilon", "sample"])]
    pub prediction: Option<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train on the dataset resampled by these labels (a directory of <episode id>.labels.json)
    /// with --rates: VOLT (or SAIL, DemoSpeedup...), every version of every demo.
    #[arg(long, conflicts_with = "uniform")]
    pub labels: Option<PathBuf>,
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    /// Steps over which the rate changes at a label boundary.
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// Train on Demo-D: every demo split into N versions keeping every N-th step.
    #[arg(long)]
    pub uniform: Option<usize>,
    /// Add the simulated scene's initial object poses (from sim.json) to the observation: a
    /// state-only policy cannot find randomised objects from joints alone.
    #[arg(long)]
    pub object_poses: bool,
    /// Add each object's initial position relative to the hand's tool centre point (object −
    /// hand, m) to the observation: the reach as one feature. Implies --object-poses and
    /// --hand-pose.
    #[arg(long)]
    pub object_offsets: bool,
    /// Add the hand's pose (tool centre point position and orientation, by forward kinematics
    /// of the joints) to the observation, as robomimic's low-dimensional observations do.
    #[arg(long)]
    pub hand_pose: bool,
    /// What the policy learns to output: `commanded` (the recorded command that led to each
    /// next kept state; the default when every episode records commands, as simulated demos
    /// do) or `reached` (that state itself, the paper's choice).
    #[arg(long, value_parser = ["commanded", "reached"])]
    pub actions: Option<String>,
    /// relative: the joints' actions are learned as offsets from the latest observed joint
    /// positions (the gripper stays absolute); absolute: as the positions themselves.
    #[arg(long, default_value = "relative", value_parser = ["relative", "absolute"])]
    pub action_frame: String,
    /// joints: the actions are the arm's joint targets (the paper's); cartesian: the hand's
    /// target pose (tool centre point and orientation; relative: its position as an offset from
    /// the observed hand), which `volt deploy` turns into joint targets by inverse kinematics.
    /// Implies --hand-pose.
    #[arg(long, default_value = "joints", value_parser = ["joints", "cartesian"])]
    pub action_space: String,
    /// Train on the episodes of this simulated task only (sim.json names each episode's task).
    #[arg(long)]
    pub task: Option<String>,
    /// Cameras the policy sees, comma-separated (default: every camera with the paper preset,
    /// none with cpu); "none" for none.
    #[arg(long)]
    pub cameras: Option<String>,
    /// Continue from the run's last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Stop after this many steps (checkpointed; continue with --resume): training in slices.
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// The burn device: cpu (flex), wgpu or cuda (built with `--features wgpu|cuda`).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// The engine of the training steps (docs/guide/policy.md, "Training backends").
    #[arg(long, value_enum, default_value_t = TrainBackend::Auto)]
    pub backend: TrainBackend,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// A run directory written by `volt train`.
    pub run: PathBuf,
    /// The ONNX file to write.
    #[arg(long)]
    pub onnx: PathBuf,
    /// Also run the file in ONNX Runtime and compare a whole 10-step chunk with the burn model.
    #[arg(long)]
    pub check: bool,
    /// libonnxruntime.so (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/ of the checkout).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum SimCommand {
    /// Record scripted human-paced demonstrations: one ROS 2 MCAP file per episode, their
    /// ground-truth labels in ground_truth/, and sim.json (task, seed, object layout).
    Demos(SimDemosArgs),
    /// Replay the demos of a `volt sim demos` directory in physics, as recorded or sped up.
    Replay(SimReplayArgs),
    /// Choose per segment the largest rate that still succeeds in replay within the Franka's
    /// limits.
    TuneRates(SimTuneArgs),
    /// Success rates per task at ×1, uniform Demo-D and ground-truth labels, over many seeds.
    Calibrate(SimCalibrateArgs),
}

/// How the simulation runs.
#[derive(Args, Debug, Clone)]
pub struct SimSettings {
    /// Physics steps per second.
    #[arg(long, default_value_t = 1000.0)]
    pub physics_hz: f64,
    /// Rapier solver iterations (substeps) per physics step while anything is in or near
    /// contact (fewer run faster; with 2 or 3 a grasped plug creeps between the pads).
    #[arg(long, default_value_t = volt_core::sim::scene::SimConfig::default().solver_iterations)]
    pub solver_iterations: usize,
    /// Substeps per physics step while the arm moves alone (no object awake, nothing within
    /// contact distance of the hand); equal to --solver-iterations, every step runs alike.
    #[arg(long, default_value_t = volt_core::sim::scene::SimConfig::default().free_space_solver_iterations)]
    pub free_space_solver_iterations: usize,
    /// How 20 Hz targets are filled in at 1 kHz: cubic (Catmull–Rom, one period behind) or
    /// linear.
    #[arg(long, default_value = "cubic")]
    pub interpolation: String,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct SimDemosArgs {
    /// The task: pick-and-place, push-cup, tower-transfer, plug-insertion, table-sorting, or all.
    #[arg(long)]
    pub task: String,
    /// Demonstrations per task.
    #[arg(long, default_value_t = 5)]
    pub n: usize,
    /// The first seed; demo k uses seed S + k (a seed whose demo fails is skipped and said so).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output directory.
    #[arg(long)]
    pub force: bool,
    /// The person's pace (1 = typical; 0.5 = twice as slow).
    #[arg(long, default_value_t = 1.0)]
    pub pace: f64,
    /// The person's wobble and tremor (1 = typical, 0 = none).
    #[arg(long, default_value_t = 1.0)]
    pub noise: f64,
    /// How far (m) each free reach may end off its mark (uniform over a horizontal disc); the
    /// precise approach after it lines the hand up again, so the demos show corrections.
    #[arg(long, default_value_t = 0.0)]
    pub aim_error_m: f64,
    /// Record without the front and wrist cameras (no rendering).
    #[arg(long)]
    pub no_cameras: bool,
    /// mcap (one ROS 2 file per demo) or lerobot (one LeRobot v3.0 dataset, AV1 videos).
    #[arg(long, value_enum, default_value = "mcap")]
    pub format: OutputFormat,
    /// The cameras' image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "192x144", value_parser = parse_size)]
    pub camera_size: (u32, u32),
    #[command(flatten)]
    pub sim: SimSettings,
}

/// `WIDTHxHEIGHT` in pixels.
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text.split_once('x').ok_or_else(|| format!("{text:?}: give WIDTHxHEIGHT, e.g. 192x144"))?;
    let parse = |v: &str| v.trim().parse::<u32>().ok().filter(|n| (16..=4096).contains(n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!("{text:?}: width and height are 16–4096 pixels")),
    }
}

#[derive(Args, Debug)]
pub struct SimSpeedArgs {
    /// Labels directory (or file, for one episode): replay the VOLT resampling with --rates.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Downsampling rate per kind with --labels.
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    /// Steps over which the rate changes at a boundary (with --labels).
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// Demo-D: keep every n-th step everywhere (instead of --labels).
    #[arg(long, value_name = "N", conflicts_with = "labels")]
    pub uniform: Option<usize>,
}

#[derive(Args, Debug)]
pub struct SimReplayArgs {
    /// A `volt sim demos` output directory.
    pub path: PathBuf,
    #[command(flatten)]
    pub speed: SimSpeedArgs,
    /// Write the full report (with every step's tracking error and limit hits) here as JSON.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub sim: SimSettings,
}

#[derive(Args, Debug)]
pub struct SimTuneArgs {
    /// A `volt sim demos` output directory.
    pub path: PathBuf,
    /// The labels whose segments get a rate each (directory, or file for one episode).
    #[arg(long)]
    pub labels: PathBuf,
    /// Candidate rates.
    #[arg(long, default_value = "1.5,2,3,4,5,6")]
    pub candidates: String,
    /// Share of a segment's control ticks the limit shaper may clip beyond the ×1 replay's.
    #[arg(long, default_value_t = 0.05)]
    pub limit_hit_share: f64,
    /// Extra tracking error (mm) a segment may show over the ×1 replay.
    #[arg(long, default_value_t = 10.0)]
    pub tracking_budget_mm: f64,
    /// Write the tuning (per-segment rates and both replays) here as JSON.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimSettings,
}

#[derive(Args, Debug)]
pub struct SimCalibrateArgs {
    /// Tasks to calibrate (comma-separated, or all).
    #[arg(long, default_value = "all")]
    pub tasks: String,
    /// Seeds per task (0, 1, …).
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// Demo-D rate of the uniform replay.
    #[arg(long, default_value_t = 4)]
    pub uniform: usize,
    /// Rates of the ground-truth-label replay.
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    /// Write every run's result here as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimSettings,
}

/// Which engine trains the policy.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainBackend {
    /// A resumed run's own engine; else fused where it applies (the CPU, a model without
    /// cameras), else burn.
    Auto,
    /// The state network's step written out over sgemm (volt-fused): CPU only, no cameras.
    Fused,
    /// burn's autodiff: every model, every --device.
    Burn,
}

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

/// How to read a recording: the control rate, the clock, and which topic is what.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Reading MCAP recordings")]
pub struct RecordingArgs {
    /// The control rate in Hz: MCAP streams are aligned onto it (default 20); for HDF5 it
    /// overrides the file's (robomimic: env_args control_freq, else 20; ALOHA: 50, as ACT
    /// records). LeRobot datasets keep their own fps.
    #[arg(long)]
    pub rate: Option<f64>,
    /// The clock that places messages: the MCAP log time or the header stamps.
    #[arg(long, value_enum, default_value = "log")]
    pub time: TimeBase,
    /// Topic roles instead of the detected ones, e.g.
    /// state=/joint_states,action=/joint_command,gripper=/gripper,camera.top=/cam_high/image_raw/compressed,marker=/episode_start
    /// ("none" turns a role off).
    #[arg(long, value_name = "KEY=TOPIC,...")]
    pub topics: Option<String>,
    /// Camera roles instead of the guessed ones, e.g. top=fixed,hand=wrist.
    #[arg(long, value_name = "NAME=fixed|wrist,...")]
    pub camera_role: Option<String>,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// An .mcap file or a directory of them.
    pub path: PathBuf,
    #[command(flatten)]
    pub recording: RecordingArgs,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Which offset versions of a resampled demo to write.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersionChoice {
    /// Every offset version (Demo-D: n versions at rate n).
    All,
    /// Only version 0.
    First,
}

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// The dataset: MCAP, LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    #[command(flatten)]
    pub lanes: LaneArgs,
    #[command(flatten)]
    pub listen: ListenArgs,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// The editor's lanes over a dataset.
#[derive(Args, Debug, Clone)]
pub struct LaneArgs {
    /// A labels directory to show as a read-only lane, `DIR` (named after it) or `NAME=DIR`;
    /// repeat for more.
    #[arg(long)]
    pub labels: Vec<String>,
    /// Where human labellings are saved (created if missing; earlier versions go to history/).
    #[arg(long, default_value = "human_labels")]
    pub human: PathBuf,
}

/// Where the editor is served.
#[derive(Args, Debug, Clone)]
pub struct ListenArgs {
    /// The built web app (trunk's output).
    #[arg(long, default_value = "dist")]
    pub web: PathBuf,
    /// The address to bind; 127.0.0.1 keeps the server to this machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The port (0: any free one, printed at start).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
}

/// A dataset format.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// ROS 2 MCAP (one file per input file; converted inputs: one file).
    Mcap,
    /// LeRobot v3.0.
    Lerobot,
    /// One robomimic HDF5 file (`<name>.hdf5`).
    Robomimic,
    /// ALOHA HDF5: one `episode_N.hdf5` per output episode.
    Aloha,
}

#[derive(Args, Debug)]
pub struct ResampleArgs {
    /// The dataset: MCAP (a file or a directory of them), LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    /// A labels directory (`<episode id>.labels.json` per episode) or, for a one-episode
    /// dataset, one label file.
    #[arg(long)]
    pub labels: PathBuf,
    /// Downsampling rate per kind, e.g. speed-up=4,maintain-speed=2 (×1 keeps every frame).
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    #[arg(long, value_enum, default_value = "all")]
    pub versions: VersionChoice,
    /// Steps over which the rate changes at a boundary (e.g. 1 gives 4→3→2).
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// The output dataset directory (written whole, or not at all).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    /// Output format (default: the input's).
    #[arg(long, value_enum)]
    pub format: Option<OutputFormat>,
    /// MCAP chunk compression: zstd, lz4 or none (default: the input's).
    #[arg(long)]
    pub compression: Option<String>,
    /// The task description of episodes that have none (MCAP → LeRobot needs one).
    #[arg(long)]
    pub task: Option<String>,
    /// The codec of videos encoded from MCAP images (av1, h264, hevc, vp9).
    #[arg(long, default_value = "av1")]
    pub video_codec: String,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Args, Debug)]
pub struct FramesArgs {
    /// The dataset: an .mcap file or a directory of them.
    pub path: PathBuf,
    /// Episode id or index (needed when the dataset has several).
    #[arg(long)]
    pub episode: Option<String>,
    /// Camera name (default: the first fixed camera).
    #[arg(long)]
    pub camera: Option<String>,
    /// Frames per second to export (default: the episode's rate).
    #[arg(long)]
    pub fps: Option<f64>,
    /// JPEG quality for images that are not JPEG already.
    #[arg(long, default_value_t = 90)]
    pub quality: u8,
    /// The directory to write frame_000000.jpg … and frames.json into.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Subcommand, Debug)]
pub enum LabelsCommand {
    /// Validate a label file or a raw VLM reply; print every repair. Exit 0 if it is clean,
    /// 1 if it needs repairs (see --fix), 2 if it cannot be used.
    Check(CheckArgs),
    /// Print a text timeline of the segments.
    Show(ShowArgs),
    /// Agreement of two labellings (files, or labels directories matched by episode id):
    /// frame accuracy, IoU per kind, boundary distance, switches.
    Compare(CompareArgs),
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The first labelling (file or labels directory), e.g. a human's.
    pub a: PathBuf,
    /// The second labelling (file or labels directory), e.g. the VLM's.
    pub b: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How to read an input that is a raw VLM reply rather than a label file.
#[derive(Args, Debug, Clone)]
pub struct InputArgs {
    /// Frame rate of the episode (needed for a raw reply).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Frame count of the episode (needed for a raw reply).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Frame rate of the video the VLM saw, if its reply gives frame numbers (e.g. 2).
    #[arg(long)]
    pub video_fps: Option<f64>,
    /// Episode id for a raw reply (default: the file name without its extensions).
    #[arg(long)]
    pub episode: Option<String>,
    /// Gaps up to this many seconds are closed silently (raw replies; label files use 0).
    #[arg(long, default_value_t = 0.5)]
    pub gap_tolerance: f64,
    /// Grow maintain-speed segments shorter than this many frames.
    #[arg(long, default_value_t = 0)]
    pub min_maintain: u64,
    /// Start each maintain-speed segment this many frames earlier (slow-down margin).
    #[arg(long, default_value_t = 0)]
    pub slowdown_margin: u64,
}

impl InputArgs {
    pub(crate) fn reply_options(&self) -> Result<ReplyOptions, CliError> {
        if let Some(fps) = self.fps.filter(|f| !(f.is_finite() && *f > 0.0)) {
            return Err(CliError::usage(format!("--fps {fps}: give a positive frame rate, e.g. --fps 20")));
        }
        if self.frames == Some(0) {
            return Err(CliError::usage("--frames 0: an episode has at least one frame"));
        }
        if !(self.gap_tolerance.is_finite() && self.gap_tolerance >= 0.0) {
            return Err(CliError::usage("--gap-tolerance must be a number of seconds ≥ 0"));
        }
        Ok(ReplyOptions {
            fps: self.fps,
            frames: self.frames,
            video_fps: self.video_fps,
            episode: self.episode.clone(),
            normalize: NormalizeOptions {
                gap_tolerance_s: self.gap_tolerance,
                min_maintain_frames: self.min_maintain,
                slowdown_margin_frames: self.slowdown_margin,
            },
        })
    }

    /// Label files are checked strictly, but the repair options still apply to them.
    pub(crate) fn applies_repairs(&self) -> bool {
        self.min_maintain > 0 || self.slowdown_margin > 0
    }
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// A label file (`*.labels.json`), a labels directory, a raw VLM reply, or a saved
    /// chat-completion response.
    pub file: PathBuf,
    #[command(flatten)]
    pub input: InputArgs,
    /// Write the normalised label file here (atomically); for a labels directory, a
    /// directory to write `<episode_id>.labels.json` files into.
    #[arg(long, value_name = "OUT")]
    pub fix: Option<PathBuf>,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ShowArgs {
    pub file: PathBuf,
    #[command(flatten)]
    pub input: InputArgs,
    /// Also print each segment's reasoning.
    #[arg(long)]
    pub reasoning: bool,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The labelling to plan from (label file, or raw reply with --fps and --frames).
    #[arg(long)]
    pub labels: PathBuf,
    /// Downsampling rate per kind, e.g. speed-up=4,maintain-speed=2 (×1 keeps every frame).
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    /// Steps over which the rate changes at a boundary (e.g. 1 gives 4→3→2).
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// Also print every version's source positions.
    #[arg(long)]
    pub index_map: bool,
    #[command(flatten)]
    pub input: InputArgs,
}

/// Which prompt wording to use.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PromptChoice {
    /// The VOLT paper's system and user prompts, word for word (prompts/).
    Paper,
    /// VOLT-rs's own wording of the paper's rules (prompts/volt-rs/).
    VoltRs,
    /// The ablation's goal-only prompt (prompts/simple/).
    Simple,
}

impl PromptChoice {
    /// The embedded prompt set of this name.
    pub fn embedded(self) -> volt_core::prompts::PromptSet {
        match self {
            PromptChoice::Paper => volt_core::prompts::PromptSet::paper(),
            PromptChoice::VoltRs => volt_core::prompts::PromptSet::volt_rs(),
            PromptChoice::Simple => volt_core::prompts::PromptSet::simple(),
        }
    }
}

/// A length of video: seconds (`20`, `19.5`) or `mm:ss.ff` (`00:20.00`).
fn video_length_s(text: &str) -> Result<f64, String> {
    let parsed = volt_core::timecode::parse_timecode(text).map_err(|e| e.to_string())?;
    if parsed.form == volt_core::timecode::TimeForm::FrameNumber {
        return Err(format!("{text:?} is a frame number; give seconds or mm:ss.ff"));
    }
    if !(parsed.value.is_finite() && parsed.value > 0.0) {
        return Err(format!("{text:?}: the video must be longer than zero"));
    }
    Ok(parsed.value)
}

/// How in-context examples are shown.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExamplesChoice {
    /// Each example as a user turn with its video (an mp4 named by the example's "video",
    /// relative to the examples folder) and its JSON answer; examples without one go as text.
    Video,
    /// Each example as a user turn (text) and its JSON answer.
    Text,
    /// No examples.
    None,
}

#[derive(Args, Debug)]
pub struct ExamplesArgs {
    /// The dataset (any kind `volt info` reads).
    pub path: PathBuf,
    /// The labels directory (<episode id>.labels.json); episodes without one are left out.
    #[arg(long)]
    pub labels: PathBuf,
    /// The examples directory to write (<episode id>.json and .mp4).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    /// The camera shown (default: the first fixed one).
    #[arg(long)]
    pub camera: Option<String>,
    /// Frames per second of the video (the labeller's --fps).
    #[arg(long, default_value_t = 2.0)]
    pub fps: f64,
    /// Frames scaled down to at most this many pixels on their longer side.
    #[arg(long, default_value_t = 640)]
    pub max_side: u32,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Args, Debug)]
pub struct PromptArgs {
    /// The task description given to the VLM.
    #[arg(long)]
    pub task: String,
    /// Length of the video, in seconds or as mm:ss.ff (the user prompt says `00:00.00 - <length>`).
    #[arg(long, value_parser = video_length_s)]
    pub video_length: f64,
    #[arg(long, value_enum, default_value = "paper")]
    pub prompt: PromptChoice,
    /// A directory laid out like prompts/ (system.md, user.md, examples/) to use instead.
    #[arg(long, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Examples shown (video and text render the same text; none leaves them out).
    #[arg(long, value_enum, default_value = "video")]
    pub examples: ExamplesChoice,
    /// Print the rendered prompt as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Which AWE algorithm to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaypointMode {
    /// robot-awe's dynamic programme exactly as its `dp_waypoint_selection` computes it
    /// (what SAIL uses), quirks included.
    Reference,
    /// The true minimum number of waypoints within the threshold (dynamic programming).
    Exact,
    /// Add the frame of largest error until every frame is within the threshold.
    Greedy,
}

#[derive(Args, Debug)]
pub struct WaypointsArgs {
    /// The trajectory, one row per frame (.csv, .npy or .json).
    #[arg(long)]
    pub input: PathBuf,
    /// Largest reconstruction error allowed (e.g. 0.005 for end-effector poses).
    #[arg(long)]
    pub threshold: f64,
    #[arg(long, value_enum, default_value = "exact")]
    pub mode: WaypointMode,
    /// Error on the whole row (e.g. joints and gripper); without it rows are
    /// [x, y, z, qx, qy, qz, qw] and rotation error counts too.
    #[arg(long)]
    pub pos_only: bool,
    /// A column (from 0) holding the gripper state: every change forces a waypoint (the frame
    /// before it). It is taken out of the rows in the geometric mode and kept in them with
    /// --pos-only, where the reference mode, like robot-awe, forces nothing.
    #[arg(long, value_name = "K")]
    pub gripper_column: Option<usize>,
}

/// The bundled simulated demos (four tasks with front and wrist cameras).
pub const BUNDLED_DEMOS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/demos/sim");

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A `volt sim demos` directory to run on (default: the bundled demos).
    #[arg(long, conflicts_with = "generate")]
    pub data: Option<PathBuf>,
    /// Record fresh simulated demos instead (see --tasks, --n, --seed).
    #[arg(long)]
    pub generate: bool,
    /// With --generate: the tasks, comma-separated.
    #[arg(long, default_value = "pick-and-place,push-cup,tower-transfer,plug-insertion")]
    pub tasks: String,
    /// With --generate: demos per task.
    #[arg(long, default_value_t = 2)]
    pub n: usize,
    /// With --generate: the first seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A vLLM server (OpenAI-compatible) for the VOLT labeller; repeat for more. Without one
    /// the VLM lane is left out.
    #[arg(long, value_name = "URL")]
    pub endpoint: Vec<String>,
    /// The model the server serves.
    #[arg(long, default_value = "Qwen/Qwen3-VL-32B-Instruct-FP8")]
    pub model: String,
    /// Add DemoSpeedup's lane: train its proxy, a Normal Speed policy (`cpu` preset, the joints
    /// and the hand pose), for this many steps, export it and label with it (queried every 4th
    /// step). 0: left out. The proxy's entropy means something after a few thousand steps
    /// (training runs at 120–160 samples/s per core here: 3000 steps of 64 take 20–27 min);
    /// fewer only show the steps.
    #[arg(long, default_value_t = 0)]
    pub demospeedup_steps: u64,
    /// Rates of the resampling and the replays.
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: String,
    /// Where labels, resampled data, replay reports and report.md go (replaced).
    #[arg(long, default_value = "volt-demo")]
    pub out: PathBuf,
    /// Stop after the report.
    #[arg(long)]
    pub no_serve: bool,
    /// Open the desktop window instead of serving the browser app.
    #[arg(long, conflicts_with = "no_serve")]
    pub desktop: bool,
    #[command(flatten)]
    pub listen: ListenArgs,
}

#[derive(Args, Debug)]
pub struct AppArgs {
    /// A dataset (MCAP, LeRobot, robomimic, ALOHA) to label, or label files and labels
    /// directories to look at without one (each labelling a lane of its episode). None: the
    /// bundled example labelling.
    pub paths: Vec<PathBuf>,
    /// With a dataset: its lanes (`--labels`) and where human labels go (`--human`).
    #[command(flatten)]
    pub lanes: LaneArgs,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// Runs the command line with `args` (including the program name), writing to the given
/// streams; returns the exit status.
pub fn run(args: Vec<String>, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = if e.use_stderr() { write!(err, "{e}") } else { write!(out, "{e}") };
            return code;
        }
    };
    let result = match cli.command {
        Command::Labels(LabelsCommand::Check(args)) => labels::check(&args, out, err),
        Command::Labels(LabelsCommand::Show(args)) => labels::show(&args, out, err),
        Command::Labels(LabelsCommand::Compare(args)) => labels::compare(&args, out, err),
        Command::Plan(args) => plan::run(&args, out, err),
        Command::Prompt(args) => prompt::run(&args, out, err),
        Command::Examples(args) => crate::commands::vlm_label::examples::run(&args, out),
        Command::Waypoints(args) => waypoints::run(&args, out),
        Command::Demo(args) => crate::commands::demo::run(&args, out, err),
        Command::App(args) => crate::desktop::run(&args).map(|()| 0),
        Command::Info(args) => dataset::info(&args, out),
        Command::Resample(args) => resample::run(&args, out, err),
        Command::Frames(args) => dataset::frames(&args, out),
        Command::Label(args) => label::run(&args, out, err),
        Command::Sim(SimCommand::Demos(args)) => sim::demos(&args, out, err),
        Command::Sim(SimCommand::Replay(args)) => sim::replay(&args, out, err),
        Command::Sim(SimCommand::TuneRates(args)) => sim::tune_rates(&args, out, err),
        Command::Sim(SimCommand::Calibrate(args)) => sim::calibrate(&args, out, err),
        Command::Serve(args) => serve::run(&args, out),
        Command::Train(args) => crate::commands::train::train(&args, out, err),
        Command::Export(args) => crate::commands::train::export(&args, out),
        Command::Deploy(args) => crate::commands::deploy::run(&args, out),
        Command::Bench(BenchCommand::Inference(args)) => crate::commands::bench::inference(&args, out),
        Command::Bench(BenchCommand::Policies(args)) => crate::commands::bench_policies::policies(&args, out, err),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            2
        }
    }
}
