//! The prompt the VLM is sent: its wording (embedded, or a directory laid out like
//! `prompts/`) and its in-context examples, and `volt prompt`'s rendering of it for a task.

use std::io::Write;
use std::path::PathBuf;

use serde_json::json;
use volt_core::vlm::prompts::{examples_for, Example, PromptSet, RenderedPrompt};
use volt_vlm::prompt_dir::{load_examples, load_prompt_set};
use volt_vlm::VlmError;

use crate::LabelError;

/// Which prompt wording to use.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PromptChoice {
    /// The VOLT paper's system and user prompts, word for word (prompts/).
    Paper,
    /// VOLT-rs's own wording of the paper's rules (prompts/volt-rs/).
    VoltRs,
    /// The ablation's goal-only prompt (prompts/simple/).
    Simple,
}

impl PromptChoice {
    /// The embedded prompt set of this name.
    pub fn embedded(self) -> PromptSet {
        match self {
            PromptChoice::Paper => PromptSet::paper(),
            PromptChoice::VoltRs => PromptSet::volt_rs(),
            PromptChoice::Simple => PromptSet::simple(),
        }
    }
}

/// How in-context examples are shown.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExamplesChoice {
    /// Each example as a user turn with its video (an mp4 named by the example's "video",
    /// relative to the examples folder) and its JSON answer; examples without one go as text.
    Video,
    /// Each example as a user turn (text) and its JSON answer.
    Text,
    /// No examples.
    None,
}

/// Where the prompt comes from.
#[derive(Clone, Debug)]
pub struct PromptSource {
    pub wording: PromptChoice,
    /// A directory laid out like prompts/ (system.md, user.md, examples/) to use instead.
    pub dir: Option<PathBuf>,
    /// `None`: video where the examples have videos, else text.
    pub examples: Option<ExamplesChoice>,
}

impl PromptSource {
    /// The prompt set: the directory's, else the embedded wording.
    pub fn prompt_set(&self) -> Result<PromptSet, VlmError> {
        match &self.dir {
            Some(dir) => load_prompt_set(dir),
            None => Ok(self.wording.embedded()),
        }
    }

    /// The in-context examples by name: the directory's, else the bundled ones; none with
    /// [`ExamplesChoice::None`].
    pub fn examples(&self) -> Result<Vec<(String, Example)>, VlmError> {
        match self.examples {
            Some(ExamplesChoice::None) => Ok(Vec::new()),
            _ => load_examples(self.dir.as_deref()),
        }
    }
}

/// `volt prompt`: the prompt for one task.
#[derive(Clone, Debug)]
pub struct PromptSettings {
    pub source: PromptSource,
    /// The task description given to the VLM.
    pub task: String,
    /// The user prompt says `00:00.00 - <length>`.
    pub video_length_s: f64,
    /// As JSON instead of text.
    pub json: bool,
}

/// Prints the prompt as it would be sent, and its hash, on `out`; on `err` the examples left
/// out because they are of the task itself.
pub fn print_prompt(settings: &PromptSettings, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), LabelError> {
    let set = settings.source.prompt_set()?;
    let examples = settings.source.examples()?;
    let (kept, left_out) = examples_for(&examples, &settings.task);
    for name in &left_out {
        let _ = writeln!(err, "note: example {name} is of the target task itself; left out");
    }
    let rendered = RenderedPrompt::new(&set, &kept, &settings.task, settings.video_length_s);
    if settings.json {
        let report = json!({"prompt": set.name, "hash": rendered.hash(), "left_out": left_out, "rendered": rendered});
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("prompt serialises"));
        return Ok(());
    }
    let _ = writeln!(out, "=== system ({})\n{}", set.name, rendered.system);
    for (i, turn) in rendered.examples.iter().enumerate() {
        let n = i + 1;
        let _ = writeln!(out, "\n=== example {n} · user\n{}\n=== example {n} · assistant\n{}", turn.user, turn.answer);
    }
    let _ = writeln!(out, "\n=== user\n{}\n\n{}", rendered.user, rendered.hash());
    Ok(())
}
