//! `volt resample`: the dataset resampled by its labels, written in its own format (MCAP →
//! MCAP, LeRobot → LeRobot v3.0, robomimic → robomimic, ALOHA → ALOHA) or converted with
//! `--format` between any two of them; into an output directory that appears whole or not at
//! all.

use clap::Args;
use std::collections::BTreeMap;

use volt_core::episode::{Episode, Series};
use volt_core::resample::{version_labels, IndexMap, Version};

use super::dataset::RecordingArgs;
use super::dataset::ACTION_MEANING;
use super::prelude::*;
use volt_datasets::lerobot_read::VideoSpan;
use volt_datasets::lerobot_write::{self, LeRobotOutput, Source};
use volt_datasets::mcap_export::{self, ExportEpisode};
use volt_datasets::mcap_read::McapRecording;
use volt_datasets::mcap_write::{self, OutputEpisode};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::topics::ACTION_TOPIC;
use volt_datasets::{aloha, robomimic, Dataset, DatasetKind, ResampledOutput};

/// Which offset versions of a resampled demo to write.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersionChoice {
    /// Every offset version (Demo-D: n versions at rate n).
    All,
    /// Only version 0.
    First,
}

/// A dataset format.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// ROS 2 MCAP (one file per input file; converted inputs: one file).
    Mcap,
    /// LeRobot v3.0.
    Lerobot,
    /// One robomimic HDF5 file (`<name>.hdf5`).
    Robomimic,
    /// ALOHA HDF5: one `episode_N.hdf5` per output episode.
    Aloha,
}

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

/// The labels of an episode: the file itself, or `<dir>/<episode id>.labels.json`.
pub(crate) fn labels_for(path: &Path, ep: &Episode, only_episode: bool) -> Result<Labels, CliError> {
    if !path.exists() {
        return Err(CliError::file(path, "--labels: no such file or directory; give a labels directory (volt label … --out DIR) or, for a one-episode dataset, its label file"));
    }
    let file = if path.is_dir() {
        let name = labels_file_name(&ep.id).map_err(|e| CliError::file(path, e))?;
        let file = path.join(name);
        if !file.is_file() {
            return Err(CliError::file(
                &file,
                format!(
                    "no labels for episode {}; label it first (volt label …) or give its file with --labels",
                    ep.id
                ),
            ));
        }
        file
    } else {
        if !only_episode {
            return Err(CliError::file(
                path,
                "is one label file but the dataset has several episodes; give a labels directory",
            ));
        }
        path.to_path_buf()
    };
    let labels = read_episode_labels(&file, ep)?;
    Ok(labels)
}

/// `volt resample`.
pub(crate) fn run(args: &ResampleArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let rates = args.rates;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let wanted = args.format.unwrap_or(match dataset.kind() {
        DatasetKind::Mcap => OutputFormat::Mcap,
        DatasetKind::LeRobot => OutputFormat::Lerobot,
        DatasetKind::Robomimic => OutputFormat::Robomimic,
        DatasetKind::Aloha => OutputFormat::Aloha,
    });
    if args.compression.is_some() && wanted != OutputFormat::Mcap {
        return Err(CliError::usage("--compression is for MCAP output"));
    }
    match (&dataset, wanted) {
        (Dataset::Mcap(recordings), OutputFormat::Mcap) => mcap(args, rates, recordings, out, err),
        (_, OutputFormat::Mcap) => to_mcap(args, rates, &dataset, out, err),
        (Dataset::LeRobot(d), OutputFormat::Lerobot) => {
            let sources: Vec<Input> =
                d.episodes.iter().enumerate().map(|(k, e)| (&e.episode, Some(&e.videos), Some(&e.extras), k)).collect();
            lerobot(args, rates, &Source::LeRobot(d), &sources, &d.root, out, err)
        }
        (_, OutputFormat::Lerobot) => {
            let sources: Vec<Input> =
                dataset.episodes().into_iter().enumerate().map(|(k, e)| (e, None, None, k)).collect();
            let source = Source::Frames { frames: &dataset, codec: args.video_codec.clone() };
            lerobot(args, rates, &source, &sources, &args.path, out, err)
        }
        (_, OutputFormat::Robomimic) => to_robomimic(args, rates, &dataset, out, err),
        (_, OutputFormat::Aloha) => to_aloha(args, rates, &dataset, out, err),
    }
}

