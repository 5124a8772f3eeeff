//! `volt serve` over the bundled simulated demos: the episode list, arrays, camera frames,
//! labellings by labeller (those inside the dataset folder without flags), saving a human
//! labelling (checked, atomic, history kept, stale saves refused), what it refuses, and the web
//! bundle sent compressed with cache headers.

use std::io::Read;

use serde_json::Value;
use volt_core::labels::schema::Labels;
use volt_tests::{copy_dir, http, painted_index, repo, serve, Server};

/// `volt serve DATASET` with the web app in `web` and human labels under `tmp`.
fn serve_app(dataset: &str, tmp: &std::path::Path, web: &std::path::Path) -> Server {
    serve(&[dataset, "--human", tmp.join("human").to_str().unwrap(), "--web", web.to_str().unwrap()])
}

fn get_json(server: &Server, path: &str) -> (u16, Value) {
    let (status, _, body) = http("GET", server.port, path, &[], b"");
    (status, serde_json::from_slice(&body).unwrap_or(Value::Null))
}

#[test]
fn the_api_serves_episodes_frames_and_labellings_and_saves_human_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let human = tmp.path().join("human");
    let truth = repo().join("assets/demos/sim/ground_truth");
    let server = serve(&[
        "assets/demos/sim",
        "--labels",
        &format!("truth={}", truth.display()),
        "--human",
        human.to_str().unwrap(),
        "--web",
        tmp.path().join("no-web").to_str().unwrap(),
    ]);

    let (status, list) = get_json(&server, "/api/episodes");
    assert_eq!(status, 200);
    let episodes = list["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 4);
    let tower = episodes.iter().find(|e| e["id"] == "tower-transfer-0000").unwrap();
    assert_eq!(tower["labellers"], serde_json::json!(["truth"]));
    assert_eq!(tower["cameras"][1], serde_json::json!({"name": "wrist", "role": "wrist"}));

    let (status, arrays) = get_json(&server, "/api/episodes/tower-transfer-0000");
    assert_eq!(status, 200);
    let frames = tower["frames"].as_u64().unwrap() as usize;
    assert_eq!(arrays["timestamps_s"].as_array().unwrap().len(), frames);
    assert_eq!(arrays["state"]["names"][7], "gripper_width");

    let (status, headers, jpeg) =
        http("GET", server.port, "/api/episodes/tower-transfer-0000/frames/front/40", &[], b"");
    assert_eq!(status, 200);
    assert!(headers.iter().any(|(n, v)| n == "content-type" && v == "image/jpeg"));
    let image = image::load_from_memory(&jpeg).unwrap();
    assert_eq!((image.width(), image.height()), (160, 120));
    let last = format!("/api/episodes/tower-transfer-0000/frames/front/{}", frames - 1);
    assert_eq!(http("GET", server.port, &last, &[], b"").0, 200);

    // Saving: the ground truth, edited, as the human labelling.
    let (_, labellings) = get_json(&server, "/api/episodes/tower-transfer-0000/labels");
    let mut labels: Labels = Labels::from_value(&labellings["truth"]["labels"]).unwrap().labels;
    labels.segments[0].subtask = "reach for the tower".into();
    let put = |labels: &Labels, revision: Option<&str>| {
        let headers: Vec<(&str, &str)> = revision.map(|r| vec![("If-Match", r)]).unwrap_or_default();
        let (status, _, body) = http(
            "PUT",
            server.port,
            "/api/episodes/tower-transfer-0000/labels/human",
            &headers,
            labels.to_json().as_bytes(),
        );
        (status, serde_json::from_slice::<Value>(&body).unwrap())
    };
    let (status, saved) = put(&labels, None);
    assert_eq!(status, 200, "{saved}");
    let first_revision = saved["revision"].as_str().unwrap().to_string();
    let on_disk = std::fs::read_to_string(human.join("tower-transfer-0000.labels.json")).unwrap();
    let on_disk = Labels::from_json(&on_disk).unwrap().labels;
    assert_eq!(on_disk.segments[0].subtask, "reach for the tower");
    assert_eq!(on_disk.provenance.labeller, "human");
    let (_, labellings) = get_json(&server, "/api/episodes/tower-transfer-0000/labels");
    assert_eq!(labellings["human"]["revision"], first_revision.as_str());

    // Tab A saves on top of the first revision; tab B, still on it, is refused.
    labels.segments[0].subtask = "tab A".into();
    let (status, _) = put(&labels, Some(&first_revision));
    assert_eq!(status, 200);
    labels.segments[0].subtask = "tab B".into();
    let (status, refused) = put(&labels, Some(&first_revision));
    assert_eq!(status, 409, "{refused}");
    assert!(refused["error"].as_str().unwrap().contains("reload it"), "{refused}");
    let history: Vec<_> = std::fs::read_dir(human.join("history")).unwrap().collect();
    assert_eq!(history.len(), 1, "the version tab A replaced is kept");

    // Invalid labellings get the validator's message; nothing changes on disk.
    let before = std::fs::read(human.join("tower-transfer-0000.labels.json")).unwrap();
    let mut short = labels.clone();
    short.frame_count -= 10;
    short.segments.last_mut().unwrap().end_frame -= 10;
    let (status, message) = put(&short, None);
    assert_eq!(status, 400);
    assert!(
        message["error"].as_str().unwrap().contains("frames at 20 fps; episode tower-transfer-0000 has"),
        "{message}"
    );
    let (status, _, _) = http("PUT", server.port, "/api/episodes/tower-transfer-0000/labels/human", &[], b"{not json");
    assert_eq!(status, 400);
    let big = vec![b' '; 2 << 20];
    let (status, _, _) = http("PUT", server.port, "/api/episodes/tower-transfer-0000/labels/human", &[], &big);
    assert_eq!(status, 413);
    assert_eq!(std::fs::read(human.join("tower-transfer-0000.labels.json")).unwrap(), before);

    // Unknown episodes, cameras, frames and paths are 404s.
    for path in [
        "/api/episodes/nope",
        "/api/episodes/tower-transfer-0000/frames/side/0",
        &format!("/api/episodes/tower-transfer-0000/frames/front/{frames}"),
        "/api/episodes/..%2F..%2Fetc/labels",
        "/../../etc/passwd",
    ] {
        assert_eq!(http("GET", server.port, path, &[], b"").0, 404, "{path}");
    }
}

