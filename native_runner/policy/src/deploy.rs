//! Running a policy on an arm: observations every 20 Hz period, action chunks from an
//! inference worker on its own thread, scheduled by the core's `ChunkSchedule` (receding
//! horizon, inference-delay compensation), EAG conditioning on the running plan's next
//! actions while the hand tracks its target, optional Action-D, and the safety layer: targets
//! checked against the joint limits, a watchdog that holds position while no fresh plan
//! covers a step, a stop on excessive tracking error, and an inference error held safely and
//! reported. The hand's command is made binary with hysteresis (`GripperCommand`); camera
//! images, for a policy that sees them, come from the caller each period (`Observe`); every
//! period's state and target is kept in the report's trace.
//!
//! Two clocks: `Wall` (the fake and the real arm: inference runs while the arm moves) and
//! `Simulated` (the rapier arm: the world waits for inference, and a plan is delivered a
//! fixed number of periods after its observation, as on a robot with that inference time —
//! deterministic, for the experiment).

use std::sync::mpsc;
use std::time::{Duration, Instant};

use volt_core::episode::is_gripper_column;
use volt_core::policy_math::chunk_schedule::{smooth_chunk, ChunkSchedule, EagGate, Plan, Tick};
use volt_core::policy_math::diffusion::Ddim;
use volt_core::robot::{hand_pose, track_hand_target, ArmState, Robot, RobotError, JOINTS, PANDA_LIMITS};

use super::sampler::{sample_chunk, ChunkQuery, NoisePredictor};
use super::{hand_pose_from_features, ActionSpace, PolicySpec};

/// How inference time relates to the arm's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Clock {
    Wall,
    /// Plans arrive this many periods after their observation.
    Simulated {
        inference_delay_steps: usize,
    },
}

/// The periods of the 20 Hz clock a chunk that takes `latency_ms` needs to arrive: rounded up,
/// at least one (a chunk is not there in the period whose observation it answers).
pub fn delay_steps(latency_ms: f64) -> usize {
    let period_ms = 1e3 / volt_core::robot::control::ControlConfig::default().target_hz;
    (latency_ms / period_ms).ceil().max(1.0) as usize
}

/// Deploy settings.
#[derive(Clone, Debug)]
pub struct DeployOptions {
    /// Actions of a plan executed (from its observation step): the action horizon by default.
    pub executed_steps: usize,
    /// Request the next plan when this many of the running plan's actions are left.
    pub request_lead: usize,
    /// EAG's guidance weight; None turns conditioning on the previous plan off.
    pub guidance_weight: Option<f32>,
    pub eag_gate: EagGate,
    /// Action-D: keep every n-th action of each chunk (1 = off).
    pub action_d: usize,
    /// Where Action-D's grid of kept actions starts.
    pub action_d_start: ActionDStart,
    /// Gaussian width (periods) of the local linear smoothing of each chunk's joint targets
    /// along time (0: as sampled).
    pub smooth_sigma_steps: f64,
    /// Cross-fade over this many periods from the replaced plan's actions to a new plan's
    /// (0: switch at once), smoothing the step between chunks.
    pub blend_steps: usize,
    /// A Cartesian policy's inverse kinematics: the damping of its least-squares steps.
    pub ik_damping_m: f64,
    pub max_steps: usize,
    /// Stop when a joint lags its target by more than this.
    pub tracking_stop_rad: f64,
    /// Stop after this many consecutive periods without a plan once one has run (0: never).
    pub watchdog_stop_steps: usize,
    pub clock: Clock,
    pub seed: u64,
    /// How the policy's gripper output commands the hand.
    pub gripper: GripperCommand,
}

/// The hand's command from the policy's gripper output. The policy predicts a width that
/// drifts by millimetres between open and closed and, sampled afresh each chunk, can waver
/// around the middle at the moment of a grasp; like most deployments on the Franka Hand (whose
/// driver is move-or-grasp), the default makes it binary with hysteresis: the hand grasps when
/// the prediction falls below 35 % of the way from the narrowest to the widest width of the
/// training actions, opens to the widest when it rises above 65 %, and keeps its last command
/// in between.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GripperCommand {
    Binary {
        close_below_m: f64,
        open_above_m: f64,
        open_m: f64,
        /// The last command (None before the first).
        closed: Option<bool>,
    },
    /// The predicted width as the target.
    Continuous,
}

