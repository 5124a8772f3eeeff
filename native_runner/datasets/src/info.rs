//! What a dataset holds, for `volt info`: per file or episode its topics, frames, rate,
//! cameras and alignment, what VOLT wrote into it, as text or as JSON.

use std::io::Write;
use std::path::Path;

use serde_json::json;
use volt_core::episode::{CameraRole, Episode};

use crate::aloha::AlohaDataset;
use crate::h5::H5;
use crate::lerobot_read::LeRobotDataset;
use crate::mcap_read::{McapEpisode, McapRecording};
use crate::robomimic::RobomimicFile;
use crate::topics::ACTION_TOPIC;
use crate::Dataset;

/// A camera role as `volt info` and `volt frames` name it.
pub fn role_name(role: CameraRole) -> &'static str {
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

/// Writes what `dataset` (opened from `path`) holds on `out`: as text, or as JSON.
pub fn describe(dataset: &Dataset, path: &Path, as_json: bool, out: &mut dyn Write) {
    match dataset {
        Dataset::Mcap(recordings) => mcap_info(recordings, path, as_json, out),
        Dataset::LeRobot(d) => lerobot_info(d, as_json, out),
        Dataset::Robomimic(f) => robomimic_info(f, as_json, out),
        Dataset::Aloha(d) => aloha_info(d, as_json, out),
    }
}

fn mcap_info(recordings: &[McapRecording], path: &Path, as_json: bool, out: &mut dyn Write) {
    let mut files = Vec::new();
    for r in recordings {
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
    if as_json {
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&json!({"path": path, "files": files})).unwrap());
        return;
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
}

fn lerobot_info(d: &LeRobotDataset, as_json: bool, out: &mut dyn Write) {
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
        return;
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

fn robomimic_info(f: &RobomimicFile, as_json: bool, out: &mut dyn Write) {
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
        return;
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
}

fn aloha_info(d: &AlohaDataset, as_json: bool, out: &mut dyn Write) {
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
        return;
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
