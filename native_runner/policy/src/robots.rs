//! The backends of the core's `Robot` trait that `volt deploy` drives: the simulated Franka
//! (the core's rapier scene of a task, with its success predicate, and optionally its cameras
//! rendered offscreen for a policy that sees images) and a fake arm with
//! configurable latency, jitter, dropped commands and faults (what the tests drive the
//! watchdog and the tracking-error stop with). The real Franka is reached through
//! `franka://IP`, which needs a build with a Franka driver (see
//! docs/guide/real-robot.md).

use std::cell::{Cell, RefCell};
use std::rc::Rc;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;

use volt_core::robot::{ArmState, Robot, RobotError, JOINTS, PANDA_LIMITS};
use volt_core::sim::demonstrator::start_configuration;
use volt_core::sim::franka::GRIPPER_MAX_WIDTH_M;
use volt_core::sim::replay::GRIP_SQUEEZE_M;
use volt_core::sim::scene::{Scene, SimConfig};
use volt_core::sim::tasks::{Layout, Outcome, TaskMonitor};
use volt_core::sim::view::{scene_primitives, view_projection, CameraSpec};

use crate::data::chw_bytes;
use volt_render::offscreen::Offscreen;

/// One observation's camera images [cameras × 3 × h × w] in [0, 1], or why rendering failed.
pub type CameraView = Result<Vec<f32>, String>;

/// The simulated cameras a policy sees, rendered as its training frames were: at the recorded
/// size, JPEG-compressed as `volt sim demos` stores them, scaled to the policy's size.
pub struct SimCameras {
    pub offscreen: Offscreen,
    /// The cameras as recorded, in the policy's order (all of one size: the offscreen target's).
    pub specs: Vec<CameraSpec>,
    /// The policy's image size (width, height).
    pub size_px: (u32, u32),
}

impl SimCameras {
    /// One observation's images [cameras × 3 × h × w] in [0, 1].
    fn render(&mut self, scene: &Scene, layout: &Layout) -> CameraView {
        let primitives = scene_primitives(scene, layout);
        let (q, _) = scene.measured();
        let tcp = volt_core::robot::hand_pose(&q);
        let mut out = Vec::new();
        for camera in &self.specs {
            let jpeg = self
                .offscreen
                .render_jpeg(&primitives, &view_projection(camera, &tcp))
                .map_err(|e| format!("camera {}: {e}", camera.name))?;
            let stored = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
                .map_err(|e| format!("camera {}: {e}", camera.name))?
                .to_rgb8();
            let scaled =
                image::imageops::resize(&stored, self.size_px.0, self.size_px.1, image::imageops::FilterType::Triangle);
            out.extend(chw_bytes(&scaled).into_iter().map(|b| b as f32 / 255.0));
        }
        Ok(out)
    }
}

/// The simulated arm in a task's scene.
pub struct SimRobot {
    scene: Scene,
    monitor: TaskMonitor,
    period_s: f64,
    last_target: ([f64; JOINTS], f64),
    /// Whether the task is done now (shared with the caller's stop condition).
    pub success: Rc<Cell<bool>>,
    /// Seconds at which the task was done and stayed done.
    pub done_since_s: Option<f64>,
    layout: Layout,
    cameras: Option<SimCameras>,
    /// The cameras' view after the last period (shared with the deploy loop), or why it failed.
    pub images: Rc<RefCell<Option<CameraView>>>,
    /// Every period of the rollout, when it is to be recorded.
    log: Option<RunLog>,
    /// The target sent this period (None: held).
    sent: Option<[f64; JOINTS + 1]>,
}

/// A simulated rollout period by period, from the first observation on: what `volt deploy
/// --record` renders and writes. Frame k is the state after k periods.
#[derive(Clone, Debug, Default)]
pub struct RunLog {
    pub times_s: Vec<f64>,
    /// The 7 joints (rad), then the gripper's width (m).
    pub states: Vec<[f64; JOINTS + 1]>,
    /// The target sent in the period that ended at this frame (None: held; the first frame's
    /// is None).
    pub targets: Vec<Option<[f64; JOINTS + 1]>>,
    /// Each object's pose, in the layout's order.
    pub object_poses: Vec<Vec<Isometry3<f64>>>,
}

