//! The calibration table (`volt sim calibrate`): per task and seed, a demo recorded and
//! replayed four ways (×1, Demo-D, the ground-truth labels at the given rates and at the
//! paper's), to check that the simulated tasks punish uniform speed-up and forgive VOLT's.

use std::io::Write;
use std::path::PathBuf;

use serde_json::{json, Value};
use volt_core::resample::speedup::Speedup;
use volt_core::resample::Rates;
use volt_core::sim::demonstrator::{demonstrate, DemoConfig};
use volt_core::sim::replay::{replay_sped_up, ReplayReport};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::TaskKind;
use volt_files::output::write_json_atomic;

use crate::jobs::run_all;
use crate::replay::summary_row;
use crate::SimError;

/// What to calibrate.
#[derive(Clone, Debug)]
pub struct CalibrateSpec {
    pub tasks: Vec<TaskKind>,
    /// Seeds per task (0, 1, …).
    pub seeds_per_task: u64,
    /// Demo-D rate of the uniform replay (≥ 1).
    pub uniform: usize,
    /// Rates of the ground-truth-label replay.
    pub rates: Rates,
    /// Where every run's result goes, as JSON.
    pub json: Option<PathBuf>,
    pub sim: SimConfig,
    pub threads: usize,
}

/// One calibration run's results.
struct CalibrationRun {
    task: TaskKind,
    seed: u64,
    demo_ok: bool,
    reports: Result<[ReplayReport; 4], String>,
    source_duration_s: f64,
}

/// Runs the calibration and prints its table on `out`; returns the number of runs that
/// failed with an error (each also printed).
pub fn calibrate(spec: &CalibrateSpec, out: &mut dyn Write) -> Result<usize, SimError> {
    let jobs: Vec<(TaskKind, u64)> =
        spec.tasks.iter().flat_map(|&t| (0..spec.seeds_per_task).map(move |s| (t, s))).collect();
    let created_at = volt_files::now_rfc3339();
    let runs = run_all(&jobs, spec.threads, "demos recorded and replayed four ways", |&(task, seed)| {
        calibration_run(spec, task, seed, &created_at)
    });
    let rates = spec.rates;
    let columns = [
        "×1",
        &format!("Demo-D ×{}", spec.uniform),
        &format!("truth {}/{}", rates.speed_up, rates.maintain_speed),
        "truth, paper's",
    ];
    let _ = writeln!(
        out,
        "{} seeds per task; success rate (mean replayed duration); truth: ground-truth labels at those rates",
        spec.seeds_per_task
    );
    let _ = writeln!(
        out,
        "{:<16} {:>8} {:>16} {:>16} {:>16} {:>16}",
        "task", "demo ok", columns[0], columns[1], columns[2], columns[3]
    );
    let mut table = Vec::new();
    for &task in &spec.tasks {
        let mine: Vec<&CalibrationRun> = runs.iter().filter(|r| r.task == task).collect();
        let demos_ok = mine.iter().filter(|r| r.demo_ok).count();
        let mut cells = Vec::new();
        let mut entry = json!({"task": task.name(), "seeds": mine.len(), "demos_ok": demos_ok});
        for (k, name) in ["x1", "demo_d", "ground_truth", "ground_truth_paper_rates"].iter().enumerate() {
            let reports: Vec<&ReplayReport> =
                mine.iter().filter_map(|r| r.reports.as_ref().ok().map(|rs| &rs[k])).collect();
            let ok = reports.iter().filter(|r| r.success).count();
            let mean_duration = reports.iter().map(|r| r.duration_s).sum::<f64>() / reports.len().max(1) as f64;
            cells.push(format!("{:>5.0}% ({:>4.1}s)", 100.0 * ok as f64 / mine.len() as f64, mean_duration));
            entry[*name] = json!({"success_rate": ok as f64 / mine.len() as f64, "mean_duration_s": mean_duration});
        }
        let source = mine.iter().map(|r| r.source_duration_s).sum::<f64>() / mine.len().max(1) as f64;
        entry["mean_source_duration_s"] = json!(source);
        entry["paper_rates"] = json!(task.paper_rates());
        let _ = writeln!(
            out,
            "{:<16} {:>7.0}% {:>16} {:>16} {:>16} {:>16}",
            task.name(),
            100.0 * demos_ok as f64 / mine.len() as f64,
            cells[0],
            cells[1],
            cells[2],
            cells[3]
        );
        table.push(entry);
    }
    let failures: Vec<String> = runs
        .iter()
        .filter_map(|r| r.reports.as_ref().err().map(|e| format!("{} seed {}: {e}", r.task.name(), r.seed)))
        .collect();
    for failure in &failures {
        let _ = writeln!(out, "error: {failure}");
    }
    if let Some(path) = &spec.json {
        let per_run: Vec<Value> = runs
            .iter()
            .map(|r| {
                let reports = r.reports.as_ref().map(|rs| rs.iter().map(|x| summary_row(&format!("{}-{:04}", r.task.name(), r.seed), x)).collect::<Vec<_>>());
                json!({"task": r.task.name(), "seed": r.seed, "demo_ok": r.demo_ok, "replays": reports.as_ref().ok(), "error": reports.err()})
            })
            .collect();
        write_json_atomic(
            path,
            &json!({"sim": spec.sim, "uniform": spec.uniform, "rates": rates.to_string(), "tasks": table, "runs": per_run}),
        )?;
    }
    Ok(failures.len())
}

/// One seed of one task: the demo, replayed ×1, Demo-D and by its ground truth twice.
fn calibration_run(spec: &CalibrateSpec, task: TaskKind, seed: u64, created_at: &str) -> CalibrationRun {
    let demo = match demonstrate(task, seed, &spec.sim, &DemoConfig::default(), created_at) {
        Ok(demo) => demo,
        Err(e) => {
            return CalibrationRun { task, seed, demo_ok: false, reports: Err(e.to_string()), source_duration_s: 0.0 }
        }
    };
    let replays = [
        Speedup::Original,
        Speedup::Uniform(spec.uniform),
        Speedup::Labels(&demo.ground_truth, spec.rates, 0),
        Speedup::Labels(&demo.ground_truth, task.paper_rates(), 0),
    ]
    .map(|s| replay_sped_up(&demo.layout, &demo.episode, &s, &spec.sim));
    let reports = match replays {
        [Ok(a), Ok(b), Ok(c), Ok(d)] => Ok([a, b, c, d]),
        all => Err(all.into_iter().filter_map(|r| r.err()).map(|e| e.to_string()).collect::<Vec<_>>().join("; ")),
    };
    CalibrationRun {
        task,
        seed,
        demo_ok: demo.outcome.success,
        reports,
        source_duration_s: demo.episode.frame_count() as f64 / demo.episode.fps,
    }
}
