//! `volt info`, `volt label`, `volt resample` and `volt frames` over the robomimic and ALOHA
//! fixtures (tests/fixtures/datasets/make_hdf5_fixtures.py, written with h5py in each format's
//! layout). Every fixture image carries its frame index painted into its top row.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use volt_core::baselines::sail::{sail_labels, tcp_rows_from_joints, SailParams};
use volt_core::labels::schema::Labels;
use volt_core::labels::timecode::nearest_frame;
use volt_core::resample::step_actions::{covered, step_actions, ActionLayout};
use volt_core::resample::{plan, Rates};
use volt_datasets::frames::jpeg_frames;
use volt_datasets::h5::Table;
use volt_datasets::{aloha, robomimic, Dataset};
use volt_tests::{
    npy, painted_index, repo, resample_ok, resample_ok_with, stderr, stdout, volt, write_thirds_labels_at,
};

fn fixture(name: &str) -> PathBuf {
    repo().join("tests/fixtures/datasets").join(name)
}

fn robomimic_fixture() -> PathBuf {
    fixture("robomimic_lift.hdf5")
}

fn aloha_fixture() -> PathBuf {
    fixture("aloha_sim")
}

fn open(path: &Path) -> Dataset {
    let options = volt_datasets::mcap_read::ReadOptions {
        rate_hz: None,
        time_base: volt_datasets::mcap_read::TimeBase::Log,
        overrides: Default::default(),
    };
    Dataset::open(path, &options).unwrap()
}

/// Thirds labels (speed-up, maintain, speed-up) for every episode of a dataset.
fn thirds(dataset: &Dataset, dir: &Path) {
    let episodes: Vec<(String, u64)> =
        dataset.episodes().iter().map(|e| (e.id.clone(), e.frame_count() as u64)).collect();
    write_thirds_labels_at(&episodes, dataset.episodes()[0].fps, dir);
}

fn read_labels(path: &Path) -> Labels {
    Labels::from_json(&std::fs::read_to_string(path).unwrap()).unwrap().labels
}

/// The painted index of every frame of one camera of every episode.
fn painted_frames(dataset: &Dataset, camera: &str) -> Vec<Vec<u32>> {
    (0..dataset.episodes().len())
        .map(|k| {
            let all: Vec<usize> = (0..dataset.episodes()[k].frame_count()).collect();
            jpeg_frames(dataset, k, camera, &all, 95).unwrap().iter().map(|j| painted_index(j)).collect()
        })
        .collect()
}

fn resample_to(input: &Path, labels: &Path, rates: &str, format: &str, out: &Path) {
    resample_ok_with(input, labels, rates, out, &["--format", format, "--task", "lift the cube"]);
}

