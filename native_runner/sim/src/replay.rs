//! Replaying a demo directory in physics (`volt sim replay`, `volt sim tune-rates`): every
//! episode as recorded, thinned uniformly (Demo-D) or resampled by its labels, on threads.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};
use volt_core::labels::schema::Labels;
use volt_core::resample::speedup::Speedup;
use volt_core::resample::Rates;
use volt_core::sim::replay::{replay_sped_up, ReplayReport};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tune::{tune_rates, TuneOptions};
use volt_datasets::labels_input::labels_for;
use volt_datasets::sim_dir::{read_demo_dir, DemoDir, SIM_FILE};
use volt_files::output::write_json_atomic;

use crate::jobs::run_all;
use crate::SimError;

/// How every episode of a replay is sped up.
#[derive(Clone, Debug)]
pub enum ReplaySpeed {
    /// As recorded.
    Recorded,
    /// Demo-D: every n-th step (n ≥ 1).
    Uniform(usize),
    /// VOLT: resampled by the labels (a directory, or one file for a one-episode directory).
    Labels { labels: PathBuf, rates: Rates, ramp_steps: usize },
}

/// A replay of a demo directory.
#[derive(Clone, Debug)]
pub struct ReplaySpec {
    /// A `volt sim demos` output directory.
    pub path: PathBuf,
    pub speed: ReplaySpeed,
    /// Where the full report (every step's tracking error and limit hits) goes, as JSON.
    pub report: Option<PathBuf>,
    pub sim: SimConfig,
    pub threads: usize,
}

/// One row per episode of a replay.
pub struct ReplaySummary {
    pub rows: Vec<Value>,
    pub successes: usize,
}

/// Replays every episode of the directory; a warning on `err` where it was recorded with
/// other settings.
pub fn replay_demos(spec: &ReplaySpec, err: &mut dyn Write) -> Result<ReplaySummary, SimError> {
    let dir = read_demo_dir(&spec.path)?;
    warn_if_recorded_otherwise(&spec.path, &dir, &spec.sim, err);
    let labels: Vec<Option<Labels>> = dir
        .episodes
        .iter()
        .map(|(episode, _)| match &spec.speed {
            ReplaySpeed::Labels { labels, .. } => labels_for(labels, episode, dir.episodes.len() == 1).map(Some),
            _ => Ok(None),
        })
        .collect::<Result<_, _>>()?;
    let jobs: Vec<usize> = (0..dir.episodes.len()).collect();
    let results = run_all(&jobs, spec.threads, "replays", |&i| {
        let (episode, layout) = &dir.episodes[i];
        let speedup = match (&spec.speed, &labels[i]) {
            (ReplaySpeed::Labels { rates, ramp_steps, .. }, Some(labels)) => {
                Speedup::Labels(labels, *rates, *ramp_steps)
            }
            (ReplaySpeed::Uniform(n), _) => Speedup::Uniform(*n),
            _ => Speedup::Original,
        };
        replay_sped_up(layout, episode, &speedup, &spec.sim)
    });
    let mut rows = Vec::new();
    let mut full = Vec::new();
    for ((episode, _), result) in dir.episodes.iter().zip(results) {
        let report = result.map_err(|e| SimError::file(&spec.path, format!("episode {}: {e}", episode.id)))?;
        rows.push(summary_row(&episode.id, &report));
        full.push(json!({"episode": episode.id, "source_duration_s": episode.frame_count() as f64 / episode.fps, "report": report}));
    }
    let successes = rows.iter().filter(|r| r["success"] == true).count();
    if let Some(path) = &spec.report {
        write_json_atomic(path, &json!({"replays": full}))?;
    }
    Ok(ReplaySummary { rows, successes })
}

impl ReplaySummary {
    /// The summary as JSON: `{"replays": [...], "successes": n}`.
    pub fn to_json(&self) -> Value {
        json!({"replays": self.rows, "successes": self.successes})
    }

