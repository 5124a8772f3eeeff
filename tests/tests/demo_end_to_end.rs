//! `volt demo --no-serve` on the bundled simulated demos: every step runs, and the report
//! compares the plans as the calibration says it should (the ground-truth labels replay as
//! well as the recording, uniform ×4 breaks some tasks).

use serde_json::Value;
use volt_tests::{stdout, volt};

#[test]
fn the_demo_labels_resamples_replays_and_reports() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let run = volt(&["demo", "--no-serve", "--out", out.to_str().unwrap()]);
    let printed = stdout(&run);
    assert!(run.status.success(), "{printed}\n{}", volt_tests::stderr(&run));
    // Each step is printed as the command it runs.
    for command in ["$ volt label ", "$ volt labels compare ", "$ volt resample ", "$ volt sim replay "] {
        assert!(printed.contains(command), "{command} missing from:\n{printed}");
    }
    assert!(printed.contains("no --endpoint: the VLM labeller is left out"));
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let plans = report["plans"].as_array().unwrap();
    let names: Vec<&str> = plans.iter().map(|p| p["plan"].as_str().unwrap()).collect();
    assert_eq!(names, ["as recorded (×1)", "Demo-D uniform ×4", "sail", "ground truth"]);
    let successes = |i: usize| plans[i]["successes"].as_u64().unwrap();
    assert_eq!(plans[0]["episodes"], 4);
    assert_eq!(successes(0), 4);
    assert_eq!(successes(3), 4, "ground-truth labels at ×4/×2 replay as well as the recording");
    assert!(successes(1) < 4, "uniform ×4 breaks a precise task");
    let speedup = |i: usize| plans[i]["speedup"].as_f64().unwrap();
    assert!((speedup(0) - 1.0).abs() < 0.01 && speedup(1) > 3.9 && (2.0..4.0).contains(&speedup(3)));
    assert_eq!(plans[3]["frame_accuracy"], 1.0);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| ground truth | 4/4 |"), "{md}");
    // The resampled dataset and the label files are there for the trainer and the editor.
    assert!(out.join("resampled_sail").is_dir());
    assert!(out.join("labels/sail/tower-transfer-0000.labels.json").is_file());
}

#[test]
fn with_an_endpoint_the_vlm_labels_get_a_lane_and_a_replay() {
    let server = volt_tests::standin::StandIn::start("Qwen/Qwen3-VL-8B-Instruct-FP8");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let run = volt(&[
        "demo",
        "--no-serve",
        "--out",
        out.to_str().unwrap(),
        "--endpoint",
        &server.url,
        "--model",
        "Qwen/Qwen3-VL-8B-Instruct-FP8",
    ]);
    assert!(run.status.success(), "{}\n{}", stdout(&run), volt_tests::stderr(&run));
    assert_eq!(server.requests().len(), 4, "one request per bundled episode");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let names: Vec<&str> = report["plans"].as_array().unwrap().iter().map(|p| p["plan"].as_str().unwrap()).collect();
    assert_eq!(names, ["as recorded (×1)", "Demo-D uniform ×4", "volt", "sail", "ground truth"]);
    let labels = std::fs::read_to_string(out.join("labels/volt/push-cup-0000.labels.json")).unwrap();
    assert!(labels.contains("Qwen/Qwen3-VL-8B-Instruct-FP8"), "{labels}");
}

#[test]
fn demospeedup_gets_a_lane_from_a_proxy_policy_trained_on_the_demos() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let run = volt(&["demo", "--no-serve", "--out", out.to_str().unwrap(), "--demospeedup-steps", "20"]);
    let printed = stdout(&run);
    assert!(run.status.success(), "{printed}\n{}", volt_tests::stderr(&run));
    for command in ["$ volt train ", "$ volt export ", "--method demospeedup --policy "] {
        assert!(printed.contains(command), "{command} missing from:\n{printed}");
    }
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let plans = report["plans"].as_array().unwrap();
    let names: Vec<&str> = plans.iter().map(|p| p["plan"].as_str().unwrap()).collect();
    assert_eq!(names, ["as recorded (×1)", "Demo-D uniform ×4", "sail", "demospeedup", "ground truth"]);
    assert!(plans[3]["frame_accuracy"].as_f64().is_some_and(|a| (0.0..=1.0).contains(&a)));
    let labels = std::fs::read_to_string(out.join("labels/demospeedup/push-cup-0000.labels.json")).unwrap();
    assert!(labels.contains("proxy_policy"), "{labels}");
    assert!(out.join("proxy/policy.onnx").is_file());
}