#[test]
fn info_reads_robomimic_and_aloha() {
    let output = volt(&["info", robomimic_fixture().to_str().unwrap(), "--json"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let info: Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(info["format"], "robomimic");
    assert_eq!(info["env_name"], "Lift");
    assert_eq!(info["masks"]["train"], serde_json::json!(["demo_0"]));
    let episodes = info["episodes"].as_array().unwrap();
    assert_eq!(episodes.iter().map(|e| e["frames"].as_u64().unwrap()).collect::<Vec<_>>(), [80, 60]);
    assert_eq!(episodes[0]["fps"], 20.0, "env_args control_freq");
    assert_eq!(episodes[0]["state"][0], "robot0_joint_pos_0");
    assert_eq!(episodes[0]["state"][8], "robot0_gripper_qpos_1");
    assert_eq!(episodes[0]["tcp_pose"], true);
    assert_eq!(episodes[0]["cameras"][1], serde_json::json!({"name": "robot0_eye_in_hand", "role": "wrist"}));
    assert!(info["actions"].as_str().unwrap().contains("OSC_POSE deltas"));

    let output = volt(&["info", aloha_fixture().to_str().unwrap(), "--json"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let info: Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(info["format"], "aloha");
    let episodes = info["episodes"].as_array().unwrap();
    assert_eq!(episodes.iter().map(|e| e["frames"].as_u64().unwrap()).collect::<Vec<_>>(), [30, 25]);
    assert_eq!(episodes[0]["fps"], 50.0, "ACT's rate");
    assert_eq!(episodes[0]["sim"], true);
    assert_eq!(episodes[0]["state"][6], "left_gripper");
    assert_eq!(episodes[0]["cameras"][0], serde_json::json!({"name": "left_wrist", "role": "wrist"}));
    // One episode file is a dataset too, and --rate overrides the 50 Hz default.
    let one = aloha_fixture().join("episode_1.hdf5");
    let output = volt(&["info", one.to_str().unwrap(), "--rate", "30"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stdout(&output).contains("episode_1: 25 steps at 30 Hz"), "{}", stdout(&output));
}

/// Equal tables, or the first difference named by key, row and column.
fn same_tables(a: &BTreeMap<String, Table>, b: &BTreeMap<String, Table>, what: &str) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "{what}");
    for (key, x) in a {
        let y = &b[key];
        assert_eq!((x.rows, x.cols, x.one_d), (y.rows, y.cols, y.one_d), "{what}/{key}");
        if let Some(i) = (0..x.data.len()).find(|&i| x.data[i] != y.data[i]) {
            panic!("{what}/{key}: row {} column {}: {} ≠ {}", i / x.cols, i % x.cols, x.data[i], y.data[i]);
        }
    }
}

#[test]
fn robomimic_round_trip_at_x1_gives_back_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let source = open(&robomimic_fixture());
    thirds(&source, &dir.path().join("labels"));
    let out = dir.path().join("out");
    resample_ok(&robomimic_fixture(), &dir.path().join("labels"), "speed-up=1,maintain-speed=1", &out);
    let written = out.join("robomimic_lift.hdf5");
    let (a, b) = (robomimic::read(&robomimic_fixture(), None).unwrap(), robomimic::read(&written, None).unwrap());
    assert_eq!(a.env_args, b.env_args);
    assert_eq!(a.masks, b.masks);
    assert_eq!(a.actions, b.actions);
    assert_eq!(a.demos.len(), b.demos.len());
    for (x, y) in a.demos.iter().zip(&b.demos) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.actions, y.actions, "{}", x.name);
        assert_eq!(x.abs_actions, y.abs_actions);
        same_tables(&x.obs, &y.obs, &format!("{}/obs", x.name));
        let (next_x, next_y) = (x.next_obs.as_ref().unwrap(), y.next_obs.as_ref().unwrap());
        same_tables(&next_x.0, &next_y.0, &format!("{}/next_obs", x.name));
        assert_eq!(next_x.1, next_y.1, "next_obs cameras");
        assert_eq!(x.states, y.states);
        assert_eq!(x.rewards, y.rewards);
        assert_eq!(x.dones, y.dones);
        assert_eq!(x.episode.state, y.episode.state);
        assert_eq!(x.episode.tcp_pose, y.episode.tcp_pose);
        assert_eq!(x.episode.commanded, y.episode.commanded);
    }
    let written = open(&written);
    for camera in ["agentview", "robot0_eye_in_hand"] {
        assert_eq!(painted_frames(&source, camera), painted_frames(&written, camera));
    }
}

#[test]
fn aloha_round_trip_at_x1_gives_back_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let source = open(&aloha_fixture());
    thirds(&source, &dir.path().join("labels"));
    let out = dir.path().join("out");
    resample_ok(&aloha_fixture(), &dir.path().join("labels"), "speed-up=1,maintain-speed=1", &out);
    let (a, b) = (aloha::read(&aloha_fixture(), None).unwrap(), aloha::read(&out, None).unwrap());
    assert_eq!(a.episodes.len(), b.episodes.len());
    for (x, y) in a.episodes.iter().zip(&b.episodes) {
        assert_eq!(x.episode.id, y.episode.id);
        assert_eq!(x.episode.state, y.episode.state);
        assert_eq!(x.episode.commanded, y.episode.commanded);
        assert_eq!(x.other, y.other);
        assert_eq!(x.sim, y.sim);
    }
    let written = open(&out);
    for camera in ["top", "left_wrist"] {
        assert_eq!(painted_frames(&source, camera), painted_frames(&written, camera));
    }
}

