//! `volt labels check|show|compare`: reading, repairing, showing and comparing labellings.

use super::prelude::*;
use clap::Args;
use volt_datasets::labels_check::{check_labels, load_repaired, CheckSpec};
use volt_datasets::labels_input::ReplyOptions;

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The first labelling (file or labels directory), e.g. a human's.
    pub a: PathBuf,
    /// The second labelling (file or labels directory), e.g. the VLM's.
    pub b: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How to read an input that is a raw VLM reply rather than a label file.
#[derive(Args, Debug, Clone)]
pub struct InputArgs {
    /// Frame rate of the episode (needed for a raw reply).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Frame count of the episode (needed for a raw reply).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Frame rate of the video the VLM saw, if its reply gives frame numbers (e.g. 2).
    #[arg(long)]
    pub video_fps: Option<f64>,
    /// Episode id for a raw reply (default: the file name without its extensions).
    #[arg(long)]
    pub episode: Option<String>,
    /// Gaps up to this many seconds are closed silently (raw replies; label files use 0).
    #[arg(long, default_value_t = 0.5)]
    pub gap_tolerance: f64,
    /// Grow maintain-speed segments shorter than this many frames.
    #[arg(long, default_value_t = 0)]
    pub min_maintain: u64,
    /// Start each maintain-speed segment this many frames earlier (slow-down margin).
    #[arg(long, default_value_t = 0)]
    pub slowdown_margin: u64,
}

impl InputArgs {
    pub(crate) fn reply_options(&self) -> Result<ReplyOptions, CliError> {
        if let Some(fps) = self.fps.filter(|f| !(f.is_finite() && *f > 0.0)) {
            return Err(CliError::usage(format!("--fps {fps}: give a positive frame rate, e.g. --fps 20")));
        }
        if self.frames == Some(0) {
            return Err(CliError::usage("--frames 0: an episode has at least one frame"));
        }
        if !(self.gap_tolerance.is_finite() && self.gap_tolerance >= 0.0) {
            return Err(CliError::usage("--gap-tolerance must be a number of seconds ≥ 0"));
        }
        Ok(ReplyOptions {
            fps: self.fps,
            frames: self.frames,
            video_fps: self.video_fps,
            episode: self.episode.clone(),
            normalize: NormalizeOptions {
                gap_tolerance_s: self.gap_tolerance,
                min_maintain_frames: self.min_maintain,
                slowdown_margin_frames: self.slowdown_margin,
            },
        })
    }

    /// Label files are checked strictly, but the repair options still apply to them.
    pub(crate) fn applies_repairs(&self) -> bool {
        self.min_maintain > 0 || self.slowdown_margin > 0
    }
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// A label file (`*.labels.json`), a labels directory, a raw VLM reply, or a saved
    /// chat-completion response.
    pub file: PathBuf,
    #[command(flatten)]
    pub input: InputArgs,
    /// Write the normalised label file here (atomically); for a labels directory, a
    /// directory to write `<episode_id>.labels.json` files into.
    #[arg(long, value_name = "OUT")]
    pub fix: Option<PathBuf>,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ShowArgs {
    pub file: PathBuf,
    #[command(flatten)]
    pub input: InputArgs,
    /// Also print each segment's reasoning.
    #[arg(long)]
    pub reasoning: bool,
}

/// Reads a label file or a reply as the input options say; label files get the requested
/// slow-down margin and minimum maintain-speed length too.
pub(crate) fn load_input(path: &Path, input: &InputArgs) -> Result<(Normalized<Labels>, InputKind), CliError> {
    Ok(load_repaired(path, &input.reply_options()?, input.applies_repairs())?)
}

/// `volt labels check`.
pub(crate) fn check(args: &CheckArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let spec = CheckSpec {
        file: args.file.clone(),
        options: args.input.reply_options()?,
        repair_label_files: args.input.applies_repairs(),
        fix: args.fix.clone(),
        json: args.json,
    };
    Ok(if check_labels(&spec, out, err)? { 0 } else { 1 })
}

/// `volt labels show`.
pub(crate) fn show(args: &ShowArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let (loaded, _) = load_input(&args.file, &args.input)?;
    print_warnings(err, &args.file, &loaded.warnings);
    let _ = write!(out, "{}", volt_core::labels::timeline::timeline_text(&loaded.labels, args.reasoning));
    Ok(0)
}

/// `volt labels compare`.
pub(crate) fn compare(args: &CompareArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    use volt_core::labels::agreement::{agreement_table, compare};
    let (a, b) = (read_labellings(&args.a, err)?, read_labellings(&args.b, err)?);
    let mut results = Vec::new();
    for (id, left) in &a {
        let Some(right) = b.get(id) else {
            let _ = writeln!(err, "warning: episode {id} is in {} only", args.a.display());
            continue;
        };
        let agreement = compare(left, right).map_err(|e| CliError::file(&args.b, format!("episode {id}: {e}")))?;
        results.push((id.clone(), agreement));
    }
    for id in b.keys().filter(|id| !a.contains_key(*id)) {
        let _ = writeln!(err, "warning: episode {id} is in {} only", args.b.display());
    }
    if results.is_empty() {
        return Err(CliError::usage(format!("{} and {} share no episode", args.a.display(), args.b.display())));
    }
    let frames: u64 = results.iter().map(|(_, r)| r.frames).sum();
    let accuracy = results.iter().map(|(_, r)| r.frame_accuracy * r.frames as f64).sum::<f64>() / frames as f64;
    if args.json {
        let episodes: serde_json::Map<String, serde_json::Value> =
            results.iter().map(|(id, r)| (id.clone(), serde_json::to_value(r).expect("serialises"))).collect();
        let report = json!({"episodes": episodes, "frames": frames, "frame_accuracy": accuracy});
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("report serialises"));
        return Ok(0);
    }
    let _ = write!(out, "{}", agreement_table(&results));
    let _ = writeln!(out, "{} episodes, {frames} frames: frame accuracy {accuracy:.3}", results.len());
    Ok(0)
}
