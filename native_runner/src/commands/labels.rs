//! `volt labels check|show|compare`: reading, repairing, showing and comparing labellings.

use super::prelude::*;
use clap::Args;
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
    let options = input.reply_options()?;
    let (mut loaded, kind) = load(path, &options, &now())?;
    if kind == InputKind::LabelFile && input.applies_repairs() {
        // Label files were read strictly; apply the requested margin and minimum as well.
        let strict = NormalizeOptions { gap_tolerance_s: 0.0, ..options.normalize };
        let repaired = loaded.labels.renormalized(&strict).map_err(|e| CliError::file(path, e.to_string()))?;
        loaded.labels = repaired.labels;
        loaded.warnings.extend(repaired.warnings);
    }
    Ok((loaded, kind))
}

/// `volt labels check`.
pub(crate) fn check(args: &CheckArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    // A directory is checked file by file; all are read before anything is written.
    let (files, fix_dir) = if args.file.is_dir() {
        if let Some(dir) = args.fix.as_ref().filter(|d| !d.is_dir()) {
            return Err(CliError::file(dir, "is not a directory; with a labels directory, --fix names a directory"));
        }
        (label_files(&args.file)?, true)
    } else {
        (vec![args.file.clone()], false)
    };
    let mut checked = Vec::with_capacity(files.len());
    for path in files {
        let (mut loaded, kind) = load_input(&path, &args.input)?;
        if kind == InputKind::LabelFile {
            loaded.warnings.extend(file_name_warning(&path, &loaded.labels));
        }
        checked.push((path, loaded, kind));
    }
    let mut reports = Vec::new();
    let mut status = 0;
    for (path, loaded, kind) in &checked {
        let labels = &loaded.labels;
        let target = match &args.fix {
            Some(dir) if fix_dir => {
                Some(dir.join(labels_file_name(&labels.episode_id).map_err(|e| CliError::file(path, e))?))
            }
            other => other.clone(),
        };
        if let Some(target) = &target {
            write_atomic(target, labels.to_json().as_bytes())?;
        }
        let clean = loaded.warnings.is_empty();
        status = status.max(if clean { 0 } else { 1 });
        if args.json {
            reports.push(json!({
                "file": path.display().to_string(),
                "input": kind.as_str(),
                "clean": clean,
                "episode_id": labels.episode_id,
                "segments": labels.segments.len(),
                "warnings": loaded.warnings,
                "fixed": target.as_ref().map(|p| p.display().to_string()),
            }));
            continue;
        }
        print_warnings(err, path, &loaded.warnings);
        let _ = writeln!(
            out,
            "{}: {} ({}): episode {}, {} segments over {} frames ({} at {} fps), {} repairs{}",
            if clean { "ok" } else { "needs repair" },
            path.display(),
            kind.as_str(),
            labels.episode_id,
            labels.segments.len(),
            labels.frame_count,
            format_timecode(labels.duration_s()),
            labels.fps,
            loaded.warnings.len(),
            match &target {
                Some(target) => format!("; normalised labels written to {}", target.display()),
                None if !clean => "; --fix OUT writes the repaired file".to_string(),
                None => String::new(),
            }
        );
    }
    if args.json {
        let value = if fix_dir { serde_json::Value::Array(reports) } else { reports.remove(0) };
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&value).expect("report serialises"));
    }
    Ok(status)
}

/// `volt labels show`.
pub(crate) fn show(args: &ShowArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let (loaded, _) = load_input(&args.file, &args.input)?;
    print_warnings(err, &args.file, &loaded.warnings);
    let _ = write!(out, "{}", timeline_text(&loaded.labels, args.reasoning));
    Ok(0)
}

/// The text timeline `volt labels show` prints.
fn timeline_text(labels: &Labels, with_reasoning: bool) -> String {
    const WIDTH: u64 = 64;
    let p = &labels.provenance;
    let mut text = format!(
        "{} · {} frames · {} at {} fps · {} {}{}\n",
        labels.episode_id,
        labels.frame_count,
        format_timecode(labels.duration_s()),
        labels.fps,
        p.labeller,
        p.labeller_version,
        p.model.as_ref().map(|m| format!(" · {m}")).unwrap_or_default()
    );
    let bar: String = (0..WIDTH)
        .map(|column| {
            let frame = ((2 * column + 1) * labels.frame_count / (2 * WIDTH)).min(labels.frame_count - 1);
            match labels.segment_at(frame).map(|s| s.kind) {
                Some(SegmentKind::SpeedUp) => '>',
                Some(SegmentKind::MaintainSpeed) => '=',
                None => ' ',
            }
        })
        .collect();
    text.push_str(&format!("|{bar}|   > speed-up   = maintain-speed\n"));
    text.push_str(&format!("{:>3}  {:<15} {:<9} {:<9} {:>6}  subtask\n", "#", "kind", "start", "end", "frames"));
    for (i, s) in labels.segments.iter().enumerate() {
        text.push_str(&format!(
            "{:>3}  {:<15} {:<9} {:<9} {:>6}  {}\n",
            i + 1,
            s.kind.as_str(),
            format_frame(s.start_frame, labels.fps),
            format_frame(s.end_frame, labels.fps),
            s.len_frames(),
            s.subtask
        ));
        if with_reasoning && !s.reasoning.is_empty() {
            text.push_str(&format!("{:>5}{}\n", "", s.reasoning));
        }
    }
    text
}

/// `volt labels compare`.
pub(crate) fn compare(args: &CompareArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    use volt_core::labels::agreement::compare;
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
    let iou = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
    let _ = writeln!(
        out,
        "{:<24} {:>7} {:>9} {:>9} {:>9} {:>17} {:>9}",
        "episode", "frames", "accuracy", "IoU up", "IoU keep", "boundary mean/max", "switches"
    );
    for (id, r) in &results {
        let boundary = match (r.boundary_distance_mean_frames, r.boundary_distance_max_frames) {
            (Some(mean), Some(max)) => format!("{mean:.1}/{max}"),
            _ => "-".to_string(),
        };
        let _ = writeln!(
            out,
            "{:<24} {:>7} {:>9.3} {:>9} {:>9} {:>17} {:>9}",
            id,
            r.frames,
            r.frame_accuracy,
            iou(r.iou[&SegmentKind::SpeedUp]),
            iou(r.iou[&SegmentKind::MaintainSpeed]),
            boundary,
            format!("{}/{}", r.switches.0, r.switches.1)
        );
    }
    let _ = writeln!(out, "{} episodes, {frames} frames: frame accuracy {accuracy:.3}", results.len());
    Ok(0)
}
