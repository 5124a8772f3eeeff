//! The two constant labellings the paper compares against: `uniform` (every frame speed-up,
//! which with one rate is plain Demo-D) and `all-maintain` (every frame maintain-speed).

use crate::labels::schema::{check_timebase, LabelError, Labels, Provenance, Segment, SegmentKind};

/// Labels that give the whole episode one kind. `labeller` is `uniform` for speed-up and
/// `all-maintain` for maintain-speed; `created_at` comes from the caller.
pub fn constant_labels(
    episode_id: &str,
    fps: f64,
    frame_count: u64,
    kind: SegmentKind,
    created_at: &str,
) -> Result<Labels, LabelError> {
    check_timebase(fps, frame_count)?;
    let (labeller, subtask) = match kind {
        SegmentKind::SpeedUp => ("uniform", "whole demonstration (uniform acceleration)"),
        SegmentKind::MaintainSpeed => ("all-maintain", "whole demonstration (no acceleration)"),
    };
    Ok(Labels {
        episode_id: episode_id.to_string(),
        fps,
        frame_count,
        segments: vec![Segment {
            start_frame: 0,
            end_frame: frame_count - 1,
            kind,
            subtask: subtask.to_string(),
            reasoning: format!("the {labeller} baseline labels every frame {kind}"),
        }],
        provenance: Provenance::new(labeller, env!("CARGO_PKG_VERSION"), created_at),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::resample::{demo_d, plan, Rates};
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn uniform_with_one_rate_is_demo_d() {
        let labels = constant_labels("e", 20.0, 101, SegmentKind::SpeedUp, "now").unwrap();
        assert_eq!(labels.provenance.labeller, "uniform");
        let volt = plan(&labels, Rates { speed_up: 3.0, maintain_speed: 1.0 }, 0).unwrap();
        assert_eq!(volt, demo_d(101, 3, 20.0).unwrap());
        let keep = constant_labels("e", 20.0, 101, SegmentKind::MaintainSpeed, "now").unwrap();
        assert_eq!(keep.provenance.labeller, "all-maintain");
        assert!(constant_labels("e", 20.0, 0, SegmentKind::SpeedUp, "now").is_err());
    }
}
