//! `volt info`, `volt resample`, `volt frames` and `volt label` over the LeRobot fixtures
//! (tests/fixtures/datasets/make_lerobot_fixtures.py: v3.0 written by lerobot 0.4.4, v2.1 in the
//! documented layout). Needs ffmpeg (scripts/install-prereqs.sh installs it). lerobot's own
//! reader checked the same outputs (check_lerobot_outputs.py, result in lerobot_check.json).

use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::labels::timecode::nearest_frame;
use volt_datasets::frames::jpeg_frames;
use volt_datasets::lerobot_read::{self, LeRobotDataset};
use volt_datasets::Dataset;
use volt_tests::{copy_dir, painted_index, repo, resample_ok, stderr, stdout, volt, write_thirds_labels};

fn fixture(name: &str) -> PathBuf {
    repo().join("tests/fixtures/datasets").join(name)
}

fn labels_for(dataset: &LeRobotDataset, dir: &Path) {
    let episodes: Vec<(String, u64)> =
        dataset.episodes.iter().map(|e| (e.episode.id.clone(), e.episode.frame_count() as u64)).collect();
    write_thirds_labels(&episodes, dir);
}

fn resample(input: &Path, labels: &Path, rates: &str, out: &Path) -> String {
    resample_ok(input, labels, rates, out)
}

/// The painted index of every frame of one camera of every episode.
fn painted_frames(dataset: LeRobotDataset, camera: &str) -> Vec<Vec<u32>> {
    let lengths: Vec<usize> = dataset.episodes.iter().map(|e| e.episode.frame_count()).collect();
    let dataset = Dataset::LeRobot(dataset);
    lengths
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let all: Vec<usize> = (0..n).collect();
            jpeg_frames(&dataset, k, camera, &all, 95).unwrap().iter().map(|j| painted_index(j)).collect()
        })
        .collect()
}

#[test]
fn info_reads_both_versions() {
    for (name, version, frames) in [("lerobot_v30", "v3.0", [40, 30]), ("lerobot_v21", "v2.1", [25, 20])] {
        let output = volt(&["info", fixture(name).to_str().unwrap(), "--json"]);
        assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
        let info: Value = serde_json::from_str(&stdout(&output)).unwrap();
        assert_eq!(info["codebase_version"], version);
        let episodes = info["episodes"].as_array().unwrap();
        assert_eq!(episodes.iter().map(|e| e["frames"].as_u64().unwrap()).collect::<Vec<_>>(), frames);
        assert_eq!(episodes[0]["id"], "episode_000000");
        assert_eq!(episodes[0]["cameras"][0], serde_json::json!({"name": "front", "role": "fixed"}));
        assert_eq!(episodes[0]["cameras"][1], serde_json::json!({"name": "wrist", "role": "wrist"}));
        assert_eq!(episodes[0]["state"][7], "gripper");
    }
}

#[test]
fn round_trip_at_x1_copies_videos_and_keeps_states() {
    for name in ["lerobot_v30", "lerobot_v21"] {
        let dir = tempfile::tempdir().unwrap();
        let input = lerobot_read::read(&fixture(name)).unwrap();
        labels_for(&input, &dir.path().join("labels"));
        let out = dir.path().join("out");
        let said = resample(&fixture(name), &dir.path().join("labels"), "speed-up=1,maintain-speed=1", &out);
        assert!(said.contains("videos copied"), "{said}");
        let output = lerobot_read::read(&out).unwrap();
        assert_eq!(output.version, "v3.0");
        assert_eq!(output.episodes.len(), input.episodes.len());
        for (a, b) in input.episodes.iter().zip(&output.episodes) {
            assert_eq!(a.episode.state, b.episode.state, "{name}");
            assert_eq!(a.episode.commanded, b.episode.commanded, "{name}: the recorded action is kept");
            assert_eq!(a.episode.task, b.episode.task);
            let action = b.episode.action.as_ref().expect("the training action");
            assert_eq!(action.row(0), a.episode.state.row(1), "{name}: action = next state");
        }
        if name == "lerobot_v30" {
            let video = "videos/observation.images.front/chunk-000/file-000.mp4";
            assert_eq!(std::fs::read(fixture(name).join(video)).unwrap(), std::fs::read(out.join(video)).unwrap());
        }
        assert_eq!(painted_frames(input, "front"), painted_frames(output, "front"), "{name}");
    }
}

