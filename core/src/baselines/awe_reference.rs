//! AWE's public dynamic programme as robot-awe 0.1 computes it (`dp_waypoint_selection`, the
//! algorithm SAIL relies on), quirks included, so that its waypoints come out identical.
//! Written from the description in `tests/fixtures/baselines/awe_notes.md` and checked
//! waypoint for waypoint against robot-awe's outputs (`awe.json` beside it).
//!
//! How it differs from [`super::awe`]'s `exact` mode:
//! - the span that ends at waypoint `i` starts one frame after the previous waypoint (frame
//!   `k` after waypoint `k − 1`), so the piece between them is never checked and the result
//!   can break the threshold when measured from waypoint to waypoint;
//! - a span's error counts its first frame and not its last, and must be strictly below the
//!   threshold; a chord whose ends coincide exactly gives NaN, so it never fits;
//! - frame 1 can never end a prefix, and when the last frame cannot be reached the result is
//!   just the forced frames and the last one, without an error;
//! - gripper changes force the frame before them in the geometric mode only, and forced
//!   frames cost nothing: they only split the spans around them;
//! - among equally short solutions the one with the longest last span wins.
//!
//! Unlike robot-awe, the search skips every span that could not improve the count and
//! stops checking a span at its first frame over the threshold (middle first); the result
//! is the same, the work far less than robot-awe's O(n³).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::trajectory::{AweError, Metric, Trajectory};

/// What the reference reads: the measured points, the chord end points and the gripper.
#[derive(Clone, Debug)]
pub struct ReferenceInput<'a> {
    /// Points measured against the chords (robot-awe's `gt_states`): rows of any width for
    /// `PosOnly`; `[x, y, z, qx, qy, qz, qw]` for `Geometric`.
    pub measured: Trajectory<'a>,
    /// Chord end points (robot-awe's `actions`): the same width as `measured` for `PosOnly`,
    /// xyz for `Geometric`. `None`: the measured points (their positions) themselves.
    pub chord_points: Option<Trajectory<'a>>,
    pub metric: Metric,
    /// Gripper command per frame; forces waypoints in the geometric mode only.
    pub gripper: Option<&'a [f64]>,
}

struct Problem<'a> {
    metric: Metric,
    /// Measured values compared with the chord: whole rows, or positions (geometric).
    measured: Vec<&'a [f64]>,
    chords: Vec<&'a [f64]>,
    rotations: Vec<UnitQuaternion<f64>>,
    forced: Vec<usize>,
    threshold: f64,
}

/// The waypoints robot-awe's `dp_waypoint_selection` returns (0-based, ascending, always
/// the last frame). Two frames give `[1]` (robot-awe itself crashes there).
pub fn reference_waypoints(input: &ReferenceInput<'_>, threshold: f64) -> Result<Vec<usize>, AweError> {
    let problem = Problem::new(input, threshold)?;
    let n = problem.measured.len();
    // cost[i]: fewest chosen waypoints to end a prefix at frame i; back[i]: the previous one.
    const UNREACHABLE: usize = usize::MAX;
    let mut cost = vec![UNREACHABLE; n];
    let mut back = vec![0usize; n];
    cost[0] = 0;
    for i in 1..n {
        for k in 1..i {
            let before = cost[k - 1];
            if before == UNREACHABLE || before + 1 >= cost[i] {
                continue;
            }
            if problem.span_fits(k, i) {
                cost[i] = before + 1;
                back[i] = k - 1;
            }
        }
    }
    let mut waypoints: Vec<usize> = problem.forced.clone();
    waypoints.push(n - 1);
    if cost[n - 1] != UNREACHABLE {
        let mut at = n - 1;
        while at > 0 {
            waypoints.push(at);
            at = back[at];
        }
    }
    waypoints.sort_unstable();
    waypoints.dedup();
    Ok(waypoints)
}

