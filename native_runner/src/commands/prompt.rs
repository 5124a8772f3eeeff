//! `volt prompt`: the VLM prompt for a task as it would be sent, with its hash
//! (`volt_label::prompts`); and `volt examples`: in-context examples for the VLM from labelled
//! episodes, laid out like `prompts/examples/` (`volt_label::examples`).

use clap::Args;
use volt_datasets::Dataset;
use volt_label::examples::{write_examples, ExamplesSettings};
use volt_label::prompts::{print_prompt, ExamplesChoice, PromptChoice, PromptSettings, PromptSource};

use super::dataset::RecordingArgs;
use super::prelude::*;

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
    let source = PromptSource { wording: args.prompt, dir: args.prompts.clone(), examples: Some(args.examples) };
    let settings =
        PromptSettings { source, task: args.task.clone(), video_length_s: args.video_length, json: args.json };
    print_prompt(&settings, out, err)?;
    Ok(0)
}

/// `volt examples`.
pub(crate) fn examples(args: &ExamplesArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    // A bad --fps is told before the dataset is read.
    volt_label::check_video_fps(args.fps)?;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let settings = ExamplesSettings {
        labels_dir: args.labels.clone(),
        out_dir: args.out.clone(),
        force: args.force,
        camera: args.camera.clone(),
        video_fps: args.fps,
        max_side_px: args.max_side,
    };
    write_examples(&dataset, &settings, out)?;
    Ok(0)
}