#[test]
fn resampled_steps_are_the_ones_the_index_map_names_and_deltas_are_composed() {
    let dir = tempfile::tempdir().unwrap();
    let source = open(&robomimic_fixture());
    let labels_dir = dir.path().join("labels");
    thirds(&source, &labels_dir);
    let out = dir.path().join("out");
    resample_ok(&robomimic_fixture(), &labels_dir, "speed-up=4,maintain-speed=2", &out);
    let input = robomimic::read(&robomimic_fixture(), None).unwrap();
    let output = robomimic::read(&out.join("robomimic_lift.hdf5"), None).unwrap();
    let written = open(&out.join("robomimic_lift.hdf5"));
    let painted = painted_frames(&written, "agentview");
    // Outputs: version 0 of both demos, then version 1, … (4 versions at ×4).
    let maps: Vec<_> = input
        .demos
        .iter()
        .map(|d| {
            let labels = read_labels(&labels_dir.join(format!("{}.labels.json", d.name)));
            plan(&labels, Rates { speed_up: 4.0, maintain_speed: 2.0 }, 0).unwrap()
        })
        .collect();
    assert_eq!(output.demos.len(), 8);
    for (k, demo) in output.demos.iter().enumerate() {
        let (source_number, version) = (k % 2, k / 2);
        let source = &input.demos[source_number];
        let steps = &maps[source_number].versions[version];
        assert_eq!(demo.episode.frame_count(), steps.steps.len(), "{}", demo.name);
        let expected: Vec<u32> = steps.steps.iter().map(|s| nearest_frame(s.position) as u32).collect();
        assert_eq!(painted[k], expected, "{}", demo.name);
        // Position offsets: the sum over the covered frames, e.g. 4 frames of speed-up.
        let n = source.actions.rows();
        for (row, s) in steps.steps.iter().enumerate() {
            let (start, end) = covered(s.position, s.rate, n);
            let sum: f64 = (start as usize..end.ceil() as usize).map(|i| source.actions.row(i)[0]).sum();
            assert!((demo.actions.row(row)[0] - sum).abs() < 1e-9, "{} step {row}", demo.name);
            // The gripper and abs_actions: the last covered frame's.
            let last = end.ceil() as usize - 1;
            assert_eq!(demo.actions.row(row)[6], source.actions.row(last)[6]);
            assert_eq!(demo.abs_actions.as_ref().unwrap().row(row), source.abs_actions.as_ref().unwrap().row(last));
        }
        let layout = &input.actions.layout;
        assert_eq!(demo.actions, step_actions(&source.actions, steps, layout));
        // Velocities move that much faster.
        let (vel_in, vel_out) = (&source.obs["robot0_joint_vel"], &demo.obs["robot0_joint_vel"]);
        let s = steps.steps[1];
        assert!((vel_out.row(1)[0] - vel_in.interpolated(s.position)[0] * s.rate).abs() < 1e-9);
        assert_eq!(demo.episode.frame_count(), demo.rewards.as_ref().unwrap().rows);
        assert_eq!(demo.dones.as_ref().unwrap().data.last(), Some(&1.0), "the last step is done");
    }
    // Filter keys follow their source demos.
    assert_eq!(output.masks["train"], ["demo_0", "demo_2", "demo_4", "demo_6"]);
    assert!(matches!(input.actions.layout, ActionLayout::Delta { .. }));

    // ALOHA at ×2.5: fractional positions, interpolated qpos, nearest images.
    let source = open(&aloha_fixture());
    let labels_dir = dir.path().join("aloha_labels");
    thirds(&source, &labels_dir);
    let out = dir.path().join("aloha_out");
    resample_to(&aloha_fixture(), &labels_dir, "speed-up=2.5,maintain-speed=1", "aloha", &out);
    let written = open(&out);
    let episodes = written.episodes();
    assert_eq!(episodes.len(), 6, "3 versions of 2 episodes");
    let painted = painted_frames(&written, "top");
    for (k, e) in episodes.iter().enumerate() {
        let positions = e.source_position.clone();
        assert!(positions.is_none(), "the reader does not invent positions");
        let source_episode = source.episodes()[k % 2];
        let labels = read_labels(&labels_dir.join(format!("{}.labels.json", source_episode.id)));
        let map = plan(&labels, Rates { speed_up: 2.5, maintain_speed: 1.0 }, 0).unwrap();
        let steps = &map.versions[k / 2].steps;
        assert_eq!(e.frame_count(), steps.len());
        assert_eq!(painted[k], steps.iter().map(|s| nearest_frame(s.position) as u32).collect::<Vec<_>>());
        let interpolated = source_episode.state.interpolated(steps[1].position);
        assert!(e.state.row(1).iter().zip(&interpolated).all(|(a, b)| (a - b).abs() < 1e-12));
    }
}

