//! `volt resample`: the dataset resampled by its labels, written in its own format (MCAP →
//! MCAP, LeRobot → LeRobot v3.0) or converted with `--format` (MCAP → LeRobot v3.0, LeRobot →
//! ROS 2 MCAP); into an output directory that appears whole or not at all.

use std::collections::BTreeMap;

use volt_core::episode::{Episode, Series};
use volt_core::resample::{version_labels, IndexMap, Version};

use super::dataset::ACTION_MEANING;
use super::prelude::*;
use crate::dataset::lerobot_read::VideoSpan;
use crate::dataset::lerobot_write::{self, LeRobotOutput, Source};
use crate::dataset::mcap_export::{self, ExportEpisode};
use crate::dataset::mcap_read::McapRecording;
use crate::dataset::mcap_write::{self, OutputEpisode};
use crate::dataset::output_dir::OutputDir;
use crate::dataset::topics::ACTION_TOPIC;
use crate::dataset::Dataset;

/// The labels of an episode: the file itself, or `<dir>/<episode id>.labels.json`.
fn labels_for(path: &Path, ep: &Episode, only_episode: bool) -> Result<Labels, CliError> {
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
    let labels = read_label_file(&file)?.labels;
    if labels.frame_count != ep.frame_count() as u64 || (labels.fps - ep.fps).abs() > 1e-9 {
        return Err(CliError::file(
            &file,
            format!(
                "the labels cover {} frames at {} fps but episode {} has {} frames at {} Hz; relabel it, or read the dataset with the --rate the labels were made at",
                labels.frame_count,
                labels.fps,
                ep.id,
                ep.frame_count(),
                ep.fps
            ),
        ));
    }
    Ok(labels)
}

/// `volt resample`.
pub(crate) fn run(args: &ResampleArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let rates: Rates = args.rates.parse().map_err(|e| CliError::usage(format!("--rates {}: {e}", args.rates)))?;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let wanted = match &dataset {
        Dataset::Mcap(_) => args.format.unwrap_or(OutputFormat::Mcap),
        Dataset::LeRobot(_) => args.format.unwrap_or(OutputFormat::Lerobot),
    };
    match (dataset, wanted) {
        (Dataset::Mcap(recordings), OutputFormat::Mcap) => mcap(args, rates, &recordings, out, err),
        (Dataset::LeRobot(d), OutputFormat::Lerobot) => {
            let sources: Vec<Input> =
                d.episodes.iter().map(|e| (&e.episode, Some(&e.videos), Some(&e.extras), 0)).collect();
            lerobot(args, rates, &Source::LeRobot(&d), &sources, &d.root, out, err)
        }
        (Dataset::Mcap(recordings), OutputFormat::Lerobot) => {
            let mut sources: Vec<Input> = Vec::new();
            for (k, r) in recordings.iter().enumerate() {
                sources.extend(r.episodes.iter().map(|e| (&e.episode, None, None, k)));
            }
            let source = Source::Mcap { recordings: &recordings, codec: args.video_codec.clone() };
            lerobot(args, rates, &source, &sources, &args.path, out, err)
        }
        (dataset @ Dataset::LeRobot(_), OutputFormat::Mcap) => lerobot_to_mcap(args, rates, &dataset, out, err),
    }
}

/// LeRobot → MCAP (`--format mcap`): ROS 2 messages, JPEG images from the decoded videos.
fn lerobot_to_mcap(
    args: &ResampleArgs,
    rates: Rates,
    dataset: &Dataset,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let Dataset::LeRobot(d) = dataset else { unreachable!("called for LeRobot datasets") };
    let compression = match args.compression.as_deref() {
        Some(name) => mcap_write::compression(name).map_err(|e| CliError::usage(format!("--compression: {e}")))?,
        None => Some(mcap::Compression::Zstd),
    };
    let episodes: Vec<&Episode> = d.episodes.iter().map(|e| &e.episode).collect();
    let planned = plan_all(args, rates, &episodes)?;
    let mut outputs = Vec::new();
    for (number, (e, (labels, map))) in episodes.iter().zip(&planned).enumerate() {
        for version in chosen(args, map) {
            outputs.push((version.offset, number, e.resampled(version), version_labels(labels, version)));
        }
    }
    outputs.sort_by_key(|(v, ..)| *v);
    let cameras: Vec<String> = episodes[0].cameras.iter().map(|c| c.name.clone()).collect();
    let output = OutputDir::create(&args.out, args.force)?;
    let name = format!(
        "{}.mcap",
        d.root.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "dataset".into())
    );
    let stem = name.trim_end_matches(".mcap").to_string();
    let several = outputs.len() > 1;
    let summaries: Vec<serde_json::Value> = outputs
        .iter()
        .enumerate()
        .map(|(k, (version, number, resampled, _))| {
            json!({
                "id": if several { format!("{stem}#{k}") } else { stem.clone() },
                "source_episode": episodes[*number].id,
                "version": version,
                "frames": resampled.frame_count(),
                "duration_s": resampled.frame_count() as f64 / resampled.fps,
                "source_frames": episodes[*number].frame_count(),
                "source_positions": resampled.source_position,
            })
        })
        .collect();
    let metadata = BTreeMap::from([
        ("action".to_string(), ACTION_MEANING.to_string()),
        ("action_topic".to_string(), ACTION_TOPIC.to_string()),
        ("commanded_topic".to_string(), "/joint_command".to_string()),
        ("rates".to_string(), args.rates.clone()),
        ("source".to_string(), d.root.display().to_string()),
        ("labels".to_string(), args.labels.display().to_string()),
        ("episodes".to_string(), serde_json::to_string(&summaries).unwrap()),
    ]);
    let exports = outputs.into_iter().map(|(_, number, resampled, labels)| {
        let picks = resampled.source_frames();
        let jpegs = cameras
            .iter()
            .map(|c| crate::dataset::frames::jpeg_frames(dataset, number, c, &picks, 90))
            .collect::<Result<Vec<_>, _>>()?;
        let _ = writeln!(
            err,
            "  {} (from {}): {} → {} frames",
            resampled.id,
            episodes[number].id,
            episodes[number].frame_count(),
            resampled.frame_count()
        );
        Ok(ExportEpisode { episode: resampled, labels, jpegs })
    });
    let bytes = mcap_export::write(&output.path().join(&name), exports, &cameras, compression, several, metadata)?;
    let summary = json!({"action": ACTION_MEANING, "rates": args.rates, "labels": args.labels, "files": [{"source": d.root, "output": name, "episodes": summaries}]});
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    let target = output.commit()?;
    let _ = writeln!(
        out,
        "{} → {}: {} episodes, {bytes} bytes",
        d.root.display(),
        target.join(&name).display(),
        summaries.len()
    );
    Ok(0)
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
        "rates": args.rates,
        "ramp_steps": args.ramp,
        "versions": clap::ValueEnum::to_possible_value(&args.versions).unwrap().get_name(),
        "labels": args.labels,
        "source": source,
        "segment_kind": "volt.segment_kind: 1 = speed-up, 0 = maintain-speed (the opposite polarity of SAIL's precise flag)",
    })
}

