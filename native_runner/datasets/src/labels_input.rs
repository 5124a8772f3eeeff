//! Reading what users hand to `volt labels …` and `volt plan`: a canonical label file, a raw
//! VLM reply (text), or a saved chat-completion response (JSON with `choices`).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::episode::Episode;
use volt_core::labels::normalize::{NormalizeOptions, Normalized, Warning, WarningCode};
use volt_core::labels::schema::{labels_file_name, Labels, Provenance, LABELS_FILE_SUFFIX};
use volt_core::vlm::reply::{completion_content, parse_reply, ReplyContext};

use crate::DatasetError;

/// The report a labelling writes beside its labels (method, settings, per-episode summary).
pub const LABEL_REPORT: &str = "volt-label.json";

/// How to read a raw reply: the episode's time base and the normaliser's knobs.
#[derive(Clone, Debug, Default)]
pub struct ReplyOptions {
    pub fps: Option<f64>,
    pub frames: Option<u64>,
    pub video_fps: Option<f64>,
    pub episode: Option<String>,
    pub normalize: NormalizeOptions,
}

/// What the input file turned out to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    LabelFile,
    Reply,
}

impl InputKind {
    pub fn as_str(self) -> &'static str {
        match self {
            InputKind::LabelFile => "label file",
            InputKind::Reply => "VLM reply",
        }
    }
}

/// Reads a label file or a reply into labels, with every repair listed.
pub fn load(path: &Path, options: &ReplyOptions, now: &str) -> Result<(Normalized<Labels>, InputKind), DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::file(path, format!("cannot read: {e}")))?;
    let json: Option<Value> = serde_json::from_str(&text).ok();
    if let Some(value) = json.as_ref().filter(|v| v.get("format").is_some()) {
        let labels = Labels::from_value(value).map_err(|e| DatasetError::file(path, e.to_string()))?;
        return Ok((labels, InputKind::LabelFile));
    }
    let (reply, finish_reason, model) = match json.as_ref().filter(|v| v.get("choices").is_some()) {
        Some(response) => {
            let (content, finish) =
                completion_content(response).map_err(|e| DatasetError::file(path, e.to_string()))?;
            (content, finish, response.get("model").and_then(Value::as_str).map(str::to_string))
        }
        None => (text.clone(), None, None),
    };
    let (Some(fps), Some(frames)) = (options.fps, options.frames) else {
        return Err(DatasetError::file(
            path,
            "is not a volt label file (no \"format\": \"volt-labels/1\"); to read it as a raw VLM reply, give the episode's --fps and --frames",
        ));
    };
    let context = ReplyContext { fps, frame_count: frames, video_fps: options.video_fps, finish_reason };
    let parsed =
        parse_reply(&reply, &context, &options.normalize).map_err(|e| DatasetError::file(path, e.to_string()))?;
    let mut provenance = Provenance::new("vlm", env!("CARGO_PKG_VERSION"), now);
    provenance.model = model;
    provenance.parameters.insert("imported_from".into(), Value::String(path.display().to_string()));
    let labels = Labels {
        episode_id: options.episode.clone().unwrap_or_else(|| episode_id_from_path(path)),
        fps,
        frame_count: frames,
        segments: parsed.labels,
        provenance,
    };
    Ok((Normalized { labels, warnings: parsed.warnings }, InputKind::Reply))
}

/// The label files of a labels directory (`*.labels.json`), sorted by name.
pub fn label_files(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DatasetError::file(dir, format!("cannot list: {e}")))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.to_string_lossy().ends_with(LABELS_FILE_SUFFIX))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DatasetError::file(dir, format!("holds no label files (*{LABELS_FILE_SUFFIX})")));
    }
    Ok(files)
}

/// The label files at `path`: the file itself, or every label file of a labels directory.
pub fn label_paths(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if path.is_dir() {
        label_files(path)
    } else {
        Ok(vec![path.to_path_buf()])
    }
}

/// Reads a canonical label file strictly; the repairs it needs come back as warnings.
pub fn read_label_file(path: &Path) -> Result<Normalized<Labels>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::file(path, format!("cannot read: {e}")))?;
    Labels::from_json(&text).map_err(|e| DatasetError::file(path, e.to_string()))
}

