//! `volt deploy`: an exported policy in ONNX Runtime driving the simulated Franka (one rollout
//! per seeded scene, judged by the task's success predicate), the fake arm, or the real one.

use clap::Args;
use volt_core::robot::JOINTS;
use volt_core::sim::demonstrator::start_configuration;
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::{layout, TaskKind};

use super::bench::chunk_latencies;
use super::prelude::*;
use volt_policy::data::object_features;
use volt_policy::deploy::{
    delay_steps, run as deploy_run, Clock, DeployOptions, DeployReport, GripperCommand, Observe, IK_MISS_REPORTED_M,
    TRACKING_ERROR_STOP, TRACKING_STOP_FAILURE,
};
use volt_policy::onnx_runtime::{default_threads, find_library, OnnxPolicy};
use volt_policy::robots::{FakeArmConfig, FakeRobot, SimCameras, SimRobot};
use volt_policy::{percentiles, ActionSpace};
use volt_render::offscreen::Offscreen;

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
    #[arg(long, default_value_t = volt_policy::deploy::DEFAULT_IK_DAMPING_M)]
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

/// Seeds written as `N`, `A..B` (B excluded) or `A,B,C`.
pub(crate) fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("\"{text}\": give a seed, a range A..B or a list A,B,C");
    if let Some((a, b)) = text.split_once("..") {
        let (a, b): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if b <= a {
            return Err(bad());
        }
        if b - a > MAX_SEEDS {
            return Err(format!("\"{text}\": at most {MAX_SEEDS} rollouts at once"));
        }
        return Ok((a..b).collect());
    }
    text.split(',').map(|s| s.trim().parse().map_err(|_| bad())).collect()
}

/// The most rollouts one `--seeds` may ask for.
const MAX_SEEDS: u64 = 100_000;

/// Refuses numeric flags that would silently disable a safety check or make no sense (NaN,
/// negative, out of range), and a `--trace` folder that does not exist, before any rollout.
fn check_flags(args: &DeployArgs) -> Result<(), CliError> {
    let finite_at_least = |flag: &str, value: f64, low: f64, what: &str| {
        if value.is_finite() && value >= low {
            Ok(())
        } else {
            Err(CliError::usage(format!("--{flag} {value}: give {what}")))
        }
    };
    if !(args.tracking_stop_rad.is_finite() && args.tracking_stop_rad > 0.0) {
        return Err(CliError::usage(format!(
            "--tracking-stop-rad {}: give a finite angle above 0 (default 0.5); the tracking-error stop cannot be switched off",
            args.tracking_stop_rad
        )));
    }
    finite_at_least("ik-damping", args.ik_damping, 0.0, "a finite damping of 0 m or more (default 0.05)")?;
    finite_at_least("smooth-sigma", args.smooth_sigma, 0.0, "a width of 0 periods or more (0: as sampled)")?;
    finite_at_least("guidance", f64::from(args.guidance), 0.0, "a finite weight of 0 or more (or --no-eag)")?;
    finite_at_least("latency-ms", args.latency_ms, 0.0, "a latency of 0 ms or more")?;
    finite_at_least("jitter-ms", args.jitter_ms, 0.0, "a jitter of 0 ms or more")?;
    if !(0.0..=1.0).contains(&args.drop) {
        return Err(CliError::usage(format!("--drop {}: give a probability from 0 to 1", args.drop)));
    }
    if let Some(path) = &args.trace {
        volt_files::output::output_folder(path).map_err(|e| CliError::usage(format!("--trace {e}")))?;
    }
    Ok(())
}

/// Deploy settings from the command line, for a policy's spec.
fn options(args: &DeployArgs, policy: &OnnxPolicy) -> DeployOptions {
    let mut options = DeployOptions::for_spec(&policy.spec);
    if let Some(k) = args.executed_steps {
        options.executed_steps = k.max(1);
    }
    options.request_lead = args.request_lead;
    options.guidance_weight = (!args.no_eag).then_some(args.guidance);
    options.action_d = args.action_d.max(1);
    options.blend_steps = args.blend_steps;
    options.smooth_sigma_steps = args.smooth_sigma;
    options.ik_damping_m = args.ik_damping;
    options.max_steps = args.max_steps;
    options.tracking_stop_rad = args.tracking_stop_rad;
    options.watchdog_stop_steps = args.watchdog_stop;
    if args.gripper == "continuous" {
        options.gripper = GripperCommand::Continuous;
    }
    options
}

