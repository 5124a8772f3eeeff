//! What each policy is evaluated at, chosen on the validation scenes: with several executions
//! (smoothing widths, guidance weights) each is rolled out and the one that succeeded most often
//! chosen ([`choose_setting`]); a tuned row's candidates each at their own best execution, then
//! the fastest near the best ([`choose_fastest_within`]). The choice and what chose it go into
//! the cell.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde_json::{json, Value};

use crate::jobs::run_jobs;
use crate::plan::TaskFiles;
use crate::report::short_rates;
use crate::rollouts::{executions, read_evaluation, rollouts_file, rollouts_job, Evaluated, Execution, Scenes};
use crate::rows::{Row, TUNED_TOLERANCE};
use crate::stats::{choose_fastest_within, choose_setting, lead_within_chance, mean_se};
use crate::{BenchError, BenchSpec};

/// A (row index, training seed) of the task's rows.
pub type PolicyKey = (usize, usize);

/// What each policy is evaluated at.
#[derive(Default)]
pub struct Choices {
    /// The execution, by row and seed.
    pub execution: BTreeMap<PolicyKey, Execution>,
    /// The candidate a tuned row chose, by row and seed.
    pub candidate: BTreeMap<PolicyKey, usize>,
    /// What chose it, for the cell (null where nothing was chosen).
    pub report: BTreeMap<PolicyKey, Value>,
}

impl Choices {
    /// The row whose policy a (row, seed) is evaluated with: its own, or a tuned row's choice.
    pub fn policy_row<'a>(&self, rows: &'a [Row], (r, seed): PolicyKey) -> &'a Row {
        self.candidate.get(&(r, seed)).map_or(&rows[r], |&k| &rows[r].candidates[k])
    }
}

/// The executions a row's policies may run at. Action-D's thinned chunks run unguided (EAG
/// needs the previous chunk's actions at the policy's own rate): its rows compare the widths at
/// the first weight listed alone, and with one width choose nothing.
fn row_executions(args: &BenchSpec, row: &Row) -> Vec<Execution> {
    let all = executions(args);
    let first_weight = all[0].guidance;
    all.into_iter().filter(|e| row.action_d_of.is_none() || e.guidance == first_weight).collect()
}

/// Runs the validation rollouts of `policies` (--jobs at a time) and chooses each one's
/// execution, and a tuned row's candidate, printing what chose them.
pub fn choose(
    args: &BenchSpec,
    files: &TaskFiles,
    rows: &[Row],
    policies: &[PolicyKey],
    library: &Path,
    out: &mut dyn Write,
) -> Result<Choices, BenchError> {
    // A tuned row validates each candidate's policy, even at one execution.
    let jobs = policies
        .iter()
        .flat_map(|&(r, seed)| {
            rows[r].trained_policies().flat_map(move |row| {
                let executions = row_executions(args, row);
                let validated = executions.len() > 1 || !rows[r].candidates.is_empty();
                let executions = if validated { executions } else { vec![] };
                executions
                    .into_iter()
                    .map(move |execution| files.rollouts(args, row, seed, Scenes::Validation, execution))
            })
        })
        .filter_map(|(run, batch)| rollouts_job(&run, files.task, args, batch, library))
        .collect();
    run_jobs(jobs, args.jobs, out)?;

    let mut choices = Choices::default();
    for &(r, seed) in policies {
        let row = &rows[r];
        if !row.candidates.is_empty() {
            choose_candidate(args, files, row, (r, seed), &mut choices, out)?;
            continue;
        }
        let executions = row_executions(args, row);
        if executions.len() == 1 {
            choices.execution.insert((r, seed), executions[0]);
            choices.report.insert((r, seed), Value::Null);
            continue;
        }
        let (validated, execution) = validate(args, files, row, seed)?;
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
        let report = json!({
            "chosen_smooth_sigma": execution.smooth_sigma,
            "chosen_guidance": execution.guidance,
            "candidates": listed(&validated),
        });
        choices.report.insert((r, seed), report);
        if let Some(lead) = lead_within_chance(&validated) {
            let n = args.validation_rollouts;
            let _ = writeln!(
                out,
                "  (the best leads the next by {lead} of {n} validation scenes, within chance: --validation-rollouts {} would tell them apart better)",
                2 * n
            );
        }
        choices.execution.insert((r, seed), execution);
    }
    Ok(choices)
}

/// A tuned row: each candidate at its own best execution, then the fastest near the best.
fn choose_candidate(
    args: &BenchSpec,
    files: &TaskFiles,
    row: &Row,
    (r, seed): PolicyKey,
    choices: &mut Choices,
    out: &mut dyn Write,
) -> Result<(), BenchError> {
    let mut tried = Vec::new();
    for candidate in &row.candidates {
        let (validated, execution) = validate(args, files, candidate, seed)?;
        let best = validated.iter().position(|(e, _)| *e == execution).unwrap_or(0);
        tried.push((short_rates(candidate.rates()), validated, best));
    }
    let bests: Vec<Evaluated> = tried.iter().map(|(_, validated, best)| validated[*best].1.clone()).collect();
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
    let rate_candidates: Vec<Value> = row
        .candidates
        .iter()
        .zip(&tried)
        .map(|(candidate, (_, validated, best))| {
            json!({
                "rates": candidate.rates(),
                "chosen_smooth_sigma": validated[*best].0.smooth_sigma,
                "chosen_guidance": validated[*best].0.guidance,
                "candidates": listed(validated),
            })
        })
        .collect();
    let report = json!({
        "chosen_rates": row.candidates[k].rates(),
        "chosen_smooth_sigma": execution.smooth_sigma,
        "chosen_guidance": execution.guidance,
        "tolerance": TUNED_TOLERANCE,
        "rate_candidates": rate_candidates,
    });
    choices.report.insert((r, seed), report);
    choices.execution.insert((r, seed), execution);
    choices.candidate.insert((r, seed), k);
    Ok(())
}

/// One policy's validation rollouts at each of its executions, and the one it chose.
fn validate(
    args: &BenchSpec,
    files: &TaskFiles,
    row: &Row,
    seed: usize,
) -> Result<(Vec<(Execution, Evaluated)>, Execution), BenchError> {
    let mut validated = Vec::new();
    for execution in row_executions(args, row) {
        let (run, batch) = files.rollouts(args, row, seed, Scenes::Validation, execution);
        validated.push((execution, read_evaluation(&rollouts_file(&run, args, batch))?));
    }
    let execution = choose_setting(&validated);
    Ok((validated, execution))
}

/// Each execution validated, as the cell lists it.
fn listed(validated: &[(Execution, Evaluated)]) -> Value {
    json!(validated
        .iter()
        .map(|(execution, e)| json!({
            "smooth_sigma": execution.smooth_sigma, "guidance": execution.guidance,
            "successes": e.successes, "rollouts": e.rollouts,
            "completion_time_s": mean_se(&e.times_s).0,
        }))
        .collect::<Vec<_>>())
}
