//! End-to-end runs of the `volt` binary over the bundled assets, and the app drawing what the
//! command wrote. The binary is the one `cargo test --workspace` builds (target/<profile>/volt).

use volt_core::labels::schema::Labels;
use volt_tests::{repo, stderr, stdout, volt};

const LABELS: &str = "assets/labels/example/pick_place_demo.labels.json";
const REPLY: &str = "assets/labels/example/pick_place_demo.reply.txt";

#[test]
fn the_bundled_labels_check_clean() {
    let output = volt(&["labels", "check", LABELS]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stdout(&output).starts_with("ok: "), "{}", stdout(&output));
    assert_eq!(stderr(&output), "");
}

#[test]
fn a_raw_reply_needs_the_time_base() {
    let output = volt(&["labels", "check", REPLY]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("--fps and --frames"), "{}", stderr(&output));
}

#[test]
fn the_sample_reply_is_repaired_and_fixed_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let fixed = dir.path().join("pick_place_demo.labels.json");
    let output = volt(&["labels", "check", REPLY, "--fps", "20", "--frames", "560", "--fix", fixed.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    assert!(stderr(&output).contains("trailing commas"), "{}", stderr(&output));
    let written = Labels::from_json(&std::fs::read_to_string(&fixed).unwrap()).unwrap();
    assert!(written.warnings.is_empty());
    assert_eq!(written.labels.episode_id, "pick_place_demo");
    assert_eq!(written.labels.provenance.labeller, "vlm");
    // The repaired reply has the same segments as the hand-made labelling of the same demo.
    let reference = Labels::from_json(&std::fs::read_to_string(repo().join(LABELS)).unwrap()).unwrap().labels;
    let spans = |l: &Labels| l.segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect::<Vec<_>>();
    assert_eq!(spans(&written.labels), spans(&reference));
    // Checking the fixed file is clean, and the app draws it.
    assert_eq!(volt(&["labels", "check", fixed.to_str().unwrap()]).status.code(), Some(0));
    let mut app = volt_app::VoltApp::new(vec![written.labels]);
    let ctx = egui::Context::default();
    ctx.run_ui(egui::RawInput::default(), |ui| app.show(ui)).drop_without_applying_deltas();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file is left behind");
}

#[test]
fn bad_files_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    let cases: [(&str, &str); 4] = [
        ("not json at all", "no JSON list of segments"),
        (
            r#"[{"start_time":"00:00.00","end_time":"00:05.00","segment_type":"slow-down"}]"#,
            "segment 1: field `segment_type`",
        ),
        ("[]", "no segments"),
        (r#"{"format":"volt-labels/1","episode_id":"x"}"#, "not a volt-labels/1 file"),
    ];
    for (content, expected) in cases {
        std::fs::write(&bad, content).unwrap();
        let out = dir.path().join("out.labels.json");
        let output = volt(&[
            "labels",
            "check",
            bad.to_str().unwrap(),
            "--fps",
            "20",
            "--frames",
            "100",
            "--fix",
            out.to_str().unwrap(),
        ]);
        assert_eq!(output.status.code(), Some(2), "{content}");
        let message = stderr(&output);
        assert_eq!(message.lines().count(), 1, "{message}");
        assert!(
            message.contains(bad.to_str().unwrap()) && message.contains(expected),
            "{message} should say {expected}"
        );
        assert!(!out.exists(), "nothing is written for bad input");
    }
}

#[test]
fn plan_prints_the_expected_speedup() {
    let output = volt(&["plan", "--labels", LABELS, "--rates", "speed-up=4,maintain-speed=2"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let plan: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    // 300 speed-up frames at ×4 and 260 maintain-speed frames at ×2: about 75 + 130 steps.
    assert_eq!(plan["versions"], 4);
    assert_eq!(plan["source_frames"], 560);
    let speedup = plan["speedup"].as_f64().unwrap();
    assert!((speedup - 560.0 / 205.0).abs() < 0.05, "{speedup}");
    assert!((plan["lower_bound_duration_s"].as_f64().unwrap() - 6.5).abs() < 1e-9);
    let bad = volt(&["plan", "--labels", LABELS, "--rates", "speed-up=fast"]);
    assert_eq!(bad.status.code(), Some(2));
    // clap parses --rates into `Rates` before the command runs, and names the value and the flag.
    assert!(stderr(&bad).contains("invalid value 'speed-up=fast' for '--rates"), "{}", stderr(&bad));
    assert!(stderr(&bad).contains("\"fast\" is not a number"), "{}", stderr(&bad));
}

#[test]
fn show_prints_a_timeline() {
    let output = volt(&["labels", "show", LABELS, "--reasoning"]);
    assert_eq!(output.status.code(), Some(0));
    let text = stdout(&output);
    assert!(text.contains("pick_place_demo · 560 frames · 00:28.00 at 20 fps"), "{text}");
    assert!(text.contains("maintain-speed  00:04.50  00:11.45     140  align the gripper"), "{text}");
    assert!(text.contains("The cup must land on the plate"), "{text}");
}

#[test]
fn prompt_renders_and_leaves_out_the_tasks_own_example() {
    let output =
        volt(&["prompt", "--task", "Stack the green block on top of the red block.", "--video-length", "18", "--json"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stderr(&output).contains("stack_blocks.json is of the target task itself"), "{}", stderr(&output));
    let report: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    assert_eq!(report["left_out"], serde_json::json!(["stack_blocks.json"]));
    assert_eq!(report["rendered"]["examples"].as_array().unwrap().len(), 6);
    assert!(report["rendered"]["user"].as_str().unwrap().contains("00:00.00 - 00:18.00"));
    let simple = volt(&[
        "prompt",
        "--task",
        "Push the cup.",
        "--video-length",
        "18",
        "--prompt",
        "simple",
        "--examples",
        "none",
    ]);
    let text = stdout(&simple);
    assert!(!text.contains("=== example") && !text.contains("reasoning\""), "{text}");
    assert_ne!(text.lines().last(), stdout(&output).lines().last());
}

/// The Done-when of the paper's prompts: `volt prompt` prints the paper's system and user
/// prompts exactly (whitespace aside), as the committed copy of ../shared/paper-prompts/ reads.
#[test]
fn prompt_prints_the_papers_prompts_word_for_word() {
    let output = volt(&["prompt", "--task", "push the cup", "--video-length", "00:20.00"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let text = stdout(&output);
    let section = |header: &str| {
        let start = text.find(header).unwrap_or_else(|| panic!("no {header:?} in {text}")) + header.len();
        let rest = &text[start..];
        rest[..rest.find("\n=== ").unwrap_or(rest.len())].to_string()
    };
    let words = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let fixture = |name: &str| std::fs::read_to_string(repo().join("tests/fixtures/paper-prompts").join(name)).unwrap();
    assert_eq!(words(&section("=== system (paper)\n")), words(&fixture("system.md")));
    let user = section("=== user\n");
    let user = user.trim_end().rsplit_once('\n').map(|(prompt, _hash)| prompt.to_string()).unwrap();
    let expected =
        fixture("user.md").replace("<|video-description|>", "push the cup").replace("<|video-length|>", "00:20.00");
    assert_eq!(words(&user), words(&expected));
    // Seconds mean the same length; volt-rs is the other wording; a frame number is refused.
    let seconds = volt(&["prompt", "--task", "push the cup", "--video-length", "20"]);
    assert_eq!(stdout(&seconds), text);
    let ours = volt(&["prompt", "--task", "push the cup", "--video-length", "20", "--prompt", "volt-rs"]);
    assert!(stdout(&ours).contains("=== system (volt-rs)") && stdout(&ours).lines().last() != text.lines().last());
    let frames = volt(&["prompt", "--task", "push the cup", "--video-length", "#40"]);
    assert_eq!(frames.status.code(), Some(2));
    assert!(stderr(&frames).contains("frame number"), "{}", stderr(&frames));
}

#[test]
fn a_labels_directory_is_checked_file_by_file() {
    let output = volt(&["labels", "check", "assets/labels/example"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let dir = tempfile::tempdir().unwrap();
    let (labels_dir, fixed_dir) = (dir.path().join("labels"), dir.path().join("fixed"));
    std::fs::create_dir_all(&labels_dir).unwrap();
    std::fs::create_dir_all(&fixed_dir).unwrap();
    std::fs::copy(repo().join(LABELS), labels_dir.join("renamed.labels.json")).unwrap();
    let output = volt(&["labels", "check", labels_dir.to_str().unwrap(), "--fix", fixed_dir.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("named renamed.labels.json but holds episode pick_place_demo"),
        "{}",
        stderr(&output)
    );
    assert!(fixed_dir.join("pick_place_demo.labels.json").exists());
    // With a labels directory, --fix must name a directory.
    let not_a_dir = dir.path().join("fixed.json");
    let output = volt(&["labels", "check", labels_dir.to_str().unwrap(), "--fix", not_a_dir.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(2));
    assert!(!not_a_dir.exists());
}

#[test]
fn compare_reports_the_agreement_of_two_labellings() {
    let dir = tempfile::tempdir().unwrap();
    let shifted = dir.path().join("pick_place_demo.labels.json");
    // The sample reply with a 10-frame slow-down margin: four boundaries move 10 frames back.
    let output = volt(&[
        "labels",
        "check",
        REPLY,
        "--fps",
        "20",
        "--frames",
        "560",
        "--slowdown-margin",
        "10",
        "--fix",
        shifted.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    let output = volt(&["labels", "compare", LABELS, dir.path().to_str().unwrap(), "--json"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let report: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
    let episode = &report["episodes"]["pick_place_demo"];
    assert!((episode["frame_accuracy"].as_f64().unwrap() - 540.0 / 560.0).abs() < 1e-12, "{episode}");
    assert_eq!(episode["switches"], serde_json::json!([4, 4]));
    assert_eq!(episode["boundary_distance_max_frames"], 10);
    let text = stdout(&volt(&["labels", "compare", LABELS, LABELS]));
    assert!(text.contains("frame accuracy 1.000"), "{text}");
}

#[test]
fn waypoints_reads_tables_and_reports_every_mode() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("joints.csv");
    let mut text = String::from("j1,j2,gripper\n");
    for i in 0..60 {
        let t = i as f64 / 20.0;
        text.push_str(&format!("{},{},{}\n", t.sin(), (1.3 * t).cos(), if i >= 30 { 1 } else { 0 }));
    }
    std::fs::write(&csv, text).unwrap();
    let input = csv.to_str().unwrap();
    let mut counts = Vec::new();
    for mode in ["reference", "exact", "greedy"] {
        let output = volt(&["waypoints", "--input", input, "--threshold", "0.01", "--pos-only", "--mode", mode]);
        assert_eq!(output.status.code(), Some(0), "{mode}: {}", stderr(&output));
        let result: serde_json::Value = serde_json::from_str(&stdout(&output)).unwrap();
        let waypoints = result["waypoints"].as_array().unwrap();
        assert_eq!(waypoints.last().unwrap(), 59, "{mode}");
        if mode != "reference" {
            assert!(result["max_error"].as_f64().unwrap() <= 0.01, "{mode}: {result}");
        }
        counts.push(waypoints.len());
    }
    assert!(counts[1] <= counts[2], "exact never needs more waypoints than greedy: {counts:?}");
    for (args, expected) in [
        (vec!["--threshold", "0"], "threshold 0 must be a positive number"),
        (vec!["--threshold", "0.01", "--gripper-column", "9"], "--gripper-column 9 is past them"),
        (vec!["--threshold", "0.01"], "rows of 7 values"),
    ] {
        let mut all = vec!["waypoints", "--input", input];
        all.extend(args);
        let output = volt(&all);
        assert_eq!(output.status.code(), Some(2));
        assert!(stderr(&output).contains(expected) && stderr(&output).contains("joints.csv"), "{}", stderr(&output));
    }
}
