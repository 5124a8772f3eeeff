//! The one error type of the simulation runs.

use std::fmt;
use std::path::Path;

use volt_datasets::DatasetError;
use volt_files::FileError;
use volt_render::RenderError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimError {
    /// A file that cannot be read or written, or is not what it claims to be.
    #[error(transparent)]
    File(#[from] FileError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Render(#[from] RenderError),
    /// Settings that do not fit the run, or a task that cannot be simulated with them.
    #[error("{0}")]
    Invalid(String),
}

impl SimError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        SimError::File(FileError::new(path, problem))
    }

    /// Settings that do not fit the run.
    pub fn invalid(problem: impl fmt::Display) -> Self {
        SimError::Invalid(problem.to_string())
    }
}
