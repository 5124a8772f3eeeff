//! The paper's comparison (`volt bench policies`) in simulation, every step a `volt` command
//! printed as it runs. Per task (`run_task`): the rows and the demos, labels and replays they
//! need ([`crate::plan`]); the policies still to train ([`crate::training`]), DemoSpeedup's
//! labels once its proxy (the Normal Speed policy) is trained; each policy's execution chosen
//! on validation scenes ([`crate::validation`]); the evaluation rollouts; each (row, training
//! seed) written as a committed cell ([`crate::cells`]); the task's table from its cells
//! ([`crate::table`]): success rate and completion time (mean ± standard error), the ANOVA and
//! Fisher's exact test against Normal Speed, each labeller's agreement with the ground truth; a
//! table, JSON and PNG figures. Normal Speed under 70 % success makes a task's comparison not
//! meaningful.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::Path;

use serde_json::{json, Value};
use volt_core::sim::tasks::TaskKind;

use crate::cells::{
    cell_rollouts, cell_training, config_hash, is_current, row_config, run_config, task_cells, volt_commit, Cell,
    CELL_FORMAT,
};
use crate::jobs::{run_jobs, Job};
use crate::plan::{plan_rows, record_demos, TaskFiles};
use crate::report::{figure, intro, success_time_figure, table_markdown};
use crate::rollouts::{executions, rollouts_file, rollouts_job, Scenes};
use crate::rows::{row_keys, selected_rows, Row};
use crate::stats::clears_the_bar;
use crate::steps::{agreement, path as p, s, step, Runner};
use crate::table::{row_cells, task_table, RowCells};
use crate::training::training_job;
use crate::validation::{choose, PolicyKey};
use crate::{BenchError, BenchSpec};
use volt_files::output::{write_atomic, write_json_atomic};

/// Runs the comparison `args` asks for; `runner` runs the steps done in this process.
pub fn run(args: &BenchSpec, runner: Runner, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), BenchError> {
    let tasks = args.tasks.clone();
    if let Some(again) = tasks.iter().enumerate().find_map(|(k, t)| tasks[..k].contains(t).then_some(t)) {
        return Err(BenchError::invalid(format!("--tasks names {} twice", again.name())));
    }
    // An unknown preset is refused before anything runs.
    volt_policy::Preset::named(&args.preset).map_err(|e| BenchError::invalid(format!("--preset: {e}")))?;
    if args.report_only {
        return report_from_cells(args, out);
    }
    // Every rollout needs ONNX Runtime, every training the device: better missed now than after
    // hours of training.
    let library = volt_policy::onnx_runtime::find_library(args.onnxruntime.as_deref())?;
    volt_policy::check::device(&args.device)?;
    if args.seeds == 0 || args.rollouts == 0 || args.demos == 0 {
        return Err(BenchError::invalid("--demos, --seeds and --rollouts must be at least 1"));
    }
    if args.smooth_sigma.is_empty() || args.smooth_sigma.iter().any(|sigma| !sigma.is_finite() || *sigma < 0.0) {
        return Err(BenchError::invalid(
            "--smooth-sigma: give one or more widths in periods, each 0 or more (e.g. 2 or 1,2,4,6)",
        ));
    }
    if args.guidance.is_empty() || args.guidance.iter().any(|w| !w.is_finite() || *w < 0.0) {
        return Err(BenchError::invalid(
            "--guidance: give one or more EAG weights, each 0 or more (e.g. 0.5 or 0,0.5)",
        ));
    }
    let wanted = selected_rows(args.rows.as_deref())?;
    let wants = |key: &str| wanted.contains(&key);
    if (executions(args).len() > 1 || wants("tuned")) && args.validation_rollouts == 0 {
        return Err(BenchError::invalid(
            "--validation-rollouts must be at least 1 when --smooth-sigma or --guidance lists several values \
             or the tuned row runs (its rates are chosen on validation scenes)",
        ));
    }
    if wants("vlm") && args.rows.is_some() && args.endpoint.is_none() {
        return Err(BenchError::invalid("--rows vlm needs --endpoint (the vLLM server that labels the demos)"));
    }
    let root = &args.out;
    std::fs::create_dir_all(root).map_err(|e| BenchError::file(root, e))?;
    let mut report_tasks = Vec::new();
    let mut md = intro(args);
    for &task in &tasks {
        report_tasks.push(run_task(args, task, &wants, &library, runner, &mut md, out, err)?);
    }
    write_atomic(&root.join("report.md"), md.as_bytes())?;
    write_json_atomic(&root.join("report.json"), &json!({"preset": args.preset, "tasks": report_tasks}))?;
    let _ = writeln!(out, "\n{md}\nreport: {}", root.join("report.md").display());
    Ok(())
}