/// ", N hand targets missed by over 5 mm (up to X m)" for a Cartesian run that had some.
fn ik_misses(report: &DeployReport) -> String {
    if report.ik_misses == 0 {
        return String::new();
    }
    format!(
        ", {} hand targets missed by over {:.0} mm (up to {:.3} m)",
        report.ik_misses,
        IK_MISS_REPORTED_M * 1e3,
        report.max_ik_miss_m
    )
}

/// The CSV of `--trace`: per rollout (its seed; 0 off the simulator), per period, the
/// measured joints and gripper and the target sent (empty where the watchdog held).
fn write_trace(path: &std::path::Path, runs: &[(u64, &DeployReport)]) -> Result<(), CliError> {
    let joints = |prefix: &str| (1..=JOINTS).map(|j| format!("{prefix}{j}_rad")).collect::<Vec<_>>().join(",");
    let mut csv = format!("seed,step,time_s,{},gripper_m,{},target_gripper_m\n", joints("q"), joints("target_q"));
    for (seed, report) in runs {
        for point in &report.trace {
            let state = &point.state;
            let q: Vec<String> = state.q_rad.iter().map(|v| format!("{v:.6}")).collect();
            let target: Vec<String> = match &point.target {
                Some((q, g)) => q.iter().chain(std::iter::once(g)).map(|v| format!("{v:.6}")).collect(),
                None => vec![String::new(); JOINTS + 1],
            };
            csv.push_str(&format!(
                "{seed},{},{:.3},{},{:.6},{}\n",
                point.step,
                state.time_s,
                q.join(","),
                state.gripper_m,
                target.join(",")
            ));
        }
    }
    Ok(volt_files::output::write_atomic(path, csv.as_bytes())?)
}

/// One simulated rollout's result.
#[derive(serde::Serialize)]
struct Rollout {
    seed: u64,
    /// The periods each chunk took to arrive (the simulated clock's delay).
    inference_delay_steps: usize,
    success: bool,
    detail: String,
    /// Why it failed, in a few words that repeat across rollouts: the safety stop, or what
    /// the task found wrong at the end.
    failure: Option<String>,
    completion_time_s: Option<f64>,
    report: DeployReport,
}

/// Chunks timed for the default inference delay.
const DELAY_CHUNKS: usize = 5;

/// The simulated clock's default delay: the p50 of `DELAY_CHUNKS` chunks of `policy` on this
/// machine (guided ones, two passes a step, where the run's EAG can guide: the slower kind), in
/// 20 Hz periods rounded up; with that p50 (ms).
fn measured_delay(path: &Path, policy: &mut OnnxPolicy, options: &DeployOptions) -> Result<(usize, f64), CliError> {
    let spec = policy.spec.clone();
    let guided =
        options.guidance_weight.is_some_and(|w| w != 0.0) && options.action_d == 1 && spec.model.future_horizon > 0;
    let mut latencies_ms = chunk_latencies(policy, &spec, DELAY_CHUNKS, guided)
        .map_err(|e| CliError::file(path, format!("failed while its chunks were timed: {e}")))?;
    let (p50_ms, _) = percentiles(&mut latencies_ms);
    Ok((delay_steps(p50_ms), p50_ms))
}

