//! One dataset and its labellings as the label editor sees them: the episode list, an
//! episode's arrays, camera frames as JPEG (a camera's frames are encoded once, on first
//! request, and kept), every labelling of an episode with its revision, and saving the human
//! labelling (checked with the core's rules, written atomically, the previous version kept
//! under `history/`, refused when it was saved elsewhere meanwhile). `volt serve` answers HTTP
//! with it; the desktop app calls it directly. Answers are `volt_app::api` types.
//!
//! The lanes are the labels directories inside the dataset's folder (as `volt sim demos`
//! writes `ground_truth/`), found without flags, then those given with `--labels`.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use sha2::{Digest, Sha256};
use volt_app::api::{
    CameraInfo, EpisodeData, EpisodeList, EpisodeSummary, Failure, FailureKind, LabellingSet, Precondition, Reply,
    Request, Saved, StoredLabelling,
};
use volt_core::episode::Episode;
use volt_core::labels::schema::{labels_file_name, Labels};
use volt_core::sim::tasks::Layout;

use crate::ServeError;
use volt_datasets::frames::jpeg_frames;
use volt_datasets::sim_dir::{read_layouts, SIM_FILE};
use volt_datasets::Dataset;
use volt_files::now_rfc3339 as now;
use volt_files::output::write_atomic;

/// JPEG quality of served frames.
const FRAME_QUALITY: u8 = 85;

/// One camera's frames as JPEG, shared by the requests that read them.
type JpegFrames = Arc<Vec<Vec<u8>>>;

/// A dataset, its read-only labellings and the human labels directory.
pub struct Catalog {
    dataset: Dataset,
    /// Labeller name → labels directory (read-only), in the order given.
    labellings: Vec<(String, PathBuf)>,
    /// Where human labellings are saved.
    human_dir: PathBuf,
    /// (episode number, camera) → its frames as JPEG.
    frames: Mutex<HashMap<(usize, String), JpegFrames>>,
    /// One save at a time (the revision check and the write are one step).
    saving: Mutex<()>,
    /// Episode id → its simulated scene, for datasets recorded by `volt sim demos`.
    layouts: BTreeMap<String, Layout>,
}

/// The revision of a label file: the first 16 hex digits of its SHA-256.
pub fn revision(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().take(8).map(|b| format!("{b:02x}")).collect()
}

fn not_found(what: impl Into<String>) -> Failure {
    Failure::new(FailureKind::NotFound, what)
}

fn invalid(what: impl Into<String>) -> Failure {
    Failure::new(FailureKind::Invalid, what)
}

fn internal(error: impl std::fmt::Display) -> Failure {
    Failure::new(FailureKind::Other, error.to_string())
}

/// The labels directories given as `NAME=DIR` or `DIR` (named after the directory).
pub fn labellings_arg(dirs: &[String]) -> Result<Vec<(String, PathBuf)>, ServeError> {
    dirs.iter()
        .map(|arg| {
            let (name, dir) = match arg.split_once('=') {
                Some((name, dir)) => (name.to_string(), PathBuf::from(dir)),
                None => {
                    let dir = PathBuf::from(arg);
                    let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| arg.clone());
                    (name, dir)
                }
            };
            if !dir.is_dir() {
                return Err(ServeError::file(
                    &dir,
                    "is not a labels directory (one <episode id>.labels.json per episode)",
                ));
            }
            if name == "human" {
                return Err(ServeError::Invalid(format!(
                    "--labels {arg}: \"human\" is the editable lane; give it with --human"
                )));
            }
            Ok((name, dir))
        })
        .collect()
}

/// The labels directories inside a dataset's folder (`path` itself, or the folder of a single
/// recording): its subdirectories, by name, holding the labels of at least one of
/// `episode_ids`, except `human_dir` (the editable lane).
fn labellings_inside(path: &Path, episode_ids: &[&str], human_dir: &Path) -> Vec<(String, PathBuf)> {
    let folder = if path.is_dir() { path } else { path.parent().unwrap_or(Path::new(".")) };
    let Ok(entries) = std::fs::read_dir(folder) else { return Vec::new() };
    let human = human_dir.canonicalize().ok();
    let mut found: Vec<(String, PathBuf)> = entries
        .flatten()
        .map(|entry| entry.path())
        .filter(|dir| dir.is_dir() && dir.canonicalize().ok() != human)
        .filter(|dir| episode_ids.iter().any(|id| labels_file_name(id).is_ok_and(|name| dir.join(name).is_file())))
        .filter_map(|dir| Some((dir.file_name()?.to_str()?.to_string(), dir)))
        .filter(|(name, _)| name != "human")
        .collect();
    found.sort();
    found
}

