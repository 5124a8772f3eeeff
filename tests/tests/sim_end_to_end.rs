//! `volt sim`: recording demos into a dataset, reading them back with the dataset readers,
//! replaying them as recorded, Demo-D and by labels, tuning rates, and the errors a user gets
//! for bad input.

use volt_tests::{stderr, stdout, volt};

/// `volt sim demos`, with `extra` arguments (e.g. `--no-cameras`).
fn record(dir: &std::path::Path, task: &str, n: &str, seed: &str, extra: &[&str]) -> String {
    let args = ["sim", "demos", "--task", task, "--n", n, "--seed", seed, "--out", dir.to_str().unwrap()];
    let output = volt(&[&args[..], extra].concat());
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    stdout(&output)
}

#[test]
fn demos_are_a_dataset_with_ground_truth_that_replays() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demos");
    let printed = record(&dir, "push-cup", "2", "1", &["--camera-size", "96x72"]);
    assert!(printed.contains("push-cup-0001") && printed.contains("2 demos in"), "{printed}");
    for id in ["push-cup-0001", "push-cup-0002"] {
        assert!(dir.join(format!("{id}.mcap")).is_file());
        let gt = dir.join("ground_truth").join(format!("{id}.labels.json"));
        let check = volt(&["labels", "check", gt.to_str().unwrap()]);
        assert_eq!(check.status.code(), Some(0), "{}{}", stdout(&check), stderr(&check));
    }
    let sim: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("sim.json")).unwrap()).unwrap();
    assert_eq!(sim["episodes"].as_array().unwrap().len(), 2);
    assert_eq!(sim["episodes"][0]["task"], "push-cup");
    assert!(sim["episodes"][0]["layout"]["objects"].as_array().unwrap().iter().any(|o| o["name"] == "bowl"));

    // The dataset readers see joints, gripper and commanded targets.
    let info = volt(&["info", dir.to_str().unwrap(), "--json"]);
    assert_eq!(info.status.code(), Some(0), "{}", stderr(&info));
    let info: serde_json::Value = serde_json::from_str(&stdout(&info)).unwrap();
    let episode = &info["files"][0]["episodes"][0];
    assert_eq!(episode["state"][7], "gripper_width");
    assert!(info.to_string().contains("/joint_command"));
    // Both cameras, one rendered image per frame.
    assert_eq!(
        episode["cameras"],
        serde_json::json!([{"name": "front", "role": "fixed"}, {"name": "wrist", "role": "wrist"}])
    );
    let topics = info["files"][0]["topics"].as_array().unwrap();
    let frames = episode["frames"].as_u64().unwrap();
    for camera in ["/front/image_raw/compressed", "/wrist/image_raw/compressed"] {
        let topic = topics.iter().find(|t| t["topic"] == camera).unwrap();
        assert_eq!(topic["messages"].as_u64().unwrap(), frames, "{camera}");
    }
    assert!(sim["renderer"].as_str().is_some_and(|r| !r.is_empty()), "{sim}");
    let exported = tmp.path().join("frames");
    let one = dir.join("push-cup-0001.mcap");
    let args =
        ["frames", one.to_str().unwrap(), "--camera", "wrist", "--fps", "2", "--out", exported.to_str().unwrap()];
    let frames_run = volt(&args);
    assert_eq!(frames_run.status.code(), Some(0), "{}", stderr(&frames_run));
    let first = image::open(exported.join("frame_000000.jpg")).unwrap();
    assert_eq!((first.width(), first.height()), (96, 72));

    // As recorded, every demo succeeds and the arm tracks within millimetres.
    let replay = volt(&["sim", "replay", dir.to_str().unwrap(), "--json"]);
    assert_eq!(replay.status.code(), Some(0), "{}", stderr(&replay));
    assert!(!stderr(&replay).contains("other simulation settings"), "{}", stderr(&replay));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&replay)).unwrap();
    assert_eq!(summary["successes"], 2, "{summary}");
    let other = volt(&["sim", "replay", dir.to_str().unwrap(), "--json", "--free-space-solver-iterations", "4"]);
    assert!(stderr(&other).contains("free_space_solver_iterations 4 (recorded: 2)"), "{}", stderr(&other));
    assert!(summary["replays"][0]["tcp_error_max_mm"].as_f64().unwrap() < 5.0);

    // Sped up by the ground truth: shorter, with a full report per step.
    let report = tmp.path().join("report.json");
    let gt = dir.join("ground_truth");
    let args = [
        "sim",
        "replay",
        dir.to_str().unwrap(),
        "--labels",
        gt.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ];
    let sped = volt(&args);
    assert_eq!(sped.status.code(), Some(0), "{}", stderr(&sped));
    assert!(stdout(&sped).contains("of 2 succeeded"));
    let full: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let first = &full["replays"][0];
    assert!(first["report"]["duration_s"].as_f64().unwrap() < 0.6 * first["source_duration_s"].as_f64().unwrap());
    assert_eq!(first["report"]["trace"].as_array().unwrap().len(), first["report"]["steps"].as_u64().unwrap() as usize);

    // SAIL labels the simulated demos like any dataset.
    let sail = tmp.path().join("sail");
    let labelled = volt(&["label", dir.to_str().unwrap(), "--method", "sail", "--out", sail.to_str().unwrap()]);
    assert_eq!(labelled.status.code(), Some(0), "{}", stderr(&labelled));
    assert!(sail.join("push-cup-0001.labels.json").is_file());
}

