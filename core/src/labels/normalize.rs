//! Validation and normalisation: any list of proposed segments becomes an ordered,
//! non-overlapping cover of every frame, and every change made on the way is reported.
//!
//! The rules, in the order they apply:
//! 1. A segment that ends before it starts, or starts after the last frame, is dropped;
//!    times before the start or past the end are clamped (silently within the gap tolerance).
//! 2. Segments are sorted by start.
//! 3. Overlaps: maintain-speed wins over speed-up (being slow where precision was needed is
//!    the safe mistake); between two segments of one kind the earlier keeps its frames.
//! 4. Gaps: a gap no longer than the tolerance (default 0.5 s, one frame of a 2 fps video, the
//!    "one-frame gap" the prompt asks for) goes silently to the neighbouring maintain-speed
//!    segment, or to the previous one when both neighbours are speed-up. A longer gap becomes
//!    a maintain-speed segment of its own, with a warning: unlabelled time is not accelerated.
//! 5. Optional slow-down margin: each maintain-speed segment starts k frames earlier, taken
//!    from the speed-up segment before it, so the robot decelerates before precision starts.
//! 6. Optional minimum maintain-speed length: shorter ones grow backwards (then forwards at
//!    the very start) to the minimum.
//! 7. Touching segments of the same kind are merged (subtasks joined with "; ").

use serde::Serialize;

use crate::labels::schema::{check_timebase, LabelError, Segment, SegmentKind};
use crate::labels::timecode::format_frame;

/// What kind of change a warning reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WarningCode {
    Dropped,
    Clamped,
    Reordered,
    Overlap,
    GapFilled,
    SlowdownMargin,
    MinLength,
    Merged,
    /// The reply was cut off (e.g. `finish_reason: length`) and was read up to the cut.
    Truncated,
    /// The JSON needed syntax repair (trailing commas, smart quotes, single quotes, …).
    JsonRepaired,
    /// The segments were not a plain list (a wrapper object or a single object).
    Unwrapped,
    /// A time or kind was written in a form other than the one asked for.
    Spelling,
    /// A segment had no subtask or no reasoning.
    MissingText,
    /// A label file's name is not `<episode_id>.labels.json`.
    FileName,
}

/// One change made to the input, with its reason.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Warning {
    pub code: WarningCode,
    pub message: String,
}

impl Warning {
    pub fn new(code: WarningCode, message: impl Into<String>) -> Self {
        Warning { code, message: message.into() }
    }
}

/// A value together with the changes that were made to produce it.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalized<T> {
    pub labels: T,
    pub warnings: Vec<Warning>,
}

/// A segment as proposed, before validation: frames may be out of range or overlap.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// 1-based position in the input, used in messages ("segment 3").
    pub index: usize,
    pub start_frame: i64,
    /// Inclusive.
    pub end_frame: i64,
    pub kind: SegmentKind,
    pub subtask: String,
    pub reasoning: String,
}

/// Knobs of the normaliser.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalizeOptions {
    /// Gaps (and overshoots past the end) up to this long are closed silently.
    pub gap_tolerance_s: f64,
    /// Maintain-speed segments shorter than this grow to it (0: off).
    pub min_maintain_frames: u64,
    /// Maintain-speed segments start this many frames earlier (0: off).
    pub slowdown_margin_frames: u64,
}

impl Default for NormalizeOptions {
    fn default() -> Self {
        NormalizeOptions { gap_tolerance_s: 0.5, min_maintain_frames: 0, slowdown_margin_frames: 0 }
    }
}

impl NormalizeOptions {
    /// For canonical files: nothing is closed silently, so any repair shows as a warning.
    pub fn strict() -> Self {
        NormalizeOptions { gap_tolerance_s: 0.0, ..Self::default() }
    }
}

/// The text and kind a run of frames belongs to. Fillers are the segments made for gaps.
#[derive(Clone, Debug)]
struct Body {
    kind: SegmentKind,
    subtask: String,
    reasoning: String,
    /// The proposal it came from; `None` for a gap filler.
    index: Option<usize>,
}

struct Run {
    start: usize,
    end: usize,
    body: Option<usize>,
}