/// Where in the trained range of widths the hand closes and opens.
const CLOSE_BELOW: f64 = 0.35;
const OPEN_ABOVE: f64 = 0.65;

impl GripperCommand {
    /// Binary, from the range of the spec's gripper action; continuous where the policy has no
    /// gripper column or it never moved in training.
    pub fn for_spec(spec: &PolicySpec) -> Self {
        let Some((narrowest, widest)) = spec.gripper_action_column().and_then(|c| spec.action_normalizer.range(c))
        else {
            return GripperCommand::Continuous;
        };
        let at = |share: f64| narrowest + share * (widest - narrowest);
        GripperCommand::Binary {
            close_below_m: at(CLOSE_BELOW),
            open_above_m: at(OPEN_ABOVE),
            open_m: widest,
            closed: None,
        }
    }

    /// The width to command for the policy's `predicted_m`.
    pub fn command_m(&mut self, predicted_m: f64) -> f64 {
        match self {
            GripperCommand::Binary { close_below_m, open_above_m, open_m, closed } => {
                let now = if predicted_m < *close_below_m {
                    true
                } else if predicted_m > *open_above_m {
                    false
                } else {
                    // Between the two: as before, or (at first) by the nearer end.
                    closed.unwrap_or(predicted_m < (*close_below_m + *open_above_m) / 2.0)
                };
                *closed = Some(now);
                if now {
                    0.0
                } else {
                    *open_m
                }
            }
            GripperCommand::Continuous => predicted_m,
        }
    }
}

/// Where Action-D's grid of kept actions starts in a chunk whose first `obs_horizon − 1`
/// actions lie before the observation.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionDStart {
    /// Every n-th action from the window's first (past) action on: the first executed action
    /// is the n-th after the window's start.
    #[default]
    Window,
    /// As the paper writes it: a_1, a_{1+n}, a_{1+2n}, … from the action at the observation
    /// step (REFERENCE §1); the past actions stay as they are.
    Current,
}

/// Action-D's kept actions of a chunk: every `n`-th, from where `start` says.
pub fn thin_chunk<T>(actions: Vec<T>, n: usize, start: ActionDStart, obs_horizon: usize) -> Vec<T> {
    let n = n.max(1);
    match start {
        ActionDStart::Window => actions.into_iter().step_by(n).collect(),
        ActionDStart::Current => {
            let past = obs_horizon.saturating_sub(1);
            actions
                .into_iter()
                .enumerate()
                .filter(|(k, _)| *k < past || (k - past).is_multiple_of(n))
                .map(|(_, a)| a)
                .collect()
        }
    }
}

impl DeployOptions {
    pub fn for_spec(spec: &PolicySpec) -> Self {
        DeployOptions {
            executed_steps: spec.preset.action_horizon,
            request_lead: 4,
            guidance_weight: Some(0.5),
            eag_gate: EagGate::default(),
            action_d: 1,
            action_d_start: ActionDStart::Window,
            blend_steps: 0,
            smooth_sigma_steps: 0.0,
            ik_damping_m: DEFAULT_IK_DAMPING_M,
            max_steps: 1200,
            tracking_stop_rad: 0.5,
            watchdog_stop_steps: 0,
            clock: Clock::Wall,
            seed: 0,
            gripper: GripperCommand::for_spec(spec),
        }
    }
}

/// How the stop on excessive tracking error starts its message in `DeployReport::stopped`.
pub const TRACKING_ERROR_STOP: &str = "tracking error";

/// A rollout's `failure` when the tracking-error stop ended it (the other failures are the
/// task's checks: "tipped", "spilled", "short of the bowl"…).
pub const TRACKING_STOP_FAILURE: &str = "tracking-error stop";

