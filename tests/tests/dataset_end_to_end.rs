//! `volt info`, `volt resample` and `volt frames` over the MCAP fixtures that the real writers
//! made (tests/fixtures/datasets/make_mcap_fixtures.py). Every fixture image carries its source
//! frame index painted into its top row, so a test can tell which frame an output image is.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::labels::schema::{Labels, SegmentKind};
use volt_core::labels::timecode::nearest_frame;
use volt_datasets::mcap_read::{self, parse_frame_ref, McapRecording, ReadOptions, TimeBase};
use volt_datasets::messages::Picture;
use volt_datasets::topics::TopicOverrides;
use volt_tests::{npy, painted_index, repo, resample_ok, stderr, stdout, volt, write_thirds_labels};

fn fixture(name: &str) -> PathBuf {
    repo().join("tests/fixtures/datasets").join(name)
}

fn read(path: &Path, time_base: TimeBase) -> McapRecording {
    let options = ReadOptions { rate_hz: Some(20.0), time_base, overrides: TopicOverrides::default() };
    mcap_read::read(path, &options).unwrap()
}

/// Labels in thirds for every episode of a recording.
fn write_labels(recording: &McapRecording, dir: &Path) {
    let episodes: Vec<(String, u64)> =
        recording.episodes.iter().map(|e| (e.episode.id.clone(), e.episode.frame_count() as u64)).collect();
    write_thirds_labels(&episodes, dir);
}

fn painted_picture(picture: Picture) -> u32 {
    let Picture::Encoded { bytes, .. } = picture else { panic!("fixtures hold compressed images") };
    painted_index(&bytes)
}

/// The painted index of every frame of one camera of every episode.
fn painted_frames(recording: &McapRecording, camera: usize) -> Vec<Vec<u32>> {
    let refs: Vec<Vec<(String, u64)>> = recording
        .episodes
        .iter()
        .map(|e| {
            e.episode.cameras[camera]
                .frames
                .iter()
                .map(|r| {
                    let (t, o) = parse_frame_ref(r).unwrap();
                    (t.to_string(), o)
                })
                .collect()
        })
        .collect();
    let wanted: HashSet<(String, u64)> = refs.iter().flatten().cloned().collect();
    let mut painted = BTreeMap::new();
    mcap_read::for_each_image(recording, &wanted, |topic, ordinal, picture| {
        painted.insert((topic.to_string(), ordinal), painted_picture(picture));
        Ok(())
    })
    .unwrap();
    refs.iter().map(|e| e.iter().map(|r| painted[r]).collect()).collect()
}

fn image_bytes(recording: &McapRecording) -> Vec<Vec<u8>> {
    let refs: Vec<(String, u64)> = recording
        .episodes
        .iter()
        .flat_map(|e| e.episode.cameras.iter().flat_map(|c| c.frames.iter()))
        .map(|r| {
            let (t, o) = parse_frame_ref(r).unwrap();
            (t.to_string(), o)
        })
        .collect();
    let wanted: HashSet<(String, u64)> = refs.iter().cloned().collect();
    let mut bytes = BTreeMap::new();
    mcap_read::for_each_image(recording, &wanted, |topic, ordinal, picture| {
        let b = match picture {
            Picture::Encoded { bytes, .. } => bytes,
            Picture::Raw { pixels, .. } => pixels,
        };
        bytes.insert((topic.to_string(), ordinal), b);
        Ok(())
    })
    .unwrap();
    refs.iter().map(|r| bytes[r].clone()).collect()
}

fn resample(input: &Path, labels: &Path, rates: &str, out: &Path) -> Value {
    resample_ok(input, labels, rates, out);
    serde_json::from_str(&std::fs::read_to_string(out.join("volt-resample.json")).unwrap()).unwrap()
}

