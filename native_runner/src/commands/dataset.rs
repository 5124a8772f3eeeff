//! `volt info`, `volt resample` and `volt frames`: looking into a dataset, writing its
//! resampled copy, and exporting one camera's frames as JPEG files.

use std::collections::BTreeMap;

use volt_core::episode::CameraRole;
use volt_core::resample::{version_labels, IndexMap};

use super::prelude::*;
use crate::dataset::frames::{jpeg_frames, picks_at, write_jpegs};
use crate::dataset::lerobot_read::LeRobotDataset;
use crate::dataset::mcap_read::{self, McapEpisode, McapRecording, ReadOptions};
use crate::dataset::mcap_write::{self, OutputEpisode};
use crate::dataset::output_dir::OutputDir;
use crate::dataset::topics::{TopicOverrides, ACTION_TOPIC};
use crate::dataset::{kind_of, mcap_files, Dataset, DatasetKind};

/// What the action of a resampled step is, as `volt info` and the output metadata say it.
pub(crate) const ACTION_MEANING: &str =
    "the robot state at the next kept step (the reached pose, as the paper trains on); the recorded command, if any, stays in its own field";

impl RecordingArgs {
    pub(crate) fn read_options(&self) -> Result<ReadOptions, CliError> {
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(CliError::usage(format!("--rate {}: give the control rate in Hz, e.g. --rate 20", self.rate)));
        }
        let overrides =
            TopicOverrides::parse(self.topics.as_deref(), self.camera_role.as_deref()).map_err(CliError::usage)?;
        Ok(ReadOptions { rate_hz: self.rate, time_base: self.time, overrides })
    }
}

fn read_recordings(path: &Path, args: &RecordingArgs) -> Result<Vec<McapRecording>, CliError> {
    match kind_of(path)? {
        DatasetKind::Mcap => {}
        DatasetKind::LeRobot => {
            return Err(CliError::file(path, "LeRobot datasets are not readable yet (see issue 3); convert to MCAP"))
        }
    }
    let options = args.read_options()?;
    mcap_files(path)?.iter().map(|file| mcap_read::read(file, &options)).collect()
}

/// Every episode of a dataset, in order.
pub(crate) fn read_episodes(path: &Path, args: &RecordingArgs) -> Result<Vec<volt_core::episode::Episode>, CliError> {
    let dataset = Dataset::open(path, &args.read_options()?)?;
    Ok(dataset.episodes().into_iter().cloned().collect())
}

fn role_name(role: CameraRole) -> &'static str {
    match role {
        CameraRole::Fixed => "fixed",
        CameraRole::Wrist => "wrist",
    }
}

fn episode_json(e: &McapEpisode) -> serde_json::Value {
    let ep = &e.episode;
    json!({
        "id": ep.id,
        "task": ep.task,
        "frames": ep.frame_count(),
        "fps": ep.fps,
        "duration_s": ep.frame_count() as f64 / ep.fps,
        "state": ep.state.names,
        "commanded": ep.commanded.as_ref().map(|c| c.names.clone()),
        "action": ep.action.as_ref().map(|a| a.names.clone()),
        "cameras": ep.cameras.iter().map(|c| json!({"name": c.name, "role": role_name(c.role)})).collect::<Vec<_>>(),
        "alignment_ms": e.alignment,
    })
}

