//! The SAIL labeller (Arachchige et al. 2025), as its public code does it: AWE waypoints of
//! the end-effector poses (robot-awe's dynamic programme, threshold 0.005), DBSCAN on the
//! waypoints' xyz only (eps 0.025 m, min_samples 3). A waypoint in a cluster is precise, and
//! so is the stretch between two consecutive waypoints that are both in clusters; everything
//! else may be sped up.

use std::collections::BTreeMap;

use serde_json::json;

use super::awe::{AweError, Metric, Trajectory};
use super::awe_reference::{reference_waypoints, ReferenceInput};
use super::clustering::{dbscan, ClusterError};
use super::{segments_from_flags, StretchTexts};
use crate::labels::schema::{check_timebase, LabelError, Labels, Provenance};
use crate::robot::{hand_pose, JOINTS};

/// Which stretches between waypoints count as precise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpanRule {
    /// Between two consecutive waypoints that are both in clusters (SAIL's rule as
    /// described; it also marks a transit from one cluster to the next).
    AnyCluster,
    /// Between two consecutive waypoints of the same cluster only.
    SameCluster,
}

/// SAIL's knobs, with its defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct SailParams {
    pub awe_threshold: f64,
    pub dbscan_eps_m: f64,
    pub dbscan_min_samples: usize,
    pub span_rule: SpanRule,
}

impl Default for SailParams {
    /// The simulation settings; SAIL's real-robot variant uses `dbscan_eps_m` 0.04.
    fn default() -> Self {
        SailParams { awe_threshold: 0.005, dbscan_eps_m: 0.025, dbscan_min_samples: 3, span_rule: SpanRule::AnyCluster }
    }
}

