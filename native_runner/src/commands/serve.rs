//! `volt serve`: the label editor's server (axum on tokio). It serves the built web bundle
//! (trunk's `dist/`) and a JSON API over one dataset and its labellings:
//!
//! - `GET  /api/episodes` — every episode: id, task, frames, fps, cameras, the labellers that
//!   have labelled it.
//! - `GET  /api/episodes/{id}` — its arrays: timestamps, state, commanded targets, poses.
//! - `GET  /api/episodes/{id}/frames/{camera}/{frame}` — one camera frame as JPEG (a camera's
//!   frames are encoded once, on first request, and kept).
//! - `GET  /api/episodes/{id}/labels` — every labelling of the episode, by labeller, each with
//!   its revision (a hash of the file).
//! - `PUT  /api/episodes/{id}/labels/human` — saves a human labelling: checked with the core's
//!   rules against the episode, written atomically, the previous version kept under
//!   `history/`. With `If-Match: <revision>` a save based on an older revision is refused
//!   (409), so a second browser tab cannot silently overwrite the first.
//!
//! Binds 127.0.0.1 unless `--host` says otherwise. Unknown episodes, cameras and frames are
//! 404s; label bodies over 1 MB are refused (413); invalid labels are 400 with the validator's
//! message.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path as UrlPath, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use sha2::{Digest, Sha256};
use volt_core::episode::Episode;

use super::prelude::*;
use crate::dataset::frames::jpeg_frames;
use crate::dataset::Dataset;

/// The largest labelling a PUT may carry.
const MAX_LABELS_BYTES: usize = 1 << 20;
/// JPEG quality of served frames.
const FRAME_QUALITY: u8 = 85;

/// One camera's frames as JPEG, shared by the requests that read them.
type JpegFrames = Arc<Vec<Vec<u8>>>;

/// What the handlers share.
struct ServerState {
    dataset: Dataset,
    /// Labeller name → labels directory (read-only), in the order given.
    labellings: Vec<(String, PathBuf)>,
    /// Where human labellings are saved.
    human_dir: PathBuf,
    /// (episode number, camera) → its frames as JPEG.
    frames: Mutex<HashMap<(usize, String), JpegFrames>>,
    /// One save at a time (the revision check and the write are one step).
    saving: Mutex<()>,
}

/// An API error: a status and a message (sent as JSON `{"error": …}`).
struct ApiError(StatusCode, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({"error": self.1}))).into_response()
    }
}

type ApiResult<T> = Result<T, ApiError>;

fn not_found(what: impl std::fmt::Display) -> ApiError {
    ApiError(StatusCode::NOT_FOUND, what.to_string())
}

