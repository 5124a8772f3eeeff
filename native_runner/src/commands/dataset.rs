//! `volt info` and `volt frames`: looking into a dataset of any format, and exporting one
//! camera's frames as JPEG files.

use clap::Args;
use volt_core::episode::{CameraRole, Episode};

use super::prelude::*;
use volt_datasets::aloha::AlohaDataset;
use volt_datasets::frames::{jpeg_frames, picks_at, write_jpegs};
use volt_datasets::h5::H5;
use volt_datasets::lerobot_read::LeRobotDataset;
use volt_datasets::mcap_read::TimeBase;
use volt_datasets::mcap_read::{McapEpisode, ReadOptions};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::robomimic::RobomimicFile;
use volt_datasets::topics::{TopicOverrides, ACTION_TOPIC};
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

/// What the action of a resampled step is, as `volt info` and the output metadata say it.
pub(crate) const ACTION_MEANING: &str =
    "the robot state at the next kept step (the reached pose, as the paper trains on); the recorded command, if any, stays in its own field";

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
        Dataset::Robomimic(f) => return robomimic_info(&f, args.json, out),
        Dataset::Aloha(d) => return aloha_info(&d, args.json, out),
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
        let text = |key: &str| volt[key].as_str().unwrap_or("?").to_string();
        if volt.get("rates").is_some() {
            let _ = writeln!(out, "  resampled by volt at {} from {}", text("rates"), text("source"));
        } else {
            let _ = writeln!(out, "  written by {}", text("source"));
        }
    }
    Ok(0)
}

/// One episode of an HDF5 dataset, as `volt info --json` lists it.
fn hdf5_episode_json(ep: &Episode, arrays: Vec<String>) -> serde_json::Value {
    json!({
        "id": ep.id, "task": ep.task, "frames": ep.frame_count(), "fps": ep.fps,
        "duration_s": ep.frame_count() as f64 / ep.fps, "state": ep.state.names,
        "commanded": ep.commanded.as_ref().map(|c| c.names.clone()),
        "tcp_pose": ep.tcp_pose.is_some(),
        "cameras": ep.cameras.iter().map(|c| json!({"name": c.name, "role": role_name(c.role)})).collect::<Vec<_>>(),
        "arrays": arrays,
    })
}

/// One text line per episode of an HDF5 dataset.
fn hdf5_episode_line(out: &mut dyn Write, ep: &Episode) {
    let cameras: Vec<String> = ep.cameras.iter().map(|c| format!("{} ({})", c.name, role_name(c.role))).collect();
    let _ = writeln!(
        out,
        "  {}: {} steps at {} Hz, {:.2} s; {} state columns{}; cameras: {}",
        ep.id,
        ep.frame_count(),
        ep.fps,
        ep.frame_count() as f64 / ep.fps,
        ep.state.width(),
        if ep.tcp_pose.is_some() { ", end-effector poses" } else { "" },
        if cameras.is_empty() { "none".into() } else { cameras.join(", ") }
    );
}

