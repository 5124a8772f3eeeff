//! A policy's rollouts: the scenes they run (evaluation or validation seeds), the file their
//! report goes to, the `volt deploy` job that writes it, and the report read back.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use volt_core::sim::tasks::TaskKind;
use volt_policy::deploy::ActionDStart;

use crate::jobs::{fresh, Call, Job};
use crate::steps::{path as p, s};
use crate::{BenchError, BenchSpec};

/// Rollout results of one row and seed.
#[derive(Clone, Debug)]
pub struct Evaluated {
    pub successes: usize,
    pub rollouts: usize,
    pub times_s: Vec<f64>,
    /// Why each failed rollout failed (`volt deploy`'s `failure`).
    pub failures: Vec<String>,
}

/// The first scene seed of the reported rollouts: far from the demos' (1000 on), so no rollout
/// runs a training layout, and fresh: no default, width, rate or step count was ever chosen on
/// them (the earlier evaluation scenes, 10000 on, chose the smoothing width and blend steps).
pub const FIRST_ROLLOUT_SEED: usize = 30_000;
/// The first scene seed of the validation rollouts that choose the execution: neither a demo's
/// nor an evaluation scene.
pub const FIRST_VALIDATION_SEED: usize = 20_000;

/// Which scenes a batch of rollouts runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scenes {
    /// The scenes every row is reported on.
    Evaluation,
    /// The scenes a policy's execution (smoothing width, guidance weight) is chosen on.
    Validation,
}

impl Scenes {
    fn seeds(self, args: &BenchSpec) -> std::ops::Range<usize> {
        match self {
            Scenes::Evaluation => FIRST_ROLLOUT_SEED..FIRST_ROLLOUT_SEED + args.rollouts,
            Scenes::Validation => FIRST_VALIDATION_SEED..FIRST_VALIDATION_SEED + args.validation_rollouts,
        }
    }
}

/// EAG's guidance weight of every reported rollout until the weight could be validated, and
/// still `volt deploy`'s default: the rollouts at it keep their file names.
pub const DEFAULT_GUIDANCE: f64 = 0.5;

/// How a policy's chunks are executed, of what the bench may choose on validation scenes: the
/// width of the chunk smoothing and EAG's guidance weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Execution {
    pub smooth_sigma: f64,
    pub guidance: f64,
}

impl Execution {
    /// As the validation lines print it: the weight only where several are compared.
    pub fn label(self, args: &BenchSpec) -> String {
        match args.guidance.len() {
            1 => format!("σ {}", self.smooth_sigma),
            _ => format!("σ {} w {}", self.smooth_sigma, self.guidance),
        }
    }
}

/// Every execution a policy is validated over: each smoothing width with each guidance weight,
/// in the order listed (widths first). One means nothing is chosen.
pub fn executions(args: &BenchSpec) -> Vec<Execution> {
    args.smooth_sigma
        .iter()
        .flat_map(|&smooth_sigma| args.guidance.iter().map(move |&guidance| Execution { smooth_sigma, guidance }))
        .collect()
}

/// How one batch of a policy's rollouts runs: its scenes and the periods each may take, how its
/// chunks are executed and the Action-D factor (1: none) with where its grid starts.
#[derive(Clone, Copy, Debug)]
pub struct Rollouts {
    pub scenes: Scenes,
    pub max_steps: usize,
    pub execution: Execution,
    pub action_d: usize,
    pub action_d_start: ActionDStart,
}

/// The rollouts' report (`volt deploy --json`), in the policy's run directory.
pub fn rollouts_file(run: &Path, args: &BenchSpec, batch: Rollouts) -> PathBuf {
    let action_d = match (batch.action_d, batch.action_d_start) {
        (1, _) => String::new(),
        (n, ActionDStart::Window) => format!("-action-d{n}"),
        (n, ActionDStart::Current) => format!("-action-d{n}-a1"),
    };
    let Execution { smooth_sigma, guidance } = batch.execution;
    let (prefix, plain) = match batch.scenes {
        Scenes::Evaluation => ("rollouts", (smooth_sigma, args.blend_steps) == (2.0, 3)),
        Scenes::Validation => ("validation", false),
    };
    // Evaluation rollouts with the default chunk filters keep the plain name, and those at the
    // default weight their name without it.
    let mut filters = if plain { String::new() } else { format!("-sigma{smooth_sigma}-blend{}", args.blend_steps) };
    if guidance != DEFAULT_GUIDANCE {
        filters.push_str(&format!("-w{guidance}"));
    }
    let seeds = batch.scenes.seeds(args);
    // Evaluation files name their first scene: rollouts of the earlier scenes are not reused.
    let from = if batch.scenes == Scenes::Evaluation { format!("-from{}", seeds.start) } else { String::new() };
    run.join(format!("{prefix}{from}-{}x{}{filters}{action_d}.json", seeds.len(), batch.max_steps))
}

/// The simulated inference delay of every rollout, in 20 Hz periods. Fixed, so that a
/// comparison does not depend on how loaded the machine was while it ran (`volt deploy`'s own
/// default times the policy's chunks), and the value every reported rollout so far ran at.
pub const INFERENCE_DELAY_STEPS: usize = 2;

/// The `volt deploy` job that writes `rollouts_file`: seeded rollouts of the run's policy in
/// the task's scenes. None when that file is newer than the policy (its rollouts are reused).
pub fn rollouts_job(run: &Path, task: TaskKind, args: &BenchSpec, batch: Rollouts, library: &Path) -> Option<Job> {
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
        batch.max_steps.to_string(),
        s("--smooth-sigma"),
        batch.execution.smooth_sigma.to_string(),
        s("--blend-steps"),
        args.blend_steps.to_string(),
        s("--guidance"),
        batch.execution.guidance.to_string(),
        s("--inference-delay-steps"),
        INFERENCE_DELAY_STEPS.to_string(),
        s("--onnxruntime"),
        p(library),
        s("--json"),
    ];
    if batch.action_d > 1 {
        call.extend([s("--action-d"), batch.action_d.to_string()]);
        if batch.action_d_start == ActionDStart::Current {
            call.extend([s("--action-d-start"), s("current")]);
        }
    }
    // The failed evaluation rollouts are kept as recordings to watch (outside git).
    if batch.scenes == Scenes::Evaluation {
        // `volt deploy` refuses a folder whose parent is missing; a failure here shows there.
        let _ = std::fs::create_dir_all(run.join("recordings"));
        call.extend([s("--record"), p(&recordings_dir(&file)), s("--record-failed-only")]);
    }
    let mut log = file.clone();
    log.set_extension("log");
    Some(Job { log, calls: VecDeque::from([Call { args: call, stdout: Some(file) }]) })
}

/// Where the failed rollouts of a `rollouts_file` are recorded (`volt deploy --record`): the
/// file's name without `.json`, under `recordings/` in the run directory.
pub fn recordings_dir(rollouts_file: &Path) -> PathBuf {
    let name = rollouts_file.file_stem().map(|s| s.to_os_string()).unwrap_or_default();
    rollouts_file.with_file_name("recordings").join(name)
}

/// The successes and completion times of a `rollouts_file`.
pub fn read_evaluation(file: &Path) -> Result<Evaluated, BenchError> {
    let rollouts = volt_files::output::read_json(file)?;
    let rollouts = rollouts
        .as_array()
        .ok_or_else(|| BenchError::file(file, "is not a list of rollouts (volt deploy --json's report)"))?;
    if let Some(k) = rollouts.iter().position(|r| r["success"].as_bool().is_none()) {
        return Err(BenchError::file(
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
