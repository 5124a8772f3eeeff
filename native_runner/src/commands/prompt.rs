//! `volt prompt`: the VLM prompt for a task as it would be sent, with its hash.

use super::dataset::RecordingArgs;
use super::prelude::*;
use clap::Args;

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
    pub fn embedded(self) -> volt_core::vlm::prompts::PromptSet {
        match self {
            PromptChoice::Paper => volt_core::vlm::prompts::PromptSet::paper(),
            PromptChoice::VoltRs => volt_core::vlm::prompts::PromptSet::volt_rs(),
            PromptChoice::Simple => volt_core::vlm::prompts::PromptSet::simple(),
        }
    }
}

/// A length of video: seconds (`20`, `19.5`) or `mm:ss.ff` (`00:20.00`).
fn video_length_s(text: &str) -> Result<f64, String> {
    let parsed = volt_core::labels::timecode::parse_timecode(text).map_err(|e| e.to_string())?;
    if parsed.form == volt_core::labels::timecode::TimeForm::FrameNumber {
        return Err(format!("{text:?} is a frame number; give seconds or mm:ss.ff"));
    }
    if !(parsed.value.is_finite() && parsed.value > 0.0) {
        return Err(format!("{text:?}: the video must be longer than zero"));
    }
    Ok(parsed.value)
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

#[derive(Args, Debug)]
pub struct ExamplesArgs {
    /// The dataset (any kind `volt info` reads).
    pub path: PathBuf,
    /// The labels directory (<episode id>.labels.json); episodes without one are left out.
    #[arg(long)]
    pub labels: PathBuf,
    /// The examples directory to write (<episode id>.json and .mp4).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub force: bool,
    /// The camera shown (default: the first fixed one).
    #[arg(long)]
    pub camera: Option<String>,
    /// Frames per second of the video (the labeller's --fps).
    #[arg(long, default_value_t = 2.0)]
    pub fps: f64,
    /// Frames scaled down to at most this many pixels on their longer side.
    #[arg(long, default_value_t = 640)]
    pub max_side: u32,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Args, Debug)]
pub struct PromptArgs {
    /// The task description given to the VLM.
    #[arg(long)]
    pub task: String,
    /// Length of the video, in seconds or as mm:ss.ff (the user prompt says `00:00.00 - <length>`).
    #[arg(long, value_parser = video_length_s)]
    pub video_length: f64,
    #[arg(long, value_enum, default_value = "paper")]
    pub prompt: PromptChoice,
    /// A directory laid out like prompts/ (system.md, user.md, examples/) to use instead.
    #[arg(long, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Examples shown (video and text render the same text; none leaves them out).
    #[arg(long, value_enum, default_value = "video")]
    pub examples: ExamplesChoice,
    /// Print the rendered prompt as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `volt prompt`.
pub(crate) fn run(args: &PromptArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let set = match &args.prompts {
        Some(dir) => volt_vlm::prompt_dir::load_prompt_set(dir)?,
        None => args.prompt.embedded(),
    };
    let examples = match args.examples {
        ExamplesChoice::Text | ExamplesChoice::Video => volt_vlm::prompt_dir::load_examples(args.prompts.as_deref())?,
        ExamplesChoice::None => Vec::new(),
    };
    let (kept, left_out) = volt_core::vlm::prompts::examples_for(&examples, &args.task);
    for name in &left_out {
        let _ = writeln!(err, "note: example {name} is of the target task itself; left out");
    }
    let rendered = volt_core::vlm::prompts::RenderedPrompt::new(&set, &kept, &args.task, args.video_length);
    if args.json {
        let report = json!({"prompt": set.name, "hash": rendered.hash(), "left_out": left_out, "rendered": rendered});
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("prompt serialises"));
        return Ok(0);
    }
    let _ = writeln!(out, "=== system ({})\n{}", set.name, rendered.system);
    for (i, turn) in rendered.examples.iter().enumerate() {
        let _ = writeln!(
            out,
            "\n=== example {} · user\n{}\n=== example {} · assistant\n{}",
            i + 1,
            turn.user,
            i + 1,
            turn.answer
        );
    }
    let _ = writeln!(out, "\n=== user\n{}\n\n{}", rendered.user, rendered.hash());
    Ok(0)
}
