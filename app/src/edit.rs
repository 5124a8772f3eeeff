//! Editing the human labelling: the operations of the editor (move a boundary, split at the
//! playhead, merge, change kind, delete, accept proposed segments) and their undo history.
//!
//! Every operation keeps the labelling a gap-free, ordered cover of the episode's frames.
//! Neighbours of one kind are allowed while editing (a split makes two); [`canonical`] merges
//! them, as the core's validator would, before a save.

use volt_core::labels::schema::{Labels, Segment, SegmentKind};

/// Why an edit was not made (shown in the status line).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EditRefused(pub String);

type EditResult = Result<(), EditRefused>;

fn refuse(message: impl Into<String>) -> EditResult {
    Err(EditRefused(message.into()))
}

/// A fresh human labelling: one maintain-speed segment over the whole episode (the safe kind).
pub fn blank(episode_id: &str, fps: f64, frame_count: u64, created_at: &str) -> Labels {
    Labels {
        episode_id: episode_id.to_string(),
        fps,
        frame_count,
        segments: vec![Segment {
            start_frame: 0,
            end_frame: frame_count.saturating_sub(1),
            kind: SegmentKind::MaintainSpeed,
            subtask: "unlabelled".into(),
            reasoning: String::new(),
        }],
        provenance: volt_core::labels::schema::Provenance::new("human", env!("CARGO_PKG_VERSION"), created_at),
    }
}

/// The segment holding `frame` (the last one for frames past the end).
pub fn segment_index_at(labels: &Labels, frame: u64) -> usize {
    labels.segments.iter().position(|s| s.contains(frame)).unwrap_or(labels.segments.len().saturating_sub(1))
}

/// Moves boundary `boundary` (between segments `boundary` and `boundary + 1`) so that the
/// later segment starts at `start_frame`; both keep at least one frame.
pub fn move_boundary(labels: &mut Labels, boundary: usize, start_frame: u64) -> EditResult {
    if boundary + 1 >= labels.segments.len() {
        return refuse(format!("there is no boundary {boundary}"));
    }
    let low = labels.segments[boundary].start_frame + 1;
    let high = labels.segments[boundary + 1].end_frame;
    let start = start_frame.clamp(low, high);
    labels.segments[boundary].end_frame = start - 1;
    labels.segments[boundary + 1].start_frame = start;
    Ok(())
}

/// Splits the segment holding `frame` so that a new segment starts there.
pub fn split_at(labels: &mut Labels, frame: u64) -> EditResult {
    let index = segment_index_at(labels, frame);
    let segment = labels.segments[index].clone();
    if frame <= segment.start_frame || frame > segment.end_frame {
        return refuse(format!("frame {frame} is already a segment's first frame"));
    }
    labels.segments[index].end_frame = frame - 1;
    labels.segments.insert(index + 1, Segment { start_frame: frame, ..segment });
    Ok(())
}

/// Merges segment `index` with the next one; the merged segment keeps the first one's kind.
pub fn merge_with_next(labels: &mut Labels, index: usize) -> EditResult {
    if index + 1 >= labels.segments.len() {
        return refuse("the last segment has no next segment to merge with");
    }
    let next = labels.segments.remove(index + 1);
    let merged = &mut labels.segments[index];
    merged.end_frame = next.end_frame;
    join_text(&mut merged.subtask, &next.subtask, "; ");
    join_text(&mut merged.reasoning, &next.reasoning, " ");
    Ok(())
}

fn join_text(into: &mut String, other: &str, separator: &str) {
    if !other.is_empty() && into != other {
        if !into.is_empty() {
            into.push_str(separator);
        }
        into.push_str(other);
    }
}

/// Sets the kind of segment `index`.
pub fn set_kind(labels: &mut Labels, index: usize, kind: SegmentKind) -> EditResult {
    match labels.segments.get_mut(index) {
        Some(segment) => {
            segment.kind = kind;
            Ok(())
        }
        None => refuse(format!("there is no segment {index}")),
    }
}

/// Deletes segment `index`: its frames go to the previous segment (to the next for the first).
pub fn delete(labels: &mut Labels, index: usize) -> EditResult {
    if labels.segments.len() < 2 {
        return refuse("the only segment cannot be deleted (change its kind instead)");
    }
    if index >= labels.segments.len() {
        return refuse(format!("there is no segment {index}"));
    }
    let removed = labels.segments.remove(index);
    if index == 0 {
        labels.segments[0].start_frame = removed.start_frame;
    } else {
        labels.segments[index - 1].end_frame = removed.end_frame;
    }
    Ok(())
}

