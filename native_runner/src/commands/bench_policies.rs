//! `volt bench policies`: the paper's comparison in simulation, every step a `volt` command
//! printed as it runs. Per task: scripted demos; labels from SAIL, the ground-truth phases
//! (what a perfect VLM would give), the VLM (with --endpoint) and DemoSpeedup (its proxy is the
//! Normal Speed policy); policies trained on Normal Speed, Demo-D ×2 and ×4, each labelling at
//! the paper's rates, and "VOLT xLarge" (ground-truth labels at the highest rates of a ladder
//! whose open-loop replay still succeeds as often as ×1); Action-D ×2 and ×4 on the Normal
//! Speed policy at execution time. Each row: several training seeds, seeded rollouts each;
//! success rate and completion time (mean ± standard error), a one-way ANOVA of completion
//! times against Normal Speed, each labeller's agreement with the ground truth; a table, JSON
//! and a PNG figure. Normal Speed under 70 % success makes a task's comparison not meaningful.

use std::collections::VecDeque;
use std::path::PathBuf;

use serde_json::Value;
use statrs::distribution::{ContinuousCDF, FisherSnedecor};
use volt_core::sim::tasks::TaskKind;

use super::demo::{agreement, path as p, replay_summary, s, step};
use super::deploy::TRACKING_STOP_FAILURE;
use super::label::LABEL_REPORT;
use super::prelude::*;
use crate::policy::ActionSpace;

/// How a task's policies are trained with the `cpu` preset: optimiser steps and action space,
/// what made each task's Normal Speed policy pass 70 % here (the preset's own 3000 steps are too
/// few for any task). Push-cup: 6000 steps of joint targets, 18 of 20 rollouts; pick-and-place:
/// 12000 steps of Cartesian targets, 15 of 20 (6000 gave 3 of 20, joint targets 4 of 20).
fn cpu_training(task: TaskKind) -> (u64, ActionSpace) {
    match task {
        TaskKind::PickAndPlace => (12_000, ActionSpace::Cartesian),
        _ => (6000, ActionSpace::Joints),
    }
}

/// One `volt` call of a job: its arguments, and the file its standard output is written to
/// (whole, or not at all) instead of the job's log.
struct Call {
    args: Vec<String>,
    stdout: Option<PathBuf>,
}

/// `volt` calls that run in order, their output in `log`.
struct Job {
    log: PathBuf,
    calls: VecDeque<Call>,
}

/// A job whose current call runs as a child process.
struct Running {
    job: Job,
    call: Call,
    child: std::process::Child,
}

/// Where a call's standard output is written before it is complete.
fn partial(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

/// Runs `jobs` as child processes of this executable, `parallel` at a time: each training or
/// rollout batch runs on about one core, so two cores run two at once.
fn run_jobs(jobs: Vec<Job>, parallel: usize, out: &mut dyn Write) -> Result<(), CliError> {
    let exe = std::env::current_exe().map_err(|e| CliError::usage(format!("cannot find the volt executable: {e}")))?;
    let mut waiting: VecDeque<Job> = jobs.into();
    let mut running: Vec<Running> = Vec::new();
    let start = |mut job: Job, out: &mut dyn Write| -> Result<Option<Running>, CliError> {
        let Some(call) = job.calls.pop_front() else { return Ok(None) };
        let log_path = job.log.clone();
        if let Some(dir) = log_path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| CliError::file(dir, e))?;
        }
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| CliError::file(&log_path, e))?;
        let stdout = match &call.stdout {
            Some(file) => {
                let file = partial(file);
                std::fs::File::create(&file).map_err(|e| CliError::file(&file, e))?
            }
            None => log.try_clone().map_err(|e| CliError::file(&log_path, e))?,
        };
        let _ = writeln!(out, "\n$ volt {}   (log: {})", call.args.join(" "), log_path.display());
        let _ = out.flush();
        let child = std::process::Command::new(&exe)
            .args(&call.args)
            .stdout(stdout)
            .stderr(log)
            .spawn()
            .map_err(|e| CliError::usage(format!("cannot start `volt {}`: {e}", call.args.join(" "))))?;
        Ok(Some(Running { job, call, child }))
    };
    while !waiting.is_empty() || !running.is_empty() {
        while running.len() < parallel.max(1) {
            let Some(job) = waiting.pop_front() else { break };
            running.extend(start(job, out)?);
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            let status = running[k].child.try_wait().map_err(|e| CliError::usage(format!("waiting for volt: {e}")))?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let done = running.swap_remove(k);
            if !status.success() {
                // The calls still running finish, and what they complete is kept for the next
                // run to reuse (an interrupted training would resume from its checkpoint).
                let _ = writeln!(
                    out,
                    "`volt {}` failed; waiting for the {} call(s) still running",
                    done.call.args.join(" "),
                    running.len()
                );
                for other in &mut running {
                    let finished = other.child.wait().is_ok_and(|s| s.success());
                    if let Some(file) = &other.call.stdout {
                        let _ = if finished {
                            std::fs::rename(partial(file), file)
                        } else {
                            std::fs::remove_file(partial(file))
                        };
                    }
                }
                if let Some(file) = &done.call.stdout {
                    let _ = std::fs::remove_file(partial(file));
                }
                return Err(CliError::file(
                    &done.job.log,
                    format!("`volt {}` failed ({status}); its output is in this log", done.call.args.join(" ")),
                ));
            }
            if let Some(file) = &done.call.stdout {
                std::fs::rename(partial(file), file).map_err(|e| CliError::file(file, e))?;
            }
            running.extend(start(done.job, out)?);
        }
    }
    Ok(())
}