    /// The summary as a table, one line per episode and a total.
    pub fn table(&self) -> String {
        let mut text = format!(
            "{:<24} {:>7} {:>9} {:>9} {:>9} {:>9} {:>7}  detail\n",
            "episode", "success", "duration", "done at", "tcp mean", "tcp max", "hits"
        );
        for row in &self.rows {
            text += &format!(
                "{:<24} {:>7} {:>8.1}s {:>9} {:>7.1}mm {:>7.1}mm {:>7}  {}\n",
                row["episode"].as_str().unwrap_or(""),
                if row["success"] == true { "yes" } else { "no" },
                row["duration_s"].as_f64().unwrap_or(0.0),
                row["completion_time_s"].as_f64().map_or("-".to_string(), |t| format!("{t:.1}s")),
                row["tcp_error_mean_mm"].as_f64().unwrap_or(0.0),
                row["tcp_error_max_mm"].as_f64().unwrap_or(0.0),
                row["limit_hits"],
                row["detail"].as_str().unwrap_or(""),
            );
        }
        text + &format!("{} of {} succeeded\n", self.successes, self.rows.len())
    }
}

/// A tuning of per-segment rates over a demo directory.
#[derive(Clone, Debug)]
pub struct TuneSpec {
    /// A `volt sim demos` output directory.
    pub path: PathBuf,
    /// The labels whose segments get a rate each (a directory, or one file).
    pub labels: PathBuf,
    pub options: TuneOptions,
    /// Where the tuning (per-segment rates and both replays) goes, as JSON.
    pub out: Option<PathBuf>,
    pub sim: SimConfig,
    pub threads: usize,
}

/// Tunes every episode's segment rates; prints each episode's rates on `out`.
pub fn tune_demo_rates(spec: &TuneSpec, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), SimError> {
    let dir = read_demo_dir(&spec.path)?;
    warn_if_recorded_otherwise(&spec.path, &dir, &spec.sim, err);
    let labels: Vec<Labels> = dir
        .episodes
        .iter()
        .map(|(e, _)| labels_for(&spec.labels, e, dir.episodes.len() == 1))
        .collect::<Result<_, _>>()?;
    let jobs: Vec<usize> = (0..dir.episodes.len()).collect();
    let results = run_all(&jobs, spec.threads, "episodes tuned", |&i| {
        let (episode, layout) = &dir.episodes[i];
        tune_rates(layout, episode, &labels[i], &spec.sim, &spec.options)
    });
    let mut tunings = Vec::new();
    for ((episode, _), result) in dir.episodes.iter().zip(results) {
        let tuning = result.map_err(|e| SimError::file(&spec.path, format!("episode {}: {e}", episode.id)))?;
        let _ = writeln!(out, "{}: ×{:.2} overall ({} replays)", episode.id, tuning.speedup, tuning.replays);
        for s in &tuning.segments {
            let _ = writeln!(
                out,
                "  {:>5}–{:<5} {:<15} ×{:<4} {}",
                s.start_frame,
                s.end_frame,
                s.kind.as_str(),
                s.rate,
                s.subtask
            );
        }
        tunings.push(tuning);
    }
    if let Some(path) = &spec.out {
        write_json_atomic(path, &json!({"options": spec.options, "tunings": tunings}))?;
    }
    Ok(())
}

/// Warns on `err` when a demo directory's `sim.json` recorded other simulation settings than
/// the ones this replay runs (demos of an older `volt sim demos`, or other flags): the replay
/// then runs other physics than the recording, and may not reproduce it.
fn warn_if_recorded_otherwise(path: &Path, dir: &DemoDir, sim: &SimConfig, err: &mut dyn Write) {
    let current = serde_json::to_value(sim).expect("the settings serialise");
    let differing: Vec<String> = current
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(key, now)| match dir.recorded_settings.get(key.as_str()) {
            Some(then) if then == now => None,
            then => {
                Some(format!("{key} {now} (recorded: {})", then.map_or("not recorded".to_string(), Value::to_string)))
            }
        })
        .collect();
    if !differing.is_empty() {
        let _ = writeln!(
            err,
            "warning: {}: the demos were recorded with other simulation settings than this replay uses: {}",
            path.join(SIM_FILE).display(),
            differing.join(", ")
        );
    }
}

/// One replay's row in the summaries.
pub(crate) fn summary_row(id: &str, r: &ReplayReport) -> Value {
    json!({
        "episode": id,
        "success": r.success,
        "detail": r.detail,
        "failure": r.failure,
        "duration_s": r.duration_s,
        "completion_time_s": r.completion_time_s,
        "tcp_error_mean_mm": r.tcp_error_mean_mm,
        "tcp_error_max_mm": r.tcp_error_max_mm,
        "limit_hits": r.limit_hits_total,
        "clamped_targets": r.clamped_targets.iter().sum::<u64>(),
        "disturbance_mm": r.disturbance_mm,
    })
}
