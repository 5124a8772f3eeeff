//! The paper's comparison (`volt bench policies`) in simulation, every step a `volt` command
//! printed as it runs. Per task: scripted demos; labels from SAIL, the ground-truth phases
//! (what a perfect VLM would give), the VLM (with --endpoint) and DemoSpeedup (its proxy is the
//! Normal Speed policy); policies trained on Normal Speed, Demo-D ×2 and ×4, each labelling at
//! the paper's rates, the ground truth with only its speed-up frames downsampled (×2, ×4), and
//! "VOLT xLarge" (ground-truth labels at the highest rates of a ladder whose open-loop replay
//! still succeeds as often as ×1), the ground truth at rates tuned in closed loop (a policy per
//! candidate rate, the fastest near the best on validation scenes); Action-D ×2 and ×4 on the
//! Normal Speed policy at execution time (from the window's start, and from a_1 as the paper
//! writes it). Each (row, training
//! seed) is rolled out on seeded scenes and written as a committed cell ([`crate::cells`]); the
//! tables come from the cells ([`crate::table`]): success rate and completion time (mean ±
//! standard error), the ANOVA and Fisher's exact test against Normal Speed, each labeller's
//! agreement with the ground truth; a table, JSON and a PNG figure. Normal Speed under 70 %
//! success makes a task's comparison not meaningful.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};
use volt_core::resample::Rates;
use volt_policy::deploy::ActionDStart;

use crate::cells::{
    cell_rollouts, config_hash, is_current, labels_digest, run_config, sha256_of, task_cells, volt_commit, Cell,
    CellTraining, CELL_FORMAT,
};
use crate::jobs::{fresh, run_jobs, Call, Job};
use crate::report::{figure, intro, short_rates, success_time_figure, table_markdown};
use crate::rollouts::*;
use crate::rows::{selected_rows, task_training, Row, ROW_KEYS};
use crate::stats::*;
use crate::steps::{agreement, path as p, planned_training, replay_summary, s, same_episodes, step, Runner};
use crate::table::{row_cells, task_table, RowCells};
use crate::{BenchError, BenchSpec};
use std::collections::{BTreeMap, BTreeSet};
use volt_datasets::labels_input::LABEL_REPORT;
use volt_files::output::{write_atomic, write_json_atomic};

