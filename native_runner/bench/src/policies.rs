//! The paper's comparison (`volt bench policies`) in simulation, every step a `volt` command
//! printed as it runs. Per task: scripted demos; labels from SAIL, the ground-truth phases
//! (what a perfect VLM would give), the VLM (with --endpoint) and DemoSpeedup (its proxy is the
//! Normal Speed policy); policies trained on Normal Speed, Demo-D ×2 and ×4, each labelling at
//! the paper's rates, and "VOLT xLarge" (ground-truth labels at the highest rates of a ladder
//! whose open-loop replay still succeeds as often as ×1); Action-D ×2 and ×4 on the Normal
//! Speed policy at execution time. Each row: several training seeds, seeded rollouts each;
//! success rate and completion time (mean ± standard error), a one-way ANOVA of completion
//! times against Normal Speed, each labeller's agreement with the ground truth; a table, JSON
//! and a PNG figure. Normal Speed under 70 % success makes a task's comparison not meaningful.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};
use volt_core::resample::Rates;
use volt_policy::ActionSpace;

use crate::jobs::{fresh, run_jobs, Call, Job};
use crate::report::{figure, intro, table_markdown};
use crate::rollouts::*;
use crate::rows::{cpu_training, selected_rows, Row};
use crate::stats::*;
use crate::steps::{agreement, path as p, planned_training, replay_summary, s, same_episodes, step, Runner};
use crate::{BenchError, BenchSpec};
use volt_datasets::labels_input::LABEL_REPORT;
use volt_files::output::{write_atomic, write_json_atomic};