#[test]
fn the_built_app_is_served_beside_the_api() {
    let tmp = tempfile::tempdir().unwrap();
    let web = tmp.path().join("dist");
    std::fs::create_dir_all(&web).unwrap();
    std::fs::write(web.join("index.html"), "<!doctype html><title>volt</title>").unwrap();
    let server = serve_app("tests/fixtures/datasets/lerobot_v30", tmp.path(), &web);
    let (status, _, page) = http("GET", server.port, "/", &[], b"");
    assert_eq!(status, 200);
    assert!(String::from_utf8_lossy(&page).contains("<title>volt</title>"));
    // Frames of a LeRobot dataset come from its decoded video.
    let (status, _, jpeg) = http("GET", server.port, "/api/episodes/episode_000000/frames/front/7", &[], b"");
    assert_eq!(status, 200);
    assert_eq!(painted_index(&jpeg), 7);
}

#[test]
fn the_labels_inside_the_dataset_folder_are_lanes_without_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sim");
    copy_dir(&repo().join("assets/demos/sim"), &data).unwrap();
    // A human labels directory inside the folder is the editable lane, not a read-only one.
    std::fs::create_dir_all(data.join("mine")).unwrap();
    std::fs::copy(data.join("ground_truth/push-cup-0000.labels.json"), data.join("mine/push-cup-0000.labels.json"))
        .unwrap();
    let sail = tmp.path().join("sail");
    std::fs::create_dir_all(&sail).unwrap();
    std::fs::copy(data.join("ground_truth/push-cup-0000.labels.json"), sail.join("push-cup-0000.labels.json")).unwrap();
    let mine = data.join("mine");
    let labellers = |extra: &[&str]| {
        let mut args = vec![data.to_str().unwrap(), "--human", mine.to_str().unwrap()];
        args.extend_from_slice(extra);
        let server = serve(&args);
        let (_, list) = get_json(&server, "/api/episodes");
        list["episodes"].as_array().unwrap().iter().find(|e| e["id"] == "push-cup-0000").unwrap()["labellers"].clone()
    };
    assert_eq!(labellers(&[]), serde_json::json!(["ground_truth", "human"]));
    assert_eq!(labellers(&["--labels", sail.to_str().unwrap()]), serde_json::json!(["ground_truth", "sail", "human"]));
    // Given again by flag, under another name, the directory is one lane.
    let truth = format!("truth={}", data.join("ground_truth").display());
    assert_eq!(labellers(&["--labels", &truth]), serde_json::json!(["truth", "human"]));
}