#[test]
fn rates_are_tuned_per_segment() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demos");
    record(&dir, "plug-insertion", "1", "0", &["--no-cameras"]);
    let out = tmp.path().join("tuning.json");
    let gt = dir.join("ground_truth");
    let args =
        ["sim", "tune-rates", dir.to_str().unwrap(), "--labels", gt.to_str().unwrap(), "--candidates", "2", "--out"];
    let tuned = volt(&[&args[..], &[out.to_str().unwrap()]].concat());
    assert_eq!(tuned.status.code(), Some(0), "{}", stderr(&tuned));
    assert!(stdout(&tuned).contains("plug-insertion-0000: ×"), "{}", stdout(&tuned));
    let tuning: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let first = &tuning["tunings"][0];
    let segments = first["segments"].as_array().unwrap();
    assert_eq!(segments.len(), 5);
    assert!(segments.iter().all(|s| s["rate"] == 1.0 || s["rate"] == 2.0));
    assert!(segments.iter().any(|s| s["rate"] == 2.0), "{segments:?}");
    assert_eq!(first["tuned"]["success"], true);
}

#[test]
fn a_layout_the_demonstrator_cannot_reach_is_skipped() {
    // Tower-transfer seed 1026: the scripted path's inverse kinematics stalls at frame 196.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demos");
    let run = volt(
        &["sim", "demos", "--task", "tower-transfer", "--n", "1", "--seed", "1026", "--no-cameras"]
            .into_iter()
            .chain(["--out", dir.to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    assert_eq!(run.status.code(), Some(0), "{}", stderr(&run));
    assert!(
        stderr(&run).contains(
            "note: tower-transfer seed 1026: the demonstrator failed (tower-transfer frame 196: inverse kinematics"
        ),
        "{}",
        stderr(&run)
    );
    let sim: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("sim.json")).unwrap()).unwrap();
    assert_eq!(sim["skipped"][0]["seed"], 1026, "{sim}");
    assert_eq!(sim["episodes"].as_array().unwrap().len(), 1);
    assert_eq!(sim["episodes"][0]["seed"], 1027, "the next seed in its place");
}

#[test]
fn bad_input_gets_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demos");
    let unknown = volt(&["sim", "demos", "--task", "stack-cups", "--out", dir.to_str().unwrap()]);
    assert_eq!(unknown.status.code(), Some(2));
    assert!(
        stderr(&unknown).contains("unknown task `stack-cups` (expected one of: pick-and-place"),
        "{}",
        stderr(&unknown)
    );
    assert!(!dir.exists(), "nothing is written for a refused command");

    let not_demos = volt(&["sim", "replay", tmp.path().to_str().unwrap()]);
    assert_eq!(not_demos.status.code(), Some(2));
    assert!(stderr(&not_demos).contains("has no sim.json: give a directory written by `volt sim demos`"));

    let tiny = volt(&["sim", "demos", "--task", "push-cup", "--camera-size", "8x8", "--out", dir.to_str().unwrap()]);
    assert_eq!(tiny.status.code(), Some(2));
    assert!(stderr(&tiny).contains("width and height are 16–4096 pixels"), "{}", stderr(&tiny));
    record(&dir, "push-cup", "1", "3", &["--no-cameras"]);
    let again = volt(&["sim", "demos", "--task", "push-cup", "--n", "1", "--out", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    let no_labels = tmp.path().join("none");
    let missing = volt(&["sim", "replay", dir.to_str().unwrap(), "--labels", no_labels.to_str().unwrap()]);
    assert_eq!(missing.status.code(), Some(2));
    let sim_json = dir.join("sim.json");
    let original = std::fs::read_to_string(&sim_json).unwrap();
    std::fs::write(&sim_json, original.replace("\"bowl\"", "\"vase\"")).unwrap();
    let renamed = volt(&["sim", "replay", dir.to_str().unwrap()]);
    assert_eq!(renamed.status.code(), Some(2));
    assert!(stderr(&renamed).contains("field \"layout\" has no object \"bowl\""), "{}", stderr(&renamed));
    std::fs::write(&sim_json, original).unwrap();
    let bad_rate = volt(&["sim", "replay", dir.to_str().unwrap(), "--physics-hz", "100"]);
    assert_eq!(bad_rate.status.code(), Some(2));
    assert!(stderr(&bad_rate).contains("--physics-hz 100: the physics must run at least at the 1 kHz control rate"));
}

#[test]
fn the_bundled_demos_have_cameras_ground_truth_and_replay() {
    let bundled = volt_tests::repo().join("assets/demos/sim");
    let info = volt(&["info", bundled.to_str().unwrap(), "--json"]);
    assert_eq!(info.status.code(), Some(0), "{}", stderr(&info));
    let info: serde_json::Value = serde_json::from_str(&stdout(&info)).unwrap();
    let files = info["files"].as_array().unwrap();
    assert_eq!(files.len(), 4);
    for file in files {
        let episode = &file["episodes"][0];
        let id = episode["id"].as_str().unwrap();
        assert_eq!(episode["cameras"].as_array().unwrap().len(), 2, "{id}");
        let gt = bundled.join("ground_truth").join(format!("{id}.labels.json"));
        let check = volt(&["labels", "check", gt.to_str().unwrap(), "--frames", &episode["frames"].to_string()]);
        assert_eq!(check.status.code(), Some(0), "{id}: {}", stdout(&check));
    }
    // As recorded, the bundled demos succeed in physics.
    let replay = volt(&["sim", "replay", bundled.to_str().unwrap(), "--json"]);
    assert_eq!(replay.status.code(), Some(0), "{}", stderr(&replay));
    // They were recorded with the current simulation settings: the replay warns of nothing.
    assert!(!stderr(&replay).contains("recorded:"), "{}", stderr(&replay));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&replay)).unwrap();
    assert_eq!(summary["successes"], 4, "{summary}");
}

