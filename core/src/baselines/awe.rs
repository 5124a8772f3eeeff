//! AWE waypoint extraction (Shi et al. 2023): the fewest frames from which linear
//! interpolation reconstructs a trajectory within an error threshold.
//!
//! Modes:
//! - [`Mode::Reference`]: robot-awe's own dynamic programme, quirks included (see
//!   [`super::awe_reference`]).
//! - [`Mode::Exact`]: the true minimum. A trajectory starts at frame 0; each span runs from
//!   one waypoint to the next and every frame strictly inside it must lie within the
//!   threshold of the span's interpolation. Dynamic programming over the end of the last
//!   span, with each feasibility check stopping at the first frame over the threshold.
//! - [`Mode::Greedy`]: start from the forced waypoints, then repeatedly add the frame with the
//!   largest error until every frame is within the threshold.
//!
//! Errors ([`Metric`]): `PosOnly` is the Euclidean distance from a frame's vector to the
//! segment between the span's end vectors; `Geometric` is the same distance on the xyz
//! position plus the angle in radians between the frame's orientation and the slerp of the
//! span's end orientations at the frame's time fraction (so a turn in place counts).
//! A change of gripper state forces a waypoint; the last frame is always one.

use nalgebra::{UnitQuaternion, Vector3};

pub use super::trajectory::{AweError, Metric, Trajectory};

/// Which algorithm chooses the waypoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// robot-awe's dynamic programme exactly ([`super::awe_reference`]).
    Reference,
    Exact,
    Greedy,
}

/// A trajectory: `frames × width` values, row-major.
/// Settings of one extraction.
#[derive(Clone, Debug, PartialEq)]
pub struct AweOptions {
    pub threshold: f64,
    pub metric: Metric,
    /// Gripper state per frame; every change forces a waypoint at the frame before it.
    pub gripper: Option<Vec<f64>>,
}

/// The extracted waypoints (frame indices, ascending, never 0, always the last frame) and
/// the largest reconstruction error over all frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoints {
    pub indices: Vec<usize>,
    pub max_error: f64,
}

/// Why waypoints cannot be extracted.
/// Checks the input, then extracts waypoints with the chosen mode.
/// `max_error` is measured the same way for every mode: from each waypoint to the next,
/// starting at frame 0 (the reference's result can exceed the threshold by that measure).
pub fn extract(trajectory: &Trajectory<'_>, options: &AweOptions, mode: Mode) -> Result<Waypoints, AweError> {
    let spans = Spans::new(trajectory, options)?;
    let indices = match mode {
        Mode::Reference => {
            let input = super::awe_reference::ReferenceInput {
                measured: trajectory.clone(),
                chord_points: None,
                metric: options.metric,
                gripper: options.gripper.as_deref(),
            };
            super::awe_reference::reference_waypoints(&input, options.threshold)?
        }
        Mode::Exact => spans.exact(&spans.forced_waypoints(options)?, options.threshold),
        Mode::Greedy => spans.greedy(&spans.forced_waypoints(options)?, options.threshold),
    };
    let max_error = spans.reconstruction_error(&indices);
    Ok(Waypoints { indices, max_error })
}

/// The error machinery over a validated trajectory.
pub(crate) struct Spans<'a> {
    trajectory: &'a Trajectory<'a>,
    metric: Metric,
    /// Unit orientations per frame (geometric metric only).
    rotations: Vec<UnitQuaternion<f64>>,
}

impl<'a> Spans<'a> {
    pub(crate) fn new(trajectory: &'a Trajectory<'a>, options: &AweOptions) -> Result<Self, AweError> {
        trajectory.check_extractable(options.threshold)?;
        let rotations = match options.metric {
            Metric::PosOnly => Vec::new(),
            Metric::Geometric => trajectory.orientations()?,
        };
        Ok(Spans { trajectory, metric: options.metric, rotations })
    }

    fn frames(&self) -> usize {
        self.trajectory.frames()
    }