/// Turns proposals into a gap-free, ordered cover of `0..frame_count`.
/// Errors only when nothing usable is left.
pub fn normalize(
    proposals: Vec<Proposal>,
    fps: f64,
    frame_count: u64,
    options: &NormalizeOptions,
) -> Result<Normalized<Vec<Segment>>, LabelError> {
    check_timebase(fps, frame_count)?;
    if proposals.is_empty() {
        return Err(LabelError::Empty {
            reason: "the list holds no segments; at least one must cover the video".into(),
        });
    }
    let last = frame_count as i64 - 1;
    let tolerance = (options.gap_tolerance_s.max(0.0) * fps + 1e-6).floor() as i64;
    let stamp = |frame: i64| format_frame(frame.max(0) as u64, fps);
    let describe = |p: &Proposal| {
        format!("segment {} ({}, \"{}\", {}–{})", p.index, p.kind, p.subtask, stamp(p.start_frame), stamp(p.end_frame))
    };
    let mut warnings = Vec::new();

    // 1. Range.
    let mut kept: Vec<Proposal> = Vec::with_capacity(proposals.len());
    for mut p in proposals {
        if p.end_frame < p.start_frame {
            warnings
                .push(Warning::new(WarningCode::Dropped, format!("{} ends before it starts; dropped", describe(&p))));
            continue;
        }
        if p.end_frame < 0 {
            warnings.push(Warning::new(
                WarningCode::Dropped,
                format!("{} ends before the video starts; dropped", describe(&p)),
            ));
            continue;
        }
        if p.start_frame > last {
            warnings.push(Warning::new(
                WarningCode::Dropped,
                format!("{} starts after the video ends (last frame at {}); dropped", describe(&p), stamp(last)),
            ));
            continue;
        }
        if p.start_frame < 0 {
            warnings.push(Warning::new(
                WarningCode::Clamped,
                format!("{} starts before the video; clamped to 00:00.00", describe(&p)),
            ));
            p.start_frame = 0;
        }
        if p.end_frame > last {
            if p.end_frame - last > tolerance {
                warnings.push(Warning::new(
                    WarningCode::Clamped,
                    format!("{} ends after the video; clamped to the last frame at {}", describe(&p), stamp(last)),
                ));
            }
            p.end_frame = last;
        }
        kept.push(p);
    }
    if kept.is_empty() {
        return Err(LabelError::Empty {
            reason: "every segment lies outside the video or ends before it starts".into(),
        });
    }

    // 2. Order.
    if kept.windows(2).any(|w| (w[1].start_frame, w[1].end_frame) < (w[0].start_frame, w[0].end_frame)) {
        warnings.push(Warning::new(WarningCode::Reordered, "segments were not in time order; sorted by start"));
        kept.sort_by_key(|p| (p.start_frame, p.end_frame));
    }

    // 3. Overlaps, by painting: speed-up first, then maintain-speed over it; within a kind the
    // earlier segment is painted last so that it keeps the shared frames.
    let mut owner: Vec<Option<usize>> = vec![None; frame_count as usize];
    for pass in SegmentKind::ALL {
        for (i, p) in kept.iter().enumerate().rev().filter(|(_, p)| p.kind == pass) {
            owner[p.start_frame as usize..=p.end_frame as usize].fill(Some(i));
        }
    }
    let mut furthest: Option<usize> = None;
    for j in 0..kept.len() {
        if let Some(i) = furthest {
            let (a, b) = (&kept[i], &kept[j]);
            if b.start_frame <= a.end_frame {
                let winner = if a.kind == b.kind || a.kind == SegmentKind::MaintainSpeed { a } else { b };
                warnings.push(Warning::new(
                    WarningCode::Overlap,
                    format!(
                        "{} and {} overlap on {}–{}; the overlap goes to segment {}{}",
                        describe(a),
                        describe(b),
                        stamp(b.start_frame),
                        stamp(a.end_frame.min(b.end_frame)),
                        winner.index,
                        if a.kind == b.kind { "" } else { " (maintain-speed wins)" }
                    ),
                ));
            }
        }
        if furthest.is_none_or(|i| kept[j].end_frame > kept[i].end_frame) {
            furthest = Some(j);
        }
    }
    let mut bodies: Vec<Body> = kept
        .iter()
        .map(|p| Body {
            kind: p.kind,
            subtask: p.subtask.clone(),
            reasoning: p.reasoning.clone(),
            index: Some(p.index),
        })
        .collect();
    for (i, p) in kept.iter().enumerate() {
        if !owner.contains(&Some(i)) {
            warnings.push(Warning::new(
                WarningCode::Dropped,
                format!("{} lies inside other segments; dropped", describe(p)),
            ));
        }
    }

    // 4. Gaps.
    let runs = runs_of(&owner);
    for (r, run) in runs.iter().enumerate() {
        if run.body.is_some() {
            continue;
        }
        let before = r.checked_sub(1).and_then(|k| runs[k].body);
        let after = runs.get(r + 1).and_then(|run| run.body);
        let length = (run.end - run.start + 1) as i64;
        let target = if length <= tolerance {
            let maintain =
                [before, after].into_iter().flatten().find(|&b| bodies[b].kind == SegmentKind::MaintainSpeed);
            maintain.or(before).or(after).expect("a gap always has a segment beside it")
        } else {
            warnings.push(Warning::new(
                WarningCode::GapFilled,
                format!(
                    "{}–{} ({} frames) was not covered by any segment; labelled maintain-speed (unlabelled time is not accelerated)",
                    stamp(run.start as i64),
                    stamp(run.end as i64),
                    length
                ),
            ));
            bodies.push(Body {
                kind: SegmentKind::MaintainSpeed,
                subtask: String::new(),
                reasoning: String::new(),
                index: None,
            });
            bodies.len() - 1
        };
        owner[run.start..=run.end].fill(Some(target));
    }
    let mut owner: Vec<usize> = owner.into_iter().map(|o| o.expect("every gap was filled")).collect();

    // 5. Slow-down margin.
    let margin = options.slowdown_margin_frames as usize;
    if margin > 0 {
        let segments = merged_runs(&owner, &bodies);
        for pair in segments.windows(2) {
            let (previous, maintain) = (&pair[0], &pair[1]);
            if maintain.kind != SegmentKind::MaintainSpeed || previous.kind != SegmentKind::SpeedUp {
                continue;
            }
            let new_start = maintain.start.saturating_sub(margin).max(previous.start);
            let body = owner[maintain.start];
            owner[new_start..maintain.start].fill(body);
            warnings.push(Warning::new(
                WarningCode::SlowdownMargin,
                format!(
                    "maintain-speed \"{}\" now starts {} frames earlier, at {} (slow-down margin){}",
                    bodies[body].subtask,
                    maintain.start - new_start,
                    stamp(new_start as i64),
                    if new_start == previous.start { "; the speed-up segment before it is gone" } else { "" }
                ),
            ));
        }
    }

    // 6. Minimum maintain-speed length.
    let minimum = options.min_maintain_frames as usize;
    if minimum > 0 {
        for segment in merged_runs(&owner, &bodies) {
            let length = segment.end - segment.start + 1;
            if segment.kind != SegmentKind::MaintainSpeed || length >= minimum || length == owner.len() {
                continue;
            }
            let need = minimum - length;
            let start = segment.start.saturating_sub(need);
            let end = (segment.end + (need - (segment.start - start))).min(owner.len() - 1);
            let body = owner[segment.start];
            owner[start..=end].fill(body);
            warnings.push(Warning::new(
                WarningCode::MinLength,
                format!(
                    "maintain-speed \"{}\" was {} frames, shorter than the minimum {}; now {}–{}",
                    bodies[body].subtask,
                    length,
                    minimum,
                    stamp(start as i64),
                    stamp(end as i64)
                ),
            ));
        }
    }

    // 7. Merge touching segments of one kind.
    let mut segments: Vec<Segment> = Vec::new();
    let mut last_body: Option<usize> = None;
    for run in runs_of(&owner.iter().copied().map(Some).collect::<Vec<_>>()) {
        let b = run.body.expect("owner is complete");
        let body = &bodies[b];
        match segments.last_mut() {
            Some(previous) if previous.kind == body.kind => {
                let previous_body = &bodies[last_body.expect("set with the previous segment")];
                if let (Some(i), Some(j)) = (previous_body.index, body.index) {
                    if i != j {
                        warnings.push(Warning::new(
                            WarningCode::Merged,
                            format!("segments {i} and {j} are both {} and touch; merged", body.kind),
                        ));
                    }
                }
                previous.end_frame = run.end as u64;
                join_text(&mut previous.subtask, &body.subtask, "; ");
                join_text(&mut previous.reasoning, &body.reasoning, " ");
            }
            _ => segments.push(Segment {
                start_frame: run.start as u64,
                end_frame: run.end as u64,
                kind: body.kind,
                subtask: body.subtask.clone(),
                reasoning: body.reasoning.clone(),
            }),
        }
        last_body = Some(b);
    }
    debug_assert!(is_cover(&segments, frame_count));
    Ok(Normalized { labels: segments, warnings })
}