/// The name outputs converted from `path` are given: its file or directory name, without
/// the extension.
fn stem_of(path: &Path) -> String {
    path.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "dataset".into())
}

/// → robomimic: one file of demos, `<input name>.hdf5`.
fn to_robomimic(
    args: &ResampleArgs,
    rates: Rates,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let episodes = dataset.episodes();
    let outputs = resampled_outputs(args, rates, &episodes)?;
    let summaries: Vec<serde_json::Value> = outputs
        .iter()
        .enumerate()
        .map(|(k, o)| episode_summary(format!("demo_{k}"), o.source, o.version.offset, &o.resampled))
        .collect();
    let output = OutputDir::create(&args.out, args.force)?;
    let name = format!("{}.hdf5", stem_of(&args.path));
    let mut meta = volt_metadata(args, &args.path);
    let report = robomimic::write(dataset, &outputs, &output.path().join(&name), meta.clone())?;
    for (k, o) in outputs.iter().enumerate() {
        let _ = writeln!(
            err,
            "  demo_{k} (from {} version {}): {} → {} steps",
            o.source.id,
            o.version.offset,
            o.source.frame_count(),
            o.resampled.frame_count()
        );
    }
    let _ = writeln!(err, "  actions: {}", report.actions);
    if report.out_of_range > 0 {
        let _ = writeln!(
            err,
            "  warning: {} composed action values lie outside the controller's input range, which robosuite clips; lower the speed-up rate or train on abs_actions",
            report.out_of_range
        );
    }
    meta["actions"] = json!(report.actions);
    meta["actions_out_of_range"] = json!(report.out_of_range);
    meta["files"] = json!([{"source": args.path, "output": name, "episodes": summaries}]);
    write_json_atomic(&output.path().join("volt-resample.json"), &meta)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} demos, {} steps",
        args.path.display(),
        target.join(&name).display(),
        report.demos,
        report.steps
    );
    Ok(0)
}

/// → ALOHA: one `episode_N.hdf5` per output episode.
fn to_aloha(
    args: &ResampleArgs,
    rates: Rates,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let episodes = dataset.episodes();
    let outputs = resampled_outputs(args, rates, &episodes)?;
    let output = OutputDir::create(&args.out, args.force)?;
    let meta = volt_metadata(args, &args.path);
    let mut summaries = Vec::new();
    let mut steps = 0;
    for (k, o) in outputs.iter().enumerate() {
        let name = format!("episode_{k}");
        summaries.push(episode_summary(name.clone(), o.source, o.version.offset, &o.resampled));
        let action = aloha::write_episode(dataset, o, &output.path().join(format!("{name}.hdf5")), &meta)?;
        steps += o.resampled.frame_count();
        let _ = writeln!(
            err,
            "  {name} (from {} version {}): {} → {} steps; action: {action}",
            o.source.id,
            o.version.offset,
            o.source.frame_count(),
            o.resampled.frame_count()
        );
    }
    let mut summary = meta;
    summary["episodes"] = json!(summaries);
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    let target = output.commit()?;
    let _ =
        writeln!(out, "{} → {}: {} episodes, {steps} steps", args.path.display(), target.display(), summaries.len());
    Ok(0)
}

