//! Helpers shared by the unit tests of several modules.

use crate::labels::schema::{Labels, Provenance, Segment, SegmentKind};

/// Labels of episode "e" at 20 fps from (start, end, kind) spans; the last end sets the length.
pub(crate) fn labels(spans: &[(u64, u64, SegmentKind)]) -> Labels {
    Labels {
        episode_id: "e".into(),
        fps: 20.0,
        frame_count: spans.last().expect("at least one span").1 + 1,
        segments: spans
            .iter()
            .map(|&(start_frame, end_frame, kind)| Segment {
                start_frame,
                end_frame,
                kind,
                subtask: String::new(),
                reasoning: String::new(),
            })
            .collect(),
        provenance: Provenance::new("test", "0", "now"),
    }
}
