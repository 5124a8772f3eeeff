//! Resampling: the paper's three acceleration paradigms, as index maps.
//!
//! - **Demo-D** ([`demo_d`]): a demo of N steps becomes n versions; version k keeps steps
//!   k, k+n, k+2n, …
//! - **VOLT** ([`plan`]): Demo-D with the rate chosen per frame by its segment's kind, e.g.
//!   speed-up ×4, maintain-speed ×2 (×1 keeps every frame).
//! - **Action-D** ([`action_d`]): keep every n-th action of a predicted chunk.
//!
//! An [`IndexMap`] lists, for every version, the source position of each output step and the
//! source position of its action. **The action of a step is the state at the next kept
//! position** (the reached pose, as the paper trains on); the last step's action is the last
//! frame (hold still at the end).
//!
//! **How a version walks.** Version k starts at frame k and each step advances by the rate at
//! the frame it stands on. So the phase carries across segment boundaries: nothing re-anchors
//! at a segment start, and a step that starts in a speed-up segment may land a few frames into
//! the next one. With mixed rates the number of versions is the largest rate, rounded up;
//! where a slower segment has fewer distinct phases, some versions coincide there.
//!
//! **Fractional rates** (×2.5) advance by a fractional amount; a step standing between frames
//! f and f+1 interpolates the two linearly (see [`crate::episode`]); images take the nearer.
//!
//! **Ramps** (`ramp_steps` K): at a boundary between rates a > b, the K steps nearest the
//! boundary on the faster side take rates that go linearly from a to b
//! (`b + (a − b)·j/(K+1)`, j = K … 1), so 4 → 2 with K = 1 runs 4, 4, 3, 2, 2. Each ramp
//! rate covers a stretch of frames as wide as the step that enters it, so every version takes
//! each ramp rate at least once (sometimes twice). Ramps lie in the faster segment only: a
//! precise segment never runs faster than its own rate.

pub mod speedup;
pub mod step_actions;

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use crate::labels::schema::{Labels, Segment, SegmentKind};
use crate::labels::timecode::nearest_frame;

/// Downsampling rate per segment kind.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Rates {
    #[serde(rename = "speed-up")]
    pub speed_up: f64,
    #[serde(rename = "maintain-speed")]
    pub maintain_speed: f64,
}

impl Rates {
    /// The paper's rates for Pick & Place, Push Cup and Tower Transfer.
    pub const PAPER: Rates = Rates { speed_up: 4.0, maintain_speed: 2.0 };

    pub fn of(&self, kind: SegmentKind) -> f64 {
        match kind {
            SegmentKind::SpeedUp => self.speed_up,
            SegmentKind::MaintainSpeed => self.maintain_speed,
        }
    }

    fn check(&self) -> Result<(), ResampleError> {
        for kind in SegmentKind::ALL {
            let rate = self.of(kind);
            if !(rate.is_finite() && rate >= 1.0) {
                return Err(ResampleError::BadRate(format!(
                    "{kind}={rate}: a rate must be a number ≥ 1 (1 keeps every frame)"
                )));
            }
        }
        Ok(())
    }
}

impl FromStr for Rates {
    type Err = ResampleError;

    /// Reads `speed-up=4,maintain-speed=2`; a kind left out gets rate 1.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let mut rates = Rates { speed_up: 1.0, maintain_speed: 1.0 };
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, value) = part.split_once('=').ok_or_else(|| {
                ResampleError::BadRate(format!("\"{part}\": write kind=rate, e.g. speed-up=4,maintain-speed=2"))
            })?;
            let kind = SegmentKind::parse_lenient(name).map(|(k, _)| k).ok_or_else(|| {
                ResampleError::BadRate(format!("\"{name}\" is not a kind; use speed-up or maintain-speed"))
            })?;
            let rate: f64 =
                value.trim().parse().map_err(|_| ResampleError::BadRate(format!("\"{value}\" is not a number")))?;
            match kind {
                SegmentKind::SpeedUp => rates.speed_up = rate,
                SegmentKind::MaintainSpeed => rates.maintain_speed = rate,
            }
        }
        rates.check()?;
        Ok(rates)
    }
}

impl fmt::Display for Rates {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "speed-up={},maintain-speed={}", self.speed_up, self.maintain_speed)
    }
}

/// Why a plan cannot be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ResampleError {
    #[error("rates: {0}")]
    BadRate(String),
    #[error("Action-D: keeping every {every}-th action of a {chunk}-action chunk needs 1 ≤ n ≤ {max} (H − 1)")]
    BadActionStride { every: usize, chunk: usize, max: usize },
    #[error("the episode has no frames")]
    Empty,
    #[error("labels for {episode_id} cover {labelled_frames} frames but the episode has {frames}")]
    LabelsMismatch { episode_id: String, labelled_frames: u64, frames: u64 },
}