/// The labels of an episode: the file itself (`only_episode`: the dataset has one episode),
/// or `<dir>/<episode id>.labels.json`.
pub fn labels_for(path: &Path, episode: &Episode, only_episode: bool) -> Result<Labels, DatasetError> {
    if !path.exists() {
        return Err(DatasetError::file(path, "--labels: no such file or directory; give a labels directory (volt label … --out DIR) or, for a one-episode dataset, its label file"));
    }
    let file = if path.is_dir() {
        let name = labels_file_name(&episode.id).map_err(|e| DatasetError::file(path, e))?;
        let file = path.join(name);
        if !file.is_file() {
            return Err(DatasetError::file(
                &file,
                format!(
                    "no labels for episode {}; label it first (volt label …) or give its file with --labels",
                    episode.id
                ),
            ));
        }
        file
    } else {
        if !only_episode {
            return Err(DatasetError::file(
                path,
                "is one label file but the dataset has several episodes; give a labels directory",
            ));
        }
        path.to_path_buf()
    };
    read_episode_labels(&file, episode)
}

/// Reads the label file of `episode` and checks that it covers the episode's frames at its rate.
pub fn read_episode_labels(path: &Path, episode: &Episode) -> Result<Labels, DatasetError> {
    let labels = read_label_file(path)?.labels;
    if labels.frame_count != episode.frame_count() as u64 || (labels.fps - episode.fps).abs() > 1e-9 {
        return Err(DatasetError::file(
            path,
            format!(
                "the labels cover {} frames at {} fps but episode {} has {} frames at {} Hz; relabel it, or read the dataset with the --rate the labels were made at",
                labels.frame_count,
                labels.fps,
                episode.id,
                episode.frame_count(),
                episode.fps
            ),
        ));
    }
    Ok(labels)
}

/// A warning when a label file's name does not match its episode id.
pub fn file_name_warning(path: &Path, labels: &Labels) -> Option<Warning> {
    let expected = labels_file_name(&labels.episode_id).ok()?;
    let actual = path.file_name()?.to_string_lossy();
    (actual != expected).then(|| {
        Warning::new(
            WarningCode::FileName,
            format!(
                "the file is named {actual} but holds episode {}; a labels directory names it {expected}",
                labels.episode_id
            ),
        )
    })
}

/// The episode id a file name implies: the name without `.labels.json` or its extension.
pub fn episode_id_from_path(path: &Path) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    if let Some(stem) = name.strip_suffix(LABELS_FILE_SUFFIX) {
        return stem.to_string();
    }
    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or(name);
    stem.strip_suffix(".reply").map(str::to_string).unwrap_or(stem)
}

/// One `warning: FILE: message` line per repair.
pub fn print_warnings(err: &mut dyn Write, path: &Path, warnings: &[Warning]) {
    for warning in warnings {
        let _ = writeln!(err, "warning: {}: {}", path.display(), warning.message);
    }
}

/// The labellings at `path` (a file or a labels directory), read strictly, by episode id.
pub fn read_labellings(
    path: &Path,
    err: &mut dyn Write,
) -> Result<std::collections::BTreeMap<String, Labels>, DatasetError> {
    let mut by_episode = std::collections::BTreeMap::new();
    for file in label_paths(path)? {
        let read = read_label_file(&file)?;
        print_warnings(err, &file, &read.warnings);
        if let Some(earlier) = by_episode.insert(read.labels.episode_id.clone(), read.labels) {
            return Err(DatasetError::file(&file, format!("holds episode {} a second time", earlier.episode_id)));
        }
    }
    Ok(by_episode)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episode_ids_from_file_names() {
        assert_eq!(episode_id_from_path(Path::new("a/demo_3.labels.json")), "demo_3");
        assert_eq!(episode_id_from_path(Path::new("a/pick.reply.txt")), "pick");
        assert_eq!(episode_id_from_path(Path::new("episode_000004.json")), "episode_000004");
    }
}