impl ServerState {
    fn episode(&self, id: &str) -> ApiResult<(usize, &Episode)> {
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
}

/// The revision of a label file: the first 16 hex digits of its SHA-256.
fn revision(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().take(8).map(|b| format!("{b:02x}")).collect()
}

async fn episodes(State(state): State<Arc<ServerState>>) -> Json<serde_json::Value> {
    let list: Vec<serde_json::Value> = state
        .dataset
        .episodes()
        .iter()
        .map(|e| {
            let labellers: Vec<String> = state.label_files(&e.id).into_iter().map(|(l, _)| l).collect();
            json!({
                "id": e.id, "task": e.task, "frames": e.frame_count(), "fps": e.fps,
                "duration_s": e.frame_count() as f64 / e.fps,
                "cameras": e.cameras.iter().map(|c| json!({"name": c.name, "role": c.role})).collect::<Vec<_>>(),
                "labellers": labellers,
            })
        })
        .collect();
    Json(json!({"episodes": list}))
}

async fn episode(
    State(state): State<Arc<ServerState>>,
    UrlPath(id): UrlPath<String>,
) -> ApiResult<Json<serde_json::Value>> {
    let (_, e) = state.episode(&id)?;
    Ok(Json(json!({
        "id": e.id, "task": e.task, "fps": e.fps, "timestamps_s": e.timestamps_s,
        "state": e.state, "commanded": e.commanded, "tcp_pose": e.tcp_pose,
        "cameras": e.cameras.iter().map(|c| json!({"name": c.name, "role": c.role})).collect::<Vec<_>>(),
    })))
}

async fn frame(
    State(state): State<Arc<ServerState>>,
    UrlPath((id, camera, frame)): UrlPath<(String, String, String)>,
) -> ApiResult<Response> {
    let (number, e) = state.episode(&id)?;
    if !e.cameras.iter().any(|c| c.name == camera) {
        return Err(not_found(format!("episode {id} has no camera {camera:?}")));
    }
    let index: usize = frame
        .trim_end_matches(".jpg")
        .parse()
        .ok()
        .filter(|f| *f < e.frame_count())
        .ok_or_else(|| not_found(format!("frame {frame:?}: episode {id} has frames 0–{}", e.frame_count() - 1)))?;
    let cached = state.frames.lock().expect("frame cache").get(&(number, camera.clone())).cloned();
    let frames = match cached {
        Some(frames) => frames,
        None => {
            let worker = state.clone();
            let (count, cam) = (e.frame_count(), camera.clone());
            let encoded = tokio::task::spawn_blocking(move || {
                let all: Vec<usize> = (0..count).collect();
                jpeg_frames(&worker.dataset, number, &cam, &all, FRAME_QUALITY)
            })
            .await
            .map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, format!("frame worker: {e}")))?
            .map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
            let encoded = Arc::new(encoded);
            state.frames.lock().expect("frame cache").insert((number, camera), encoded.clone());
            encoded
        }
    };
    Ok(([(header::CONTENT_TYPE, "image/jpeg"), (header::CACHE_CONTROL, "max-age=3600")], frames[index].clone())
        .into_response())
}

async fn labels(
    State(state): State<Arc<ServerState>>,
    UrlPath(id): UrlPath<String>,
) -> ApiResult<Json<serde_json::Value>> {
    state.episode(&id)?;
    let mut out = serde_json::Map::new();
    for (labeller, file) in state.label_files(&id) {
        let entry = match std::fs::read(&file) {
            Ok(bytes) => match Labels::from_json(&String::from_utf8_lossy(&bytes)) {
                Ok(n) => {
                    json!({"labels": serde_json::from_str::<serde_json::Value>(&n.labels.to_json()).expect("canonical JSON"), "revision": revision(&bytes),
                                 "warnings": n.warnings.iter().map(|w| w.message.clone()).collect::<Vec<_>>()})
                }
                Err(e) => json!({"error": format!("{}: {e}", file.display()), "revision": revision(&bytes)}),
            },
            Err(e) => json!({"error": format!("{}: cannot read: {e}", file.display())}),
        };
        out.insert(labeller, entry);
    }
    Ok(Json(serde_json::Value::Object(out)))
}

