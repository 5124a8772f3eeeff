//! The one error type of the command line: a single line naming the file and the problem;
//! the libraries' errors turn into it.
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

/// Every library's error becomes one line (`?` in a command), exit status 2.
macro_rules! from_library_errors {
    ($($error:ty),+ $(,)?) => {
        $(impl From<$error> for CliError {
            fn from(error: $error) -> Self {
                CliError { message: error.to_string() }
            }
        })+
    };
}

from_library_errors!(
    volt_files::FileError,
    volt_datasets::DatasetError,
    volt_policy::PolicyError,
    volt_label::LabelError,
    volt_sim::SimError,
    volt_serve::ServeError,
    volt_bench::BenchError,
);
