//! The rival labellers VOLT is compared with, and their building blocks.
//!
//! - [`awe`]: AWE waypoint extraction, `exact` and `greedy` (used by SAIL).
//! - [`awe_reference`]: robot-awe's own dynamic programme, reproduced exactly.
//! - [`clustering`]: DBSCAN and HDBSCAN.
//! - [`constant`]: the `uniform` and `all-maintain` labellings.
//! - [`sail`]: the SAIL labeller (AWE waypoints + DBSCAN).
//! - [`demospeedup`]: the DemoSpeedup labeller (policy entropy + HDBSCAN).

pub mod awe;
pub mod awe_reference;
pub mod clustering;
pub mod constant;
pub mod demospeedup;
pub mod sail;
pub mod trajectory;

use crate::labels::normalize::{normalize, NormalizeOptions, Proposal};
use crate::labels::schema::{LabelError, Segment, SegmentKind};

/// The subtask and reasoning a labeller writes for its precise and its casual stretches.
pub(crate) struct StretchTexts {
    pub precise: (&'static str, &'static str),
    pub casual: (&'static str, &'static str),
}

/// Segments from a per-frame precise flag: each run of precise frames is maintain-speed,
/// each run of the others speed-up.
pub(crate) fn segments_from_flags(
    precise: &[bool],
    fps: f64,
    texts: &StretchTexts,
) -> Result<Vec<Segment>, LabelError> {
    let mut proposals: Vec<Proposal> = Vec::new();
    for (frame, &flag) in precise.iter().enumerate() {
        let kind = if flag { SegmentKind::MaintainSpeed } else { SegmentKind::SpeedUp };
        match proposals.last_mut() {
            Some(last) if last.kind == kind => last.end_frame = frame as i64,
            _ => {
                let (subtask, reasoning) = if flag { texts.precise } else { texts.casual };
                proposals.push(Proposal {
                    index: proposals.len() + 1,
                    start_frame: frame as i64,
                    end_frame: frame as i64,
                    kind,
                    subtask: subtask.to_string(),
                    reasoning: reasoning.to_string(),
                });
            }
        }
    }
    Ok(normalize(proposals, fps, precise.len() as u64, &NormalizeOptions::strict())?.labels)
}