    /// Frames that must be waypoints: the frame before each gripper change, and the last.
    pub(crate) fn forced_waypoints(&self, options: &AweOptions) -> Result<Vec<usize>, AweError> {
        let frames = self.frames();
        let mut forced = Vec::new();
        if let Some(gripper) = &options.gripper {
            if gripper.len() != frames {
                return Err(AweError::GripperLength { got: gripper.len(), frames });
            }
            if let Some((i, value)) = gripper.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(AweError::NotFinite { frame: i, column: self.trajectory.width, value: *value });
            }
            forced.extend((1..frames).filter(|&i| gripper[i] != gripper[i - 1]).map(|i| i - 1).filter(|&i| i > 0));
        }
        forced.push(frames - 1);
        forced.dedup();
        Ok(forced)
    }

    /// Error of frame `k` against the interpolation of the span `start → end`.
    pub(crate) fn frame_error(&self, start: usize, end: usize, k: usize) -> f64 {
        match self.metric {
            Metric::PosOnly => {
                let (a, b, p) = (self.trajectory.row(start), self.trajectory.row(end), self.trajectory.row(k));
                let t = projection(a, b, p);
                a.iter().zip(b).zip(p).map(|((a, b), p)| (p - (a + t * (b - a))).powi(2)).sum::<f64>().sqrt()
            }
            Metric::Geometric => {
                let position = |i: usize| Vector3::from_column_slice(&self.trajectory.row(i)[..3]);
                let (a, b, p) = (position(start), position(end), position(k));
                let t = projection(a.as_slice(), b.as_slice(), p.as_slice());
                let translation_error = (p - (a + t * (b - a))).norm();
                let fraction = (k - start) as f64 / (end - start) as f64;
                let expected = self.rotations[start].slerp(&self.rotations[end], fraction);
                translation_error + expected.angle_to(&self.rotations[k])
            }
        }
    }

    /// Whether every frame inside `start → end` is within `threshold` (stops at the first
    /// frame over it, checking the middle first, where errors peak on smooth motion).
    pub(crate) fn span_fits(&self, start: usize, end: usize, threshold: f64) -> bool {
        if end <= start + 1 {
            return true;
        }
        let middle = (start + end) / 2;
        self.frame_error(start, end, middle) <= threshold
            && (start + 1..end).filter(|&k| k != middle).all(|k| self.frame_error(start, end, k) <= threshold)
    }

    /// Largest error over the frames inside `start → end`, with the frame where it occurs.
    pub(crate) fn span_max(&self, start: usize, end: usize) -> (f64, Option<usize>) {
        (start + 1..end).map(|k| (self.frame_error(start, end, k), Some(k))).fold((0.0, None), |best, e| {
            if e.0 > best.0 {
                e
            } else {
                best
            }
        })
    }

    /// The largest error of the piecewise-linear reconstruction through frame 0 and `waypoints`.
    pub(crate) fn reconstruction_error(&self, waypoints: &[usize]) -> f64 {
        let mut previous = 0;
        let mut worst: f64 = 0.0;
        for &w in waypoints {
            worst = worst.max(self.span_max(previous, w).0);
            previous = w;
        }
        worst
    }

    fn exact(&self, forced: &[usize], threshold: f64) -> Vec<usize> {
        // Between forced waypoints the problem splits: solve each stretch on its own.
        let mut waypoints = Vec::new();
        let mut start = 0;
        for &stop in forced {
            waypoints.extend(self.exact_stretch(start, stop, threshold));
            start = stop;
        }
        waypoints
    }

    /// Fewest waypoints after `start` up to and including `stop`.
    fn exact_stretch(&self, start: usize, stop: usize, threshold: f64) -> Vec<usize> {
        let length = stop - start;
        // cost[i]: fewest waypoints to reach start + i with a waypoint there; from[i]: the
        // previous waypoint (or the start).
        let mut cost = vec![usize::MAX; length + 1];
        let mut from = vec![0usize; length + 1];
        cost[0] = 0;
        for i in 1..=length {
            for j in (0..i).rev() {
                if cost[j] == usize::MAX || cost[j] + 1 >= cost[i] {
                    continue;
                }
                if self.span_fits(start + j, start + i, threshold) {
                    cost[i] = cost[j] + 1;
                    from[i] = j;
                }
            }
        }
        let mut path = Vec::new();
        let mut at = length;
        while at > 0 {
            path.push(start + at);
            at = from[at];
        }
        path.reverse();
        path
    }

    fn greedy(&self, forced: &[usize], threshold: f64) -> Vec<usize> {
        let mut waypoints: Vec<usize> = forced.to_vec();
        loop {
            let mut previous = 0;
            let mut worst: (f64, Option<usize>) = (0.0, None);
            for &w in &waypoints {
                let span = self.span_max(previous, w);
                if span.0 > worst.0 {
                    worst = span;
                }
                previous = w;
            }
            match worst {
                (error, Some(frame)) if error > threshold => {
                    let at = waypoints.partition_point(|&w| w < frame);
                    waypoints.insert(at, frame);
                }
                _ => return waypoints,
            }
        }
    }
}