fn robomimic_info(f: &RobomimicFile, as_json: bool, out: &mut dyn Write) -> Result<i32, CliError> {
    let steps: usize = f.demos.iter().map(|d| d.episode.frame_count()).sum();
    let env_name = f.env_args.as_ref().and_then(|a| a["env_name"].as_str()).unwrap_or("unknown").to_string();
    let volt = read_volt_attr(&f.path);
    if as_json {
        let demos: Vec<serde_json::Value> = f
            .demos
            .iter()
            .map(|d| {
                let mut arrays: Vec<String> = d.obs.keys().map(|k| format!("obs/{k}")).collect();
                arrays.extend(["actions", "abs_actions", "states", "rewards", "dones"].iter().filter_map(|k| {
                    let present = match *k {
                        "actions" => true,
                        "abs_actions" => d.abs_actions.is_some(),
                        "states" => d.states.is_some(),
                        "rewards" => d.rewards.is_some(),
                        _ => d.dones.is_some(),
                    };
                    present.then(|| k.to_string())
                }));
                hdf5_episode_json(&d.episode, arrays)
            })
            .collect();
        let report = json!({
            "path": f.path, "format": "robomimic", "env_name": env_name, "env_args": f.env_args,
            "actions": f.actions.description, "steps": steps, "masks": f.masks, "not_carried": f.skipped_obs,
            "episodes": demos, "volt": volt,
        });
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap());
        return Ok(0);
    }
    let _ = writeln!(
        out,
        "{}: robomimic, {} demos, {steps} steps at {} Hz ({:.1} s), env {env_name}",
        f.path.display(),
        f.demos.len(),
        f.demos[0].episode.fps,
        steps as f64 / f.demos[0].episode.fps
    );
    let _ = writeln!(out, "  actions: {}", f.actions.description);
    if let Some(d) = f.demos.first() {
        let keys: Vec<&str> = d.obs.keys().map(String::as_str).collect();
        let _ = writeln!(out, "  low-dimensional obs: {}", keys.join(", "));
    }
    for (key, members) in &f.masks {
        let _ = writeln!(out, "  filter key {key}: {} demos", members.len());
    }
    if !f.skipped_obs.is_empty() {
        let _ = writeln!(out, "  not carried by volt resample: {}", f.skipped_obs.join(", "));
    }
    for d in &f.demos {
        hdf5_episode_line(out, &d.episode);
    }
    print_volt_attr(out, volt.as_ref());
    Ok(0)
}

fn aloha_info(d: &AlohaDataset, as_json: bool, out: &mut dyn Write) -> Result<i32, CliError> {
    let steps: usize = d.episodes.iter().map(|e| e.episode.frame_count()).sum();
    let fps = d.episodes[0].episode.fps;
    let volt = read_volt_attr(&d.episodes[0].path);
    if as_json {
        let episodes: Vec<serde_json::Value> = d
            .episodes
            .iter()
            .map(|e| {
                let mut arrays = vec!["observations/qpos".to_string(), "action".to_string()];
                arrays.extend(e.other.keys().map(|k| format!("observations/{k}")));
                let mut json = hdf5_episode_json(&e.episode, arrays);
                json["file"] = json!(e.path);
                json["sim"] = json!(e.sim);
                json
            })
            .collect();
        let report = json!({"path": d.root, "format": "aloha", "steps": steps, "episodes": episodes, "volt": volt});
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap());
        return Ok(0);
    }
    let sim = match d.episodes[0].sim {
        Some(true) => "simulated",
        Some(false) => "real robot",
        None => "sim attribute missing",
    };
    let _ = writeln!(
        out,
        "{}: ALOHA, {} episodes, {steps} steps at {fps} Hz ({:.1} s), {sim}",
        d.root.display(),
        d.episodes.len(),
        steps as f64 / fps
    );
    for e in &d.episodes {
        hdf5_episode_line(out, &e.episode);
    }
    print_volt_attr(out, volt.as_ref());
    Ok(0)
}

/// The `volt` attribute of a file VOLT wrote (robomimic: on `data`; ALOHA: on the root).
fn read_volt_attr(path: &Path) -> Option<serde_json::Value> {
    let file = H5::open(path).ok()?;
    let at = if file.exists("data") { file.file.group("data").ok()? } else { file.file.group("/").ok()? };
    let text = file.string_attr(&at, "data", "volt").ok()??;
    serde_json::from_str(&text).ok()
}

fn print_volt_attr(out: &mut dyn Write, volt: Option<&serde_json::Value>) {
    if let Some(volt) = volt {
        let text = |key: &str| volt[key].as_str().unwrap_or("?").to_string();
        let _ = writeln!(out, "  resampled by volt at {} from {}", text("rates"), text("source"));
        if let Some(action) = volt["actions"].as_str().or(volt["action"].as_str()) {
            let _ = writeln!(out, "  actions: {action}");
        }
    }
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
