//! The rows of the paper's table the bench can run, how `--rows` picks them, and how a task's
//! policies are trained with the `cpu` preset.

use std::path::{Path, PathBuf};

use volt_core::sim::tasks::TaskKind;
use volt_policy::deploy::ActionDStart;
use volt_policy::ActionSpace;

use crate::{BenchError, BenchSpec};

/// How a task's policies are trained with the `cpu` preset: optimiser steps and action space,
/// the best recipe found for each task's Normal Speed policy (the preset's own 3000 steps are
/// too few for any task; the trials: docs/results/normal-speed-policy.md).
pub fn cpu_training(task: TaskKind) -> (u64, ActionSpace) {
    match task {
        TaskKind::PickAndPlace => (12_000, ActionSpace::Cartesian),
        TaskKind::TowerTransfer => (12_000, ActionSpace::Joints),
        _ => (6000, ActionSpace::Joints),
    }
}

/// The steps and action space a run trains `task`'s policies with: `--steps`, else for a
/// preset trained by steps (cpu, and mid at another capacity) the cpu preset's per task, and
/// its action space; a preset trained for epochs (paper) its own (None: the preset's).
pub fn task_training(args: &BenchSpec, task: TaskKind) -> (Option<u64>, Option<ActionSpace>) {
    let by_steps = volt_policy::Preset::named(&args.preset).is_ok_and(|preset| preset.epochs.is_none());
    let (steps, action_space) = cpu_training(task);
    (args.steps.or(by_steps.then_some(steps)), by_steps.then_some(action_space))
}

/// The rows `--rows` names, in the report's order: key and name (VOLT xLarge's name gains the
/// rates it chose where it runs).
pub const ROWS: [(&str, &str); 15] = [
    ("normal", "Normal Speed"),
    ("demo-d2", "Demo-D ×2"),
    ("demo-d4", "Demo-D ×4"),
    ("sail", "SAIL"),
    ("vlm", "VOLT (VLM)"),
    ("gt", "VOLT (GT phases)"),
    ("volt-x2", "VOLT ×2 (speed-up only)"),
    ("volt-x4", "VOLT ×4 (speed-up only)"),
    ("xlarge", "VOLT xLarge"),
    ("tuned", "VOLT (rates tuned in closed loop)"),
    ("demospeedup", "DemoSpeedup"),
    ("action-d2", "Action-D ×2"),
    ("action-d4", "Action-D ×4"),
    ("action-d2-a1", "Action-D ×2 (a₁, a₁₊ₙ, …)"),
    ("action-d4-a1", "Action-D ×4 (a₁, a₁₊ₙ, …)"),
];

/// Every row's key, in the report's order.
pub fn row_keys() -> impl Iterator<Item = &'static str> {
    ROWS.iter().map(|&(key, _)| key)
}

/// The name of the row `key` stands for (empty if it names none).
pub fn row_name(key: &str) -> &'static str {
    ROWS.iter().find(|&&(k, _)| k == key).map_or("", |&(_, name)| name)
}

/// The control periods (20 Hz) a rollout may take unless `--max-steps` says: about twice the
/// task's demos (20–25 s; table sorting's 85 s), so that a policy as slow as the demos still
/// finishes.
pub fn default_max_steps(task: TaskKind) -> usize {
    match task {
        TaskKind::TableSorting => 3600,
        _ => 900,
    }
}

/// The row keys `--rows` asks for (every row without it); Normal Speed always, since the other
/// rows are compared with it, Action-D runs it and DemoSpeedup's proxy is it.
pub fn selected_rows(list: Option<&str>) -> Result<Vec<&'static str>, BenchError> {
    let Some(list) = list else { return Ok(row_keys().collect()) };
    let mut keys = vec!["normal"];
    for name in list.split(',').map(str::trim).filter(|name| !name.is_empty()) {
        let key = row_keys().find(|key| key.eq_ignore_ascii_case(name)).ok_or_else(|| {
            let keys: Vec<&str> = row_keys().collect();
            BenchError::invalid(format!("--rows: unknown row \"{name}\"; the rows are {}", keys.join(", ")))
        })?;
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    Ok(keys)
}

