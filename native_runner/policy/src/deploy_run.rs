//! `volt deploy`: an exported policy in ONNX Runtime driving the simulated Franka (one rollout
//! per seeded scene, judged by the task's success predicate), the fake arm, or the real one;
//! the settings checked first, the per-period trace written as CSV, the results printed.

use std::io::Write;
use std::path::{Path, PathBuf};

use volt_core::robot::JOINTS;
use volt_core::sim::demonstrator::start_configuration;
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::{layout, TaskKind};
use volt_render::offscreen::Offscreen;

use crate::data::object_features;
use crate::deploy::{
    delay_steps, run as deploy, Clock, DeployOptions, DeployReport, GripperCommand, Observe, IK_MISS_REPORTED_M,
    TRACKING_ERROR_STOP, TRACKING_STOP_FAILURE,
};
use crate::inference_bench::chunk_latencies;
use crate::onnx_runtime::{default_threads, find_library, OnnxPolicy};
use crate::record::{RecordWhich, Recorder};
use crate::robots::{FakeArmConfig, FakeRobot, RunLog, SimCameras, SimRobot};
use crate::{percentiles, ActionSpace, PolicyError, PolicySpec};

/// A deployment as asked for. The robot, task and seeds stay as written: they are checked
/// against the policy, which knows its task and cameras.
#[derive(Clone, Debug)]
pub struct DeploySpec {
    /// The exported policy (an ONNX file of `volt export`).
    pub policy: PathBuf,
    /// sim, fake or franka://IP.
    pub robot: String,
    /// The simulated task's name (None: the policy's).
    pub task: Option<String>,
    /// Seeds of the simulated scenes: N, A..B (B excluded) or A,B,C.
    pub seeds: String,
    /// Periods (20 Hz) before a rollout is stopped.
    pub max_steps: usize,
    /// Actions of each chunk executed (None: the policy's action horizon).
    pub executed_steps: Option<usize>,
    /// Periods before the running chunk ends at which the next is requested.
    pub request_lead_steps: usize,
    /// The simulated clock's chunk delay in periods (None: measured here).
    pub inference_delay_steps: Option<usize>,
    /// EAG's guidance weight, and whether chunks are conditioned on the previous one at all.
    pub guidance_weight: f32,
    pub eag: bool,
    /// Action-D: every N-th action of each chunk executed.
    pub action_d: usize,
    /// Where Action-D's grid of kept actions starts.
    pub action_d_start: crate::deploy::ActionDStart,
    /// Periods of cross-fade from the replaced chunk to the new one.
    pub blend_steps: usize,
    /// Width (periods) of the Gaussian smoothing of each chunk's joint targets (0: none).
    pub smooth_sigma_steps: f64,
    /// A Cartesian policy's inverse-kinematics damping.
    pub ik_damping_m: f64,
    /// The predicted width as the hand's target (else binary, with hysteresis).
    pub continuous_gripper: bool,
    /// Stop when a joint lags its target by more than this.
    pub tracking_stop_rad: f64,
    /// Stop after this many periods without a fresh chunk (0: hold and wait).
    pub watchdog_stop_steps: usize,
    /// How the fake arm misbehaves.
    pub fake_arm: FakeArmConfig,
    /// libonnxruntime.so (None: the default places) and its intra-op threads (None: every core).
    pub onnxruntime: Option<PathBuf>,
    pub inference_threads: Option<usize>,
    /// The per-period CSV trace to write.
    pub trace: Option<PathBuf>,
    /// The folder to write simulated rollouts into as MCAP recordings, and which of them.
    pub record: Option<PathBuf>,
    pub record_which: RecordWhich,
    /// The report as JSON rather than as text.
    pub json: bool,
}

/// How a deployment ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeployEnd {
    /// Every rollout ran its course (a simulated rollout's stop is one of its results).
    Completed,
    /// A safety stop ended the run on the fake or the real arm: an outcome the caller must see.
    SafetyStop,
}

impl DeployEnd {
    fn of(report: &DeployReport) -> Self {
        if report.stopped.is_some() {
            DeployEnd::SafetyStop
        } else {
            DeployEnd::Completed
        }
    }
}

