//! The deploy side of the control layer for a chunking policy: which action of which plan
//! runs at each 20 Hz step when plans arrive asynchronously (a receding horizon with
//! inference-delay compensation, and holding position when no fresh plan is there), and
//! Error-Adaptive Guidance (REFERENCE §2): classifier-free guidance towards the previous
//! plan's next actions, only while the arm tracks its targets closely.
//!
//! Steps are counts of the 20 Hz clock. A plan predicted from the observation at step `s`
//! holds the actions of steps `s − (To − 1)` onwards (the diffusion policy predicts its
//! observation window too), so the action for step `k` is `actions[To − 1 + (k − s)]`.

use nalgebra::Isometry3;

/// One predicted chunk.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan<A> {
    /// The step of the newest observation it was predicted from.
    pub observed_at: u64,
    pub actions: Vec<A>,
}

/// What to do at a step.
#[derive(Clone, Debug, PartialEq)]
pub enum Tick<A> {
    Act(A),
    /// No plan covers this step (none yet, or the last one ran out): hold position.
    Hold,
}

/// Why a plan was not taken.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PlanRefused {
    #[error("a plan observed at step {plan} is older than the running one (step {running})")]
    Stale { plan: u64, running: u64 },
    #[error(
        "a plan observed at step {observed} arrived at step {now}: its {usable} usable actions are all in the past"
    )]
    TooLate { observed: u64, now: u64, usable: usize },
}

/// Runs plans on the step clock.
#[derive(Clone, Debug)]
pub struct ChunkSchedule<A> {
    /// The observation horizon To.
    obs_horizon: usize,
    /// Actions of a plan executed at most (counted from its observation step): the action
    /// horizon, 16 in the paper.
    executed_steps: usize,
    /// Request the next plan when this many executable actions are left (the inference time
    /// in steps, e.g. 4 for SAIL's 4 + 8).
    request_lead: usize,
    running: Option<Plan<A>>,
    /// The plan the running one replaced, and the step it took over (for a cross-fade).
    replaced: Option<(Plan<A>, u64)>,
    requested: bool,
}

impl<A: Clone> ChunkSchedule<A> {
    pub fn new(obs_horizon: usize, executed_steps: usize, request_lead: usize) -> Self {
        ChunkSchedule {
            obs_horizon: obs_horizon.max(1),
            executed_steps: executed_steps.max(1),
            request_lead,
            running: None,
            replaced: None,
            requested: false,
        }
    }

    /// The index in `plan` of its predicted action for step `now` (it may lie past the chunk).
    fn predicted_index(&self, plan: &Plan<A>, now: u64) -> Option<usize> {
        Some(self.obs_horizon - 1 + now.checked_sub(plan.observed_at)? as usize)
    }

    /// How many of `plan`'s actions are executed, counted from its observation step: the action
    /// horizon, or fewer when the chunk is shorter (Action-D thins a chunk before it arrives).
    fn usable(&self, plan: &Plan<A>) -> usize {
        plan.actions.len().saturating_sub(self.obs_horizon - 1).min(self.executed_steps)
    }

    /// The index in `plan` of the action for step `now`, if the plan still covers it.
    fn index(&self, plan: &Plan<A>, now: u64) -> Option<usize> {
        let index = self.predicted_index(plan, now)?;
        (index + 1 - self.obs_horizon < self.usable(plan)).then_some(index)
    }

    /// Takes a plan that arrived at step `now`; its first actions (those of the steps spent in
    /// inference) are skipped.
    pub fn accept(&mut self, plan: Plan<A>, now: u64) -> Result<(), PlanRefused> {
        if let Some(running) = &self.running {
            if plan.observed_at < running.observed_at {
                return Err(PlanRefused::Stale { plan: plan.observed_at, running: running.observed_at });
            }
        }
        if self.index(&plan, now).is_none() {
            return Err(PlanRefused::TooLate { observed: plan.observed_at, now, usable: self.usable(&plan) });
        }
        self.replaced = self.running.replace(plan).map(|old| (old, now));
        self.requested = false;
        Ok(())
    }

    /// For a cross-fade over `blend_steps` steps after a plan takes over: the replaced plan's
    /// action for step `now` and its weight, (K − k)/(K + 1) at the k-th step of the new plan
    /// (k = 0 when it took over). None once k ≥ K, or when the replaced plan predicted nothing
    /// for `now` (its actions past the executed ones count: it predicted them).
    pub fn fading(&self, now: u64, blend_steps: usize) -> Option<(A, f64)> {
        let (plan, took_over) = self.replaced.as_ref()?;
        let k = now.checked_sub(*took_over)? as usize;
        if k >= blend_steps {
            return None;
        }
        let action = plan.actions.get(self.predicted_index(plan, now)?)?;
        Some((action.clone(), (blend_steps - k) as f64 / (blend_steps + 1) as f64))
    }