/// How far below the most validation successes a tuned row's faster candidate may fall, as a
/// share of the validation rollouts: the 10 points within which the goal counts
/// success as kept.
pub const TUNED_TOLERANCE: f64 = 0.1;

/// The factors a tuned row raises the paper's speed-up rate by, after the paper's rates
/// themselves (maintain-speed stays at the paper's rate).
pub const TUNED_SPEED_UP_FACTORS: [f64; 2] = [1.5, 2.0];

/// A row of the comparison: how its policies are trained and run.
#[derive(Clone, Debug)]
pub struct Row {
    /// Its `--rows` key.
    pub key: &'static str,
    pub name: String,
    /// The name its run directories take (`<run>-seed<n>`): its own, or that of the first row
    /// that trains the same way ([`share_repeated_trainings`]).
    pub run: String,
    /// Extra `volt train` arguments (resampling).
    pub train: Vec<String>,
    /// Trained policies of another row run with Action-D, every n-th action from where the
    /// start says (no training of their own).
    pub action_d_of: Option<(String, usize, ActionDStart)>,
    /// The labelling compared with the ground truth.
    pub labels: Option<PathBuf>,
    /// A row tuned in closed loop: the rows it chooses among on validation scenes (slowest
    /// rates first), each trained as its own policy; empty for every other row.
    pub candidates: Vec<Row>,
}

impl Row {
    /// A row whose policies train with `train` (resampling arguments; none for Normal Speed).
    pub fn trained(key: &'static str, name: impl Into<String>, train: Vec<String>) -> Row {
        let name = name.into();
        Row { key, run: name.clone(), name, train, action_d_of: None, labels: None, candidates: vec![] }
    }

    /// The row `key` under its name in [`ROWS`], its policies trained with `train`.
    pub fn named(key: &'static str, train: Vec<String>) -> Row {
        Row::trained(key, row_name(key), train)
    }

    /// The same row, its labelling compared with the ground truth.
    pub fn compared(self, labels: &Path) -> Row {
        Row { labels: Some(labels.to_path_buf()), ..self }
    }

    /// The policies the row trains and validates: its own, or each of a tuned row's candidates.
    pub fn trained_policies(&self) -> std::slice::Iter<'_, Row> {
        if self.candidates.is_empty() {
            std::slice::from_ref(self).iter()
        } else {
            self.candidates.iter()
        }
    }

    /// The `--rates` the row trains at (`speed-up=4,maintain-speed=2`), "" for none.
    pub fn rates(&self) -> &str {
        self.flag("--rates").unwrap_or("")
    }

    /// The labels directory the row trains on (`--labels DIR`), if any.
    pub fn train_labels(&self) -> Option<PathBuf> {
        self.flag("--labels").map(PathBuf::from)
    }

    /// The value after `flag` in the row's training arguments.
    fn flag(&self, flag: &str) -> Option<&str> {
        self.train.iter().position(|a| a == flag).and_then(|i| self.train.get(i + 1)).map(String::as_str)
    }
}

/// Points every trained policy whose training arguments repeat an earlier one's at that one's
/// run: the same data, seed and steps train the same policy (training is deterministic), so it
/// is trained once. VOLT xLarge is the ground-truth row at the paper's rates when no higher
/// rung of its ladder replays; a tuned row's first candidate is always that row.
pub fn share_repeated_trainings(rows: &mut [Row]) {
    fn share(policy: &mut Row, seen: &mut Vec<(Vec<String>, String)>) {
        match seen.iter().find(|(train, _)| *train == policy.train) {
            Some((_, run)) => policy.run = run.clone(),
            None => seen.push((policy.train.clone(), policy.run.clone())),
        }
    }
    let mut seen = Vec::new();
    for row in rows.iter_mut().filter(|row| row.action_d_of.is_none()) {
        if row.candidates.is_empty() {
            share(row, &mut seen);
        } else {
            row.candidates.iter_mut().for_each(|candidate| share(candidate, &mut seen));
        }
    }
}
