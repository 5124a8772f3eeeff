//! The real Franka Panda as a core `Robot` (cargo feature `franka`), over the libfranka-rs
//! crate: a thread runs libfranka's 1 kHz joint-position loop, filling in each 20 Hz target
//! with the core's interpolator and limit shaper (libfranka's own rate limiter on top); the
//! gripper moves on a thread of its own (its commands block for the whole motion).
//!
//! Compiled in CI; never run here (no arm). docs/guide/real-robot.md gives the
//! procedure for a first test on hardware.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use franka::{Finishable, JointPositions, RobotState};
use volt_core::robot::control::{ControlConfig, LimitShaper, TargetInterpolator};
use volt_core::robot::{ArmState, Robot, RobotError, JOINTS, PANDA_LIMITS};

/// What the control thread and the 20 Hz caller share.
struct Shared {
    /// The newest target and its sequence number.
    target: [f64; JOINTS],
    sequence: u64,
    measured: [f64; JOINTS],
    stop: bool,
    /// Why the control loop ended (a reflex, a lost connection).
    failure: Option<String>,
}

/// The arm at `address`, under joint-position control.
pub struct FrankaRobot {
    shared: Arc<Mutex<Shared>>,
    gripper: mpsc::Sender<f64>,
    gripper_width_m: Arc<Mutex<f64>>,
    last_width_m: f64,
    next_tick: Instant,
    started: Instant,
    period_s: f64,
    control: Option<std::thread::JoinHandle<()>>,
}

fn failure(e: impl std::fmt::Display) -> RobotError {
    RobotError::Unreachable(e.to_string())
}

impl FrankaRobot {
    /// Connects to the arm and its hand and starts the 1 kHz loop holding the current pose.
    pub fn connect(address: &str, config: ControlConfig) -> Result<Self, RobotError> {
        let mut robot = franka::Robot::new(address, None, None).map_err(failure)?;
        let q0 = robot.read_once().map_err(failure)?.q;
        let mut gripper = franka::Gripper::new(address).map_err(failure)?;
        let width0 = gripper.read_once().map_err(failure)?.width;
        let shared = Arc::new(Mutex::new(Shared { target: q0, sequence: 0, measured: q0, stop: false, failure: None }));

        let loop_shared = shared.clone();
        let control = std::thread::spawn(move || {
            let mut interpolator = TargetInterpolator::new(&config, q0);
            let mut shaper = LimitShaper::new(&config, &PANDA_LIMITS, q0);
            let (mut seen, mut since_push_s) = (0u64, 0.0f64);
            let callback = |state: &RobotState, step: &Duration| -> JointPositions {
                since_push_s += step.as_secs_f64();
                let mut shared = loop_shared.lock().expect("the control state lock");
                shared.measured = state.q;
                if shared.sequence != seen {
                    seen = shared.sequence;
                    interpolator.push(shared.target);
                    since_push_s = 0.0;
                }
                let (q, dq) = interpolator.sample(since_push_s);
                let (q_cmd, _) = shaper.step(&q, &dq);
                let mut command = JointPositions::new(q_cmd);
                command.set_motion_finished(shared.stop);
                command
            };
            if let Err(e) = robot.control_joint_positions(callback, None, Some(true), None) {
                loop_shared.lock().expect("the control state lock").failure = Some(e.to_string());
            }
        });

        let (gripper_tx, gripper_rx) = mpsc::channel::<f64>();
        let gripper_width_m = Arc::new(Mutex::new(width0));
        let width = gripper_width_m.clone();
        std::thread::spawn(move || {
            while let Ok(mut target) = gripper_rx.recv() {
                // Only the newest width matters.
                while let Ok(newer) = gripper_rx.try_recv() {
                    target = newer;
                }
                let _ = if target < 0.01 {
                    gripper.grasp(0.0, 0.1, 40.0, None, Some(0.08)).map(|_| ())
                } else {
                    gripper.move_gripper(target, 0.1).map(|_| ())
                };
                if let Ok(state) = gripper.read_once() {
                    *width.lock().expect("the gripper width lock") = state.width;
                }
            }
        });

        Ok(FrankaRobot {
            shared,
            gripper: gripper_tx,
            gripper_width_m,
            last_width_m: width0,
            next_tick: Instant::now(),
            started: Instant::now(),
            period_s: 1.0 / config.target_hz,
            control: Some(control),
        })
    }

    /// Waits for the next period and reads the arm.
    fn tick(&mut self) -> Result<ArmState, RobotError> {
        self.next_tick += Duration::from_secs_f64(self.period_s);
        if let Some(wait) = self.next_tick.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let shared = self.shared.lock().expect("the control state lock");
        if let Some(reason) = &shared.failure {
            return Err(RobotError::Stopped(format!("libfranka: {reason}")));
        }
        Ok(ArmState {
            q_rad: shared.measured,
            gripper_m: *self.gripper_width_m.lock().expect("the gripper width lock"),
            time_s: self.started.elapsed().as_secs_f64(),
        })
    }
}

impl Robot for FrankaRobot {
    fn state(&mut self) -> Result<ArmState, RobotError> {
        let shared = self.shared.lock().expect("the control state lock");
        Ok(ArmState {
            q_rad: shared.measured,
            gripper_m: *self.gripper_width_m.lock().expect("the gripper width lock"),
            time_s: self.started.elapsed().as_secs_f64(),
        })
    }

    fn step(&mut self, q_target_rad: [f64; JOINTS], gripper_m: f64) -> Result<ArmState, RobotError> {
        PANDA_LIMITS.check_target(&q_target_rad)?;
        {
            let mut shared = self.shared.lock().expect("the control state lock");
            shared.target = q_target_rad;
            shared.sequence += 1;
        }
        if (gripper_m - self.last_width_m).abs() > 0.005 {
            self.last_width_m = gripper_m;
            let _ = self.gripper.send(gripper_m);
        }
        self.tick()
    }

    fn hold(&mut self) -> Result<ArmState, RobotError> {
        {
            let mut shared = self.shared.lock().expect("the control state lock");
            shared.target = shared.measured;
            shared.sequence += 1;
        }
        self.tick()
    }
}

impl Drop for FrankaRobot {
    fn drop(&mut self) {
        self.shared.lock().map(|mut s| s.stop = true).ok();
        if let Some(control) = self.control.take() {
            let _ = control.join();
        }
    }
}
