//! `volt info` and `volt frames`: looking into a dataset of any format, and exporting one
//! camera's frames as JPEG files.

use clap::Args;
use volt_core::episode::CameraRole;

use super::prelude::*;
use volt_datasets::frames::{jpeg_frames, picks_at, write_jpegs};
use volt_datasets::info::{describe, role_name};
use volt_datasets::mcap_read::{ReadOptions, TimeBase};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::topics::TopicOverrides;
use volt_datasets::Dataset;

/// How to read a recording: the control rate, the clock, and which topic is what.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Reading MCAP recordings")]
pub struct RecordingArgs {
    /// The control rate in Hz: MCAP streams are aligned onto it (default 20); for HDF5 it
    /// overrides the file's (robomimic: env_args control_freq, else 20; ALOHA: 50, as ACT
    /// records). LeRobot datasets keep their own fps.
    #[arg(long)]
    pub rate: Option<f64>,
    /// The clock that places messages: the MCAP log time or the header stamps.
    #[arg(long, value_enum, default_value = "log")]
    pub time: TimeBase,
    /// Topic roles instead of the detected ones, e.g.
    /// state=/joint_states,action=/joint_command,gripper=/gripper,camera.top=/cam_high/image_raw/compressed,marker=/episode_start
    /// ("none" turns a role off).
    #[arg(long, value_name = "KEY=TOPIC,...")]
    pub topics: Option<String>,
    /// Camera roles instead of the guessed ones, e.g. top=fixed,hand=wrist.
    #[arg(long, value_name = "NAME=fixed|wrist,...")]
    pub camera_role: Option<String>,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// An .mcap file or a directory of them.
    pub path: PathBuf,
    #[command(flatten)]
    pub recording: RecordingArgs,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct FramesArgs {
    /// The dataset: an .mcap file or a directory of them.
    pub path: PathBuf,
    /// Episode id or index (needed when the dataset has several).
    #[arg(long)]
    pub episode: Option<String>,
    /// Camera name (default: the first fixed camera).
    #[arg(long)]
    pub camera: Option<String>,
    /// Frames per second to export (default: the episode's rate).
    #[arg(long)]
    pub fps: Option<f64>,
    /// JPEG quality for images that are not JPEG already.
    #[arg(long, default_value_t = 90)]
    pub quality: u8,
    /// The directory to write frame_000000.jpg … and frames.json into.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

impl RecordingArgs {
    pub(crate) fn read_options(&self) -> Result<ReadOptions, CliError> {
        if let Some(rate) = self.rate.filter(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(CliError::usage(format!("--rate {rate}: give the control rate in Hz, e.g. --rate 20")));
        }
        let overrides =
            TopicOverrides::parse(self.topics.as_deref(), self.camera_role.as_deref()).map_err(CliError::usage)?;
        Ok(ReadOptions { rate_hz: self.rate, time_base: self.time, overrides })
    }
}

/// Every episode of a dataset, in order.
pub(crate) fn read_episodes(path: &Path, args: &RecordingArgs) -> Result<Vec<volt_core::episode::Episode>, CliError> {
    let dataset = Dataset::open(path, &args.read_options()?)?;
    Ok(dataset.episodes().into_iter().cloned().collect())
}

/// `volt info`.
pub(crate) fn info(args: &InfoArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    describe(&dataset, &args.path, args.json, out);
    Ok(0)
}

/// `volt frames`.
pub(crate) fn frames(args: &FramesArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let all = dataset.episodes();
    let ids = || all.iter().map(|e| e.id.clone()).collect::<Vec<_>>().join(", ");
    let number = match &args.episode {
        None if all.len() == 1 => 0,
        None => {
            return Err(CliError::usage(format!(
                "the dataset has {} episodes; choose one with --episode ({})",
                all.len(),
                ids()
            )))
        }
        Some(wanted) => all
            .iter()
            .position(|e| &e.id == wanted)
            .or_else(|| wanted.parse::<usize>().ok().filter(|k| *k < all.len()))
            .ok_or_else(|| CliError::usage(format!("--episode {wanted}: no such episode ({})", ids())))?,
    };
    let ep = all[number];
    let names = || ep.cameras.iter().map(|c| c.name.clone()).collect::<Vec<_>>().join(", ");
    let camera =
        match &args.camera {
            Some(name) => ep.cameras.iter().find(|c| &c.name == name).ok_or_else(|| {
                CliError::usage(format!("--camera {name}: episode {} has cameras {}", ep.id, names()))
            })?,
            None => ep
                .cameras
                .iter()
                .find(|c| c.role == CameraRole::Fixed)
                .or(ep.cameras.first())
                .ok_or_else(|| CliError::usage(format!("episode {} has no camera", ep.id)))?,
        };
    let fps = args.fps.unwrap_or(ep.fps);
    if !(fps.is_finite() && fps > 0.0) {
        return Err(CliError::usage(format!("--fps {fps}: give a positive frame rate")));
    }
    if !(1..=100).contains(&args.quality) {
        return Err(CliError::usage("--quality must be between 1 and 100"));
    }
    let picks = picks_at(ep.frame_count(), ep.fps, fps);
    let jpegs = jpeg_frames(&dataset, number, &camera.name, &picks, args.quality)?;
    let output = OutputDir::create(&args.out, args.force)?;
    let files = write_jpegs(output.path(), &jpegs)?;
    let index: Vec<serde_json::Value> = files
        .iter()
        .zip(&picks)
        .enumerate()
        .map(|(k, (file, frame))| json!({"file": file, "time_s": k as f64 / fps, "source_frame": frame}))
        .collect();
    let manifest = json!({
        "episode": ep.id, "camera": camera.name, "role": role_name(camera.role), "fps": fps,
        "source_fps": ep.fps, "source_frames": ep.frame_count(), "frames": index,
    });
    write_json_atomic(&output.path().join("frames.json"), &manifest)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} frames of {} ({}) at {fps} fps", target.display(), picks.len(), camera.name, ep.id);
    Ok(0)
}
