//! `volt sim`: the rapier tabletop of volt-core driven from the command line — recording
//! demos into datasets, replaying a demo directory (as recorded, Demo-D, or resampled by
//! labels), tuning per-segment rates, and the calibration table over many seeds.
//!
//! A demo directory holds one ROS 2 MCAP file per episode (`<task>-<seed>.mcap`: joint states
//! with the gripper width, the commanded targets, the `front` and `wrist` cameras rendered
//! offscreen as JPEG), `ground_truth/<id>.labels.json` and
//! `sim.json` (the simulator settings and each episode's task, seed and object layout).

use clap::Args;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;
use volt_core::episode::Episode;
use volt_core::resample::speedup::Speedup;
use volt_core::sim::demonstrator::{demonstrate, Demo, DemoConfig};
use volt_core::sim::replay::{replay_sped_up, ReplayReport};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::{Layout, TaskKind};
use volt_core::sim::tune::{tune_rates as tune, TuneOptions};

use super::prelude::*;
use super::resample::labels_for;
use super::resample::OutputFormat;
use volt_core::episode::Camera;
use volt_core::resample::demo_d;
use volt_core::robot::{hand_pose, JOINTS};
use volt_core::sim::view::{arm_primitives, default_cameras, table_primitives, view_projection, CameraSpec};
use volt_datasets::frames::FrameSource;
use volt_datasets::lerobot_write::{self, LeRobotOutput, Source};
use volt_datasets::mcap_export::{self, ExportEpisode};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::sim_dir::{read_demo_dir, DemoDir, GROUND_TRUTH_DIR, SIM_FILE};
use volt_datasets::DatasetError;
use volt_render::offscreen::Offscreen;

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

/// Runs `job` on every item on `threads` threads, keeping the input order.
fn parallel<T: Sync, R: Send>(items: &[T], threads: usize, bar: &ProgressBar, job: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.min(items.len()).max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let result = job(item);
                results.lock().expect("no worker panicked")[i] = Some(result);
                bar.inc(1);
            });
        }
    });
    results.into_inner().expect("no worker panicked").into_iter().map(|r| r.expect("every item ran")).collect()
}

fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!("{{bar:30}} {{pos}}/{{len}} {what} ({{elapsed}}, {{eta}} left)"))
            .expect("a valid template"),
    );
    bar
}

fn parse_tasks(text: &str) -> Result<Vec<TaskKind>, CliError> {
    if text == "all" {
        return Ok(TaskKind::ALL.to_vec());
    }
    text.split(',').map(|t| t.trim().parse().map_err(|e| CliError::usage(format!("--task: {e}")))).collect()
}

