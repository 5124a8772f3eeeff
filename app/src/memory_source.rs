//! A data source held in memory: labellings without a dataset (the desktop app opened on label
//! files), and the app's tests. Saves are kept in memory with the same revision check as the
//! server's.

use std::collections::{BTreeMap, VecDeque};

use volt_core::labels::schema::Labels;

use crate::api::{
    DataSource, EpisodeData, EpisodeList, EpisodeSummary, Failure, FailureKind, LabellingSet, Precondition, Reply,
    Request, Saved, StoredLabelling,
};

/// One episode's stored labellings: labeller → (canonical JSON, revision).
type Stored = BTreeMap<String, (String, String)>;

/// Episodes, arrays, frames and labellings in memory.
#[derive(Default)]
pub struct MemorySource {
    pub episodes: Vec<EpisodeSummary>,
    pub data: BTreeMap<String, EpisodeData>,
    /// (episode, camera) → JPEG of every frame.
    pub frames: BTreeMap<(String, String), Vec<Vec<u8>>>,
    labellings: BTreeMap<String, Stored>,
    replies: VecDeque<(Request, Result<Reply, Failure>)>,
    revisions: u64,
    /// While set, every request fails as unreachable (a server that is down).
    pub unreachable: bool,
    /// Every request sent, in order (for tests).
    pub sent: Vec<Request>,
}

impl MemorySource {
    /// A source over labellings alone: an episode (no arrays, no video) per episode id.
    pub fn from_labellings(labellings: Vec<Labels>) -> Self {
        let mut source = MemorySource::default();
        for labels in labellings {
            if !source.episodes.iter().any(|e| e.id == labels.episode_id) {
                source.episodes.push(EpisodeSummary {
                    id: labels.episode_id.clone(),
                    task: String::new(),
                    frames: labels.frame_count as usize,
                    fps: labels.fps,
                    duration_s: labels.duration_s(),
                    cameras: Vec::new(),
                    labellers: Vec::new(),
                });
            }
            let labeller = labels.provenance.labeller.clone();
            source.store(&labels.episode_id.clone(), &labeller, labels.to_json());
        }
        source
    }

    /// Adds an episode with its arrays.
    pub fn add_episode(&mut self, summary: EpisodeSummary, data: EpisodeData) {
        self.data.insert(summary.id.clone(), data);
        self.episodes.push(summary);
    }

    /// Stores a labelling of `episode` as `labeller` and returns its revision.
    pub fn store(&mut self, episode: &str, labeller: &str, json: String) -> String {
        self.revisions += 1;
        let revision = format!("r{}", self.revisions);
        self.labellings.entry(episode.to_string()).or_default().insert(labeller.to_string(), (json, revision.clone()));
        if let Some(summary) = self.episodes.iter_mut().find(|e| e.id == episode) {
            if !summary.labellers.iter().any(|l| l == labeller) {
                summary.labellers.push(labeller.to_string());
            }
        }
        revision
    }

    /// The stored JSON of a labelling.
    pub fn stored(&self, episode: &str, labeller: &str) -> Option<&str> {
        self.labellings.get(episode)?.get(labeller).map(|(json, _)| json.as_str())
    }

    fn answer(&mut self, request: &Request) -> Result<Reply, Failure> {
        if self.unreachable {
            return Err(Failure::new(FailureKind::Unreachable, "the server does not answer"));
        }
        let missing = |what: String| Failure::new(FailureKind::NotFound, what);
        match request {
            Request::Episodes => Ok(Reply::Episodes(EpisodeList { episodes: self.episodes.clone() })),
            Request::Episode(id) => self
                .data
                .get(id)
                .map(|d| Reply::Episode(Box::new(d.clone())))
                .ok_or_else(|| missing(format!("episode {id} has no arrays here (labels only)"))),
            Request::Labels(id) => {
                let mut set = LabellingSet::new();
                for (labeller, (json, revision)) in self.labellings.get(id).into_iter().flatten() {
                    let entry = match serde_json::from_str(json) {
                        Ok(value) => StoredLabelling {
                            labels: Some(value),
                            revision: Some(revision.clone()),
                            warnings: Vec::new(),
                            error: None,
                        },
                        Err(e) => StoredLabelling {
                            labels: None,
                            revision: Some(revision.clone()),
                            warnings: Vec::new(),
                            error: Some(format!("not JSON: {e}")),
                        },
                    };
                    set.insert(labeller.clone(), entry);
                }
                Ok(Reply::Labels(set))
            }
            Request::Frame { episode, camera, frame } => self
                .frames
                .get(&(episode.clone(), camera.clone()))
                .and_then(|frames| frames.get(*frame))
                .map(|jpeg| Reply::Frame(jpeg.clone()))
                .ok_or_else(|| missing(format!("no frame {frame} of camera {camera} in episode {episode}"))),
            Request::SaveHuman { episode, json, based_on } => {
                let checked = Labels::from_json(json).map_err(|e| Failure::new(FailureKind::Invalid, e.to_string()))?;
                if let Some(w) = checked.warnings.first() {
                    return Err(Failure::new(
                        FailureKind::Invalid,
                        format!("the labelling needs repairs: {}", w.message),
                    ));
                }
                let current = self.labellings.get(episode).and_then(|s| s.get("human")).map(|(_, r)| r.as_str());
                Precondition::of_save(based_on.as_deref()).check(episode, current)?;
                let revision = self.store(episode, "human", json.clone());
                Ok(Reply::Saved(Saved { saved: format!("memory:{episode}"), revision }))
            }
        }
    }
}

impl DataSource for MemorySource {
    fn send(&mut self, request: Request) {
        self.sent.push(request.clone());
        let reply = self.answer(&request);
        self.replies.push_back((request, reply));
    }

    fn poll(&mut self) -> Vec<(Request, Result<Reply, Failure>)> {
        self.replies.drain(..).collect()
    }
}