/// Why an episode cannot be labelled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SailError {
    #[error("AWE: {0}")]
    Awe(#[from] AweError),
    #[error("DBSCAN: {0}")]
    Cluster(#[from] ClusterError),
    #[error("labels: {0}")]
    Labels(#[from] LabelError),
    #[error("joint row {0} has {1} values; the Franka has 7 joints")]
    Joints(usize, usize),
}

/// End-effector poses `[x, y, z, qx, qy, qz, qw]` (the hand's TCP) from rows of 7 joint
/// positions in radians, by the Panda's forward kinematics.
pub fn tcp_rows_from_joints(joint_rows: &[Vec<f64>]) -> Result<Vec<f64>, SailError> {
    let mut rows = Vec::with_capacity(joint_rows.len() * 7);
    for (i, row) in joint_rows.iter().enumerate() {
        let q: [f64; JOINTS] = row.as_slice().try_into().map_err(|_| SailError::Joints(i, row.len()))?;
        let pose = hand_pose(&q);
        let r = pose.rotation.quaternion();
        rows.extend(pose.translation.vector.iter().copied());
        rows.extend([r.i, r.j, r.k, r.w]);
    }
    Ok(rows)
}

/// What the labeller found, for inspection beside the labels.
#[derive(Clone, Debug, PartialEq)]
pub struct SailResult {
    pub labels: Labels,
    pub waypoints: Vec<usize>,
    /// DBSCAN label of each waypoint (−1: not in a cluster).
    pub clusters: Vec<i64>,
}

/// Labels one episode from its end-effector poses (rows `[x, y, z, qx, qy, qz, qw]`) and,
/// when known, its gripper command per frame (its changes force waypoints).
pub fn sail_labels(
    episode_id: &str,
    fps: f64,
    poses: &[f64],
    gripper: Option<&[f64]>,
    params: &SailParams,
    created_at: &str,
) -> Result<SailResult, SailError> {
    let measured = Trajectory { width: 7, data: poses };
    let frames = measured.frames();
    check_timebase(fps, frames as u64)?;
    let input = ReferenceInput { measured, chord_points: None, metric: Metric::Geometric, gripper };
    let waypoints = reference_waypoints(&input, params.awe_threshold)?;
    let xyz: Vec<Vec<f64>> = waypoints.iter().map(|&w| poses[w * 7..w * 7 + 3].to_vec()).collect();
    let clusters = dbscan(&xyz, params.dbscan_eps_m, params.dbscan_min_samples)?;

    let precise = precise_frames(frames, &waypoints, &clusters, params.span_rule);
    let texts = StretchTexts {
        precise: (
            "clustered waypoints",
            "AWE waypoints cluster here (DBSCAN on their positions): the demonstrator slowed down",
        ),
        casual: ("sparse waypoints", "no waypoint cluster: free motion"),
    };
    let segments = segments_from_flags(&precise, fps, &texts)?;
    let mut provenance = Provenance::new("sail", env!("CARGO_PKG_VERSION"), created_at);
    provenance.parameters = BTreeMap::from([
        ("awe".to_string(), json!("reference")),
        ("awe_threshold".to_string(), json!(params.awe_threshold)),
        ("dbscan_eps_m".to_string(), json!(params.dbscan_eps_m)),
        ("dbscan_min_samples".to_string(), json!(params.dbscan_min_samples)),
        ("span_rule".to_string(), json!(format!("{:?}", params.span_rule))),
    ]);
    Ok(SailResult {
        labels: Labels { episode_id: episode_id.to_string(), fps, frame_count: frames as u64, segments, provenance },
        waypoints,
        clusters,
    })
}

/// Which frames are precise: clustered waypoints, and the stretches between consecutive
/// waypoints that the rule joins.
pub fn precise_frames(frames: usize, waypoints: &[usize], clusters: &[i64], rule: SpanRule) -> Vec<bool> {
    let mut precise = vec![false; frames];
    for (j, (&w, &cluster)) in waypoints.iter().zip(clusters).enumerate() {
        if cluster == -1 {
            continue;
        }
        precise[w] = true;
        if let Some((&next, &next_cluster)) = waypoints.get(j + 1).zip(clusters.get(j + 1)) {
            let joined = match rule {
                SpanRule::AnyCluster => next_cluster != -1,
                SpanRule::SameCluster => next_cluster == cluster,
            };
            if joined {
                precise[w..=next].fill(true);
            }
        }
    }
    precise
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::schema::SegmentKind;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn clustered_waypoints_and_the_spans_between_them_are_precise() {
        let waypoints = [3, 5, 7, 12, 15, 19];
        let clusters = [-1, 0, 0, 1, 1, -1];
        let any = precise_frames(20, &waypoints, &clusters, SpanRule::AnyCluster);
        let precise: Vec<usize> = (0..20).filter(|&i| any[i]).collect();
        assert_eq!(precise, (5..=15).collect::<Vec<_>>());
        let same = precise_frames(20, &waypoints, &clusters, SpanRule::SameCluster);
        let precise: Vec<usize> = (0..20).filter(|&i| same[i]).collect();
        assert_eq!(precise, vec![5, 6, 7, 12, 13, 14, 15]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn an_episode_becomes_a_valid_labelling() {
        // A hand that circles slowly three times over one spot, then moves away fast: AWE
        // needs waypoints around the circles, close together, so DBSCAN groups them.
        let mut poses = Vec::new();
        for i in 0..200 {
            let (x, y) = if i < 150 {
                let a = i as f64 / 50.0 * std::f64::consts::TAU;
                (0.4 + 0.01 * a.cos(), 0.01 * a.sin())
            } else {
                (0.41 + (i - 150) as f64 * 0.01, 0.0)
            };
            poses.extend([x, y, 0.3, 1.0, 0.0, 0.0, 0.0]);
        }
        let result = sail_labels("circle", 20.0, &poses, None, &SailParams::default(), "now").unwrap();
        assert!(crate::labels::normalize::is_cover(&result.labels.segments, 200));
        assert!(result.clusters.iter().any(|&c| c != -1), "{:?} {:?}", result.waypoints, result.clusters);
        let kinds = result.labels.kind_per_frame();
        assert_eq!(kinds[100], SegmentKind::MaintainSpeed, "{:?}", result.labels.segments);
        assert_eq!(kinds[185], SegmentKind::SpeedUp, "{:?}", result.labels.segments);
        assert_eq!(result.labels.provenance.labeller, "sail");
        let bad = sail_labels("x", 20.0, &poses[..7], None, &SailParams::default(), "now");
        assert!(matches!(bad, Err(SailError::Awe(AweError::TooShort(1)))));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn poses_from_joints_use_the_hand_tcp() {
        let rows = tcp_rows_from_joints(&[vec![0.0; 7]]).unwrap();
        assert!((rows[0] - 0.088).abs() < 1e-12 && (rows[2] - 0.8226).abs() < 1e-12);
        assert_eq!(tcp_rows_from_joints(&[vec![0.0; 6]]), Err(SailError::Joints(0, 6)));
    }
}
