//! The label editor's server behind `volt serve` (axum on tokio). It serves the built web bundle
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
//!   (409), and with `If-None-Match: *` a save of a new labelling when one was stored
//!   meanwhile, so a second browser tab cannot silently overwrite the first.
//!
//! The answers are `volt_app::api` types; [`crate::catalog`] computes them.
//!
//! The web bundle is sent compressed by `Accept-Encoding`: a file's `.br` or `.gz` twin where
//! the build wrote one (`scripts/build-web.sh --release` does), else gzip on the fly (as the
//! API's JSON; JPEG frames are sent as they are). Files with a content hash in their name
//! (trunk's `volt-web-<hash>_bg.wasm`) may be cached for a year; the rest are revalidated.
//!
//! Binds where it is told (`volt serve` says 127.0.0.1 unless `--host` says otherwise). Unknown episodes, cameras and frames are
//! 404s; label bodies over 1 MB are refused (413); invalid labels are 400 with the validator's
//! message.

use std::path::PathBuf;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path as UrlPath, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use tower_http::compression::{CompressionLayer, CompressionLevel};
use tower_http::services::ServeDir;
use volt_app::api::{Failure, FailureKind, Precondition, Reply, Request};

use std::io::Write;
use std::path::Path;

use serde_json::json;

use crate::catalog::Catalog;
use crate::ServeError;

/// The largest labelling a PUT may carry.
const MAX_LABELS_BYTES: usize = 1 << 20;

/// An API error: a status and a message (sent as JSON `{"error": …}`).
struct ApiError(StatusCode, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({"error": self.1}))).into_response()
    }
}

impl From<Failure> for ApiError {
    fn from(failure: Failure) -> Self {
        let status = match failure.kind {
            FailureKind::NotFound => StatusCode::NOT_FOUND,
            FailureKind::Invalid => StatusCode::BAD_REQUEST,
            FailureKind::Conflict => StatusCode::CONFLICT,
            FailureKind::Unreachable | FailureKind::Other => StatusCode::INTERNAL_SERVER_ERROR,
        };
        ApiError(status, failure.message)
    }
}

type ApiResult<T> = Result<T, ApiError>;
type Shared = State<Arc<Catalog>>;

/// Answers a request on a blocking thread (frames are encoded, files read) as JSON.
async fn answer(catalog: Arc<Catalog>, request: Request) -> ApiResult<Response> {
    let reply = tokio::task::spawn_blocking(move || catalog.answer(&request))
        .await
        .map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, format!("worker: {e}")))??;
    Ok(match reply {
        Reply::Episodes(list) => Json(list).into_response(),
        Reply::Episode(data) => Json(data).into_response(),
        Reply::Labels(set) => Json(set).into_response(),
        Reply::Saved(saved) => Json(saved).into_response(),
        Reply::Frame(jpeg) => {
            ([(header::CONTENT_TYPE, "image/jpeg"), (header::CACHE_CONTROL, "max-age=3600")], jpeg).into_response()
        }
    })
}

async fn episodes(State(catalog): Shared) -> ApiResult<Response> {
    answer(catalog, Request::Episodes).await
}

async fn episode(State(catalog): Shared, UrlPath(id): UrlPath<String>) -> ApiResult<Response> {
    answer(catalog, Request::Episode(id)).await
}

async fn frame(
    State(catalog): Shared,
    UrlPath((id, camera, frame)): UrlPath<(String, String, String)>,
) -> ApiResult<Response> {
    let index: usize = frame
        .trim_end_matches(".jpg")
        .parse()
        .map_err(|_| ApiError(StatusCode::NOT_FOUND, format!("frame {frame:?} is not a frame number")))?;
    answer(catalog, Request::Frame { episode: id, camera, frame: index }).await
}

async fn labels(State(catalog): Shared, UrlPath(id): UrlPath<String>) -> ApiResult<Response> {
    answer(catalog, Request::Labels(id)).await
}

async fn save_human(
    State(catalog): Shared,
    UrlPath(id): UrlPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Response> {
    let value = |name| headers.get(name).map(|v| v.to_str().unwrap_or_default().trim_matches('"').to_string());
    let (if_match, if_none_match) = (value(header::IF_MATCH), value(header::IF_NONE_MATCH));
    let saved = tokio::task::spawn_blocking(move || {
        let precondition = match (&if_match, if_none_match.as_deref()) {
            (Some(revision), _) => Precondition::Revision(revision),
            (None, Some("*")) => Precondition::New,
            _ => Precondition::None,
        };
        catalog.save_human(&id, &body, precondition)
    })
    .await
    .map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, format!("worker: {e}")))??;
    Ok(Json(saved).into_response())
}

