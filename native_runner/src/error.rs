//! The one error type of the command line: a single line naming the file and the problem.
//! Every such error exits with status 2.

use std::fmt;
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CliError {
    pub message: String,
}

impl CliError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        CliError { message: format!("{}: {problem}", path.display()) }
    }

    /// A problem with the arguments.
    pub fn usage(problem: impl fmt::Display) -> Self {
        CliError { message: problem.to_string() }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CliError {}

impl From<volt_files::FileError> for CliError {
    fn from(error: volt_files::FileError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_datasets::DatasetError> for CliError {
    fn from(error: volt_datasets::DatasetError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_render::RenderError> for CliError {
    fn from(error: volt_render::RenderError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_policy::PolicyError> for CliError {
    fn from(error: volt_policy::PolicyError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_vlm::VlmError> for CliError {
    fn from(error: volt_vlm::VlmError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_serve::ServeError> for CliError {
    fn from(error: volt_serve::ServeError) -> Self {
        CliError { message: error.to_string() }
    }
}

impl From<volt_bench::BenchError> for CliError {
    fn from(error: volt_bench::BenchError) -> Self {
        CliError { message: error.to_string() }
    }
}