/// `volt sim demos`.
pub(crate) fn demos(args: &SimDemosArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let tasks = parse_tasks(&args.task)?;
    let sim = args.sim.config()?;
    if args.n == 0 {
        return Err(CliError::usage("--n 0: ask for at least one demo"));
    }
    let demo_config =
        DemoConfig { pace: args.pace, noise: args.noise, aim_error_m: args.aim_error_m, ..Default::default() };
    let lerobot = match args.format {
        OutputFormat::Mcap => false,
        OutputFormat::Lerobot => true,
        other => {
            return Err(CliError::usage(format!(
                "--format {other:?}: demos are written as MCAP or LeRobot; convert them with `volt resample DIR --labels DIR/ground_truth --rates speed-up=1,maintain-speed=1 --format robomimic|aloha`"
            )))
        }
    };
    let cameras = if args.no_cameras { Vec::new() } else { default_cameras(args.camera_size.0, args.camera_size.1) };
    let mut offscreen = match cameras.first() {
        Some(c) => Some(Offscreen::new(c.width_px, c.height_px)?),
        None => None,
    };
    let output = OutputDir::create(&args.out, args.force)?;
    std::fs::create_dir_all(output.path().join(GROUND_TRUTH_DIR))
        .map_err(|e| CliError::file(output.path(), format!("cannot create {GROUND_TRUTH_DIR}/: {e}")))?;
    let created_at = now();
    let mut episodes = Vec::new();
    let mut skipped = Vec::new();
    // LeRobot output: the demos and their frames, written together at the end.
    let mut rendered: Vec<(Demo, Vec<Vec<Vec<u8>>>)> = Vec::new();
    for task in tasks {
        // Seeds in rounds of n until n demos succeeded (at most 3n seeds).
        let mut kept: Vec<Demo> = Vec::new();
        let mut next_seed = args.seed;
        while kept.len() < args.n && next_seed < args.seed + 3 * args.n as u64 {
            let seeds: Vec<u64> = (next_seed..next_seed + (args.n - kept.len()) as u64).collect();
            next_seed += seeds.len() as u64;
            let bar = progress(seeds.len(), &format!("{} demos", task.name()));
            let results = parallel(&seeds, args.sim.threads(), &bar, |&seed| {
                demonstrate(task, seed, &sim, &demo_config, &created_at)
            });
            bar.finish_and_clear();
            for (seed, result) in seeds.iter().zip(results) {
                let demo = result.map_err(|e| CliError::usage(format!("{} seed {seed}: {e}", task.name())))?;
                if demo.outcome.success {
                    kept.push(demo);
                } else {
                    let _ = writeln!(
                        err,
                        "note: {} seed {seed}: the demonstrator failed ({}); skipped",
                        task.name(),
                        demo.outcome.detail
                    );
                    skipped.push(json!({"task": task.name(), "seed": seed, "detail": demo.outcome.detail}));
                }
            }
        }
        for demo in kept {
            let jpegs = match &mut offscreen {
                Some(offscreen) => render_demo(&demo, &cameras, offscreen)?,
                None => Vec::new(),
            };
            // In a LeRobot dataset the episodes are episode_000000, …: the ground truth and
            // sim.json use those ids, and say which demo each one is.
            let id = if lerobot { format!("episode_{:06}", rendered.len()) } else { demo.episode.id.clone() };
            let mut ground_truth = demo.ground_truth.clone();
            ground_truth.episode_id = id.clone();
            let name = labels_file_name(&id).map_err(|e| CliError::file(output.path(), e))?;
            write_atomic(&output.path().join(GROUND_TRUTH_DIR).join(name), ground_truth.to_json().as_bytes())?;
            let _ = writeln!(
                out,
                "{}: {} frames, {:.1} s, {} ground-truth segments",
                demo.episode.id,
                demo.episode.frame_count(),
                demo.episode.frame_count() as f64 / demo.episode.fps,
                demo.ground_truth.segments.len()
            );
            episodes.push(json!({
                "id": id,
                "demo": demo.episode.id,
                "task": demo.layout.task,
                "seed": demo.layout.seed,
                "frames": demo.episode.frame_count(),
                "layout": demo.layout,
                "outcome": demo.outcome,
            }));
            if lerobot {
                rendered.push((demo, jpegs));
            } else {
                write_demo(output.path(), &demo, &cameras, jpegs)?;
            }
        }
    }
    if lerobot {
        write_lerobot_demos(output.path(), &rendered, &cameras)?;
    }
    let sim_json = json!({
        "generator": concat!("volt-rs ", env!("CARGO_PKG_VERSION")),
        "created_at": created_at,
        "sim": sim,
        "demonstrator": demo_config,
        "cameras": cameras,
        "renderer": offscreen.as_ref().map(|o| o.adapter.clone()),
        "episodes": episodes,
        "skipped": skipped,
    });
    write_json_atomic(&output.path().join(SIM_FILE), &sim_json)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{} demos in {}", episodes.len(), target.display());
    Ok(0)
}

/// Every camera's view of every frame of a demo, as JPEG.
fn render_demo(demo: &Demo, cameras: &[CameraSpec], offscreen: &mut Offscreen) -> Result<Vec<Vec<Vec<u8>>>, CliError> {
    let state = &demo.episode.state;
    let mut jpegs = vec![Vec::with_capacity(state.rows()); cameras.len()];
    for (frame, poses) in demo.object_poses.iter().enumerate() {
        let row = state.row(frame);
        let q: [f64; JOINTS] = row[..JOINTS].try_into().expect("sim states start with the 7 joints");
        let mut primitives = table_primitives(&demo.layout, poses);
        primitives.extend(arm_primitives(&q, row[JOINTS]));
        let tcp = hand_pose(&q);
        for (camera, out) in cameras.iter().zip(&mut jpegs) {
            let jpeg = offscreen
                .render_jpeg(&primitives, &view_projection(camera, &tcp))
                .map_err(|e| CliError::usage(format!("{}: {e}", demo.episode.id)))?;
            out.push(jpeg);
        }
    }
    Ok(jpegs)
}