#[test]
fn sail_labels_robomimic_from_its_recorded_end_effector_poses() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sail");
    let output = volt(&[
        "label",
        robomimic_fixture().to_str().unwrap(),
        "--method",
        "sail",
        "--gripper-column",
        "none",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("volt-label.json")).unwrap()).unwrap();
    let input = robomimic::read(&robomimic_fixture(), None).unwrap();
    let params = SailParams::default();
    for (demo, entry) in input.demos.iter().zip(report["episodes"].as_array().unwrap()) {
        assert_eq!(entry["detail"]["poses"], "recorded end-effector poses");
        let (pos, quat) = (&demo.obs["robot0_eef_pos"], &demo.obs["robot0_eef_quat"]);
        let poses: Vec<f64> = (0..pos.rows).flat_map(|r| pos.row(r).iter().chain(quat.row(r)).copied()).collect();
        let expected = sail_labels(&demo.name, 20.0, &poses, None, &params, "t").unwrap();
        let waypoints: Vec<usize> =
            entry["detail"]["waypoints"].as_array().unwrap().iter().map(|w| w.as_u64().unwrap() as usize).collect();
        assert_eq!(waypoints, expected.waypoints, "{}", demo.name);
        let labels = read_labels(&out.join(format!("{}.labels.json", demo.name)));
        assert_eq!(labels.segments, expected.labels.segments);
        assert!(labels.segments.len() > 1, "the slow, corrected approaches are clusters of waypoints");
        // The joint path is not the pose path: forward kinematics would give other waypoints.
        let joints = &demo.obs["robot0_joint_pos"];
        let rows: Vec<Vec<f64>> = (0..joints.rows).map(|r| joints.row(r).to_vec()).collect();
        let from_joints = sail_labels(&demo.name, 20.0, &tcp_rows_from_joints(&rows).unwrap(), None, &params, "t");
        assert_ne!(from_joints.unwrap().waypoints, expected.waypoints);
    }
}

#[test]
fn every_format_converts_to_every_other() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(PathBuf, &str, &str); 4] = [
        (robomimic_fixture(), "aloha", "agentview"),
        (aloha_fixture(), "robomimic", "top"),
        (fixture("ros2_fr3.mcap"), "robomimic", "cam_high"),
        (fixture("lerobot_v30"), "aloha", "front"),
    ];
    for (k, (input, format, camera)) in cases.iter().enumerate() {
        let source = open(input);
        let labels = dir.path().join(format!("labels{k}"));
        thirds(&source, &labels);
        let out = dir.path().join(format!("out{k}"));
        resample_to(input, &labels, "speed-up=2,maintain-speed=1", format, &out);
        let written = open(&if *format == "robomimic" {
            out.join(format!("{}.hdf5", input.file_stem().unwrap().to_string_lossy()))
        } else {
            out.clone()
        });
        assert_eq!(
            written.kind(),
            if *format == "robomimic" {
                volt_datasets::DatasetKind::Robomimic
            } else {
                volt_datasets::DatasetKind::Aloha
            }
        );
        let first = written.episodes()[0];
        let source_episode = source.episodes()[0];
        assert_eq!(first.state.data.len() / first.frame_count(), source_episode.state.width(), "{input:?}");
        let painted = painted_frames(&written, camera);
        let labels = read_labels(&labels.join(format!("{}.labels.json", source_episode.id)));
        let map = plan(&labels, Rates { speed_up: 2.0, maintain_speed: 1.0 }, 0).unwrap();
        let expected: Vec<u32> = map.versions[0].steps.iter().map(|s| nearest_frame(s.position) as u32).collect();
        assert_eq!(painted[0], expected, "{input:?} → {format}");
        // Converted state and commands, interpolated at the kept steps.
        let step = map.versions[0].steps[1];
        assert_eq!(first.state.row(1), &source_episode.state.interpolated(step.position)[..]);
        if let Some(commanded) = &source_episode.commanded {
            let expected = step_actions(commanded, &map.versions[0], &ActionLayout::Absolute);
            if source.kind() != volt_datasets::DatasetKind::Robomimic {
                assert_eq!(first.commanded.as_ref().unwrap().data, expected.data, "{input:?} → {format}");
            }
        }
    }
    // robomimic → LeRobot and → MCAP go through the writers the other formats use.
    let source = open(&robomimic_fixture());
    let labels = dir.path().join("labels_rm");
    thirds(&source, &labels);
    for format in ["lerobot", "mcap"] {
        let out = dir.path().join(format!("rm_{format}"));
        resample_to(&robomimic_fixture(), &labels, "speed-up=2,maintain-speed=1", format, &out);
        let written = open(&out);
        assert_eq!(written.episodes().len(), 4, "{format}: 2 versions of 2 demos");
        let painted = painted_frames(&written, "agentview");
        assert_eq!(painted[0].iter().take(4).copied().collect::<Vec<_>>(), [0, 2, 4, 6], "{format}");
    }
}