/// LeRobot → LeRobot v3.0.
/// A source episode: the episode, its videos (LeRobot) and its recording's number (MCAP).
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
    if args.compression.is_some() {
        return Err(CliError::usage("--compression is for MCAP output"));
    }
    crate::dataset::video::encoder_for(&args.video_codec)
        .map_err(|e| CliError::usage(format!("--video-codec: {e}")))?;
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
    let planned = plan_all(args, rates, &episodes)?;
    let mut outputs = Vec::new();
    for ((e, videos, extras, recording), (labels, map)) in inputs.iter().zip(&planned) {
        for version in chosen(args, map) {
            let mut resampled = e.resampled(version);
            if resampled.task.is_empty() {
                resampled.task = args.task.clone().unwrap_or_default();
            }
            let labels = version_labels(labels, version);
            outputs.push((
                version.offset,
                LeRobotOutput { source: e, videos: *videos, extras: *extras, recording: *recording, resampled, labels },
            ));
        }
    }
    // Version 0 of every episode first, then version 1, … (as the MCAP writer orders them).
    outputs.sort_by_key(|(v, _)| *v);
    let outputs: Vec<LeRobotOutput> = outputs.into_iter().map(|(_, o)| o).collect();
    let output = OutputDir::create(&args.out, args.force)?;
    let mut meta = volt_metadata(args, source_path);
    meta["episodes"] = outputs
        .iter()
        .enumerate()
        .map(|(k, o)| json!({"id": format!("episode_{k:06}"), "source_episode": o.source.id, "frames": o.resampled.frame_count(), "source_positions": o.resampled.source_position}))
        .collect();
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
    let mut planned_all = plan_all(args, rates, &episodes)?.into_iter();
    let planned: Vec<Vec<(Labels, IndexMap)>> =
        recordings.iter().map(|r| planned_all.by_ref().take(r.episodes.len()).collect()).collect();

    let output = OutputDir::create(&args.out, args.force)?;
    let mut report = Vec::new();
    for (r, plans) in recordings.iter().zip(&planned) {
        let mut outputs = Vec::new();
        for (e, (labels, map)) in r.episodes.iter().zip(plans) {
            for version in chosen(args, map) {
                outputs.push(OutputEpisode {
                    source: e,
                    resampled: e.episode.resampled(version),
                    version: version.offset,
                    labels: Some(version_labels(labels, version)),
                });
            }
        }
        // Output episodes go in pass order: all of version 0, then version 1, …
        outputs.sort_by_key(|o| o.version);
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
                json!({
                    "id": if outputs.len() == 1 { stem.clone() } else { format!("{stem}#{k}") },
                    "source_episode": o.source.episode.id,
                    "version": o.version,
                    "frames": o.resampled.frame_count(),
                    "duration_s": o.resampled.frame_count() as f64 / o.resampled.fps,
                    "source_frames": o.source.episode.frame_count(),
                    "source_positions": o.resampled.source_position,
                })
            })
            .collect();
        let metadata = BTreeMap::from([
            ("action".to_string(), ACTION_MEANING.to_string()),
            ("action_topic".to_string(), ACTION_TOPIC.to_string()),
            ("commanded_topic".to_string(), r.map.commanded.clone().unwrap_or_default()),
            ("rates".to_string(), args.rates.clone()),
            ("ramp_steps".to_string(), args.ramp.to_string()),
            ("versions".to_string(), format!("{:?}", args.versions).to_lowercase()),
            ("source".to_string(), r.path.display().to_string()),
            ("labels".to_string(), args.labels.display().to_string()),
            ("task".to_string(), r.episodes.first().map(|e| e.episode.task.clone()).unwrap_or_default()),
            ("episodes".to_string(), serde_json::to_string(&episodes).unwrap()),
        ]);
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
    let summary = json!({
        "action": ACTION_MEANING,
        "rates": args.rates,
        "ramp_steps": args.ramp,
        "versions": format!("{:?}", args.versions).to_lowercase(),
        "labels": args.labels,
        "files": report,
    });
    write_json_atomic(&output.path().join("volt-resample.json"), &summary)?;
    output.commit()?;
    Ok(0)
}