fn write_demo(dir: &Path, demo: &Demo, cameras: &[CameraSpec], jpegs: Vec<Vec<Vec<u8>>>) -> Result<(), CliError> {
    let id = &demo.episode.id;
    let mut metadata = BTreeMap::new();
    metadata.insert(
        "sim".to_string(),
        json!({"task": demo.layout.task, "seed": demo.layout.seed, "cameras": cameras}).to_string(),
    );
    metadata.insert("task".to_string(), demo.episode.task.clone());
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let export = ExportEpisode { episode: demo.episode.clone(), labels: None, jpegs };
    mcap_export::write(
        &dir.join(format!("{id}.mcap")),
        std::iter::once(Ok(export)),
        &names,
        Some(mcap::Compression::Zstd),
        false,
        metadata,
    )?;
    Ok(())
}

/// Rendered demos as a frame source: each camera's JPEG frames, decoded on request.
struct RenderedFrames<'a> {
    demos: &'a [(Demo, Vec<Vec<Vec<u8>>>)],
    cameras: &'a [CameraSpec],
    dir: &'a Path,
}

impl FrameSource for RenderedFrames<'_> {
    fn rgb_frames(&self, episode: usize, camera: &str, picks: &[usize]) -> Result<Vec<image::RgbImage>, DatasetError> {
        let k = self.cameras.iter().position(|c| c.name == camera).expect("camera names come from the episode");
        let frames = &self.demos[episode].1[k];
        picks
            .iter()
            .map(|&f| {
                image::load_from_memory_with_format(&frames[f], image::ImageFormat::Jpeg)
                    .map(|i| i.to_rgb8())
                    .map_err(|e| DatasetError::file(self.dir, format!("camera {camera} frame {f}: {e}")))
            })
            .collect()
    }

    fn path_of(&self, _episode: usize) -> std::path::PathBuf {
        self.dir.to_path_buf()
    }
}

/// The demos as one LeRobot v3.0 dataset (AV1 videos of both cameras): `action` is the state
/// at the next frame, the commanded targets are `volt.commanded_action`.
fn write_lerobot_demos(
    dir: &Path,
    demos: &[(Demo, Vec<Vec<Vec<u8>>>)],
    cameras: &[CameraSpec],
) -> Result<(), CliError> {
    // The episodes with their cameras (the frames come from the rendered JPEGs).
    let episodes: Vec<Episode> = demos
        .iter()
        .map(|(demo, _)| {
            let mut episode = demo.episode.clone();
            episode.cameras = cameras
                .iter()
                .map(|c| Camera {
                    name: c.name.clone(),
                    role: c.role,
                    frames: vec![String::new(); episode.frame_count()],
                })
                .collect();
            episode
        })
        .collect();
    let outputs: Vec<LeRobotOutput> = episodes
        .iter()
        .enumerate()
        .map(|(k, episode)| {
            let identity = demo_d(episode.frame_count() as u64, 1, episode.fps).map_err(CliError::usage)?;
            let resampled = episode.resampled(&identity.versions[0]);
            Ok(LeRobotOutput { source: episode, videos: None, extras: None, number: k, resampled, labels: None })
        })
        .collect::<Result<_, CliError>>()?;
    let frames = RenderedFrames { demos, cameras, dir };
    let source = Source::Frames { frames: &frames, codec: "av1".into() };
    let meta = json!({"action": super::dataset::ACTION_MEANING, "source": "volt sim demos"});
    lerobot_write::write(&source, &outputs, dir, meta)?;
    Ok(())
}

