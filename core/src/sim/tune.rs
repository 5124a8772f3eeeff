//! Automatic rate selection (the paper's future work): for each labelled segment, the largest
//! rate at which the replay still succeeds and the arm stays within the Franka's limits: the
//! limit shaper may clip the commanded motion during at most a small share of the segment's
//! control ticks, and the path may not stray further from the commanded one than a few
//! millimetres beyond what the unaccelerated replay shows.
//!
//! Greedy, in time order: each segment tries the candidate rates from the highest down with the
//! earlier segments at their chosen rates and the later ones at ×1; a last replay checks the
//! whole choice, and while it fails the most recently raised segment steps down.

use serde::Serialize;

use crate::episode::Episode;
use crate::labels::schema::{Labels, SegmentKind};
use crate::resample::plan_segment_rates;
use crate::sim::replay::{replay, ReplayReport};
use crate::sim::scene::SimConfig;
use crate::sim::tasks::Layout;
use crate::sim::SimError;

/// What the tuner may choose and how strict it is.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TuneOptions {
    /// Candidate rates, any order (1 is always allowed).
    pub candidates: Vec<f64>,
    /// Share of a segment's control ticks on which the limit shaper may clip (beyond the ×1
    /// replay's own).
    pub limit_hit_share: f64,
    /// Extra tool-centre-point tracking error a segment may show over the ×1 replay (mm).
    pub tracking_budget_mm: f64,
}

impl Default for TuneOptions {
    fn default() -> Self {
        TuneOptions { candidates: vec![1.5, 2.0, 3.0, 4.0, 5.0, 6.0], limit_hit_share: 0.05, tracking_budget_mm: 10.0 }
    }
}

/// The rate chosen for one segment.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SegmentRate {
    pub start_frame: u64,
    pub end_frame: u64,
    pub kind: SegmentKind,
    pub subtask: String,
    pub rate: f64,
}

/// The tuner's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tuning {
    pub episode_id: String,
    pub segments: Vec<SegmentRate>,
    /// Source duration over replayed duration.
    pub speedup: f64,
    pub baseline: ReplayReport,
    pub tuned: ReplayReport,
    pub replays: usize,
}

fn run(
    layout: &Layout,
    episode: &Episode,
    labels: &Labels,
    rates: &[f64],
    sim: &SimConfig,
) -> Result<ReplayReport, SimError> {
    let map = plan_segment_rates(labels, rates).map_err(|e| SimError::Replay(e.to_string()))?;
    replay(layout, &episode.resampled(&map.versions[0]), sim)
}

/// How one segment went in a replay.
#[derive(Clone, Copy, Debug, Default)]
struct SegmentLoad {
    limit_hits: u64,
    ticks: u64,
    tcp_error_max_mm: f64,
}

/// Limit hits, control ticks and the largest tracking error during the replayed steps whose
/// source frame lies in each segment.
fn load_per_segment(labels: &Labels, report: &ReplayReport, ticks_per_step: u64) -> Vec<SegmentLoad> {
    let mut load = vec![SegmentLoad::default(); labels.segments.len()];
    for step in &report.trace {
        let frame = step.source_position.round() as u64;
        if let Some(i) = labels.segments.iter().position(|s| s.contains(frame)) {
            load[i].limit_hits += step.limit_hits;
            load[i].ticks += ticks_per_step;
            load[i].tcp_error_max_mm = load[i].tcp_error_max_mm.max(step.tcp_error_max_mm);
        }
    }
    load
}

/// Chooses a rate per segment of `labels` for `episode`, replayed in `layout`.
pub fn tune_rates(
    layout: &Layout,
    episode: &Episode,
    labels: &Labels,
    sim: &SimConfig,
    options: &TuneOptions,
) -> Result<Tuning, SimError> {
    if labels.frame_count != episode.frame_count() as u64 {
        return Err(SimError::Replay(format!(
            "labels for {} cover {} frames but the episode has {}",
            labels.episode_id,
            labels.frame_count,
            episode.frame_count()
        )));
    }
    let mut candidates: Vec<f64> = options.candidates.iter().copied().filter(|c| c.is_finite() && *c > 1.0).collect();
    candidates.sort_by(|a, b| b.total_cmp(a));
    candidates.dedup();
    let n = labels.segments.len();
    let mut rates = vec![1.0; n];
    let baseline = run(layout, episode, labels, &rates, sim)?;
    let mut replays = 1;
    if !baseline.success {
        return Err(SimError::Replay(format!(
            "{}: the demo fails even at ×1 in replay ({}), so there is nothing to speed up",
            episode.id, baseline.detail
        )));
    }
    let ticks_per_step = sim.control.ticks_per_target() as u64;
    let base = load_per_segment(labels, &baseline, ticks_per_step);
    let passes = |report: &ReplayReport, upto: usize| {
        report.success
            && load_per_segment(labels, report, ticks_per_step).iter().zip(&base).take(upto + 1).all(|(now, before)| {
                let extra_hits = now.limit_hits.saturating_sub(before.limit_hits) as f64;
                extra_hits <= options.limit_hit_share * now.ticks.max(1) as f64
                    && now.tcp_error_max_mm <= before.tcp_error_max_mm + options.tracking_budget_mm
            })
    };
    let mut raised: Vec<usize> = Vec::new();
    for i in 0..n {
        for &candidate in &candidates {
            let mut trial = rates.clone();
            trial[i] = candidate;
            let report = run(layout, episode, labels, &trial, sim)?;
            replays += 1;
            if passes(&report, i) {
                rates = trial;
                raised.push(i);
                break;
            }
        }
    }
    let tuned = loop {
        let report = run(layout, episode, labels, &rates, sim)?;
        replays += 1;
        if passes(&report, n - 1) {
            break report;
        }
        // Interactions between raised segments: lower the latest raised one a step.
        let Some(&i) = raised.last() else { break report };
        let lower = candidates.iter().copied().find(|c| *c < rates[i]).unwrap_or(1.0);
        rates[i] = lower;
        if lower == 1.0 {
            raised.pop();
        }
    };
    let segments = labels
        .segments
        .iter()
        .zip(&rates)
        .map(|(s, &rate)| SegmentRate {
            start_frame: s.start_frame,
            end_frame: s.end_frame,
            kind: s.kind,
            subtask: s.subtask.clone(),
            rate,
        })
        .collect();
    let speedup = if tuned.duration_s > 0.0 { baseline.duration_s / tuned.duration_s } else { 1.0 };
    Ok(Tuning { episode_id: episode.id.clone(), segments, speedup, baseline, tuned, replays })
}
