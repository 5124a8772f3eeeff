//! `volt sim`: the rapier tabletop of volt-core driven from the command line — recording
//! demos into datasets, replaying a demo directory (as recorded, Demo-D, or resampled by
//! labels), tuning per-segment rates, and the calibration table over many seeds.
//!
//! A demo directory holds one ROS 2 MCAP file per episode (`<task>-<seed>.mcap`: joint states
//! with the gripper width, the commanded targets, the `front` and `wrist` cameras rendered
//! offscreen as JPEG), `ground_truth/<id>.labels.json` and
//! `sim.json` (the simulator settings and each episode's task, seed and object layout).

use clap::Args;
use volt_core::sim::demonstrator::DemoConfig;
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::TaskKind;
use volt_core::sim::tune::TuneOptions;
use volt_datasets::resample_write::OutputFormat;
use volt_sim::calibrate::{calibrate as run_calibration, CalibrateSpec};
use volt_sim::demos::{record_demos, DemoFormat, DemosSpec};
use volt_sim::replay::{replay_demos, tune_demo_rates, ReplaySpec, ReplaySpeed, TuneSpec};

use super::prelude::*;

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
    pub rates: Rates,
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
    pub rates: Rates,
    /// Write every run's result here as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimSettings,
}

impl SimSettings {
    fn config(&self) -> Result<SimConfig, CliError> {
        let interpolation = self.interpolation.parse().map_err(|e| CliError::usage(format!("--interpolation: {e}")))?;
        if !(self.physics_hz.is_finite() && self.physics_hz >= 1000.0) {
            return Err(CliError::usage(format!(
                "--physics-hz {}: the physics must run at least at the 1 kHz control rate",
                self.physics_hz
            )));
        }
        if self.solver_iterations == 0 || self.free_space_solver_iterations == 0 {
            return Err(CliError::usage("--solver-iterations and --free-space-solver-iterations: give at least 1"));
        }
        let mut config = SimConfig {
            physics_hz: self.physics_hz,
            solver_iterations: self.solver_iterations,
            free_space_solver_iterations: self.free_space_solver_iterations,
            ..Default::default()
        };
        config.control.interpolation = interpolation;
        Ok(config)
    }

    fn threads(&self) -> usize {
        self.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1)
    }
}

fn parse_tasks(text: &str) -> Result<Vec<TaskKind>, CliError> {
    if text == "all" {
        return Ok(TaskKind::ALL.to_vec());
    }
    text.split(',').map(|t| t.trim().parse().map_err(|e| CliError::usage(format!("--task: {e}")))).collect()
}

/// `volt sim demos`.
pub(crate) fn demos(args: &SimDemosArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    if args.n == 0 {
        return Err(CliError::usage("--n 0: ask for at least one demo"));
    }
    let format = match args.format {
        OutputFormat::Mcap => DemoFormat::Mcap,
        OutputFormat::Lerobot => DemoFormat::LeRobot,
        other => {
            return Err(CliError::usage(format!(
                "--format {other:?}: demos are written as MCAP or LeRobot; convert them with `volt resample DIR --labels DIR/ground_truth --rates speed-up=1,maintain-speed=1 --format robomimic|aloha`"
            )))
        }
    };
    let spec = DemosSpec {
        tasks: parse_tasks(&args.task)?,
        demos_per_task: args.n,
        first_seed: args.seed,
        out: args.out.clone(),
        force: args.force,
        demonstrator: DemoConfig {
            pace: args.pace,
            noise: args.noise,
            aim_error_m: args.aim_error_m,
            ..Default::default()
        },
        camera_size_px: (!args.no_cameras).then_some(args.camera_size),
        format,
        sim: args.sim.config()?,
        threads: args.sim.threads(),
    };
    record_demos(&spec, out, err)?;
    Ok(0)
}

/// `volt sim replay`.
pub(crate) fn replay(args: &SimReplayArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let speed = match (&args.speed.labels, args.speed.uniform) {
        (Some(labels), _) => {
            ReplaySpeed::Labels { labels: labels.clone(), rates: args.speed.rates, ramp_steps: args.speed.ramp }
        }
        (None, Some(0)) => return Err(CliError::usage("--uniform 0: keep every n-th step with n ≥ 1")),
        (None, Some(n)) => ReplaySpeed::Uniform(n),
        (None, None) => ReplaySpeed::Recorded,
    };
    let sim = args.sim.config()?;
    let spec =
        ReplaySpec { path: args.path.clone(), speed, report: args.report.clone(), sim, threads: args.sim.threads() };
    let summary = replay_demos(&spec, err)?;
    if args.json {
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&summary.to_json()).expect("JSON"));
    } else {
        let _ = write!(out, "{}", summary.table());
    }
    Ok(0)
}

/// `volt sim tune-rates`.
pub(crate) fn tune_rates(args: &SimTuneArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let sim = args.sim.config()?;
    let candidates: Vec<f64> = args
        .candidates
        .split(',')
        .map(|c| c.trim().parse::<f64>().ok().filter(|r| r.is_finite() && *r >= 1.0))
        .collect::<Option<_>>()
        .ok_or_else(|| {
            CliError::usage(format!(
                "--candidates {}: give rates ≥ 1 separated by commas, e.g. 1.5,2,3,4",
                args.candidates
            ))
        })?;
    if !(0.0..=1.0).contains(&args.limit_hit_share) || !(0.0..=f64::MAX).contains(&args.tracking_budget_mm) {
        return Err(CliError::usage("--limit-hit-share must lie in [0, 1] and --tracking-budget-mm be ≥ 0"));
    }
    let options =
        TuneOptions { candidates, limit_hit_share: args.limit_hit_share, tracking_budget_mm: args.tracking_budget_mm };
    let spec = TuneSpec {
        path: args.path.clone(),
        labels: args.labels.clone(),
        options,
        out: args.out.clone(),
        sim,
        threads: args.sim.threads(),
    };
    tune_demo_rates(&spec, out, err)?;
    Ok(0)
}

/// `volt sim calibrate`.
pub(crate) fn calibrate(args: &SimCalibrateArgs, out: &mut dyn Write, _err: &mut dyn Write) -> Result<i32, CliError> {
    let sim = args.sim.config()?;
    let tasks = parse_tasks(&args.tasks)?;
    if args.uniform == 0 || args.seeds == 0 {
        return Err(CliError::usage("--uniform and --seeds must be at least 1"));
    }
    let spec = CalibrateSpec {
        tasks,
        seeds_per_task: args.seeds,
        uniform: args.uniform,
        rates: args.rates,
        json: args.json.clone(),
        sim,
        threads: args.sim.threads(),
    };
    let failures = run_calibration(&spec, out)?;
    Ok(if failures == 0 { 0 } else { 1 })
}
