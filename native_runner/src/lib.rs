//! The `volt` command's library: everything the binary does, callable in-process by tests.
//!
//! - [`cli`]: argument parsing; `commands`: what each subcommand does.
//! - [`dataset`]: datasets on disk (MCAP, LeRobot, robomimic and ALOHA HDF5): reading, writing, frames.
//! - [`labels_input`]: reading label files, raw VLM replies and saved responses.
//! - [`matrix_input`]: numeric tables from .csv, .npy and .json.
//! - [`offscreen`]: the simulated cameras rendered offscreen with wgpu.
//! - [`prompt_dir`]: prompt templates and examples from a directory.
//! - [`vlm_client`]: chat completions against vLLM servers, with retries.
//! - [`desktop`]: the desktop window of the label editor.
//! - [`policy`]: the diffusion policy: network, training, ONNX export and inference.

pub mod catalog;
pub mod cli;
mod commands;
pub mod dataset;
pub mod desktop;
pub mod error;
#[cfg(feature = "franka")]
pub mod franka_arm;
pub mod labels_input;
pub mod matrix_input;
pub mod offscreen;
pub mod policy;
pub mod prompt_dir;
pub mod robots;
pub mod vlm_client;

/// The object layouts of a `volt sim demos` directory's sim.json.
pub use commands::sim::read_layouts;
