//! Low-level joint control: 20 Hz targets interpolated to the 1 kHz control rate, and the
//! Franka's position, velocity, acceleration and jerk limits enforced on the resulting
//! reference, with every limit hit counted.
//!
//! The pipeline per control tick is `TargetInterpolator` (what the high-level target asks for)
//! → `LimitShaper` (what the joints may do) → the joint controller of the robot (here: the
//! rapier joint motors of [`crate::sim::franka`]).

// Per-joint arithmetic over several arrays at once reads best indexed by joint.
#![allow(clippy::needless_range_loop)]

use serde::Serialize;

use crate::robot::{JointLimits, JOINTS};

/// How targets arriving at the high-level rate are filled in between.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Constant velocity from the previous target to the newest one over one period. No
    /// latency, but the velocity steps at every target (the limit shaper smooths the steps and
    /// counts them when they exceed the acceleration limits).
    Linear,
    /// Catmull–Rom cubic through the targets: continuous velocity, accelerations equal to the
    /// targets' own (exact for constant acceleration). Needs one target of look-ahead, so it
    /// runs one period (50 ms at 20 Hz) behind.
    #[default]
    Cubic,
}

impl std::str::FromStr for Interpolation {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "linear" => Ok(Interpolation::Linear),
            "cubic" => Ok(Interpolation::Cubic),
            other => Err(format!("unknown interpolation `{other}` (expected linear or cubic)")),
        }
    }
}

/// Rates and the interpolation used between them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ControlConfig {
    pub target_hz: f64,
    pub control_hz: f64,
    pub interpolation: Interpolation,
    /// Fraction of each datasheet limit the shaper allows (a safety margin; 1.0 = datasheet).
    pub limit_fraction: f64,
    /// Gain (1/s) pulling the shaped reference onto the interpolated target.
    pub tracking_gain_per_s: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            target_hz: 20.0,
            control_hz: 1000.0,
            interpolation: Interpolation::Cubic,
            limit_fraction: 1.0,
            tracking_gain_per_s: 60.0,
        }
    }
}

impl ControlConfig {
    /// Control ticks per high-level target.
    pub fn ticks_per_target(&self) -> usize {
        (self.control_hz / self.target_hz).round().max(1.0) as usize
    }

    pub fn control_dt_s(&self) -> f64 {
        1.0 / self.control_hz
    }
}

/// Fills in 1 kHz joint targets between 20 Hz targets.
#[derive(Clone, Debug)]
pub struct TargetInterpolator {
    interpolation: Interpolation,
    period_s: f64,
    /// The last four targets, oldest first. Linear runs from `window[2]` to `window[3]`;
    /// cubic from `window[1]` to `window[2]`, with `window[0]` and `window[3]` for tangents.
    window: [[f64; JOINTS]; 4],
}

impl TargetInterpolator {
    /// Starts at rest at `q_rad`.
    pub fn new(config: &ControlConfig, q_rad: [f64; JOINTS]) -> Self {
        TargetInterpolator { interpolation: config.interpolation, period_s: 1.0 / config.target_hz, window: [q_rad; 4] }
    }

    /// A new target: the next period interpolates towards it (linear) or towards the one
    /// before it (cubic).
    pub fn push(&mut self, target_rad: [f64; JOINTS]) {
        self.window.rotate_left(1);
        self.window[3] = target_rad;
    }

    /// The newest target pushed.
    pub fn latest(&self) -> [f64; JOINTS] {
        self.window[3]
    }

