//! The one error type of the policy crate: training, export, inference and deployment.

use std::fmt;
use std::path::Path;

use volt_datasets::DatasetError;
use volt_files::FileError;
use volt_render::RenderError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PolicyError {
    /// A file of a run (spec, checkpoint, model, loss curve) that cannot be read or written,
    /// or is not what it claims to be.
    #[error(transparent)]
    File(#[from] FileError),
    /// A dataset to train on that cannot be read (its episodes, labels, camera frames).
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The simulated cameras of a policy that sees images cannot be rendered.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A request that does not fit the run or the machine: a preset, a device, a shape.
    #[error("{0}")]
    Invalid(String),
}

/// The simulator's errors (recording a rollout's demo, writing its MCAP) are the same kinds.
impl From<volt_sim::SimError> for PolicyError {
    fn from(e: volt_sim::SimError) -> Self {
        match e {
            volt_sim::SimError::File(e) => PolicyError::File(e),
            volt_sim::SimError::Dataset(e) => PolicyError::Dataset(e),
            volt_sim::SimError::Render(e) => PolicyError::Render(e),
            volt_sim::SimError::Invalid(e) => PolicyError::Invalid(e),
        }
    }
}

impl PolicyError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        PolicyError::File(FileError::new(path, problem))
    }

    /// A request that does not fit the run or the machine.
    pub fn invalid(problem: impl fmt::Display) -> Self {
        PolicyError::Invalid(problem.to_string())
    }
}