/// One output step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Step {
    /// Source frame of the observation (fractional with fractional rates).
    pub position: f64,
    /// Source frame whose state is this step's action (the next kept position).
    pub action_position: f64,
    /// The rate this step advanced by.
    pub rate: f64,
}

/// One offset version of a resampled demo.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Version {
    pub offset: usize,
    pub steps: Vec<Step>,
}

/// Where every output step of every version comes from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IndexMap {
    pub source_frames: u64,
    pub fps: f64,
    pub versions: Vec<Version>,
}

/// Demo-D: `n` versions, each keeping every `n`-th step from its offset.
///
/// ```
/// let map = volt_core::resample::demo_d(10, 3, 20.0).unwrap();
/// let kept: Vec<f64> = map.versions[1].steps.iter().map(|s| s.position).collect();
/// assert_eq!(kept, vec![1.0, 4.0, 7.0]);
/// ```
pub fn demo_d(frame_count: u64, n: usize, fps: f64) -> Result<IndexMap, ResampleError> {
    let rate = n as f64;
    Rates { speed_up: rate, maintain_speed: rate }.check()?;
    walk_all(&vec![rate; frame_count as usize], fps)
}

/// VOLT: per-segment rates, with optional ramps at rate changes.
pub fn plan(labels: &Labels, rates: Rates, ramp_steps: usize) -> Result<IndexMap, ResampleError> {
    rates.check()?;
    walk_all(&rate_profile(labels, rates, ramp_steps), labels.fps)
}

/// Per-segment rates (one per segment of `labels`, e.g. tuned in simulation) instead of one
/// per kind.
pub fn plan_segment_rates(labels: &Labels, segment_rates: &[f64]) -> Result<IndexMap, ResampleError> {
    if segment_rates.len() != labels.segments.len() {
        return Err(ResampleError::BadRate(format!(
            "{} rates for {} segments: give one rate per segment",
            segment_rates.len(),
            labels.segments.len()
        )));
    }
    if let Some((i, rate)) = segment_rates.iter().enumerate().find(|(_, r)| !(r.is_finite() && **r >= 1.0)) {
        return Err(ResampleError::BadRate(format!(
            "segment {i}: {rate}: a rate must be a number ≥ 1 (1 keeps every frame)"
        )));
    }
    let mut profile = vec![1.0; labels.frame_count as usize];
    for (segment, &rate) in labels.segments.iter().zip(segment_rates) {
        let end = (segment.end_frame as usize + 1).min(profile.len());
        profile[(segment.start_frame as usize).min(end)..end].iter_mut().for_each(|r| *r = rate);
    }
    walk_all(&profile, labels.fps)
}

/// Action-D: the indices `0, n, 2n, …` of a chunk of `chunk_len` actions (`a_1, a_{1+n}, …`).
pub fn action_d_indices(chunk_len: usize, n: usize) -> Result<Vec<usize>, ResampleError> {
    if n == 0 || n + 1 > chunk_len {
        return Err(ResampleError::BadActionStride { every: n, chunk: chunk_len, max: chunk_len.saturating_sub(1) });
    }
    Ok((0..chunk_len).step_by(n).collect())
}

/// Action-D applied to a chunk.
pub fn action_d<T: Clone>(chunk: &[T], n: usize) -> Result<Vec<T>, ResampleError> {
    Ok(action_d_indices(chunk.len(), n)?.into_iter().map(|i| chunk[i].clone()).collect())
}

/// The rate of every source frame: its segment's rate, lowered near rate changes.
pub fn rate_profile(labels: &Labels, rates: Rates, ramp_steps: usize) -> Vec<f64> {
    let base: Vec<f64> = labels.kind_per_frame().into_iter().map(|k| rates.of(k)).collect();
    let mut profile = base.clone();
    if ramp_steps == 0 {
        return profile;
    }
    for boundary in 1..base.len() {
        let (before, after) = (base[boundary - 1], base[boundary]);
        if before == after {
            continue;
        }
        let decelerating = before > after;
        let (slow, fast) = (before.min(after), before.max(after));
        // ramp[j] is the rate j + 1 steps from the boundary.
        let ramp: Vec<f64> =
            (1..=ramp_steps).map(|j| slow + (fast - slow) * j as f64 / (ramp_steps + 1) as f64).collect();
        // Each ramp rate covers as many frames as the step entering its stretch, so no walk
        // can jump over it: from the fast side when decelerating, from the slow side after.
        let entering = |j: usize| match (decelerating, j) {
            (true, j) => ramp.get(j + 1).copied().unwrap_or(fast),
            (false, 0) => slow,
            (false, j) => ramp[j - 1],
        };
        let mut reach = 0.0;
        let mut distance = 1usize; // frames from the boundary on the fast side, 1, 2, …
        for (j, &rate) in ramp.iter().enumerate() {
            reach += entering(j);
            while distance as f64 <= reach.ceil() {
                let frame = if decelerating { boundary.checked_sub(distance) } else { Some(boundary + distance - 1) };
                distance += 1;
                match frame {
                    Some(f) if f < base.len() && base[f] == fast => profile[f] = profile[f].min(rate),
                    _ => {}
                }
            }
        }
    }
    profile
}