/// The seed of each task's first demo: demos are recorded from it on.
pub const FIRST_DEMO_SEED: u64 = 1000;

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
    let candidates = executions(args);
    let tuning = candidates.len() > 1;
    let wanted = selected_rows(args.rows.as_deref())?;
    let wants = |key: &str| wanted.contains(&key);
    if (tuning || wants("tuned")) && args.validation_rollouts == 0 {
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
    for task in tasks {
        let dir = root.join(task.name());
        let demos = dir.join("demos");
        for sub in ["replays", "labels", "runs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| BenchError::file(&dir, e))?;
        }
        // The task's demos (seeds from 1000 on): without cameras for the policies, which see none.
        let record = |into: &Path, cameras: bool, out: &mut dyn Write, err: &mut dyn Write| {
            let mut call = vec![s("sim"), s("demos"), s("--task"), s(task.name()), s("--n"), args.demos.to_string()];
            call.extend([s("--seed"), FIRST_DEMO_SEED.to_string(), s("--out"), p(into), s("--force")]);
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
            Row {
                key: "normal",
                name: s("Normal Speed"),
                train: vec![],
                action_d_of: None,
                labels: None,
                candidates: vec![],
            },
            Row {
                key: "demo-d2",
                name: s("Demo-D ×2"),
                train: vec![s("--uniform"), s("2")],
                action_d_of: None,
                labels: None,
                candidates: vec![],
            },
            Row {
                key: "demo-d4",
                name: s("Demo-D ×4"),
                train: vec![s("--uniform"), s("4")],
                action_d_of: None,
                labels: None,
                candidates: vec![],
            },
            Row {
                key: "sail",
                name: s("SAIL"),
                train: vec![s("--labels"), p(&sail), s("--rates"), rates_arg.clone()],
                action_d_of: None,
                labels: Some(sail.clone()),
                candidates: vec![],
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
                candidates: vec![],
            });
        }
        rows.push(Row {
            key: "gt",
            name: s("VOLT (GT phases)"),
            train: vec![s("--labels"), p(&truth), s("--rates"), rates_arg.clone()],
            action_d_of: None,
            labels: Some(truth.clone()),
            candidates: vec![],
        });
        // Section 4's "VOLT ×2/×4": only the speed-up frames downsampled, maintain-speed kept whole.
        for (key, name, n) in [("volt-x2", "VOLT ×2 (speed-up only)", 2), ("volt-x4", "VOLT ×4 (speed-up only)", 4)] {
            rows.push(Row {
                key,
                name: s(name),
                train: vec![s("--labels"), p(&truth), s("--rates"), format!("speed-up={n},maintain-speed=1")],
                action_d_of: None,
                labels: None,
                candidates: vec![],
            });
        }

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
            name: format!("VOLT xLarge ({})", short_rates(&xlarge)),
            train: vec![s("--labels"), p(&truth), s("--rates"), xlarge],
            action_d_of: None,
            labels: None,
            candidates: vec![],
        });
        // Beyond the paper: the ground-truth labels at rates tuned in closed loop. The candidates
        // are the paper's rates and their speed-up rate raised ×1.5 and ×2 (maintain-speed kept
        // where it is: precision is where speed costs success), each while its open-loop replay
        // succeeds as often as the recording (within one demo). A policy is trained on each; the
        // validation scenes choose among them ([`choose_fastest_within`]).
        if wants("tuned") {
            let as_recorded = replay(&[], "x1", out, err)?;
            let at = |rates: &str| vec![s("--labels"), p(&truth), s("--rates"), rates.to_string()];
            // The paper's rates: the ground-truth row's own policy.
            let mut candidates = vec![Row {
                key: "tuned",
                name: s("VOLT (GT phases)"),
                train: at(&rates_arg),
                action_d_of: None,
                labels: Some(truth.clone()),
                candidates: vec![],
            }];
            for factor in TUNED_SPEED_UP_FACTORS {
                let faster = Rates { speed_up: rates.speed_up * factor, ..rates }.to_string();
                let name = format!("tuned-speed-up{}", rates.speed_up * factor);
                if replay(&at(&faster), &name, out, err)? + 1 < as_recorded {
                    break;
                }
                candidates.push(Row {
                    key: "tuned",
                    name: format!("VOLT (GT phases) {}", short_rates(&faster)),
                    train: at(&faster),
                    action_d_of: None,
                    labels: Some(truth.clone()),
                    candidates: vec![],
                });
            }
            rows.push(Row {
                key: "tuned",
                name: s("VOLT (rates tuned in closed loop)"),
                train: vec![],
                action_d_of: None,
                labels: Some(truth.clone()),
                candidates,
            });
        }
        let demospeedup = labels_dir.join("demospeedup");
        rows.push(Row {
            key: "demospeedup",
            name: s("DemoSpeedup"),
            train: vec![s("--labels"), p(&demospeedup), s("--rates"), rates_arg.clone()],
            action_d_of: None,
            labels: Some(demospeedup.clone()),
            candidates: vec![],
        });
        // Action-D on the Normal Speed policies: every n-th action from the window's start, and
        // a_1, a_{1+n}, … from the observation step's action as the paper writes it.
        for (key, name, n, start) in [
            ("action-d2", "Action-D ×2", 2, ActionDStart::Window),
            ("action-d4", "Action-D ×4", 4, ActionDStart::Window),
            ("action-d2-a1", "Action-D ×2 (a₁, a₁₊ₙ, …)", 2, ActionDStart::Current),
            ("action-d4-a1", "Action-D ×4 (a₁, a₁₊ₙ, …)", 4, ActionDStart::Current),
        ] {
            rows.push(Row {
                key,
                name: s(name),
                train: vec![],
                action_d_of: Some((s("Normal Speed"), n, start)),
                labels: None,
                candidates: vec![],
            });
        }
        rows.retain(|row| wants(row.key));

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

        let policy_path = |row: &str, seed: usize| {
            dir.join("runs").join(format!("{}-seed{seed}", row.replace([' ', '(', ')', '/', '×'], "_")))
        };
        // Every policy this task still needs, trained --jobs at a time. A policy (or its
        // checkpoint) is reused while it is newer than the demos and the labels it trains on and
        // was planned with this preset and these steps; an older one is trained again from the
        // start.
        let (steps, action_space) = task_training(args, task);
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
            if row.action_d_of.is_some() || !policy_needed(row, seed) || reusable && fresh(&onnx, &inputs) {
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
                s("--json"),
            ];
            if let Some(steps) = steps {
                call.extend([s("--steps"), steps.to_string()]);
            }
            if let Some(action_space) = action_space {
                call.extend([s("--action-space"), s(action_space.name())]);
            }
            if resumable && fresh(&run.join("checkpoints/state.json"), &inputs) {
                call.push(s("--resume"));
            }
            call.extend(row.train.iter().cloned());
            let export = vec![s("export"), p(&run), s("--onnx"), p(&onnx)];
            let calls =
                [Call { args: call, stdout: Some(run.join(TRAIN_REPORT)) }, Call { args: export, stdout: None }];
            Some(Job { log: run.join("volt.log"), calls: calls.into() })
        };
        let jobs_of = |pick: &dyn Fn(&Row) -> bool| -> Vec<Job> {
            rows.iter()
                .filter(|row| pick(row))
                .flat_map(trained_rows)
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
        if wants("demospeedup") && !all_done("demospeedup") && !labelled(&demospeedup, &[&recorded, &proxy]) {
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

        // Every row's rollouts, --jobs policies at a time: with several executions (smoothing
        // widths, guidance weights), first each one on the validation scenes, then the
        // evaluation at the one each policy chose.
        let evaluated = |row: &Row, seed: usize| match &row.action_d_of {
            Some((of, n, start)) => (policy_path(of, seed), (*n, *start)),
            None => (policy_path(&row.name, seed), (1, ActionDStart::Window)),
        };
        let policies: Vec<(usize, usize)> = (0..rows.len())
            .flat_map(|r| (0..args.seeds).map(move |seed| (r, seed)))
            .filter(|&(r, seed)| !done.contains(&(rows[r].key, seed)))
            .collect();
        // Action-D's thinned chunks run unguided (EAG needs the previous chunk's actions at the
        // policy's own rate): its rows compare the widths at the first weight listed alone, and
        // with one width choose nothing.
        let row_candidates = |row: &Row| -> Vec<Execution> {
            let first_weight = candidates[0].guidance;
            candidates.iter().copied().filter(|e| row.action_d_of.is_none() || e.guidance == first_weight).collect()
        };
        let validation_batch = |row: &Row, seed: usize, execution: Execution| {
            let (run, (action_d, action_d_start)) = evaluated(row, seed);
            (
                run,
                Rollouts {
                    scenes: Scenes::Validation,
                    max_steps: args.max_steps(task),
                    execution,
                    action_d,
                    action_d_start,
                },
            )
        };
        // A tuned row validates each candidate's policy, even at one execution.
        let validations = {
            let rows = &rows;
            policies
                .iter()
                .flat_map(|&(r, seed)| {
                    trained_rows(&rows[r]).flat_map(move |row| {
                        let executions = row_candidates(row);
                        let validated = executions.len() > 1 || !rows[r].candidates.is_empty();
                        let executions = if validated { executions } else { vec![] };
                        executions.into_iter().map(move |execution| validation_batch(row, seed, execution))
                    })
                })
                .filter_map(|(run, batch)| rollouts_job(&run, task, args, batch, &library))
                .collect()
        };
        run_jobs(validations, args.jobs, out)?;
        // The execution each policy is evaluated at, by row and seed, what chose it, and the
        // candidate a tuned row chose.
        let mut chosen = BTreeMap::new();
        let mut chosen_candidate: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        let mut validation_report = BTreeMap::new();
        // One policy's validation rollouts at each of its executions, and the one it chose.
        let validate = |row: &Row, seed: usize| -> Result<(Vec<(Execution, Evaluated)>, Execution), BenchError> {
            let mut validated = Vec::new();
            for execution in row_candidates(row) {
                let (run, batch) = validation_batch(row, seed, execution);
                validated.push((execution, read_evaluation(&rollouts_file(&run, args, batch))?));
            }
            let execution = choose_setting(&validated);
            Ok((validated, execution))
        };
        let listed = |validated: &[(Execution, Evaluated)]| -> Value {
            json!(validated
                .iter()
                .map(|(execution, e)| json!({
                    "smooth_sigma": execution.smooth_sigma, "guidance": execution.guidance,
                    "successes": e.successes, "rollouts": e.rollouts,
                    "completion_time_s": mean_se(&e.times_s).0,
                }))
                .collect::<Vec<_>>())
        };
        for &(r, seed) in &policies {
            let row = &rows[r];
            if !row.candidates.is_empty() {
                // Each candidate at its own best execution, then the fastest near the best.
                let mut tried = Vec::new();
                for candidate in &row.candidates {
                    let (validated, execution) = validate(candidate, seed)?;
                    let best = validated.iter().position(|(e, _)| *e == execution).unwrap_or(0);
                    tried.push((short_rates(rates_of(candidate)), validated, best));
                }
                let bests: Vec<Evaluated> =
                    tried.iter().map(|(_, validated, best)| validated[*best].1.clone()).collect();
                let k = choose_fastest_within(&bests, TUNED_TOLERANCE);
                let execution = tried[k].1[tried[k].2].0;
                let _ = writeln!(
                    out,
                    "{} (seed {seed}) on the validation scenes: {}; evaluated at {} {}",
                    row.name,
                    tried
                        .iter()
                        .map(|(rates, validated, best)| {
                            let (execution, e) = &validated[*best];
                            format!("{rates} at {} {}/{}", execution.label(args), e.successes, e.rollouts)
                        })
                        .collect::<Vec<_>>()
                        .join(", "),
                    tried[k].0,
                    execution.label(args)
                );
                validation_report.insert(
                    (r, seed),
                    json!({
                        "chosen_rates": rates_of(&row.candidates[k]),
                        "chosen_smooth_sigma": execution.smooth_sigma,
                        "chosen_guidance": execution.guidance,
                        "tolerance": TUNED_TOLERANCE,
                        "rate_candidates": row.candidates.iter().zip(&tried).map(|(candidate, (_, validated, best))| json!({
                            "rates": rates_of(candidate),
                            "chosen_smooth_sigma": validated[*best].0.smooth_sigma,
                            "chosen_guidance": validated[*best].0.guidance,
                            "candidates": listed(validated),
                        })).collect::<Vec<_>>(),
                    }),
                );
                chosen.insert((r, seed), execution);
                chosen_candidate.insert((r, seed), k);
                continue;
            }
            let executions = row_candidates(row);
            if executions.len() == 1 {
                chosen.insert((r, seed), executions[0]);
                validation_report.insert((r, seed), Value::Null);
                continue;
            }
            let (validated, execution) = validate(row, seed)?;
            let _ = writeln!(
                out,
                "{} (seed {seed}) on the validation scenes: {}; evaluated at {}",
                row.name,
                validated
                    .iter()
                    .map(|(execution, e)| format!("{} {}/{}", execution.label(args), e.successes, e.rollouts))
                    .collect::<Vec<_>>()
                    .join(", "),
                execution.label(args)
            );
            validation_report.insert(
                (r, seed),
                json!({
                    "chosen_smooth_sigma": execution.smooth_sigma,
                    "chosen_guidance": execution.guidance,
                    "candidates": listed(&validated),
                }),
            );
            if let Some(lead) = lead_within_chance(&validated) {
                let n = args.validation_rollouts;
                let _ = writeln!(
                    out,
                    "  (the best leads the next by {lead} of {n} validation scenes, within chance: --validation-rollouts {} would tell them apart better)",
                    2 * n
                );
            }
            chosen.insert((r, seed), execution);
        }
        // The row whose policy a (row, seed) is evaluated with: its own, or a tuned row's choice.
        let policy_row =
            |r: usize, seed: usize| chosen_candidate.get(&(r, seed)).map_or(&rows[r], |&k| &rows[r].candidates[k]);
        let evaluation_batch = |r: usize, seed: usize| {
            let (run, (action_d, action_d_start)) = evaluated(policy_row(r, seed), seed);
            let execution = chosen[&(r, seed)];
            (
                run,
                Rollouts {
                    scenes: Scenes::Evaluation,
                    max_steps: args.max_steps(task),
                    execution,
                    action_d,
                    action_d_start,
                },
            )
        };
        let evaluations = policies
            .iter()
            .map(|&(r, seed)| evaluation_batch(r, seed))
            .filter_map(|(run, batch)| rollouts_job(&run, task, args, batch, &library))
            .collect();
        run_jobs(evaluations, args.jobs, out)?;

        // Every policy just evaluated becomes its cell.
        for &(r, seed) in &policies {
            let row = &rows[r];
            let (run, batch) = evaluation_batch(r, seed);
            let file = rollouts_file(&run, args, batch);
            let report = volt_files::output::read_json(&file)?;
            let rollouts = cell_rollouts(report.as_array().map(Vec::as_slice).unwrap_or_default());
            let labels_dir = row.labels.clone().or_else(|| train_labels(row));
            let labels_agreement = match &row.labels {
                Some(dir) if dir != &truth => Some(agreement(dir, &truth, err)?),
                Some(_) => Some((1.0, 1.0)),
                None => None,
            };
            let (hash, config) = hashes[row.key].clone();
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
                training: cell_training(args, policy_row(r, seed), &run, &demos, labels_dir.as_deref())?,
                labels_agreement,
                smooth_sigma: chosen[&(r, seed)].smooth_sigma,
                guidance: chosen[&(r, seed)].guidance,
                validation: validation_report.remove(&(r, seed)).unwrap_or(Value::Null),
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
        report_tasks.push(render_task(args, task, &table_rows, Some(demo_count), &mut md, out)?);
    }
    write_atomic(&root.join("report.md"), md.as_bytes())?;
    write_json_atomic(&root.join("report.json"), &json!({"preset": args.preset, "tasks": report_tasks}))?;
    let _ = writeln!(out, "\n{md}\nreport: {}", root.join("report.md").display());
    Ok(())
}

/// The run's training report (`volt train --json`), in its directory.
const TRAIN_REPORT: &str = "train.json";

/// How far below the most validation successes a tuned row's faster candidate may fall, as a
/// share of the validation rollouts: the 10 points within which the goal counts
/// success as kept.
pub const TUNED_TOLERANCE: f64 = 0.1;

/// The factors a tuned row raises the paper's speed-up rate by, after the paper's rates
/// themselves (maintain-speed stays at the paper's rate).
pub const TUNED_SPEED_UP_FACTORS: [f64; 2] = [1.5, 2.0];

/// The policies a row trains and validates: its own, or each of a tuned row's candidates.
fn trained_rows(row: &Row) -> std::slice::Iter<'_, Row> {
    if row.candidates.is_empty() {
        std::slice::from_ref(row).iter()
    } else {
        row.candidates.iter()
    }
}

