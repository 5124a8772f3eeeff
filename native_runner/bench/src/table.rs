//! A task's table from its cells: per row, success (mean ± standard error over training
//! seeds), completion time over the successful rollouts, the speed-up against Normal Speed,
//! the one-way ANOVA of completion times and Fisher's exact test of successes against Normal
//! Speed, the labels' agreement, failures by cause, and which cells are missing or stale.

use std::collections::BTreeMap;

use serde_json::{json, Value};

use crate::cells::Cell;
use crate::rollouts::Evaluated;
use crate::rows::row_name;
use crate::stats::{anova, anova_groups, count_failures, fisher_exact, mean_se};

/// One row of the table: its key, its name, and the cells of its seeds (None: missing), each
/// with whether it is of the current configuration.
pub struct RowCells<'a> {
    pub key: &'a str,
    pub name: String,
    pub cells: Vec<Option<(&'a Cell, bool)>>,
}

/// The rows of `keys` (in that order) over seeds `0..seeds`, from `cells`; `current` says
/// whether a cell is of the configuration this run would give it.
pub fn row_cells<'a>(
    keys: &[&'a str],
    cells: &'a BTreeMap<(String, usize), Cell>,
    seeds: usize,
    current: &dyn Fn(&Cell) -> bool,
) -> Vec<RowCells<'a>> {
    keys.iter()
        .map(|&key| {
            let cells: Vec<Option<(&Cell, bool)>> =
                (0..seeds).map(|seed| cells.get(&(key.to_string(), seed)).map(|c| (c, current(c)))).collect();
            let name = cells
                .iter()
                .flatten()
                .map(|(c, _)| c.row_name.clone())
                .next()
                .unwrap_or_else(|| row_name(key).to_string());
            RowCells { key, name, cells }
        })
        .collect()
}

/// The table's rows as JSON (`report.json`'s `rows`), and the one-way ANOVA of completion
/// times over every row with at least two successful rollouts: (F, p).
pub fn task_table(rows: &[RowCells]) -> (Vec<Value>, Option<(f64, f64)>) {
    let evaluated =
        |row: &RowCells| -> Vec<Evaluated> { row.cells.iter().flatten().map(|(c, _)| c.evaluated()).collect() };
    let normal: Vec<Evaluated> = rows.iter().find(|r| r.key == "normal").map(evaluated).unwrap_or_default();
    let normal_times: Vec<f64> = normal.iter().flat_map(|e| e.times_s.iter().copied()).collect();
    let normal_counts = normal.iter().fold((0, 0), |(k, n), e| (k + e.successes, n + e.rollouts));
    let mut all_times = Vec::new();
    let mut table = Vec::new();
    for row in rows {
        let per_seed = evaluated(row);
        let rates: Vec<f64> = per_seed.iter().map(|e| e.successes as f64 / e.rollouts.max(1) as f64).collect();
        let times: Vec<f64> = per_seed.iter().flat_map(|e| e.times_s.iter().copied()).collect();
        let (success, success_se) = mean_se(&rates);
        let (time, time_se) = mean_se(&times);
        let (successes, rollouts) = per_seed.iter().fold((0, 0), |(k, n), e| (k + e.successes, n + e.rollouts));
        let versus_normal = row.key != "normal";
        let test = if versus_normal { anova(&normal_times, &times) } else { None };
        let fisher = if versus_normal && normal_counts.1 > 0 && rollouts > 0 {
            fisher_exact(successes, rollouts, normal_counts.0, normal_counts.1)
        } else {
            None
        };
        let present: Vec<&Cell> = row.cells.iter().flatten().map(|(c, _)| *c).collect();
        let agreement = present.iter().find_map(|c| c.labels_agreement);
        let failures: Vec<String> = per_seed.iter().flat_map(|e| e.failures.iter().cloned()).collect();
        all_times.push(times.clone());
        table.push(json!({
            "row": row.name,
            "key": row.key,
            "success": success, "success_se": success_se,
            "completion_time_s": time, "completion_time_se": time_se,
            "speedup_vs_normal": if normal_times.is_empty() { Value::Null } else { json!(mean_se(&normal_times).0 / time) },
            "anova_f": test.map(|t| t.0), "anova_p": test.map(|t| t.1),
            "fisher_p": fisher,
            "frame_accuracy": agreement.map(|a| a.0), "iou_maintain": agreement.map(|a| a.1),
            "successes": successes,
            "rollouts": rollouts,
            "smooth_sigma": present.iter().map(|c| c.smooth_sigma).collect::<Vec<_>>(),
            // null for an Action-D cell: it runs unguided.
            "guidance": present.iter().map(|c| c.guidance_applied()).collect::<Vec<_>>(),
            // A tuned row's rates, chosen per seed on its validation scenes.
            "rates": present.iter().map(|c| c.validation.get("chosen_rates").cloned().unwrap_or(Value::Null)).collect::<Vec<_>>(),
            "validation": present.iter().map(|c| c.validation.clone()).collect::<Vec<_>>(),
            "failures": count_failures(&failures).into_iter().map(|(cause, n)| json!({"cause": cause, "rollouts": n})).collect::<Vec<_>>(),
            "cells": row.cells.len(),
            "cells_missing": row.cells.iter().filter(|c| c.is_none()).count(),
            "cells_stale": row.cells.iter().flatten().filter(|(_, current)| !current).count(),
            "training_steps": present.iter().map(|c| c.training.steps).collect::<Vec<_>>(),
            "action_space": present.first().map(|c| c.training.action_space.clone()),
        }));
    }
    let groups: Vec<&[f64]> = all_times.iter().filter(|t| t.len() >= 2).map(Vec::as_slice).collect();
    (table, anova_groups(&groups))
}
