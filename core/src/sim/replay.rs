//! Open-loop replay of a (resampled) demonstration in physics: its actions, one per 20 Hz
//! step, go through the controller to the simulated arm, with the objects placed as in the
//! recording. Reports success, completion time, tracking error, limit hits and how much the
//! objects that should stay put were disturbed.

use serde::Serialize;

use crate::episode::{Episode, Series};
use crate::resample::speedup::Speedup;
use crate::robot::control::{check_targets, LimitHits};
use crate::robot::{JOINTS, PANDA_LIMITS};
use crate::sim::franka::GRIPPER_MAX_WIDTH_M;
use crate::sim::scene::{Scene, SimConfig};
use crate::sim::tasks::{Layout, TaskMonitor};
use crate::sim::SimError;

/// The gripper is position-controlled with a force limit: replay commands the recorded width
/// less this much, so a closed hand keeps squeezing what it holds.
pub const GRIP_SQUEEZE_M: f64 = 0.01;
/// Seconds the last action is held before the task is judged.
pub const SETTLE_S: f64 = 1.0;

/// What a replay did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayReport {
    pub success: bool,
    pub detail: String,
    /// Why the task failed, in a few words (the task's `Outcome::failure`).
    pub failure: Option<String>,
    /// Seconds from the start until the task was done and stayed done (None: never).
    pub completion_time_s: Option<f64>,
    /// Seconds of actions replayed.
    pub duration_s: f64,
    pub steps: usize,
    pub tcp_error_mean_mm: f64,
    pub tcp_error_max_mm: f64,
    pub joint_error_max_rad: f64,
    pub limit_hits: LimitHits,
    pub limit_hits_total: u64,
    /// Targets outside the joint ranges (clamped before the physics), per joint.
    pub clamped_targets: [u64; JOINTS],
    pub disturbance_mm: f64,
    /// Per replayed step: its source frame, the largest tracking error and the limit hits
    /// during it (for plots and for attributing trouble to segments).
    pub trace: Vec<StepTrace>,
}

/// What happened during one replayed step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StepTrace {
    /// The step's source frame (fractional with fractional rates); the step itself for an
    /// episode that is not resampled.
    pub source_position: f64,
    pub tcp_error_max_mm: f64,
    pub limit_hits: u64,
}

/// The column holding the gripper width, or an error naming the columns there are.
fn gripper_column(series: &Series) -> Result<usize, SimError> {
    series
        .gripper_column()
        .ok_or_else(|| SimError::Replay(format!("no gripper column among {}", series.names.join(", "))))
}

/// Joint targets and gripper widths of each step: the action column, or (for a raw recording)
/// the next state.
fn targets(episode: &Episode) -> Result<Vec<([f64; JOINTS], f64)>, SimError> {
    let (series, shift) = match &episode.action {
        Some(action) => (action, 0),
        None => (&episode.state, 1),
    };
    if series.width() < JOINTS + 1 {
        return Err(SimError::Replay(format!(
            "episode {}: actions have {} columns ({}); replay needs 7 joints and a gripper",
            episode.id,
            series.width(),
            series.names.join(", ")
        )));
    }
    let gripper = gripper_column(series)?;
    let rows = series.rows();
    let out: Vec<([f64; JOINTS], f64)> = (0..rows)
        .map(|i| {
            let row = series.row((i + shift).min(rows - 1));
            (std::array::from_fn(|j| row[j]), row[gripper])
        })
        .collect();
    let joints: Vec<[f64; JOINTS]> = out.iter().map(|(q, _)| *q).collect();
    check_targets(&joints).map_err(|e| SimError::Replay(format!("episode {}: {e}", episode.id)))?;
    if let Some(i) = out.iter().position(|(_, w)| !w.is_finite()) {
        return Err(SimError::Replay(format!(
            "episode {}: target {i}: the gripper width is not a finite number",
            episode.id
        )));
    }
    Ok(out)
}

/// A replay in progress, one 20 Hz period at a time (the app's physics view steps it between
/// frames and draws the scene after each period).
pub struct Replayer {
    scene: Scene,
    monitor: TaskMonitor,
    steps: Vec<([f64; JOINTS], f64)>,
    source_positions: Vec<f64>,
    period_s: f64,
    next: usize,
    settle_left: usize,
    clamped_targets: [u64; JOINTS],
    done_since: Option<f64>,
    duration_s: f64,
    trace: Vec<StepTrace>,
}