/// LeRobot, robomimic or ALOHA → MCAP (`--format mcap`): ROS 2 messages, JPEG images.
fn to_mcap(
    args: &ResampleArgs,
    rates: Rates,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let compression = match args.compression.as_deref() {
        Some(name) => mcap_write::compression(name).map_err(|e| CliError::usage(format!("--compression: {e}")))?,
        None => Some(mcap::Compression::Zstd),
    };
    let episodes = dataset.episodes();
    let outputs = planned_outputs(args, &episodes, &plan_all(args, rates, &episodes)?);
    let cameras: Vec<String> = episodes[0].cameras.iter().map(|c| c.name.clone()).collect();
    let output = OutputDir::create(&args.out, args.force)?;
    let stem = stem_of(&args.path);
    let name = format!("{stem}.mcap");
    let several = outputs.len() > 1;
    let summaries: Vec<serde_json::Value> = outputs
        .iter()
        .enumerate()
        .map(|(k, o)| {
            episode_summary(mcap_episode_id(&stem, k, outputs.len()), episodes[o.number], o.version, &o.resampled)
        })
        .collect();
    let metadata = mcap_metadata(args, &args.path, "/joint_command", "", &summaries);
    let exports = outputs.into_iter().map(|Planned { number, resampled, labels, .. }| {
        let picks = resampled.source_frames();
        let jpegs = cameras
            .iter()
            .map(|c| volt_datasets::frames::jpeg_frames(dataset, number, c, &picks, 90))
            .collect::<Result<Vec<_>, _>>()?;
        let _ = writeln!(
            err,
            "  {} (from {}): {} → {} frames",
            resampled.id,
            episodes[number].id,
            episodes[number].frame_count(),
            resampled.frame_count()
        );
        Ok(ExportEpisode { episode: resampled, labels: Some(labels), jpegs })
    });
    let bytes = mcap_export::write(&output.path().join(&name), exports, &cameras, compression, several, metadata)?;
    let mut summary = volt_metadata(args, &args.path);
    summary["files"] = json!([{"source": args.path, "output": name, "episodes": summaries}]);
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} episodes, {bytes} bytes",
        args.path.display(),
        target.join(&name).display(),
        summaries.len()
    );
    Ok(0)
}

/// One output episode: its id, its source, its version and where its steps come from, as
/// `volt-resample.json` and the output's metadata list them.
fn episode_summary(id: String, source: &Episode, version: usize, resampled: &Episode) -> serde_json::Value {
    json!({
        "id": id,
        "source_episode": source.id,
        "version": version,
        "frames": resampled.frame_count(),
        "duration_s": resampled.frame_count() as f64 / resampled.fps,
        "source_frames": source.frame_count(),
        "source_positions": resampled.source_position,
    })
}

/// The id of output episode `k` of `count` in an MCAP file named `stem`.
fn mcap_episode_id(stem: &str, k: usize, count: usize) -> String {
    if count == 1 {
        stem.to_string()
    } else {
        format!("{stem}#{k}")
    }
}

/// Every output episode, planned and resampled, for the HDF5 writers.
fn resampled_outputs<'a>(
    args: &ResampleArgs,
    rates: Rates,
    episodes: &[&'a Episode],
) -> Result<Vec<ResampledOutput<'a>>, CliError> {
    let planned = planned_outputs(args, episodes, &plan_all(args, rates, episodes)?);
    Ok(planned
        .into_iter()
        .map(|p| ResampledOutput {
            number: p.number,
            source: episodes[p.number],
            resampled: p.resampled,
            labels: p.labels,
            version: p.plan,
        })
        .collect())
}

/// One planned output episode.
struct Planned {
    /// The source episode's place in the list planned from.
    number: usize,
    version: usize,
    /// The version's steps.
    plan: Version,
    resampled: Episode,
    labels: Labels,
}

/// Every output episode in write order: version 0 of all episodes, then version 1, …
fn planned_outputs(args: &ResampleArgs, episodes: &[&Episode], plans: &[(Labels, IndexMap)]) -> Vec<Planned> {
    let mut outputs = Vec::new();
    for (number, (episode, (labels, map))) in episodes.iter().zip(plans).enumerate() {
        for version in chosen(args, map) {
            outputs.push(Planned {
                number,
                version: version.offset,
                plan: version.clone(),
                resampled: episode.resampled(version),
                labels: version_labels(labels, version),
            });
        }
    }
    outputs.sort_by_key(|o| o.version);
    outputs
}

