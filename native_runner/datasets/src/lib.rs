//! Datasets on disk: finding the recordings of a dataset path, reading them into episodes,
//! writing resampled episodes back, and the output directory that appears all at once.
//!
//! - [`cdr`]: the ROS 2 messages in CDR.
//! - [`protobuf`]: Foxglove's protobuf schemas through their own descriptors.
//! - [`messages`]: the ROS 2 and Foxglove message types, per encoding.
//! - [`topics`]: which topic is the state, the command, each camera, the episode marker.
//! - [`mcap_read`] / [`mcap_write`]: MCAP recordings; [`mcap_export`]: other episodes as ROS 2 MCAP;
//!   [`mcap_check`]: every length in an MCAP file checked against the file before it is read.
//! - [`lerobot_read`] / [`lerobot_write`]: LeRobot datasets (reads v3.0 and v2.1, writes v3.0).
//! - [`h5`]: HDF5 access for [`robomimic`] (one file of demos) and [`aloha`] (a folder of
//!   episode files), each read and written.
//! - [`info`]: what a dataset holds, as `volt info` prints it.
//! - [`video`]: ffmpeg and ffprobe for LeRobot's videos.
//! - [`frames`]: one camera's frames as JPEG, from either kind of dataset.
//! - [`output_dir`]: a temporary directory renamed into place when complete.
//! - [`sim_dir`]: the demo directories of `volt sim demos` (`sim.json`, layouts, cameras).
//! - [`resample_write`]: a dataset written resampled by its labels, in any of the formats.
//! - [`labels_input`]: label files, raw VLM replies and saved responses, read.
//! - [`labels_check`]: labellings checked and repaired (`volt labels check`).
//! - [`matrix_input`]: numeric tables from .csv, .npy and .json.

pub mod aloha;
pub mod cdr;
mod error;
pub mod frames;
pub mod h5;
pub mod info;
pub mod labels_check;
pub mod labels_input;
pub mod lerobot_read;
pub mod lerobot_write;
pub mod matrix_input;
pub mod mcap_check;
pub mod mcap_export;
pub mod mcap_read;
pub mod mcap_write;
pub mod messages;
pub mod output_dir;
pub mod protobuf;
pub mod resample_write;
pub mod robomimic;
pub mod sim_dir;
pub mod topics;
pub mod video;

use std::path::{Path, PathBuf};

pub use error::DatasetError;

/// What the action of a resampled step is, as `volt info` and the outputs' metadata say it.
pub const ACTION_MEANING: &str =
    "the robot state at the next kept step (the reached pose, as the paper trains on); the recorded command, if any, stays in its own field";

/// One output episode of the HDF5 writers: a version of a source episode, resampled.
pub struct ResampledOutput<'a> {
    /// The source episode's place in [`Dataset::episodes`].
    pub number: usize,
    pub source: &'a volt_core::episode::Episode,
    pub resampled: volt_core::episode::Episode,
    pub labels: volt_core::labels::schema::Labels,
    pub version: volt_core::resample::Version,
}

/// The kinds of dataset VOLT reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DatasetKind {
    /// One `.mcap` file, or a directory of them (one or more episodes per file).
    Mcap,
    /// A LeRobot dataset directory (`meta/info.json`).
    LeRobot,
    /// One robomimic `.hdf5` file (`data/demo_N`).
    Robomimic,
    /// ALOHA episodes: a directory of `episode_N.hdf5`, or one of them.
    Aloha,
}

/// A dataset, read.
pub enum Dataset {
    Mcap(Vec<mcap_read::McapRecording>),
    LeRobot(lerobot_read::LeRobotDataset),
    Robomimic(robomimic::RobomimicFile),
    Aloha(aloha::AlohaDataset),
}

impl Dataset {
    /// Reads the dataset at `path` (with `options`: MCAP's topics and clock, the control rate).
    ///
    /// Every recording is read before any command writes anything, so one bad file in a
    /// directory stops the run with nothing written, its error naming the file (a command that
    /// skipped it would write a dataset silently missing episodes).
    pub fn open(path: &Path, options: &mcap_read::ReadOptions) -> Result<Self, DatasetError> {
        match kind_of(path)? {
            DatasetKind::Mcap => {
                let files = mcap_files(path)?;
                Ok(Dataset::Mcap(read_each(&files, path, |f| mcap_read::read(f, options))?))
            }
            DatasetKind::LeRobot => Ok(Dataset::LeRobot(lerobot_read::read(path)?)),
            DatasetKind::Robomimic => Ok(Dataset::Robomimic(robomimic::read(path, options.rate_hz)?)),
            DatasetKind::Aloha => Ok(Dataset::Aloha(aloha::read(path, options.rate_hz)?)),
        }
    }

