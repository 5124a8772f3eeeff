//! What the editor asks its data source for, and the shapes of the answers. `volt serve`
//! sends these types as JSON (this module is its wire format) and the desktop app builds them
//! from files, so the browser and the desktop read one format.
//!
//! The app never waits: it [`DataSource::send`]s a request and picks the reply up in a later
//! frame with [`DataSource::poll`].

use serde::{Deserialize, Serialize};
use volt_core::episode::{CameraRole, Episode, Series};
use volt_core::sim::tasks::Layout;

/// One camera of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub name: String,
    pub role: CameraRole,
}

impl CameraInfo {
    /// The cameras of an episode in memory.
    pub fn of_episode(e: &Episode) -> Vec<CameraInfo> {
        e.cameras.iter().map(|c| CameraInfo { name: c.name.clone(), role: c.role }).collect()
    }
}

/// An entry of the episode list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub id: String,
    pub task: String,
    pub frames: usize,
    pub fps: f64,
    pub duration_s: f64,
    pub cameras: Vec<CameraInfo>,
    /// The labellers that have labelled it (`human` included once saved).
    pub labellers: Vec<String>,
}

/// `GET /api/episodes`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeList {
    pub episodes: Vec<EpisodeSummary>,
}

/// An episode's arrays (`GET /api/episodes/{id}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeData {
    pub id: String,
    pub task: String,
    pub fps: f64,
    pub timestamps_s: Vec<f64>,
    /// Joint positions (rad) and gripper, one row per frame.
    pub state: Series,
    pub commanded: Option<Series>,
    pub tcp_pose: Option<Series>,
    pub cameras: Vec<CameraInfo>,
    /// The simulated scene's objects when the dataset was recorded by `volt sim demos`: the
    /// physics view replays the episode in it.
    #[serde(default)]
    pub layout: Option<Layout>,
}

impl EpisodeData {
    /// The arrays of an episode in memory, with its simulated scene if it has one.
    pub fn of_episode(e: &Episode, layout: Option<Layout>) -> Self {
        EpisodeData {
            id: e.id.clone(),
            task: e.task.clone(),
            fps: e.fps,
            timestamps_s: e.timestamps_s.clone(),
            state: e.state.clone(),
            commanded: e.commanded.clone(),
            tcp_pose: e.tcp_pose.clone(),
            cameras: CameraInfo::of_episode(e),
            layout,
        }
    }

    /// The episode again, without camera frames (for replays in the app).
    pub fn to_episode(&self) -> Episode {
        Episode {
            id: self.id.clone(),
            task: self.task.clone(),
            fps: self.fps,
            timestamps_s: self.timestamps_s.clone(),
            state: self.state.clone(),
            action: None,
            commanded: self.commanded.clone(),
            tcp_pose: self.tcp_pose.clone(),
            cameras: Vec::new(),
            source_position: None,
        }
    }
}

/// One labelling of an episode as stored: the labels (canonical JSON, as written by
/// `Labels::to_json`) or why they could not be read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredLabelling {
    #[serde(default)]
    pub labels: Option<serde_json::Value>,
    /// A hash of the file: a save names the revision it was based on.
    #[serde(default)]
    pub revision: Option<String>,
    /// Repairs the file needed (it is shown repaired).
    #[serde(default)]
    pub warnings: Vec<String>,
    #[serde(default)]
    pub error: Option<String>,
}

/// `GET /api/episodes/{id}/labels`: labeller → labelling.
pub type LabellingSet = std::collections::BTreeMap<String, StoredLabelling>;

/// The answer to a save.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Saved {
    /// Where it was written (a path on the server's machine).
    pub saved: String,
    pub revision: String,
}

/// What must hold for a save to go ahead (the server's `If-Match` / `If-None-Match: *`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precondition<'a> {
    /// Nothing (a client that does not say what it is based on).
    None,
    /// The stored labelling is still at this revision (or there is none).
    Revision(&'a str),
    /// There is no stored labelling yet.
    New,
}