/// The rows `--rows` names, in the report's order.
const ROW_KEYS: [&str; 10] =
    ["normal", "demo-d2", "demo-d4", "sail", "vlm", "gt", "xlarge", "demospeedup", "action-d2", "action-d4"];

/// The row keys `--rows` asks for (every row without it); Normal Speed always, since the other
/// rows are compared with it, Action-D runs it and DemoSpeedup's proxy is it.
fn selected_rows(list: Option<&str>) -> Result<Vec<&'static str>, CliError> {
    let Some(list) = list else { return Ok(ROW_KEYS.to_vec()) };
    let mut keys = vec!["normal"];
    for name in list.split(',').map(str::trim).filter(|name| !name.is_empty()) {
        let key = ROW_KEYS.iter().find(|key| key.eq_ignore_ascii_case(name)).ok_or_else(|| {
            CliError::usage(format!("--rows: unknown row \"{name}\"; the rows are {}", ROW_KEYS.join(", ")))
        })?;
        if !keys.contains(key) {
            keys.push(key);
        }
    }
    Ok(keys)
}

/// A row of the comparison: how its policies are trained and run.
#[derive(Clone, Debug)]
struct Row {
    /// Its `--rows` key.
    key: &'static str,
    name: String,
    /// Extra `volt train` arguments (resampling).
    train: Vec<String>,
    /// Trained policies of another row run with Action-D (no training of their own).
    action_d_of: Option<(String, usize)>,
    /// The labelling compared with the ground truth.
    labels: Option<PathBuf>,
}

/// Rollout results of one row and seed.
struct Evaluated {
    successes: usize,
    rollouts: usize,
    times_s: Vec<f64>,
    /// Why each failed rollout failed (`volt deploy`'s `failure`).
    failures: Vec<String>,
}

/// "3 tipped", "2 tracking-error stops": the task's causes are participles ("spilled", "short
/// of the bowl"), the safety stop's a noun.
fn counted_cause(rollouts: u64, cause: &str) -> String {
    let plural = if rollouts > 1 && cause == TRACKING_STOP_FAILURE { "s" } else { "" };
    format!("{rollouts} {cause}{plural}")
}

/// Failures counted by cause, the most frequent first: (cause, count).
fn count_failures(failures: &[String]) -> Vec<(String, usize)> {
    let mut by_cause = std::collections::BTreeMap::new();
    for failure in failures {
        *by_cause.entry(failure.clone()).or_insert(0) += 1;
    }
    let mut counts: Vec<(String, usize)> = by_cause.into_iter().collect();
    counts.sort_by_key(|(_, n)| std::cmp::Reverse(*n)); // stable: ties stay in alphabetical order
    counts
}