/// Runs the comparison `args` asks for; `runner` runs the steps done in this process.
pub fn run(args: &BenchSpec, runner: Runner, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), BenchError> {
    let tasks = args.tasks.clone();
    if let Some(again) = tasks.iter().enumerate().find_map(|(k, t)| tasks[..k].contains(t).then_some(t)) {
        return Err(BenchError::invalid(format!("--tasks names {} twice", again.name())));
    }
    volt_policy::Preset::named(&args.preset).map_err(|e| BenchError::invalid(format!("--preset: {e}")))?;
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
    let tuning = args.smooth_sigma.len() > 1;
    if tuning && args.validation_rollouts == 0 {
        return Err(BenchError::invalid(
            "--validation-rollouts must be at least 1 when --smooth-sigma lists several widths",
        ));
    }
    let wanted = selected_rows(args.rows.as_deref())?;
    let wants = |key: &str| wanted.contains(&key);
    if wants("vlm") && args.rows.is_some() && args.endpoint.is_none() {
        return Err(BenchError::invalid("--rows vlm needs --endpoint (the vLLM server that labels the demos)"));
    }
    let root = &args.out;
    std::fs::create_dir_all(root).map_err(|e| BenchError::file(root, e))?;
    let mut report_tasks = Vec::new();
    let mut md = intro(args, tuning);
    for task in tasks {
        let dir = root.join(task.name());
        let demos = dir.join("demos");
        for sub in ["replays", "labels", "runs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| BenchError::file(&dir, e))?;
        }
        // The task's demos (seeds from 1000 on): without cameras for the policies, which see none.
        let record = |into: &Path, cameras: bool, out: &mut dyn Write, err: &mut dyn Write| {
            let mut call = vec![s("sim"), s("demos"), s("--task"), s(task.name()), s("--n"), args.demos.to_string()];
            call.extend([s("--seed"), s("1000"), s("--out"), p(into), s("--force")]);
            if !cameras {
                call.push(s("--no-cameras"));
            }
            step(runner, &call, out, err)
        };
        if !demos.join(volt_datasets::sim_dir::SIM_FILE).is_file() {
            record(&demos, false, out, err)?;
        }
        let demo_count = volt_datasets::sim_dir::read_layouts(&demos)?.len();
        let rates = task.paper_rates();
        let rates_arg = rates.to_string();
        let truth = demos.join(volt_datasets::sim_dir::GROUND_TRUTH_DIR);
        let recorded = demos.join(volt_datasets::sim_dir::SIM_FILE);
        let labels_dir = dir.join("labels");
        // A labelling is reused while it is newer than the demos (and, for DemoSpeedup, its proxy).
        let labelled = |labels: &Path, inputs: &[&Path]| fresh(&labels.join(LABEL_REPORT), inputs);
        let sail = labels_dir.join("sail");
        if wants("sail") && !labelled(&sail, &[&recorded]) {
            step(
                runner,
                &[s("label"), p(&demos), s("--method"), s("sail"), s("--out"), p(&sail), s("--force")],
                out,
                err,
            )?;
        }
        let mut rows = vec![
            Row { key: "normal", name: s("Normal Speed"), train: vec![], action_d_of: None, labels: None },
            Row {
                key: "demo-d2",
                name: s("Demo-D ×2"),
                train: vec![s("--uniform"), s("2")],
                action_d_of: None,
                labels: None,
            },
            Row {
                key: "demo-d4",
                name: s("Demo-D ×4"),
                train: vec![s("--uniform"), s("4")],
                action_d_of: None,
                labels: None,
            },
            Row {
                key: "sail",
                name: s("SAIL"),
                train: vec![s("--labels"), p(&sail), s("--rates"), rates_arg.clone()],
                action_d_of: None,
                labels: Some(sail.clone()),
            },
        ];
        if let Some(endpoint) = args.endpoint.as_ref().filter(|_| wants("vlm")) {
            // The VLM watches videos: the same demos recorded again with the cameras, for it alone.
            let videos = dir.join("videos");
            let filmed = videos.join(volt_datasets::sim_dir::SIM_FILE);
            if !fresh(&filmed, &[&recorded]) {
                record(&videos, true, out, err)?;
            }
            same_episodes(&recorded, &filmed)?;
            let vlm = labels_dir.join("vlm");
            if !labelled(&vlm, &[&recorded, &filmed]) {
                let mut call = vec![
                    s("label"),
                    p(&videos),
                    s("--method"),
                    s("volt"),
                    s("--endpoint"),
                    endpoint.clone(),
                    s("--out"),
                    p(&vlm),
                    s("--force"),
                ];
                if let Some(model) = &args.model {
                    call.extend([s("--model"), model.clone()]);
                }
                step(runner, &call, out, err)?;
            }
            rows.push(Row {
                key: "vlm",
                name: s("VOLT (VLM)"),
                train: vec![s("--labels"), p(&vlm), s("--rates"), rates_arg.clone()],
                action_d_of: None,
                labels: Some(vlm),
            });
        }
        rows.push(Row {
            key: "gt",
            name: s("VOLT (GT phases)"),
            train: vec![s("--labels"), p(&truth), s("--rates"), rates_arg.clone()],
            action_d_of: None,
            labels: Some(truth.clone()),
        });

        // VOLT xLarge: the ground-truth labels at the highest rates whose replay still succeeds
        // as often as the recording (within one demo). Replays newer than the demos are reused.
        let replay =
            |plan: &[String], name: &str, out: &mut dyn Write, err: &mut dyn Write| -> Result<usize, BenchError> {
                let report = dir.join("replays").join(format!("{name}.json"));
                if !fresh(&report, &[&recorded]) {
                    let mut call = vec![s("sim"), s("replay"), p(&demos), s("--report"), p(&report)];
                    call.extend(plan.iter().cloned());
                    step(runner, &call, out, err)?;
                }
                Ok(replay_summary(&report)?.0)
            };
        let mut xlarge = rates_arg.clone();
        if wants("xlarge") {
            let as_recorded = replay(&[], "x1", out, err)?;
            for (k, factor) in [1.5, 2.0, 3.0].into_iter().enumerate() {
                let candidate =
                    Rates { speed_up: rates.speed_up * factor, maintain_speed: rates.maintain_speed * factor }
                        .to_string();
                let plan = [s("--labels"), p(&truth), s("--rates"), candidate.clone()];
                if replay(&plan, &format!("xlarge{k}"), out, err)? + 1 >= as_recorded {
                    xlarge = candidate;
                } else {
                    break;
                }
            }
        }
        rows.push(Row {
            key: "xlarge",
            name: format!("VOLT xLarge ({})", xlarge.replace("speed-up=", "×").replace(",maintain-speed=", "/×")),
            train: vec![s("--labels"), p(&truth), s("--rates"), xlarge],
            action_d_of: None,
            labels: None,
        });
        let demospeedup = labels_dir.join("demospeedup");
        rows.push(Row {
            key: "demospeedup",
            name: s("DemoSpeedup"),
            train: vec![s("--labels"), p(&demospeedup), s("--rates"), rates_arg.clone()],
            action_d_of: None,
            labels: Some(demospeedup.clone()),
        });
        rows.push(Row {
            key: "action-d2",
            name: s("Action-D ×2"),
            train: vec![],
            action_d_of: Some((s("Normal Speed"), 2)),
            labels: None,
        });
        rows.push(Row {
            key: "action-d4",
            name: s("Action-D ×4"),
            train: vec![],
            action_d_of: Some((s("Normal Speed"), 4)),
            labels: None,
        });
        rows.retain(|row| wants(row.key));

        let policy_path = |row: &str, seed: usize| {
            dir.join("runs").join(format!("{}-seed{seed}", row.replace([' ', '(', ')', '/', '×'], "_")))
        };
        // Every policy this task still needs, trained --jobs at a time. A policy (or its
        // checkpoint) is reused while it is newer than the demos and the labels it trains on and
        // was planned with this preset and these steps; an older one is trained again from the
        // start.
        let (cpu_steps, cpu_action_space) = cpu_training(task);
        let steps = args.steps.or((args.preset == "cpu").then_some(cpu_steps));
        let training = |row: &Row, seed: usize| -> Option<Job> {
            let run = policy_path(&row.name, seed);
            let onnx = run.join("policy.onnx");
            let labels = row.train.iter().position(|a| a == "--labels").map(|i| PathBuf::from(&row.train[i + 1]));
            let label_report = labels.map(|dir| dir.join(LABEL_REPORT));
            let inputs: Vec<&Path> =
                [Some(recorded.as_path()), label_report.as_deref()].into_iter().flatten().collect();
            // The steps the run was planned for, when it was planned with this preset: a finished
            // run is reused at as many steps as asked, a checkpoint resumed towards as many or more.
            let planned = planned_training(&run).filter(|(preset, _)| *preset == args.preset).map(|(_, total)| total);
            let reusable = planned.is_some_and(|total| steps.is_none_or(|s| total == s));
            let resumable = planned.is_some_and(|total| steps.is_none_or(|s| total <= s));
            if row.action_d_of.is_some() || reusable && fresh(&onnx, &inputs) {
                return None;
            }
            let mut call = vec![
                s("train"),
                p(&demos),
                s("--out"),
                p(&run),
                s("--preset"),
                args.preset.clone(),
                s("--seed"),
                seed.to_string(),
                s("--object-poses"),
                s("--hand-pose"),
                s("--cameras"),
                s("none"),
                s("--device"),
                args.device.clone(),
                s("--quiet"),
            ];
            if let Some(steps) = steps {
                call.extend([s("--steps"), steps.to_string()]);
            }
            if args.preset == "cpu" {
                call.extend([s("--action-space"), s(cpu_action_space.name())]);
            }
            if resumable && fresh(&run.join("checkpoints/state.json"), &inputs) {
                call.push(s("--resume"));
            }
            call.extend(row.train.iter().cloned());
            let export = vec![s("export"), p(&run), s("--onnx"), p(&onnx)];
            let calls = [call, export].map(|args| Call { args, stdout: None });
            Some(Job { log: run.join("volt.log"), calls: calls.into() })
        };
        let jobs_of = |pick: &dyn Fn(&Row) -> bool| -> Vec<Job> {
            rows.iter()
                .filter(|row| pick(row))
                .flat_map(|row| (0..args.seeds).filter_map(|seed| training(row, seed)))
                .collect()
        };
        // DemoSpeedup's proxy: the first Normal Speed policy, queried every 4th step. When it
        // is already trained, DemoSpeedup's policies train beside the others.
        let proxy = policy_path("Normal Speed", 0).join("policy.onnx");
        let proxy_trained = rows.iter().filter(|row| row.key == "normal").all(|row| training(row, 0).is_none());
        if !proxy_trained {
            run_jobs(jobs_of(&|row| row.key != "demospeedup"), args.jobs, out)?;
        }
        if wants("demospeedup") && !labelled(&demospeedup, &[&recorded, &proxy]) {
            step(
                runner,
                &[
                    s("label"),
                    p(&demos),
                    s("--method"),
                    s("demospeedup"),
                    s("--policy"),
                    p(&proxy),
                    s("--query-every"),
                    s("4"),
                    s("--onnxruntime"),
                    p(&library),
                    s("--out"),
                    p(&demospeedup),
                    s("--force"),
                ],
                out,
                err,
            )?;
        }
        run_jobs(jobs_of(&|row| proxy_trained || row.key == "demospeedup"), args.jobs, out)?;

        // Every row's rollouts, --jobs policies at a time: with several smoothing widths, first
        // each one on the validation scenes, then the evaluation at the width each policy chose.
        let evaluated = |row: &Row, seed: usize| match &row.action_d_of {
            Some((of, n)) => (policy_path(of, seed), *n),
            None => (policy_path(&row.name, seed), 1),
        };
        let policies: Vec<(usize, usize)> =
            (0..rows.len()).flat_map(|r| (0..args.seeds).map(move |seed| (r, seed))).collect();
        let validation_batch = |row: &Row, seed: usize, smooth_sigma: f64| {
            let (run, action_d) = evaluated(row, seed);
            (run, Rollouts { scenes: Scenes::Validation, smooth_sigma, action_d })
        };
        if tuning {
            let rows = &rows;
            let validations = policies
                .iter()
                .flat_map(|&(r, seed)| {
                    args.smooth_sigma.iter().map(move |&sigma| validation_batch(&rows[r], seed, sigma))
                })
                .filter_map(|(run, batch)| rollouts_job(&run, task, args, batch, &library))
                .collect();
            run_jobs(validations, args.jobs, out)?;
        }
        // The width each policy is evaluated at, by row and seed, and what chose it.
        let mut chosen = vec![Vec::new(); rows.len()];
        let mut validation_report = vec![Vec::new(); rows.len()];
        for &(r, seed) in &policies {
            if !tuning {
                chosen[r].push(args.smooth_sigma[0]);
                continue;
            }
            let mut validated = Vec::new();
            for &sigma in &args.smooth_sigma {
                let (run, batch) = validation_batch(&rows[r], seed, sigma);
                validated.push((sigma, read_evaluation(&rollouts_file(&run, args, batch))?));
            }
            let sigma = choose_smoothing(&validated);
            let _ = writeln!(
                out,
                "{} (seed {seed}) on the validation scenes: {}; evaluated at σ {sigma}",
                rows[r].name,
                validated
                    .iter()
                    .map(|(sigma, e)| format!("σ {sigma} {}/{}", e.successes, e.rollouts))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            validation_report[r].push(json!({
                "seed": seed,
                "chosen_smooth_sigma": sigma,
                "candidates": validated.iter().map(|(sigma, e)| json!({
                    "smooth_sigma": sigma, "successes": e.successes, "rollouts": e.rollouts,
                    "completion_time_s": mean_se(&e.times_s).0,
                })).collect::<Vec<_>>(),
            }));
            if let Some(lead) = lead_within_chance(&validated) {
                let n = args.validation_rollouts;
                let _ = writeln!(
                    out,
                    "  (the best width leads the next by {lead} of {n} validation scenes, within chance: --validation-rollouts {} would tell the widths apart better)",
                    2 * n
                );
            }
            chosen[r].push(sigma);
        }
        let evaluation_batch = |r: usize, seed: usize| {
            let (run, action_d) = evaluated(&rows[r], seed);
            (run, Rollouts { scenes: Scenes::Evaluation, smooth_sigma: chosen[r][seed], action_d })
        };
        let evaluations = policies
            .iter()
            .map(|&(r, seed)| evaluation_batch(r, seed))
            .filter_map(|(run, batch)| rollouts_job(&run, task, args, batch, &library))
            .collect();
        run_jobs(evaluations, args.jobs, out)?;

        let mut table = Vec::new();
        let mut normal_times: Vec<f64> = Vec::new();
        // Normal Speed's successes and rollouts over all its seeds.
        let mut normal_counts = (0, 0);
        for (r, row) in rows.iter().enumerate() {
            let mut per_seed = Vec::new();
            for seed in 0..args.seeds {
                let (run, batch) = evaluation_batch(r, seed);
                let evaluation = read_evaluation(&rollouts_file(&run, args, batch))?;
                let _ = writeln!(
                    out,
                    "{} (seed {seed}): {}/{} successes",
                    row.name, evaluation.successes, evaluation.rollouts
                );
                per_seed.push(evaluation);
            }
            let rates: Vec<f64> = per_seed.iter().map(|e| e.successes as f64 / e.rollouts.max(1) as f64).collect();
            let times: Vec<f64> = per_seed.iter().flat_map(|e| e.times_s.iter().copied()).collect();
            let (success, success_se) = mean_se(&rates);
            let (time, time_se) = mean_se(&times);
            if row.key == "normal" {
                normal_times = times.clone();
                normal_counts = per_seed.iter().fold((0, 0), |(k, n), e| (k + e.successes, n + e.rollouts));
            }
            let test = if row.key == "normal" { None } else { anova(&normal_times, &times) };
            let agreement = match &row.labels {
                Some(dir) if dir != &truth => Some(agreement(dir, &truth, err)?),
                Some(_) => Some((1.0, 1.0)),
                None => None,
            };
            table.push(json!({
                "row": row.name,
                "success": success, "success_se": success_se,
                "completion_time_s": time, "completion_time_se": time_se,
                "speedup_vs_normal": if normal_times.is_empty() { Value::Null } else { json!(mean_se(&normal_times).0 / time) },
                "anova_f": test.map(|t| t.0), "anova_p": test.map(|t| t.1),
                "frame_accuracy": agreement.map(|a| a.0), "iou_maintain": agreement.map(|a| a.1),
                "successes": per_seed.iter().map(|e| e.successes).sum::<usize>(),
                "rollouts": per_seed.iter().map(|e| e.rollouts).sum::<usize>(),
                "smooth_sigma": chosen[r],
                "validation": validation_report[r],
                "failures": count_failures(&per_seed.iter().flat_map(|e| e.failures.iter().cloned()).collect::<Vec<_>>())
                    .into_iter()
                    .map(|(cause, n)| json!({"cause": cause, "rollouts": n}))
                    .collect::<Vec<_>>(),
            }));
        }
        let meaningful = clears_the_bar(normal_counts.0, normal_counts.1);
        md.push_str(&format!("## {}\n\n", task.name()));
        // What the policies were trained with, as their runs record it (reused runs included).
        let mut trainings = std::collections::BTreeSet::new();
        for row in rows.iter().filter(|row| row.action_d_of.is_none()) {
            for seed in 0..args.seeds {
                let spec = volt_policy::train::read_spec(&policy_path(&row.name, seed))?;
                let targets = match spec.action_space {
                    ActionSpace::Joints => "joint",
                    ActionSpace::Cartesian => "Cartesian (the hand's pose)",
                };
                trainings.insert(format!("{} optimiser steps, {targets} targets", spec.total_steps));
            }
        }
        let trainings: Vec<String> = trainings.into_iter().collect();
        md.push_str(&format!("{demo_count} demos. Each policy: {}.\n\n", trainings.join("; or ")));
        if !meaningful {
            md.push_str(&format!(
                "**Not meaningful:** Normal Speed succeeds in {} of {} rollouts (under 70 %), so this task's comparison is not a result; the rows are printed for diagnosis only.\n\n",
                normal_counts.0, normal_counts.1
            ));
        }
        md.push_str(&table_markdown(&table, tuning, args.seeds));
        let figure = figure(root, task, &table)?;
        md.push_str(&format!("![{}]({})\n\n", task.name(), figure.file_name().unwrap().to_string_lossy()));
        report_tasks.push(json!({"task": task.name(), "meaningful": meaningful, "rows": table, "figure": p(&figure)}));
    }
    write_atomic(&root.join("report.md"), md.as_bytes())?;
    write_json_atomic(&root.join("report.json"), &json!({"preset": args.preset, "tasks": report_tasks}))?;
    let _ = writeln!(out, "\n{md}\nreport: {}", root.join("report.md").display());
    Ok(())
}