/// Warns on `err` when a demo directory's `sim.json` recorded other simulation settings than
/// the ones this replay runs (demos of an older `volt sim demos`, or other flags): the replay
/// then runs other physics than the recording, and may not reproduce it.
fn warn_if_recorded_otherwise(path: &Path, dir: &DemoDir, sim: &SimConfig, err: &mut dyn Write) {
    let current = serde_json::to_value(sim).expect("the settings serialise");
    let differing: Vec<String> = current
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(key, now)| match dir.recorded_settings.get(key.as_str()) {
            Some(then) if then == now => None,
            then => {
                Some(format!("{key} {now} (recorded: {})", then.map_or("not recorded".to_string(), Value::to_string)))
            }
        })
        .collect();
    if !differing.is_empty() {
        let _ = writeln!(
            err,
            "warning: {}: the demos were recorded with other simulation settings than this replay uses: {}",
            path.join(SIM_FILE).display(),
            differing.join(", ")
        );
    }
}

/// How one episode is replayed.
enum ReplayPlan {
    Recorded,
    Uniform(usize),
    Labelled(Labels),
}

/// The replay plan of each episode.
fn replay_plans(args: &SimSpeedArgs, episodes: &[(Episode, Layout)]) -> Result<Vec<ReplayPlan>, CliError> {
    episodes
        .iter()
        .map(|(episode, _)| match (&args.labels, args.uniform) {
            (Some(dir), _) => Ok(ReplayPlan::Labelled(labels_for(dir, episode, episodes.len() == 1)?)),
            (None, Some(n)) if n >= 1 => Ok(ReplayPlan::Uniform(n)),
            (None, Some(_)) => Err(CliError::usage("--uniform 0: keep every n-th step with n ≥ 1")),
            (None, None) => Ok(ReplayPlan::Recorded),
        })
        .collect()
}

fn summary_row(id: &str, r: &ReplayReport) -> Value {
    json!({
        "episode": id,
        "success": r.success,
        "detail": r.detail,
        "failure": r.failure,
        "duration_s": r.duration_s,
        "completion_time_s": r.completion_time_s,
        "tcp_error_mean_mm": r.tcp_error_mean_mm,
        "tcp_error_max_mm": r.tcp_error_max_mm,
        "limit_hits": r.limit_hits_total,
        "clamped_targets": r.clamped_targets.iter().sum::<u64>(),
        "disturbance_mm": r.disturbance_mm,
    })
}

