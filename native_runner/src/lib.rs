//! The `volt` command's library: everything the binary does, callable in-process by tests.
//!
//! - [`cli`]: argument parsing; `commands`: what each subcommand does.

pub mod cli;
mod commands;
pub mod error;