fn mean_se(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, f64::NAN); // one value has no standard error
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Whether Normal Speed's `successes` of `rollouts` reach the 70 % that makes a comparison
/// meaningful, counted in whole rollouts (a mean of per-seed rates may fall a rounding short).
fn clears_the_bar(successes: usize, rollouts: usize) -> bool {
    rollouts > 0 && successes * 10 >= rollouts * 7
}

/// One-way ANOVA of two groups: (F, p).
fn anova(a: &[f64], b: &[f64]) -> Option<(f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let grand = all.iter().sum::<f64>() / all.len() as f64;
    let mean = |g: &[f64]| g.iter().sum::<f64>() / g.len() as f64;
    let between: f64 = [a, b].iter().map(|g| g.len() as f64 * (mean(g) - grand).powi(2)).sum();
    let within: f64 = [a, b]
        .iter()
        .map(|g| {
            let m = mean(g);
            g.iter().map(|v| (v - m).powi(2)).sum::<f64>()
        })
        .sum();
    let (df1, df2) = (1.0, (all.len() - 2) as f64);
    if within <= 0.0 {
        return None;
    }
    let f = (between / df1) / (within / df2);
    // The survival function keeps its precision where 1 − cdf would round to 0.
    let p = FisherSnedecor::new(df1, df2).ok()?.sf(f);
    Some((f, p))
}

/// When a file was last written; None when it is not there.
fn modified(path: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// Whether `output` is there and at least as new as each of the `inputs` that is (what is
/// reused; an older one is made again).
fn fresh(output: &Path, inputs: &[&Path]) -> bool {
    modified(output).is_some_and(|made| inputs.iter().filter_map(|i| modified(i)).all(|input| made >= input))
}

/// Whether the demos recorded with cameras for the VLM (`filmed`, a `sim.json`) are the
/// policies' demos (`recorded`): the simulation is deterministic, so the same seeds give the same
/// episodes frame for frame, which the two files' episode lists (ids, frame counts, object
/// layouts) show; labels of other episodes would train the policies on misplaced phases.
fn same_episodes(recorded: &Path, filmed: &Path) -> Result<(), CliError> {
    let episodes = |file: &Path| volt_files::output::read_json(file).map(|sim| sim["episodes"].clone());
    if episodes(recorded)? != episodes(filmed)? {
        return Err(CliError::file(
            filmed,
            format!(
                "its episodes (ids, frames, layouts) differ from {}'s: the demos recorded with cameras for the VLM \
                 are not the policies' demos; remove both folders and run the bench again",
                recorded.display()
            ),
        ));
    }
    Ok(())
}

/// The preset and the optimiser steps a run (`volt train --out RUN`) was planned with, by its
/// run.json; none for a run that has not started.
fn planned_training(run: &Path) -> Option<(String, u64)> {
    let spec = crate::policy::train::read_spec(run).ok()?;
    Some((spec.preset.name, spec.total_steps))
}

/// The first scene seed of the rollouts: far from the demos' (1000 on), so no rollout runs a
/// training layout.
const FIRST_ROLLOUT_SEED: usize = 10_000;
/// The first scene seed of the validation rollouts that choose the smoothing: neither a demo's
/// nor an evaluation scene.
const FIRST_VALIDATION_SEED: usize = 20_000;

/// Which scenes a batch of rollouts runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scenes {
    /// The scenes every row is reported on.
    Evaluation,
    /// The scenes a policy's smoothing width is chosen on.
    Validation,
}

impl Scenes {
    fn seeds(self, args: &BenchPoliciesArgs) -> std::ops::Range<usize> {
        match self {
            Scenes::Evaluation => FIRST_ROLLOUT_SEED..FIRST_ROLLOUT_SEED + args.rollouts,
            Scenes::Validation => FIRST_VALIDATION_SEED..FIRST_VALIDATION_SEED + args.validation_rollouts,
        }
    }
}

/// How one batch of a policy's rollouts runs: its scenes, the width of the chunk smoothing and
/// the Action-D factor (1: none).
#[derive(Clone, Copy, Debug)]
struct Rollouts {
    scenes: Scenes,
    smooth_sigma: f64,
    action_d: usize,
}

