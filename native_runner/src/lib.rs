//! The `volt` command's library: everything the binary does, callable in-process by tests.
//!
//! - [`cli`]: argument parsing; `commands`: what each subcommand does.
//! - [`prompt_dir`]: prompt templates and examples from a directory.
//! - [`vlm_client`]: chat completions against vLLM servers, with retries.
//! - [`desktop`]: the desktop window of the label editor.
//! - [`policy`]: the diffusion policy: network, training, ONNX export and inference.

pub mod catalog;
pub mod cli;
mod commands;
pub mod desktop;
pub mod error;
#[cfg(feature = "franka")]
pub mod franka_arm;
pub mod policy;
pub mod prompt_dir;
pub mod robots;
pub mod vlm_client;
