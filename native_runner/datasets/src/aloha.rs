//! ALOHA HDF5 (the format ACT and DemoSpeedup train from): a folder of `episode_N.hdf5`, each
//! with `/observations/qpos`, `/observations/qvel` (and `/observations/effort` on the real
//! robot), `/observations/images/<camera>` as uint8 `[steps, height, width, 3]`, `/action`
//! (absolute joint targets) and the root attribute `sim`.
//!
//! Reading makes one episode per file: the state is `qpos`, the recorded command `action`.
//! ACT records at 50 Hz; the files do not say so, so that is the default rate.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::episode::{Camera, CameraRole, Episode, Series};
use volt_core::labels::schema::SegmentKind;
use volt_core::resample::step_actions::{step_actions, ActionLayout};

use super::frames::{h5_ref, rgb_frames};
use super::h5::{H5Writer, Table, H5};
use super::{Dataset, ResampledOutput};
use crate::DatasetError;

/// ACT's control rate (DT = 0.02 s).
pub const DEFAULT_FPS: f64 = 50.0;

/// ALOHA's joint order, per arm: six joints and the gripper.
const ARM_JOINTS: [&str; 7] = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper"];

/// One episode file, read (images stay in the file).
pub struct AlohaEpisode {
    pub path: PathBuf,
    pub episode: Episode,
    /// `qvel` and `effort` when present, by name.
    pub other: BTreeMap<String, Table>,
    pub sim: Option<bool>,
}

/// A folder of ALOHA episodes (or one episode file).
pub struct AlohaDataset {
    pub root: PathBuf,
    pub episodes: Vec<AlohaEpisode>,
}

/// Whether an HDF5 file is an ALOHA episode.
pub fn looks_like(file: &H5) -> bool {
    file.exists("observations") && file.exists("action")
}

/// The ALOHA episode files of a folder, in episode order (`episode_2` before `episode_10`).
pub fn episode_files(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::file(dir, format!("cannot list: {e}")))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && matches!(p.extension().and_then(|e| e.to_str()), Some("hdf5" | "h5"))
                && p.file_stem().and_then(|s| s.to_str()).is_some_and(|s| s.starts_with("episode_"))
        })
        .collect();
    let number = |p: &PathBuf| {
        let stem = p.file_stem().unwrap().to_string_lossy().to_string();
        (stem.trim_start_matches("episode_").parse::<u64>().ok(), stem)
    };
    files.sort_by_key(number);
    Ok(files)
}

/// Reads an ALOHA folder (or one episode file); `fps` overrides the 50 Hz default.
pub fn read(path: &Path, fps: Option<f64>) -> Result<AlohaDataset, DatasetError> {
    let files = if path.is_file() { vec![path.to_path_buf()] } else { episode_files(path)? };
    if files.is_empty() {
        return Err(DatasetError::file(path, "holds no episode_N.hdf5 files"));
    }
    let fps = fps.unwrap_or(DEFAULT_FPS);
    let episodes = super::read_each(&files, path, |f| read_episode(f, fps))?;
    let width = episodes[0].episode.state.width();
    if let Some(e) = episodes.iter().find(|e| e.episode.state.width() != width) {
        return Err(DatasetError::file(
            &e.path,
            format!(
                "/observations/qpos has {} joints but {} has {width}; one dataset has one robot",
                e.episode.state.width(),
                episodes[0].path.display()
            ),
        ));
    }
    Ok(AlohaDataset { root: path.to_path_buf(), episodes })
}

fn read_episode(path: &Path, fps: f64) -> Result<AlohaEpisode, DatasetError> {
    let file = H5::open(path)?;
    if file.number_attr(&file.file, "/", "compress")?.unwrap_or(0.0) != 0.0 {
        return Err(file.error(
            "/",
            "has JPEG-compressed images (attribute compress); decompress them first (act-plus-plus's postprocess scripts) — volt reads uint8 image arrays",
        ));
    }
    let qpos = file.table("observations/qpos", "an ALOHA episode records its joint positions there")?;
    let action = file.table("action", "an ALOHA episode records its joint targets there")?;
    let steps = qpos.rows;
    let same_length = |what: &str, rows: usize| -> Result<(), DatasetError> {
        if rows != steps {
            return Err(file.error(
                what,
                format!("has {rows} steps but /observations/qpos has {steps}; every array of an episode has one row per step"),
            ));
        }
        Ok(())
    };
    same_length("action", action.rows)?;
    let mut other = BTreeMap::new();
    for name in ["qvel", "effort"] {
        let path = format!("observations/{name}");
        if file.exists(&path) {
            let table = file.table(&path, "")?;
            same_length(&path, table.rows)?;
            other.insert(name.to_string(), table);
        }
    }
    let mut cameras = Vec::new();
    if file.exists("observations/images") {
        let images = file.group("observations/images", "")?;
        for name in file.members(&images, "observations/images", false)? {
            let dataset = format!("observations/images/{name}");
            same_length(&dataset, file.image_stack(&dataset)?.frames)?;
            cameras.push(Camera {
                role: if name.contains("wrist") { CameraRole::Wrist } else { CameraRole::Fixed },
                frames: (0..steps).map(|i| h5_ref(&dataset, i)).collect(),
                name,
            });
        }
    }
    let sim = file.number_attr(&file.file, "/", "sim")?.map(|v| v != 0.0);
    let names = joint_names(qpos.cols);
    let episode = Episode {
        id: path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default(),
        task: String::new(),
        fps,
        timestamps_s: (0..steps).map(|i| i as f64 / fps).collect(),
        state: Series { names: names.clone(), data: qpos.data },
        action: None,
        commanded: Some(Series {
            names: if action.cols == qpos.cols {
                names
            } else {
                (0..action.cols).map(|c| format!("action_{c}")).collect()
            },
            data: action.data,
        }),
        tcp_pose: None,
        cameras,
        source_position: None,
    };
    episode.check().map_err(|e| file.error("/", e))?;
    Ok(AlohaEpisode { path: path.to_path_buf(), episode, other, sim })
}