/// The rollouts' report (`volt deploy --json`), in the policy's run directory.
fn rollouts_file(run: &Path, args: &BenchPoliciesArgs, batch: Rollouts) -> PathBuf {
    let action_d = if batch.action_d > 1 { format!("-action-d{}", batch.action_d) } else { String::new() };
    let (prefix, plain) = match batch.scenes {
        Scenes::Evaluation => ("rollouts", (batch.smooth_sigma, args.blend_steps) == (2.0, 3)),
        Scenes::Validation => ("validation", false),
    };
    // Evaluation rollouts with the default chunk filters keep the plain name.
    let filters = if plain { String::new() } else { format!("-sigma{}-blend{}", batch.smooth_sigma, args.blend_steps) };
    let count = batch.scenes.seeds(args).len();
    run.join(format!("{prefix}-{count}x{}{filters}{action_d}.json", args.max_steps))
}

/// The simulated inference delay of every rollout, in 20 Hz periods. Fixed, so that a
/// comparison does not depend on how loaded the machine was while it ran (`volt deploy`'s own
/// default times the policy's chunks), and the value every reported rollout so far ran at.
const INFERENCE_DELAY_STEPS: usize = 2;

/// The `volt deploy` job that writes `rollouts_file`: seeded rollouts of the run's policy in
/// the task's scenes. None when that file is newer than the policy (its rollouts are reused).
fn rollouts_job(run: &Path, task: TaskKind, args: &BenchPoliciesArgs, batch: Rollouts, library: &Path) -> Option<Job> {
    let file = rollouts_file(run, args, batch);
    let policy = run.join("policy.onnx");
    if policy.is_file() && fresh(&file, &[&policy]) {
        return None;
    }
    let seeds = batch.scenes.seeds(args);
    let mut call = vec![
        s("deploy"),
        s("--policy"),
        p(&policy),
        s("--robot"),
        s("sim"),
        s("--task"),
        s(task.name()),
        s("--seeds"),
        format!("{}..{}", seeds.start, seeds.end),
        s("--max-steps"),
        args.max_steps.to_string(),
        s("--smooth-sigma"),
        batch.smooth_sigma.to_string(),
        s("--blend-steps"),
        args.blend_steps.to_string(),
        s("--inference-delay-steps"),
        INFERENCE_DELAY_STEPS.to_string(),
        s("--onnxruntime"),
        p(library),
        s("--json"),
    ];
    if batch.action_d > 1 {
        call.extend([s("--action-d"), batch.action_d.to_string()]);
    }
    let mut log = file.clone();
    log.set_extension("log");
    Some(Job { log, calls: VecDeque::from([Call { args: call, stdout: Some(file) }]) })
}

/// The lead of the most successful width over the next, in validation successes, when it is
/// within one standard error of a difference of two success counts at their pooled rate —
/// then more validation scenes are needed to tell the widths apart.
fn lead_within_chance(validated: &[(f64, Evaluated)]) -> Option<usize> {
    let mut successes: Vec<usize> = validated.iter().map(|(_, e)| e.successes).collect();
    successes.sort_unstable_by(|a, b| b.cmp(a));
    let [best, next, ..] = successes[..] else { return None };
    let n = validated[0].1.rollouts.max(1) as f64;
    let rate = (best + next) as f64 / (2.0 * n);
    let spread = (2.0 * n * rate * (1.0 - rate)).sqrt();
    ((best - next) as f64 <= spread).then_some(best - next)
}

/// The smoothing width a policy is evaluated at, of `validated` (each width with its
/// validation rollouts): the most successes, then the shortest mean completion time, then the
/// first listed.
fn choose_smoothing(validated: &[(f64, Evaluated)]) -> f64 {
    let mean_time = |e: &Evaluated| mean_se(&e.times_s).0;
    let mut best = &validated[0];
    for candidate in &validated[1..] {
        let (c, b) = (&candidate.1, &best.1);
        if c.successes > b.successes || c.successes == b.successes && c.successes > 0 && mean_time(c) < mean_time(b) {
            best = candidate;
        }
    }
    best.0
}

