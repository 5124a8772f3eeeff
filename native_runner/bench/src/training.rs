//! The `volt train` and `volt export` jobs a task still needs. A policy (or its checkpoint) is
//! reused while it is newer than the demos and the labels it trains on and was planned with
//! this preset and these steps; an older one is trained again from the start.

use std::path::Path;

use volt_datasets::labels_input::LABEL_REPORT;

use crate::jobs::{fresh, Call, Job};
use crate::plan::TaskFiles;
use crate::rows::{task_training, Row};
use crate::steps::{path as p, planned_training, s};
use crate::BenchSpec;

/// The run's training report (`volt train --json`), in its directory.
pub const TRAIN_REPORT: &str = "train.json";

/// The job that trains and exports `row`'s policy of training seed `seed`; None when the
/// policy is not `needed`, when the row trains nothing of its own (Action-D) or when a
/// reusable policy is there.
pub fn training_job(args: &BenchSpec, files: &TaskFiles, row: &Row, seed: usize, needed: bool) -> Option<Job> {
    let (steps, action_space) = task_training(args, files.task);
    let run = files.policy_run(&row.run, seed);
    let onnx = run.join("policy.onnx");
    let label_report = row.train_labels().map(|dir| dir.join(LABEL_REPORT));
    let inputs: Vec<&Path> = [Some(files.recorded.as_path()), label_report.as_deref()].into_iter().flatten().collect();
    // The steps the run was planned for, when it was planned with this preset: a finished run
    // is reused at as many steps as asked, a checkpoint resumed towards as many or more.
    let planned = planned_training(&run).filter(|(preset, _)| *preset == args.preset).map(|(_, total)| total);
    let reusable = planned.is_some_and(|total| steps.is_none_or(|s| total == s));
    let resumable = planned.is_some_and(|total| steps.is_none_or(|s| total <= s));
    if row.action_d_of.is_some() || !needed || reusable && fresh(&onnx, &inputs) {
        return None;
    }
    let mut call = vec![s("train"), p(&files.demos), s("--out"), p(&run), s("--preset"), args.preset.clone()];
    call.extend([s("--seed"), seed.to_string(), s("--object-poses"), s("--hand-pose"), s("--cameras"), s("none")]);
    call.extend([s("--device"), args.device.clone(), s("--json")]);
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
    let calls = [Call { args: call, stdout: Some(run.join(TRAIN_REPORT)) }, Call { args: export, stdout: None }];
    Some(Job { log: run.join("volt.log"), calls: calls.into() })
}