/// The `--rates` a row trains at (`speed-up=4,maintain-speed=2`), "" for none.
fn rates_of(row: &Row) -> &str {
    row.train.iter().position(|a| a == "--rates").and_then(|i| row.train.get(i + 1)).map_or("", String::as_str)
}

/// The labels directory a row trains on (`--labels DIR`), if any.
fn train_labels(row: &Row) -> Option<PathBuf> {
    row.train.iter().position(|a| a == "--labels").map(|i| PathBuf::from(&row.train[i + 1]))
}

/// What makes a row's cells what they are, beside the run's settings: the task, the row, its
/// resampling (a labels directory by its name) and the digest of the labels it trains on
/// (DemoSpeedup's follow from its proxy, the Normal Speed policy; the VLM's from the model);
/// for a tuned row its candidates' resampling, the validation scenes and the tolerance that
/// choose among them.
fn row_config(
    task: volt_core::sim::tasks::TaskKind,
    row: &Row,
    args: &BenchSpec,
    err: &mut dyn Write,
) -> Result<Value, BenchError> {
    let resampling = |row: &Row| -> Vec<String> {
        row.train
            .iter()
            .map(|a| match Path::new(a).file_name() {
                Some(name) if a.contains(std::path::MAIN_SEPARATOR) => name.to_string_lossy().to_string(),
                _ => a.clone(),
            })
            .collect()
    };
    let trained_labels = train_labels(row).or_else(|| row.candidates.first().and_then(train_labels));
    let labels = match trained_labels {
        Some(dir) if row.key != "demospeedup" && dir.is_dir() => Some(labels_digest(&dir, err)?),
        _ => None,
    };
    let mut config = json!({
        "task": task.name(), "key": row.key, "name": row.name, "resampling": resampling(row),
        "action_d": row.action_d_of.as_ref().map(|(_, n, _)| n), "labels_digest": labels,
    });
    // Action-D from a_1 says so; from the window's start (the first Action-D rows) it says nothing.
    if let Some((_, _, start @ ActionDStart::Current)) = &row.action_d_of {
        config["action_d_start"] = json!(start);
    }
    if !row.candidates.is_empty() {
        config["candidates"] = json!(row.candidates.iter().map(resampling).collect::<Vec<_>>());
        config["validation_rollouts"] = json!(args.validation_rollouts);
        config["tolerance"] = json!(TUNED_TOLERANCE);
    }
    Ok(config)
}