/// Deploys the policy on the spec's robot, printing the results to `out`.
pub fn run(spec: &DeploySpec, out: &mut dyn Write) -> Result<DeployEnd, PolicyError> {
    spec.check()?;
    let library = find_library(spec.onnxruntime.as_deref())?;
    let threads = spec.inference_threads.unwrap_or_else(default_threads);
    let mut policy = OnnxPolicy::open(&spec.policy, &library, threads)?;
    let trained = policy.spec.clone();
    check_policy(spec, &trained)?;
    let options = spec.options(&trained);
    if let Some(address) = spec.robot.strip_prefix("franka://") {
        return franka(address, &mut policy, &trained, &options, spec.trace.as_deref(), out);
    }
    match spec.robot.as_str() {
        "sim" => simulated(spec, &mut policy, &trained, options, out),
        "fake" => fake(spec, &mut policy, &trained, &options, out),
        other => Err(PolicyError::invalid(format!("--robot {other}: use sim, fake or franka://IP"))),
    }
}

impl DeploySpec {
    /// Refuses numeric settings that would silently disable a safety check or make no sense
    /// (NaN, negative, out of range), and a trace folder that does not exist, before any rollout.
    pub fn check(&self) -> Result<(), PolicyError> {
        let finite_at_least = |flag: &str, value: f64, low: f64, what: &str| {
            if value.is_finite() && value >= low {
                Ok(())
            } else {
                Err(PolicyError::invalid(format!("--{flag} {value}: give {what}")))
            }
        };
        if !(self.tracking_stop_rad.is_finite() && self.tracking_stop_rad > 0.0) {
            return Err(PolicyError::invalid(format!(
                "--tracking-stop-rad {}: give a finite angle above 0 (default 0.5); the tracking-error stop cannot be switched off",
                self.tracking_stop_rad
            )));
        }
        let fake = &self.fake_arm;
        finite_at_least("ik-damping", self.ik_damping_m, 0.0, "a finite damping of 0 m or more (default 0.05)")?;
        finite_at_least("smooth-sigma", self.smooth_sigma_steps, 0.0, "a width of 0 periods or more (0: as sampled)")?;
        finite_at_least(
            "guidance",
            f64::from(self.guidance_weight),
            0.0,
            "a finite weight of 0 or more (or --no-eag)",
        )?;
        finite_at_least("latency-ms", fake.latency_ms, 0.0, "a latency of 0 ms or more")?;
        finite_at_least("jitter-ms", fake.jitter_ms, 0.0, "a jitter of 0 ms or more")?;
        if !(0.0..=1.0).contains(&fake.drop_probability) {
            return Err(PolicyError::invalid(format!(
                "--drop {}: give a probability from 0 to 1",
                fake.drop_probability
            )));
        }
        if let Some(path) = &self.trace {
            volt_files::output::output_folder(path).map_err(|e| PolicyError::invalid(format!("--trace {e}")))?;
        }
        if let Some(path) = &self.record {
            if self.robot != "sim" {
                return Err(PolicyError::invalid(format!(
                    "--record {}: only simulated rollouts (--robot sim) are recorded",
                    path.display()
                )));
            }
            volt_files::output::output_folder(path).map_err(|e| PolicyError::invalid(format!("--record {e}")))?;
            crate::record::check_record_dir(path)?;
        }
        Ok(())
    }

    /// The deploy loop's settings for the policy `trained`.
    fn options(&self, trained: &PolicySpec) -> DeployOptions {
        let mut options = DeployOptions::for_spec(trained);
        if let Some(k) = self.executed_steps {
            options.executed_steps = k.max(1);
        }
        options.request_lead = self.request_lead_steps;
        options.guidance_weight = self.eag.then_some(self.guidance_weight);
        options.action_d = self.action_d.max(1);
        options.action_d_start = self.action_d_start;
        options.blend_steps = self.blend_steps;
        options.smooth_sigma_steps = self.smooth_sigma_steps;
        options.ik_damping_m = self.ik_damping_m;
        options.max_steps = self.max_steps;
        options.tracking_stop_rad = self.tracking_stop_rad;
        options.watchdog_stop_steps = self.watchdog_stop_steps;
        if self.continuous_gripper {
            options.gripper = GripperCommand::Continuous;
        }
        options
    }
}

