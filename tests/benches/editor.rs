//! Benchmark of the label editor in headless Chromium (run by `scripts/bench-editor.sh`, which
//! builds the release web app and a 1000-frame recording with three cameras): the wasm's size
//! as `volt serve` sends it (bytes on the wire, uncompressed, gzip and brotli), the time from
//! navigation to the first drawn episode (its lanes on screen) over loopback, and the frame
//! rate while playing the three cameras (requestAnimationFrame callbacks the page gets in
//! 5 s: eframe paints in them, so a slow paint lowers the count; "idle", before playing, is
//! the browser's own cadence while the app does not repaint). The renderer the page got is
//! printed from its console.
//!
//! Arguments: DATASET LABELS_DIR WEB_DIR.

use std::time::{Duration, Instant};

use volt_tests::webdriver::Browser;
use volt_tests::{http, serve};

const KIND_RGB: [[u8; 3]; 2] = [[230, 126, 34], [52, 120, 200]];

/// Rows of the screenshot that are mostly a kind's colour (drawn lanes).
fn lane_rows(shot: &image::RgbaImage) -> usize {
    (0..shot.height())
        .filter(|&y| {
            let hits = (0..shot.width())
                .filter(|&x| {
                    let p = shot.get_pixel(x, y);
                    KIND_RGB.iter().any(|c| (0..3).all(|i| (p[i] as i32 - c[i] as i32).abs() <= 3))
                })
                .count();
            hits > shot.width() as usize / 3
        })
        .count()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let [dataset, labels, web] = args.as_slice() else {
        eprintln!("usage: editor DATASET LABELS_DIR WEB_DIR (scripts/bench-editor.sh runs it)");
        std::process::exit(2);
    };
    let tmp = tempfile::tempdir().unwrap();
    let human = tmp.path().join("human");
    let server = serve(&[dataset, "--labels", labels, "--human", human.to_str().unwrap(), "--web", web]);
    let (_, _, list) = http("GET", server.port, "/api/episodes", &[], b"");
    let list: serde_json::Value = serde_json::from_slice(&list).unwrap();
    let first = &list["episodes"][0];
    println!(
        "episode {}: {} frames, {} cameras",
        first["id"],
        first["frames"],
        first["cameras"].as_array().unwrap().len()
    );
    let (_, _, page) = http("GET", server.port, "/", &[], b"");
    let page = String::from_utf8_lossy(&page).to_string();
    let wasm = page.split(['"', '\'']).find(|s| s.ends_with("_bg.wasm")).expect("index.html names the wasm");
    for accept in ["identity", "gzip", "br"] {
        let (status, headers, body) = http("GET", server.port, wasm, &[("Accept-Encoding", accept)], b"");
        let sent = headers.iter().find(|(n, _)| n == "content-encoding").map_or("none", |(_, v)| v.as_str());
        println!("wasm on the wire, Accept-Encoding {accept}: {} bytes (status {status}, encoding {sent})", body.len());
    }

    let browser = Browser::start(1400, 1000, &tmp.path().join("profile"));
    let started = Instant::now();
    browser.goto(&format!("http://127.0.0.1:{}/", server.port));
    let loaded = started.elapsed();
    loop {
        // Two lanes (the labels and the human lane), each 20+ rows tall.
        if lane_rows(&browser.screenshot()) >= 40 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "the episode was not drawn in 120 s");
    }
    let first_drawn = started.elapsed();
    println!("page loaded (wasm fetched and compiled) in {:.2} s", loaded.as_secs_f64());
    for line in browser.console().iter().filter(|l| l.contains("draws with")) {
        println!("renderer: {line}");
    }
    println!(
        "time to the first drawn episode: {:.2} s (screenshot polling adds up to ~0.2 s)",
        first_drawn.as_secs_f64()
    );

    let count_frames = r#"
        const done = arguments[arguments.length - 1];
        let frames = 0;
        const t0 = performance.now();
        function tick() {
            frames++;
            if (performance.now() - t0 < 5000) { requestAnimationFrame(tick); } else { done([frames, performance.now() - t0]); }
        }
        requestAnimationFrame(tick);
    "#;
    let idle = browser.execute_async(count_frames);
    // Space plays (the canvas gets the keys once clicked; the click lands on the header).
    browser.click(700.0, 10.0);
    browser.keys(&[], &[" "]);
    std::thread::sleep(Duration::from_millis(1500));
    let playing = browser.execute_async(count_frames);
    for (what, value) in [("idle", idle), ("playing 3 cameras at 1×", playing)] {
        let frames = value[0].as_f64().unwrap();
        let ms = value[1].as_f64().unwrap();
        println!(
            "{what}: {frames} frames in {:.0} ms = {:.1} fps ({:.1} ms a frame)",
            ms,
            frames * 1000.0 / ms,
            ms / frames
        );
    }
}