impl Replayer {
    /// A replay of `episode`'s actions in a scene laid out by `layout`, not yet stepped.
    pub fn new(layout: &Layout, episode: &Episode, sim: &SimConfig) -> Result<Self, SimError> {
        episode.check().map_err(SimError::Replay)?;
        let steps = targets(episode)?;
        let first = episode.state.row(0);
        let gripper = gripper_column(&episode.state)?;
        let q0: [f64; JOINTS] =
            std::array::from_fn(|j| first[j].clamp(PANDA_LIMITS.q_min_rad[j], PANDA_LIMITS.q_max_rad[j]));
        let scene = Scene::new(sim, &layout.objects, q0, first[gripper].clamp(0.0, GRIPPER_MAX_WIDTH_M))?;
        let period_s = 1.0 / sim.control.target_hz;
        let source_positions =
            (0..steps.len()).map(|i| episode.source_position.as_ref().map_or(i as f64, |p| p[i])).collect();
        Ok(Replayer {
            scene,
            monitor: TaskMonitor::new(layout),
            trace: Vec::with_capacity(steps.len()),
            steps,
            source_positions,
            period_s,
            next: 0,
            settle_left: (SETTLE_S / period_s).ceil() as usize,
            clamped_targets: [0; JOINTS],
            done_since: None,
            duration_s: 0.0,
        })
    }

    /// The scene as it is now.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Actions replayed so far, and in all.
    pub fn progress(&self) -> (usize, usize) {
        (self.next, self.steps.len())
    }

    /// Whether every action was replayed and the settling time is over.
    pub fn is_finished(&self) -> bool {
        self.next == self.steps.len() && self.settle_left == 0
    }

    /// Runs one 20 Hz period: the next action, or (after the last) a period of holding it.
    /// Returns false once the replay is finished.
    pub fn step(&mut self) -> bool {
        if let Some(&(q, width)) = self.steps.get(self.next) {
            let hits_before = self.scene.stats.limit_hits.total();
            for (j, q_j) in q.iter().enumerate() {
                if !(PANDA_LIMITS.q_min_rad[j]..=PANDA_LIMITS.q_max_rad[j]).contains(q_j) {
                    self.clamped_targets[j] += 1;
                }
            }
            self.scene.step_target(q, width - GRIP_SQUEEZE_M);
            self.judge();
            self.trace.push(StepTrace {
                source_position: self.source_positions[self.next],
                tcp_error_max_mm: self.scene.stats.last_period_tcp_error_max_m * 1e3,
                limit_hits: self.scene.stats.limit_hits.total() - hits_before,
            });
            self.next += 1;
            self.duration_s = self.scene.time_s;
            return true;
        }
        if self.settle_left == 0 {
            return false;
        }
        self.scene.hold(self.period_s);
        self.judge();
        self.settle_left -= 1;
        true
    }

    fn judge(&mut self) {
        self.monitor.observe(&self.scene, self.period_s);
        if self.monitor.outcome(&self.scene).success {
            self.done_since.get_or_insert(self.scene.time_s);
        } else {
            self.done_since = None;
        }
    }

    /// Finishes the replay (running what is left) and reports it.
    pub fn finish(mut self) -> ReplayReport {
        while self.step() {}
        let outcome = self.monitor.outcome(&self.scene);
        let stats = self.scene.stats;
        ReplayReport {
            success: outcome.success,
            detail: outcome.detail,
            failure: outcome.failure,
            completion_time_s: if outcome.success { self.done_since } else { None },
            duration_s: self.duration_s,
            steps: self.steps.len(),
            tcp_error_mean_mm: stats.tcp_error_mean_m() * 1e3,
            tcp_error_max_mm: stats.tcp_error_max_m * 1e3,
            joint_error_max_rad: stats.joint_error_max_rad,
            limit_hits: stats.limit_hits,
            limit_hits_total: stats.limit_hits.total(),
            clamped_targets: self.clamped_targets,
            disturbance_mm: outcome.disturbance_m * 1e3,
            trace: self.trace,
        }
    }
}

/// Replays `episode`'s actions in a scene laid out by `layout`.
pub fn replay(layout: &Layout, episode: &Episode, sim: &SimConfig) -> Result<ReplayReport, SimError> {
    Ok(Replayer::new(layout, episode, sim)?.finish())
}

/// Replays the first version (offset 0) of `episode` sped up as asked.
pub fn replay_sped_up(
    layout: &Layout,
    episode: &Episode,
    speedup: &Speedup,
    sim: &SimConfig,
) -> Result<ReplayReport, SimError> {
    let map =
        speedup.index_map(episode.frame_count() as u64, episode.fps).map_err(|e| SimError::Replay(e.to_string()))?;
    replay(layout, &episode.resampled(&map.versions[0]), sim)
}