/// The training facts of a cell: the run's spec and report, the hashes of its model and data.
fn cell_training(
    args: &BenchSpec,
    row: &Row,
    run: &Path,
    demos: &Path,
    labels: Option<&Path>,
) -> Result<CellTraining, BenchError> {
    let spec = volt_policy::train::read_spec(run)?;
    let report = volt_files::output::read_json(&run.join(TRAIN_REPORT)).ok();
    Ok(CellTraining {
        preset: args.preset.clone(),
        steps: spec.total_steps,
        action_space: spec.action_space.name().to_string(),
        backend: report.as_ref().and_then(|r| r["backend"].as_str()).unwrap_or("unknown").to_string(),
        time_s: report.as_ref().and_then(|r| r["seconds"].as_f64()),
        resampling: json!(row.train.iter().map(|a| a.to_string()).collect::<Vec<_>>()),
        checkpoint_sha256: sha256_of(&run.join(volt_policy::train::FINAL_MODEL))?,
        policy_sha256: sha256_of(&run.join("policy.onnx"))?,
        dataset_sha256: sha256_of(demos)?,
        labels_sha256: labels.filter(|dir| dir.is_dir()).map(sha256_of).transpose()?,
    })
}

/// One task's part of the report from its rows' cells: the table (printed, and in `md`), the
/// figure; the task's `report.json` entry.
fn render_task(
    args: &BenchSpec,
    task: volt_core::sim::tasks::TaskKind,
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
        let keys: Vec<&str> = ROW_KEYS.iter().copied().filter(|key| wanted.contains(key)).collect();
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