impl SimRobot {
    pub fn new(layout: &Layout, sim: &SimConfig) -> Result<Self, String> {
        let q0 = start_configuration().map_err(|e| e.to_string())?;
        let scene = Scene::new(sim, &layout.objects, q0, GRIPPER_MAX_WIDTH_M).map_err(|e| e.to_string())?;
        Ok(SimRobot {
            scene,
            monitor: TaskMonitor::new(layout),
            period_s: 1.0 / sim.control.target_hz,
            last_target: (q0, GRIPPER_MAX_WIDTH_M),
            success: Rc::new(Cell::new(false)),
            done_since_s: None,
            layout: layout.clone(),
            cameras: None,
            images: Rc::new(RefCell::new(None)),
            log: None,
            sent: None,
        })
    }

    /// Keeps every period's state, target and object poses (the first frame at once).
    pub fn with_log(mut self) -> Self {
        self.log = Some(RunLog::default());
        self.log_frame();
        self
    }

    /// The periods logged since [`SimRobot::with_log`] (None when not asked for).
    pub fn take_log(&mut self) -> Option<RunLog> {
        self.log.take()
    }

    fn log_frame(&mut self) {
        let Some(log) = &mut self.log else {
            return;
        };
        let (q, width_m) = self.scene.measured();
        let mut state = [0.0; JOINTS + 1];
        state[..JOINTS].copy_from_slice(&q);
        state[JOINTS] = width_m;
        log.times_s.push(self.scene.time_s);
        log.states.push(state);
        log.targets.push(self.sent.take());
        log.object_poses.push(self.scene.objects.iter().map(|o| self.scene.pose_of(&o.spec.name)).collect());
    }

    /// Renders `cameras` after every period into `images` (the first view at once).
    pub fn with_cameras(mut self, cameras: SimCameras) -> Self {
        self.cameras = Some(cameras);
        self.render_cameras();
        self
    }

    /// The camera rig back, for the next rollout.
    pub fn into_cameras(self) -> Option<SimCameras> {
        self.cameras
    }

    fn render_cameras(&mut self) {
        if let Some(cameras) = &mut self.cameras {
            *self.images.borrow_mut() = Some(cameras.render(&self.scene, &self.layout));
        }
    }

    /// The task's outcome now.
    pub fn outcome(&self) -> Outcome {
        self.monitor.outcome(&self.scene)
    }

    fn observe(&mut self) -> ArmState {
        self.monitor.observe(&self.scene, self.period_s);
        self.render_cameras();
        self.log_frame();
        let success = self.monitor.outcome(&self.scene).success;
        self.success.set(success);
        if success {
            self.done_since_s.get_or_insert(self.scene.time_s);
        } else {
            self.done_since_s = None;
        }
        let (q_rad, gripper_m) = self.scene.measured();
        ArmState { q_rad, gripper_m, time_s: self.scene.time_s }
    }
}

impl Robot for SimRobot {
    fn state(&mut self) -> Result<ArmState, RobotError> {
        let (q_rad, gripper_m) = self.scene.measured();
        Ok(ArmState { q_rad, gripper_m, time_s: self.scene.time_s })
    }

    fn step(&mut self, q_target_rad: [f64; JOINTS], gripper_m: f64) -> Result<ArmState, RobotError> {
        PANDA_LIMITS.check_target(&q_target_rad)?;
        let width = gripper_m.clamp(0.0, GRIPPER_MAX_WIDTH_M);
        self.last_target = (q_target_rad, width);
        let mut sent = [0.0; JOINTS + 1];
        sent[..JOINTS].copy_from_slice(&q_target_rad);
        sent[JOINTS] = width;
        self.sent = Some(sent);
        // A hand told to open fully opens fully, as the demonstrator's did (its open width is
        // what the policy saw); a narrower width keeps squeezing what it holds, as in replay.
        let squeezed = if width >= GRIPPER_MAX_WIDTH_M - 1e-3 { width } else { width - GRIP_SQUEEZE_M };
        self.scene.step_target(q_target_rad, squeezed);
        Ok(self.observe())
    }

    fn hold(&mut self) -> Result<ArmState, RobotError> {
        self.scene.hold(self.period_s);
        Ok(self.observe())
    }
}