fn walk_all(profile: &[f64], fps: f64) -> Result<IndexMap, ResampleError> {
    if profile.is_empty() {
        return Err(ResampleError::Empty);
    }
    let largest = profile.iter().copied().fold(1.0, f64::max);
    let count = ((largest - 1e-9).ceil() as usize).clamp(1, profile.len());
    let versions = (0..count).map(|offset| Version { offset, steps: walk(profile, offset) }).collect();
    Ok(IndexMap { source_frames: profile.len() as u64, fps, versions })
}

fn walk(profile: &[f64], offset: usize) -> Vec<Step> {
    let last = (profile.len() - 1) as f64;
    let mut steps = Vec::new();
    let mut position = offset as f64;
    while position <= last + 1e-9 {
        let frame = ((position + 1e-9).floor() as usize).min(profile.len() - 1);
        let rate = profile[frame];
        let next = position + rate;
        steps.push(Step { position, action_position: next.min(last), rate });
        position = next;
    }
    steps
}

/// The labels of one version in its own timeline: output step i belongs to the segment of
/// the source frame nearest its position, and runs of steps from one segment become one
/// segment. Provenance is kept; `fps` is the output rate.
pub fn version_labels(labels: &Labels, version: &Version) -> Labels {
    let mut segments: Vec<Segment> = Vec::new();
    let mut current: Option<usize> = None;
    for (i, step) in version.steps.iter().enumerate() {
        let frame = nearest_frame(step.position).min(labels.frame_count.saturating_sub(1));
        let index = labels.segments.iter().position(|s| s.contains(frame));
        match (index, current) {
            (Some(k), Some(c)) if k == c => segments.last_mut().unwrap().end_frame = i as u64,
            (Some(k), _) => {
                let source = &labels.segments[k];
                segments.push(Segment { start_frame: i as u64, end_frame: i as u64, ..source.clone() });
                current = Some(k);
            }
            (None, _) => {}
        }
    }
    Labels {
        episode_id: labels.episode_id.clone(),
        fps: labels.fps,
        frame_count: version.steps.len() as u64,
        segments,
        provenance: labels.provenance.clone(),
    }
}

/// The numbers a user decides on: durations, speed-ups and the paper's lower bound.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanSummary {
    pub episode_id: String,
    pub fps: f64,
    pub rates: Rates,
    pub ramp_steps: usize,
    pub source_frames: u64,
    pub source_duration_s: f64,
    /// Number of offset versions (the largest rate, rounded up).
    pub versions: usize,
    /// Steps in each version, in offset order.
    pub steps_per_version: Vec<usize>,
    /// Duration of version 0 played at `fps`.
    pub duration_s: f64,
    /// `source_duration_s / duration_s`.
    pub speedup: f64,
    /// Mean over versions of their speed-ups.
    pub mean_speedup: f64,
    /// The paper's lower bound: the duration if accelerated (speed-up) segments took no time,
    /// i.e. only the maintain-speed frames, at their rate.
    pub lower_bound_duration_s: f64,
    /// `source_duration_s / lower_bound_duration_s` (infinite when nothing is maintain-speed).
    pub max_speedup: Option<f64>,
    /// Frames, segments and time per kind.
    pub per_kind: BTreeMap<SegmentKind, KindSummary>,
}

/// Per-kind share of an episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KindSummary {
    pub segments: usize,
    pub frames: u64,
    pub rate: f64,
    pub source_duration_s: f64,
    /// Duration after resampling (frames / rate / fps).
    pub duration_s: f64,
}

