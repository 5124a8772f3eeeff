//! Agreement between two labellings of one episode: how often they give a frame the same
//! kind, how well each kind's frames overlap, how far apart their boundaries are, and how
//! often each switches. Used to judge a VLM's labels against a human's or a baseline's.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::labels::schema::{Labels, SegmentKind};

/// The agreement of labelling `b` with labelling `a`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Agreement {
    pub frames: u64,
    /// Share of frames given the same kind.
    pub frame_accuracy: f64,
    /// Intersection over union of each kind's frames (`None` when neither has the kind).
    pub iou: BTreeMap<SegmentKind, Option<f64>>,
    /// Distance in frames from each boundary of either labelling to the nearest boundary of
    /// the other (`None` when one of them has no boundary while the other has).
    pub boundary_distance_mean_frames: Option<f64>,
    pub boundary_distance_max_frames: Option<u64>,
    /// Kind changes in `a` and in `b`.
    pub switches: (usize, usize),
}

/// Why two labellings cannot be compared.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AgreementError {
    #[error("the labellings are of different episodes ({0} and {1})")]
    Episode(String, String),
    #[error("the labellings cover {0} and {1} frames; they must cover the same episode")]
    Frames(u64, u64),
}

/// Frames where the kind changes: the first frame of every segment but the first.
fn boundaries(kinds: &[SegmentKind]) -> Vec<u64> {
    (1..kinds.len()).filter(|&i| kinds[i] != kinds[i - 1]).map(|i| i as u64).collect()
}

fn nearest(sorted: &[u64], frame: u64) -> u64 {
    let at = sorted.partition_point(|&b| b < frame);
    let after = sorted.get(at).map(|b| b - frame);
    let before = at.checked_sub(1).map(|i| frame - sorted[i]);
    after.into_iter().chain(before).min().expect("called with a non-empty list")
}

/// Compares two labellings of the same episode.
pub fn compare(a: &Labels, b: &Labels) -> Result<Agreement, AgreementError> {
    if a.episode_id != b.episode_id {
        return Err(AgreementError::Episode(a.episode_id.clone(), b.episode_id.clone()));
    }
    if a.frame_count != b.frame_count {
        return Err(AgreementError::Frames(a.frame_count, b.frame_count));
    }
    let (ka, kb) = (a.kind_per_frame(), b.kind_per_frame());
    let same = ka.iter().zip(&kb).filter(|(x, y)| x == y).count();
    let iou = SegmentKind::ALL
        .iter()
        .map(|&kind| {
            let both = ka.iter().zip(&kb).filter(|(x, y)| **x == kind && **y == kind).count();
            let either = ka.iter().zip(&kb).filter(|(x, y)| **x == kind || **y == kind).count();
            (kind, (either > 0).then(|| both as f64 / either as f64))
        })
        .collect();
    let (ba, bb) = (boundaries(&ka), boundaries(&kb));
    let distances: Vec<u64> = if ba.is_empty() || bb.is_empty() {
        Vec::new()
    } else {
        ba.iter().map(|&f| nearest(&bb, f)).chain(bb.iter().map(|&f| nearest(&ba, f))).collect()
    };
    let comparable = !distances.is_empty() || (ba.is_empty() && bb.is_empty());
    Ok(Agreement {
        frames: a.frame_count,
        frame_accuracy: same as f64 / ka.len() as f64,
        iou,
        boundary_distance_mean_frames: comparable.then(|| {
            if distances.is_empty() {
                0.0
            } else {
                distances.iter().sum::<u64>() as f64 / distances.len() as f64
            }
        }),
        boundary_distance_max_frames: comparable.then(|| distances.iter().copied().max().unwrap_or(0)),
        switches: (ba.len(), bb.len()),
    })
}

/// The per-episode agreement table of `volt labels compare`.
pub fn agreement_table(results: &[(String, Agreement)]) -> String {
    let iou = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
    let mut text = String::new();
    text += &format!(
        "{:<24} {:>7} {:>9} {:>9} {:>9} {:>17} {:>9}\n",
        "episode", "frames", "accuracy", "IoU up", "IoU keep", "boundary mean/max", "switches"
    );
    for (id, r) in results {
        let boundary = match (r.boundary_distance_mean_frames, r.boundary_distance_max_frames) {
            (Some(mean), Some(max)) => format!("{mean:.1}/{max}"),
            _ => "-".to_string(),
        };
        text += &format!(
            "{:<24} {:>7} {:>9.3} {:>9} {:>9} {:>17} {:>9}\n",
            id,
            r.frames,
            r.frame_accuracy,
            iou(r.iou[&SegmentKind::SpeedUp]),
            iou(r.iou[&SegmentKind::MaintainSpeed]),
            boundary,
            format!("{}/{}", r.switches.0, r.switches.1)
        );
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::labels;
    use wasm_bindgen_test::wasm_bindgen_test;
    use SegmentKind::{MaintainSpeed as M, SpeedUp as S};

    #[wasm_bindgen_test(unsupported = test)]
    fn identical_labellings_agree_fully() {
        let a = labels(&[(0, 49, S), (50, 99, M)]);
        let r = compare(&a, &a).unwrap();
        assert_eq!(r.frame_accuracy, 1.0);
        assert_eq!(r.iou[&S], Some(1.0));
        assert_eq!((r.boundary_distance_mean_frames, r.boundary_distance_max_frames), (Some(0.0), Some(0)));
        assert_eq!(r.switches, (1, 1));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn shifted_boundaries_are_measured_both_ways() {
        let a = labels(&[(0, 49, S), (50, 99, M)]);
        let b = labels(&[(0, 39, S), (40, 69, M), (70, 99, S)]);
        let r = compare(&a, &b).unwrap();
        // Frames 40–49 and 70–99 differ: 40 of 100.
        assert!((r.frame_accuracy - 0.6).abs() < 1e-12);
        assert!((r.iou[&S].unwrap() - 40.0 / 80.0).abs() < 1e-12);
        assert!((r.iou[&M].unwrap() - 20.0 / 60.0).abs() < 1e-12);
        // a's boundary 50 → b's 40: 10; b's 40 → 10, b's 70 → 20.
        assert_eq!(r.boundary_distance_max_frames, Some(20));
        assert!((r.boundary_distance_mean_frames.unwrap() - 40.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.switches, (1, 2));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn one_sided_boundaries_and_mismatches() {
        let uniform = labels(&[(0, 99, S)]);
        let split = labels(&[(0, 49, S), (50, 99, M)]);
        let r = compare(&uniform, &split).unwrap();
        assert_eq!(r.boundary_distance_max_frames, None);
        assert_eq!(r.iou[&M], Some(0.0));
        assert_eq!(compare(&uniform, &uniform).unwrap().iou[&M], None);
        let short = labels(&[(0, 9, S)]);
        assert_eq!(compare(&uniform, &short), Err(AgreementError::Frames(100, 10)));
        let mut other = uniform.clone();
        other.episode_id = "f".into();
        assert!(matches!(compare(&uniform, &other), Err(AgreementError::Episode(..))));
    }
}
