//! Long demonstrations are labelled in overlapping chunks (sent in parallel) and the answers
//! merged into one labelling. The paper subsamples or splits demos over about 3000 frames.
//!
//! **Chunks.** Chunk k starts at `k · (max − overlap)` and is `max` frames long; the last
//! one ends at the episode's end (it is always longer than the overlap).
//!
//! **Merge rule.** Where two chunks overlap, the cut lies at the middle of the overlap: frames
//! before it take the earlier chunk's labels, frames from it on the later chunk's. Each
//! chunk's segments are clipped to its side of the cuts. A segment that meets a segment of
//! the same kind across a cut is joined with it (subtask and reasoning of both, joined with
//! "; " when they differ). The result covers the episode without gaps.

use crate::labels::schema::Segment;

/// One chunk, in episode frames (inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkSpan {
    pub start_frame: u64,
    pub end_frame: u64,
}

impl ChunkSpan {
    pub fn len_frames(&self) -> u64 {
        self.end_frame + 1 - self.start_frame
    }
}

/// The chunks of an episode of `frame_count` frames: one chunk when it fits in `max_frames`.
pub fn chunk_spans(frame_count: u64, max_frames: u64, overlap_frames: u64) -> Result<Vec<ChunkSpan>, String> {
    if frame_count == 0 {
        return Err("the episode has no frames".into());
    }
    if overlap_frames >= max_frames {
        return Err(format!(
            "the overlap ({overlap_frames} frames) must be shorter than a chunk ({max_frames} frames)"
        ));
    }
    if frame_count <= max_frames {
        return Ok(vec![ChunkSpan { start_frame: 0, end_frame: frame_count - 1 }]);
    }
    let step = max_frames - overlap_frames;
    let mut spans = Vec::new();
    let mut start = 0;
    loop {
        let end = (start + max_frames - 1).min(frame_count - 1);
        spans.push(ChunkSpan { start_frame: start, end_frame: end });
        if end == frame_count - 1 {
            break;
        }
        start += step;
    }
    Ok(spans)
}

fn joined(a: &str, b: &str) -> String {
    if a == b || b.is_empty() {
        a.to_string()
    } else if a.is_empty() {
        b.to_string()
    } else {
        format!("{a}; {b}")
    }
}

/// Merges chunk labellings (each a cover of its chunk, in episode frames) by the rule above.
pub fn merge_chunks(chunks: &[(ChunkSpan, Vec<Segment>)]) -> Vec<Segment> {
    let mut merged: Vec<Segment> = Vec::new();
    for (k, (span, segments)) in chunks.iter().enumerate() {
        // This chunk owns [from, to]: from the cut with the previous chunk to the cut with the next.
        let from = match k {
            0 => span.start_frame,
            _ => {
                let previous = chunks[k - 1].0;
                (span.start_frame + previous.end_frame).div_ceil(2)
            }
        };
        let to = match chunks.get(k + 1) {
            Some((next, _)) => (next.start_frame + span.end_frame).div_ceil(2) - 1,
            None => span.end_frame,
        };
        for segment in segments {
            let (start, end) = (segment.start_frame.max(from), segment.end_frame.min(to));
            if start > end {
                continue;
            }
            let clipped = Segment { start_frame: start, end_frame: end, ..segment.clone() };
            match merged.last_mut() {
                Some(last) if last.kind == clipped.kind && last.end_frame + 1 >= clipped.start_frame => {
                    last.end_frame = clipped.end_frame;
                    if k > 0 && start == from {
                        last.subtask = joined(&last.subtask, &clipped.subtask);
                        last.reasoning = joined(&last.reasoning, &clipped.reasoning);
                    }
                }
                Some(last) if last.end_frame + 1 < clipped.start_frame => {
                    // A chunk that left a gap at the cut: the earlier segment runs up to it.
                    last.end_frame = clipped.start_frame - 1;
                    merged.push(clipped);
                }
                _ => merged.push(clipped),
            }
        }
    }
    merged
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::schema::SegmentKind::{MaintainSpeed as M, SpeedUp as S};
    use wasm_bindgen_test::wasm_bindgen_test;

    fn seg(start: u64, end: u64, kind: crate::labels::schema::SegmentKind, text: &str) -> Segment {
        Segment { start_frame: start, end_frame: end, kind, subtask: text.into(), reasoning: text.into() }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn chunks_overlap_and_end_at_the_end() {
        assert_eq!(chunk_spans(100, 3000, 200).unwrap(), vec![ChunkSpan { start_frame: 0, end_frame: 99 }]);
        let spans = chunk_spans(7000, 3000, 200).unwrap();
        let bounds: Vec<(u64, u64)> = spans.iter().map(|s| (s.start_frame, s.end_frame)).collect();
        assert_eq!(bounds, vec![(0, 2999), (2800, 5799), (5600, 6999)]);
        let spans = chunk_spans(6000, 3000, 200).unwrap();
        assert_eq!(spans.last().unwrap(), &ChunkSpan { start_frame: 5600, end_frame: 5999 });
        assert_eq!(spans.len(), 3);
        assert!(chunk_spans(10, 5, 5).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn merging_cuts_in_the_middle_of_overlaps_and_joins_kinds() {
        let a = ChunkSpan { start_frame: 0, end_frame: 99 };
        let b = ChunkSpan { start_frame: 80, end_frame: 179 };
        // The cut is at frame 90.
        let merged = merge_chunks(&[
            (a, vec![seg(0, 49, S, "reach"), seg(50, 99, M, "grasp")]),
            (b, vec![seg(80, 119, M, "lift"), seg(120, 179, S, "carry")]),
        ]);
        let spans: Vec<(u64, u64, _)> = merged.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect();
        assert_eq!(spans, vec![(0, 49, S), (50, 119, M), (120, 179, S)]);
        assert_eq!(merged[1].subtask, "grasp; lift");
        // Different kinds at the cut stay apart, and the cover has no gap.
        let merged = merge_chunks(&[(a, vec![seg(0, 99, S, "x")]), (b, vec![seg(80, 179, M, "y")])]);
        let spans: Vec<(u64, u64, _)> = merged.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect();
        assert_eq!(spans, vec![(0, 89, S), (90, 179, M)]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn merged_chunk_labels_always_cover_the_episode() {
        let mut state = 12345u64;
        let mut next = |n: u64| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) % n
        };
        for case in 0..200 {
            let frames = 50 + next(5000);
            let (max, overlap) = (20 + next(800), next(15));
            let spans = chunk_spans(frames, max, overlap).unwrap();
            let chunks: Vec<(ChunkSpan, Vec<Segment>)> = spans
                .iter()
                .map(|span| {
                    let mut segments = Vec::new();
                    let mut start = span.start_frame;
                    while start <= span.end_frame {
                        let end = (start + next(40)).min(span.end_frame);
                        segments.push(seg(start, end, if next(2) == 0 { S } else { M }, "t"));
                        start = end + 1;
                    }
                    (*span, segments)
                })
                .collect();
            let merged = merge_chunks(&chunks);
            assert_eq!(merged.first().unwrap().start_frame, 0, "case {case}");
            assert_eq!(merged.last().unwrap().end_frame, frames - 1, "case {case}");
            for pair in merged.windows(2) {
                assert_eq!(pair[0].end_frame + 1, pair[1].start_frame, "case {case}: gap or overlap");
                assert_ne!(pair[0].kind, pair[1].kind, "case {case}: neighbours of one kind are joined");
            }
        }
    }
}