#[test]
fn info_detects_topics_cameras_and_episodes() {
    let output = volt(&["info", fixture("ros2_fr3.mcap").to_str().unwrap(), "--json"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let info: Value = serde_json::from_str(&stdout(&output)).unwrap();
    let file = &info["files"][0];
    assert_eq!(file["compression"], "zstd");
    let episode = &file["episodes"][0];
    assert_eq!(episode["frames"], 64);
    assert_eq!(episode["fps"], 20.0);
    assert_eq!(episode["state"][0], "fr3_joint1");
    assert_eq!(episode["state"][7], "fr3_finger_joint1");
    assert_eq!(episode["cameras"][0], serde_json::json!({"name": "cam_high", "role": "fixed"}));
    assert_eq!(episode["cameras"][1], serde_json::json!({"name": "wrist_cam", "role": "wrist"}));
    assert!(episode["alignment_ms"]["/fr3/joint_states"]["max_ms"].as_f64().unwrap() <= 4.0);

    let two = volt(&["info", fixture("ros2_two_episodes.mcap").to_str().unwrap(), "--json"]);
    let info: Value = serde_json::from_str(&stdout(&two)).unwrap();
    let frames: Vec<(String, u64)> = info["files"][0]["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["id"].as_str().unwrap().to_string(), e["frames"].as_u64().unwrap()))
        .collect();
    assert_eq!(frames, vec![("ros2_two_episodes#0".into(), 30), ("ros2_two_episodes#1".into(), 20)]);

    let text = volt(&["info", fixture("foxglove_json.mcap").to_str().unwrap()]);
    assert!(stdout(&text).contains("/camera/hand_eye"), "{}", stdout(&text));
    assert!(stdout(&text).contains("camera hand_eye (wrist)"), "{}", stdout(&text));
}

#[test]
fn overrides_change_roles_and_bad_overrides_name_the_topics() {
    let path = fixture("ros2_fr3.mcap");
    let output = volt(&["info", path.to_str().unwrap(), "--json", "--camera-role", "cam_high=wrist,wrist_cam=fixed"]);
    let info: Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(info["files"][0]["episodes"][0]["cameras"][0]["role"], "wrist");
    let output = volt(&["info", path.to_str().unwrap(), "--topics", "state=/nope"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("ros2_fr3.mcap") && stderr(&output).contains("/fr3/joint_states"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn round_trip_at_x1_gives_back_the_input() {
    for (name, time_base) in [
        ("ros2_fr3.mcap", TimeBase::Log),
        ("ros2_two_episodes.mcap", TimeBase::Log),
        ("foxglove_json.mcap", TimeBase::Log),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let input = read(&fixture(name), time_base);
        write_labels(&input, &dir.path().join("labels"));
        let out = dir.path().join("out");
        resample(&fixture(name), &dir.path().join("labels"), "speed-up=1,maintain-speed=1", &out);
        let output = read(&out.join(name), time_base);
        assert_eq!(output.episodes.len(), input.episodes.len(), "{name}");
        for (a, b) in input.episodes.iter().zip(&output.episodes) {
            assert_eq!(a.episode.state, b.episode.state, "{name}: states");
            assert_eq!(a.episode.commanded, b.episode.commanded, "{name}: commands");
            assert_eq!(a.episode.timestamps_s, b.episode.timestamps_s, "{name}: timestamps");
            // The training action is the next state; the last step holds still.
            let action = b.episode.action.as_ref().expect("the output has /volt/action");
            let n = a.episode.frame_count();
            assert_eq!(action.row(0), a.episode.state.row(1), "{name}");
            assert_eq!(action.row(n - 1), a.episode.state.row(n - 1), "{name}");
        }
        assert_eq!(image_bytes(&input), image_bytes(&output), "{name}: images");
        assert_eq!(output.compression, input.compression, "{name}: the input's compression");
        assert!(output.metadata["volt"]["action"].contains("next kept step"));
        // Every mapped topic but the episode marker (VOLT writes its own) keeps its schema.
        for topic in input.map.topics().into_iter().filter(|t| Some(*t) != input.map.marker.as_deref()) {
            let channel = input.channel(topic).unwrap();
            let written = output.channel(topic).expect("every mapped topic is written");
            assert_eq!(
                (&written.schema_name, &written.message_encoding),
                (&channel.schema_name, &channel.message_encoding)
            );
        }
    }
}

#[test]
fn resampling_at_x2_and_x4_keeps_the_frames_the_index_map_names() {
    let dir = tempfile::tempdir().unwrap();
    let name = "ros2_fr3.mcap";
    let input = read(&fixture(name), TimeBase::Log);
    let source_painted = painted_frames(&input, 0);
    write_labels(&input, &dir.path().join("labels"));
    for (rates, versions) in [("speed-up=2,maintain-speed=2", 2), ("speed-up=4,maintain-speed=2", 4)] {
        let out = dir.path().join(rates.replace([',', '='], "_"));
        let report = resample(&fixture(name), &dir.path().join("labels"), rates, &out);
        let planned = report["files"][0]["episodes"].as_array().unwrap();
        assert_eq!(planned.len(), versions);
        let output = read(&out.join(name), TimeBase::Log);
        assert_eq!(output.episodes.len(), versions);
        let painted = painted_frames(&output, 0);
        for ((episode, plan), painted) in output.episodes.iter().zip(planned).zip(painted) {
            let positions: Vec<f64> = serde_json::from_value(plan["source_positions"].clone()).unwrap();
            assert_eq!(episode.episode.frame_count(), positions.len(), "{rates}");
            let duration = episode.episode.frame_count() as f64 / 20.0;
            assert!((duration - plan["duration_s"].as_f64().unwrap()).abs() < 1e-9);
            let expected: Vec<u32> = positions.iter().map(|&p| source_painted[0][nearest_frame(p) as usize]).collect();
            assert_eq!(painted, expected, "{rates}");
            // States come from the same source frames.
            for (i, &p) in positions.iter().enumerate() {
                assert_eq!(episode.episode.state.row(i), input.episodes[0].episode.state.row(p as usize));
            }
        }
        // x2 everywhere halves the duration; 4/2 shortens it further.
        let steps: usize = output.episodes[0].episode.frame_count();
        match versions {
            2 => assert_eq!(steps, 32),
            _ => assert!(steps < 32 && steps > 16, "{steps}"),
        }
    }
}

#[test]
fn header_stamps_can_be_the_time_base() {
    // The Foxglove fixture's log times lag its header stamps by 30 ms (joints) and 31 ms (images).
    let log = read(&fixture("foxglove_json.mcap"), TimeBase::Log);
    let header = read(&fixture("foxglove_json.mcap"), TimeBase::Header);
    assert_eq!(header.episodes[0].episode.frame_count(), 40);
    assert_eq!(header.episodes[0].alignment["/camera/front"].max_ms, 0.0);
    assert_eq!(log.episodes[0].alignment["/camera/front"].max_ms, 1.0);
    assert_eq!(log.episodes[0].episode.state, header.episodes[0].episode.state);
}

#[test]
fn frames_exports_the_first_fixed_camera_at_the_asked_rate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames");
    let output = volt(&[
        "frames",
        fixture("foxglove_json.mcap").to_str().unwrap(),
        "--fps",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(out.join("frames.json")).unwrap()).unwrap();
    assert_eq!(manifest["camera"], "front");
    let frames = manifest["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 8); // 2 s at 4 fps
    for (k, frame) in frames.iter().enumerate() {
        assert_eq!(frame["source_frame"], k * 5);
        // PNG sources are encoded to JPEG; the painted index survives.
        let bytes = std::fs::read(out.join(frame["file"].as_str().unwrap())).unwrap();
        assert_eq!(&bytes[..2], &[0xFF, 0xD8]);
        assert_eq!(painted_index(&bytes), (k * 5) as u32);
    }
    let again = volt(&["frames", fixture("foxglove_json.mcap").to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("--force"));
    let wrist = volt(&[
        "frames",
        fixture("ros2_fr3.mcap").to_str().unwrap(),
        "--camera",
        "nope",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(stderr(&wrist).contains("cam_high, wrist_cam"), "{}", stderr(&wrist));
}

#[test]
fn bad_recordings_are_named_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let truncated = dir.path().join("truncated.mcap");
    let bytes = std::fs::read(fixture("ros2_fr3.mcap")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let cases: Vec<(PathBuf, &str)> = vec![
        (truncated, "truncated or corrupt"),
        (fixture("bad_joint_count.mcap"), "message 6 has 6 joints"),
        (fixture("bad_time_backwards.mcap"), "time goes backwards at message 4"),
        (fixture("bad_unknown_schema.mcap"), "no joint state topic found"),
    ];
    for (path, expected) in cases {
        let out = dir.path().join("out");
        let output = volt(&[
            "resample",
            path.to_str().unwrap(),
            "--labels",
            dir.path().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(output.status.code(), Some(2), "{}", path.display());
        let message = stderr(&output);
        assert!(
            message.contains(path.file_name().unwrap().to_str().unwrap()) && message.contains(expected),
            "{message}"
        );
        assert!(!out.exists());
    }
    // Labels that do not fit the episode are refused before anything is written.
    let labels = dir.path().join("labels");
    write_labels(&read(&fixture("foxglove_json.mcap"), TimeBase::Log), &labels);
    std::fs::rename(labels.join("foxglove_json.labels.json"), labels.join("ros2_fr3.labels.json")).unwrap();
    let out = dir.path().join("out");
    let output = volt(&[
        "resample",
        fixture("ros2_fr3.mcap").to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("40 frames") && stderr(&output).contains("64 frames"), "{}", stderr(&output));
    assert!(!out.exists());
    let missing = volt(&[
        "resample",
        fixture("ros2_two_episodes.mcap").to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stderr(&missing).contains("ros2_two_episodes#0.labels.json"), "{}", stderr(&missing));
}

#[test]
fn label_writes_one_checked_file_per_episode_for_every_method() {
    let dir = tempfile::tempdir().unwrap();
    let two = fixture("ros2_two_episodes.mcap");
    for method in ["sail", "uniform", "all-maintain"] {
        let out = dir.path().join(method);
        let output = volt(&["label", two.to_str().unwrap(), "--method", method, "--out", out.to_str().unwrap()]);
        assert_eq!(output.status.code(), Some(0), "{method}: {}", stderr(&output));
        for id in ["ros2_two_episodes#0", "ros2_two_episodes#1"] {
            let file = out.join(format!("{id}.labels.json"));
            let check = volt(&["labels", "check", file.to_str().unwrap()]);
            assert_eq!(check.status.code(), Some(0), "{method} {id}: {}", stderr(&check));
            let labels = Labels::from_json(&std::fs::read_to_string(&file).unwrap()).unwrap().labels;
            assert_eq!(labels.provenance.labeller, method);
        }
        // The labels fit the dataset they came from.
        let resampled = dir.path().join(format!("{method}_out"));
        resample(&two, &out, "speed-up=2,maintain-speed=1", &resampled);
    }
    let uniform = Labels::from_json(
        &std::fs::read_to_string(dir.path().join("uniform/ros2_two_episodes#0.labels.json")).unwrap(),
    )
    .unwrap()
    .labels;
    assert_eq!(uniform.segments.len(), 1);
    assert_eq!(uniform.frame_count, 30);

    // The commanded gripper closes from frame 23 on (a step ahead of the measured fingers):
    // SAIL forces a waypoint at the frame before.
    let sail_dir = dir.path().join("sail_fr3");
    let output = volt(&[
        "label",
        fixture("ros2_fr3.mcap").to_str().unwrap(),
        "--method",
        "sail",
        "--out",
        sail_dir.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(sail_dir.join("volt-label.json")).unwrap()).unwrap();
    let waypoints = report["episodes"][0]["detail"]["waypoints"].as_array().unwrap();
    assert!(waypoints.contains(&Value::from(22)), "{waypoints:?}");
}

#[test]
fn demospeedup_reads_samples_and_says_when_they_are_missing() {
    let dir = tempfile::tempdir().unwrap();
    let path = fixture("foxglove_json.mcap");
    let out = dir.path().join("labels");
    let output = volt(&["label", path.to_str().unwrap(), "--method", "demospeedup", "--out", out.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("--samples"), "{}", stderr(&output));
    // 40 steps × 8 samples × 2 dims: the samples agree tightly in the middle third.
    let (steps, samples, dims) = (40, 8, 2);
    let mut values = Vec::new();
    for t in 0..steps {
        let spread = if (14..27).contains(&t) { 0.01 } else { 3.0 };
        for s in 0..samples {
            for d in 0..dims {
                values.push(spread * (((t * 31 + s * 7 + d * 3) % 11) as f64 - 5.0));
            }
        }
    }
    let samples_file = dir.path().join("samples.npy");
    std::fs::write(&samples_file, npy(&[steps, samples, dims], &values)).unwrap();
    let output = volt(&[
        "label",
        path.to_str().unwrap(),
        "--method",
        "demospeedup",
        "--samples",
        samples_file.to_str().unwrap(),
        "--casual-prefix",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let labels =
        Labels::from_json(&std::fs::read_to_string(out.join("foxglove_json.labels.json")).unwrap()).unwrap().labels;
    let kinds = labels.kind_per_frame();
    assert_eq!(kinds[20], SegmentKind::MaintainSpeed, "{:?}", labels.segments);
    assert_eq!(kinds[2], SegmentKind::SpeedUp);
    let short = dir.path().join("short.npy");
    std::fs::write(&short, npy(&[10, 2, 1], &[0.0; 20])).unwrap();
    let output = volt(&[
        "label",
        path.to_str().unwrap(),
        "--method",
        "demospeedup",
        "--samples",
        short.to_str().unwrap(),
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(stderr(&output).contains("has 10 steps but episode foxglove_json has 40 frames"), "{}", stderr(&output));
}
