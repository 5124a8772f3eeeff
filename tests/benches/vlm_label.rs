//! Benchmark of the live VOLT labeller: 250 episodes (copies of the ROS 2 MCAP fixture) against
//! the stand-in vLLM server answering in 200 ms, at concurrency 16. The floor is
//! 250 × 0.2 s / 16 ≈ 3.1 s plus video preparation. Prints the wall time, volt's own summary
//! (preparation throughput) and the client's CPU time per episode.
//!
//!     cargo bench -p volt-tests --bench vlm_label   (uses target/release/volt: build it first)

use std::process::Command;
use std::time::{Duration, Instant};

use volt_tests::repo;
use volt_tests::standin::StandIn;

fn main() {
    let volt = repo().join("target/release/volt");
    assert!(volt.exists(), "build it first: cargo build --release -p volt");
    let episodes = 250;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    let fixture = repo().join("tests/fixtures/datasets/ros2_fr3.mcap");
    for k in 0..episodes {
        std::fs::copy(&fixture, data.join(format!("demo_{k:03}.mcap"))).unwrap();
    }
    let server = StandIn::start("Qwen/Qwen3-VL-32B-Instruct-FP8");
    server.set_latency(Duration::from_millis(200));
    let timing = dir.path().join("time.txt");
    let started = Instant::now();
    let output = Command::new("/usr/bin/time")
        .args(["-f", "%U %S", "-o", timing.to_str().unwrap()])
        .arg(&volt)
        .args(["label", data.to_str().unwrap(), "--method", "volt", "--endpoint", &server.url, "--concurrency", "16"])
        .args(["--task", "pick up the cube", "--out", dir.path().join("labels").to_str().unwrap()])
        .output()
        .unwrap();
    let wall = started.elapsed().as_secs_f64();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let cpu: f64 =
        std::fs::read_to_string(&timing).unwrap().split_whitespace().filter_map(|t| t.parse::<f64>().ok()).sum();
    println!("{}", String::from_utf8_lossy(&output.stdout));
    println!("requests answered by the stand-in: {}", server.requests().len());
    println!(
        "wall {wall:.2} s for {episodes} episodes at concurrency 16 (floor {:.2} s)",
        episodes as f64 * 0.2 / 16.0
    );
    println!("client CPU {cpu:.2} s, {:.1} ms per episode", cpu * 1000.0 / episodes as f64);
}