/// `volt sim replay`.
pub(crate) fn replay(args: &SimReplayArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let sim = args.sim.config()?;
    let dir = read_demo_dir(&args.path)?;
    warn_if_recorded_otherwise(&args.path, &dir, &sim, err);
    let rates = args.speed.rates;
    let plans = replay_plans(&args.speed, &dir.episodes)?;
    let jobs: Vec<usize> = (0..dir.episodes.len()).collect();
    let bar = progress(jobs.len(), "replays");
    let results = parallel(&jobs, args.sim.threads(), &bar, |&i| {
        let (episode, layout) = &dir.episodes[i];
        let speedup = match &plans[i] {
            ReplayPlan::Labelled(labels) => Speedup::Labels(labels, rates, args.speed.ramp),
            ReplayPlan::Uniform(n) => Speedup::Uniform(*n),
            ReplayPlan::Recorded => Speedup::Original,
        };
        replay_sped_up(layout, episode, &speedup, &sim)
    });
    bar.finish_and_clear();
    let mut rows = Vec::new();
    let mut full = Vec::new();
    for ((episode, _), result) in dir.episodes.iter().zip(results) {
        let report = result.map_err(|e| CliError::file(&args.path, format!("episode {}: {e}", episode.id)))?;
        rows.push(summary_row(&episode.id, &report));
        full.push(json!({"episode": episode.id, "source_duration_s": episode.frame_count() as f64 / episode.fps, "report": report}));
    }
    let successes = rows.iter().filter(|r| r["success"] == true).count();
    if let Some(path) = &args.report {
        write_json_atomic(path, &json!({"replays": full}))?;
    }
    if args.json {
        let _ = writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&json!({"replays": rows, "successes": successes})).expect("JSON")
        );
        return Ok(0);
    }
    let _ = writeln!(
        out,
        "{:<24} {:>7} {:>9} {:>9} {:>9} {:>9} {:>7}  detail",
        "episode", "success", "duration", "done at", "tcp mean", "tcp max", "hits"
    );
    for row in &rows {
        let _ = writeln!(
            out,
            "{:<24} {:>7} {:>8.1}s {:>9} {:>7.1}mm {:>7.1}mm {:>7}  {}",
            row["episode"].as_str().unwrap_or(""),
            if row["success"] == true { "yes" } else { "no" },
            row["duration_s"].as_f64().unwrap_or(0.0),
            row["completion_time_s"].as_f64().map_or("-".to_string(), |t| format!("{t:.1}s")),
            row["tcp_error_mean_mm"].as_f64().unwrap_or(0.0),
            row["tcp_error_max_mm"].as_f64().unwrap_or(0.0),
            row["limit_hits"],
            row["detail"].as_str().unwrap_or(""),
        );
    }
    let _ = writeln!(out, "{successes} of {} succeeded", rows.len());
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
    let dir = read_demo_dir(&args.path)?;
    warn_if_recorded_otherwise(&args.path, &dir, &sim, err);
    let labels: Vec<Labels> = dir
        .episodes
        .iter()
        .map(|(e, _)| labels_for(&args.labels, e, dir.episodes.len() == 1))
        .collect::<Result<_, _>>()?;
    let jobs: Vec<usize> = (0..dir.episodes.len()).collect();
    let bar = progress(jobs.len(), "episodes tuned");
    let results = parallel(&jobs, args.sim.threads(), &bar, |&i| {
        let (episode, layout) = &dir.episodes[i];
        tune(layout, episode, &labels[i], &sim, &options)
    });
    bar.finish_and_clear();
    let mut tunings = Vec::new();
    for ((episode, _), result) in dir.episodes.iter().zip(results) {
        let tuning = result.map_err(|e| CliError::file(&args.path, format!("episode {}: {e}", episode.id)))?;
        let _ = writeln!(out, "{}: ×{:.2} overall ({} replays)", episode.id, tuning.speedup, tuning.replays);
        for s in &tuning.segments {
            let _ = writeln!(
                out,
                "  {:>5}–{:<5} {:<15} ×{:<4} {}",
                s.start_frame,
                s.end_frame,
                s.kind.as_str(),
                s.rate,
                s.subtask
            );
        }
        tunings.push(tuning);
    }
    if let Some(path) = &args.out {
        write_json_atomic(path, &json!({"options": options, "tunings": tunings}))?;
    }
    Ok(0)
}

/// One calibration run's results.
struct CalibrationRun {
    task: TaskKind,
    seed: u64,
    demo_ok: bool,
    reports: Result<[ReplayReport; 4], String>,
    source_duration_s: f64,
}

