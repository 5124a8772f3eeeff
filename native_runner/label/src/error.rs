//! The one error type of the labelling runs.

use std::fmt;
use std::path::Path;

use volt_datasets::DatasetError;
use volt_files::FileError;
use volt_policy::PolicyError;
use volt_vlm::VlmError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LabelError {
    /// A file that cannot be read or written, or is not what it claims to be.
    #[error(transparent)]
    File(#[from] FileError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Vlm(#[from] VlmError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// Settings that do not fit the run: a missing option, a bad value.
    #[error("{0}")]
    Invalid(String),
}

impl LabelError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        LabelError::File(FileError::new(path, problem))
    }

    /// Settings that do not fit the run.
    pub fn invalid(problem: impl fmt::Display) -> Self {
        LabelError::Invalid(problem.to_string())
    }
}