/// One task of the comparison: its rows' cells still missing at this configuration trained,
/// validated, evaluated and written; its part of the report (in `md`) rendered from its cells.
#[allow(clippy::too_many_arguments)]
fn run_task(
    args: &BenchSpec,
    task: TaskKind,
    wants: &dyn Fn(&str) -> bool,
    library: &Path,
    runner: Runner,
    md: &mut String,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<Value, BenchError> {
    let files = TaskFiles::create(&args.out, task)?;
    if !files.recorded.is_file() {
        record_demos(args, task, &files.demos, false, runner, out, err)?;
    }
    let demo_count = volt_datasets::sim_dir::read_layouts(&files.demos)?.len();
    let rows = plan_rows(args, &files, wants, runner, out, err)?;

    // Each row's cell configuration; the cells already committed at it are not run again.
    let mut hashes = BTreeMap::new();
    for row in &rows {
        let config = json!({"run": run_config(args, task), "row": row_config(task, row, args, err)?});
        hashes.insert(row.key, (config_hash(&config), config));
    }
    let mut done = BTreeSet::new();
    for row in &rows {
        for seed in 0..args.seeds {
            if is_current(&args.cells, task.name(), row.key, seed, &hashes[row.key].0)? {
                done.insert((row.key, seed));
            }
        }
    }
    let all_done = |key: &str| (0..args.seeds).all(|seed| done.contains(&(key, seed)));
    // Normal Speed's policy of a seed is needed while any of its cells or an Action-D cell of
    // that seed is still to run, and seed 0's while DemoSpeedup's are (it is the proxy).
    let policy_needed = |row: &Row, seed: usize| {
        !done.contains(&(row.key, seed))
            || row.key == "normal"
                && (rows.iter().any(|r| r.action_d_of.is_some() && !done.contains(&(r.key, seed)))
                    || seed == 0 && rows.iter().any(|r| r.key == "demospeedup") && !all_done("demospeedup"))
    };
    // Every policy this task still needs, trained --jobs at a time.
    let jobs_of = |pick: &dyn Fn(&Row) -> bool| -> Vec<Job> {
        rows.iter()
            .filter(|row| pick(row))
            .flat_map(Row::trained_policies)
            .flat_map(|row| {
                (0..args.seeds).filter_map(|seed| training_job(args, &files, row, seed, policy_needed(row, seed)))
            })
            .collect()
    };
    // DemoSpeedup's proxy: the first Normal Speed policy, queried every 4th step. When it is
    // already trained, DemoSpeedup's policies train beside the others.
    let proxy = files.proxy();
    let proxy_trained = rows
        .iter()
        .filter(|row| row.key == "normal")
        .all(|row| training_job(args, &files, row, 0, policy_needed(row, 0)).is_none());
    if !proxy_trained {
        run_jobs(jobs_of(&|row| row.key != "demospeedup"), args.jobs, out)?;
    }
    let demospeedup = files.demospeedup_labels();
    if wants("demospeedup")
        && !all_done("demospeedup")
        && !TaskFiles::labelled(&demospeedup, &[&files.recorded, &proxy])
    {
        let mut call = vec![s("label"), p(&files.demos), s("--method"), s("demospeedup"), s("--policy"), p(&proxy)];
        call.extend([s("--query-every"), s("4"), s("--onnxruntime"), p(library)]);
        call.extend([s("--out"), p(&demospeedup), s("--force")]);
        step(runner, &call, out, err)?;
    }
    run_jobs(jobs_of(&|row| proxy_trained || row.key == "demospeedup"), args.jobs, out)?;

    // Every row's rollouts, --jobs policies at a time: with several executions (smoothing
    // widths, guidance weights), first each one on the validation scenes, then the evaluation
    // at the one each policy chose.
    let policies: Vec<PolicyKey> = (0..rows.len())
        .flat_map(|r| (0..args.seeds).map(move |seed| (r, seed)))
        .filter(|&(r, seed)| !done.contains(&(rows[r].key, seed)))
        .collect();
    let choices = choose(args, &files, &rows, &policies, library, out)?;
    let evaluation_batch = |key: PolicyKey| {
        files.rollouts(args, choices.policy_row(&rows, key), key.1, Scenes::Evaluation, choices.execution[&key])
    };
    let evaluations = policies
        .iter()
        .map(|&key| evaluation_batch(key))
        .filter_map(|(run, batch)| rollouts_job(&run, task, args, batch, library))
        .collect();
    run_jobs(evaluations, args.jobs, out)?;

    // Every policy just evaluated becomes its cell.
    for &(r, seed) in &policies {
        let row = &rows[r];
        let (run, batch) = evaluation_batch((r, seed));
        let report = volt_files::output::read_json(&rollouts_file(&run, args, batch))?;
        let rollouts = cell_rollouts(report.as_array().map(Vec::as_slice).unwrap_or_default());
        let labels_dir = row.labels.clone().or_else(|| row.train_labels());
        let labels_agreement = match &row.labels {
            Some(dir) if dir != &files.truth => Some(agreement(dir, &files.truth, err)?),
            Some(_) => Some((1.0, 1.0)),
            None => None,
        };
        let (hash, config) = hashes[row.key].clone();
        let execution = choices.execution[&(r, seed)];
        let cell = Cell {
            format: CELL_FORMAT.into(),
            task: task.name().into(),
            row: row.key.into(),
            row_name: row.name.clone(),
            training_seed: seed,
            config_hash: hash,
            config,
            volt_commit: volt_commit(),
            created_at: volt_files::now_rfc3339(),
            training: cell_training(
                args,
                choices.policy_row(&rows, (r, seed)),
                &run,
                &files.demos,
                labels_dir.as_deref(),
            )?,
            labels_agreement,
            smooth_sigma: execution.smooth_sigma,
            guidance: execution.guidance,
            validation: choices.report.get(&(r, seed)).cloned().unwrap_or(Value::Null),
            successes: rollouts.iter().filter(|r| r.success).count(),
            rollout_count: rollouts.len(),
            rollouts,
        };
        let path = cell.write(&args.cells)?;
        let _ = writeln!(out, "cell {}: {}/{} successes", path.display(), cell.successes, cell.rollout_count);
    }

    // The task's table, from its cells.
    let cells = task_cells(&args.cells, task.name())?;
    let keys: Vec<&str> = rows.iter().map(|row| row.key).collect();
    let current = |cell: &Cell| hashes.get(cell.row.as_str()).is_some_and(|(hash, _)| *hash == cell.config_hash);
    let table_rows = row_cells(&keys, &cells, args.seeds, &current);
    render_task(args, task, &table_rows, Some(demo_count), md, out)
}

/// One task's part of the report from its rows' cells: the table (printed, and in `md`), the
/// figure; the task's `report.json` entry.
fn render_task(
    args: &BenchSpec,
    task: TaskKind,
    rows: &[RowCells],
    demo_count: Option<usize>,
    md: &mut String,
    out: &mut dyn Write,
) -> Result<Value, BenchError> {
    for row in rows {
        for (seed, cell) in row.cells.iter().enumerate() {
            let standing = match cell {
                Some((cell, true)) => format!("{}/{} successes", cell.successes, cell.rollout_count),
                Some((cell, false)) => {
                    format!("{}/{} successes (a cell of another configuration)", cell.successes, cell.rollout_count)
                }
                None => "no cell yet".to_string(),
            };
            let _ = writeln!(out, "{} (seed {seed}): {standing}", row.name);
        }
    }
    let (table, overall) = task_table(rows);
    let normal = table.iter().find(|r| r["key"] == "normal");
    let count = |r: Option<&Value>, key: &str| r.and_then(|r| r[key].as_u64()).unwrap_or(0) as usize;
    let meaningful = clears_the_bar(count(normal, "successes"), count(normal, "rollouts"));
    md.push_str(&format!("## {}\n\n", task.name()));
    let mut trainings = BTreeSet::new();
    for row in rows.iter().filter(|row| !row.key.starts_with("action-d")) {
        for (cell, _) in row.cells.iter().flatten() {
            let targets =
                if cell.training.action_space == "cartesian" { "Cartesian (the hand's pose)" } else { "joint" };
            trainings.insert(format!("{} optimiser steps, {targets} targets", cell.training.steps));
        }
    }
    let trainings: Vec<String> = trainings.into_iter().collect();
    let demos = demo_count.map_or(String::new(), |n| format!("{n} demos. "));
    md.push_str(&format!("{demos}Each policy: {}.\n\n", trainings.join("; or ")));
    if !meaningful {
        md.push_str(&format!(
            "**Not meaningful:** Normal Speed succeeds in {} of {} rollouts (under 70 %), so this task's comparison is not a result; the rows are printed for diagnosis only.\n\n",
            count(normal, "successes"),
            count(normal, "rollouts")
        ));
    }
    md.push_str(&table_markdown(&table, args));
    if let Some((f, p)) = overall {
        let p = if p < 1e-3 { format!("{p:.1e}") } else { format!("{p:.3}") };
        md.push_str(&format!("One-way ANOVA of completion times over all rows: F {f:.2}, p {p}.\n\n"));
    }
    let figure = figure(&args.out, task, &table)?;
    let scatter = success_time_figure(&args.out, task, &table)?;
    for file in [&figure, &scatter] {
        md.push_str(&format!("![{}]({})\n\n", task.name(), file.file_name().unwrap().to_string_lossy()));
    }
    Ok(json!({
        "task": task.name(), "meaningful": meaningful, "rows": table, "figure": p(&figure),
        "success_time_figure": p(&scatter),
        "anova_all_rows": overall.map(|(f, p)| json!({"f": f, "p": p})),
    }))
}

/// `--report`: the report rendered from the committed cells alone (nothing is trained or run);
/// a row's cells of another run configuration are marked, missing ones counted.
fn report_from_cells(args: &BenchSpec, out: &mut dyn Write) -> Result<(), BenchError> {
    let wanted = selected_rows(args.rows.as_deref())?;
    std::fs::create_dir_all(&args.out).map_err(|e| BenchError::file(&args.out, e))?;
    let mut md = intro(args);
    let mut report_tasks = Vec::new();
    for &task in &args.tasks {
        let run = run_config(args, task);
        let current = |cell: &Cell| cell.config["run"] == run;
        let cells = task_cells(&args.cells, task.name())?;
        // Every row asked for, the VLM's too: without cells it says what it needs to run.
        let keys: Vec<&str> = row_keys().filter(|key| wanted.contains(key)).collect();
        let mut rows = row_cells(&keys, &cells, args.seeds, &current);
        for row in rows.iter_mut().filter(|r| r.key == "vlm" && r.cells.iter().all(Option::is_none)) {
            row.name = "VLM (no cell: runs with --endpoint)".to_string();
        }
        report_tasks.push(render_task(args, task, &rows, None, &mut md, out)?);
    }
    write_atomic(&args.out.join("report.md"), md.as_bytes())?;
    write_json_atomic(&args.out.join("report.json"), &json!({"preset": args.preset, "tasks": report_tasks}))?;
    let _ = writeln!(out, "\n{md}\nreport: {}", args.out.join("report.md").display());
    Ok(())
}
