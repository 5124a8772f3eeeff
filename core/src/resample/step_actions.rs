//! The recorded actions of a resampled demo, for formats whose trainers read the recorded
//! commands (robomimic, ALOHA): each output step covers the source frames from its position
//! up to the next step's, and its action must do what all of them did.
//!
//! - Absolute targets (joint or pose targets, gripper commands): the command of the last
//!   covered frame, i.e. where the arm was told to be when the next kept step begins.
//! - Delta commands (robosuite's OSC: position offsets and axis-angle rotations, in units
//!   scaled by the controller): the covered frames' deltas composed — offsets summed,
//!   rotations chained in order (`R = R_last ⋯ R_first`, as each one is applied to the pose
//!   the previous one reached), fractional frames counted by their covered fraction.
//!
//! At ×1 every step covers exactly its own frame and the actions are the recorded ones.

use std::ops::Range;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use crate::episode::Series;
use crate::resample::Version;

/// Which columns of an action are what.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ActionLayout {
    /// Every column is an absolute target.
    Absolute,
    /// Delta commands: `offsets` summed, `rotation` (three columns of an axis-angle vector in
    /// controller units, `rad_per_unit` radians each) chained; every other column absolute.
    Delta { offsets: Range<usize>, rotation: Option<(Range<usize>, f64)> },
}

/// The source frames a step covers: `[start, end)` in frame positions.
pub fn covered(position: f64, rate: f64, frame_count: usize) -> (f64, f64) {
    (position, (position + rate).min(frame_count as f64).max(position + 1e-9))
}

/// The actions of one resampled version, one row per step.
pub fn step_actions(actions: &Series, version: &Version, layout: &ActionLayout) -> Series {
    let n = actions.rows();
    let data =
        version.steps.iter().flat_map(|s| step_action(actions, covered(s.position, s.rate, n), layout)).collect();
    Series { names: actions.names.clone(), data }
}

/// The action of one step covering `[start, end)`.
pub fn step_action(actions: &Series, (start, end): (f64, f64), layout: &ActionLayout) -> Vec<f64> {
    let last_covered = (end - 1.0).max(start);
    let mut action = actions.interpolated(last_covered);
    let ActionLayout::Delta { offsets, rotation } = layout else {
        return action;
    };
    // The covered part of each whole source frame i: [i, i + 1) ∩ [start, end).
    let first = (start + 1e-9).floor() as usize;
    let weights: Vec<(usize, f64)> = (first..actions.rows())
        .map(|i| (i, ((i + 1) as f64).min(end) - (i as f64).max(start)))
        .take_while(|(_, w)| *w > 1e-9)
        .collect();
    if weights.len() == 1 && (weights[0].1 - 1.0).abs() < 1e-9 {
        // One whole frame: its own action, exactly.
        return actions.row(weights[0].0).to_vec();
    }
    for c in offsets.clone() {
        action[c] = weights.iter().map(|(i, w)| w * actions.row(*i)[c]).sum();
    }
    if let Some((columns, rad_per_unit)) = rotation {
        let mut total = UnitQuaternion::identity();
        for (i, w) in &weights {
            let row = actions.row(*i);
            let axis_angle = Vector3::new(row[columns.start], row[columns.start + 1], row[columns.start + 2]);
            total = UnitQuaternion::from_scaled_axis(axis_angle * (*rad_per_unit * w)) * total;
        }
        let composed = total.scaled_axis() / *rad_per_unit;
        for (k, c) in columns.clone().enumerate() {
            action[c] = composed[k];
        }
    }
    action
}

