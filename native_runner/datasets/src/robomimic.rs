//! robomimic HDF5 (the format AWE and SAIL train from): one file, `data/demo_N` groups with
//! `actions` (and `abs_actions`), `obs/*` and `next_obs/*` (low-dimensional arrays and uint8
//! camera images `*_image`), `states`, `rewards`, `dones`, the `num_samples` attribute per
//! demo, `env_args` (JSON) on `data`, and filter keys under `mask/`.
//!
//! Reading makes one episode per demo: the state is `robot0_joint_pos` + `robot0_gripper_qpos`
//! (or the `state` array VOLT writes when converting other formats), the recorded command is
//! `actions`, the end-effector pose `robot0_eef_pos` + `robot0_eef_quat`, the cameras the
//! `*_image` arrays. What `actions` mean comes from the controller in `env_args`: robosuite's
//! OSC controllers take scaled deltas, which [`volt_core::resample::step_actions`] composes over the
//! frames a resampled step skips.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};
use volt_core::episode::{Camera, CameraRole, Episode, Series};
use volt_core::labels::schema::SegmentKind;
use volt_core::labels::timecode::nearest_frame;
use volt_core::resample::step_actions::{covered, out_of_range, step_actions, ActionLayout};

use super::frames::{h5_ref, rgb_frames};
use super::h5::{H5Writer, Table, H5};
use super::{Dataset, ResampledOutput};
use crate::DatasetError;

/// The control rate robosuite records at when `env_args` does not say.
pub const DEFAULT_FPS: f64 = 20.0;

/// What the `actions` of a file are, read from its controller configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionMeaning {
    pub layout: ActionLayout,
    /// The controller's input range (robosuite clips commands to it).
    pub input_range: Option<(f64, f64)>,
    pub description: String,
}

/// One demo, read.
pub struct RobomimicDemo {
    /// The group name, `demo_N`; also the episode id.
    pub name: String,
    pub episode: Episode,
    pub actions: Series,
    pub abs_actions: Option<Series>,
    /// Low-dimensional observations (rank 1 or 2), by key.
    pub obs: BTreeMap<String, Table>,
    /// `next_obs/*` when the file has them: low-dimensional ones and the camera keys.
    pub next_obs: Option<(BTreeMap<String, Table>, Vec<String>)>,
    pub states: Option<Table>,
    pub rewards: Option<Table>,
    pub dones: Option<Table>,
    /// String attributes of the demo group (robosuite's `model_file`, `ep_meta`), carried over.
    pub text_attrs: BTreeMap<String, String>,
}

/// A robomimic file, read (images stay in the file).
pub struct RobomimicFile {
    pub path: PathBuf,
    pub env_args: Option<Value>,
    /// `env_args` as stored, written back verbatim.
    pub env_args_text: Option<String>,
    pub demos: Vec<RobomimicDemo>,
    /// Filter key → demo names.
    pub masks: BTreeMap<String, Vec<String>>,
    pub actions: ActionMeaning,
    /// Observation arrays of rank ≥ 3 that are not `*_image` cameras (e.g. depth): not carried.
    pub skipped_obs: Vec<String>,
}

/// Whether `path` is a robomimic file (a `data` group) rather than an ALOHA episode.
pub fn looks_like(file: &H5) -> bool {
    file.exists("data") && !file.exists("observations")
}