pub(crate) fn run(args: &DeployArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    check_flags(args)?;
    let library = find_library(args.onnxruntime.as_deref())?;
    let threads = args.inference_threads.unwrap_or_else(default_threads);
    let mut policy = OnnxPolicy::open(&args.policy, &library, threads)?;
    let spec = policy.spec.clone();
    let robot = args.robot.as_str();
    if let Some(image) = &spec.model.image {
        if robot != "sim" {
            return Err(CliError::file(
                &args.policy,
                format!(
                    "sees camera images ({}); only the simulated arm (--robot sim) has cameras here",
                    image.cameras.join(", ")
                ),
            ));
        }
        if spec.sim_cameras.len() != image.cameras.len() {
            return Err(CliError::file(
                &args.policy,
                "sees cameras that its run did not record (trained on a dataset that is not from `volt sim demos`); the simulator cannot render them",
            ));
        }
    }
    if spec.gripper_action_column().is_none() {
        let arm_columns = match spec.action_space {
            ActionSpace::Joints => "7 joints",
            ActionSpace::Cartesian => "the hand's 9 pose values",
        };
        return Err(CliError::file(
            &args.policy,
            format!(
                "acts on {} columns ({}); the Franka needs {arm_columns} and a gripper",
                spec.action_columns.len(),
                spec.action_columns.join(", ")
            ),
        ));
    }
    let state_columns = &spec.obs.state_columns;
    if !(JOINTS..=JOINTS + 1).contains(&state_columns.len()) {
        return Err(CliError::file(
            &args.policy,
            format!(
                "observes {} state columns ({}); the Franka reports its 7 joints and the gripper: train on a Franka dataset",
                state_columns.len(),
                state_columns.join(", ")
            ),
        ));
    }
    let mut options = options(args, &policy);
    if let Some(address) = robot.strip_prefix("franka://") {
        return franka(address, policy, &spec, &options, args.trace.as_deref(), out);
    }
    match robot {
        "sim" => {
            let task: TaskKind = match &args.task {
                Some(t) => t.parse().map_err(|e| CliError::usage(format!("--task: {e}")))?,
                None => match spec.sim_task.as_deref() {
                    Some(name) => name.parse().map_err(|e| {
                        CliError::file(
                            &args.policy,
                            format!("was trained on the simulated task \"{name}\" ({e}); give --task"),
                        )
                    })?,
                    None => return Err(CliError::usage("the policy was not trained on simulated demos: give --task")),
                },
            };
            let seeds = parse_seeds(&args.seeds).map_err(|e| CliError::usage(format!("--seeds {e}")))?;
            let inference_delay_steps = match args.inference_delay_steps {
                Some(steps) => steps,
                None => {
                    let (steps, p50_ms) = measured_delay(&args.policy, &mut policy, &options)?;
                    if !args.json {
                        writeln!(
                            out,
                            "inference delay: {steps} period(s) at 20 Hz (a chunk here: p50 {p50_ms:.1} ms of {DELAY_CHUNKS}; --inference-delay-steps N sets it)"
                        )
                        .ok();
                    }
                    steps
                }
            };
            options.clock = Clock::Simulated { inference_delay_steps };
            let mut rollouts = Vec::new();
            let mut cameras = match &spec.model.image {
                Some(image) => {
                    let first = &spec.sim_cameras[0];
                    Some(SimCameras {
                        offscreen: Offscreen::new(first.width_px, first.height_px)?,
                        specs: spec.sim_cameras.clone(),
                        size_px: (image.width_px as u32, image.height_px as u32),
                    })
                }
                None => None,
            };
            for seed in seeds {
                let scene = layout(task, seed);
                let extra = object_features(&scene, &spec.obs.objects).map_err(|e| {
                    let trained_on =
                        spec.sim_task.as_deref().map_or(String::new(), |t| format!("; it was trained on {t}"));
                    CliError::file(&args.policy, format!("observes object poses: {e}{trained_on}"))
                })?;
                let mut robot = SimRobot::new(&scene, &SimConfig::default()).map_err(CliError::usage)?;
                if let Some(rig) = cameras.take() {
                    robot = robot.with_cameras(rig);
                }
                let success = robot.success.clone();
                let view = robot.images.clone();
                let mut latest_view =
                    || view.borrow().clone().unwrap_or_else(|| Err("no camera view was rendered".into()));
                let observe = Observe {
                    extra: &extra,
                    images: spec.model.image.is_some().then_some(&mut latest_view as &mut dyn FnMut() -> _),
                };
                options.seed = seed;
                let (report, back) = deploy_run(&mut robot, policy, &spec, &options, observe, &mut |_| success.get());
                policy = back;
                let outcome = robot.outcome();
                let failure = match &report.stopped {
                    _ if outcome.success => None,
                    Some(stop) if stop.starts_with(TRACKING_ERROR_STOP) => Some(TRACKING_STOP_FAILURE.to_string()),
                    Some(stop) => Some(format!("stopped: {stop}")),
                    None => outcome.failure,
                };
                let done_since_s = robot.done_since_s;
                cameras = robot.into_cameras();
                rollouts.push(Rollout {
                    seed,
                    inference_delay_steps,
                    success: outcome.success,
                    detail: outcome.detail,
                    failure,
                    completion_time_s: done_since_s,
                    report,
                });
            }
            if let Some(path) = &args.trace {
                write_trace(path, &rollouts.iter().map(|r| (r.seed, &r.report)).collect::<Vec<_>>())?;
            }
            let successes = rollouts.iter().filter(|r| r.success).count();
            if args.json {
                writeln!(out, "{}", serde_json::to_string_pretty(&rollouts).unwrap()).ok();
            } else {
                for r in &rollouts {
                    writeln!(
                        out,
                        "seed {:>3}: {} in {} ({}), {} chunks, inference p50 {:.1} ms{}{}",
                        r.seed,
                        if r.success { "success" } else { "failure" },
                        r.completion_time_s.map_or("-".into(), |t| format!("{t:.1} s")),
                        r.detail,
                        r.report.plans,
                        r.report.inference_ms_p50,
                        ik_misses(&r.report),
                        r.report.stopped.as_ref().map_or(String::new(), |s| format!("; stopped: {s}")),
                    )
                    .ok();
                }
                writeln!(out, "{}: {successes}/{} successes", task.name(), rollouts.len()).ok();
            }
            Ok(0)
        }
        "fake" => {
            let config = FakeArmConfig {
                latency_ms: args.latency_ms,
                jitter_ms: args.jitter_ms,
                drop_probability: args.drop,
                stuck_after: args.stuck_after,
                unreachable_after: args.unreachable_after,
                ..Default::default()
            };
            let q0 = start_configuration().map_err(|e| CliError::usage(e.to_string()))?;
            let mut robot = FakeRobot::new(config, q0);
            // The fake arm has no scene: object poses, if the policy takes them, are the
            // first seed's layout of its task.
            let extra = match spec.sim_task.as_deref().unwrap_or_default().parse::<TaskKind>() {
                Ok(task) if !spec.obs.objects.is_empty() => {
                    object_features(&layout(task, 0), &spec.obs.objects).map_err(|e| CliError::file(&args.policy, e))?
                }
                _ => Vec::new(),
            };
            if extra.len() != 4 * spec.obs.objects.len() {
                return Err(CliError::file(
                    &args.policy,
                    "observes object poses of a scene the fake arm cannot supply",
                ));
            }
            let (report, _) = deploy_run(&mut robot, policy, &spec, &options, Observe::state(&extra), &mut |_| false);
            let dropped = robot.dropped;
            if let Some(path) = &args.trace {
                write_trace(path, &[(0, &report)])?;
            }
            if args.json {
                writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap()).ok();
            } else {
                writeln!(
                    out,
                    "fake arm: {} periods, {} chunks ({} refused), {} held by the watchdog, {dropped} commands dropped, inference p50 {:.1} ms p99 {:.1} ms, max tracking error {:.3} rad{}{}",
                    report.steps,
                    report.plans,
                    report.refused_plans,
                    report.held_steps,
                    report.inference_ms_p50,
                    report.inference_ms_p99,
                    report.max_tracking_error_rad,
                    ik_misses(&report),
                    report.stopped.as_ref().map_or(String::new(), |s| format!("; stopped: {s}"))
                )
                .ok();
            }
            // A safety stop is an outcome the caller must see.
            Ok(if report.stopped.is_some() { 3 } else { 0 })
        }
        other => Err(CliError::usage(format!("--robot {other}: use sim, fake or franka://IP"))),
    }
}