    /// Position and velocity at `elapsed_s` into the current period.
    pub fn sample(&self, elapsed_s: f64) -> ([f64; JOINTS], [f64; JOINTS]) {
        let t = self.period_s;
        let s = (elapsed_s / t).clamp(0.0, 1.0);
        let [a, b, c, d] = &self.window;
        let mut q = [0.0; JOINTS];
        let mut dq = [0.0; JOINTS];
        for j in 0..JOINTS {
            match self.interpolation {
                Interpolation::Linear => {
                    q[j] = c[j] + (d[j] - c[j]) * s;
                    dq[j] = (d[j] - c[j]) / t;
                }
                Interpolation::Cubic => {
                    let (p0, p1) = (b[j], c[j]);
                    // Tangents per unit s.
                    let (m0, m1) = ((c[j] - a[j]) / 2.0, (d[j] - b[j]) / 2.0);
                    let (s2, s3) = (s * s, s * s * s);
                    q[j] = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
                        + (s3 - 2.0 * s2 + s) * m0
                        + (-2.0 * s3 + 3.0 * s2) * p1
                        + (s3 - s2) * m1;
                    let dq_ds = (6.0 * s2 - 6.0 * s) * p0
                        + (3.0 * s2 - 4.0 * s + 1.0) * m0
                        + (-6.0 * s2 + 6.0 * s) * p1
                        + (3.0 * s2 - 2.0 * s) * m1;
                    dq[j] = dq_ds / t;
                }
            }
        }
        (q, dq)
    }
}

/// Control ticks on which each limit was active, per joint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LimitHits {
    pub position: [u64; JOINTS],
    pub velocity: [u64; JOINTS],
    pub acceleration: [u64; JOINTS],
    pub jerk: [u64; JOINTS],
}

impl LimitHits {
    /// Ticks with any limit active, summed over joints and kinds.
    pub fn total(&self) -> u64 {
        [self.position, self.velocity, self.acceleration, self.jerk].iter().flatten().sum()
    }

    pub fn add(&mut self, other: &LimitHits) {
        for (mine, theirs) in [
            (&mut self.position, &other.position),
            (&mut self.velocity, &other.velocity),
            (&mut self.acceleration, &other.acceleration),
            (&mut self.jerk, &other.jerk),
        ] {
            for j in 0..JOINTS {
                mine[j] += theirs[j];
            }
        }
    }
}

/// Turns interpolated targets into a reference the joints can follow: position-limited,
/// velocity-limited (also by the distance needed to stop), acceleration- and jerk-limited.
#[derive(Clone, Debug)]
pub struct LimitShaper {
    q_min: [f64; JOINTS],
    q_max: [f64; JOINTS],
    dq_max: [f64; JOINTS],
    ddq_max: [f64; JOINTS],
    dddq_max: [f64; JOINTS],
    gain_per_s: f64,
    dt_s: f64,
    q: [f64; JOINTS],
    dq: [f64; JOINTS],
    ddq: [f64; JOINTS],
    pub hits: LimitHits,
}

impl LimitShaper {
    /// Starts at rest at `q_rad` (clamped into the joint range).
    pub fn new(config: &ControlConfig, limits: &JointLimits, q_rad: [f64; JOINTS]) -> Self {
        let f = config.limit_fraction;
        let scale = |values: &[f64; JOINTS]| values.map(|v| v * f);
        let mut shaper = LimitShaper {
            q_min: limits.q_min_rad,
            q_max: limits.q_max_rad,
            dq_max: scale(&limits.dq_max_rad_s),
            ddq_max: scale(&limits.ddq_max_rad_s2),
            dddq_max: scale(&limits.dddq_max_rad_s3),
            gain_per_s: config.tracking_gain_per_s,
            dt_s: config.control_dt_s(),
            q: q_rad,
            dq: [0.0; JOINTS],
            ddq: [0.0; JOINTS],
            hits: LimitHits::default(),
        };
        for j in 0..JOINTS {
            shaper.q[j] = q_rad[j].clamp(shaper.q_min[j], shaper.q_max[j]);
        }
        shaper
    }