/// Reads a robomimic file; `fps` overrides the control rate of `env_args`.
pub fn read(path: &Path, fps: Option<f64>) -> Result<RobomimicFile, DatasetError> {
    let file = H5::open(path)?;
    let data = file.group("data", "a robomimic file keeps its demos under data/demo_N")?;
    let env_args_text = file.string_attr(&data, "data", "env_args")?;
    let env_args = match &env_args_text {
        Some(text) => Some(serde_json::from_str::<Value>(text).map_err(|e| {
            file.error("data", format!("attribute env_args is not JSON ({e}); robomimic writes json.dumps(env_meta)"))
        })?),
        None => None,
    };
    let fps = match fps {
        Some(fps) => fps,
        None => env_args
            .as_ref()
            .and_then(|a| a["env_kwargs"]["control_freq"].as_f64())
            .filter(|f| *f > 0.0)
            .unwrap_or(DEFAULT_FPS),
    };
    let mut names: Vec<String> = file.members(&data, "data", true)?;
    names.sort_by_key(|n| (n.strip_prefix("demo_").and_then(|k| k.parse::<u64>().ok()), n.clone()));
    if names.is_empty() {
        return Err(file.error("data", "has no demo groups (data/demo_0, …)"));
    }
    let demos: Vec<RobomimicDemo> = names.iter().map(|n| read_demo(&file, n, fps)).collect::<Result<_, _>>()?;
    let width = demos[0].actions.width();
    if let Some(d) = demos.iter().find(|d| d.actions.width() != width) {
        return Err(file.error(
            &format!("data/{}/actions", d.name),
            format!(
                "has {} columns but data/{}/actions has {width}; one file has one action space",
                d.actions.width(),
                demos[0].name
            ),
        ));
    }
    let mut masks = BTreeMap::new();
    if file.exists("mask") {
        let mask = file.group("mask", "filter keys are datasets under mask/")?;
        for key in file.members(&mask, "mask", false)? {
            masks.insert(key.clone(), file.strings(&format!("mask/{key}"))?);
        }
    }
    let mut skipped_obs = Vec::new();
    let obs_path = format!("data/{}/obs", names[0]);
    let obs = file.group(&obs_path, "")?;
    for key in file.members(&obs, &obs_path, false)? {
        let rank = file.dataset(&format!("{obs_path}/{key}"), "")?.shape().len();
        if rank >= 3 && !key.ends_with("_image") {
            skipped_obs.push(key);
        }
    }
    Ok(RobomimicFile {
        path: path.to_path_buf(),
        actions: action_meaning(env_args.as_ref(), width),
        env_args,
        env_args_text,
        demos,
        masks,
        skipped_obs,
    })
}

fn read_demo(file: &H5, name: &str, fps: f64) -> Result<RobomimicDemo, DatasetError> {
    let group_path = format!("data/{name}");
    let group = file.group(&group_path, "")?;
    let actions = file.table(&format!("{group_path}/actions"), "every robomimic demo has its actions")?;
    let steps = actions.rows;
    if let Some(n) = file.number_attr(&group, &group_path, "num_samples")? {
        if n as usize != steps {
            return Err(file.error(
                &group_path,
                format!(
                    "attribute num_samples is {n} but {group_path}/actions has {steps} steps; set num_samples to the demo's length"
                ),
            ));
        }
    }
    let same_length = |what: &str, table: &Table| -> Result<(), DatasetError> {
        if table.rows != steps {
            return Err(file.error(
                &format!("{group_path}/{what}"),
                format!(
                    "has {} steps but {group_path}/actions has {steps}; every array of a demo has one row per step",
                    table.rows
                ),
            ));
        }
        Ok(())
    };
    let optional = |what: &str| -> Result<Option<Table>, DatasetError> {
        let path = format!("{group_path}/{what}");
        if !file.exists(&path) {
            return Ok(None);
        }
        let table = file.table(&path, "")?;
        same_length(what, &table)?;
        Ok(Some(table))
    };
    let abs_actions = optional("abs_actions")?;
    let states = optional("states")?;
    let rewards = optional("rewards")?;
    let dones = optional("dones")?;

    let (obs, cameras) = read_obs(file, &group_path, "obs", steps)?;
    let next_obs = if file.exists(&format!("{group_path}/next_obs")) {
        Some(read_obs(file, &group_path, "next_obs", steps)?)
    } else {
        None
    };

    let state = state_of(file, &group_path, &obs)?;
    let tcp_pose = match (obs.get("robot0_eef_pos"), obs.get("robot0_eef_quat")) {
        (Some(p), Some(q)) if p.cols == 3 && q.cols == 4 => Some(Series {
            names: ["x", "y", "z", "qx", "qy", "qz", "qw"].map(String::from).to_vec(),
            data: (0..steps).flat_map(|r| p.row(r).iter().chain(q.row(r)).copied().collect::<Vec<_>>()).collect(),
        }),
        _ => None,
    };
    let mut text_attrs = BTreeMap::new();
    for attr in group.attr_names().unwrap_or_default() {
        if attr != "num_samples" {
            if let Ok(Some(text)) = file.string_attr(&group, &group_path, &attr) {
                text_attrs.insert(attr, text);
            }
        }
    }
    let task = text_attrs
        .get("ep_meta")
        .and_then(|m| serde_json::from_str::<Value>(m).ok())
        .and_then(|m| m["lang"].as_str().map(String::from))
        .unwrap_or_default();
    let episode = Episode {
        id: name.to_string(),
        task,
        fps,
        timestamps_s: (0..steps).map(|i| i as f64 / fps).collect(),
        state,
        action: None,
        commanded: Some(series("action", &actions)),
        tcp_pose,
        cameras: cameras
            .iter()
            .map(|key| Camera {
                name: key.trim_end_matches("_image").to_string(),
                role: camera_role(key),
                frames: (0..steps).map(|i| h5_ref(&format!("{group_path}/obs/{key}"), i)).collect(),
            })
            .collect(),
        source_position: None,
    };
    episode.check().map_err(|e| file.error(&group_path, e))?;
    Ok(RobomimicDemo {
        name: name.to_string(),
        episode,
        actions: series("action", &actions),
        abs_actions: abs_actions.map(|t| series("abs_action", &t)),
        obs,
        next_obs,
        states,
        rewards,
        dones,
        text_attrs,
    })
}