    /// The action of step `now`, and whether to start the next inference now.
    pub fn tick(&mut self, now: u64) -> (Tick<A>, bool) {
        let Some(plan) = &self.running else {
            let first = !self.requested;
            self.requested = true;
            return (Tick::Hold, first);
        };
        let Some(index) = self.index(plan, now) else {
            let first = !self.requested;
            self.requested = true;
            return (Tick::Hold, first);
        };
        let left = (plan.observed_at + self.usable(plan) as u64).saturating_sub(now) as usize;
        let request = !self.requested && left <= self.request_lead.max(1);
        if request {
            self.requested = true;
        }
        (Tick::Act(plan.actions[index].clone()), request)
    }

    /// The running plan's actions from step `from` on, at most `n` (what the next inference is
    /// conditioned on for EAG; fewer near the plan's end).
    pub fn future_actions(&self, from: u64, n: usize) -> Vec<A> {
        let Some(plan) = &self.running else { return Vec::new() };
        (0..n as u64).filter_map(|k| self.index(plan, from + k).map(|i| plan.actions[i].clone())).collect()
    }
}

/// Smooths `columns` of a chunk's rows along time: each value becomes the local linear fit at
/// its step, with Gaussian weights of `sigma_steps` over the chunk's steps (a straight-line
/// motion passes unchanged, edges included; step-to-step jitter of the sampled actions is
/// averaged out). `sigma_steps` ≤ 0 leaves the chunk as it is.
pub fn smooth_chunk(rows: &mut [Vec<f32>], columns: &[usize], sigma_steps: f64) {
    if sigma_steps <= 0.0 || rows.len() < 3 {
        return;
    }
    for &c in columns {
        let values: Vec<f64> = rows.iter().map(|r| r[c] as f64).collect();
        for (i, row) in rows.iter_mut().enumerate() {
            let (mut s0, mut s1, mut s2, mut t0, mut t1) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (j, y) in values.iter().enumerate() {
                let d = j as f64 - i as f64;
                let w = (-0.5 * (d / sigma_steps).powi(2)).exp();
                s0 += w;
                s1 += w * d;
                s2 += w * d * d;
                t0 += w * y;
                t1 += w * d * y;
            }
            let determinant = s0 * s2 - s1 * s1;
            if determinant.abs() > 1e-12 {
                row[c] = ((s2 * t0 - s1 * t1) / determinant) as f32;
            }
        }
    }
}

/// Classifier-free guidance: ε = ε_uncond + (1 + w)(ε_cond − ε_uncond).
pub fn guided_epsilon(unconditional: &[f32], conditional: &[f32], weight: f32) -> Vec<f32> {
    unconditional.iter().zip(conditional).map(|(u, c)| u + (1.0 + weight) * (c - u)).collect()
}

/// When EAG guides: the tool centre point within these errors of its target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EagGate {
    /// The largest error along any axis (∞-norm), m.
    pub position_m: f64,
    /// The geodesic angle between the orientations, rad.
    pub orientation_rad: f64,
}

impl Default for EagGate {
    fn default() -> Self {
        EagGate { position_m: 0.02, orientation_rad: 0.05 }
    }
}