/// Parameter of the point on segment `a → b` nearest to `p`, clamped to [0, 1].
fn projection(a: &[f64], b: &[f64], p: &[f64]) -> f64 {
    let (mut along, mut length2) = (0.0, 0.0);
    for ((a, b), p) in a.iter().zip(b).zip(p) {
        along += (p - a) * (b - a);
        length2 += (b - a) * (b - a);
    }
    if length2 <= f64::EPSILON {
        0.0
    } else {
        (along / length2).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn smooth(frames: usize, width: usize, seed: u64) -> Vec<f64> {
        let mut data = Vec::with_capacity(frames * width);
        for i in 0..frames {
            let t = i as f64 / frames as f64;
            for d in 0..width {
                let phase = (seed as f64 + d as f64) * 0.7;
                data.push((t * (2.0 + d as f64) + phase).sin() * 0.3 + t * d as f64 * 0.05);
            }
        }
        data
    }

    fn options(threshold: f64) -> AweOptions {
        AweOptions { threshold, metric: Metric::PosOnly, gripper: None }
    }

    /// All subsets, smallest first: the minimum by exhaustion, for short trajectories.
    fn brute_force_minimum(spans: &Spans<'_>, frames: usize, threshold: f64) -> usize {
        let inner = frames - 2;
        (0..=inner)
            .find(|&size| {
                (0u32..1 << inner).filter(|m| m.count_ones() as usize == size).any(|mask| {
                    let mut waypoints: Vec<usize> = (1..frames - 1).filter(|i| mask & (1 << (i - 1)) != 0).collect();
                    waypoints.push(frames - 1);
                    spans.reconstruction_error(&waypoints) <= threshold
                })
            })
            .unwrap()
            + 1
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn exact_is_minimal_and_within_the_threshold() {
        for seed in 0..6 {
            let data = smooth(14, 3, seed);
            let trajectory = Trajectory { width: 3, data: &data };
            for threshold in [0.002, 0.01, 0.05] {
                let o = options(threshold);
                let exact = extract(&trajectory, &o, Mode::Exact).unwrap();
                assert!(exact.max_error <= threshold, "{seed} {threshold}: {exact:?}");
                assert_eq!(*exact.indices.last().unwrap(), 13);
                let spans = Spans::new(&trajectory, &o).unwrap();
                assert_eq!(exact.indices.len(), brute_force_minimum(&spans, 14, threshold), "{seed} {threshold}");
                let greedy = extract(&trajectory, &o, Mode::Greedy).unwrap();
                assert!(greedy.max_error <= threshold && greedy.indices.len() >= exact.indices.len());
            }
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_straight_line_needs_only_its_last_frame() {
        let data: Vec<f64> = (0..50).flat_map(|i| [i as f64, 2.0 * i as f64]).collect();
        let trajectory = Trajectory { width: 2, data: &data };
        for mode in [Mode::Exact, Mode::Greedy] {
            assert_eq!(extract(&trajectory, &options(1e-9), mode).unwrap().indices, vec![49]);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn gripper_changes_force_waypoints() {
        let data: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let trajectory = Trajectory { width: 1, data: &data };
        let gripper = (0..20).map(|i| if (8..15).contains(&i) { 1.0 } else { 0.0 }).collect();
        let o = AweOptions { threshold: 0.1, metric: Metric::PosOnly, gripper: Some(gripper) };
        for mode in [Mode::Exact, Mode::Greedy] {
            assert_eq!(extract(&trajectory, &o, mode).unwrap().indices, vec![7, 14, 19]);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn geometric_error_adds_rotation() {
        // Constant position; the orientation turns 0.4 rad about z and back.
        let angle = |i: usize| 0.4 * (1.0 - ((i as f64 - 5.0) / 5.0).abs());
        let data: Vec<f64> = (0..11)
            .flat_map(|i| {
                let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle(i));
                [0.0, 0.0, 0.0, q.i, q.j, q.k, q.w]
            })
            .collect();
        let trajectory = Trajectory { width: 7, data: &data };
        let o = AweOptions { threshold: 0.05, metric: Metric::Geometric, gripper: None };
        let spans = Spans::new(&trajectory, &o).unwrap();
        assert!((spans.frame_error(0, 10, 5) - 0.4).abs() < 1e-9);
        let exact = extract(&trajectory, &o, Mode::Exact).unwrap();
        assert_eq!(exact.indices, vec![5, 10]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn bad_input_is_an_error() {
        let data = [0.0, 1.0, f64::NAN, 3.0];
        let nan = Trajectory { width: 2, data: &data };
        assert!(matches!(
            extract(&nan, &options(0.1), Mode::Exact),
            Err(AweError::NotFinite { frame: 1, column: 0, .. })
        ));
        let short = Trajectory { width: 2, data: &data[..2] };
        assert_eq!(extract(&short, &options(0.1), Mode::Exact), Err(AweError::TooShort(1)));
        let ok = Trajectory { width: 1, data: &[0.0, 1.0, 2.0] };
        assert_eq!(extract(&ok, &options(0.0), Mode::Exact), Err(AweError::Threshold(0.0)));
        assert!(matches!(
            extract(&ok, &AweOptions { gripper: Some(vec![0.0]), ..options(0.1) }, Mode::Greedy),
            Err(AweError::GripperLength { got: 1, frames: 3 })
        ));
        assert_eq!(
            extract(&ok, &AweOptions { metric: Metric::Geometric, ..options(0.1) }, Mode::Exact),
            Err(AweError::GeometricWidth(1))
        );
        let ragged = Trajectory { width: 2, data: &[0.0, 1.0, 2.0] };
        assert!(matches!(extract(&ragged, &options(0.1), Mode::Exact), Err(AweError::Shape { .. })));
    }
}
