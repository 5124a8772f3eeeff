//! The experiment runner behind `volt bench policies`: the paper's comparison in simulation.
//! [`policies::run`] plans each task's rows ([`plan`], [`rows`]), runs the `volt` calls that
//! record demos, label, train and export ([`training`]) and roll out ([`rollouts`]; [`jobs`] as
//! child processes, [`steps`] in this process through the binary's dispatcher), chooses each
//! policy's execution on validation scenes ([`validation`]), and writes each (row, training
//! seed) as a committed cell ([`cells`]), and the tables from the cells ([`table`]),
//! statistics ([`stats`]) and figures ([`report`]). [`demo`] is `volt demo`'s steps on
//! simulated demos.

pub mod cells;
pub mod demo;
pub mod jobs;
pub mod plan;
pub mod policies;
pub mod report;
pub mod rollouts;
pub mod rows;
pub mod stats;
pub mod steps;
pub mod table;
#[cfg(test)]
mod tests;
pub mod training;
pub mod validation;

use std::fmt;
use std::path::{Path, PathBuf};

use volt_core::sim::tasks::TaskKind;
use volt_datasets::DatasetError;
use volt_files::FileError;
use volt_policy::PolicyError;

/// What a run of the comparison is asked for (`volt bench policies`' flags, parsed).
#[derive(Clone, Debug)]
pub struct BenchSpec {
    pub tasks: Vec<TaskKind>,
    /// The training preset's name (`cpu`, `paper`).
    pub preset: String,
    /// Demos recorded per task.
    pub demos: usize,
    /// Training seeds per row.
    pub seeds: usize,
    /// Evaluation rollouts per policy.
    pub rollouts: usize,
    /// Optimiser steps (else the preset's, or the `cpu` preset's per-task steps).
    pub steps: Option<u64>,
    /// Control periods a rollout may take; None: each task's own ([`rows::default_max_steps`]).
    pub max_steps: Option<usize>,
    /// Chunk smoothing widths in periods: one, or several chosen between on validation scenes.
    pub smooth_sigma: Vec<f64>,
    /// EAG guidance weights: one, or several chosen between on validation scenes (with each
    /// width).
    pub guidance: Vec<f64>,
    pub validation_rollouts: usize,
    pub blend_steps: usize,
    /// The vLLM server that labels the demos for the VLM row.
    pub endpoint: Option<String>,
    pub model: Option<String>,
    pub out: PathBuf,
    /// Trainings and rollout batches run at once.
    pub jobs: usize,
    /// `--rows`: a comma-separated list of row keys (every row without it).
    pub rows: Option<String>,
    pub onnxruntime: Option<PathBuf>,
    /// The training device (`cpu`, `wgpu`, `cuda`).
    pub device: String,
    /// Where the committed cells are read and written.
    pub cells: PathBuf,
    /// Render the report from the cells alone: train and run nothing.
    pub report_only: bool,
}

impl BenchSpec {
    /// The control periods a rollout of `task` may take: `--max-steps`, else the task's own.
    pub fn max_steps(&self, task: TaskKind) -> usize {
        self.max_steps.unwrap_or_else(|| rows::default_max_steps(task))
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BenchError {
    /// A file the bench wrote or reads back (a report, a log, a run) that is missing or wrong.
    #[error(transparent)]
    File(#[from] FileError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// Settings that do not fit, or a step that failed.
    #[error("{0}")]
    Invalid(String),
}

impl BenchError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        BenchError::File(FileError::new(path, problem))
    }

    /// Settings that do not fit, or a step that failed.
    pub fn invalid(problem: impl fmt::Display) -> Self {
        BenchError::Invalid(problem.to_string())
    }
}
