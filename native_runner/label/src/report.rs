//! The label report (`volt-label.json`) every labeller writes beside its label files, last,
//! so that its presence says the labelling is whole: one entry per episode.

use serde_json::json;
use volt_core::labels::schema::{Labels, SegmentKind};

/// One episode's entry in the report: its labels file, frames, segments and maintain-speed
/// frames, and what the labeller adds (`detail`).
pub(crate) fn episode_summary(labels: &Labels, file: &str, detail: serde_json::Value) -> serde_json::Value {
    json!({
        "episode": labels.episode_id,
        "file": file,
        "frames": labels.frame_count,
        "segments": labels.segments.len(),
        "maintain_frames": maintain_frames(labels),
        "detail": detail,
    })
}

/// Frames of an episode's maintain-speed segments.
pub(crate) fn maintain_frames(labels: &Labels) -> u64 {
    labels.segments.iter().filter(|s| s.kind == SegmentKind::MaintainSpeed).map(|s| s.len_frames()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use volt_core::labels::schema::{Provenance, Segment};

    fn segment(start_frame: u64, end_frame: u64, kind: SegmentKind) -> Segment {
        Segment { start_frame, end_frame, kind, subtask: String::new(), reasoning: String::new() }
    }

    #[test]
    fn the_entry_counts_maintain_speed_frames() {
        let labels = Labels {
            episode_id: "ep".into(),
            fps: 10.0,
            frame_count: 30,
            segments: vec![
                segment(0, 9, SegmentKind::SpeedUp),
                segment(10, 19, SegmentKind::MaintainSpeed),
                segment(20, 29, SegmentKind::SpeedUp),
            ],
            provenance: Provenance::new("test", "0", "2025-01-01T00:00:00Z"),
        };
        let entry = episode_summary(&labels, "ep.labels.json", json!({"waypoints": [3]}));
        assert_eq!(
            entry,
            json!({"episode": "ep", "file": "ep.labels.json", "frames": 30, "segments": 3, "maintain_frames": 10,
                   "detail": {"waypoints": [3]}})
        );
    }
}
