//! The label editor end to end in a browser: `volt serve` on the bundled simulated demos with
//! the built web app (dist/), headless Chromium driven over WebDriver. The test waits until the
//! app has loaded the episode list from the API and drawn the first episode's lanes (the
//! ground truth inside the dataset folder, found without flags, and the human lane), then
//! edits the human lane with synthesised pointer and key events on the canvas (click, split,
//! kind key, drag of the new boundary, Ctrl+S) and checks the labelling saved on disk; then R
//! replays the plan in physics and the test waits for the physics view's pixels. The last
//! screenshot is kept as target/editor-e2e.png. A second test checks the release bundle's size
//! as `volt serve` sends it, compressed.
//!
//! Needs the release web build and chromedriver, so `scripts/test.sh` runs it after
//! `scripts/build-web.sh --release`: `cargo test -p volt-tests --test editor_browser -- --ignored`.

use std::time::{Duration, Instant};

use image::RgbaImage;
use serde_json::Value;
use volt_core::labels::schema::{Labels, SegmentKind};
use volt_tests::webdriver::{Browser, CONTROL};
use volt_tests::{http, repo, serve};

/// The lane colours of the two kinds (volt_app::timeline::kind_color).
const KIND_RGB: [[u8; 3]; 2] = [[230, 126, 34], [52, 120, 200]];

/// The physics view's background (linear 0.55, 0.6, 0.68 stored as sRGB).
const PHYSICS_BACKGROUND: [u8; 3] = [196, 203, 215];

/// The playhead's colour (volt_app::timeline::PLAYHEAD_COLOR).
const PLAYHEAD_RGB: [u8; 3] = [230, 40, 60];

/// A horizontal band of kind-coloured pixels: a lane as drawn.
#[derive(Clone, Copy, Debug)]
struct Band {
    top: u32,
    bottom: u32,
    left: u32,
    right: u32,
}

impl Band {
    fn center_y(&self) -> f32 {
        (self.top + self.bottom) as f32 / 2.0
    }
}

fn is_kind_colour(p: &image::Rgba<u8>) -> bool {
    KIND_RGB.iter().any(|c| (0..3).all(|i| (p[i] as i32 - c[i] as i32).abs() <= 3))
}

/// The lanes in a screenshot: runs of rows that are mostly kind-coloured over a wide span.
fn lanes(shot: &RgbaImage) -> Vec<Band> {
    let mut bands: Vec<Band> = Vec::new();
    for y in 0..shot.height() {
        let xs: Vec<u32> = (0..shot.width()).filter(|&x| is_kind_colour(shot.get_pixel(x, y))).collect();
        if xs.len() < shot.width() as usize / 3 {
            continue;
        }
        let (left, right) = (xs[0], *xs.last().unwrap());
        match bands.last_mut() {
            Some(band) if band.bottom + 1 == y => {
                band.bottom = y;
                band.left = band.left.min(left);
                band.right = band.right.max(right);
            }
            _ => bands.push(Band { top: y, bottom: y, left, right }),
        }
    }
    bands.retain(|b| b.bottom - b.top >= 10);
    bands
}

/// The x of the playhead's line where it crosses row `y`.
fn playhead_x(shot: &RgbaImage, y: u32) -> Option<u32> {
    (0..shot.width()).find(|&x| (0..3).all(|i| (shot.get_pixel(x, y)[i] as i32 - PLAYHEAD_RGB[i] as i32).abs() <= 30))
}