impl EagGate {
    /// Whether the arm tracks `target` closely enough for guidance.
    pub fn guides(&self, target: &Isometry3<f64>, measured: &Isometry3<f64>) -> bool {
        let position = (target.translation.vector - measured.translation.vector).amax();
        let angle = target.rotation.angle_to(&measured.rotation);
        position < self.position_m && angle < self.orientation_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use wasm_bindgen_test::wasm_bindgen_test;

    /// A plan observed at `s` whose actions are the steps they are for (−1: before the start).
    fn plan(s: u64, obs_horizon: u64, len: u64) -> Plan<i64> {
        Plan { observed_at: s, actions: (0..len).map(|i| (s + i) as i64 - (obs_horizon as i64 - 1)).collect() }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn actions_follow_the_clock_across_plans_with_inference_delay() {
        // To = 2, 32 predicted, 16 executed, next plan asked for with 4 steps left.
        let mut schedule = ChunkSchedule::new(2, 16, 4);
        assert_eq!(schedule.tick(0), (Tick::Hold, true), "no plan yet: hold and ask for one");
        assert_eq!(schedule.tick(1), (Tick::Hold, false), "asked once");
        // The first plan, observed at 0, arrives at step 2: steps 0 and 1 are skipped.
        schedule.accept(plan(0, 2, 32), 2).unwrap();
        let mut asked_at = None;
        for now in 2..16 {
            let (tick, ask) = schedule.tick(now);
            assert_eq!(tick, Tick::Act(now as i64), "the action of step {now}");
            if ask {
                assert!(asked_at.is_none());
                asked_at = Some(now);
            }
        }
        assert_eq!(asked_at, Some(12), "four steps before the plan's 16 run out");
        // The next plan, observed at 12, arrives at 15 and takes over at once.
        schedule.accept(plan(12, 2, 32), 15).unwrap();
        assert_eq!(schedule.tick(15).0, Tick::Act(15));
        assert_eq!(schedule.future_actions(16, 4), vec![16, 17, 18, 19]);
        // Nothing arrives: after step 27 (12 + 16 − 1) the arm holds, and asks again.
        for now in 16..28 {
            assert_eq!(schedule.tick(now).0, Tick::Act(now as i64));
        }
        assert_eq!(schedule.tick(28).0, Tick::Hold);
        assert!(schedule.future_actions(28, 4).is_empty());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_chunk_shorter_than_the_action_horizon_asks_for_the_next_as_early_as_it_runs_out() {
        // To = 2, 8 executed, ask 4 steps ahead; Action-D ×4 has thinned a 16-action chunk to 4,
        // of which 3 are for steps from the observation on.
        let mut schedule = ChunkSchedule::new(2, 8, 4);
        schedule.tick(0);
        schedule.accept(plan(0, 2, 4), 1).unwrap();
        assert_eq!(schedule.tick(1), (Tick::Act(1), true), "2 actions left: ask at once, not after 8");
        assert_eq!(schedule.tick(2), (Tick::Act(2), false));
        assert_eq!(schedule.tick(3).0, Tick::Hold, "the chunk has run out");
        assert_eq!(
            schedule.accept(plan(0, 2, 4), 3),
            Err(PlanRefused::TooLate { observed: 0, now: 3, usable: 3 }),
            "a plan counts only the actions it has"
        );
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_replaced_plan_fades_out_over_the_blend_steps() {
        let mut schedule = ChunkSchedule::new(2, 8, 4);
        schedule.accept(plan(0, 2, 16), 1).unwrap();
        assert_eq!(schedule.fading(1, 3), None, "the first plan replaces nothing");
        // The next plan takes over at step 7; the old one predicted steps up to 14.
        schedule.accept(plan(5, 2, 16), 7).unwrap();
        assert_eq!(schedule.fading(7, 3), Some((7, 0.75)));
        assert_eq!(schedule.fading(8, 3), Some((8, 0.5)));
        assert_eq!(schedule.fading(9, 3), Some((9, 0.25)));
        assert_eq!(schedule.fading(10, 3), None, "three steps of blending");
        assert_eq!(schedule.fading(7, 0), None, "no blending");
        // A replaced plan gives what it predicted: the plan of step 5 ends at step 19.
        schedule.accept(plan(18, 2, 16), 19).unwrap();
        assert_eq!(schedule.fading(19, 3), Some((19, 0.75)));
        assert_eq!(schedule.fading(20, 3), None);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn chunk_smoothing_keeps_straight_motion_and_averages_out_jitter() {
        // Column 0: a ramp with ±0.1 alternating jitter; column 1 (the gripper) untouched.
        let mut rows: Vec<Vec<f32>> =
            (0..16).map(|t| vec![0.05 * t as f32 + if t % 2 == 0 { 0.1 } else { -0.1 }, (t % 2) as f32]).collect();
        let before: Vec<Vec<f32>> = rows.clone();
        smooth_chunk(&mut rows, &[0], 1.5);
        for (t, row) in rows.iter().enumerate() {
            let ramp = 0.05 * t as f32;
            // One-sided at the edges: the first and last step keep half the jitter.
            let tolerance = if (2..14).contains(&t) { 0.005 } else { 0.06 };
            assert!((row[0] - ramp).abs() < tolerance, "step {t}: {} vs {ramp}", row[0]);
            assert_eq!(row[1], before[t][1]);
        }
        let mut line: Vec<Vec<f32>> = (0..16).map(|t| vec![1.0 - 0.2 * t as f32]).collect();
        let straight = line.clone();
        smooth_chunk(&mut line, &[0], 2.0);
        for (a, b) in line.iter().zip(&straight) {
            assert!((a[0] - b[0]).abs() < 1e-5, "{} vs {}", a[0], b[0]);
        }
        let smoothed = rows.clone();
        smooth_chunk(&mut rows, &[0], 0.0);
        assert_eq!(rows, smoothed, "sigma 0 is off");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn stale_and_late_plans_are_refused() {
        let mut schedule = ChunkSchedule::new(2, 16, 4);
        schedule.accept(plan(10, 2, 32), 11).unwrap();
        assert!(matches!(schedule.accept(plan(5, 2, 32), 12), Err(PlanRefused::Stale { .. })));
        assert!(matches!(schedule.accept(plan(11, 2, 32), 40), Err(PlanRefused::TooLate { .. })));
        assert_eq!(schedule.tick(12).0, Tick::Act(12), "the running plan is kept");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn guidance_mixes_and_gates_on_tracking_error() {
        assert_eq!(guided_epsilon(&[1.0, 0.0], &[2.0, -1.0], 1.0), vec![3.0, -2.0]);
        assert_eq!(guided_epsilon(&[1.0], &[2.0], -1.0), vec![1.0], "w = −1 is unguided");
        let gate = EagGate::default();
        let target = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.3), UnitQuaternion::identity());
        let near = Isometry3::from_parts(
            Translation3::new(0.51, -0.015, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.04),
        );
        assert!(gate.guides(&target, &near));
        let far = Isometry3::from_parts(Translation3::new(0.525, 0.0, 0.3), UnitQuaternion::identity());
        assert!(!gate.guides(&target, &far), "2.5 cm along x");
        let turned = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.06),
        );
        assert!(!gate.guides(&target, &turned), "0.06 rad");
    }
}