#[test]
fn frames_and_vlm_batches_read_hdf5_images() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frames");
    let output = volt(&[
        "frames",
        aloha_fixture().to_str().unwrap(),
        "--episode",
        "episode_1",
        "--camera",
        "top",
        "--fps",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(out.join("frames.json")).unwrap()).unwrap();
    let frames = manifest["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 5, "0.5 s at 10 fps");
    let third = std::fs::read(out.join(frames[2]["file"].as_str().unwrap())).unwrap();
    assert_eq!(painted_index(&third), 10, "frame at 0.2 s of a 50 Hz episode");

    let batch = dir.path().join("requests.jsonl");
    let output = volt(&[
        "label",
        robomimic_fixture().to_str().unwrap(),
        "--method",
        "volt",
        "--task",
        "lift the cube",
        "--write-batch",
        batch.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert_eq!(std::fs::read_to_string(&batch).unwrap().lines().count(), 2);
    // DemoSpeedup reads a proxy policy's action samples per episode: [steps, samples, dims].
    let samples = dir.path().join("samples");
    std::fs::create_dir_all(&samples).unwrap();
    for (id, steps) in [("episode_0", 30), ("episode_1", 25)] {
        let values: Vec<f64> = (0..steps * 8 * 2).map(|i| ((i * 7919) % 101) as f64 / 101.0).collect();
        std::fs::write(samples.join(format!("{id}.npy")), npy(&[steps, 8, 2], &values)).unwrap();
    }
    let labels = dir.path().join("demospeedup");
    let output = volt(&[
        "label",
        aloha_fixture().to_str().unwrap(),
        "--method",
        "demospeedup",
        "--samples",
        samples.to_str().unwrap(),
        "--out",
        labels.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert_eq!(read_labels(&labels.join("episode_1.labels.json")).frame_count, 25);
    for method in ["uniform", "all-maintain"] {
        let labels = dir.path().join(method);
        let output =
            volt(&["label", aloha_fixture().to_str().unwrap(), "--method", method, "--out", labels.to_str().unwrap()]);
        assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
        let l = read_labels(&labels.join("episode_0.labels.json"));
        assert_eq!((l.frame_count, l.fps), (30, 50.0));
    }
}

#[test]
fn bad_hdf5_files_are_named_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("robomimic_no_actions.hdf5", "data/demo_0/actions: no such dataset"),
        ("robomimic_short_obs.hdf5", "data/demo_0/obs/robot0_joint_pos: has 4 steps but data/demo_0/actions has 5"),
        ("robomimic_wrong_num_samples.hdf5", "data/demo_0: attribute num_samples is 6"),
        (
            "robomimic_float_images.hdf5",
            "data/demo_0/obs/agentview_image: images are stored as float32; they must be uint8",
        ),
        ("robomimic_no_data.hdf5", "neither a data group"),
        ("aloha_no_qpos.hdf5", "observations/qpos: no such dataset"),
    ];
    let labels = dir.path().join("labels");
    write_thirds_labels_at(&[("demo_0".into(), 5)], 20.0, &labels);
    for (name, message) in cases {
        let path = fixture("bad_hdf5").join(name);
        let info = volt(&["info", path.to_str().unwrap()]);
        assert_eq!(info.status.code(), Some(2), "{name}");
        let text = stderr(&info);
        assert!(text.contains(name) && text.contains(message), "{name}: {text}");
        let out = dir.path().join(name);
        let args =
            ["resample", path.to_str().unwrap(), "--labels", labels.to_str().unwrap(), "--out", out.to_str().unwrap()];
        let resample = volt(&args);
        assert_eq!(resample.status.code(), Some(2), "{name}");
        assert!(!out.exists(), "{name}: nothing is written");
    }
    let not_hdf5 = dir.path().join("x.hdf5");
    std::fs::write(&not_hdf5, b"not hdf5").unwrap();
    let info = volt(&["info", not_hdf5.to_str().unwrap()]);
    assert!(stderr(&info).contains("cannot open as HDF5"), "{}", stderr(&info));
}
