//! Writing a dataset resampled by its labels (`volt resample`): in its own format (MCAP →
//! MCAP, LeRobot → LeRobot v3.0, robomimic → robomimic, ALOHA → ALOHA) or converted between
//! any two of them, into an output directory that appears whole or not at all, with
//! `volt-resample.json` saying where every output step comes from.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;
use volt_core::episode::{Episode, Series};
use volt_core::labels::schema::Labels;
use volt_core::resample::{plan, version_labels, IndexMap, Rates, Version};
use volt_files::output::write_json_atomic;

use crate::labels_input::labels_for;
use crate::lerobot_read::VideoSpan;
use crate::lerobot_write::{self, LeRobotOutput, Source};
use crate::mcap_export::{self, ExportEpisode};
use crate::mcap_read::McapRecording;
use crate::mcap_write::{self, OutputEpisode};
use crate::output_dir::OutputDir;
use crate::topics::ACTION_TOPIC;
use crate::{aloha, robomimic, Dataset, DatasetError, DatasetKind, ResampledOutput, ACTION_MEANING};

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

/// What `volt resample` writes.
#[derive(Clone, Debug)]
pub struct ResampleSpec {
    /// The dataset's path (named in the outputs' metadata; converted outputs are named after it).
    pub path: PathBuf,
    /// A labels directory, or one label file for a one-episode dataset.
    pub labels: PathBuf,
    pub rates: Rates,
    pub versions: VersionChoice,
    /// Steps over which the rate changes at a boundary.
    pub ramp_steps: usize,
    /// The output dataset directory.
    pub out: PathBuf,
    /// Replace an existing output.
    pub force: bool,
    /// The output format (`None`: the input's).
    pub format: Option<OutputFormat>,
    /// MCAP chunk compression, zstd, lz4 or none (`None`: the input's).
    pub compression: Option<String>,
    /// The task description of episodes that have none.
    pub task: Option<String>,
    /// The codec of videos encoded from images.
    pub video_codec: String,
}

/// Writes `dataset` (read from `spec.path`) resampled by its labels into `spec.out`: one line
/// per output file on `out`, one per output episode on `err`.
pub fn write_resampled(
    spec: &ResampleSpec,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    let wanted = spec.format.unwrap_or(match dataset.kind() {
        DatasetKind::Mcap => OutputFormat::Mcap,
        DatasetKind::LeRobot => OutputFormat::Lerobot,
        DatasetKind::Robomimic => OutputFormat::Robomimic,
        DatasetKind::Aloha => OutputFormat::Aloha,
    });
    if spec.compression.is_some() && wanted != OutputFormat::Mcap {
        return Err(DatasetError::invalid("--compression is for MCAP output"));
    }
    match (dataset, wanted) {
        (Dataset::Mcap(recordings), OutputFormat::Mcap) => mcap(spec, recordings, out, err),
        (_, OutputFormat::Mcap) => to_mcap(spec, dataset, out, err),
        (Dataset::LeRobot(d), OutputFormat::Lerobot) => {
            let sources: Vec<Input> =
                d.episodes.iter().enumerate().map(|(k, e)| (&e.episode, Some(&e.videos), Some(&e.extras), k)).collect();
            lerobot(spec, &Source::LeRobot(d), &sources, &d.root, out, err)
        }
        (_, OutputFormat::Lerobot) => {
            let sources: Vec<Input> =
                dataset.episodes().into_iter().enumerate().map(|(k, e)| (e, None, None, k)).collect();
            let source = Source::Frames { frames: dataset, codec: spec.video_codec.clone() };
            lerobot(spec, &source, &sources, &spec.path, out, err)
        }
        (_, OutputFormat::Robomimic) => to_robomimic(spec, dataset, out, err),
        (_, OutputFormat::Aloha) => to_aloha(spec, dataset, out, err),
    }
}

/// The name outputs converted from `path` are given: its file or directory name, without
/// the extension.
fn stem_of(path: &Path) -> String {
    path.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "dataset".into())
}