/// The router, for `volt serve` and its tests.
fn router(catalog: Arc<Catalog>, web_dir: Option<PathBuf>) -> Router {
    let api = Router::new()
        .route("/api/episodes", get(episodes))
        .route("/api/episodes/{id}", get(episode))
        .route("/api/episodes/{id}/frames/{camera}/{frame}", get(frame))
        .route("/api/episodes/{id}/labels", get(labels))
        .route("/api/episodes/{id}/labels/human", axum::routing::put(save_human))
        .layer(DefaultBodyLimit::max(MAX_LABELS_BYTES))
        .with_state(catalog);
    let app = match web_dir {
        Some(dir) => {
            let files = ServeDir::new(dir).precompressed_br().precompressed_gzip();
            api.fallback_service(Router::new().fallback_service(files).layer(axum::middleware::from_fn(cache_control)))
        }
        None => api,
    };
    // On the fly: fast over loopback; the bundle's large files come precompressed.
    app.layer(CompressionLayer::new().quality(CompressionLevel::Fastest))
}

/// Whether a file name carries a content hash, as trunk writes them: `<name>-<hex>.js`,
/// `<name>-<hex>_bg.wasm` (at least 8 hex digits).
fn is_content_hashed(path: &str) -> bool {
    let name = path.rsplit('/').next().unwrap_or_default();
    let stem = name.split('.').next().unwrap_or_default();
    let stem = stem.strip_suffix("_bg").unwrap_or(stem);
    stem.rsplit_once('-').is_some_and(|(_, hash)| hash.len() >= 8 && hash.chars().all(|c| c.is_ascii_hexdigit()))
}

/// Cache headers of the web bundle: a year for content-hashed files, revalidation for the rest
/// (index.html names the current hashes); each varies by `Accept-Encoding` (its twins).
async fn cache_control(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let immutable = is_content_hashed(request.uri().path());
    let mut response = next.run(request).await;
    if response.status().is_success() || response.status() == StatusCode::NOT_MODIFIED {
        let policy = if immutable { "public, max-age=31536000, immutable" } else { "no-cache" };
        let headers = response.headers_mut();
        headers.insert(header::CACHE_CONTROL, HeaderValue::from_static(policy));
        headers.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    }
    response
}

/// Serves `catalog` (of the dataset at `path`) and the web app until Ctrl-C.
pub fn serve(catalog: Arc<Catalog>, path: &Path, listen: &Listen, out: &mut dyn Write) -> Result<(), ServeError> {
    let (web, host, port) = (&listen.web, &listen.host, listen.port);
    let web_dir = if web.join("index.html").is_file() {
        Some(web.to_path_buf())
    } else {
        let _ = writeln!(
            out,
            "note: {} has no index.html (build the app with `trunk build`); serving the API only",
            web.display()
        );
        None
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| ServeError::Server(format!("cannot start the server runtime: {e}")))?;
    runtime.block_on(async {
        let address = format!("{host}:{port}");
        let listener = tokio::net::TcpListener::bind(&address).await.map_err(|e| {
            ServeError::Server(format!("cannot listen on {address}: {e} (another server there? try --port)"))
        })?;
        let bound = listener.local_addr().map_err(|e| ServeError::Server(e.to_string()))?;
        let _ = writeln!(out, "serving {} at http://{bound}/ (Ctrl-C stops)", path.display());
        let _ = out.flush();
        axum::serve(listener, router(catalog, web_dir))
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
            .map_err(|e| ServeError::Server(format!("the server stopped: {e}")))
    })
}

/// Where the server listens and what it serves besides the API.
#[derive(Clone, Debug)]
pub struct Listen {
    /// The built web app (trunk's output); served when it has an index.html.
    pub web: PathBuf,
    pub host: String,
    pub port: u16,
}

#[cfg(test)]
mod tests {
    use super::is_content_hashed;

    #[test]
    fn trunk_s_hashed_names_are_recognised() {
        assert!(is_content_hashed("/volt-web-3f2a9c0d1e4b5a67_bg.wasm"));
        assert!(is_content_hashed("/volt-web-3f2a9c0d1e4b5a67.js"));
        assert!(is_content_hashed("/snippets/x/volt-web-deadbeef.js"));
        assert!(!is_content_hashed("/"));
        assert!(!is_content_hashed("/index.html"));
        assert!(!is_content_hashed("/volt-web.js"));
        assert!(!is_content_hashed("/label-editor.js"));
        assert!(!is_content_hashed("/volt-web-3f2a9c0g1e4b5a67.js"));
    }
}