/// What a run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DeployReport {
    pub steps: usize,
    pub plans: usize,
    pub refused_plans: usize,
    /// Periods the watchdog held position (no plan covered them).
    pub held_steps: usize,
    pub guided_plans: usize,
    pub inference_ms_p50: f64,
    pub inference_ms_p99: f64,
    pub max_tracking_error_rad: f64,
    /// Periods whose joint targets leave a Cartesian target's hand more than
    /// `IK_MISS_REPORTED_M` short of it (out of reach, or damped near a singularity), and the
    /// largest such distance over the run.
    pub ik_misses: usize,
    pub max_ik_miss_m: f64,
    /// Why the run stopped early (tracking error, watchdog, robot, inference error).
    pub stopped: Option<String>,
    /// Whether `done` said the task was done.
    pub done: bool,
    /// Every period's state and target (for `volt deploy --trace` and `--record`).
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
    /// Every chunk the schedule took, in order (for `volt deploy --record`).
    #[serde(skip)]
    pub chunks: Vec<ChunkRecord>,
}

/// A chunk the schedule took: the period whose observation it answers, the period it arrived
/// (and replaced what ran before), and whether EAG guided it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ChunkRecord {
    pub observed_at_step: u64,
    pub accepted_at_step: u64,
    pub guided: bool,
}

/// One period of a run: the state reached and the target sent (None: held).
#[derive(Clone, Debug)]
pub struct TracePoint {
    pub step: u64,
    pub state: ArmState,
    pub target: Option<([f64; JOINTS], f64)>,
}

/// One observation sent to the inference worker.
struct Request {
    observed_at: u64,
    query: ChunkQuery,
}

/// The observation row of an arm state (state columns are joints then gripper; objects come
/// from `extra`).
fn obs_row(state: &ArmState, spec: &PolicySpec, extra: &[f32]) -> Vec<f32> {
    let mut values: Vec<f64> = state.q_rad.to_vec();
    values.push(state.gripper_m);
    values.truncate(spec.obs.state_columns.len());
    spec.obs.row(&values, extra)
}

/// The damping of a Cartesian policy's inverse kinematics, and its steps per period.
pub const DEFAULT_IK_DAMPING_M: f64 = 0.05;
const IK_STEPS_PER_PERIOD: usize = 20;
/// A shortfall the report counts: the damped steps leave fractions of a millimetre as a rule.
pub const IK_MISS_REPORTED_M: f64 = 0.005;

/// A Cartesian target the inverse kinematics could not reach exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkMiss {
    pub position_error_m: f64,
    pub rotation_error_rad: f64,
}

/// The joint targets (clamped to the limits) of one absolute action row: its first 7 values,
/// or, for a Cartesian policy, damped least-squares steps towards its hand pose from
/// `seed_rad` (the previous target, so that consecutive solutions stay on one branch; the
/// core's `track_hand_target` with `ik_damping_m`). A hand pose not reached — out of reach, or
/// damped near a singularity — gives the joints the steps ended at, as a joint policy's
/// targets past the limits are clamped to them, and how far off they leave the hand.
pub fn joint_target(
    spec: &PolicySpec,
    action: &[f32],
    seed_rad: &[f64; JOINTS],
    ik_damping_m: f64,
) -> Result<([f64; JOINTS], Option<IkMiss>), String> {
    if action.iter().any(|v| !v.is_finite()) {
        return Err("the policy's action is not finite".into());
    }
    let (q, miss) = match spec.action_space {
        ActionSpace::Joints => {
            if action.len() < JOINTS {
                return Err(format!("the policy's action has {} values, not 7 joints", action.len()));
            }
            (std::array::from_fn(|j| action[j] as f64), None)
        }
        ActionSpace::Cartesian => {
            let pose = hand_pose_from_features(action)
                .ok_or("the policy's hand target has no rotation (its two columns are parallel)")?;
            let (q, miss) = track_hand_target(&pose, seed_rad, ik_damping_m, IK_STEPS_PER_PERIOD);
            let miss =
                miss.map(|e| IkMiss { position_error_m: e.position_error_m, rotation_error_rad: e.rotation_error_rad });
            (q, miss)
        }
    };
    Ok((std::array::from_fn(|j| q[j].clamp(PANDA_LIMITS.q_min_rad[j], PANDA_LIMITS.q_max_rad[j])), miss))
}

/// What a run observes besides the arm's state.
pub struct Observe<'a> {
    /// Appended to each observation row (the object poses of a simulated scene).
    pub extra: &'a [f32],
    /// The cameras' view after the last period [cameras × 3 × h × w] in [0, 1], for a policy
    /// that sees images (None: the robot has no cameras).
    pub images: Option<&'a mut dyn FnMut() -> Result<Vec<f32>, String>>,
}