/// → robomimic: one file of demos, `<input name>.hdf5`.
fn to_robomimic(
    spec: &ResampleSpec,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    let episodes = dataset.episodes();
    let outputs = resampled_outputs(spec, &episodes)?;
    let summaries: Vec<serde_json::Value> = outputs
        .iter()
        .enumerate()
        .map(|(k, o)| episode_summary(format!("demo_{k}"), o.source, o.version.offset, &o.resampled))
        .collect();
    let output = OutputDir::create(&spec.out, spec.force)?;
    let name = format!("{}.hdf5", stem_of(&spec.path));
    let mut meta = volt_metadata(spec, &spec.path);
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
    meta["files"] = json!([{"source": spec.path, "output": name, "episodes": summaries}]);
    write_json_atomic(&output.path().join("volt-resample.json"), &meta)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} demos, {} steps",
        spec.path.display(),
        target.join(&name).display(),
        report.demos,
        report.steps
    );
    Ok(())
}

/// → ALOHA: one `episode_N.hdf5` per output episode.
fn to_aloha(
    spec: &ResampleSpec,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    let episodes = dataset.episodes();
    let outputs = resampled_outputs(spec, &episodes)?;
    let output = OutputDir::create(&spec.out, spec.force)?;
    let meta = volt_metadata(spec, &spec.path);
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
        writeln!(out, "{} → {}: {} episodes, {steps} steps", spec.path.display(), target.display(), summaries.len());
    Ok(())
}

/// LeRobot, robomimic or ALOHA → MCAP (`--format mcap`): ROS 2 messages, JPEG images.
fn to_mcap(
    spec: &ResampleSpec,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    let compression = match spec.compression.as_deref() {
        Some(name) => {
            mcap_write::compression(name).map_err(|e| DatasetError::invalid(format!("--compression: {e}")))?
        }
        None => Some(mcap::Compression::Zstd),
    };
    let episodes = dataset.episodes();
    let outputs = planned_outputs(spec, &episodes, &plan_all(spec, &episodes)?);
    let cameras: Vec<String> = episodes[0].cameras.iter().map(|c| c.name.clone()).collect();
    let output = OutputDir::create(&spec.out, spec.force)?;
    let stem = stem_of(&spec.path);
    let name = format!("{stem}.mcap");
    let several = outputs.len() > 1;
    let summaries: Vec<serde_json::Value> = outputs
        .iter()
        .enumerate()
        .map(|(k, o)| {
            episode_summary(mcap_episode_id(&stem, k, outputs.len()), episodes[o.number], o.version, &o.resampled)
        })
        .collect();
    let metadata = mcap_metadata(spec, &spec.path, "/joint_command", "", &summaries);
    let exports = outputs.into_iter().map(|Planned { number, resampled, labels, .. }| {
        let picks = resampled.source_frames();
        let jpegs = cameras
            .iter()
            .map(|c| crate::frames::jpeg_frames(dataset, number, c, &picks, 90))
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
    let mut summary = volt_metadata(spec, &spec.path);
    summary["files"] = json!([{"source": spec.path, "output": name, "episodes": summaries}]);
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} episodes, {bytes} bytes",
        spec.path.display(),
        target.join(&name).display(),
        summaries.len()
    );
    Ok(())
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
    spec: &ResampleSpec,
    episodes: &[&'a Episode],
) -> Result<Vec<ResampledOutput<'a>>, DatasetError> {
    let planned = planned_outputs(spec, episodes, &plan_all(spec, episodes)?);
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
fn planned_outputs(spec: &ResampleSpec, episodes: &[&Episode], plans: &[(Labels, IndexMap)]) -> Vec<Planned> {
    let mut outputs = Vec::new();
    for (number, (episode, (labels, map))) in episodes.iter().zip(plans).enumerate() {
        for version in chosen(spec, map) {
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
    spec: &ResampleSpec,
    source: &Path,
    commanded_topic: &str,
    task: &str,
    episodes: &[serde_json::Value],
) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("action".to_string(), ACTION_MEANING.to_string()),
        ("action_topic".to_string(), ACTION_TOPIC.to_string()),
        ("commanded_topic".to_string(), commanded_topic.to_string()),
        ("rates".to_string(), spec.rates.to_string()),
        ("ramp_steps".to_string(), spec.ramp_steps.to_string()),
        ("versions".to_string(), versions_name(spec)),
        ("source".to_string(), source.display().to_string()),
        ("labels".to_string(), spec.labels.display().to_string()),
        ("task".to_string(), task.to_string()),
        ("episodes".to_string(), serde_json::to_string(episodes).expect("JSON values serialise")),
    ])
}

fn versions_name(spec: &ResampleSpec) -> String {
    clap::ValueEnum::to_possible_value(&spec.versions).expect("no skipped variants").get_name().to_string()
}