/// Refuses a policy the robot cannot serve: cameras off the simulator, or actions and
/// observations that are not the Franka's.
fn check_policy(spec: &DeploySpec, trained: &PolicySpec) -> Result<(), PolicyError> {
    let refuse = |problem: String| Err(PolicyError::file(&spec.policy, problem));
    if let Some(image) = &trained.model.image {
        if spec.robot != "sim" {
            return refuse(format!(
                "sees camera images ({}); only the simulated arm (--robot sim) has cameras here",
                image.cameras.join(", ")
            ));
        }
        if trained.sim_cameras.len() != image.cameras.len() {
            return refuse("sees cameras that its run did not record (trained on a dataset that is not from `volt sim demos`); the simulator cannot render them".into());
        }
    }
    if trained.gripper_action_column().is_none() {
        let arm_columns = match trained.action_space {
            ActionSpace::Joints => "7 joints",
            ActionSpace::Cartesian => "the hand's 9 pose values",
        };
        return refuse(format!(
            "acts on {} columns ({}); the Franka needs {arm_columns} and a gripper",
            trained.action_columns.len(),
            trained.action_columns.join(", ")
        ));
    }
    let state_columns = &trained.obs.state_columns;
    if !(JOINTS..=JOINTS + 1).contains(&state_columns.len()) {
        return refuse(format!(
            "observes {} state columns ({}); the Franka reports its 7 joints and the gripper: train on a Franka dataset",
            state_columns.len(),
            state_columns.join(", ")
        ));
    }
    Ok(())
}

/// Seeds written as `N`, `A..B` (B excluded) or `A,B,C`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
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

/// One simulated rollout's result.
#[derive(serde::Serialize)]
pub(crate) struct Rollout {
    pub(crate) seed: u64,
    /// The periods each chunk took to arrive (the simulated clock's delay).
    pub(crate) inference_delay_steps: usize,
    pub(crate) success: bool,
    pub(crate) detail: String,
    /// Why it failed, in a few words that repeat across rollouts: the safety stop, or what
    /// the task found wrong at the end.
    pub(crate) failure: Option<String>,
    pub(crate) completion_time_s: Option<f64>,
    pub(crate) report: DeployReport,
}

/// The simulated arm: one rollout per seed, each judged by the task's success predicate.
fn simulated(
    spec: &DeploySpec,
    policy: &mut OnnxPolicy,
    trained: &PolicySpec,
    mut options: DeployOptions,
    out: &mut dyn Write,
) -> Result<DeployEnd, PolicyError> {
    let task = sim_task(spec, trained)?;
    let seeds = parse_seeds(&spec.seeds).map_err(|e| PolicyError::invalid(format!("--seeds {e}")))?;
    let inference_delay_steps = match spec.inference_delay_steps {
        Some(steps) => steps,
        None => {
            let (steps, p50_ms) = measured_delay(&spec.policy, policy, &options)?;
            if !spec.json {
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
    let mut cameras = sim_cameras(trained)?;
    let mut recorder = match &spec.record {
        Some(dir) => Some(Recorder::create(dir, spec.record_which, &spec.policy)?),
        None => None,
    };
    let mut rollouts = Vec::new();
    for seed in seeds {
        options.seed = seed;
        let (r, log) =
            rollout(spec, policy, trained, &options, task, inference_delay_steps, &mut cameras, recorder.is_some())?;
        if let (Some(recorder), Some(log)) = (&mut recorder, &log) {
            recorder.keep(task, &r, log)?;
        }
        rollouts.push(r);
    }
    if let Some(recorder) = recorder {
        let (dir, written) = recorder.finish()?;
        if !spec.json {
            writeln!(out, "recorded {written} rollout(s), each beside the demo of its scene, in {}", dir.display())
                .ok();
        }
    }
    if let Some(path) = &spec.trace {
        write_trace(path, &rollouts.iter().map(|r| (r.seed, &r.report)).collect::<Vec<_>>())?;
    }
    if spec.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&rollouts).expect("rollouts serialise")).ok();
    } else {
        for r in &rollouts {
            writeln!(out, "{}", rollout_line(r)).ok();
        }
        let successes = rollouts.iter().filter(|r| r.success).count();
        writeln!(out, "{}: {successes}/{} successes", task.name(), rollouts.len()).ok();
    }
    Ok(DeployEnd::Completed)
}

