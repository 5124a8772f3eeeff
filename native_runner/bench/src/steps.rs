//! Steps run in this process (a `volt` command printed, then run by the binary's dispatcher),
//! and the outputs of earlier steps read back: labels against the ground truth, replay
//! summaries, the demos' episodes, a training run's plan.

use std::io::Write;
use std::path::Path;

use volt_core::labels::agreement::compare;
use volt_core::labels::schema::SegmentKind;
use volt_datasets::labels_input::read_labellings;

use crate::BenchError;

/// The binary's dispatcher: runs a `volt` command line (program name first) in this process
/// and returns its exit status.
pub type Runner = fn(Vec<String>, &mut dyn Write, &mut dyn Write) -> i32;

/// Runs `volt ARGS` here through `run`, printing the command first; a failing step stops the
/// caller (the demo, the bench).
pub fn step(run: Runner, args: &[String], out: &mut dyn Write, err: &mut dyn Write) -> Result<(), BenchError> {
    let _ = writeln!(out, "\n$ volt {}", args.join(" "));
    let _ = out.flush();
    let argv: Vec<String> = std::iter::once("volt".to_string()).chain(args.iter().cloned()).collect();
    match run(argv, out, err) {
        0 => Ok(()),
        code => Err(BenchError::invalid(format!("stopped: `volt {}` exited with {code}", args.join(" ")))),
    }
}

/// A `volt` argument from text.
pub fn s(text: impl AsRef<str>) -> String {
    text.as_ref().to_string()
}

/// A `volt` argument from a path.
pub fn path(p: &Path) -> String {
    p.display().to_string()
}

/// Agreement of every episode's labels in `dir` with the ground truth in `truth`: (frame
/// accuracy over all frames, as `volt labels compare` counts it; mean IoU of maintain-speed over
/// the episodes where either labelling has some, 1 when none has).
pub fn agreement(dir: &Path, truth: &Path, err: &mut dyn Write) -> Result<(f64, f64), BenchError> {
    let (theirs, truths) = (read_labellings(dir, err)?, read_labellings(truth, err)?);
    let (mut same_frames, mut frames, mut ious) = (0.0, 0, Vec::new());
    for (id, truth_labels) in &truths {
        let labels = theirs.get(id).ok_or_else(|| BenchError::file(dir, format!("has no labels of episode {id}")))?;
        let a = compare(labels, truth_labels).map_err(|e| BenchError::file(dir, format!("episode {id}: {e}")))?;
        same_frames += a.frame_accuracy * a.frames as f64;
        frames += a.frames;
        ious.extend(a.iou.get(&SegmentKind::MaintainSpeed).copied().flatten());
    }
    let accuracy = if frames > 0 { same_frames / frames as f64 } else { 1.0 };
    let iou = if ious.is_empty() { 1.0 } else { ious.iter().sum::<f64>() / ious.len() as f64 };
    Ok((accuracy, iou))
}

/// (successes, episodes, mean speed-up, mean tracking error mm) of a replay report.
pub fn replay_summary(report: &Path) -> Result<(usize, usize, f64, f64), BenchError> {
    let value = volt_files::output::read_json(report)?;
    let replays = value["replays"].as_array().cloned().ok_or_else(|| {
        BenchError::file(
            report,
            "has no \"replays\" list (not a `volt sim replay --report` file); delete it to replay again",
        )
    })?;
    if let Some(k) = replays.iter().position(|r| r["report"]["success"].as_bool().is_none()) {
        return Err(BenchError::file(
            report,
            format!("replay {k} has no \"report\".\"success\"; delete the file to replay again"),
        ));
    }
    let n = replays.len().max(1) as f64;
    let successes = replays.iter().filter(|r| r["report"]["success"] == true).count();
    let speedup = replays
        .iter()
        .map(|r| r["source_duration_s"].as_f64().unwrap_or(0.0) / r["report"]["duration_s"].as_f64().unwrap_or(1.0))
        .sum::<f64>()
        / n;
    let tracking = replays.iter().map(|r| r["report"]["tcp_error_mean_mm"].as_f64().unwrap_or(0.0)).sum::<f64>() / n;
    Ok((successes, replays.len(), speedup, tracking))
}

/// Whether the demos recorded with cameras for the VLM (`filmed`, a `sim.json`) are the
/// policies' demos (`recorded`): the simulation is deterministic, so the same seeds give the same
/// episodes frame for frame, which the two files' episode lists (ids, frame counts, object
/// layouts) show; labels of other episodes would train the policies on misplaced phases.
pub fn same_episodes(recorded: &Path, filmed: &Path) -> Result<(), BenchError> {
    let episodes = |file: &Path| volt_files::output::read_json(file).map(|sim| sim["episodes"].clone());
    if episodes(recorded)? != episodes(filmed)? {
        return Err(BenchError::file(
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
pub fn planned_training(run: &Path) -> Option<(String, u64)> {
    let spec = volt_policy::train::read_spec(run).ok()?;
    Some((spec.preset.name, spec.total_steps))
}