/// The lanes of a dataset at `path`: the labels directories inside its folder, then `given`
/// (`--labels`); a found directory also given, or named as a given one, is left to the given.
fn lanes_of(path: &Path, dataset: &Dataset, given: Vec<(String, PathBuf)>, human_dir: &Path) -> Vec<(String, PathBuf)> {
    let ids: Vec<&str> = dataset.episodes().iter().map(|e| e.id.as_str()).collect();
    let same_dir =
        |a: &Path, b: &Path| a == b || a.canonicalize().ok().is_some_and(|a| b.canonicalize().ok() == Some(a));
    let mut lanes: Vec<(String, PathBuf)> = labellings_inside(path, &ids, human_dir)
        .into_iter()
        .filter(|(name, dir)| !given.iter().any(|(n, d)| n == name || same_dir(d, dir)))
        .collect();
    lanes.extend(given);
    lanes
}

impl Catalog {
    /// A catalog over `dataset`, read from `path` (its `sim.json`, if any, gives the simulated
    /// scenes), with the labels directories inside its folder and `labellings` as lanes;
    /// creates `human_dir` if needed.
    pub fn new(
        dataset: Dataset,
        path: &Path,
        labellings: Vec<(String, PathBuf)>,
        human_dir: PathBuf,
    ) -> Result<Self, ServeError> {
        std::fs::create_dir_all(&human_dir)
            .map_err(|e| ServeError::file(&human_dir, format!("cannot create the human labels directory: {e}")))?;
        let labellings = lanes_of(path, &dataset, labellings, &human_dir);
        let layouts = if path.join(SIM_FILE).is_file() { read_layouts(path)? } else { BTreeMap::new() };
        Ok(Catalog {
            dataset,
            labellings,
            human_dir,
            frames: Mutex::new(HashMap::new()),
            saving: Mutex::new(()),
            layouts,
        })
    }

    /// Answers a request of the editor.
    pub fn answer(&self, request: &Request) -> Result<Reply, Failure> {
        match request {
            Request::Episodes => Ok(Reply::Episodes(self.episodes())),
            Request::Episode(id) => self.episode_data(id).map(|d| Reply::Episode(Box::new(d))),
            Request::Labels(id) => self.labels(id).map(Reply::Labels),
            Request::Frame { episode, camera, frame } => self.frame(episode, camera, *frame).map(Reply::Frame),
            Request::SaveHuman { episode, json, based_on } => self
                .save_human(
                    episode,
                    json.as_bytes(),
                    based_on.as_deref().map(Precondition::Revision).unwrap_or(Precondition::New),
                )
                .map(Reply::Saved),
        }
    }

    fn episode(&self, id: &str) -> Result<(usize, &Episode), Failure> {
        self.dataset
            .episodes()
            .into_iter()
            .enumerate()
            .find(|(_, e)| e.id == id)
            .ok_or_else(|| not_found(format!("no episode {id:?} in this dataset")))
    }

    /// The labellers and their files for an episode: the read-only ones, then `human`.
    fn label_files(&self, id: &str) -> Vec<(String, PathBuf)> {
        let Ok(name) = labels_file_name(id) else { return Vec::new() };
        self.labellings
            .iter()
            .map(|(labeller, dir)| (labeller.clone(), dir.join(&name)))
            .chain(std::iter::once(("human".to_string(), self.human_dir.join(&name))))
            .filter(|(_, file)| file.is_file())
            .collect()
    }

    pub fn episodes(&self) -> EpisodeList {
        let episodes = self
            .dataset
            .episodes()
            .iter()
            .map(|e| EpisodeSummary {
                id: e.id.clone(),
                task: e.task.clone(),
                frames: e.frame_count(),
                fps: e.fps,
                duration_s: e.frame_count() as f64 / e.fps,
                cameras: CameraInfo::of_episode(e),
                labellers: self.label_files(&e.id).into_iter().map(|(l, _)| l).collect(),
            })
            .collect();
        EpisodeList { episodes }
    }

    pub fn episode_data(&self, id: &str) -> Result<EpisodeData, Failure> {
        let (_, e) = self.episode(id)?;
        Ok(EpisodeData::of_episode(e, self.layouts.get(id).cloned()))
    }