/// ALOHA's joint names for two arms (14 columns), numbered names otherwise.
fn joint_names(cols: usize) -> Vec<String> {
    if cols == 2 * ARM_JOINTS.len() {
        ["left", "right"].iter().flat_map(|side| ARM_JOINTS.iter().map(move |j| format!("{side}_{j}"))).collect()
    } else {
        (0..cols).map(|c| format!("qpos_{c}")).collect()
    }
}

/// Writes one output episode as `target` (its directory exists); returns what `/action` holds.
pub fn write_episode(
    dataset: &Dataset,
    o: &ResampledOutput,
    target: &Path,
    volt_meta: &Value,
) -> Result<String, DatasetError> {
    let source = match dataset {
        Dataset::Aloha(d) => Some(&d.episodes[o.number]),
        _ => None,
    };
    let out = H5Writer::create(target)?;
    let at_steps: Vec<(f64, f64)> = o.version.steps.iter().map(|s| (s.position, s.rate)).collect();
    let state = &o.resampled.state;
    out.table(
        "observations/qpos",
        &Table { rows: state.rows(), cols: state.width(), data: state.data.clone(), one_d: false },
    )?;
    match source {
        Some(s) => {
            for (name, table) in &s.other {
                out.table(&format!("observations/{name}"), &table.resampled(name, &at_steps))?;
            }
        }
        None => out.table("observations/qvel", &finite_differences(state, o.resampled.fps))?,
    }
    let picks = o.resampled.source_frames();
    for camera in &o.source.cameras {
        out.rgb_images(
            &format!("observations/images/{}", camera.name),
            &rgb_frames(dataset, o.number, &camera.name, &picks)?,
        )?;
    }
    // Commands are joint targets, except robomimic's (end-effector deltas): those cannot be
    // ALOHA actions, so the reached joint state stands in.
    let joint_targets = o.source.commanded.as_ref().filter(|_| !matches!(dataset, Dataset::Robomimic(_)));
    let (action, meaning) = match joint_targets {
        Some(commanded) => (
            step_actions(commanded, &o.version, &ActionLayout::Absolute),
            "the recorded joint targets, absolute: each step takes the last covered frame's",
        ),
        None => (
            o.resampled.action.clone().expect("resampled episodes have actions"),
            "the robot state at the next kept step (the source records no joint targets)",
        ),
    };
    out.table("action", &Table { rows: action.rows(), cols: action.width(), data: action.data, one_d: false })?;
    let kinds: Vec<i64> =
        o.labels.kind_per_frame().iter().map(|k| if *k == SegmentKind::SpeedUp { 1 } else { 0 }).collect();
    out.ints("volt/segment_kind", &kinds)?;
    out.table("volt/source_position", &Table::one_column(at_steps.iter().map(|s| s.0)))?;
    let volt = out.group("volt")?;
    out.string_attr(&volt, "volt", "labels", &o.labels.to_json())?;
    let root = out.file.group("/").map_err(|e| DatasetError::file(target, e))?;
    out.bool_attr(&root, "/", "sim", source.and_then(|s| s.sim).unwrap_or(false))?;
    let mut meta = volt_meta.clone();
    meta["source_episode"] = Value::from(o.source.id.clone());
    meta["version"] = Value::from(o.version.offset);
    meta["action"] = Value::from(meaning);
    out.string_attr(&root, "/", "volt", &meta.to_string())?;
    out.finish()?;
    Ok(meaning.to_string())
}

/// Joint velocities of a state series by central differences (one-sided at the ends), rad/s.
fn finite_differences(state: &Series, fps: f64) -> Table {
    let n = state.rows();
    let rows = (0..n).map(|r| {
        let (a, b) = (r.saturating_sub(1), (r + 1).min(n - 1));
        let span = (b - a).max(1) as f64 / fps;
        state.row(b).iter().zip(state.row(a)).map(|(x1, x0)| (x1 - x0) / span).collect::<Vec<f64>>()
    });
    Table::from_rows(state.width(), rows)
}