/// `volt info`.
pub(crate) fn info(args: &InfoArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let recordings = match Dataset::open(&args.path, &args.recording.read_options()?)? {
        Dataset::Mcap(recordings) => recordings,
        Dataset::LeRobot(d) => return lerobot_info(&d, args.json, out),
    };
    let mut files = Vec::new();
    for r in &recordings {
        let role = |topic: &str| -> Option<String> {
            let m = &r.map;
            if topic == m.state {
                Some("state".into())
            } else if Some(topic) == m.gripper.as_deref() {
                Some("gripper".into())
            } else if Some(topic) == m.commanded.as_deref() {
                Some("commanded".into())
            } else if Some(topic) == m.action.as_deref() {
                Some("action".into())
            } else if Some(topic) == m.marker.as_deref() {
                Some("episode marker".into())
            } else {
                m.cameras
                    .iter()
                    .find(|c| c.topic == topic)
                    .map(|c| format!("camera {} ({})", c.name, role_name(c.role)))
            }
        };
        files.push(json!({
            "file": r.path,
            "format": "mcap",
            "bytes": r.file_bytes,
            "compression": r.compression,
            "topics": r.channels.iter().map(|c| json!({
                "topic": c.topic, "schema": c.schema_name, "encoding": c.message_encoding,
                "messages": c.messages, "role": role(&c.topic),
            })).collect::<Vec<_>>(),
            "episodes": r.episodes.iter().map(episode_json).collect::<Vec<_>>(),
            "volt": r.metadata.get("volt"),
        }));
    }
    if args.json {
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&json!({"path": args.path, "files": files})).unwrap());
        return Ok(0);
    }
    for (r, f) in recordings.iter().zip(&files) {
        let compression = match r.compression.as_deref() {
            Some("") => "uncompressed chunks".to_string(),
            Some(c) => format!("{c} chunks"),
            None => "no summary".to_string(),
        };
        let _ = writeln!(out, "{}: MCAP, {} bytes, {compression}", r.path.display(), r.file_bytes);
        for t in f["topics"].as_array().unwrap() {
            let role = t["role"].as_str().map(|r| format!("  → {r}")).unwrap_or_default();
            let _ = writeln!(
                out,
                "  {:<40} {} ({}), {} messages{role}",
                t["topic"].as_str().unwrap(),
                t["schema"].as_str().unwrap(),
                t["encoding"].as_str().unwrap(),
                t["messages"]
            );
        }
        for e in &r.episodes {
            let ep = &e.episode;
            let cameras: Vec<String> =
                ep.cameras.iter().map(|c| format!("{} ({})", c.name, role_name(c.role))).collect();
            let _ = writeln!(
                out,
                "  episode {}: {} frames at {} Hz, {:.2} s; {} state columns; cameras: {}",
                ep.id,
                ep.frame_count(),
                ep.fps,
                ep.frame_count() as f64 / ep.fps,
                ep.state.width(),
                if cameras.is_empty() { "none".into() } else { cameras.join(", ") }
            );
            let worst =
                e.alignment.iter().map(|(t, a)| format!("{t} {:.1}/{:.1}", a.mean_ms, a.max_ms)).collect::<Vec<_>>();
            let _ = writeln!(out, "    alignment error, mean/max ms: {}", worst.join(", "));
        }
        if let Some(volt) = r.metadata.get("volt") {
            if let Some(action) = volt.get("action") {
                let _ = writeln!(out, "  action ({ACTION_TOPIC}): {action}");
            }
            if let Some(rates) = volt.get("rates") {
                let _ = writeln!(
                    out,
                    "  resampled by volt at {rates} from {}",
                    volt.get("source").map(String::as_str).unwrap_or("?")
                );
            }
        }
    }
    Ok(0)
}