/// The simulated task: as asked, else the one the policy was trained on.
fn sim_task(spec: &DeploySpec, trained: &PolicySpec) -> Result<TaskKind, PolicyError> {
    match (&spec.task, trained.sim_task.as_deref()) {
        (Some(task), _) => task.parse().map_err(|e| PolicyError::invalid(format!("--task: {e}"))),
        (None, Some(name)) => name.parse().map_err(|e| {
            PolicyError::file(&spec.policy, format!("was trained on the simulated task \"{name}\" ({e}); give --task"))
        }),
        (None, None) => Err(PolicyError::invalid("the policy was not trained on simulated demos: give --task")),
    }
}

/// The simulated camera rig of a policy that sees images, as its run recorded them.
fn sim_cameras(trained: &PolicySpec) -> Result<Option<SimCameras>, PolicyError> {
    let Some(image) = &trained.model.image else {
        return Ok(None);
    };
    let first = &trained.sim_cameras[0];
    Ok(Some(SimCameras {
        offscreen: Offscreen::new(first.width_px, first.height_px)?,
        specs: trained.sim_cameras.clone(),
        size_px: (image.width_px as u32, image.height_px as u32),
    }))
}

/// One rollout in the scene of `options.seed`, on the simulated clock of `inference_delay_steps`
/// (`options.clock`), lending it the camera rig; with its periods when `log` is asked for.
#[allow(clippy::too_many_arguments)]
fn rollout(
    spec: &DeploySpec,
    policy: &mut OnnxPolicy,
    trained: &PolicySpec,
    options: &DeployOptions,
    task: TaskKind,
    inference_delay_steps: usize,
    cameras: &mut Option<SimCameras>,
    log: bool,
) -> Result<(Rollout, Option<RunLog>), PolicyError> {
    let scene = layout(task, options.seed);
    let extra = object_features(&scene, &trained.obs.objects).map_err(|e| {
        let trained_on = trained.sim_task.as_deref().map_or(String::new(), |t| format!("; it was trained on {t}"));
        PolicyError::file(&spec.policy, format!("observes object poses: {e}{trained_on}"))
    })?;
    let mut robot = SimRobot::new(&scene, &SimConfig::default()).map_err(PolicyError::Invalid)?;
    if let Some(rig) = cameras.take() {
        robot = robot.with_cameras(rig);
    }
    if log {
        robot = robot.with_log();
    }
    let success = robot.success.clone();
    let view = robot.images.clone();
    let mut latest_view = || view.borrow().clone().unwrap_or_else(|| Err("no camera view was rendered".into()));
    let observe = Observe {
        extra: &extra,
        images: trained.model.image.is_some().then_some(&mut latest_view as &mut dyn FnMut() -> _),
    };
    let (report, _) = deploy(&mut robot, policy, trained, options, observe, &mut |_| success.get());
    let outcome = robot.outcome();
    let failure = match &report.stopped {
        _ if outcome.success => None,
        Some(stop) if stop.starts_with(TRACKING_ERROR_STOP) => Some(TRACKING_STOP_FAILURE.to_string()),
        Some(stop) => Some(format!("stopped: {stop}")),
        None => outcome.failure,
    };
    let completion_time_s = robot.done_since_s;
    let log = robot.take_log();
    *cameras = robot.into_cameras();
    let rollout = Rollout {
        seed: options.seed,
        inference_delay_steps,
        success: outcome.success,
        detail: outcome.detail,
        failure,
        completion_time_s,
        report,
    };
    Ok((rollout, log))
}

