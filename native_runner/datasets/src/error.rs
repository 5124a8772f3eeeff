//! The one error type of the dataset readers and writers.

use std::fmt;
use std::path::Path;

use volt_files::FileError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DatasetError {
    /// A file that cannot be read or written, or is not what it claims to be.
    #[error(transparent)]
    File(#[from] FileError),
    /// A request that does not fit the data: an unknown camera, a missing tool, a bad option.
    #[error("{0}")]
    Invalid(String),
}

impl DatasetError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        DatasetError::File(FileError::new(path, problem))
    }

    /// A request that does not fit the data.
    pub fn invalid(problem: impl fmt::Display) -> Self {
        DatasetError::Invalid(problem.to_string())
    }
}