/// How many values of `series` lie outside `[low, high]` (a controller's input range).
pub fn out_of_range(series: &Series, columns: &[usize], low: f64, high: f64) -> usize {
    (0..series.rows())
        .flat_map(|r| columns.iter().map(move |c| series.row(r)[*c]))
        .filter(|v| *v < low - 1e-9 || *v > high + 1e-9)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::schema::SegmentKind;
    use crate::resample::{demo_d, plan, Rates};
    use crate::test_support::labels;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn osc() -> ActionLayout {
        ActionLayout::Delta { offsets: 0..3, rotation: Some((3..6, 0.5)) }
    }

    /// Seven-column OSC actions: a steady offset, a rotation about z, the gripper flipping.
    fn actions(frames: usize) -> Series {
        let rows: Vec<Vec<f64>> = (0..frames)
            .map(|i| vec![0.1, -0.2, 0.01 * i as f64, 0.0, 0.0, 0.2, if i < frames / 2 { -1.0 } else { 1.0 }])
            .collect();
        Series::from_rows((0..7).map(|c| format!("a{c}")).collect(), &rows).unwrap()
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn at_x1_the_recorded_actions_come_back() {
        let a = actions(9);
        let map = demo_d(9, 1, 20.0).unwrap();
        assert_eq!(step_actions(&a, &map.versions[0], &osc()), a);
        assert_eq!(step_actions(&a, &map.versions[0], &ActionLayout::Absolute), a);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn skipped_deltas_are_composed_into_the_kept_step() {
        let a = actions(10);
        let map = demo_d(10, 4, 20.0).unwrap();
        let version = &map.versions[0]; // positions 0, 4, 8
        let out = step_actions(&a, version, &osc());
        assert_eq!(out.rows(), 3);
        // Offsets: the sum over frames 0..4, then 4..8, then 8..10 (the end).
        assert!((out.row(0)[0] - 0.4).abs() < 1e-12 && (out.row(0)[1] + 0.8).abs() < 1e-12);
        assert!((out.row(0)[2] - 0.01 * 6.0).abs() < 1e-12);
        assert!((out.row(2)[0] - 0.2).abs() < 1e-12);
        // Rotations about one axis add up: 4 × 0.2 units.
        assert!((out.row(0)[5] - 0.8).abs() < 1e-12, "{:?}", out.row(0));
        // The gripper is absolute: the last covered frame's command (frame 3, then 7).
        assert_eq!((out.row(0)[6], out.row(1)[6]), (-1.0, 1.0));
        // Absolute targets: the last covered frame.
        let abs = step_actions(&a, version, &ActionLayout::Absolute);
        assert_eq!(abs.row(0), a.row(3));
        assert_eq!(abs.row(2), a.row(9));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn rotations_about_different_axes_are_chained_in_order() {
        // Frame 0 turns 90° about x, frame 1 90° about z (in units of 0.5 rad).
        let quarter = std::f64::consts::FRAC_PI_2 / 0.5;
        let rows = vec![vec![0.0, 0.0, 0.0, quarter, 0.0, 0.0, 0.0], vec![0.0, 0.0, 0.0, 0.0, 0.0, quarter, 0.0]];
        let a = Series::from_rows((0..7).map(|c| format!("a{c}")).collect(), &rows).unwrap();
        let out = step_action(&a, (0.0, 2.0), &osc());
        let composed = UnitQuaternion::from_scaled_axis(Vector3::new(out[3], out[4], out[5]) * 0.5);
        let expected = UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::FRAC_PI_2);
        assert!(composed.angle_to(&expected) < 1e-9);
        // The other order is a different rotation: the order matters and was kept.
        let reversed = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2);
        assert!(composed.angle_to(&reversed) > 0.5);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn fractional_rates_count_partial_frames() {
        let a = actions(10);
        let labels = labels(&[(0, 9, SegmentKind::SpeedUp)]);
        let map = plan(&labels, Rates { speed_up: 2.5, maintain_speed: 1.0 }, 0).unwrap();
        let out = step_actions(&a, &map.versions[0], &osc());
        // Every step covers 2.5 frames of a constant 0.1 offset; the last one covers 2.5 too
        // (positions 0, 2.5, 5, 7.5 → ends 2.5, 5, 7.5, 10).
        for r in 0..out.rows() {
            assert!((out.row(r)[0] - 0.25).abs() < 1e-12, "step {r}: {:?}", out.row(r));
        }
        let total: f64 = (0..out.rows()).map(|r| out.row(r)[1]).sum();
        assert!((total - (-0.2 * 10.0)).abs() < 1e-12);
        assert_eq!(out_of_range(&out, &[0, 1, 2], -1.0, 1.0), 0);
    }
}