/// How the fake arm misbehaves.
#[derive(Clone, Debug, PartialEq)]
pub struct FakeArmConfig {
    /// Added to every period (a slow link).
    pub latency_ms: f64,
    /// Uniform extra delay up to this much.
    pub jitter_ms: f64,
    /// Probability that a command is lost (the arm keeps the previous target).
    pub drop_probability: f64,
    /// Joint 1 stops moving after this many periods (a blocked joint: tracking error grows).
    pub stuck_after: Option<usize>,
    /// The link fails after this many periods.
    pub unreachable_after: Option<usize>,
    /// Fraction of the distance to the target covered per period.
    pub tracking: f64,
    pub seed: u64,
}

impl Default for FakeArmConfig {
    fn default() -> Self {
        FakeArmConfig {
            latency_ms: 0.0,
            jitter_ms: 0.0,
            drop_probability: 0.0,
            stuck_after: None,
            unreachable_after: None,
            tracking: 0.6,
            seed: 0,
        }
    }
}

/// A fake arm on the wall clock: each period takes 50 ms plus the configured latency.
pub struct FakeRobot {
    pub config: FakeArmConfig,
    q_rad: [f64; JOINTS],
    gripper_m: f64,
    target: ([f64; JOINTS], f64),
    steps: usize,
    pub dropped: usize,
    rng: fastrand::Rng,
    started: Instant,
    period_s: f64,
}

impl FakeRobot {
    pub fn new(config: FakeArmConfig, q0: [f64; JOINTS]) -> Self {
        FakeRobot {
            rng: fastrand::Rng::with_seed(config.seed),
            config,
            q_rad: q0,
            gripper_m: GRIPPER_MAX_WIDTH_M,
            target: (q0, GRIPPER_MAX_WIDTH_M),
            steps: 0,
            dropped: 0,
            started: Instant::now(),
            period_s: 0.05,
        }
    }

    fn period(&mut self) -> Result<ArmState, RobotError> {
        self.steps += 1;
        if self.config.unreachable_after.is_some_and(|n| self.steps > n) {
            return Err(RobotError::Unreachable(format!(
                "the fake arm's link went down after {} periods",
                self.steps - 1
            )));
        }
        let delay_ms = self.period_s * 1e3 + self.config.latency_ms + self.rng.f64() * self.config.jitter_ms;
        std::thread::sleep(Duration::from_secs_f64(delay_ms / 1e3));
        let stuck = self.config.stuck_after.is_some_and(|n| self.steps > n);
        for j in 0..JOINTS {
            if !(stuck && j == 0) {
                self.q_rad[j] += (self.target.0[j] - self.q_rad[j]) * self.config.tracking;
            }
        }
        self.gripper_m += (self.target.1 - self.gripper_m) * self.config.tracking;
        Ok(ArmState { q_rad: self.q_rad, gripper_m: self.gripper_m, time_s: self.started.elapsed().as_secs_f64() })
    }
}

impl Robot for FakeRobot {
    fn state(&mut self) -> Result<ArmState, RobotError> {
        Ok(ArmState { q_rad: self.q_rad, gripper_m: self.gripper_m, time_s: self.started.elapsed().as_secs_f64() })
    }

    fn step(&mut self, q_target_rad: [f64; JOINTS], gripper_m: f64) -> Result<ArmState, RobotError> {
        if self.rng.f64() < self.config.drop_probability {
            self.dropped += 1;
        } else {
            self.target = (q_target_rad, gripper_m);
        }
        self.period()
    }

    fn hold(&mut self) -> Result<ArmState, RobotError> {
        self.target = (self.q_rad, self.gripper_m);
        self.period()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use volt_core::sim::tasks::{layout, TaskKind};

    #[test]
    fn the_simulated_hand_opens_fully_when_told_and_closes_on_nothing_when_told_to_grasp() {
        let mut robot = SimRobot::new(&layout(TaskKind::PickAndPlace, 0), &SimConfig::default()).unwrap();
        let q = robot.state().unwrap().q_rad;
        let mut state = robot.state().unwrap();
        for _ in 0..10 {
            state = robot.step(q, GRIPPER_MAX_WIDTH_M).unwrap();
        }
        // Open as the demonstrator's hand was, not a squeeze narrower.
        assert!(state.gripper_m > GRIPPER_MAX_WIDTH_M - 1e-3, "{}", state.gripper_m);
        for _ in 0..20 {
            state = robot.step(q, 0.0).unwrap();
        }
        assert!(state.gripper_m < 0.005, "{}", state.gripper_m);
        assert!(robot.step([9.0; JOINTS], 0.0).is_err(), "targets outside the joint ranges are refused");
    }
}