/// A rollout in one line.
fn rollout_line(r: &Rollout) -> String {
    format!(
        "seed {:>3}: {} in {} ({}), {} chunks, inference p50 {:.1} ms{}{}",
        r.seed,
        if r.success { "success" } else { "failure" },
        r.completion_time_s.map_or("-".into(), |t| format!("{t:.1} s")),
        r.detail,
        r.report.plans,
        r.report.inference_ms_p50,
        ik_misses(&r.report),
        stopped(&r.report),
    )
}

/// The fake arm: one run on the wall clock, misbehaving as configured.
fn fake(
    spec: &DeploySpec,
    policy: &mut OnnxPolicy,
    trained: &PolicySpec,
    options: &DeployOptions,
    out: &mut dyn Write,
) -> Result<DeployEnd, PolicyError> {
    let q0 = start_configuration().map_err(PolicyError::invalid)?;
    let mut robot = FakeRobot::new(spec.fake_arm.clone(), q0);
    // The fake arm has no scene: object poses, if the policy takes them, are the first seed's
    // layout of its task.
    let extra = match trained.sim_task.as_deref().unwrap_or_default().parse::<TaskKind>() {
        Ok(task) if !trained.obs.objects.is_empty() => {
            object_features(&layout(task, 0), &trained.obs.objects).map_err(|e| PolicyError::file(&spec.policy, e))?
        }
        _ => Vec::new(),
    };
    if extra.len() != 4 * trained.obs.objects.len() {
        return Err(PolicyError::file(&spec.policy, "observes object poses of a scene the fake arm cannot supply"));
    }
    let (report, _) = deploy(&mut robot, policy, trained, options, Observe::state(&extra), &mut |_| false);
    if let Some(path) = &spec.trace {
        write_trace(path, &[(0, &report)])?;
    }
    if spec.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("a report serialises")).ok();
    } else {
        writeln!(
            out,
            "fake arm: {} periods, {} chunks ({} refused), {} held by the watchdog, {} commands dropped, inference p50 {:.1} ms p99 {:.1} ms, max tracking error {:.3} rad{}{}",
            report.steps,
            report.plans,
            report.refused_plans,
            report.held_steps,
            robot.dropped,
            report.inference_ms_p50,
            report.inference_ms_p99,
            report.max_tracking_error_rad,
            ik_misses(&report),
            stopped(&report),
        )
        .ok();
    }
    Ok(DeployEnd::of(&report))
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

/// "; stopped: WHY" for a run a safety stop ended.
fn stopped(report: &DeployReport) -> String {
    report.stopped.as_ref().map_or(String::new(), |s| format!("; stopped: {s}"))
}

/// The CSV of the trace: per rollout (its seed; 0 off the simulator), per period, the
/// measured joints and gripper and the target sent (empty where the watchdog held).
fn write_trace(path: &Path, runs: &[(u64, &DeployReport)]) -> Result<(), PolicyError> {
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

/// Chunks timed for the default inference delay.
const DELAY_CHUNKS: usize = 5;

/// The simulated clock's default delay: the p50 of `DELAY_CHUNKS` chunks of `policy` on this
/// machine (guided ones, two passes a step, where the run's EAG can guide: the slower kind), in
/// 20 Hz periods rounded up; with that p50 (ms).
fn measured_delay(path: &Path, policy: &mut OnnxPolicy, options: &DeployOptions) -> Result<(usize, f64), PolicyError> {
    let spec = policy.spec.clone();
    let guided =
        options.guidance_weight.is_some_and(|w| w != 0.0) && options.action_d == 1 && spec.model.future_horizon > 0;
    let mut latencies_ms = chunk_latencies(policy, &spec, DELAY_CHUNKS, guided)
        .map_err(|e| PolicyError::file(path, format!("failed while its chunks were timed: {e}")))?;
    let (p50_ms, _) = percentiles(&mut latencies_ms);
    Ok((delay_steps(p50_ms), p50_ms))
}

/// The real arm: one run from wherever the arm stands, until the step limit or a stop.
#[cfg(feature = "franka")]
fn franka(
    address: &str,
    policy: &mut OnnxPolicy,
    trained: &PolicySpec,
    options: &DeployOptions,
    trace: Option<&Path>,
    out: &mut dyn Write,
) -> Result<DeployEnd, PolicyError> {
    if !trained.obs.objects.is_empty() {
        return Err(PolicyError::invalid(
            "the policy observes simulated object poses, which the real arm cannot supply: train it without --object-poses",
        ));
    }
    let config = volt_core::robot::control::ControlConfig::default();
    let mut robot = crate::franka_arm::FrankaRobot::connect(address, config).map_err(|e| {
        PolicyError::invalid(format!(
            "--robot franka://{address}: {e} (check the address, the network link to the control box and that FCI is enabled in Desk)"
        ))
    })?;
    let (report, _) = deploy(&mut robot, policy, trained, options, Observe::state(&[]), &mut |_| false);
    if let Some(path) = trace {
        write_trace(path, &[(0, &report)])?;
    }
    writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("a report serialises")).ok();
    Ok(DeployEnd::of(&report))
}