/// Summarises the plan of an episode.
pub fn summarize(labels: &Labels, rates: Rates, ramp_steps: usize, map: &IndexMap) -> PlanSummary {
    let fps = labels.fps;
    let source_duration_s = labels.frame_count as f64 / fps;
    let steps_per_version: Vec<usize> = map.versions.iter().map(|v| v.steps.len()).collect();
    let speedup_of = |steps: usize| labels.frame_count as f64 / steps as f64;
    let mut per_kind = BTreeMap::new();
    for kind in SegmentKind::ALL {
        let frames: u64 = labels.segments.iter().filter(|s| s.kind == kind).map(|s| s.len_frames()).sum();
        per_kind.insert(
            kind,
            KindSummary {
                segments: labels.segments.iter().filter(|s| s.kind == kind).count(),
                frames,
                rate: rates.of(kind),
                source_duration_s: frames as f64 / fps,
                duration_s: frames as f64 / rates.of(kind) / fps,
            },
        );
    }
    let lower_bound_duration_s = per_kind[&SegmentKind::MaintainSpeed].duration_s;
    PlanSummary {
        episode_id: labels.episode_id.clone(),
        fps,
        rates,
        ramp_steps,
        source_frames: labels.frame_count,
        source_duration_s,
        versions: map.versions.len(),
        duration_s: steps_per_version[0] as f64 / fps,
        speedup: speedup_of(steps_per_version[0]),
        mean_speedup: steps_per_version.iter().map(|&s| speedup_of(s)).sum::<f64>() / steps_per_version.len() as f64,
        lower_bound_duration_s,
        max_speedup: (lower_bound_duration_s > 0.0).then(|| source_duration_s / lower_bound_duration_s),
        steps_per_version,
        per_kind,
    }
}