#[test]
fn demos_can_be_a_lerobot_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demos");
    record(&dir, "push-cup", "1", "2", &["--camera-size", "96x72", "--format", "lerobot"]);
    assert!(dir.join("meta/info.json").is_file() && dir.join("ground_truth/episode_000000.labels.json").is_file());
    let info = volt(&["info", dir.to_str().unwrap(), "--json"]);
    assert_eq!(info.status.code(), Some(0), "{}", stderr(&info));
    let info: serde_json::Value = serde_json::from_str(&stdout(&info)).unwrap();
    assert_eq!(info["format"], "lerobot");
    let episode = &info["episodes"][0];
    assert_eq!(episode["id"], "episode_000000");
    assert_eq!(episode["cameras"].as_array().unwrap().len(), 2);
    assert!(info["features"]["observation.images.front"]["info"]["video.codec"].as_str().is_some());
    let sim: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("sim.json")).unwrap()).unwrap();
    assert_eq!(sim["episodes"][0]["demo"], "push-cup-0002");
    // The simulator replays it like the MCAP demos, by its ground truth too.
    let gt = dir.join("ground_truth");
    let replay = volt(&["sim", "replay", dir.to_str().unwrap(), "--labels", gt.to_str().unwrap(), "--json"]);
    assert_eq!(replay.status.code(), Some(0), "{}", stderr(&replay));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&replay)).unwrap();
    assert_eq!(summary["successes"], 1, "{summary}");
    let refused = volt(&[
        "sim",
        "demos",
        "--task",
        "push-cup",
        "--format",
        "aloha",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(stderr(&refused).contains("--format robomimic|aloha"), "{}", stderr(&refused));
}