    /// One control tick towards the target position and velocity; returns the reference
    /// position and velocity to hand to the joint controller.
    ///
    /// Limits are applied to the joints together: when one joint would exceed its velocity,
    /// acceleration or jerk limit, the whole vector is scaled down, so the arm slows along its
    /// path instead of leaving it (clipping joints one by one bends the Cartesian path).
    /// Hits count the joints whose own limit was exceeded.
    pub fn step(&mut self, q_target: &[f64; JOINTS], dq_target: &[f64; JOINTS]) -> ([f64; JOINTS], [f64; JOINTS]) {
        let dt = self.dt_s;
        let mut velocity = [0.0; JOINTS];
        for j in 0..JOINTS {
            let target = q_target[j].clamp(self.q_min[j], self.q_max[j]);
            if target != q_target[j] {
                self.hits.position[j] += 1;
            }
            let error = target - self.q[j];
            // Feed-forward plus a correction no faster than what still lets the joint stop
            // (braking at half its limit: the joints share the scaled-down acceleration).
            let correction =
                error.signum() * (self.gain_per_s * error.abs()).min((self.ddq_max[j] * error.abs()).sqrt());
            velocity[j] = dq_target[j] + correction;
        }
        let scale_v = scale_within(&velocity, &self.dq_max, &mut self.hits.velocity);
        let mut acceleration: [f64; JOINTS] = std::array::from_fn(|j| (velocity[j] * scale_v - self.dq[j]) / dt);
        let scale_a = scale_within(&acceleration, &self.ddq_max, &mut self.hits.acceleration);
        acceleration.iter_mut().for_each(|a| *a *= scale_a);
        let jerk_steps: [f64; JOINTS] = std::array::from_fn(|j| acceleration[j] - self.ddq[j]);
        let jerk_limits: [f64; JOINTS] = std::array::from_fn(|j| self.dddq_max[j] * dt);
        let scale_j = scale_within(&jerk_steps, &jerk_limits, &mut self.hits.jerk);
        for j in 0..JOINTS {
            self.ddq[j] += jerk_steps[j] * scale_j;
            self.dq[j] += self.ddq[j] * dt;
            self.q[j] += self.dq[j] * dt;
            if self.q[j] < self.q_min[j] || self.q[j] > self.q_max[j] {
                self.q[j] = self.q[j].clamp(self.q_min[j], self.q_max[j]);
                self.dq[j] = 0.0;
                self.ddq[j] = 0.0;
            }
        }
        (self.q, self.dq)
    }
}

/// The largest factor ≤ 1 that brings every component of `values` within `limits`; counts a
/// hit for each joint over its limit.
fn scale_within(values: &[f64; JOINTS], limits: &[f64; JOINTS], hits: &mut [u64; JOINTS]) -> f64 {
    let mut scale: f64 = 1.0;
    for j in 0..JOINTS {
        if values[j].abs() > limits[j] {
            hits[j] += 1;
            scale = scale.min(limits[j] / values[j].abs());
        }
    }
    scale
}

/// A 20 Hz target was unusable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("target {index}: joint {joint} is {value} — targets must be finite numbers (radians)")]
pub struct BadTarget {
    pub index: usize,
    pub joint: usize,
    pub value: f64,
}

