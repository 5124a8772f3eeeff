//! The commands behind `volt`'s subcommands, one module per group; [`crate::cli`] parses
//! the arguments and dispatches here.

pub(crate) mod app;
pub(crate) mod bench;
pub(crate) mod bench_policies;
pub(crate) mod dataset;
pub(crate) mod demo;
pub(crate) mod deploy;
pub(crate) mod label;
pub(crate) mod labels;
pub(crate) mod plan;
pub(crate) mod prompt;
pub(crate) mod resample;
pub(crate) mod serve;
pub(crate) mod sim;
pub(crate) mod train;
pub(crate) mod waypoints;

/// What the command modules use.
mod prelude {
    pub(crate) use std::io::Write;
    pub(crate) use std::path::{Path, PathBuf};

    pub(crate) use serde_json::json;
    pub(crate) use volt_core::labels::normalize::{NormalizeOptions, Normalized};
    pub(crate) use volt_core::labels::schema::Labels;
    pub(crate) use volt_core::resample::{plan, summarize, Rates};

    pub(crate) use crate::error::CliError;
    pub(crate) use volt_datasets::labels_input::{print_warnings, read_labellings, InputKind};
    pub(crate) use volt_files::output::write_json_atomic;
}