/// Writes `segment` (from another lane) over the frames it covers; the segments it overlaps
/// are trimmed or removed.
pub fn accept_segment(labels: &mut Labels, segment: &Segment) -> EditResult {
    let last = labels.frame_count.saturating_sub(1);
    if segment.start_frame > segment.end_frame || segment.end_frame > last {
        return refuse(format!(
            "frames {}–{} do not fit this episode's 0–{last}",
            segment.start_frame, segment.end_frame
        ));
    }
    let mut out = Vec::with_capacity(labels.segments.len() + 2);
    for s in &labels.segments {
        if s.end_frame < segment.start_frame || s.start_frame > segment.end_frame {
            out.push(s.clone());
            continue;
        }
        if s.start_frame < segment.start_frame {
            out.push(Segment { end_frame: segment.start_frame - 1, ..s.clone() });
        }
        if s.end_frame > segment.end_frame {
            out.push(Segment { start_frame: segment.end_frame + 1, ..s.clone() });
        }
    }
    out.push(segment.clone());
    out.sort_by_key(|s| s.start_frame);
    labels.segments = out;
    Ok(())
}

/// Replaces every segment by those of `proposal` (a labelling of the same episode).
pub fn accept_all(labels: &mut Labels, proposal: &Labels) -> EditResult {
    if proposal.frame_count != labels.frame_count {
        return refuse(format!(
            "the {} labelling covers {} frames, this episode has {}",
            proposal.provenance.labeller, proposal.frame_count, labels.frame_count
        ));
    }
    labels.segments = proposal.segments.clone();
    labels.provenance.parameters.insert("accepted_from".into(), proposal.provenance.labeller.clone().into());
    Ok(())
}

/// The labelling as it is saved: neighbours of one kind merged (texts joined).
pub fn canonical(labels: &Labels) -> (Labels, usize) {
    let mut out = labels.clone();
    let mut merged = 0;
    let mut index = 0;
    while index + 1 < out.segments.len() {
        if out.segments[index].kind == out.segments[index + 1].kind {
            merge_with_next(&mut out, index).expect("there is a next segment");
            merged += 1;
        } else {
            index += 1;
        }
    }
    (out, merged)
}

/// The human labelling with its undo and redo stacks and whether it changed since the last
/// save.
#[derive(Clone, Debug)]
pub struct Editor {
    pub labels: Labels,
    undo: Vec<Labels>,
    redo: Vec<Labels>,
    /// The labelling as last saved or loaded (a fresh one: as it started).
    saved: Labels,
    /// The revision the labelling is based on (for the server's conflict check).
    pub based_on: Option<String>,
    /// The labelling when the gesture in progress began.
    gesture_start: Option<Labels>,
}

/// The most undo steps kept.
const UNDO_DEPTH: usize = 500;

impl Editor {
    /// An editor over a stored labelling (`revision` given) or a fresh one (`None`).
    pub fn new(labels: Labels, revision: Option<String>) -> Self {
        let saved = labels.clone();
        Editor { labels, undo: Vec::new(), redo: Vec::new(), saved, based_on: revision, gesture_start: None }
    }

    /// Applies an edit as one undo step; a refused edit leaves everything as it was.
    pub fn apply(&mut self, edit: impl FnOnce(&mut Labels) -> EditResult) -> EditResult {
        let before = self.labels.clone();
        edit(&mut self.labels)?;
        if self.labels != before {
            self.push_undo(before);
        }
        Ok(())
    }

    /// Starts an edit made over several frames (a drag): one undo step for all of it.
    pub fn begin_gesture(&mut self) {
        self.gesture_start = Some(self.labels.clone());
    }

    /// Changes the labelling inside a gesture (no new undo step).
    pub fn gesture(&mut self, edit: impl FnOnce(&mut Labels) -> EditResult) -> EditResult {
        edit(&mut self.labels)
    }

    /// Ends a gesture; one that changed nothing leaves no undo step.
    pub fn end_gesture(&mut self) {
        if let Some(start) = self.gesture_start.take() {
            if start != self.labels {
                self.push_undo(start);
            }
        }
    }

    /// Whether a gesture is in progress.
    pub fn in_gesture(&self) -> bool {
        self.gesture_start.is_some()
    }