impl<'a> Observe<'a> {
    /// The arm's state (and `extra`), no cameras.
    pub fn state(extra: &'a [f32]) -> Self {
        Observe { extra, images: None }
    }
}

/// Runs `predictor` on `robot` until `done` says so, `max_steps` pass or a safety stop.
pub fn run<P: NoisePredictor + Send>(
    robot: &mut dyn Robot,
    predictor: P,
    spec: &PolicySpec,
    options: &DeployOptions,
    observe: Observe,
    done: &mut dyn FnMut(&ArmState) -> bool,
) -> (DeployReport, P) {
    let extra_obs = observe.extra;
    let mut camera_view = observe.images;
    let m = spec.model.clone();
    let mut report = DeployReport::default();
    let ddim = match Ddim::squaredcos_cap_v2(spec.preset.train.train_diffusion_steps, spec.preset.train.inference_steps)
    {
        Ok(d) => d,
        Err(e) => {
            report.stopped = Some(format!("the policy's diffusion settings: {e}"));
            return (report, predictor);
        }
    };
    let (request_tx, request_rx) = mpsc::channel::<Request>();
    let (plan_tx, plan_rx) = mpsc::channel::<Result<(Plan<Vec<f32>>, f64), String>>();
    let (action_d, action_d_start) = (options.action_d.max(1), options.action_d_start);
    let worker_spec = spec.clone();
    let smoothed_columns: Vec<usize> =
        (0..spec.action_columns.len()).filter(|&c| !is_gripper_column(&spec.action_columns[c])).collect();
    let smooth_sigma_steps = options.smooth_sigma_steps;
    let mut schedule: ChunkSchedule<Vec<f32>> =
        ChunkSchedule::new(m.obs_horizon, options.executed_steps, options.request_lead);
    let mut latencies = Vec::new();
    let mut history: Vec<Vec<f32>> = Vec::new();
    let mut image_history: Vec<Vec<f32>> = Vec::new();
    let mut gripper_command = options.gripper;
    let mut rng = fastrand::Rng::with_seed(options.seed);
    let mut last_target: Option<[f64; JOINTS]> = None;
    let mut held_in_a_row = 0usize;
    let mut in_flight = false;
    // Whether EAG guided each chunk asked for, by the period it observes.
    let mut requested_guided: std::collections::HashMap<u64, bool> = std::collections::HashMap::new();
    let mut pending: Vec<(u64, Plan<Vec<f32>>)> = Vec::new();

    let predictor = std::thread::scope(|scope| {
        let worker = scope.spawn(move || {
            let mut predictor = predictor;
            for request in request_rx {
                let started = Instant::now();
                let result = sample_chunk(&mut predictor, &worker_spec, &ddim, &request.query).map(|trace| {
                    let mut actions = trace.actions;
                    smooth_chunk(&mut actions, &smoothed_columns, smooth_sigma_steps);
                    let actions = thin_chunk(actions, action_d, action_d_start, m.obs_horizon);
                    (Plan { observed_at: request.observed_at, actions }, started.elapsed().as_secs_f64() * 1e3)
                });
                if plan_tx.send(result).is_err() {
                    break;
                }
            }
            predictor
        });

        let mut state = match robot.state() {
            Ok(s) => s,
            Err(e) => {
                report.stopped = Some(e.to_string());
                drop(request_tx);
                return worker.join().expect("the inference thread does not panic");
            }
        };
        for step in 0..options.max_steps as u64 {
            history.push(obs_row(&state, spec, extra_obs));
            if history.len() > m.obs_horizon {
                history.remove(0);
            }
            if m.image.is_some() {
                match camera_view.as_mut().map(|view| view()) {
                    Some(Ok(images)) => image_history.push(images),
                    Some(Err(e)) => report.stopped = Some(format!("the cameras failed: {e}; the arm was held")),
                    None => report.stopped = Some("the policy sees cameras but the robot has none".into()),
                }
                if image_history.len() > m.obs_horizon {
                    image_history.remove(0);
                }
            }
            // Plans that came in.
            let mut arrived = Vec::new();
            match options.clock {
                Clock::Wall => {
                    while let Ok(result) = plan_rx.try_recv() {
                        arrived.push(result);
                    }
                }
                Clock::Simulated { inference_delay_steps } => {
                    if in_flight && pending.is_empty() {
                        // The world waits for the worker; the plan counts as arriving later.
                        if let Ok(result) = plan_rx.recv() {
                            match result {
                                Ok((plan, ms)) => {
                                    latencies.push(ms);
                                    pending.push((plan.observed_at + inference_delay_steps as u64, plan));
                                }
                                Err(e) => arrived.push(Err(e)),
                            }
                        }
                    }
                    if let Some(k) = pending.iter().position(|(at, _)| *at <= step) {
                        let (_, plan) = pending.remove(k);
                        arrived.push(Ok((plan, f64::NAN)));
                    }
                }
            }
            for result in arrived {
                in_flight = false;
                match result {
                    Ok((plan, ms)) => {
                        if ms.is_finite() {
                            latencies.push(ms);
                        }
                        report.plans += 1;
                        let observed_at_step = plan.observed_at;
                        if schedule.accept(plan, step).is_err() {
                            report.refused_plans += 1;
                        } else {
                            let guided = requested_guided.remove(&observed_at_step).unwrap_or(false);
                            report.chunks.push(ChunkRecord { observed_at_step, accepted_at_step: step, guided });
                        }
                    }
                    Err(e) => {
                        report.stopped = Some(format!("inference failed: {e}; the arm was held"));
                    }
                }
            }
            if report.stopped.is_some() {
                let _ = robot.hold();
                break;
            }
            let (tick, request) = schedule.tick(step);
            if request && !in_flight {
                let mut obs = Vec::with_capacity(m.obs_horizon * m.obs_dim);
                let mut images = m.image.as_ref().map(|_| Vec::new());
                for k in 0..m.obs_horizon {
                    // Before To observations exist, the first is repeated (as in training).
                    let i = (k + history.len()).saturating_sub(m.obs_horizon);
                    obs.extend(&history[i.min(history.len() - 1)]);
                    if let Some(images) = &mut images {
                        let i = (k + image_history.len()).saturating_sub(m.obs_horizon);
                        images.extend(&image_history[i.min(image_history.len() - 1)]);
                    }
                }
                let window_start = (step + 1).saturating_sub(m.obs_horizon as u64);
                let future_rows = schedule.future_actions(window_start, m.future_horizon);
                // EAG conditions on the previous chunk's next actions at the policy's own rate;
                // a chunk thinned by Action-D has none, so Action-D runs unguided.
                let guides = match (options.guidance_weight, last_target) {
                    (Some(_), Some(target))
                        if action_d == 1 && future_rows.len() == m.future_horizon && m.future_horizon > 0 =>
                    {
                        options.eag_gate.guides(&hand_pose(&target), &hand_pose(&state.q_rad))
                    }
                    _ => false,
                };
                report.guided_plans += guides as usize;
                let query = ChunkQuery {
                    obs,
                    images,
                    future: guides.then(|| future_rows.concat()),
                    guidance_weight: options.guidance_weight.unwrap_or(0.0),
                    noise: super::proxy::normal_noise(&mut rng, m.pred_horizon * m.action_dim),
                };
                if request_tx.send(Request { observed_at: step, query }).is_ok() {
                    in_flight = true;
                    requested_guided.insert(step, guides);
                }
            }
            let mut sent = None;
            let result = match tick {
                Tick::Act(mut action) => {
                    held_in_a_row = 0;
                    if let Some((old, weight)) = schedule.fading(step, options.blend_steps) {
                        for (value, old) in action.iter_mut().zip(&old) {
                            *value = (*value as f64 * (1.0 - weight) + *old as f64 * weight) as f32;
                        }
                    }
                    let seed = last_target.unwrap_or(state.q_rad);
                    match joint_target(spec, &action, &seed, options.ik_damping_m) {
                        Err(why) => Err(RobotError::BadTarget(format!("step {step}: {why}"))),
                        Ok((q, miss)) => {
                            if let Some(miss) = miss {
                                report.max_ik_miss_m = report.max_ik_miss_m.max(miss.position_error_m);
                                report.ik_misses += (miss.position_error_m > IK_MISS_REPORTED_M) as usize;
                            }
                            let gripper = spec
                                .gripper_action_column()
                                .and_then(|c| action.get(c))
                                .map_or(state.gripper_m, |g| gripper_command.command_m(*g as f64));
                            last_target = Some(q);
                            sent = Some((q, gripper));
                            robot.step(q, gripper)
                        }
                    }
                }
                Tick::Hold => {
                    report.held_steps += 1;
                    held_in_a_row += 1;
                    if options.watchdog_stop_steps > 0
                        && report.plans > 0
                        && held_in_a_row >= options.watchdog_stop_steps
                    {
                        report.stopped =
                            Some(format!("watchdog: no fresh plan for {held_in_a_row} periods; the arm was held"));
                    }
                    robot.hold()
                }
            };
            report.steps += 1;
            match result {
                Ok(next) => {
                    state = next;
                    report.trace.push(TracePoint { step, state, target: sent });
                }
                Err(e) => {
                    report.stopped = Some(e.to_string());
                    let _ = robot.hold();
                    break;
                }
            }
            if let Some(target) = last_target {
                let error = (0..JOINTS).map(|j| (target[j] - state.q_rad[j]).abs()).fold(0.0, f64::max);
                report.max_tracking_error_rad = report.max_tracking_error_rad.max(error);
                if error > options.tracking_stop_rad && report.stopped.is_none() {
                    report.stopped = Some(format!(
                        "{TRACKING_ERROR_STOP} {error:.3} rad exceeds the stop at {:.3} rad; the arm was held",
                        options.tracking_stop_rad
                    ));
                }
            }
            if report.stopped.is_some() {
                let _ = robot.hold();
                break;
            }
            if done(&state) {
                report.done = true;
                break;
            }
            if options.clock == Clock::Wall {
                // The backend's step paces the loop; this only yields to the worker.
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        drop(request_tx);
        worker.join().expect("the inference thread does not panic")
    });
    (report.inference_ms_p50, report.inference_ms_p99) = super::percentiles(&mut latencies);
    (report, predictor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::{FakeArmConfig, FakeRobot};
    use crate::sampler::NetInput;
    use crate::test_support::spec;
    use volt_core::sim::demonstrator::start_configuration;

    /// Predicts zero noise after `delay`, and fails from call `fail_at` on.
    struct Scripted {
        delay: Duration,
        fail_at: Option<usize>,
        calls: usize,
    }

    impl NoisePredictor for Scripted {
        fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String> {
            self.calls += 1;
            if self.fail_at.is_some_and(|n| self.calls >= n) {
                return Err("the accelerator went away".into());
            }
            std::thread::sleep(self.delay);
            Ok(inputs.iter().map(|i| vec![0.0; i.sample.len()]).collect())
        }
    }

    fn fake_arm() -> FakeRobot {
        FakeRobot::new(FakeArmConfig::default(), start_configuration().unwrap())
    }

    fn options(spec: &PolicySpec) -> DeployOptions {
        DeployOptions { max_steps: 12, tracking_stop_rad: 10.0, guidance_weight: None, ..DeployOptions::for_spec(spec) }
    }

    #[test]
    fn the_gripper_is_binary_with_hysteresis_over_the_trained_widths() {
        let mut spec = spec();
        // Gripper widths from 0.06 (closed on an object) to 0.08 m (open): close below 0.067,
        // open above 0.073.
        spec.action_normalizer.scale[JOINTS] = 100.0;
        spec.action_normalizer.offset[JOINTS] = -7.0;
        let mut command = GripperCommand::for_spec(&spec);
        let GripperCommand::Binary { close_below_m, open_above_m, open_m, .. } = command else { panic!("{command:?}") };
        assert!((close_below_m - 0.067).abs() < 1e-6 && (open_above_m - 0.073).abs() < 1e-6, "{command:?}");
        assert!((open_m - 0.08).abs() < 1e-6);
        assert_eq!(command.command_m(0.071), open_m, "at first, the nearer end");
        assert_eq!(command.command_m(0.068), open_m, "open until the prediction falls below 35 %");
        assert_eq!(command.command_m(0.066), 0.0);
        assert_eq!(command.command_m(0.072), 0.0, "closed until it rises above 65 %");
        assert_eq!(command.command_m(0.074), open_m);
        // A gripper column that never moved in training stays continuous.
        spec.action_normalizer.scale[JOINTS] = 1.0;
        assert_eq!(GripperCommand::for_spec(&spec), GripperCommand::Continuous);
        assert_eq!(GripperCommand::Continuous.command_m(0.031), 0.031);
    }

    #[test]
    fn a_cartesian_action_becomes_the_joints_that_reach_its_hand_pose() {
        let mut spec = spec();
        spec.action_space = ActionSpace::Cartesian;
        let seed = start_configuration().unwrap();
        let mut goal = seed;
        goal[0] += 0.05;
        goal[3] -= 0.04;
        let mut action: Vec<f32> = crate::hand_pose_features(&goal).to_vec();
        action.push(0.08);
        let (q, miss) = joint_target(&spec, &action, &seed, DEFAULT_IK_DAMPING_M).unwrap();
        let (reached, wanted) = (hand_pose(&q), hand_pose(&goal));
        assert!((reached.translation.vector - wanted.translation.vector).norm() < 1e-4);
        assert!(reached.rotation.angle_to(&wanted.rotation) < 1e-3);
        // A 2 cm move within one period's damped steps: left short by under 0.1 mm.
        assert!(miss.is_none_or(|m| m.position_error_m < 1e-4), "{miss:?}");
        // Two metres away is out of reach: the nearest joints, within the limits, and the miss.
        let mut far = action.clone();
        far[0] += 2.0;
        let (q, miss) = joint_target(&spec, &far, &seed, DEFAULT_IK_DAMPING_M).unwrap();
        assert!(miss.is_some_and(|m| m.position_error_m > 1.0), "{miss:?}");
        assert_eq!(PANDA_LIMITS.position_violation(&q), None);
        // Parallel columns are no rotation.
        let mut parallel = action.clone();
        parallel.copy_within(3..6, 6);
        assert!(joint_target(&spec, &parallel, &seed, DEFAULT_IK_DAMPING_M).unwrap_err().contains("rotation"));
        // A joint policy's action is its first 7 values, clamped to the limits.
        spec.action_space = ActionSpace::Joints;
        let mut joints: Vec<f32> = goal.iter().map(|v| *v as f32).collect();
        joints[0] = 9.0;
        assert_eq!(joint_target(&spec, &joints, &seed, DEFAULT_IK_DAMPING_M).unwrap().0[0], PANDA_LIMITS.q_max_rad[0]);
    }

    #[test]
    fn fast_inference_keeps_every_period_covered_after_the_first_plan() {
        let spec = spec();
        let predictor = Scripted { delay: Duration::ZERO, fail_at: None, calls: 0 };
        let (report, _) = run(&mut fake_arm(), predictor, &spec, &options(&spec), Observe::state(&[]), &mut |_| false);
        assert_eq!(report.steps, 12);
        assert!(report.plans >= 3, "{report:?}");
        assert!(report.held_steps <= 2, "only the first periods wait for a plan: {report:?}");
        assert!(report.stopped.is_none());
        assert_eq!(report.trace.len(), 12, "one trace point per period");
        assert!(report.trace[0].target.is_none() && report.trace[11].target.is_some());
    }

    #[test]
    fn the_watchdog_holds_while_no_plan_comes_and_stops_when_asked() {
        let spec = spec();
        // Each chunk takes 10 DDIM steps × 40 ms = 0.4 s: eight 50 ms periods.
        let predictor = Scripted { delay: Duration::from_millis(40), fail_at: None, calls: 0 };
        let mut options = options(&spec);
        options.max_steps = 30;
        options.watchdog_stop_steps = 5;
        let (report, _) = run(&mut fake_arm(), predictor, &spec, &options, Observe::state(&[]), &mut |_| false);
        assert!(report.held_steps >= 5, "{report:?}");
        assert!(report.stopped.as_deref().is_some_and(|s| s.contains("watchdog")), "{report:?}");
    }

    #[test]
    fn an_inference_error_mid_run_holds_the_arm_and_is_reported() {
        let spec = spec();
        let predictor = Scripted { delay: Duration::ZERO, fail_at: Some(15), calls: 0 };
        let mut arm = fake_arm();
        let mut options = options(&spec);
        options.max_steps = 40;
        let (report, _) = run(&mut arm, predictor, &spec, &options, Observe::state(&[]), &mut |_| false);
        assert!(report.plans >= 1);
        let stopped = report.stopped.expect("the run stops");
        assert!(stopped.contains("inference failed") && stopped.contains("accelerator"), "{stopped}");
        assert!(report.steps < 40);
    }

    #[test]
    fn the_simulated_clock_delivers_plans_a_fixed_number_of_periods_late() {
        let spec = spec();
        let mut options = options(&spec);
        options.clock = Clock::Simulated { inference_delay_steps: 2 };
        let run_once = || {
            let predictor = Scripted { delay: Duration::ZERO, fail_at: None, calls: 0 };
            let mut arm = fake_arm();
            run(&mut arm, predictor, &spec, &options, Observe::state(&[]), &mut |_| false).0
        };
        let (a, b) = (run_once(), run_once());
        // The first plan, observed at step 0, arrives at step 2: steps 0 and 1 hold.
        assert_eq!(a.held_steps, 2, "{a:?}");
        assert_eq!((a.plans, a.held_steps, a.refused_plans), (b.plans, b.held_steps, b.refused_plans));
    }

    #[test]
    fn action_d_keeps_every_nth_action_from_the_window_or_from_the_observation() {
        let chunk: Vec<usize> = (0..8).collect();
        // To = 2: action 1 is the observation step's (the paper's a_1).
        assert_eq!(thin_chunk(chunk.clone(), 4, ActionDStart::Window, 2), [0, 4]);
        assert_eq!(thin_chunk(chunk.clone(), 4, ActionDStart::Current, 2), [0, 1, 5]);
        assert_eq!(thin_chunk(chunk.clone(), 2, ActionDStart::Current, 2), [0, 1, 3, 5, 7]);
        assert_eq!(thin_chunk(chunk.clone(), 1, ActionDStart::Current, 2), chunk);
        assert_eq!(thin_chunk(chunk, 3, ActionDStart::Current, 1), [0, 3, 6]);
    }

    #[test]
    fn action_d_asks_for_the_next_chunk_when_its_thinned_chunk_runs_out_and_runs_unguided() {
        let spec = spec();
        // To = 2, 8 predicted, 4 executed; ×2 leaves 4 actions, 3 of them from the observation
        // on. Delivered 2 periods late, a plan covers 2 periods: asked for with 1 left, the next
        // arrives after one held period (with the action horizon's 4 counted, after two).
        let mut options = options(&spec);
        options.clock = Clock::Simulated { inference_delay_steps: 2 };
        options.max_steps = 40;
        options.request_lead = 1;
        options.action_d = 2;
        options.guidance_weight = Some(0.5);
        // The gate always open: only Action-D turns the guidance off.
        options.eag_gate = EagGate { position_m: f64::INFINITY, orientation_rad: f64::INFINITY };
        let predictor = Scripted { delay: Duration::ZERO, fail_at: None, calls: 0 };
        let (report, _) = run(&mut fake_arm(), predictor, &spec, &options, Observe::state(&[]), &mut |_| false);
        assert!(report.stopped.is_none(), "{report:?}");
        assert!(report.held_steps <= 2 + 38 / 2 + 1, "one period in two held at most: {report:?}");
        assert_eq!(report.guided_plans, 0, "{report:?}");
        // At the policy's own rate the same plans are guided.
        options.action_d = 1;
        let predictor = Scripted { delay: Duration::ZERO, fail_at: None, calls: 0 };
        let (report, _) = run(&mut fake_arm(), predictor, &spec, &options, Observe::state(&[]), &mut |_| false);
        assert!(report.guided_plans > 0, "{report:?}");
    }

    #[test]
    fn a_chunk_arrives_after_its_latency_in_whole_periods_and_never_in_its_own() {
        assert_eq!(delay_steps(0.0), 1);
        assert_eq!(delay_steps(3.5), 1);
        assert_eq!(delay_steps(50.0), 1);
        assert_eq!(delay_steps(50.1), 2);
        assert_eq!(delay_steps(146.0), 3);
        assert_eq!(delay_steps(f64::NAN), 1);
    }
}