/// The `volt` metadata record of an MCAP output.
fn mcap_metadata(
    args: &ResampleArgs,
    source: &Path,
    commanded_topic: &str,
    task: &str,
    episodes: &[serde_json::Value],
) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("action".to_string(), ACTION_MEANING.to_string()),
        ("action_topic".to_string(), ACTION_TOPIC.to_string()),
        ("commanded_topic".to_string(), commanded_topic.to_string()),
        ("rates".to_string(), args.rates.to_string()),
        ("ramp_steps".to_string(), args.ramp.to_string()),
        ("versions".to_string(), versions_name(args)),
        ("source".to_string(), source.display().to_string()),
        ("labels".to_string(), args.labels.display().to_string()),
        ("task".to_string(), task.to_string()),
        ("episodes".to_string(), serde_json::to_string(episodes).expect("JSON values serialise")),
    ])
}

fn versions_name(args: &ResampleArgs) -> String {
    clap::ValueEnum::to_possible_value(&args.versions).expect("no skipped variants").get_name().to_string()
}

/// Plans every episode from its labels; nothing is written yet.
fn plan_all(args: &ResampleArgs, rates: Rates, episodes: &[&Episode]) -> Result<Vec<(Labels, IndexMap)>, CliError> {
    episodes
        .iter()
        .map(|e| {
            let labels = labels_for(&args.labels, e, episodes.len() == 1)?;
            let map = plan(&labels, rates, args.ramp).map_err(|e| CliError::file(&args.labels, e))?;
            Ok((labels, map))
        })
        .collect()
}

fn chosen<'a>(args: &ResampleArgs, map: &'a IndexMap) -> &'a [Version] {
    if args.versions == VersionChoice::First {
        &map.versions[..1]
    } else {
        &map.versions[..]
    }
}

fn volt_metadata(args: &ResampleArgs, source: &Path) -> serde_json::Value {
    json!({
        "action": ACTION_MEANING,
        "rates": args.rates.to_string(),
        "ramp_steps": args.ramp,
        "versions": versions_name(args),
        "labels": args.labels,
        "source": source,
        "segment_kind": "volt.segment_kind: 1 = speed-up, 0 = maintain-speed (the opposite polarity of SAIL's precise flag)",
    })
}

/// A source episode: the episode, its videos and other columns (LeRobot), and its place in
/// [`Dataset::episodes`].
type Input<'a> = (&'a Episode, Option<&'a BTreeMap<String, VideoSpan>>, Option<&'a BTreeMap<String, Series>>, usize);

/// → LeRobot v3.0, from a LeRobot dataset or from MCAP recordings (`--format lerobot`).
fn lerobot(
    args: &ResampleArgs,
    rates: Rates,
    source: &Source,
    inputs: &[Input],
    source_path: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    volt_datasets::video::encoder_for(&args.video_codec).map_err(|e| CliError::usage(format!("--video-codec: {e}")))?;
    let episodes: Vec<&Episode> = inputs.iter().map(|(e, ..)| *e).collect();
    if let Some(e) = episodes.iter().find(|e| e.task.is_empty()) {
        if args.task.is_none() {
            return Err(CliError::file(
                source_path,
                format!("episode {} has no task description (MCAP metadata \"task\"); LeRobot needs one: give it with --task", e.id),
            ));
        }
    }
    if let Some(e) = episodes.iter().find(|e| e.cameras.len() != episodes[0].cameras.len()) {
        return Err(CliError::file(
            source_path,
            format!(
                "episode {} has other cameras than episode {}; one dataset needs the same cameras",
                e.id, episodes[0].id
            ),
        ));
    }
    let planned = planned_outputs(args, &episodes, &plan_all(args, rates, &episodes)?);
    let summaries: Vec<serde_json::Value> = planned
        .iter()
        .enumerate()
        .map(|(k, p)| episode_summary(format!("episode_{k:06}"), episodes[p.number], p.version, &p.resampled))
        .collect();
    let outputs: Vec<LeRobotOutput> = planned
        .into_iter()
        .map(|Planned { number, mut resampled, labels, .. }| {
            let (source, videos, extras, number) = inputs[number];
            if resampled.task.is_empty() {
                resampled.task = args.task.clone().unwrap_or_default();
            }
            LeRobotOutput { source, videos, extras, number, resampled, labels: Some(labels) }
        })
        .collect();
    let output = OutputDir::create(&args.out, args.force)?;
    let mut meta = volt_metadata(args, source_path);
    meta["episodes"] = json!(summaries);
    let report = lerobot_write::write(source, &outputs, output.path(), meta.clone())?;
    for (k, o) in outputs.iter().enumerate() {
        let _ = writeln!(
            err,
            "  episode_{k:06} (from {}): {} → {} frames, {:.2} s",
            o.source.id,
            o.source.frame_count(),
            o.resampled.frame_count(),
            o.resampled.frame_count() as f64 / o.resampled.fps
        );
    }
    write_json_atomic(&output.path().join("meta/volt/resample.json"), &meta)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} episodes, {} frames, videos {}",
        source_path.display(),
        target.display(),
        report.episodes,
        report.frames,
        if report.videos_copied { "copied" } else { "re-encoded" }
    );
    Ok(0)
}