#[test]
fn resampling_keeps_the_frames_the_index_map_names() {
    let dir = tempfile::tempdir().unwrap();
    let name = "lerobot_v30";
    let input = lerobot_read::read(&fixture(name)).unwrap();
    labels_for(&input, &dir.path().join("labels"));
    let source = painted_frames(input.clone(), "wrist");
    for rates in ["speed-up=2,maintain-speed=2", "speed-up=4,maintain-speed=2"] {
        let out = dir.path().join(rates.replace([',', '='], "_"));
        let said = resample(&fixture(name), &dir.path().join("labels"), rates, &out);
        assert!(said.contains("re-encoded"), "{said}");
        let plan: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("meta/volt/resample.json")).unwrap()).unwrap();
        let output = lerobot_read::read(&out).unwrap();
        let painted = painted_frames(output.clone(), "wrist");
        for (k, p) in plan["episodes"].as_array().unwrap().iter().enumerate() {
            let positions: Vec<f64> = serde_json::from_value(p["source_positions"].clone()).unwrap();
            let src: usize = p["source_episode"].as_str().unwrap().trim_start_matches("episode_").parse().unwrap();
            let expected: Vec<u32> = positions.iter().map(|&x| source[src][nearest_frame(x) as usize]).collect();
            assert_eq!(painted[k], expected, "{rates}, episode {k}");
            assert_eq!(output.episodes[k].episode.frame_count(), positions.len());
            for (i, &x) in positions.iter().enumerate() {
                assert_eq!(output.episodes[k].episode.state.row(i), input.episodes[src].episode.state.row(x as usize));
            }
        }
        let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
        assert_eq!(info["features"]["observation.images.wrist"]["info"]["video.codec"], "av1");
        assert!(info["volt"]["action"].as_str().unwrap().contains("next kept step"));
        assert_eq!(info["features"]["volt.segment_kind"]["dtype"], "int64");
    }
}

