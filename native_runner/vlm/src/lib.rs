//! The VLM labeller's native half: chat completions against vLLM's OpenAI-compatible servers
//! with retries and failover ([`client`]), and prompt sets and in-context examples read from a
//! directory laid out like `prompts/` ([`prompt_dir`]). The requests themselves and the
//! parsing of replies are `volt_core::vlm` (pure, shared with the browser).

pub mod client;
pub mod prompt_dir;

use std::fmt;
use std::path::Path;

use volt_files::FileError;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VlmError {
    /// A prompt or example file that cannot be read or does not parse.
    #[error(transparent)]
    File(#[from] FileError),
    /// A prompt set or example that does not fit what the labeller needs.
    #[error("{0}")]
    Invalid(String),
}

impl VlmError {
    /// A problem with a file: `<path>: <problem>`.
    pub fn file(path: &Path, problem: impl fmt::Display) -> Self {
        VlmError::File(FileError::new(path, problem))
    }
}