async fn save_human(
    State(state): State<Arc<ServerState>>,
    UrlPath(id): UrlPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Json<serde_json::Value>> {
    let (_, e) = state.episode(&id)?;
    let bad = |m: String| ApiError(StatusCode::BAD_REQUEST, m);
    let value: serde_json::Value =
        serde_json::from_slice(&body).map_err(|err| bad(format!("the body is not JSON: {err}")))?;
    let normalized = Labels::from_value(&value).map_err(|err| bad(err.to_string()))?;
    if !normalized.warnings.is_empty() {
        let list: Vec<String> = normalized.warnings.iter().map(|w| w.message.clone()).collect();
        return Err(bad(format!("the labelling needs repairs: {}", list.join("; "))));
    }
    let mut labels = normalized.labels;
    if labels.episode_id != id {
        return Err(bad(format!("the labelling is of episode {:?}, not {id:?}", labels.episode_id)));
    }
    if labels.frame_count != e.frame_count() as u64 || (labels.fps - e.fps).abs() > 1e-9 {
        return Err(bad(format!(
            "the labelling covers {} frames at {} fps; episode {id} has {} at {}",
            labels.frame_count,
            labels.fps,
            e.frame_count(),
            e.fps
        )));
    }
    if labels.provenance.labeller != "human" {
        labels.provenance.labeller = "human".into();
    }
    let name = labels_file_name(&id).map_err(|err| bad(err.to_string()))?;
    let target = state.human_dir.join(&name);
    let text = labels.to_json();
    let _guard = state.saving.lock().expect("save lock");
    let previous = std::fs::read(&target).ok();
    if let (Some(expected), Some(previous)) = (headers.get(header::IF_MATCH), &previous) {
        let expected = expected.to_str().unwrap_or_default().trim_matches('"');
        let current = revision(previous);
        if expected != current {
            return Err(ApiError(
                StatusCode::CONFLICT,
                format!("episode {id} was saved elsewhere since this copy was loaded (revision {current}, this copy's {expected}); reload it and edit again"),
            ));
        }
    }
    let internal = |err: CliError| ApiError(StatusCode::INTERNAL_SERVER_ERROR, err.to_string());
    if let Some(previous) = &previous {
        let history = state.human_dir.join("history");
        std::fs::create_dir_all(&history)
            .map_err(|err| internal(CliError::file(&history, format!("cannot create: {err}"))))?;
        let stamp = now().replace(':', "-");
        let kept = history.join(format!("{id}.{stamp}.{}.labels.json", revision(previous)));
        write_atomic(&kept, previous).map_err(internal)?;
    }
    write_atomic(&target, text.as_bytes()).map_err(internal)?;
    Ok(Json(json!({"saved": target, "revision": revision(text.as_bytes())})))
}

/// The labels directories given as `NAME=DIR` or `DIR` (named after the directory).
fn labellings(dirs: &[String]) -> Result<Vec<(String, PathBuf)>, CliError> {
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
                return Err(CliError::file(
                    &dir,
                    "is not a labels directory (one <episode id>.labels.json per episode)",
                ));
            }
            if name == "human" {
                return Err(CliError::usage(format!(
                    "--labels {arg}: \"human\" is the editable lane; give it with --human"
                )));
            }
            Ok((name, dir))
        })
        .collect()
}

/// The router, for `volt serve` and its tests.
fn router(state: Arc<ServerState>, web_dir: Option<PathBuf>) -> Router {
    let api = Router::new()
        .route("/api/episodes", get(episodes))
        .route("/api/episodes/{id}", get(episode))
        .route("/api/episodes/{id}/frames/{camera}/{frame}", get(frame))
        .route("/api/episodes/{id}/labels", get(labels))
        .route("/api/episodes/{id}/labels/human", axum::routing::put(save_human))
        .layer(DefaultBodyLimit::max(MAX_LABELS_BYTES))
        .with_state(state);
    match web_dir {
        Some(dir) => api.fallback_service(tower_http::services::ServeDir::new(dir)),
        None => api,
    }
}

/// `volt serve`.
pub(crate) fn run(args: &ServeArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let labellings = labellings(&args.labels)?;
    std::fs::create_dir_all(&args.human)
        .map_err(|e| CliError::file(&args.human, format!("cannot create the human labels directory: {e}")))?;
    let web_dir = if args.web.join("index.html").is_file() {
        Some(args.web.clone())
    } else {
        let _ = writeln!(
            out,
            "note: {} has no index.html (build the app with `trunk build`); serving the API only",
            args.web.display()
        );
        None
    };
    let state = Arc::new(ServerState {
        dataset,
        labellings,
        human_dir: args.human.clone(),
        frames: Mutex::new(HashMap::new()),
        saving: Mutex::new(()),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| CliError::usage(format!("cannot start the server runtime: {e}")))?;
    runtime.block_on(async {
        let address = format!("{}:{}", args.host, args.port);
        let listener = tokio::net::TcpListener::bind(&address).await.map_err(|e| {
            CliError::usage(format!("cannot listen on {address}: {e} (another server there? try --port)"))
        })?;
        let bound = listener.local_addr().map_err(|e| CliError::usage(e.to_string()))?;
        let _ = writeln!(out, "serving {} at http://{bound}/ (Ctrl-C stops)", args.path.display());
        let _ = out.flush();
        axum::serve(listener, router(state, web_dir))
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
            .map_err(|e| CliError::usage(format!("the server stopped: {e}")))
    })?;
    Ok(0)
}
