//! `volt resample`: the dataset resampled by its labels, written in its own format (MCAP →
//! MCAP, LeRobot → LeRobot v3.0, robomimic → robomimic, ALOHA → ALOHA) or converted with
//! `--format` between any two of them; into an output directory that appears whole or not at
//! all.

use clap::Args;

use super::dataset::RecordingArgs;
use super::prelude::*;
use volt_datasets::resample_write::{write_resampled, OutputFormat, ResampleSpec, VersionChoice};
use volt_datasets::Dataset;

#[derive(Args, Debug)]
pub struct ResampleArgs {
    /// The dataset: MCAP (a file or a directory of them), LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    /// A labels directory (`<episode id>.labels.json` per episode) or, for a one-episode
    /// dataset, one label file.
    #[arg(long)]
    pub labels: PathBuf,
    /// Downsampling rate per kind, e.g. speed-up=4,maintain-speed=2 (×1 keeps every frame).
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: Rates,
    #[arg(long, value_enum, default_value = "all")]
    pub versions: VersionChoice,
    /// Steps over which the rate changes at a boundary (e.g. 1 gives 4→3→2).
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// The output dataset directory (written whole, or not at all).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    /// Output format (default: the input's).
    #[arg(long, value_enum)]
    pub format: Option<OutputFormat>,
    /// MCAP chunk compression: zstd, lz4 or none (default: the input's).
    #[arg(long)]
    pub compression: Option<String>,
    /// The task description of episodes that have none (MCAP → LeRobot needs one).
    #[arg(long)]
    pub task: Option<String>,
    /// The codec of videos encoded from MCAP images (av1, h264, hevc, vp9).
    #[arg(long, default_value = "av1")]
    pub video_codec: String,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// `volt resample`.
pub(crate) fn run(args: &ResampleArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let spec = ResampleSpec {
        path: args.path.clone(),
        labels: args.labels.clone(),
        rates: args.rates,
        versions: args.versions,
        ramp_steps: args.ramp,
        out: args.out.clone(),
        force: args.force,
        format: args.format,
        compression: args.compression.clone(),
        task: args.task.clone(),
        video_codec: args.video_codec.clone(),
    };
    write_resampled(&spec, &dataset, out, err)?;
    Ok(0)
}