/// Refuses targets that are not finite (NaN or infinite); those never reach the physics.
pub fn check_targets(targets: &[[f64; JOINTS]]) -> Result<(), BadTarget> {
    for (index, target) in targets.iter().enumerate() {
        if let Some(joint) = target.iter().position(|v| !v.is_finite()) {
            return Err(BadTarget { index, joint: joint + 1, value: target[joint] });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PANDA_LIMITS;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn run(config: &ControlConfig, targets: &[[f64; JOINTS]]) -> (Vec<[f64; JOINTS]>, LimitShaper) {
        let mut interpolator = TargetInterpolator::new(config, targets[0]);
        let mut shaper = LimitShaper::new(config, &PANDA_LIMITS, targets[0]);
        let mut out = Vec::new();
        for target in targets {
            interpolator.push(*target);
            for tick in 1..=config.ticks_per_target() {
                let (q, dq) = interpolator.sample(tick as f64 * config.control_dt_s());
                out.push(shaper.step(&q, &dq).0);
            }
        }
        (out, shaper)
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn linear_reaches_each_target_at_the_end_of_its_period() {
        let config = ControlConfig { interpolation: Interpolation::Linear, ..Default::default() };
        let mut interpolator = TargetInterpolator::new(&config, [0.0; JOINTS]);
        for k in 1..6 {
            let target = [0.01 * (k * k) as f64; JOINTS];
            interpolator.push(target);
            assert!((interpolator.sample(0.0).0[0] - 0.01 * ((k - 1) * (k - 1)) as f64).abs() < 1e-12);
            assert!((interpolator.sample(0.05).0[0] - target[0]).abs() < 1e-12);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn cubic_runs_one_period_behind_with_the_targets_own_acceleration() {
        let config = ControlConfig::default();
        let period = 1.0 / config.target_hz;
        let acceleration = 2.0;
        let at = |k: usize| 0.5 * acceleration * (k as f64 * period).powi(2);
        let mut interpolator = TargetInterpolator::new(&config, [0.0; JOINTS]);
        let mut previous_end_velocity: Option<f64> = None;
        for k in 0..8 {
            interpolator.push([at(k); JOINTS]);
            if k < 3 {
                continue; // the window still holds the start
            }
            // This period runs from target k − 2 to target k − 1.
            assert!((interpolator.sample(0.0).0[0] - at(k - 2)).abs() < 1e-12);
            assert!((interpolator.sample(period).0[0] - at(k - 1)).abs() < 1e-12);
            // Quadratic targets are reproduced exactly: velocity a·t mid-period.
            let (_, dq_mid) = interpolator.sample(period / 2.0);
            assert!((dq_mid[0] - acceleration * (k as f64 - 1.5) * period).abs() < 1e-9);
            let (_, dq_start) = interpolator.sample(0.0);
            if let Some(v) = previous_end_velocity {
                assert!((dq_start[0] - v).abs() < 1e-9, "velocity is continuous across targets");
            }
            previous_end_velocity = Some(interpolator.sample(period).1[0]);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn slow_targets_are_tracked_without_limit_hits() {
        let config = ControlConfig::default();
        // Starts at rest: 0.2 (1 − cos) around a mid-range pose.
        let nominal = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8];
        let targets: Vec<[f64; JOINTS]> = (0..40)
            .map(|k| {
                std::array::from_fn(|j| nominal[j] + 0.2 * (1.0 - (k as f64 * 0.1).cos()) * (j as f64 * 0.1 + 0.5))
            })
            .collect();
        let (out, shaper) = run(&config, &targets);
        assert_eq!(shaper.hits.total(), 0, "{:?}", shaper.hits);
        let last = out.last().unwrap();
        assert!((last[0] - targets[39][0]).abs() < 0.01);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_step_target_respects_every_limit_and_counts_the_hits() {
        let config = ControlConfig::default();
        let start = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        let mut far = start;
        far[1] = 1.0;
        let mut targets = vec![start];
        targets.extend(std::iter::repeat_n(far, 40));
        let (out, shaper) = run(&config, &targets);
        let dt = config.control_dt_s();
        let velocities: Vec<f64> = out.windows(2).map(|w| (w[1][1] - w[0][1]) / dt).collect();
        let accelerations: Vec<f64> = velocities.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
        let jerks: Vec<f64> = accelerations.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
        let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(max(&velocities) <= PANDA_LIMITS.dq_max_rad_s[1] + 1e-6);
        assert!(max(&accelerations) <= PANDA_LIMITS.ddq_max_rad_s2[1] + 1e-6);
        assert!(max(&jerks) <= PANDA_LIMITS.dddq_max_rad_s3[1] + 1e-3);
        assert!(shaper.hits.velocity[1] > 0 && shaper.hits.acceleration[1] > 0);
        assert_eq!(shaper.hits.velocity[0], 0);
        // It arrives without overshooting by more than a few milliradians.
        let peak = out.iter().map(|q| q[1]).fold(f64::MIN, f64::max);
        assert!(peak < 1.0 + 0.005, "overshoot to {peak}");
        assert!((out.last().unwrap()[1] - 1.0).abs() < 1e-3);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn targets_outside_the_joint_range_are_clamped_and_counted() {
        let config = ControlConfig::default();
        let start = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        let mut beyond = start;
        beyond[3] = 0.5; // joint 4's upper limit is −0.0698
        let (out, shaper) = run(&config, &[start, beyond, beyond, beyond, beyond, beyond, beyond, beyond, beyond]);
        assert!(out.iter().all(|q| q[3] <= PANDA_LIMITS.q_max_rad[3]));
        assert!(shaper.hits.position[3] > 0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn non_finite_targets_are_refused_with_their_index() {
        let mut targets = vec![[0.0; JOINTS]; 3];
        targets[2][4] = f64::NAN;
        let error = check_targets(&targets).unwrap_err();
        assert_eq!((error.index, error.joint), (2, 5));
        assert!(error.to_string().contains("target 2: joint 5"));
    }
}