/// Whether `segments` are ordered, non-overlapping, gap-free and cover `0..frame_count`.
pub fn is_cover(segments: &[Segment], frame_count: u64) -> bool {
    let mut next = 0;
    for segment in segments {
        if segment.start_frame != next || segment.end_frame < segment.start_frame {
            return false;
        }
        next = segment.end_frame + 1;
    }
    next == frame_count
}

fn join_text(into: &mut String, addition: &str, separator: &str) {
    if addition.is_empty() || into == addition {
        return;
    }
    if !into.is_empty() {
        into.push_str(separator);
    }
    into.push_str(addition);
}

fn runs_of(owner: &[Option<usize>]) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    for (frame, &body) in owner.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if run.body == body => run.end = frame,
            _ => runs.push(Run { start: frame, end: frame, body }),
        }
    }
    runs
}

struct KindRun {
    start: usize,
    end: usize,
    kind: SegmentKind,
}

fn merged_runs(owner: &[usize], bodies: &[Body]) -> Vec<KindRun> {
    let mut runs: Vec<KindRun> = Vec::new();
    for (frame, &b) in owner.iter().enumerate() {
        let kind = bodies[b].kind;
        match runs.last_mut() {
            Some(run) if run.kind == kind => run.end = frame,
            _ => runs.push(KindRun { start: frame, end: frame, kind }),
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;
    use SegmentKind::{MaintainSpeed as M, SpeedUp as S};

    fn p(index: usize, start: i64, end: i64, kind: SegmentKind) -> Proposal {
        Proposal {
            index,
            start_frame: start,
            end_frame: end,
            kind,
            subtask: format!("t{index}"),
            reasoning: String::new(),
        }
    }

    fn spans(segments: &[Segment]) -> Vec<(u64, u64, SegmentKind)> {
        segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect()
    }

    fn run(proposals: Vec<Proposal>, options: &NormalizeOptions) -> Normalized<Vec<Segment>> {
        normalize(proposals, 20.0, 100, options).unwrap()
    }

    fn codes(n: &Normalized<Vec<Segment>>) -> Vec<WarningCode> {
        n.warnings.iter().map(|w| w.code).collect()
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_clean_cover_passes_unchanged() {
        let n = run(vec![p(1, 0, 49, S), p(2, 50, 99, M)], &NormalizeOptions::strict());
        assert_eq!(spans(&n.labels), vec![(0, 49, S), (50, 99, M)]);
        assert!(n.warnings.is_empty());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn one_frame_gaps_close_silently_towards_maintain() {
        let n = run(vec![p(1, 0, 48, S), p(2, 50, 70, M), p(3, 72, 99, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 48, S), (49, 71, M), (72, 99, S)]);
        assert!(n.warnings.is_empty(), "{:?}", n.warnings);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn small_gap_between_same_kinds_goes_to_the_previous() {
        let n = run(vec![p(1, 0, 40, M), p(2, 45, 60, S), p(3, 63, 99, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 44, M), (45, 99, S)]);
        assert_eq!(codes(&n), vec![WarningCode::Merged]);
        assert_eq!(n.labels[1].subtask, "t2; t3");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn large_gaps_become_maintain_with_a_warning() {
        let n = run(vec![p(1, 20, 40, S), p(2, 60, 80, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 19, M), (20, 40, S), (41, 59, M), (60, 80, S), (81, 99, M)]);
        assert_eq!(codes(&n), vec![WarningCode::GapFilled; 3]);
        assert!(n.warnings[0].message.contains("00:00.00–00:00.95 (20 frames)"), "{}", n.warnings[0].message);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn overlaps_go_to_maintain_speed() {
        let n = run(vec![p(1, 0, 60, S), p(2, 50, 99, M)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 49, S), (50, 99, M)]);
        assert_eq!(codes(&n), vec![WarningCode::Overlap]);
        let n = run(vec![p(1, 0, 60, M), p(2, 50, 99, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 60, M), (61, 99, S)]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn maintain_inside_speed_up_splits_it() {
        let n = run(vec![p(1, 0, 99, S), p(2, 40, 59, M)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 39, S), (40, 59, M), (60, 99, S)]);
        assert_eq!(n.labels[2].subtask, "t1");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn swallowed_reversed_and_outside_segments_are_dropped() {
        let n = run(
            vec![p(1, 0, 99, M), p(2, 10, 20, S), p(3, 30, 25, S), p(4, 150, 160, S)],
            &NormalizeOptions::default(),
        );
        assert_eq!(spans(&n.labels), vec![(0, 99, M)]);
        let mut found = codes(&n);
        found.sort_by_key(|c| format!("{c:?}"));
        assert_eq!(found, vec![WarningCode::Dropped, WarningCode::Dropped, WarningCode::Dropped, WarningCode::Overlap]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn clamping_past_the_end_is_silent_within_tolerance() {
        let n = run(vec![p(1, 0, 100, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 99, S)]);
        assert!(n.warnings.is_empty());
        let n = run(vec![p(1, -5, 140, S)], &NormalizeOptions::default());
        assert_eq!(codes(&n), vec![WarningCode::Clamped, WarningCode::Clamped]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn unordered_input_is_sorted() {
        let n = run(vec![p(1, 50, 99, M), p(2, 0, 49, S)], &NormalizeOptions::default());
        assert_eq!(spans(&n.labels), vec![(0, 49, S), (50, 99, M)]);
        assert_eq!(codes(&n), vec![WarningCode::Reordered]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn slowdown_margin_moves_maintain_starts_back() {
        let options = NormalizeOptions { slowdown_margin_frames: 5, ..Default::default() };
        let n = run(vec![p(1, 0, 49, S), p(2, 50, 59, M), p(3, 60, 62, S), p(4, 63, 99, M)], &options);
        assert_eq!(spans(&n.labels), vec![(0, 44, S), (45, 99, M)]);
        assert!(n.warnings.iter().any(|w| w.message.contains("is gone")), "{:?}", n.warnings);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn short_maintain_segments_grow_to_the_minimum() {
        let options = NormalizeOptions { min_maintain_frames: 10, ..Default::default() };
        let n = run(vec![p(1, 0, 2, M), p(2, 3, 49, S), p(3, 50, 53, M), p(4, 54, 99, S)], &options);
        assert_eq!(spans(&n.labels), vec![(0, 9, M), (10, 43, S), (44, 53, M), (54, 99, S)]);
        assert_eq!(codes(&n), vec![WarningCode::MinLength, WarningCode::MinLength]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn nothing_usable_is_an_error() {
        assert!(matches!(normalize(vec![], 20.0, 10, &NormalizeOptions::default()), Err(LabelError::Empty { .. })));
        let err = normalize(vec![p(1, 50, 60, S)], 20.0, 10, &NormalizeOptions::default()).unwrap_err();
        assert!(err.to_string().contains("outside the video"), "{err}");
        let err = normalize(vec![p(1, 0, 5, S)], 0.0, 10, &NormalizeOptions::default()).unwrap_err();
        assert!(err.to_string().contains("`fps`"), "{err}");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn every_random_input_becomes_a_cover() {
        // A small deterministic generator: the property holds for arbitrary proposals.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = |bound: i64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % bound as u64) as i64
        };
        let mut covers = 0;
        for _ in 0..500 {
            let count = 1 + next(6) as usize;
            let proposals: Vec<Proposal> = (0..count)
                .map(|i| {
                    let start = next(130) - 15;
                    p(i + 1, start, start + next(60) - 5, if next(2) == 0 { S } else { M })
                })
                .collect();
            let options = NormalizeOptions {
                gap_tolerance_s: next(3) as f64 * 0.25,
                min_maintain_frames: next(3) as u64 * 4,
                slowdown_margin_frames: next(3) as u64 * 3,
            };
            match normalize(proposals.clone(), 20.0, 100, &options) {
                Ok(n) => {
                    covers += 1;
                    assert!(is_cover(&n.labels, 100), "{proposals:?} -> {:?}", n.labels);
                    assert!(n.labels.windows(2).all(|w| w[0].kind != w[1].kind), "{:?}", n.labels);
                }
                // Only input with nothing inside the video may fail.
                Err(e) => assert!(
                    proposals.iter().all(|p| p.end_frame < p.start_frame || p.end_frame < 0 || p.start_frame > 99),
                    "{proposals:?}: {e}"
                ),
            }
        }
        assert!(covers > 400, "only {covers} of 500 random inputs were usable");
    }
}