    /// Every episode, in order.
    pub fn episodes(&self) -> Vec<&volt_core::episode::Episode> {
        match self {
            Dataset::Mcap(recordings) => {
                recordings.iter().flat_map(|r| r.episodes.iter().map(|e| &e.episode)).collect()
            }
            Dataset::LeRobot(d) => d.episodes.iter().map(|e| &e.episode).collect(),
            Dataset::Robomimic(f) => f.demos.iter().map(|d| &d.episode).collect(),
            Dataset::Aloha(d) => d.episodes.iter().map(|e| &e.episode).collect(),
        }
    }

    pub fn kind(&self) -> DatasetKind {
        match self {
            Dataset::Mcap(_) => DatasetKind::Mcap,
            Dataset::LeRobot(_) => DatasetKind::LeRobot,
            Dataset::Robomimic(_) => DatasetKind::Robomimic,
            Dataset::Aloha(_) => DatasetKind::Aloha,
        }
    }

    /// The file (or directory) holding episode number `episode`, for error messages.
    pub fn path_of(&self, episode: usize) -> PathBuf {
        match self {
            Dataset::Mcap(recordings) => recordings
                .iter()
                .flat_map(|r| r.episodes.iter().map(move |_| r.path.clone()))
                .nth(episode)
                .unwrap_or_default(),
            Dataset::LeRobot(d) => d.root.clone(),
            Dataset::Robomimic(f) => f.path.clone(),
            Dataset::Aloha(d) => d.episodes[episode].path.clone(),
        }
    }
}

/// Reads every file of a dataset directory `dir` in turn; the first that fails stops the run,
/// its error saying which of how many it was and that nothing was written.
pub(crate) fn read_each<T>(
    files: &[PathBuf],
    dir: &Path,
    read: impl Fn(&Path) -> Result<T, DatasetError>,
) -> Result<Vec<T>, DatasetError> {
    let count = files.len();
    files
        .iter()
        .enumerate()
        .map(|(k, file)| {
            read(file).map_err(|e| match count {
                1 => e,
                _ => DatasetError::Invalid(format!(
                    "{e} (file {} of {count} in {}; stopped before writing anything: fix the file or move it out)",
                    k + 1,
                    dir.display()
                )),
            })
        })
        .collect()
}

const WHAT_IS_A_DATASET: &str = "give an .mcap file or a directory of them, a LeRobot dataset directory, a robomimic .hdf5 file, or an ALOHA directory of episode_N.hdf5 (or one of them)";

/// What a dataset path is.
pub fn kind_of(path: &Path) -> Result<DatasetKind, DatasetError> {
    if path.is_file() {
        return match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => Ok(DatasetKind::Mcap),
            Some("hdf5" | "h5") => {
                let file = h5::H5::open(path)?;
                if robomimic::looks_like(&file) {
                    Ok(DatasetKind::Robomimic)
                } else if aloha::looks_like(&file) {
                    Ok(DatasetKind::Aloha)
                } else {
                    Err(DatasetError::file(
                        path,
                        "is HDF5 but has neither a data group (robomimic keeps its demos under data/demo_N) nor /observations and /action (an ALOHA episode)",
                    ))
                }
            }
            _ => Err(DatasetError::file(path, format!("is not a dataset: {WHAT_IS_A_DATASET}"))),
        };
    }
    if !path.is_dir() {
        return Err(DatasetError::file(path, "does not exist"));
    }
    if path.join("meta/info.json").is_file() {
        return Ok(DatasetKind::LeRobot);
    }
    if !mcap_files(path)?.is_empty() {
        return Ok(DatasetKind::Mcap);
    }
    if !aloha::episode_files(path)?.is_empty() {
        return Ok(DatasetKind::Aloha);
    }
    // A directory with robomimic files in it (e.g. a `volt resample` output): name the file.
    let hdf5: Vec<String> = std::fs::read_dir(path)
        .map_err(|e| DatasetError::file(path, format!("cannot list: {e}")))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("hdf5" | "h5")))
        .map(|p| p.display().to_string())
        .collect();
    if !hdf5.is_empty() {
        return Err(DatasetError::file(path, format!("holds {}: give a robomimic file itself", hdf5.join(", "))));
    }
    Err(DatasetError::file(path, format!("holds no dataset VOLT reads: {WHAT_IS_A_DATASET}")))
}

/// The MCAP files of a dataset path: the file itself, or a directory's `.mcap` files by name.
pub fn mcap_files(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| DatasetError::file(path, format!("cannot list: {e}")))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()) == Some("mcap"))
        .collect();
    files.sort();
    Ok(files)
}
