//! Datasets on disk: finding the recordings of a dataset path, reading them into episodes,
//! writing resampled episodes back, and the output directory that appears all at once.
//!
//! - [`cdr`]: the ROS 2 messages in CDR.
//! - [`protobuf`]: Foxglove's protobuf schemas through their own descriptors.
//! - [`messages`]: the ROS 2 and Foxglove message types, per encoding.
//! - [`topics`]: which topic is the state, the command, each camera, the episode marker.
//! - [`mcap_read`] / [`mcap_write`]: MCAP recordings; [`mcap_export`]: other episodes as ROS 2 MCAP.
//! - [`lerobot_read`] / [`lerobot_write`]: LeRobot datasets (reads v3.0 and v2.1, writes v3.0).
//! - [`video`]: ffmpeg and ffprobe for LeRobot's videos.
//! - [`frames`]: one camera's frames as JPEG, from either kind of dataset.
//! - [`output_dir`]: a temporary directory renamed into place when complete.

pub mod cdr;
pub mod frames;
pub mod lerobot_read;
pub mod lerobot_write;
pub mod mcap_export;
pub mod mcap_read;
pub mod mcap_write;
pub mod messages;
pub mod output_dir;
pub mod protobuf;
pub mod topics;
pub mod video;

use std::path::{Path, PathBuf};

use crate::error::CliError;

/// The kinds of dataset VOLT reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DatasetKind {
    /// One `.mcap` file, or a directory of them (one or more episodes per file).
    Mcap,
    /// A LeRobot dataset directory (`meta/info.json`).
    LeRobot,
}

/// A dataset, read: MCAP recordings or a LeRobot dataset.
pub enum Dataset {
    Mcap(Vec<mcap_read::McapRecording>),
    LeRobot(lerobot_read::LeRobotDataset),
}

impl Dataset {
    /// Reads the dataset at `path` (MCAP files are read with `options`).
    pub fn open(path: &Path, options: &mcap_read::ReadOptions) -> Result<Self, CliError> {
        match kind_of(path)? {
            DatasetKind::Mcap => {
                let files = mcap_files(path)?;
                Ok(Dataset::Mcap(files.iter().map(|f| mcap_read::read(f, options)).collect::<Result<_, _>>()?))
            }
            DatasetKind::LeRobot => Ok(Dataset::LeRobot(lerobot_read::read(path)?)),
        }
    }

    /// Every episode, in order.
    pub fn episodes(&self) -> Vec<&volt_core::episode::Episode> {
        match self {
            Dataset::Mcap(recordings) => {
                recordings.iter().flat_map(|r| r.episodes.iter().map(|e| &e.episode)).collect()
            }
            Dataset::LeRobot(d) => d.episodes.iter().map(|e| &e.episode).collect(),
        }
    }
}

/// What a dataset path is.
pub fn kind_of(path: &Path) -> Result<DatasetKind, CliError> {
    if path.is_file() {
        return match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => Ok(DatasetKind::Mcap),
            _ => Err(CliError::file(
                path,
                "is not a dataset: give an .mcap file, a directory of .mcap files or a LeRobot dataset directory",
            )),
        };
    }
    if !path.is_dir() {
        return Err(CliError::file(path, "does not exist"));
    }
    if path.join("meta/info.json").is_file() {
        return Ok(DatasetKind::LeRobot);
    }
    if !mcap_files(path)?.is_empty() {
        return Ok(DatasetKind::Mcap);
    }
    Err(CliError::file(path, "holds neither .mcap files nor meta/info.json (a LeRobot dataset)"))
}

/// The MCAP files of a dataset path: the file itself, or a directory's `.mcap` files by name.
pub fn mcap_files(path: &Path) -> Result<Vec<PathBuf>, CliError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| CliError::file(path, format!("cannot list: {e}")))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()) == Some("mcap"))
        .collect();
    files.sort();
    Ok(files)
}