/// MCAP → MCAP.
fn mcap(
    args: &ResampleArgs,
    rates: Rates,
    recordings: &[McapRecording],
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let compression_override = args
        .compression
        .as_deref()
        .map(mcap_write::compression)
        .transpose()
        .map_err(|e| CliError::usage(format!("--compression: {e}")))?;
    let episodes: Vec<&Episode> = recordings.iter().flat_map(|r| r.episodes.iter().map(|e| &e.episode)).collect();
    let mut plans = plan_all(args, rates, &episodes)?.into_iter();

    let output = OutputDir::create(&args.out, args.force)?;
    let mut report = Vec::new();
    for r in recordings {
        let own: Vec<&Episode> = r.episodes.iter().map(|e| &e.episode).collect();
        let own_plans: Vec<(Labels, IndexMap)> = plans.by_ref().take(own.len()).collect();
        let outputs: Vec<OutputEpisode> = planned_outputs(args, &own, &own_plans)
            .into_iter()
            .map(|p| OutputEpisode {
                source: &r.episodes[p.number],
                resampled: p.resampled,
                version: p.version,
                labels: Some(p.labels),
            })
            .collect();
        let file_name = r.path.file_name().expect("MCAP inputs are files");
        let target = output.path().join(file_name);
        let compression = match &compression_override {
            Some(c) => *c,
            None => mcap_write::compression(r.compression.as_deref().unwrap_or("zstd"))
                .unwrap_or(Some(mcap::Compression::Zstd)),
        };
        let stem = target.file_stem().unwrap().to_string_lossy().to_string();
        let episodes: Vec<serde_json::Value> = outputs
            .iter()
            .enumerate()
            .map(|(k, o)| {
                episode_summary(mcap_episode_id(&stem, k, outputs.len()), &o.source.episode, o.version, &o.resampled)
            })
            .collect();
        let task = r.episodes.first().map(|e| e.episode.task.as_str()).unwrap_or_default();
        let metadata = mcap_metadata(args, &r.path, r.map.commanded.as_deref().unwrap_or_default(), task, &episodes);
        let written = mcap_write::write(r, &outputs, &target, compression, metadata)?;
        let _ = writeln!(
            out,
            "{} → {}: {} episodes, {} messages, {} bytes",
            r.path.display(),
            output.target().join(file_name).display(),
            outputs.len(),
            written.messages,
            written.bytes
        );
        for e in &episodes {
            let _ = writeln!(
                err,
                "  {} (from {} version {}): {} → {} frames, {:.2} s",
                e["id"].as_str().unwrap(),
                e["source_episode"].as_str().unwrap(),
                e["version"],
                e["source_frames"],
                e["frames"],
                e["duration_s"].as_f64().unwrap()
            );
        }
        report.push(
            json!({"source": r.path, "output": file_name.to_string_lossy(), "written": written, "episodes": episodes}),
        );
    }
    let mut summary = volt_metadata(args, &args.path);
    summary["files"] = json!(report);
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    output.commit()?;
    Ok(0)
}