impl<'a> Precondition<'a> {
    /// The precondition of the app's saves: based on a revision, or new.
    pub fn of_save(based_on: Option<&'a str>) -> Self {
        based_on.map_or(Precondition::New, Precondition::Revision)
    }

    /// Whether a save of `episode` may replace what is stored (`stored`: its revision).
    pub fn check(&self, episode: &str, stored: Option<&str>) -> Result<(), Failure> {
        let conflict = |why: String| Err(Failure::new(FailureKind::Conflict, why));
        match (self, stored) {
            (Precondition::Revision(expected), Some(current)) if current != *expected => conflict(format!(
                "episode {episode} was saved elsewhere since this copy was loaded (revision {current}, this copy's {expected}); reload it and edit again"
            )),
            (Precondition::New, Some(current)) => conflict(format!(
                "episode {episode} was saved elsewhere (revision {current}) while this copy was new; reload it and edit again"
            )),
            _ => Ok(()),
        }
    }
}

/// What the app asks for.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Request {
    Episodes,
    Episode(String),
    Labels(String),
    /// One camera frame, as JPEG.
    Frame {
        episode: String,
        camera: String,
        frame: usize,
    },
    /// Save the human labelling (canonical JSON), refused if the stored one is no longer at
    /// `based_on`, or (`None`: a new labelling) if one was stored meanwhile.
    SaveHuman {
        episode: String,
        json: String,
        based_on: Option<String>,
    },
}

/// What came back.
#[derive(Clone, Debug, PartialEq)]
pub enum Reply {
    Episodes(EpisodeList),
    Episode(Box<EpisodeData>),
    Labels(LabellingSet),
    Frame(Vec<u8>),
    Saved(Saved),
}

/// Why a request failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailureKind {
    /// The server could not be reached (the app retries).
    Unreachable,
    NotFound,
    /// The request was refused as invalid (e.g. labels that fail validation).
    Invalid,
    /// A save based on an outdated revision.
    Conflict,
    Other,
}

/// A failed request, with the message to show.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    pub kind: FailureKind,
    pub message: String,
}

impl Failure {
    pub fn new(kind: FailureKind, message: impl Into<String>) -> Self {
        Failure { kind, message: message.into() }
    }

    /// The failure an HTTP status stands for.
    pub fn from_status(status: u16, message: impl Into<String>) -> Self {
        let kind = match status {
            404 => FailureKind::NotFound,
            400 | 413 | 422 => FailureKind::Invalid,
            409 | 412 => FailureKind::Conflict,
            _ => FailureKind::Other,
        };
        Failure::new(kind, message)
    }
}

/// Where the editor's data comes from: HTTP in the browser, files on the desktop, memory in
/// tests. Replies may arrive in any order, in any later frame.
pub trait DataSource {
    /// Starts a request.
    fn send(&mut self, request: Request);
    /// The replies that arrived since the last call.
    fn poll(&mut self) -> Vec<(Request, Result<Reply, Failure>)>;
    /// Whether the source can hand a file to the user as a download (the browser can).
    fn offers_download(&self) -> bool {
        false
    }
    /// Hands `text` to the user as a file named `file_name`.
    fn download(&mut self, _file_name: &str, _text: &str) {}
}

impl DataSource for Box<dyn DataSource> {
    fn send(&mut self, request: Request) {
        (**self).send(request)
    }
    fn poll(&mut self) -> Vec<(Request, Result<Reply, Failure>)> {
        (**self).poll()
    }
    fn offers_download(&self) -> bool {
        (**self).offers_download()
    }
    fn download(&mut self, file_name: &str, text: &str) {
        (**self).download(file_name, text)
    }
}

/// The URL path of a request under the server's root (`/api/...`).
pub fn url_path(request: &Request) -> String {
    let id = |s: &str| percent_encode(s);
    match request {
        Request::Episodes => "/api/episodes".into(),
        Request::Episode(e) => format!("/api/episodes/{}", id(e)),
        Request::Labels(e) => format!("/api/episodes/{}/labels", id(e)),
        Request::Frame { episode, camera, frame } => {
            format!("/api/episodes/{}/frames/{}/{frame}.jpg", id(episode), id(camera))
        }
        Request::SaveHuman { episode, .. } => format!("/api/episodes/{}/labels/human", id(episode)),
    }
}

