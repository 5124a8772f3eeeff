//! The label editor's back end over one dataset: [`catalog`] answers the editor's requests
//! (episodes, arrays, camera frames, labellings, saving the human one) and is what the
//! desktop window calls directly; [`server`] answers them over HTTP beside the built web app
//! (`volt serve`).

pub mod catalog;
pub mod server;

use std::fmt;
use std::path::Path;

use volt_datasets::DatasetError;
use volt_files::FileError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ServeError {
    /// A labels directory or file that cannot be read, created or written.
    #[error(transparent)]
    File(#[from] FileError),
    /// The dataset being served cannot be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Lanes or options that do not fit (a lane named "human", a missing directory).
    #[error("{0}")]
    Invalid(String),
    /// The HTTP server could not start or stopped with an error.
    #[error("{0}")]
    Server(String),
}

impl ServeError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        ServeError::File(FileError::new(path, problem))
    }
}