/// Reads a gzip body.
fn gunzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes).read_to_end(&mut out).unwrap();
    out
}

#[test]
fn the_web_bundle_is_sent_compressed_with_cache_headers() {
    let tmp = tempfile::tempdir().unwrap();
    let web = tmp.path().join("dist");
    std::fs::create_dir_all(&web).unwrap();
    let index = "<!doctype html><title>volt</title>".repeat(20);
    std::fs::write(web.join("index.html"), &index).unwrap();
    let wasm_name = "volt-web-0123456789abcdef_bg.wasm";
    let wasm: Vec<u8> = (0..100_000u32).map(|i| (i % 251) as u8).collect();
    std::fs::write(web.join(wasm_name), &wasm).unwrap();
    // The build's precompressed twins (their content marks which one was sent).
    std::fs::write(web.join(format!("{wasm_name}.gz")), b"the gzip twin").unwrap();
    std::fs::write(web.join(format!("{wasm_name}.br")), b"the brotli twin").unwrap();
    let server = serve_app("assets/demos/sim", tmp.path(), &web);
    let header = |headers: &[(String, String)], name: &str| {
        headers.iter().find(|(n, _)| n == name).map(|(_, v)| v.clone()).unwrap_or_default()
    };
    let get = |path: &str, accept: &str| {
        let headers: Vec<(&str, &str)> = if accept.is_empty() { vec![] } else { vec![("Accept-Encoding", accept)] };
        http("GET", server.port, path, &headers, b"")
    };
    let path = format!("/{wasm_name}");

    let (status, headers, body) = get(&path, "gzip, deflate, br");
    assert_eq!(status, 200);
    assert_eq!((header(&headers, "content-encoding"), body.as_slice()), ("br".to_string(), &b"the brotli twin"[..]));
    assert_eq!(header(&headers, "content-type"), "application/wasm");
    assert_eq!(header(&headers, "cache-control"), "public, max-age=31536000, immutable");
    assert_eq!(header(&headers, "vary"), "accept-encoding");
    let (_, headers, body) = get(&path, "gzip");
    assert_eq!((header(&headers, "content-encoding"), body.as_slice()), ("gzip".to_string(), &b"the gzip twin"[..]));
    let (_, headers, body) = get(&path, "");
    assert_eq!((header(&headers, "content-encoding"), body), (String::new(), wasm));

    // Without a twin, compressed on the fly; the page itself is revalidated.
    for page in ["/", "/index.html"] {
        let (status, headers, body) = get(page, "gzip");
        assert_eq!(status, 200);
        assert_eq!(header(&headers, "content-encoding"), "gzip", "{page}");
        assert_eq!(gunzip(&body), index.as_bytes());
        assert_eq!(header(&headers, "cache-control"), "no-cache", "{page}");
    }
    // The API's JSON is compressed, its JPEG frames are not.
    let (_, headers, body) = get("/api/episodes", "gzip");
    assert_eq!(header(&headers, "content-encoding"), "gzip");
    let list: Value = serde_json::from_slice(&gunzip(&body)).unwrap();
    assert_eq!(list["episodes"].as_array().unwrap().len(), 4);
    let (status, headers, _) = get("/api/episodes/push-cup-0000/frames/front/0", "gzip");
    assert_eq!((status, header(&headers, "content-encoding")), (200, String::new()));
    assert_eq!(get("/volt-web-0123456789abcdef.js", "gzip").0, 404);
}