/// Percent-encodes everything but unreserved characters (ids may hold `#` or spaces).
fn percent_encode(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for byte in text.bytes() {
        if byte.is_ascii_alphanumeric() || b"-_.~".contains(&byte) {
            out.push(byte as char);
        } else {
            out.push_str(&format!("%{byte:02X}"));
        }
    }
    out
}

/// Parses a JSON reply body into the reply `request` expects.
pub fn parse_reply(request: &Request, body: &[u8]) -> Result<Reply, Failure> {
    fn json<T: serde::de::DeserializeOwned>(what: &str, body: &[u8]) -> Result<T, Failure> {
        serde_json::from_slice(body).map_err(|e| {
            Failure::new(FailureKind::Other, format!("the server's {what} is not what this app reads: {e}"))
        })
    }
    Ok(match request {
        Request::Episodes => Reply::Episodes(json("episode list", body)?),
        Request::Episode(_) => Reply::Episode(Box::new(json("episode", body)?)),
        Request::Labels(_) => Reply::Labels(json("labellings", body)?),
        Request::Frame { .. } => Reply::Frame(body.to_vec()),
        Request::SaveHuman { .. } => Reply::Saved(json("save answer", body)?),
    })
}

/// The message of an error body (`{"error": "..."}`), or the body itself.
pub fn error_message(body: &[u8]) -> String {
    serde_json::from_slice::<serde_json::Value>(body)
        .ok()
        .and_then(|v| v.get("error").and_then(|e| e.as_str()).map(str::to_string))
        .unwrap_or_else(|| String::from_utf8_lossy(body).trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn paths_escape_ids() {
        assert_eq!(url_path(&Request::Episode("rec#2".into())), "/api/episodes/rec%232");
        let frame = Request::Frame { episode: "a b".into(), camera: "front".into(), frame: 7 };
        assert_eq!(url_path(&frame), "/api/episodes/a%20b/frames/front/7.jpg");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn statuses_map_to_failures() {
        assert_eq!(Failure::from_status(409, "x").kind, FailureKind::Conflict);
        assert_eq!(Failure::from_status(400, "x").kind, FailureKind::Invalid);
        assert_eq!(Failure::from_status(500, "x").kind, FailureKind::Other);
        assert_eq!(error_message(br#"{"error":"bad labels"}"#), "bad labels");
        assert_eq!(error_message(b"plain"), "plain");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn saves_are_refused_when_the_stored_labelling_moved_on() {
        assert!(Precondition::of_save(Some("r1")).check("e", Some("r1")).is_ok());
        assert!(Precondition::of_save(Some("r1")).check("e", None).is_ok());
        assert_eq!(Precondition::of_save(Some("r1")).check("e", Some("r2")).unwrap_err().kind, FailureKind::Conflict);
        assert!(Precondition::of_save(None).check("e", None).is_ok());
        assert!(Precondition::of_save(None).check("e", Some("r2")).unwrap_err().message.contains("saved elsewhere"));
        assert!(Precondition::None.check("e", Some("r2")).is_ok());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn replies_parse_by_request() {
        let list = br#"{"episodes":[{"id":"e","task":"t","frames":3,"fps":20.0,"duration_s":0.15,
            "cameras":[{"name":"front","role":"fixed"}],"labellers":["sail"]}]}"#;
        match parse_reply(&Request::Episodes, list).unwrap() {
            Reply::Episodes(l) => assert_eq!(l.episodes[0].cameras[0].role, CameraRole::Fixed),
            other => panic!("{other:?}"),
        }
        let bad = parse_reply(&Request::Episodes, b"{}").unwrap_err();
        assert!(bad.message.contains("episode list"), "{}", bad.message);
    }
}