fn lerobot_info(d: &LeRobotDataset, as_json: bool, out: &mut dyn Write) -> Result<i32, CliError> {
    let frames: usize = d.episodes.iter().map(|e| e.episode.frame_count()).sum();
    let episodes: Vec<serde_json::Value> = d
        .episodes
        .iter()
        .map(|e| {
            let ep = &e.episode;
            json!({
                "id": ep.id, "index": e.index, "task": ep.task, "tasks": e.tasks, "frames": ep.frame_count(), "fps": ep.fps,
                "duration_s": ep.frame_count() as f64 / ep.fps, "state": ep.state.names,
                "commanded": ep.commanded.as_ref().map(|c| c.names.clone()),
                "cameras": ep.cameras.iter().map(|c| json!({"name": c.name, "role": role_name(c.role)})).collect::<Vec<_>>(),
            })
        })
        .collect();
    if as_json {
        let report = json!({
            "path": d.root, "format": "lerobot", "codebase_version": d.version, "fps": d.fps, "robot_type": d.info["robot_type"],
            "frames": frames, "tasks": d.tasks, "features": d.info["features"], "other_columns": d.other_columns,
            "episodes": episodes, "volt": d.info.get("volt"),
        });
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap());
        return Ok(0);
    }
    let _ = writeln!(
        out,
        "{}: LeRobot {}, {} episodes, {frames} frames at {} fps ({:.1} s), {} tasks, robot {}",
        d.root.display(),
        d.version,
        d.episodes.len(),
        d.fps,
        frames as f64 / d.fps,
        d.tasks.len(),
        d.info["robot_type"].as_str().unwrap_or("unknown")
    );
    let features: Vec<String> = d.info["features"]
        .as_object()
        .map(|f| {
            f.iter().map(|(k, v)| format!("{k} ({} {})", v["dtype"].as_str().unwrap_or("?"), v["shape"])).collect()
        })
        .unwrap_or_default();
    let _ = writeln!(out, "  features: {}", features.join(", "));
    if !d.other_columns.is_empty() {
        let _ = writeln!(out, "  not carried by volt resample: {}", d.other_columns.join(", "));
    }
    for e in &d.episodes {
        let ep = &e.episode;
        let cameras: Vec<String> = ep.cameras.iter().map(|c| format!("{} ({})", c.name, role_name(c.role))).collect();
        let _ = writeln!(
            out,
            "  {}: {} frames, {:.2} s, task {:?}; cameras: {}",
            ep.id,
            ep.frame_count(),
            ep.frame_count() as f64 / ep.fps,
            ep.task,
            if cameras.is_empty() { "none".into() } else { cameras.join(", ") }
        );
    }
    if let Some(volt) = d.info.get("volt") {
        if let Some(action) = volt["action"].as_str() {
            let _ = writeln!(out, "  action: {action}");
        }
        let _ = writeln!(out, "  resampled by volt at {} from {}", volt["rates"], volt["source"]);
    }
    Ok(0)
}

/// The labels of an episode: the file itself, or `<dir>/<episode id>.labels.json`.
fn labels_for(path: &Path, episode: &McapEpisode, only_episode: bool) -> Result<Labels, CliError> {
    let file = if path.is_dir() {
        let name = labels_file_name(&episode.episode.id).map_err(|e| CliError::file(path, e))?;
        let file = path.join(name);
        if !file.is_file() {
            return Err(CliError::file(
                &file,
                format!(
                    "no labels for episode {}; label it first (volt label …) or give its file with --labels",
                    episode.episode.id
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
    let ep = &episode.episode;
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
pub(crate) fn resample(args: &ResampleArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let rates: Rates = args.rates.parse().map_err(|e| CliError::usage(format!("--rates {}: {e}", args.rates)))?;
    if let Some(format) = args.format.filter(|f| *f != OutputFormat::Mcap) {
        return Err(CliError::usage(format!("--format {format:?}: only MCAP output is written so far (see issue 3)")));
    }
    let compression_override = args
        .compression
        .as_deref()
        .map(mcap_write::compression)
        .transpose()
        .map_err(|e| CliError::usage(format!("--compression: {e}")))?;
    let recordings = read_recordings(&args.path, &args.recording)?;
    let episode_count: usize = recordings.iter().map(|r| r.episodes.len()).sum();

    // Everything is read and planned before anything is written.
    let mut planned: Vec<Vec<(Labels, IndexMap)>> = Vec::new();
    for r in &recordings {
        let mut per_file = Vec::new();
        for e in &r.episodes {
            let labels = labels_for(&args.labels, e, episode_count == 1)?;
            let map = plan(&labels, rates, args.ramp).map_err(|e| CliError::file(&args.labels, e))?;
            per_file.push((labels, map));
        }
        planned.push(per_file);
    }

    let output = OutputDir::create(&args.out, args.force)?;
    let mut report = Vec::new();
    for (r, plans) in recordings.iter().zip(&planned) {
        let mut outputs = Vec::new();
        for (e, (labels, map)) in r.episodes.iter().zip(plans) {
            let versions = if args.versions == VersionChoice::First { &map.versions[..1] } else { &map.versions[..] };
            for version in versions {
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
    write_atomic(
        &output.path().join("volt-resample.json"),
        serde_json::to_string_pretty(&summary).unwrap().as_bytes(),
    )?;
    output.commit()?;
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
    write_atomic(&output.path().join("frames.json"), serde_json::to_string_pretty(&manifest).unwrap().as_bytes())?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} frames of {} ({}) at {fps} fps", target.display(), picks.len(), camera.name, ep.id);
    Ok(0)
}
