//! What every native crate does with files the same way, so an error always names the file:
//! atomic writes and JSON reads ([`output`]), PNG charts ([`plot`]), and the containment of
//! third-party decoders' panics on corrupt input ([`panics`]).

pub mod output;
pub mod panics;
pub mod plot;

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with one file: shown as `<path>: <problem>`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub problem: String,
}

impl FileError {
    pub fn new(path: &Path, problem: impl fmt::Display) -> Self {
        FileError { path: path.to_path_buf(), problem: problem.to_string() }
    }
}

/// Now, as written into provenance and history names: RFC 3339 in whole seconds (UTC).
pub fn now_rfc3339() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}