/// The successes and completion times of a `rollouts_file`.
fn read_evaluation(file: &Path) -> Result<Evaluated, CliError> {
    let rollouts = volt_files::output::read_json(file)?;
    let rollouts = rollouts
        .as_array()
        .ok_or_else(|| CliError::file(file, "is not a list of rollouts (volt deploy --json's report)"))?;
    if let Some(k) = rollouts.iter().position(|r| r["success"].as_bool().is_none()) {
        return Err(CliError::file(
            file,
            format!("rollout {k} has no \"success\"; delete the file to run the rollouts again"),
        ));
    }
    Ok(Evaluated {
        successes: rollouts.iter().filter(|r| r["success"] == true).count(),
        rollouts: rollouts.len(),
        times_s: rollouts.iter().filter_map(|r| r["completion_time_s"].as_f64()).collect(),
        failures: rollouts
            .iter()
            .filter(|r| r["success"] != true)
            .map(|r| r["failure"].as_str().unwrap_or("not recorded").to_string())
            .collect(),
    })
}

pub(crate) fn policies(args: &BenchPoliciesArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let tasks: Vec<TaskKind> = args
        .tasks
        .split(',')
        .map(|t| t.trim().parse().map_err(|e| CliError::usage(format!("--tasks: {e}"))))
        .collect::<Result<_, _>>()?;
    if let Some(again) = tasks.iter().enumerate().find_map(|(k, t)| tasks[..k].contains(t).then_some(t)) {
        return Err(CliError::usage(format!("--tasks names {} twice", again.name())));
    }
    crate::policy::Preset::named(&args.preset).map_err(|e| CliError::usage(format!("--preset: {e}")))?;
    // Every rollout needs ONNX Runtime, every training the device: better missed now than after
    // hours of training.
    let library = crate::policy::onnx_runtime::find_library(args.onnxruntime.as_deref())?;
    super::train::device(&args.device)?;
    if args.seeds == 0 || args.rollouts == 0 || args.demos == 0 {
        return Err(CliError::usage("--demos, --seeds and --rollouts must be at least 1"));
    }
    if args.smooth_sigma.is_empty() || args.smooth_sigma.iter().any(|sigma| !sigma.is_finite() || *sigma < 0.0) {
        return Err(CliError::usage(
            "--smooth-sigma: give one or more widths in periods, each 0 or more (e.g. 2 or 1,2,4,6)",
        ));
    }
    let tuning = args.smooth_sigma.len() > 1;
    if tuning && args.validation_rollouts == 0 {
        return Err(CliError::usage(
            "--validation-rollouts must be at least 1 when --smooth-sigma lists several widths",
        ));
    }
    let wanted = selected_rows(args.rows.as_deref())?;
    let wants = |key: &str| wanted.contains(&key);
    if wants("vlm") && args.rows.is_some() && args.endpoint.is_none() {
        return Err(CliError::usage("--rows vlm needs --endpoint (the vLLM server that labels the demos)"));
    }
    let root = &args.out;
    std::fs::create_dir_all(root).map_err(|e| CliError::file(root, e))?;
    let mut report_tasks = Vec::new();
    let mut md = String::from("# VOLT-rs policy comparison in simulation\n\n");
    let sigmas: Vec<String> = args.smooth_sigma.iter().map(f64::to_string).collect();
    let smoothing = if tuning {
        format!(
            " Each policy's `--smooth-sigma` σ was chosen from {} on {} validation scenes of its own (seeds \
             {}..{}, none of them an evaluation scene): the width with the most successes, then the shortest \
             mean completion time, then the first listed; the table's last column gives it per seed.",
            sigmas.join(", "),
            args.validation_rollouts,
            FIRST_VALIDATION_SEED,
            FIRST_VALIDATION_SEED + args.validation_rollouts
        )
    } else {
        String::new()
    };
    md.push_str(&format!(
        "Preset `{}`; {} training seed(s) per row, {} seeded rollouts per seed (`volt deploy --robot sim \
         --seeds {FIRST_ROLLOUT_SEED}..{} --max-steps {} --smooth-sigma {} --blend-steps {}`).{smoothing} The observation \
         holds the joints, the gripper, the hand's pose (forward kinematics) and the initial \
         object poses of the simulated scene (a state-only policy cannot find randomised objects from joints \
         alone); no cameras. Success: mean ± standard error over the seeds; completion time: mean ± standard \
         error over the successful rollouts of all seeds, which the one-way ANOVA compares with Normal Speed's.\n\n",
        args.preset,
        args.seeds,
        args.rollouts,
        FIRST_ROLLOUT_SEED + args.rollouts,
        args.max_steps,
        if tuning { "σ" } else { &sigmas[0] },
        args.blend_steps
    ));
    for task in tasks {
        let dir = root.join(task.name());
        let demos = dir.join("demos");
        for sub in ["replays", "labels", "runs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| CliError::file(&dir, e))?;
        }
        // The task's demos (seeds from 1000 on): without cameras for the policies, which see none.
        let record = |into: &Path, cameras: bool, out: &mut dyn Write, err: &mut dyn Write| {
            let mut call = vec![s("sim"), s("demos"), s("--task"), s(task.name()), s("--n"), args.demos.to_string()];
            call.extend([s("--seed"), s("1000"), s("--out"), p(into), s("--force")]);
            if !cameras {
                call.push(s("--no-cameras"));
            }
            step(&call, out, err)
        };
        if !demos.join(volt_datasets::sim_dir::SIM_FILE).is_file() {
            record(&demos, false, out, err)?;
        }
        let demo_count = volt_datasets::sim_dir::read_layouts(&demos)?.len();
        let rates = task.paper_rates();
        let rates_arg = format!("speed-up={},maintain-speed={}", rates.speed_up, rates.maintain_speed);
        let truth = demos.join(volt_datasets::sim_dir::GROUND_TRUTH_DIR);
        let recorded = demos.join(volt_datasets::sim_dir::SIM_FILE);
        let labels_dir = dir.join("labels");
        // A labelling is reused while it is newer than the demos (and, for DemoSpeedup, its proxy).
        let labelled = |labels: &Path, inputs: &[&Path]| fresh(&labels.join(LABEL_REPORT), inputs);
        let sail = labels_dir.join("sail");
        if wants("sail") && !labelled(&sail, &[&recorded]) {
            step(&[s("label"), p(&demos), s("--method"), s("sail"), s("--out"), p(&sail), s("--force")], out, err)?;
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
                step(&call, out, err)?;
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
            |plan: &[String], name: &str, out: &mut dyn Write, err: &mut dyn Write| -> Result<usize, CliError> {
                let report = dir.join("replays").join(format!("{name}.json"));
                if !fresh(&report, &[&recorded]) {
                    let mut call = vec![s("sim"), s("replay"), p(&demos), s("--report"), p(&report)];
                    call.extend(plan.iter().cloned());
                    step(&call, out, err)?;
                }
                Ok(replay_summary(&report)?.0)
            };
        let mut xlarge = rates_arg.clone();
        if wants("xlarge") {
            let as_recorded = replay(&[], "x1", out, err)?;
            for (k, factor) in [1.5, 2.0, 3.0].into_iter().enumerate() {
                let candidate =
                    format!("speed-up={},maintain-speed={}", rates.speed_up * factor, rates.maintain_speed * factor);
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
                let spec = crate::policy::train::read_spec(&policy_path(&row.name, seed))?;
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
        md.push_str("| row | success | completion time (s) | speed-up vs Normal | ANOVA vs Normal (F, p) | frame accuracy vs GT | IoU maintain | failures |");
        md.push_str(if tuning {
            " smoothing σ |\n|---|---|---|---|---|---|---|---|---|\n"
        } else {
            "\n|---|---|---|---|---|---|---|---|\n"
        });
        for r in &table {
            let num = |v: &Value, digits: usize| {
                v.as_f64().map_or("–".to_string(), |x| if x.is_finite() { format!("{x:.digits$}") } else { "–".into() })
            };
            // The success's standard error is over training seeds: none with one.
            let success_se = match args.seeds {
                1 => String::new(),
                _ => format!(" ± {:.0}", r["success_se"].as_f64().unwrap_or(0.0) * 100.0),
            };
            // With several widths, the last column: the one each seed's policy chose.
            let smoothing = if tuning {
                let sigmas: Vec<String> = r["smooth_sigma"]
                    .as_array()
                    .map(Vec::as_slice)
                    .unwrap_or_default()
                    .iter()
                    .filter_map(|sigma| sigma.as_f64().map(|sigma| sigma.to_string()))
                    .collect();
                format!(" {} |", sigmas.join(", "))
            } else {
                String::new()
            };
            md.push_str(&format!(
                "| {} | {:.0} %{success_se} ({}/{}) | {}{} | {} | {} | {} | {} | {} |{smoothing}\n",
                r["row"].as_str().unwrap_or_default(),
                r["success"].as_f64().unwrap_or(0.0) * 100.0,
                r["successes"],
                r["rollouts"],
                num(&r["completion_time_s"], 1),
                r["completion_time_se"].as_f64().map_or(String::new(), |se| format!(" ± {se:.1}")),
                num(&r["speedup_vs_normal"], 2),
                match (r["anova_f"].as_f64(), r["anova_p"].as_f64()) {
                    (Some(f), Some(p)) if p < 1e-3 => format!("{f:.1}, {p:.1e}"),
                    (Some(f), Some(p)) => format!("{f:.1}, {p:.3}"),
                    _ => "–".into(),
                },
                num(&r["frame_accuracy"], 3),
                num(&r["iou_maintain"], 2),
                match r["failures"].as_array().map(Vec::as_slice).unwrap_or_default() {
                    [] => "–".to_string(),
                    failures => failures
                        .iter()
                        .map(|f| counted_cause(
                            f["rollouts"].as_u64().unwrap_or(0),
                            f["cause"].as_str().unwrap_or_default()
                        ))
                        .collect::<Vec<_>>()
                        .join(", "),
                },
            ));
        }
        md.push('\n');
        let bars: Vec<volt_files::plot::Bar> = table
            .iter()
            .map(|r| volt_files::plot::Bar {
                label: r["row"].as_str().unwrap_or_default().to_string(),
                value: r["completion_time_s"].as_f64().unwrap_or(f64::NAN),
                error: r["completion_time_se"].as_f64().unwrap_or(0.0),
                note: format!("{:.0}%", r["success"].as_f64().unwrap_or(0.0) * 100.0),
            })
            .collect();
        let figure = root.join(format!("{}.png", task.name()));
        volt_files::plot::bar_chart(
            &figure,
            &format!("{}: completion time (bars) and success (above)", task.name()),
            "seconds",
            &bars,
        )?;
        md.push_str(&format!("![{}]({})\n\n", task.name(), figure.file_name().unwrap().to_string_lossy()));
        report_tasks.push(json!({"task": task.name(), "meaningful": meaningful, "rows": table, "figure": p(&figure)}));
    }
    write_atomic(&root.join("report.md"), md.as_bytes())?;
    write_json_atomic(&root.join("report.json"), &json!({"preset": args.preset, "tasks": report_tasks}))?;
    let _ = writeln!(out, "\n{md}\nreport: {}", root.join("report.md").display());
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_of_videos_recorded_for_the_vlm_must_be_of_the_policies_demos() {
        let dir = tempfile::tempdir().unwrap();
        let sim = |name: &str, frames: u64| {
            let path = dir.path().join(name);
            let episodes = serde_json::json!({"cameras": [], "episodes": [{"id": "push-cup-1000", "frames": frames}]});
            volt_files::output::write_json_atomic(&path, &episodes).unwrap();
            path
        };
        let (recorded, filmed) = (sim("demos.json", 412), sim("videos.json", 412));
        assert!(same_episodes(&recorded, &filmed).is_ok());
        let other = sim("other.json", 411);
        let refused = same_episodes(&recorded, &other).unwrap_err().to_string();
        assert!(refused.contains("other.json") && refused.contains("differ from"), "{refused}");
    }

    #[test]
    fn a_run_tells_the_preset_and_steps_it_was_planned_with() {
        let run = tempfile::tempdir().unwrap();
        assert_eq!(planned_training(run.path()), None, "no run.json: not started");
        let mut spec = crate::policy::test_support::spec();
        spec.total_steps = 6000;
        let json = serde_json::to_value(&spec).unwrap();
        volt_files::output::write_json_atomic(&run.path().join(crate::policy::train::SPEC_FILE), &json).unwrap();
        assert_eq!(planned_training(run.path()), Some(("cpu".to_string(), 6000)));
    }

    #[test]
    fn anova_of_two_groups_matches_a_known_value() {
        // Two groups of three: means 2 and 5, within-group variance 1 → F = 13.5, p ≈ 0.0213.
        let (f, p) = anova(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]).unwrap();
        assert!((f - 13.5).abs() < 1e-9, "{f}");
        assert!((p - 0.02131).abs() < 1e-4, "{p}");
        assert!(anova(&[1.0], &[2.0, 3.0]).is_none());
        // Far apart: scipy.stats.f_oneway gives F = 684, p = 6.668e-26 (1 − cdf would be 0).
        let spread: Vec<f64> = (0..20).map(|i| (i % 5) as f64).collect();
        let (slow, fast): (Vec<f64>, Vec<f64>) = spread.iter().map(|d| (15.0 + d, 3.0 + d)).unzip();
        let (f, p) = anova(&slow, &fast).unwrap();
        assert!((f - 684.0).abs() < 1e-6, "{f}");
        assert!((p / 6.668256513158975e-26 - 1.0).abs() < 1e-6, "{p:e}");
        let (m, se) = mean_se(&[1.0, 2.0, 3.0]);
        assert!((m - 2.0).abs() < 1e-12 && (se - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(mean_se(&[4.8]).1.is_nan(), "one completion time has no standard error");
    }

    #[test]
    fn failures_are_counted_by_cause_the_most_frequent_first() {
        let failures: Vec<String> =
            ["tipped", "spilled", "tracking-error stop", "spilled", "tipped", "spilled"].map(String::from).into();
        let counts = count_failures(&failures);
        assert_eq!(
            counts,
            [("spilled", 3), ("tipped", 2), ("tracking-error stop", 1)].map(|(c, n)| (c.to_string(), n))
        );
        assert!(count_failures(&[]).is_empty());
        assert_eq!(counted_cause(15, "tracking-error stop"), "15 tracking-error stops");
        assert_eq!(counted_cause(1, "tracking-error stop"), "1 tracking-error stop");
        assert_eq!(counted_cause(3, "tipped"), "3 tipped");
    }

    #[test]
    fn the_smoothing_with_the_most_validation_successes_then_the_fastest_is_chosen() {
        let validated = |successes: usize, times_s: &[f64]| Evaluated {
            successes,
            rollouts: 10,
            times_s: times_s.to_vec(),
            failures: vec![String::from("tipped"); 10 - successes],
        };
        let most = [(1.0, validated(3, &[9.0; 3])), (2.0, validated(5, &[9.5; 5])), (4.0, validated(4, &[8.0; 4]))];
        assert_eq!(choose_smoothing(&most), 2.0);
        // 5 against 4 of 10 is within chance (one standard error is 2.2 successes); 9 against
        // 3 is not.
        assert_eq!(lead_within_chance(&most), Some(1));
        let clear = [(1.0, validated(3, &[9.0; 3])), (2.0, validated(9, &[9.5; 9]))];
        assert_eq!(lead_within_chance(&clear), None);
        assert_eq!(lead_within_chance(&clear[..1]), None, "one width: nothing to tell apart");
        let tied = [(2.0, validated(5, &[9.5; 5])), (6.0, validated(5, &[9.1; 5])), (4.0, validated(5, &[9.3; 5]))];
        assert_eq!(choose_smoothing(&tied), 6.0, "the fastest of equal successes");
        let none = [(2.0, validated(0, &[])), (6.0, validated(0, &[]))];
        assert_eq!(choose_smoothing(&none), 2.0, "nothing succeeds: the first listed");
    }

    #[test]
    fn seventy_percent_is_counted_in_whole_rollouts() {
        // Three seeds of 14/20: their mean rate is 0.6999…98 in floating point.
        assert!(clears_the_bar(42, 60) && clears_the_bar(14, 20));
        assert!(!clears_the_bar(41, 60) && !clears_the_bar(0, 0));
    }

    #[test]
    fn rows_are_chosen_by_key_with_normal_speed_always_in() {
        assert_eq!(selected_rows(None).unwrap(), ROW_KEYS.to_vec());
        assert_eq!(selected_rows(Some("SAIL, demospeedup,sail")).unwrap(), vec!["normal", "sail", "demospeedup"]);
        assert_eq!(selected_rows(Some("normal")).unwrap(), vec!["normal"]);
        let message = selected_rows(Some("sail,volt-xl")).unwrap_err().to_string();
        assert!(message.contains("volt-xl") && message.contains("xlarge"), "{message}");
    }
}