#[cfg(test)]
mod segment_rate_tests {
    use super::*;
    use crate::labels::schema::SegmentKind::{MaintainSpeed, SpeedUp};
    use crate::test_support::labels;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn each_segment_walks_at_its_own_rate() {
        let l = labels(&[(0, 9, SpeedUp), (10, 13, MaintainSpeed), (14, 23, SpeedUp)]);
        let map = plan_segment_rates(&l, &[5.0, 1.0, 2.0]).unwrap();
        let kept: Vec<f64> = map.versions[0].steps.iter().map(|s| s.position).collect();
        assert_eq!(kept, vec![0.0, 5.0, 10.0, 11.0, 12.0, 13.0, 14.0, 16.0, 18.0, 20.0, 22.0]);
        assert_eq!(map.versions.len(), 5);
        assert!(plan_segment_rates(&l, &[5.0, 1.0]).unwrap_err().to_string().contains("one rate per segment"));
        assert!(plan_segment_rates(&l, &[5.0, 0.5, 1.0]).unwrap_err().to_string().contains("segment 1"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::labels;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn positions(version: &Version) -> Vec<f64> {
        version.steps.iter().map(|s| s.position).collect()
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn demo_d_versions_partition_the_demo() {
        let map = demo_d(10, 4, 20.0).unwrap();
        assert_eq!(map.versions.len(), 4);
        assert_eq!(positions(&map.versions[0]), vec![0.0, 4.0, 8.0]);
        assert_eq!(positions(&map.versions[3]), vec![3.0, 7.0]);
        // Actions are the reached poses: the next kept index, the last frame at the end.
        let actions: Vec<f64> = map.versions[3].steps.iter().map(|s| s.action_position).collect();
        assert_eq!(actions, vec![7.0, 9.0]);
        let mut all: Vec<f64> = map.versions.iter().flat_map(positions).collect();
        all.sort_by(f64::total_cmp);
        assert_eq!(all, (0..10).map(f64::from).collect::<Vec<_>>());
        assert!(demo_d(10, 0, 20.0).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn rate_one_keeps_every_frame() {
        let map =
            plan(&labels(&[(0, 9, SegmentKind::SpeedUp)]), Rates { speed_up: 1.0, maintain_speed: 1.0 }, 0).unwrap();
        assert_eq!(map.versions.len(), 1);
        assert_eq!(positions(&map.versions[0]), (0..10).map(f64::from).collect::<Vec<_>>());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn volt_rates_follow_the_segments_and_the_phase_carries() {
        use SegmentKind::*;
        let l = labels(&[(0, 9, SpeedUp), (10, 19, MaintainSpeed)]);
        let map = plan(&l, Rates::PAPER, 0).unwrap();
        assert_eq!(map.versions.len(), 4);
        assert_eq!(positions(&map.versions[0]), vec![0.0, 4.0, 8.0, 12.0, 14.0, 16.0, 18.0]);
        assert_eq!(positions(&map.versions[3]), vec![3.0, 7.0, 11.0, 13.0, 15.0, 17.0, 19.0]);
        let summary = summarize(&l, Rates::PAPER, 0, &map);
        assert_eq!(summary.steps_per_version, vec![7, 7, 7, 7]);
        assert!((summary.speedup - 20.0 / 7.0).abs() < 1e-12);
        assert!((summary.lower_bound_duration_s - 0.25).abs() < 1e-12);
        assert!((summary.max_speedup.unwrap() - 4.0).abs() < 1e-12);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn fractional_rates_step_fractionally() {
        let map =
            plan(&labels(&[(0, 9, SegmentKind::SpeedUp)]), Rates { speed_up: 2.5, maintain_speed: 1.0 }, 0).unwrap();
        assert_eq!(map.versions.len(), 3);
        assert_eq!(positions(&map.versions[0]), vec![0.0, 2.5, 5.0, 7.5]);
        assert_eq!(map.versions[0].steps[3].action_position, 9.0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn ramps_lie_on_the_fast_side() {
        use SegmentKind::*;
        let l = labels(&[(0, 19, SpeedUp), (20, 29, MaintainSpeed), (30, 49, SpeedUp)]);
        let profile = rate_profile(&l, Rates::PAPER, 1);
        // Decelerating into frame 20: the 4 frames before it (one fast step) run at 3;
        // accelerating after 29: the 2 frames after it (one slow step) run at 3; the
        // maintain-speed frames keep their rate 2.
        let mut expected = vec![4.0, 3.0, 3.0, 3.0, 3.0];
        expected.extend([2.0; 10]);
        expected.extend([3.0, 3.0, 4.0]);
        assert_eq!(&profile[15..33], expected.as_slice());
        for ramp_steps in 1..4 {
            let map = plan(&l, Rates::PAPER, ramp_steps).unwrap();
            for version in &map.versions {
                let rates: Vec<f64> = version.steps.iter().map(|s| s.rate).collect();
                // Every version decelerates through each ramp rate, then accelerates back.
                let ramp: Vec<f64> = (1..=ramp_steps).map(|j| 2.0 + 2.0 * j as f64 / (ramp_steps + 1) as f64).collect();
                for rate in &ramp {
                    assert!(rates.iter().filter(|r| *r == rate).count() >= 2, "{ramp_steps} {rates:?}");
                }
                assert!(
                    rates.windows(2).all(|w| (w[1] - w[0]).abs() <= 2.0 / (ramp_steps + 1) as f64 + 1e-9),
                    "{rates:?}"
                );
            }
        }
        let map = plan(&l, Rates::PAPER, 1).unwrap();
        let rates: Vec<f64> = map.versions[0].steps.iter().map(|s| s.rate).collect();
        assert_eq!(rates, vec![4.0, 4.0, 4.0, 4.0, 3.0, 3.0, 2.0, 2.0, 2.0, 2.0, 3.0, 4.0, 4.0, 4.0, 4.0, 4.0]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn rates_parse_and_reject() {
        let rates: Rates = "speed-up=3, maintain-speed=1".parse().unwrap();
        assert_eq!(rates, Rates { speed_up: 3.0, maintain_speed: 1.0 });
        assert_eq!("speed-up=4".parse::<Rates>().unwrap().maintain_speed, 1.0);
        for bad in ["speed-up", "slow=2", "speed-up=x", "speed-up=0.5", "maintain-speed=inf"] {
            assert!(bad.parse::<Rates>().is_err(), "{bad}");
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn action_d_keeps_every_nth() {
        let chunk: Vec<u32> = (1..=16).collect();
        assert_eq!(action_d(&chunk, 4).unwrap(), vec![1, 5, 9, 13]);
        assert_eq!(action_d(&chunk, 15).unwrap(), vec![1, 16]);
        assert!(action_d(&chunk, 16).is_err());
        assert!(action_d(&chunk, 0).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn version_labels_follow_the_steps() {
        let l = labels(&[(0, 7, SegmentKind::SpeedUp), (8, 11, SegmentKind::MaintainSpeed)]);
        let map = plan(&l, Rates { speed_up: 4.0, maintain_speed: 2.0 }, 0).unwrap();
        // Version 0 stands on 0, 4, 8, 10: two speed-up steps, then two maintain steps.
        let v = version_labels(&l, &map.versions[0]);
        assert_eq!(v.frame_count, 4);
        let spans: Vec<(u64, u64, SegmentKind)> =
            v.segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect();
        assert_eq!(spans, vec![(0, 1, SegmentKind::SpeedUp), (2, 3, SegmentKind::MaintainSpeed)]);
    }
}