/// `volt sim calibrate`.
pub(crate) fn calibrate(args: &SimCalibrateArgs, out: &mut dyn Write, _err: &mut dyn Write) -> Result<i32, CliError> {
    let sim = args.sim.config()?;
    let tasks = parse_tasks(&args.tasks)?;
    let rates = args.rates;
    if args.uniform == 0 || args.seeds == 0 {
        return Err(CliError::usage("--uniform and --seeds must be at least 1"));
    }
    let jobs: Vec<(TaskKind, u64)> = tasks.iter().flat_map(|&t| (0..args.seeds).map(move |s| (t, s))).collect();
    let created_at = now();
    let bar = progress(jobs.len(), "demos recorded and replayed four ways");
    let runs = parallel(&jobs, args.sim.threads(), &bar, |&(task, seed)| {
        let demo = match demonstrate(task, seed, &sim, &DemoConfig::default(), &created_at) {
            Ok(demo) => demo,
            Err(e) => {
                return CalibrationRun {
                    task,
                    seed,
                    demo_ok: false,
                    reports: Err(e.to_string()),
                    source_duration_s: 0.0,
                }
            }
        };
        let replays = [
            Speedup::Original,
            Speedup::Uniform(args.uniform),
            Speedup::Labels(&demo.ground_truth, rates, 0),
            Speedup::Labels(&demo.ground_truth, task.paper_rates(), 0),
        ]
        .map(|s| replay_sped_up(&demo.layout, &demo.episode, &s, &sim));
        let reports = match replays {
            [Ok(a), Ok(b), Ok(c), Ok(d)] => Ok([a, b, c, d]),
            all => Err(all.into_iter().filter_map(|r| r.err()).map(|e| e.to_string()).collect::<Vec<_>>().join("; ")),
        };
        CalibrationRun {
            task,
            seed,
            demo_ok: demo.outcome.success,
            reports,
            source_duration_s: demo.episode.frame_count() as f64 / demo.episode.fps,
        }
    });
    bar.finish_and_clear();
    let columns = [
        "×1",
        &format!("Demo-D ×{}", args.uniform),
        &format!("truth {}/{}", rates.speed_up, rates.maintain_speed),
        "truth, paper's",
    ];
    let _ = writeln!(
        out,
        "{} seeds per task; success rate (mean replayed duration); truth: ground-truth labels at those rates",
        args.seeds
    );
    let _ = writeln!(
        out,
        "{:<16} {:>8} {:>16} {:>16} {:>16} {:>16}",
        "task", "demo ok", columns[0], columns[1], columns[2], columns[3]
    );
    let mut table = Vec::new();
    for &task in &tasks {
        let mine: Vec<&CalibrationRun> = runs.iter().filter(|r| r.task == task).collect();
        let demos_ok = mine.iter().filter(|r| r.demo_ok).count();
        let mut cells = Vec::new();
        let mut entry = json!({"task": task.name(), "seeds": mine.len(), "demos_ok": demos_ok});
        for (k, name) in ["x1", "demo_d", "ground_truth", "ground_truth_paper_rates"].iter().enumerate() {
            let reports: Vec<&ReplayReport> =
                mine.iter().filter_map(|r| r.reports.as_ref().ok().map(|rs| &rs[k])).collect();
            let ok = reports.iter().filter(|r| r.success).count();
            let mean_duration = reports.iter().map(|r| r.duration_s).sum::<f64>() / reports.len().max(1) as f64;
            cells.push(format!("{:>5.0}% ({:>4.1}s)", 100.0 * ok as f64 / mine.len() as f64, mean_duration));
            entry[*name] = json!({"success_rate": ok as f64 / mine.len() as f64, "mean_duration_s": mean_duration});
        }
        let source = mine.iter().map(|r| r.source_duration_s).sum::<f64>() / mine.len().max(1) as f64;
        entry["mean_source_duration_s"] = json!(source);
        entry["paper_rates"] = json!(task.paper_rates());
        let _ = writeln!(
            out,
            "{:<16} {:>7.0}% {:>16} {:>16} {:>16} {:>16}",
            task.name(),
            100.0 * demos_ok as f64 / mine.len() as f64,
            cells[0],
            cells[1],
            cells[2],
            cells[3]
        );
        table.push(entry);
    }
    let failures: Vec<String> = runs
        .iter()
        .filter_map(|r| r.reports.as_ref().err().map(|e| format!("{} seed {}: {e}", r.task.name(), r.seed)))
        .collect();
    for failure in &failures {
        let _ = writeln!(out, "error: {failure}");
    }
    if let Some(path) = &args.json {
        let per_run: Vec<Value> = runs
            .iter()
            .map(|r| {
                let reports = r.reports.as_ref().map(|rs| rs.iter().map(|x| summary_row(&format!("{}-{:04}", r.task.name(), r.seed), x)).collect::<Vec<_>>());
                json!({"task": r.task.name(), "seed": r.seed, "demo_ok": r.demo_ok, "replays": reports.as_ref().ok(), "error": reports.err()})
            })
            .collect();
        write_json_atomic(
            path,
            &json!({"sim": sim, "uniform": args.uniform, "rates": args.rates.to_string(), "tasks": table, "runs": per_run}),
        )?;
    }
    Ok(if failures.is_empty() { 0 } else { 1 })
}