#[cfg(not(feature = "franka"))]
fn franka(
    address: &str,
    _policy: &mut OnnxPolicy,
    _trained: &PolicySpec,
    _options: &DeployOptions,
    _trace: Option<&Path>,
    _out: &mut dyn Write,
) -> Result<DeployEnd, PolicyError> {
    Err(PolicyError::invalid(format!(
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

    #[test]
    fn the_default_inference_delay_is_the_measured_chunk_in_whole_periods() {
        let spec = crate::test_support::spec();
        let model = crate::model::Denoiser::new(&spec.model, &burn::prelude::Device::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.onnx");
        std::fs::write(&path, crate::onnx::export(&model, &spec)).unwrap();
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

    /// A deployment of `volt deploy`'s defaults.
    fn spec() -> DeploySpec {
        DeploySpec {
            policy: "p.onnx".into(),
            robot: "sim".into(),
            task: None,
            seeds: "0".into(),
            max_steps: 1200,
            executed_steps: None,
            request_lead_steps: 4,
            inference_delay_steps: None,
            guidance_weight: 0.5,
            eag: true,
            action_d: 1,
            action_d_start: crate::deploy::ActionDStart::Window,
            blend_steps: 0,
            smooth_sigma_steps: 0.0,
            ik_damping_m: crate::deploy::DEFAULT_IK_DAMPING_M,
            continuous_gripper: false,
            tracking_stop_rad: 0.5,
            watchdog_stop_steps: 0,
            fake_arm: FakeArmConfig::default(),
            onnxruntime: None,
            inference_threads: None,
            trace: None,
            record: None,
            record_which: RecordWhich::All,
            json: false,
        }
    }

    #[test]
    fn settings_that_would_disable_a_check_or_make_no_sense_are_refused() {
        assert!(spec().check().is_ok());
        let refused = |change: &dyn Fn(&mut DeploySpec), flag: &str| {
            let mut spec = spec();
            change(&mut spec);
            let error = spec.check().unwrap_err().to_string();
            assert!(error.contains(flag), "{error}");
        };
        refused(&|s| s.tracking_stop_rad = f64::NAN, "--tracking-stop-rad NaN");
        refused(&|s| s.tracking_stop_rad = 0.0, "cannot be switched off");
        refused(&|s| s.fake_arm.latency_ms = -60.0, "--latency-ms -60");
        refused(&|s| s.fake_arm.jitter_ms = f64::INFINITY, "--jitter-ms inf");
        refused(&|s| s.fake_arm.drop_probability = 1.5, "--drop 1.5");
        refused(&|s| s.smooth_sigma_steps = -1.0, "--smooth-sigma -1");
        refused(&|s| s.ik_damping_m = f64::NAN, "--ik-damping NaN");
        refused(
            &|s| s.trace = Some("/no/such/folder/trace.csv".into()),
            "--trace /no/such/folder/trace.csv: cannot write: the folder /no/such/folder does not exist",
        );
        let mut traced = spec();
        traced.trace = Some("trace.csv".into());
        assert!(traced.check().is_ok());
    }
}