/// Plans every episode from its labels; nothing is written yet.
fn plan_all(spec: &ResampleSpec, episodes: &[&Episode]) -> Result<Vec<(Labels, IndexMap)>, DatasetError> {
    episodes
        .iter()
        .map(|e| {
            let labels = labels_for(&spec.labels, e, episodes.len() == 1)?;
            let map = plan(&labels, spec.rates, spec.ramp_steps).map_err(|e| DatasetError::file(&spec.labels, e))?;
            Ok((labels, map))
        })
        .collect()
}

fn chosen<'a>(spec: &ResampleSpec, map: &'a IndexMap) -> &'a [Version] {
    if spec.versions == VersionChoice::First {
        &map.versions[..1]
    } else {
        &map.versions[..]
    }
}

fn volt_metadata(spec: &ResampleSpec, source: &Path) -> serde_json::Value {
    json!({
        "action": ACTION_MEANING,
        "rates": spec.rates.to_string(),
        "ramp_steps": spec.ramp_steps,
        "versions": versions_name(spec),
        "labels": spec.labels,
        "source": source,
        "segment_kind": "volt.segment_kind: 1 = speed-up, 0 = maintain-speed (the opposite polarity of SAIL's precise flag)",
    })
}

/// A source episode: the episode, its videos and other columns (LeRobot), and its place in
/// [`Dataset::episodes`].
type Input<'a> = (&'a Episode, Option<&'a BTreeMap<String, VideoSpan>>, Option<&'a BTreeMap<String, Series>>, usize);

/// → LeRobot v3.0, from a LeRobot dataset or from MCAP recordings (`--format lerobot`).
fn lerobot(
    spec: &ResampleSpec,
    source: &Source,
    inputs: &[Input],
    source_path: &Path,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    crate::video::encoder_for(&spec.video_codec).map_err(|e| DatasetError::invalid(format!("--video-codec: {e}")))?;
    let episodes: Vec<&Episode> = inputs.iter().map(|(e, ..)| *e).collect();
    if let Some(e) = episodes.iter().find(|e| e.task.is_empty()) {
        if spec.task.is_none() {
            return Err(DatasetError::file(
                source_path,
                format!("episode {} has no task description (MCAP metadata \"task\"); LeRobot needs one: give it with --task", e.id),
            ));
        }
    }
    if let Some(e) = episodes.iter().find(|e| e.cameras.len() != episodes[0].cameras.len()) {
        return Err(DatasetError::file(
            source_path,
            format!(
                "episode {} has other cameras than episode {}; one dataset needs the same cameras",
                e.id, episodes[0].id
            ),
        ));
    }
    let planned = planned_outputs(spec, &episodes, &plan_all(spec, &episodes)?);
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
                resampled.task = spec.task.clone().unwrap_or_default();
            }
            LeRobotOutput { source, videos, extras, number, resampled, labels: Some(labels) }
        })
        .collect();
    let output = OutputDir::create(&spec.out, spec.force)?;
    let mut meta = volt_metadata(spec, source_path);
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
    Ok(())
}

/// MCAP → MCAP.
fn mcap(
    spec: &ResampleSpec,
    recordings: &[McapRecording],
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), DatasetError> {
    let compression_override = spec
        .compression
        .as_deref()
        .map(mcap_write::compression)
        .transpose()
        .map_err(|e| DatasetError::invalid(format!("--compression: {e}")))?;
    let episodes: Vec<&Episode> = recordings.iter().flat_map(|r| r.episodes.iter().map(|e| &e.episode)).collect();
    let mut plans = plan_all(spec, &episodes)?.into_iter();

    let output = OutputDir::create(&spec.out, spec.force)?;
    let mut report = Vec::new();
    for r in recordings {
        let own: Vec<&Episode> = r.episodes.iter().map(|e| &e.episode).collect();
        let own_plans: Vec<(Labels, IndexMap)> = plans.by_ref().take(own.len()).collect();
        let outputs: Vec<OutputEpisode> = planned_outputs(spec, &own, &own_plans)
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
        let metadata = mcap_metadata(spec, &r.path, r.map.commanded.as_deref().unwrap_or_default(), task, &episodes);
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
    let mut summary = volt_metadata(spec, &spec.path);
    summary["files"] = json!(report);
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    output.commit()?;
    Ok(())
}