impl<'a> Problem<'a> {
    fn new(input: &'a ReferenceInput<'a>, threshold: f64) -> Result<Self, AweError> {
        let measured = &input.measured;
        measured.check_extractable(threshold)?;
        let n = measured.frames();
        let rows = |t: &'a Trajectory<'a>, width: usize| -> Vec<&'a [f64]> {
            (0..t.frames()).map(|i| &t.data[i * t.width..i * t.width + width]).collect()
        };
        let (compared_width, rotations) = match input.metric {
            Metric::PosOnly => (measured.width, Vec::new()),
            Metric::Geometric => (3, measured.orientations()?),
        };
        let chords = match &input.chord_points {
            Some(chords) => {
                chords.check_values()?;
                if chords.frames() != n || chords.width < compared_width {
                    return Err(AweError::Shape { len: chords.data.len(), width: compared_width });
                }
                rows(chords, compared_width)
            }
            None => rows(measured, compared_width),
        };
        let forced = match (input.metric, input.gripper) {
            (Metric::Geometric, Some(gripper)) => {
                if gripper.len() != n {
                    return Err(AweError::GripperLength { got: gripper.len(), frames: n });
                }
                if let Some((frame, value)) = gripper.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                    return Err(AweError::NotFinite { frame, column: measured.width, value: *value });
                }
                (0..n - 1).filter(|&i| gripper[i] != gripper[i + 1]).collect()
            }
            _ => Vec::new(),
        };
        Ok(Problem {
            metric: input.metric,
            measured: rows(measured, compared_width),
            chords,
            rotations,
            forced,
            threshold,
        })
    }

    /// Whether every measured frame `k … i − 1` is strictly within the threshold, the span
    /// split at the forced frames inside it.
    fn span_fits(&self, k: usize, i: usize) -> bool {
        let first_forced = self.forced.partition_point(|&f| f < k);
        let inside = self.forced[first_forced..].iter().copied().take_while(|&f| f < i).filter(|&f| f != k);
        let mut start = k;
        for stop in inside.chain(std::iter::once(i)) {
            if !self.chord_fits(start, stop) {
                return false;
            }
            start = stop;
        }
        true
    }

    /// Whether frames `s … e − 1` are strictly within the threshold of chord `s → e`.
    fn chord_fits(&self, s: usize, e: usize) -> bool {
        let middle = s + (e - s) / 2;
        self.point_error(s, e, middle) < self.threshold
            && (s..e).filter(|&p| p != middle).all(|p| self.point_error(s, e, p) < self.threshold)
    }

    fn point_error(&self, s: usize, e: usize, p: usize) -> f64 {
        let position = segment_distance(self.chords[s], self.chords[e], self.measured[p]);
        match self.metric {
            Metric::PosOnly => position,
            Metric::Geometric => {
                let fraction = (p - s) as f64 / (e - s) as f64;
                let expected = slerp(&self.rotations[s], &self.rotations[e], fraction);
                position + rotation_angle(&expected, &self.rotations[p])
            }
        }
    }
}

/// Distance from `p` to the closed segment `a → b`; NaN when `a == b` exactly (0/0), as in
/// the reference.
fn segment_distance(a: &[f64], b: &[f64], p: &[f64]) -> f64 {
    let (mut along, mut length2) = (0.0, 0.0);
    for ((a, b), p) in a.iter().zip(b).zip(p) {
        along += (p - a) * (b - a);
        length2 += (b - a) * (b - a);
    }
    let t = (along / length2).clamp(0.0, 1.0);
    a.iter().zip(b).zip(p).map(|((a, b), p)| (p - (a + t * (b - a))).powi(2)).sum::<f64>().sqrt()
}

/// robosuite's `quat_slerp`: the start at f = 0, the end at f = 1, the start for (nearly)
/// equal or opposite quaternions, otherwise the shortest-path slerp.
fn slerp(q0: &UnitQuaternion<f64>, q1: &UnitQuaternion<f64>, f: f64) -> UnitQuaternion<f64> {
    if f == 0.0 {
        return *q0;
    }
    if f == 1.0 {
        return *q1;
    }
    let tiny = 4.0 * f64::EPSILON;
    let (a, mut b) = (q0.quaternion().coords, q1.quaternion().coords);
    let mut d = a.dot(&b);
    if (d.abs() - 1.0).abs() < tiny {
        return *q0;
    }
    if d < 0.0 {
        b = -b;
        d = -d;
    }
    let angle = d.clamp(-1.0, 1.0).acos();
    if angle.abs() < tiny {
        return *q0;
    }
    let mixed = (a * ((1.0 - f) * angle).sin() + b * (f * angle).sin()) / angle.sin();
    UnitQuaternion::new_normalize(Quaternion::from(mixed))
}

/// The angle of the rotation taking `measured` to `expected` (scipy's `magnitude`).
fn rotation_angle(expected: &UnitQuaternion<f64>, measured: &UnitQuaternion<f64>) -> f64 {
    let relative = expected * measured.inverse();
    let q = relative.quaternion();
    2.0 * Vector3::new(q.i, q.j, q.k).norm().atan2(q.w.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn pos_only(data: &[f64], width: usize) -> ReferenceInput<'_> {
        ReferenceInput {
            measured: Trajectory { width, data },
            chord_points: None,
            metric: Metric::PosOnly,
            gripper: None,
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn quirks_of_the_reference() {
        // A straight line: one chord from frame 1 covers everything; frame 1 is never chosen.
        let line: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(reference_waypoints(&pos_only(&line, 1), 0.01).unwrap(), vec![9]);
        // Two frames: [1]. A repeated frame makes chords over it NaN, hence never feasible.
        assert_eq!(reference_waypoints(&pos_only(&[0.0, 1.0], 1), 0.01).unwrap(), vec![1]);
        let hold = [0.0, 1.0, 1.0, 2.0, 3.0];
        assert!(segment_distance(&[1.0], &[1.0], &[1.0]).is_nan());
        assert_eq!(reference_waypoints(&pos_only(&hold, 1), 0.01).unwrap(), vec![4]);
        assert!(matches!(reference_waypoints(&pos_only(&[0.0], 1), 0.01), Err(AweError::TooShort(1))));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn slerp_matches_its_definition() {
        let a = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.0);
        let b = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0);
        let half = slerp(&a, &b, 0.5);
        assert!((half.angle() - 0.5).abs() < 1e-12);
        // The opposite sign of the same rotation takes the short way.
        let flipped = UnitQuaternion::new_unchecked(-b.into_inner());
        assert!((rotation_angle(&slerp(&a, &flipped, 0.5), &half)).abs() < 1e-12);
    }
}