/// The real arm: one run from wherever the arm stands, until --max-steps or a stop.
#[cfg(feature = "franka")]
fn franka(
    address: &str,
    policy: OnnxPolicy,
    spec: &volt_policy::PolicySpec,
    options: &DeployOptions,
    trace: Option<&std::path::Path>,
    out: &mut dyn Write,
) -> Result<i32, CliError> {
    if !spec.obs.objects.is_empty() {
        return Err(CliError::usage(
            "the policy observes simulated object poses, which the real arm cannot supply: train it without --object-poses",
        ));
    }
    let config = volt_core::robot::control::ControlConfig::default();
    let mut robot = volt_policy::franka_arm::FrankaRobot::connect(address, config)
        .map_err(|e| {
            CliError::usage(format!(
                "--robot franka://{address}: {e} (check the address, the network link to the control box and that FCI is enabled in Desk)"
            ))
        })?;
    let (report, _) = deploy_run(&mut robot, policy, spec, options, Observe::state(&[]), &mut |_| false);
    if let Some(path) = trace {
        write_trace(path, &[(0, &report)])?;
    }
    writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap()).ok();
    Ok(if report.stopped.is_some() { 3 } else { 0 })
}

#[cfg(not(feature = "franka"))]
fn franka(
    address: &str,
    _policy: OnnxPolicy,
    _spec: &volt_policy::PolicySpec,
    _options: &DeployOptions,
    _trace: Option<&std::path::Path>,
    _out: &mut dyn Write,
) -> Result<i32, CliError> {
    Err(CliError::usage(format!(
        "--robot franka://{address}: this volt was built without the Franka driver; rebuild with `cargo build --release -p volt --features franka` (see docs/guide/real-robot.md)"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_as_ranges_and_lists() {
        assert_eq!(parse_seeds("3").unwrap(), vec![3]);
        assert_eq!(parse_seeds("0..4").unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(parse_seeds("5, 8").unwrap(), vec![5, 8]);
        assert!(parse_seeds("4..2").is_err());
        assert!(parse_seeds("x").is_err());
        assert!(parse_seeds("0..10000000000").is_err());
    }

    /// `volt deploy` with `extra` flags, as parsed.
    fn deploy_args(extra: &[&str]) -> DeployArgs {
        #[derive(clap::Parser)]
        struct Deploy {
            #[command(flatten)]
            args: DeployArgs,
        }
        let mut argv = vec!["deploy", "--policy", "p.onnx"];
        argv.extend(extra);
        <Deploy as clap::Parser>::try_parse_from(argv).unwrap().args
    }

    #[test]
    fn the_default_inference_delay_is_the_measured_chunk_in_whole_periods() {
        let spec = volt_policy::test_support::spec();
        let model = volt_policy::model::Denoiser::new(&spec.model, &burn::prelude::Device::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.onnx");
        std::fs::write(&path, volt_policy::onnx::export(&model, &spec)).unwrap();
        let library = find_library(None).expect("install-prereqs.sh fetched libonnxruntime");
        let mut policy = OnnxPolicy::open(&path, &library, 1).unwrap();
        let mut options = DeployOptions::for_spec(&spec);
        for guidance in [Some(0.5), None] {
            options.guidance_weight = guidance;
            let (steps, p50_ms) = measured_delay(&path, &mut policy, &options).unwrap();
            assert!(p50_ms > 0.0 && p50_ms.is_finite(), "{p50_ms}");
            assert_eq!(steps, delay_steps(p50_ms));
        }
    }

    #[test]
    fn flags_that_would_disable_a_check_or_make_no_sense_are_refused() {
        assert!(check_flags(&deploy_args(&[])).is_ok());
        let refused = |extra: &[&str], flag: &str| {
            let error = check_flags(&deploy_args(extra)).unwrap_err().to_string();
            assert!(error.contains(flag), "{extra:?}: {error}");
        };
        refused(&["--tracking-stop-rad", "nan"], "--tracking-stop-rad NaN");
        refused(&["--tracking-stop-rad", "0"], "cannot be switched off");
        refused(&["--latency-ms=-60"], "--latency-ms -60");
        refused(&["--jitter-ms", "inf"], "--jitter-ms inf");
        refused(&["--drop", "1.5"], "--drop 1.5");
        refused(&["--smooth-sigma=-1"], "--smooth-sigma -1");
        refused(&["--ik-damping", "nan"], "--ik-damping NaN");
        refused(
            &["--trace", "/no/such/folder/trace.csv"],
            "--trace /no/such/folder/trace.csv: cannot write: the folder /no/such/folder does not exist",
        );
        assert!(check_flags(&deploy_args(&["--trace", "trace.csv"])).is_ok());
    }
}