    /// One frame as JPEG; the first request of a camera encodes all its frames.
    pub fn frame(&self, id: &str, camera: &str, index: usize) -> Result<Vec<u8>, Failure> {
        let (number, e) = self.episode(id)?;
        if !e.cameras.iter().any(|c| c.name == camera) {
            return Err(not_found(format!("episode {id} has no camera {camera:?}")));
        }
        if index >= e.frame_count() {
            return Err(not_found(format!("frame {index}: episode {id} has frames 0–{}", e.frame_count() - 1)));
        }
        let key = (number, camera.to_string());
        let cached = self.frames.lock().expect("frame cache").get(&key).cloned();
        let frames = match cached {
            Some(frames) => frames,
            None => {
                let all: Vec<usize> = (0..e.frame_count()).collect();
                let encoded =
                    Arc::new(jpeg_frames(&self.dataset, number, camera, &all, FRAME_QUALITY).map_err(internal)?);
                self.frames.lock().expect("frame cache").insert(key, encoded.clone());
                encoded
            }
        };
        Ok(frames[index].clone())
    }

    /// Every labelling of an episode, by labeller.
    pub fn labels(&self, id: &str) -> Result<LabellingSet, Failure> {
        self.episode(id)?;
        let mut out = LabellingSet::new();
        for (labeller, file) in self.label_files(id) {
            let entry = match std::fs::read(&file) {
                Ok(bytes) => match Labels::from_json(&String::from_utf8_lossy(&bytes)) {
                    Ok(n) => StoredLabelling {
                        labels: Some(serde_json::from_str(&n.labels.to_json()).expect("canonical JSON")),
                        revision: Some(revision(&bytes)),
                        warnings: n.warnings.iter().map(|w| w.message.clone()).collect(),
                        error: None,
                    },
                    Err(e) => StoredLabelling {
                        labels: None,
                        revision: Some(revision(&bytes)),
                        warnings: Vec::new(),
                        error: Some(format!("{}: {e}", file.display())),
                    },
                },
                Err(e) => StoredLabelling {
                    labels: None,
                    revision: None,
                    warnings: Vec::new(),
                    error: Some(format!("{}: cannot read: {e}", file.display())),
                },
            };
            out.insert(labeller, entry);
        }
        Ok(out)
    }

    /// Saves a human labelling of episode `id` (its JSON body), if `precondition` holds.
    pub fn save_human(&self, id: &str, body: &[u8], precondition: Precondition) -> Result<Saved, Failure> {
        let (_, e) = self.episode(id)?;
        let value: serde_json::Value =
            serde_json::from_slice(body).map_err(|err| invalid(format!("the body is not JSON: {err}")))?;
        let normalized = Labels::from_value(&value).map_err(|err| invalid(err.to_string()))?;
        if !normalized.warnings.is_empty() {
            let list: Vec<String> = normalized.warnings.iter().map(|w| w.message.clone()).collect();
            return Err(invalid(format!("the labelling needs repairs: {}", list.join("; "))));
        }
        let mut labels = normalized.labels;
        if labels.episode_id != id {
            return Err(invalid(format!("the labelling is of episode {:?}, not {id:?}", labels.episode_id)));
        }
        if labels.frame_count != e.frame_count() as u64 || (labels.fps - e.fps).abs() > 1e-9 {
            return Err(invalid(format!(
                "the labelling covers {} frames at {} fps; episode {id} has {} at {}",
                labels.frame_count,
                labels.fps,
                e.frame_count(),
                e.fps
            )));
        }
        labels.provenance.labeller = "human".into();
        labels.provenance.created_at = now();
        let name = labels_file_name(id).map_err(|err| invalid(err.to_string()))?;
        let target = self.human_dir.join(&name);
        let text = labels.to_json();
        let _guard = self.saving.lock().expect("save lock");
        let previous = std::fs::read(&target).ok();
        precondition.check(id, previous.as_deref().map(revision).as_deref())?;
        if let Some(previous) = &previous {
            let history = self.human_dir.join("history");
            std::fs::create_dir_all(&history)
                .map_err(|err| internal(ServeError::file(&history, format!("cannot create: {err}"))))?;
            let stamp = now().replace(':', "-");
            let kept = history.join(format!("{id}.{stamp}.{}.labels.json", revision(previous)));
            write_atomic(&kept, previous).map_err(internal)?;
        }
        write_atomic(&target, text.as_bytes()).map_err(internal)?;
        Ok(Saved { saved: target.display().to_string(), revision: revision(text.as_bytes()) })
    }
}