#[test]
fn frames_and_labels_work_on_lerobot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames");
    let path = fixture("lerobot_v21");
    let output = volt(&[
        "frames",
        path.to_str().unwrap(),
        "--episode",
        "episode_000001",
        "--fps",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(out.join("frames.json")).unwrap()).unwrap();
    let frames = manifest["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 5); // 1 s at 5 fps
    for (k, f) in frames.iter().enumerate() {
        let jpeg = std::fs::read(out.join(f["file"].as_str().unwrap())).unwrap();
        // Episode 1 of the v2.1 fixture starts at global frame 25.
        assert_eq!(painted_index(&jpeg), 25 + 4 * k as u32);
    }
    let labels = dir.path().join("labels");
    let output =
        volt(&["label", path.to_str().unwrap(), "--method", "all-maintain", "--out", labels.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(labels.join("episode_000000.labels.json").is_file() && labels.join("episode_000001.labels.json").is_file());
}

#[test]
fn bad_datasets_are_named_and_old_outputs_kept() {
    let dir = tempfile::tempdir().unwrap();
    let labels = dir.path().join("labels");
    labels_for(&lerobot_read::read(&fixture("lerobot_v21")).unwrap(), &labels);

    let old = dir.path().join("old_version");
    copy_dir(&fixture("lerobot_v21"), &old).unwrap();
    let info_path = old.join("meta/info.json");
    let info = std::fs::read_to_string(&info_path).unwrap().replace("\"v2.1\"", "\"v1.6\"");
    std::fs::write(&info_path, info).unwrap();
    let output = volt(&["info", old.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("meta/info.json") && stderr(&output).contains("codebase_version"),
        "{}",
        stderr(&output)
    );

    let no_video = dir.path().join("no_video");
    copy_dir(&fixture("lerobot_v21"), &no_video).unwrap();
    std::fs::remove_file(no_video.join("videos/chunk-000/observation.images.wrist/episode_000001.mp4")).unwrap();
    let out = dir.path().join("out");
    let output = volt(&[
        "resample",
        no_video.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("episode_000001.mp4") && stderr(&output).contains("is missing"),
        "{}",
        stderr(&output)
    );
    assert!(!out.exists());

    // An existing output stays unless --force.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep"), "x").unwrap();
    let output = volt(&[
        "resample",
        fixture("lerobot_v21").to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(out.join("keep").exists());
    let output = volt(&[
        "resample",
        fixture("lerobot_v21").to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(!out.join("keep").exists() && out.join("meta/info.json").is_file());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".volt"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn mcap_converts_to_lerobot() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = repo().join("tests/fixtures/datasets/ros2_fr3.mcap");
    let labels = dir.path().join("labels");
    write_thirds_labels(&[("ros2_fr3".to_string(), 64)], &labels);
    let out = dir.path().join("out");
    let args = |extra: &[&str]| {
        let mut a =
            vec!["resample", mcap.to_str().unwrap(), "--labels", labels.to_str().unwrap(), "--format", "lerobot"];
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--out", out.to_str().unwrap()]);
        a.into_iter().map(str::to_string).collect::<Vec<_>>()
    };
    let run = |a: Vec<String>| volt(&a.iter().map(String::as_str).collect::<Vec<_>>());
    // The recording has no task description: LeRobot needs one.
    let output = run(args(&[]));
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("--task"), "{}", stderr(&output));
    let output =
        run(args(&["--task", "pick up the cube", "--video-codec", "h264", "--rates", "speed-up=4,maintain-speed=2"]));
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let converted = lerobot_read::read(&out).unwrap();
    assert_eq!(converted.episodes.len(), 4);
    assert_eq!(converted.tasks, vec!["pick up the cube".to_string()]);
    let plan: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/volt/resample.json")).unwrap()).unwrap();
    let painted = painted_frames(converted, "cam_high");
    for (k, p) in plan["episodes"].as_array().unwrap().iter().enumerate() {
        let positions: Vec<f64> = serde_json::from_value(p["source_positions"].clone()).unwrap();
        // The MCAP fixture paints each image with its own frame number.
        let expected: Vec<u32> = positions.iter().map(|&x| nearest_frame(x) as u32).collect();
        assert_eq!(painted[k], expected, "episode {k}");
    }
    let stats: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    let mean = &stats["observation.images.cam_high"]["mean"];
    assert_eq!(mean.as_array().unwrap().len(), 3, "per-channel image statistics: {mean}");
}

#[test]
fn lerobot_converts_to_ros2_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let input = lerobot_read::read(&fixture("lerobot_v30")).unwrap();
    let labels = dir.path().join("labels");
    labels_for(&input, &labels);
    let out = dir.path().join("out");
    let input_path = fixture("lerobot_v30");
    let args = [
        "resample",
        input_path.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--format",
        "mcap",
        "--out",
        out.to_str().unwrap(),
    ];
    let output = volt(&args);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let options = volt_datasets::mcap_read::ReadOptions {
        rate_hz: Some(20.0),
        time_base: volt_datasets::mcap_read::TimeBase::Log,
        overrides: Default::default(),
    };
    let recording = volt_datasets::mcap_read::read(&out.join("lerobot_v30.mcap"), &options).unwrap();
    assert_eq!(recording.map.state, "/joint_states");
    assert_eq!(recording.map.commanded.as_deref(), Some("/joint_command"));
    let source = painted_frames(input.clone(), "front");
    let plan: Value = serde_json::from_str(&std::fs::read_to_string(out.join("volt-resample.json")).unwrap()).unwrap();
    let planned = plan["files"][0]["episodes"].as_array().unwrap();
    assert_eq!(recording.episodes.len(), planned.len());
    let converted = Dataset::Mcap(vec![recording]);
    for (k, (episode, p)) in converted.episodes().iter().zip(planned).enumerate() {
        let positions: Vec<f64> = serde_json::from_value(p["source_positions"].clone()).unwrap();
        let src: usize = p["source_episode"].as_str().unwrap().trim_start_matches("episode_").parse().unwrap();
        let all: Vec<usize> = (0..episode.frame_count()).collect();
        let painted: Vec<u32> =
            jpeg_frames(&converted, k, "front", &all, 95).unwrap().iter().map(|j| painted_index(j)).collect();
        let expected: Vec<u32> = positions.iter().map(|&x| source[src][nearest_frame(x) as usize]).collect();
        assert_eq!(painted, expected, "episode {k}");
        for (i, &x) in positions.iter().enumerate() {
            assert_eq!(episode.state.row(i), input.episodes[src].episode.state.row(x as usize));
        }
    }
}

/// One line of `vllm run-batch` output answering `custom_id` with `content`.
fn batch_result(custom_id: &str, content: &str) -> String {
    serde_json::json!({
        "id": format!("vllm-{custom_id}"),
        "custom_id": custom_id,
        "response": {"status_code": 200, "request_id": custom_id, "body": {
            "id": "chatcmpl-1", "object": "chat.completion", "model": "Qwen/Qwen3-VL-32B-Instruct-FP8",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
            "usage": {"prompt_tokens": 1000, "completion_tokens": 100, "total_tokens": 1100}
        }},
        "error": null
    })
    .to_string()
}

#[test]
fn volt_batches_go_out_for_vllm_and_come_back_as_labels() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = fixture("lerobot_v30");
    let batch = dir.path().join("requests.jsonl");
    let output =
        volt(&["label", dataset.to_str().unwrap(), "--method", "volt", "--write-batch", batch.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let requests: Vec<Value> =
        std::fs::read_to_string(&batch).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(requests.len(), 2);
    let body = &requests[0]["body"];
    assert_eq!(requests[0]["url"], "/v1/chat/completions");
    assert_eq!(body["seed"], 3047);
    let user = body["messages"].as_array().unwrap().last().unwrap();
    assert!(user["content"][1]["text"].as_str().unwrap().contains("pick up the cube"));
    let url = user["content"][0]["video_url"]["url"].as_str().unwrap();
    let frames: Vec<&str> = url.trim_start_matches("data:video/jpeg;base64,").split(',').collect();
    assert_eq!(frames.len(), 4, "2 s at 2 fps");
    // The frames are the front camera at 0, 0.5, 1 and 1.5 s: source frames 0, 10, 20, 30.
    use base64::Engine;
    let third = base64::engine::general_purpose::STANDARD.decode(frames[2]).unwrap();
    assert_eq!(painted_index(&third), 20);

    // Hand-authored replies (not a model's output): one good, one that cannot be read.
    let good = r#"[{"start_time":"00:00.00","end_time":"00:00.95","subtask":"reach","reasoning":"free space","segment_type":"speed-up"},
                   {"start_time":"00:01.00","end_time":"00:01.95","subtask":"grasp","reasoning":"contact","segment_type":"maintain-speed"}]"#;
    let results = dir.path().join("requests.jsonl.results.jsonl");
    std::fs::write(
        &results,
        format!("{}\n{}\n", batch_result("episode_000000", good), batch_result("episode_000001", "I cannot tell.")),
    )
    .unwrap();
    let out = dir.path().join("labels");
    let output = volt(&[
        "label",
        dataset.to_str().unwrap(),
        "--method",
        "volt",
        "--read-batch",
        results.to_str().unwrap(),
        "--manifest",
        format!("{}.manifest.json", batch.display()).as_str(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1), "one episode failed: {}", stderr(&output));
    assert!(stderr(&output).contains("line 2"), "{}", stderr(&output));
    let labels = volt_core::labels::schema::Labels::from_json(
        &std::fs::read_to_string(out.join("episode_000000.labels.json")).unwrap(),
    )
    .unwrap()
    .labels;
    assert_eq!(labels.provenance.labeller, "volt");
    assert_eq!(labels.provenance.model.as_deref(), Some("Qwen/Qwen3-VL-32B-Instruct-FP8"));
    assert!(labels.provenance.prompt_hash.as_deref().unwrap().starts_with("sha256:"));
    assert_eq!(labels.frame_count, 40);
    assert_eq!(labels.segments.len(), 2);
    assert_eq!(labels.segments[1].start_frame, 20);
    assert!(!out.join("episode_000001.labels.json").exists());
}

#[test]
fn other_numeric_columns_are_carried_at_the_kept_frames() {
    let dir = tempfile::tempdir().unwrap();
    let input = lerobot_read::read(&fixture("lerobot_v21")).unwrap();
    assert!(input.other_columns.is_empty(), "next.reward and next.done are carried: {:?}", input.other_columns);
    let reward = &input.episodes[0].extras["next.reward"];
    assert_eq!(reward.rows(), 25);
    labels_for(&input, &dir.path().join("labels"));
    let out = dir.path().join("out");
    resample(&fixture("lerobot_v21"), &dir.path().join("labels"), "speed-up=2,maintain-speed=2", &out);
    let output = lerobot_read::read(&out).unwrap();
    let plan: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/volt/resample.json")).unwrap()).unwrap();
    let positions: Vec<f64> = serde_json::from_value(plan["episodes"][0]["source_positions"].clone()).unwrap();
    let carried = &output.episodes[0].extras;
    for (i, &p) in positions.iter().enumerate() {
        let source = nearest_frame(p) as usize;
        assert_eq!(carried["next.reward"].row(i), input.episodes[0].extras["next.reward"].row(source));
        assert_eq!(carried["next.done"].row(i), input.episodes[0].extras["next.done"].row(source));
    }
    let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["features"]["next.done"]["dtype"], "bool");
    let stats: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    assert!(stats["next.reward"]["max"][0].as_f64().unwrap() > 0.9);
}