    fn push_undo(&mut self, before: Labels) {
        self.undo.push(before);
        if self.undo.len() > UNDO_DEPTH {
            self.undo.remove(0);
        }
        self.redo.clear();
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    pub fn undo(&mut self) -> bool {
        Self::shift(&mut self.labels, &mut self.undo, &mut self.redo)
    }

    pub fn redo(&mut self) -> bool {
        Self::shift(&mut self.labels, &mut self.redo, &mut self.undo)
    }

    /// Takes the labelling from the top of `from`, keeping the current one on `to`.
    fn shift(labels: &mut Labels, from: &mut Vec<Labels>, to: &mut Vec<Labels>) -> bool {
        match from.pop() {
            Some(other) => {
                to.push(std::mem::replace(labels, other));
                true
            }
            None => false,
        }
    }

    /// Whether there are edits that were not saved.
    pub fn is_dirty(&self) -> bool {
        self.saved != self.labels
    }

    /// Records a successful save of `labels` as revision `revision`.
    pub fn mark_saved(&mut self, labels: Labels, revision: String) {
        if canonical(&self.labels).0 == labels {
            self.labels = labels.clone();
        }
        self.saved = labels;
        self.based_on = Some(revision);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use volt_core::labels::normalize::is_cover;
    use wasm_bindgen_test::wasm_bindgen_test;

    const M: SegmentKind = SegmentKind::MaintainSpeed;
    const S: SegmentKind = SegmentKind::SpeedUp;

    fn spans(labels: &Labels) -> Vec<(u64, u64, SegmentKind)> {
        labels.segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect()
    }

    fn hundred() -> Labels {
        blank("e", 20.0, 100, "2026-12-14T00:00:00Z")
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn split_kind_move_merge_delete_keep_a_cover() {
        let mut l = hundred();
        split_at(&mut l, 30).unwrap();
        split_at(&mut l, 60).unwrap();
        set_kind(&mut l, 1, S).unwrap();
        assert_eq!(spans(&l), vec![(0, 29, M), (30, 59, S), (60, 99, M)]);
        move_boundary(&mut l, 0, 20).unwrap();
        assert_eq!(spans(&l), vec![(0, 19, M), (20, 59, S), (60, 99, M)]);
        // Clamped: every segment keeps a frame.
        move_boundary(&mut l, 1, 500).unwrap();
        assert_eq!(spans(&l), vec![(0, 19, M), (20, 98, S), (99, 99, M)]);
        move_boundary(&mut l, 0, 0).unwrap();
        assert_eq!(l.segments[0].end_frame, 0);
        merge_with_next(&mut l, 0).unwrap();
        assert_eq!(spans(&l), vec![(0, 98, M), (99, 99, M)]);
        delete(&mut l, 1).unwrap();
        assert_eq!(spans(&l), vec![(0, 99, M)]);
        assert!(delete(&mut l, 0).is_err());
        assert!(split_at(&mut l, 0).is_err());
        assert!(is_cover(&l.segments, 100));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn accepting_a_segment_overwrites_its_frames() {
        let mut l = hundred();
        split_at(&mut l, 50).unwrap();
        let proposed =
            Segment { start_frame: 40, end_frame: 69, kind: S, subtask: "go".into(), reasoning: "free".into() };
        accept_segment(&mut l, &proposed).unwrap();
        assert_eq!(spans(&l), vec![(0, 39, M), (40, 69, S), (70, 99, M)]);
        assert_eq!(l.segments[1].reasoning, "free");
        let whole = Segment { start_frame: 0, end_frame: 99, ..proposed.clone() };
        accept_segment(&mut l, &whole).unwrap();
        assert_eq!(spans(&l), vec![(0, 99, S)]);
        assert!(accept_segment(&mut l, &Segment { end_frame: 100, ..proposed }).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn canonical_merges_neighbours_of_one_kind() {
        let mut l = hundred();
        split_at(&mut l, 10).unwrap();
        split_at(&mut l, 20).unwrap();
        l.segments[1].subtask = "reach".into();
        set_kind(&mut l, 2, S).unwrap();
        let (c, merged) = canonical(&l);
        assert_eq!(merged, 1);
        assert_eq!(spans(&c), vec![(0, 19, M), (20, 99, S)]);
        assert_eq!(c.segments[0].subtask, "unlabelled; reach");
        let checked = Labels::from_json(&c.to_json()).unwrap();
        assert!(checked.warnings.is_empty(), "{:?}", checked.warnings);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn undo_redo_and_gestures() {
        let mut e = Editor::new(hundred(), None);
        assert!(!e.is_dirty(), "a fresh labelling has nothing to save yet");
        e.apply(|l| split_at(l, 50)).unwrap();
        e.apply(|l| set_kind(l, 1, S)).unwrap();
        // A drag over many frames is one step.
        e.begin_gesture();
        for frame in [45, 40, 35] {
            e.gesture(|l| move_boundary(l, 0, frame)).unwrap();
        }
        e.end_gesture();
        assert_eq!(spans(&e.labels), vec![(0, 34, M), (35, 99, S)]);
        assert!(e.undo());
        assert_eq!(spans(&e.labels), vec![(0, 49, M), (50, 99, S)]);
        assert!(e.undo());
        assert!(e.redo());
        assert_eq!(spans(&e.labels), vec![(0, 49, M), (50, 99, S)]);
        // A refused edit and an empty gesture leave no step; a new edit clears redo.
        assert!(e.apply(|l| delete(l, 7)).is_err());
        e.begin_gesture();
        e.end_gesture();
        assert!(e.can_redo());
        e.apply(|l| merge_with_next(l, 0)).unwrap();
        assert!(!e.can_redo());
        let saved = e.labels.clone();
        e.mark_saved(saved, "abc".into());
        assert!(!e.is_dirty());
        assert_eq!(e.based_on.as_deref(), Some("abc"));
    }
}