fn wait_for<T>(what: &str, timeout: Duration, mut probe: impl FnMut() -> Option<T>) -> T {
    let started = Instant::now();
    loop {
        if let Some(found) = probe() {
            return found;
        }
        assert!(started.elapsed() < timeout, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn dist_is_built() {
    assert!(repo().join("dist/index.html").is_file(), "dist/ is missing: run `bash scripts/build-web.sh --release`");
}

/// The compressed size on the wire that the release bundle must stay under.
const MAX_WASM_ON_THE_WIRE_BYTES: usize = 6_000_000;

#[test]
#[ignore = "needs the release build in dist/; scripts/test.sh runs it after scripts/build-web.sh --release"]
fn the_release_bundle_is_served_compressed_under_6_mb() {
    dist_is_built();
    let tmp = tempfile::tempdir().unwrap();
    let server = serve(&["assets/demos/sim", "--human", tmp.path().join("human").to_str().unwrap(), "--web", "dist"]);
    let (_, _, page) = http("GET", server.port, "/", &[], b"");
    let page = String::from_utf8_lossy(&page);
    let wasm = page
        .split(['"', '\''])
        .find(|s| s.ends_with("_bg.wasm"))
        .unwrap_or_else(|| panic!("index.html names no wasm: {page}"))
        .trim_start_matches('/')
        .to_string();
    let raw = std::fs::metadata(repo().join("dist").join(&wasm)).unwrap().len();
    for encoding in ["gzip", "br"] {
        let (status, headers, body) =
            http("GET", server.port, &format!("/{wasm}"), &[("Accept-Encoding", encoding)], b"");
        assert_eq!(status, 200);
        assert!(headers.contains(&("content-encoding".into(), encoding.into())), "{encoding}: {headers:?}");
        eprintln!("{wasm}: {raw} bytes, {} bytes on the wire with {encoding}", body.len());
        assert!(
            body.len() < MAX_WASM_ON_THE_WIRE_BYTES,
            "{wasm} is {} bytes on the wire with {encoding}: over {MAX_WASM_ON_THE_WIRE_BYTES} (a dev build?)",
            body.len()
        );
    }
}

#[test]
#[ignore = "needs dist/ (scripts/build-web.sh) and chromedriver; scripts/test.sh runs it after the web build"]
fn edit_and_save_in_the_browser() {
    dist_is_built();
    let tmp = tempfile::tempdir().unwrap();
    let human = tmp.path().join("human");
    // The ground truth is a lane without flags: it lives inside the dataset folder.
    let server = serve(&["assets/demos/sim", "--human", human.to_str().unwrap(), "--web", "dist"]);
    let (_, _, list) = http("GET", server.port, "/api/episodes", &[], b"");
    let list: Value = serde_json::from_slice(&list).unwrap();
    let first = &list["episodes"][0];
    let (id, frames) = (first["id"].as_str().unwrap().to_string(), first["frames"].as_u64().unwrap());

    let browser = Browser::start(1400, 1900, &tmp.path().join("profile"));
    browser.goto(&format!("http://127.0.0.1:{}/", server.port));
    // The app has the list and drew the first episode: the ground-truth lane and the human
    // lane below it.
    let bands = wait_for("the first episode's lanes", Duration::from_secs(120), || {
        let found = lanes(&browser.screenshot());
        (found.len() >= 2).then_some(found)
    });
    let lane = *bands.last().unwrap();
    let x_of = |frame: f64| lane.left as f32 + (frame / frames as f64) as f32 * (lane.right - lane.left + 1) as f32;

    // Click the middle of the human lane: the playhead goes there; S splits, 1 makes the
    // second half speed-up. A click whose press and release a slow frame keeps apart for
    // longer than egui's click time is a long press: it is clicked again until the playhead
    // (seen crossing the ground-truth lane above, clear of the pointer's tooltip) is there.
    let middle = frames / 2;
    let (click_x, above) = (x_of(middle as f64 + 0.5), bands[0].center_y() as u32);
    let mut clicks = 0;
    wait_for("the playhead at the click", Duration::from_secs(60), || {
        let there = playhead_x(&browser.screenshot(), above).is_some_and(|x| (x as f32 - click_x).abs() <= 3.0);
        if !there {
            clicks += 1;
            browser.click(click_x, lane.center_y());
        }
        there.then_some(())
    });
    eprintln!("the playhead moved after {clicks} click(s)");
    browser.keys(&[], &["s", "1"]);
    // The first speed-up pixel of the human lane, as a frame, with the pointer off the lanes
    // (so that no segment is drawn hovered).
    let boundary_frame = || {
        browser.actions(serde_json::json!([{"type": "pointer", "id": "mouse", "actions": [
            {"type": "pointerMove", "duration": 50, "x": 5, "y": 5}]}]));
        let shot = browser.screenshot();
        shot.save(repo().join("target/editor-e2e.png")).unwrap();
        let y = lane.center_y() as u32;
        let x =
            (lane.left..lane.right).find(|&x| shot.get_pixel(x, y)[0] > 200 && is_kind_colour(shot.get_pixel(x, y)))?;
        Some(((x - lane.left) as f64 / (lane.right - lane.left + 1) as f64 * frames as f64).round())
    };
    let split_frame = wait_for("the split", Duration::from_secs(30), boundary_frame);
    // Drag the new boundary to 30 % of the episode (again from where it is, should a slow
    // frame lose the drag), then save with Ctrl+S.
    let target = (frames as f64 * 0.3).round();
    wait_for("the boundary at 30 %", Duration::from_secs(60), || {
        let at = boundary_frame()?;
        if (at - target).abs() <= 3.0 {
            return Some(());
        }
        browser.drag((x_of(at), lane.center_y()), (x_of(target), lane.center_y()), 10);
        None
    });
    browser.keys(&[CONTROL], &["s"]);

    let file = human.join(format!("{id}.labels.json"));
    let saved = wait_for("the saved labelling", Duration::from_secs(20), || std::fs::read_to_string(&file).ok());
    // R replays the human lane's plan in physics; the view draws the scene with wgpu in the
    // page (its pale blue-grey background fills the view).
    browser.keys(&[], &["r"]);
    wait_for("the physics view", Duration::from_secs(120), || {
        let shot = browser.screenshot();
        shot.save(repo().join("target/editor-e2e.png")).unwrap();
        let background =
            shot.pixels().filter(|p| (0..3).all(|i| (p[i] as i32 - PHYSICS_BACKGROUND[i] as i32).abs() <= 2)).count();
        (background > 20_000).then_some(())
    });
    let read = Labels::from_json(&saved).unwrap();
    assert!(read.warnings.is_empty(), "{:?}", read.warnings);
    let labels = read.labels;
    assert_eq!(labels.provenance.labeller, "human");
    assert_eq!(labels.frame_count, frames);
    let kinds: Vec<SegmentKind> = labels.segments.iter().map(|s| s.kind).collect();
    assert_eq!(kinds, vec![SegmentKind::MaintainSpeed, SegmentKind::SpeedUp], "{saved}");
    let boundary = labels.segments[1].start_frame as f64;
    assert!((split_frame - middle as f64).abs() <= 2.0, "the split was at frame {split_frame}, the click at {middle}");
    assert!((boundary - target).abs() <= 3.0, "the dragged boundary is at frame {boundary}, aimed at {target}");
}