/// The low-dimensional arrays and the camera keys of `obs` or `next_obs`.
fn read_obs(
    file: &H5,
    group_path: &str,
    which: &str,
    steps: usize,
) -> Result<(BTreeMap<String, Table>, Vec<String>), DatasetError> {
    let path = format!("{group_path}/{which}");
    let group = file.group(&path, "robomimic keeps observations under obs/")?;
    let (mut low_dim, mut cameras) = (BTreeMap::new(), Vec::new());
    for key in file.members(&group, &path, false)? {
        let dataset_path = format!("{path}/{key}");
        let rank = file.dataset(&dataset_path, "")?.shape().len();
        let rows = if key.ends_with("_image") {
            let stack = file.image_stack(&dataset_path)?;
            cameras.push(key.clone());
            stack.frames
        } else if rank <= 2 {
            let table = file.table(&dataset_path, "")?;
            let rows = table.rows;
            low_dim.insert(key.clone(), table);
            rows
        } else {
            continue;
        };
        if rows != steps {
            return Err(file.error(
                &dataset_path,
                format!(
                    "has {rows} steps but {group_path}/actions has {steps}; every array of a demo has one row per step"
                ),
            ));
        }
    }
    Ok((low_dim, cameras))
}

/// The robot state of a demo: joints and fingers, or VOLT's `state`, or the end-effector pose.
fn state_of(file: &H5, group_path: &str, obs: &BTreeMap<String, Table>) -> Result<Series, DatasetError> {
    let columns = |key: &str| -> Vec<String> {
        let cols = obs[key].cols;
        (0..cols).map(|c| format!("{key}_{c}")).collect()
    };
    let parts: Vec<&str> = if obs.contains_key("robot0_joint_pos") {
        vec!["robot0_joint_pos", "robot0_gripper_qpos"]
    } else if obs.contains_key(STATE_KEY) {
        vec![STATE_KEY]
    } else if obs.contains_key("robot0_eef_pos") && obs.contains_key("robot0_eef_quat") {
        vec!["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
    } else {
        return Err(file.error(
            &format!("{group_path}/obs"),
            "has neither robot0_joint_pos nor robot0_eef_pos + robot0_eef_quat; the robot state needs one of them",
        ));
    };
    let parts: Vec<&str> = parts.into_iter().filter(|p| obs.contains_key(*p)).collect();
    let mut names = Vec::new();
    for p in &parts {
        names.extend(columns(p));
    }
    let steps = obs[parts[0]].rows;
    let data = (0..steps).flat_map(|r| parts.iter().flat_map(move |p| obs[*p].row(r).to_vec())).collect();
    Ok(Series { names, data })
}

fn series(prefix: &str, table: &Table) -> Series {
    Series { names: (0..table.cols).map(|c| format!("{prefix}_{c}")).collect(), data: table.data.clone() }
}

fn camera_role(key: &str) -> CameraRole {
    if key.contains("eye_in_hand") || key.contains("wrist") {
        CameraRole::Wrist
    } else {
        CameraRole::Fixed
    }
}

/// The observation key VOLT writes the state under when converting other formats.
pub const STATE_KEY: &str = "state";

/// Finds robosuite's arm controller configuration in `env_args` (robosuite 1.4 keeps it at
/// `env_kwargs.controller_configs`, 1.5 under `body_parts`).
fn controller(value: &Value) -> Option<&Value> {
    match value {
        Value::Object(map) => {
            if map.get("type").and_then(Value::as_str).is_some_and(|t| t.starts_with("OSC") || t.starts_with("IK"))
                && (map.contains_key("output_max") || map.contains_key("control_delta"))
            {
                return Some(value);
            }
            map.values().find_map(controller)
        }
        Value::Array(items) => items.iter().find_map(controller),
        _ => None,
    }
}

/// What the actions of a file mean.
pub fn action_meaning(env_args: Option<&Value>, width: usize) -> ActionMeaning {
    let config = env_args.and_then(controller);
    let kind = config.and_then(|c| c["type"].as_str()).unwrap_or("");
    let delta = config.and_then(|c| c["control_delta"].as_bool()).unwrap_or(true);
    let number = |v: &Value, k: usize| v.as_f64().or_else(|| v.get(k).and_then(Value::as_f64));
    let input_max = config.and_then(|c| number(&c["input_max"], 0)).unwrap_or(1.0);
    let input_min = config.and_then(|c| number(&c["input_min"], 0)).unwrap_or(-1.0);
    let rad_per_unit = config.and_then(|c| number(&c["output_max"], 3)).map(|o| o / input_max).unwrap_or(0.5);
    let input_range = Some((input_min, input_max));
    if config.is_some() && !delta {
        return ActionMeaning {
            layout: ActionLayout::Absolute,
            input_range: None,
            description: format!(
                "absolute {kind} targets (control_delta false): each step takes the last covered frame's"
            ),
        };
    }
    match (kind, width) {
        ("OSC_POSE" | "", 7) | ("OSC_POSE" | "", 6) => ActionMeaning {
            layout: ActionLayout::Delta { offsets: 0..3, rotation: Some((3..6, rad_per_unit)) },
            input_range,
            description: format!(
                "{} OSC_POSE deltas: position offsets summed and axis-angle rotations ({rad_per_unit} rad per unit) chained over the covered frames{}",
                if kind.is_empty() { "robomimic's usual (env_args names no controller):" } else { "robosuite" },
                if width == 7 { "; the gripper command is the last covered frame's" } else { "" }
            ),
        },
        ("OSC_POSITION", 4) | ("OSC_POSITION", 3) => ActionMeaning {
            layout: ActionLayout::Delta { offsets: 0..3, rotation: None },
            input_range,
            description: "robosuite OSC_POSITION deltas: position offsets summed over the covered frames; the gripper command is the last covered frame's".into(),
        },
        _ => ActionMeaning {
            layout: ActionLayout::Delta { offsets: 0..width.saturating_sub(1), rotation: None },
            input_range,
            description: format!(
                "deltas of an unrecognised controller ({kind:?}, {width} columns): all but the last column summed over the covered frames, the last (gripper) the last covered frame's"
            ),
        },
    }
}

/// What writing reported.
pub struct RobomimicReport {
    pub demos: usize,
    pub steps: usize,
    pub actions: String,
    /// Composed action values outside the controller's input range.
    pub out_of_range: usize,
}

/// Writes the output demos into a new robomimic file at `target` (its directory exists).
pub fn write(
    dataset: &Dataset,
    outputs: &[ResampledOutput],
    target: &Path,
    mut volt_meta: Value,
) -> Result<RobomimicReport, DatasetError> {
    let source = match dataset {
        Dataset::Robomimic(f) => Some(f),
        _ => None,
    };
    let out = H5Writer::create(target)?;
    let data = out.group("data")?;
    let mut report = RobomimicReport { demos: outputs.len(), steps: 0, actions: String::new(), out_of_range: 0 };
    let mut names_by_source: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut invented_rewards = false;
    for (k, o) in outputs.iter().enumerate() {
        let name = format!("demo_{k}");
        let group_path = format!("data/{name}");
        let group = out.group(&group_path)?;
        let steps = o.resampled.frame_count();
        report.steps += steps;
        let version = &o.version;
        let frames = o.source.frame_count();
        let at_steps: Vec<(f64, f64)> = version.steps.iter().map(|s| (s.position, s.rate)).collect();
        let intervals: Vec<(f64, f64)> = at_steps.iter().map(|&(p, r)| covered(p, r, frames)).collect();
        let demo = source.map(|f| &f.demos[o.number]);

        // Actions.
        let (actions, description) = match (source.zip(demo), &o.source.commanded) {
            (Some((file, d)), _) => {
                let meaning = &file.actions;
                let a = step_actions(&d.actions, version, &meaning.layout);
                if let Some((low, high)) = meaning.input_range {
                    report.out_of_range += out_of_range(&a, &delta_columns(&meaning.layout), low, high);
                }
                (a, meaning.description.clone())
            }
            (None, Some(commanded)) => (
                step_actions(commanded, version, &ActionLayout::Absolute),
                "the source's recorded commands, absolute: each step takes the last covered frame's".to_string(),
            ),
            (None, None) => (
                o.resampled.action.clone().expect("resampled episodes have actions"),
                "the robot state at the next kept step (the source records no commands)".to_string(),
            ),
        };
        report.actions = description;
        out.table(&format!("{group_path}/actions"), &table(&actions))?;
        if let Some(abs) = demo.and_then(|d| d.abs_actions.as_ref()) {
            out.table(
                &format!("{group_path}/abs_actions"),
                &table(&step_actions(abs, version, &ActionLayout::Absolute)),
            )?;
        }

        // Observations.
        let ends: Vec<f64> = intervals.iter().map(|&(start, end)| (end - 1.0).max(start)).collect();
        let at_ends: Vec<(f64, f64)> = ends.iter().zip(&at_steps).map(|(&e, &(_, rate))| (e, rate)).collect();
        match demo {
            Some(d) => {
                for (key, t) in &d.obs {
                    out.table(&format!("{group_path}/obs/{key}"), &t.resampled(key, &at_steps))?;
                }
                for (key, t) in d.next_obs.iter().flat_map(|(next, _)| next) {
                    out.table(&format!("{group_path}/next_obs/{key}"), &t.resampled(key, &at_ends))?;
                }
            }
            None => {
                out.table(&format!("{group_path}/obs/{STATE_KEY}"), &table(&o.resampled.state))?;
                let dataset = out.file.dataset(&format!("{group_path}/obs/{STATE_KEY}")).expect("just written");
                out.string_attr(&dataset, STATE_KEY, "names", &o.resampled.state.names.join(","))?;
                if let Some(pose) = &o.resampled.tcp_pose {
                    let part = |cols: std::ops::Range<usize>| {
                        Table::from_rows(cols.len(), (0..steps).map(|r| pose.row(r)[cols.clone()].to_vec()))
                    };
                    out.table(&format!("{group_path}/obs/robot0_eef_pos"), &part(0..3))?;
                    out.table(&format!("{group_path}/obs/robot0_eef_quat"), &part(3..7))?;
                }
            }
        }
        let picks = o.resampled.source_frames();
        let next_picks: Vec<usize> = ends.iter().map(|e| (nearest_frame(*e) as usize).min(frames - 1)).collect();
        for camera in &o.source.cameras {
            let key = format!("{}_image", camera.name);
            out.rgb_images(&format!("{group_path}/obs/{key}"), &rgb_frames(dataset, o.number, &camera.name, &picks)?)?;
            let with_next =
                source.zip(demo).filter(|(_, d)| d.next_obs.as_ref().is_some_and(|(_, c)| c.contains(&key)));
            if let Some((source_file, d)) = with_next {
                // next_obs images live in next_obs/, which frame references do not reach:
                // frame i of next_obs is frame i + 1 of obs, except the last.
                let file = H5::open(&source_file.path)?;
                let path = format!("data/{}/next_obs/{key}", d.name);
                let stack = file.image_stack(&path)?;
                let images = next_picks
                    .iter()
                    .map(|&f| {
                        file.image(&path, f).map(|p| {
                            image::RgbImage::from_raw(stack.width as u32, stack.height as u32, p).expect("frame size")
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                out.rgb_images(&format!("{group_path}/next_obs/{key}"), &images)?;
            }
        }

        // States, rewards, dones.
        if let Some(states) = demo.and_then(|d| d.states.as_ref()) {
            let rows = picks.iter().map(|&f| states.row(f).to_vec());
            out.table(&format!("{group_path}/states"), &Table::from_rows(states.cols, rows))?;
        }
        let covered_max = |t: &Table| -> Table {
            Table::one_column(intervals.iter().map(|&(start, end)| {
                let first = (start + 1e-9).floor() as usize;
                let last = ((end - 1e-9).ceil() as usize).clamp(first + 1, t.rows);
                (first..last).map(|i| t.row(i)[0]).fold(f64::NEG_INFINITY, f64::max)
            }))
        };
        let zeros_with_last =
            |last: f64| Table::one_column((0..steps).map(|i| if i + 1 == steps { last } else { 0.0 }));
        let source_rewards = demo.and_then(|d| d.rewards.as_ref());
        invented_rewards |= source_rewards.is_none();
        let rewards = source_rewards.map(covered_max).unwrap_or_else(|| zeros_with_last(0.0));
        let dones = demo.and_then(|d| d.dones.as_ref()).map(covered_max).unwrap_or_else(|| zeros_with_last(1.0));
        out.table(&format!("{group_path}/rewards"), &rewards)?;
        out.ints(&format!("{group_path}/dones"), &dones.data.iter().map(|v| *v as i64).collect::<Vec<_>>())?;

        // What VOLT did.
        let kinds: Vec<i64> =
            o.labels.kind_per_frame().iter().map(|k| if *k == SegmentKind::SpeedUp { 1 } else { 0 }).collect();
        out.ints(&format!("{group_path}/volt/segment_kind"), &kinds)?;
        out.table(&format!("{group_path}/volt/source_position"), &Table::one_column(at_steps.iter().map(|s| s.0)))?;
        let volt = out.group(&format!("{group_path}/volt"))?;
        out.string_attr(&volt, &group_path, "labels", &o.labels.to_json())?;
        out.int_attr(&group, &group_path, "num_samples", steps as i64)?;
        out.string_attr(&group, &group_path, "volt_source_demo", &o.source.id)?;
        out.int_attr(&group, &group_path, "volt_version", o.version.offset as i64)?;
        for (attr, text) in demo.map(|d| d.text_attrs.clone()).unwrap_or_default() {
            if !attr.starts_with("volt_") {
                out.string_attr(&group, &group_path, &attr, &text)?;
            }
        }
        names_by_source.entry(o.source.id.clone()).or_default().push(name);
    }
    out.int_attr(&data, "data", "total", report.steps as i64)?;
    let env_args = source.and_then(|f| f.env_args_text.clone()).unwrap_or_else(|| {
        json!({"env_name": outputs[0].source.task, "type": null, "env_kwargs": {"control_freq": outputs[0].resampled.fps},
               "volt_note": "converted by volt from another format: no simulator environment"})
        .to_string()
    });
    out.string_attr(&data, "data", "env_args", &env_args)?;
    volt_meta["actions"] = json!(report.actions);
    volt_meta["actions_out_of_range"] = json!(report.out_of_range);
    if invented_rewards {
        volt_meta["rewards"] = json!("zeros: the source records no rewards (dones is 1 on each demo's last step)");
    }
    out.string_attr(&data, "data", "volt", &volt_meta.to_string())?;
    // Filter keys: each output demo belongs where its source demo did.
    for (key, members) in source.map(|f| f.masks.clone()).unwrap_or_default() {
        let names: Vec<String> =
            members.iter().flat_map(|m| names_by_source.get(m).cloned().unwrap_or_default()).collect();
        out.strings(&format!("mask/{key}"), &names)?;
    }
    out.finish()?;
    Ok(report)
}

fn table(series: &Series) -> Table {
    Table { rows: series.rows(), cols: series.width(), data: series.data.clone(), one_d: false }
}

fn delta_columns(layout: &ActionLayout) -> Vec<usize> {
    match layout {
        ActionLayout::Absolute => Vec::new(),
        ActionLayout::Delta { offsets, rotation } => {
            offsets.clone().chain(rotation.iter().flat_map(|(r, _)| r.clone())).collect()
        }
    }
}
