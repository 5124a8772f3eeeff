//! The text timeline of a labelling (`volt labels show`): a bar of its segments and a table
//! of them, with their reasoning if asked.

use crate::labels::schema::{Labels, SegmentKind};
use crate::labels::timecode::{format_frame, format_timecode};

/// The text timeline `volt labels show` prints.
pub fn timeline_text(labels: &Labels, with_reasoning: bool) -> String {
    const WIDTH: u64 = 64;
    let p = &labels.provenance;
    let mut text = format!(
        "{} · {} frames · {} at {} fps · {} {}{}\n",
        labels.episode_id,
        labels.frame_count,
        format_timecode(labels.duration_s()),
        labels.fps,
        p.labeller,
        p.labeller_version,
        p.model.as_ref().map(|m| format!(" · {m}")).unwrap_or_default()
    );
    let bar: String = (0..WIDTH)
        .map(|column| {
            let frame = ((2 * column + 1) * labels.frame_count / (2 * WIDTH)).min(labels.frame_count - 1);
            match labels.segment_at(frame).map(|s| s.kind) {
                Some(SegmentKind::SpeedUp) => '>',
                Some(SegmentKind::MaintainSpeed) => '=',
                None => ' ',
            }
        })
        .collect();
    text.push_str(&format!("|{bar}|   > speed-up   = maintain-speed\n"));
    text.push_str(&format!("{:>3}  {:<15} {:<9} {:<9} {:>6}  subtask\n", "#", "kind", "start", "end", "frames"));
    for (i, s) in labels.segments.iter().enumerate() {
        text.push_str(&format!(
            "{:>3}  {:<15} {:<9} {:<9} {:>6}  {}\n",
            i + 1,
            s.kind.as_str(),
            format_frame(s.start_frame, labels.fps),
            format_frame(s.end_frame, labels.fps),
            s.len_frames(),
            s.subtask
        ));
        if with_reasoning && !s.reasoning.is_empty() {
            text.push_str(&format!("{:>5}{}\n", "", s.reasoning));
        }
    }
    text
}
