//! The diffusion policy through the `volt` binary: `volt train` on the bundled simulated
//! demos (state + object poses, and the camera path), `volt export --check` comparing ONNX
//! Runtime with the burn model over every DDIM step of a chunk, training in slices that
//! resume exactly, `volt deploy` on the simulated and the fake arm with its safety stops, and
//! the bad inputs.

use std::path::Path;

use volt_tests::{stderr, stdout, volt};

const DEMOS: &str = "assets/demos/sim";

/// `volt train` of the bundled demos into `out` with the cpu preset and batches of 16.
fn train_output(out: &Path, extra: &[&str]) -> std::process::Output {
    let args = [
        &["train", DEMOS, "--out", out.to_str().unwrap(), "--preset", "cpu", "--batch-size", "16", "--quiet"][..],
        extra,
    ]
    .concat();
    volt(&args)
}

/// `train_output`, which must succeed: its standard output.
fn train(out: &Path, extra: &[&str]) -> String {
    let run = train_output(out, extra);
    assert_eq!(run.status.code(), Some(0), "{}\n{}", stdout(&run), stderr(&run));
    stdout(&run)
}

fn export_checked(run: &Path) -> String {
    let onnx = run.join("policy.onnx");
    let out = volt(&["export", run.to_str().unwrap(), "--onnx", onnx.to_str().unwrap(), "--check"]);
    assert_eq!(out.status.code(), Some(0), "{}\n{}", stdout(&out), stderr(&out));
    stdout(&out)
}

fn losses(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("loss.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let mut f = l.split(',');
            (f.next().unwrap().parse().unwrap(), f.next().unwrap().parse().unwrap())
        })
        .collect()
}

#[test]
fn a_state_policy_trains_exports_and_matches_onnx_runtime() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let printed = train(&run, &["--steps", "40", "--task", "tower-transfer", "--object-poses", "--hand-pose"]);
    assert!(printed.contains("trained 40 steps"), "{printed}");
    for file in ["run.json", "model.bpk", "loss.csv", "loss.png", "checkpoints/state.json"] {
        assert!(run.join(file).is_file(), "{file} missing");
    }
    // The last checkpoint, in a folder of its step: the only one kept.
    let checkpoints: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|name| name != "state.json")
        .collect();
    assert_eq!(checkpoints, ["step-40"]);
    // A state policy on the CPU trains on the fused engine by default.
    for file in ["model.bpk", "ema.bpk", "optimizer.fused"] {
        assert!(run.join("checkpoints/step-40").join(file).is_file(), "{file} missing");
    }
    let png = std::fs::read(run.join("loss.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let rows = losses(&run);
    assert_eq!(rows.len(), 40);
    // The noise-prediction loss of an untrained network starts near 1 and falls.
    let first: f64 = rows[..5].iter().map(|r| r.1).sum::<f64>() / 5.0;
    let last: f64 = rows[35..].iter().map(|r| r.1).sum::<f64>() / 5.0;
    assert!(first > 0.7 && last < first * 0.8, "loss {first} → {last}");
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    // Joints, gripper, the hand's position and two rotation columns, and x, y, z, yaw of the
    // three free blocks.
    assert_eq!(spec["model"]["obs_dim"], 8 + 9 + 3 * 4);
    assert_eq!(spec["obs"]["hand_pose"], true);
    assert_eq!(spec["sim_task"], "tower-transfer");
    let check = export_checked(&run);
    assert!(check.contains("within 1e-4"), "{check}");
}

#[test]
fn a_policy_of_one_observation_frame_trains_exports_and_deploys() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let task = ["--task", "push-cup", "--object-poses", "--hand-pose"];
    train(&run, &[&["--steps", "8", "--obs-horizon", "1"][..], &task].concat());
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(spec["model"]["obs_horizon"], 1);
    assert_eq!(spec["preset"]["obs_horizon"], 1);
    export_checked(&run);
    let policy = run.join("policy.onnx");
    let sim = volt(&[
        "deploy",
        "--policy",
        policy.to_str().unwrap(),
        "--robot",
        "sim",
        "--max-steps",
        "20",
        "--inference-delay-steps",
        "1",
        "--json",
    ]);
    assert_eq!(sim.status.code(), Some(0), "{}", stderr(&sim));
    let rollouts: serde_json::Value = serde_json::from_str(&stdout(&sim)).unwrap();
    assert!(rollouts[0]["report"]["plans"].as_u64().unwrap() >= 2, "{rollouts}");

    // No frames, or more than the flag takes: refused before anything is read.
    for frames in ["0", "9"] {
        let refused = train_output(&tmp.path().join("r"), &[&["--obs-horizon", frames][..], &task].concat());
        assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
        assert!(stderr(&refused).contains(&format!("--obs-horizon {frames}: give 1 to 8")), "{}", stderr(&refused));
    }
}

#[test]
fn the_image_encoder_path_exports_and_matches_onnx_runtime() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&run, &["--steps", "12", "--task", "push-cup", "--cameras", "front,wrist"]);
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(spec["model"]["image"]["cameras"], serde_json::json!(["front", "wrist"]));
    let check = export_checked(&run);
    assert!(check.contains("inputs sample, timestep, obs, images, future, future_on"), "{check}");
    assert!(check.contains("within 1e-4"), "{check}");
    assert_eq!(spec["sim_cameras"].as_array().unwrap().len(), 2, "the cameras as recorded travel with the policy");

    // The simulated arm renders its cameras for the policy each period.
    let policy = run.join("policy.onnx");
    let policy = policy.to_str().unwrap();
    let sim = volt(&["deploy", "--policy", policy, "--robot", "sim", "--max-steps", "12", "--json"]);
    assert_eq!(sim.status.code(), Some(0), "{}", stderr(&sim));
    let rollouts: serde_json::Value = serde_json::from_str(&stdout(&sim)).unwrap();
    let report = &rollouts[0]["report"];
    assert!(report["plans"].as_u64().unwrap() >= 1, "{report}");
    assert!(report["stopped"].is_null() || !report["stopped"].as_str().unwrap().contains("camera"), "{report}");
    // The fake arm has no cameras.
    let fake = volt(&["deploy", "--policy", policy, "--robot", "fake"]);
    assert_eq!(fake.status.code(), Some(2));
    assert!(stderr(&fake).contains("only the simulated arm"), "{}", stderr(&fake));
}

#[test]
fn a_cartesian_policy_acts_on_the_hand_pose_and_deploys_through_inverse_kinematics() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&run, &["--steps", "10", "--task", "pick-and-place", "--object-offsets", "--action-space", "cartesian"]);
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(spec["action_space"], "cartesian");
    // The hand's position and two rotation columns, then the gripper; the hand pose is observed.
    assert_eq!(spec["model"]["action_dim"], 9 + 1);
    assert_eq!(spec["action_columns"][0], "tcp_x_m");
    assert_eq!(spec["obs"]["hand_pose"], true);
    // Joints and gripper, the hand, cup and plate (x, y, z, yaw), then both less the hand.
    assert_eq!(spec["obs"]["object_offsets"], true);
    assert_eq!(spec["model"]["obs_dim"], 8 + 9 + 2 * 4 + 2 * 3);
    assert_eq!(spec["relative_actions"], serde_json::json!([[0, 8], [1, 9], [2, 10]]));
    let check = export_checked(&run);
    assert!(check.contains("within 1e-4"), "{check}");
    let trace = tmp.path().join("trace.csv");
    let policy = run.join("policy.onnx");
    let sim = volt(&[
        "deploy",
        "--policy",
        policy.to_str().unwrap(),
        "--robot",
        "sim",
        "--max-steps",
        "30",
        "--tracking-stop-rad",
        "10",
        "--trace",
        trace.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(sim.status.code(), Some(0), "{}", stderr(&sim));
    let rollouts: serde_json::Value = serde_json::from_str(&stdout(&sim)).unwrap();
    let report = &rollouts[0]["report"];
    assert!(report["stopped"].is_null(), "the hand targets of the trained range are in reach: {report}");
    assert!(report["plans"].as_u64().unwrap() >= 2, "{report}");
    assert_eq!(report["steps"], 30);
    // Joint targets were sent once the first plan came.
    let sent = std::fs::read_to_string(&trace).unwrap().lines().skip(1).filter(|l| !l.ends_with(",")).count();
    assert!(sent >= 20, "{sent} periods with a target");
}

#[test]
fn training_in_slices_resumes_where_it_stopped() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let sliced = tmp.path().join("sliced");
    let common = ["--steps", "16", "--task", "pick-and-place", "--seed", "3"];
    // Both engines: the burn one first, so the default (fused) run is the one checked below.
    for backend in ["burn", "fused"] {
        let common = [&common[..], &["--backend", backend]].concat();
        train(&whole, &common);
        let first = train(&sliced, &[&common[..], &["--stop-after", "7"]].concat());
        assert!(first.contains("stopped at step 7 of 16"), "{first}");
        assert!(!sliced.join("model.bpk").exists(), "an unfinished run has no final model");
        let second = train(&sliced, &[&common[..], &["--resume"]].concat());
        assert!(second.contains("resumed at 7"), "{second}");
        let (a, b) = (losses(&whole), losses(&sliced));
        assert_eq!(a.len(), 16);
        assert_eq!(b.len(), 16);
        for ((step, x), (_, y)) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "{backend}, step {step}: {x} uninterrupted, {y} resumed");
        }
    }
    // A run of one engine does not resume on the other (their optimiser states differ); by
    // default a run resumes on its own.
    train(&sliced, &[&common[..], &["--stop-after", "3", "--backend", "burn"]].concat());
    let other = train_output(&sliced, &[&common[..], &["--resume", "--backend", "fused"]].concat());
    assert_eq!(other.status.code(), Some(2));
    assert!(stderr(&other).contains("resume it with --backend burn"), "{}", stderr(&other));
    let own = train(&sliced, &[&common[..], &["--resume", "--stop-after", "1"]].concat());
    assert!(own.contains("resumed at 3"), "{own}");
    // Another preset cannot resume this run.
    let other = volt(&[
        "train",
        DEMOS,
        "--out",
        sliced.to_str().unwrap(),
        "--preset",
        "paper",
        "--task",
        "pick-and-place",
        "--cameras",
        "none",
        "--resume",
        "--quiet",
    ]);
    assert_eq!(other.status.code(), Some(2));
    assert!(stderr(&other).contains("another preset"), "{}", stderr(&other));
    // Nor another seed: its weights went with the other seed's draws.
    let reseeded = train_output(&sliced, &["--steps", "16", "--task", "pick-and-place", "--seed", "4", "--resume"]);
    assert_eq!(reseeded.status.code(), Some(2));
    assert!(stderr(&reseeded).contains("another seed"), "{}", stderr(&reseeded));
    // A run started afresh in a finished run's folder leaves no final model of the old one
    // behind to be exported as its own.
    assert!(whole.join("model.bpk").exists());
    train(&whole, &[&common[..], &["--stop-after", "2"]].concat());
    assert!(!whole.join("model.bpk").exists(), "the earlier run's final model was left in place");
    assert_eq!(losses(&whole).len(), 2);
}

#[test]
fn deploy_runs_the_policy_on_the_simulated_and_the_fake_arm_with_its_safety_stops() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&run, &["--steps", "10", "--task", "pick-and-place", "--object-poses", "--hand-pose"]);
    export_checked(&run);
    let policy = run.join("policy.onnx");
    let policy = policy.to_str().unwrap();

    // Simulated demos record commands: the policy learns them.
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(spec["actions"], "commanded");

    // The simulated arm: one judged rollout per seed, every period traced.
    let trace = tmp.path().join("trace.csv");
    let sim = volt(&[
        "deploy",
        "--policy",
        policy,
        "--robot",
        "sim",
        "--seeds",
        "0..2",
        "--max-steps",
        "40",
        "--trace",
        trace.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(sim.status.code(), Some(0), "{}", stderr(&sim));
    let rollouts: serde_json::Value = serde_json::from_str(&stdout(&sim)).unwrap();
    assert_eq!(rollouts.as_array().unwrap().len(), 2);
    assert!(rollouts[0]["report"]["plans"].as_u64().unwrap() >= 1);
    assert_eq!(rollouts[0]["success"], false, "ten training steps do not make a policy");
    // Why, in a few words the bench counts: the task's finding at the end, or the safety stop.
    let failure = rollouts[0]["failure"].as_str().unwrap();
    assert!(
        ["tipped", "not on the plate", "not released", "spilled", "tracking-error stop"].contains(&failure),
        "{failure}"
    );
    let trace = std::fs::read_to_string(&trace).unwrap();
    let steps: u64 = rollouts.as_array().unwrap().iter().map(|r| r["report"]["steps"].as_u64().unwrap()).sum();
    assert_eq!(trace.lines().count() as u64, 1 + steps, "a header and one row per period");
    assert!(trace.starts_with("seed,step,time_s,q1_rad,") && trace.lines().nth(1).unwrap().starts_with("0,0,"));

    // Recorded: each rollout as an MCAP recording the editor opens like a demo, beside the
    // scripted demo of its scene; the rollouts themselves are those of the run without it.
    let recordings = tmp.path().join("recordings");
    // (A fixed inference delay: the measured one follows the machine's load.)
    let sim_args = ["deploy", "--policy", policy, "--robot", "sim", "--seeds", "0..2", "--max-steps", "40", "--json"];
    let fixed = [&sim_args[..], &["--inference-delay-steps", "1"]].concat();
    let plain = volt(&fixed);
    assert_eq!(plain.status.code(), Some(0), "{}", stderr(&plain));
    let rollouts: serde_json::Value = serde_json::from_str(&stdout(&plain)).unwrap();
    let recorded = volt(&[&fixed[..], &["--record", recordings.to_str().unwrap()]].concat());
    assert_eq!(recorded.status.code(), Some(0), "{}", stderr(&recorded));
    let again: serde_json::Value = serde_json::from_str(&stdout(&recorded)).unwrap();
    let options = volt_datasets::mcap_read::ReadOptions {
        rate_hz: Some(20.0),
        time_base: volt_datasets::mcap_read::TimeBase::Log,
        overrides: Default::default(),
    };
    for (k, (first, second)) in rollouts.as_array().unwrap().iter().zip(again.as_array().unwrap()).enumerate() {
        for field in ["success", "failure", "detail", "completion_time_s"] {
            assert_eq!(first[field], second[field], "rollout {k}: {field}");
        }
        for field in ["steps", "plans", "guided_plans", "max_tracking_error_rad"] {
            assert_eq!(first["report"][field], second["report"][field], "rollout {k}: {field}");
        }
        let rollout =
            volt_datasets::mcap_read::read(&recordings.join(format!("pick-and-place-{k}-rollout.mcap")), &options)
                .unwrap();
        let episode = &rollout.episodes[0].episode;
        let steps = first["report"]["steps"].as_u64().unwrap() as usize;
        assert_eq!(episode.frame_count(), steps + 1, "the first observation, then one frame per period");
        assert!(episode.commanded.is_some());
        assert_eq!(episode.cameras.len(), 2);
        assert!(episode.cameras.iter().all(|c| c.frames.len() == steps + 1));
        let record: serde_json::Value = serde_json::from_str(&rollout.metadata["volt"]["rollout"]).unwrap();
        assert_eq!(record["seed"], k as u64);
        assert_eq!(record["success"], false);
        assert_eq!(record["failure"], first["failure"]);
        let chunks = record["chunks"].as_array().unwrap();
        let report = &first["report"];
        assert_eq!(chunks.len() as u64, report["plans"].as_u64().unwrap() - report["refused_plans"].as_u64().unwrap());
        assert!(chunks.iter().all(|c| c["accepted_at_step"].as_u64() >= c["observed_at_step"].as_u64()));
        let guided = chunks.iter().filter(|c| c["guided"] == true).count() as u64;
        assert!(guided <= report["guided_plans"].as_u64().unwrap());
        let demo = volt_datasets::mcap_read::read(
            &recordings.join(format!("pick-and-place-{k}-scripted-demo.mcap")),
            &options,
        )
        .unwrap();
        assert!(demo.episodes[0].episode.frame_count() > steps, "the demonstrator does the whole task");
        assert!(demo.metadata["volt"]["sim"].contains(&format!("\"seed\":{k}")));
    }
    // A demo directory: the editor replays each recording in its scene from sim.json.
    let dir = volt_datasets::sim_dir::read_demo_dir(&recordings).unwrap();
    let ids: Vec<&str> = dir.episodes.iter().map(|(e, _)| e.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "pick-and-place-0-rollout",
            "pick-and-place-0-scripted-demo",
            "pick-and-place-1-rollout",
            "pick-and-place-1-scripted-demo"
        ]
    );
    assert!(dir.episodes.iter().all(|(e, layout)| e.id.contains(&format!("-{}-", layout.seed))));
    // A folder that is not an earlier recording is never replaced.
    let data = tmp.path().join("data");
    std::fs::create_dir(&data).unwrap();
    std::fs::write(data.join("notes.txt"), "mine").unwrap();
    let refused = volt(&[&fixed[..], &["--record", data.to_str().unwrap()]].concat());
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(stderr(&refused).contains("is not a recording"), "{}", stderr(&refused));
    assert!(data.join("notes.txt").is_file());
    // Only the simulated arm is recorded.
    let fake = volt(&["deploy", "--policy", policy, "--robot", "fake", "--record", recordings.to_str().unwrap()]);
    assert_eq!(fake.status.code(), Some(2));
    assert!(stderr(&fake).contains("only simulated rollouts"), "{}", stderr(&fake));

    // The fake arm: chunks keep coming on the wall clock.
    let fake = volt(&[
        "deploy",
        "--policy",
        policy,
        "--robot",
        "fake",
        "--max-steps",
        "30",
        "--tracking-stop-rad",
        "10",
        "--json",
    ]);
    assert_eq!(fake.status.code(), Some(0), "{}", stderr(&fake));
    let report: serde_json::Value = serde_json::from_str(&stdout(&fake)).unwrap();
    assert_eq!(report["steps"], 30);
    assert!(report["plans"].as_u64().unwrap() >= 2);
    assert!(report["stopped"].is_null());

    // A blocked joint: the tracking error grows until the stop holds the arm.
    let stuck = volt(&[
        "deploy",
        "--policy",
        policy,
        "--robot",
        "fake",
        "--max-steps",
        "60",
        "--stuck-after",
        "3",
        "--tracking-stop-rad",
        "0.01",
    ]);
    assert_eq!(stuck.status.code(), Some(3), "{}", stdout(&stuck));
    assert!(stdout(&stuck).contains("tracking error"), "{}", stdout(&stuck));

    // The link goes down: reported, not a panic.
    let down = volt(&[
        "deploy",
        "--policy",
        policy,
        "--robot",
        "fake",
        "--max-steps",
        "40",
        "--unreachable-after",
        "5",
        "--tracking-stop-rad",
        "10",
    ]);
    assert_eq!(down.status.code(), Some(3));
    assert!(stdout(&down).contains("cannot be reached"), "{}", stdout(&down));

    // The real arm needs a driver this build does not have.
    let franka = volt(&["deploy", "--policy", policy, "--robot", "franka://172.16.0.2"]);
    assert_eq!(franka.status.code(), Some(2));
    assert!(stderr(&franka).contains("Franka driver"), "{}", stderr(&franka));
}

#[test]
fn bad_policy_files_and_runs_are_refused_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let corrupt = tmp.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"not a protobuf at all").unwrap();
    let out = volt(&["deploy", "--policy", corrupt.to_str().unwrap(), "--robot", "fake"]);
    assert_eq!(out.status.code(), Some(2));
    let message = stderr(&out);
    assert!(message.contains("corrupt.onnx") && message.contains("is not a policy ONNX Runtime can load"), "{message}");

    let missing_run = volt(&["export", tmp.path().to_str().unwrap(), "--onnx", "x.onnx"]);
    assert_eq!(missing_run.status.code(), Some(2));
    assert!(stderr(&missing_run).contains("has no run.json"), "{}", stderr(&missing_run));

    let mixed =
        volt(&["train", DEMOS, "--out", tmp.path().join("r").to_str().unwrap(), "--preset", "cpu", "--object-poses"]);
    assert_eq!(mixed.status.code(), Some(2));
    assert!(stderr(&mixed).contains("mixes tasks"), "{}", stderr(&mixed));

    let camera = volt(&["train", DEMOS, "--out", tmp.path().join("r").to_str().unwrap(), "--cameras", "top"]);
    assert_eq!(camera.status.code(), Some(2));
    assert!(stderr(&camera).contains("no camera \"top\""), "{}", stderr(&camera));
}

#[test]
fn a_normal_speed_policy_is_demospeedups_proxy() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    train(&run, &["--steps", "8"]);
    export_checked(&run);
    let labels = tmp.path().join("labels");
    let out = volt(&[
        "label",
        DEMOS,
        "--method",
        "demospeedup",
        "--policy",
        run.join("policy.onnx").to_str().unwrap(),
        "--samples-per-step",
        "4",
        "--query-every",
        "8",
        "--out",
        labels.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let file = labels.join("tower-transfer-0000.labels.json");
    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(written["provenance"]["labeller"], "demospeedup", "{written}");
    assert!(written["provenance"]["parameters"]["proxy_policy"].as_str().unwrap().ends_with("policy.onnx"));
    let check = volt(&["labels", "check", file.to_str().unwrap()]);
    assert_eq!(check.status.code(), Some(0), "{}", stderr(&check));
}

#[test]
fn the_policy_comparison_runs_every_row_and_says_when_it_is_not_meaningful() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let cells = tmp.path().join("cells");
    // Two demos, one seed, one rollout (and one validation scene), four optimiser steps: every
    // row, quickly.
    let bench = |rows: &[&str]| {
        let mut args = vec!["bench", "policies", "--tasks", "push-cup", "--demos", "2", "--seeds", "1"];
        args.extend(["--rollouts", "1", "--validation-rollouts", "1", "--steps", "4", "--max-steps", "20"]);
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(["--cells", cells.to_str().unwrap()]);
        args.extend(rows);
        volt(&args)
    };
    let report_rows = || -> Vec<String> {
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
        report["tasks"][0]["rows"].as_array().unwrap().iter().map(|r| r["row"].as_str().unwrap().to_string()).collect()
    };
    // Without ONNX Runtime no rollout could run: refused before any demo is recorded.
    let missing = bench(&["--onnxruntime", "/no/such/libonnxruntime.so"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(stderr(&missing).contains("/no/such/libonnxruntime.so"), "{}", stderr(&missing));
    assert!(!out.join("push-cup").exists(), "nothing is made before the check");
    // Nor could any policy train on a device this volt was built without.
    let no_gpu = bench(&["--device", "cuda"]);
    assert_eq!(no_gpu.status.code(), Some(2));
    assert!(stderr(&no_gpu).contains("--features cuda"), "{}", stderr(&no_gpu));
    assert!(!out.join("push-cup").exists(), "nothing is made before the check");
    let run = bench(&[]);
    let printed = stdout(&run);
    assert_eq!(run.status.code(), Some(0), "{printed}\n{}", stderr(&run));
    for command in [
        "$ volt sim demos ",
        "$ volt label ",
        "$ volt train ",
        "--device cpu",
        "$ volt export ",
        "$ volt deploy ",
        "--method demospeedup",
    ] {
        assert!(printed.contains(command), "{command} missing");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let task = &report["tasks"][0];
    let rows = report_rows();
    assert_eq!(rows[..4], ["Normal Speed", "Demo-D ×2", "Demo-D ×4", "SAIL"]);
    assert!(
        rows.iter().any(|r| r == "DemoSpeedup")
            && rows.iter().any(|r| r == "Action-D ×4")
            && rows.iter().any(|r| r == "Action-D ×2 (a₁, a₁₊ₙ, …)")
            && rows.iter().any(|r| r == "VOLT ×4 (speed-up only)")
            && rows.iter().any(|r| r.starts_with("VOLT xLarge"))
    );
    assert!(printed.contains("--action-d 2 --action-d-start current"), "{printed}");
    // By default EAG's weight is chosen per policy on its validation scenes, 0.5 against 0 (with
    // nothing succeeding, the first listed).
    assert!(
        printed.contains("SAIL (seed 0) on the validation scenes: σ 2 w 0.5 0/1, σ 2 w 0 0/1; evaluated at σ 2 w 0.5"),
        "{printed}"
    );
    // The tuned row validates a policy per candidate rate, the first of them the ground-truth
    // row's (trained once), and with nothing succeeding is evaluated with it.
    assert!(
        printed.contains("VOLT (rates tuned in closed loop) (seed 0) on the validation scenes: ×4/×2 at σ 2 w 0.5 0/1")
            && printed.contains("; evaluated at ×4/×2 σ 2 w 0.5"),
        "{printed}"
    );
    let trained_gt =
        printed.lines().filter(|l| l.starts_with("$ volt train ") && l.contains("/VOLT__GT_phases_-seed0 "));
    assert_eq!(trained_gt.count(), 1, "{printed}");
    let deploys: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt deploy ")).collect();
    let distinct: std::collections::BTreeSet<&&str> = deploys.iter().collect();
    assert_eq!(distinct.len(), deploys.len(), "the rollouts both rows share run once:\n{printed}");
    let tuned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cells.join("push-cup/tuned-seed0.json")).unwrap()).unwrap();
    assert_eq!(tuned["validation"]["chosen_rates"], "speed-up=4,maintain-speed=2", "{tuned}");
    assert_eq!(tuned["training"]["resampling"][3], "speed-up=4,maintain-speed=2", "{tuned}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| ×4/×2 σ 2 w 0.5 |") && md.contains("rates tuned in closed loop"), "{md}");
    // Action-D's chunks run unguided: its rows, with one width, validate nothing.
    assert!(
        !printed
            .lines()
            .any(|l| l.starts_with("$ volt deploy ") && l.contains("--action-d") && l.contains("--seeds 20000")),
        "{printed}"
    );
    // Four optimiser steps make no policy: the report must not pass the rows off as a result.
    assert_eq!(task["meaningful"], false);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("**Not meaningful:**") && md.contains("2 demos. Each policy: 4 optimiser steps, joint targets."),
        "{md}"
    );
    assert_eq!(task["rows"][4]["frame_accuracy"], 1.0, "the ground-truth row agrees with itself");
    // Every failed rollout is counted under its cause.
    for row in task["rows"].as_array().unwrap() {
        let failed = row["rollouts"].as_u64().unwrap() - row["successes"].as_u64().unwrap();
        let counted: u64 = row["failures"].as_array().unwrap().iter().map(|f| f["rollouts"].as_u64().unwrap()).sum();
        assert_eq!(counted, failed, "{row}");
    }
    assert!(md.contains("| IoU maintain | failures |"), "{md}");
    for figure in ["push-cup.png", "push-cup-success-time.png"] {
        let png = std::fs::read(out.join(figure)).unwrap();
        assert_eq!(&png[..4], b"\x89PNG", "{figure}");
    }

    // Every (row, seed) is a committed cell holding its rollouts, the training's facts and the
    // configuration's hash.
    let cell: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cells.join("push-cup/sail-seed0.json")).unwrap()).unwrap();
    assert_eq!(cell["format"], "volt-bench-cell/1");
    assert_eq!(cell["rollouts"][0]["scene_seed"], 30000, "fresh evaluation scenes");
    assert_eq!(cell["training"]["steps"], 4);
    assert_eq!(cell["training"]["checkpoint_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(cell["training"]["policy_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(cell["config_hash"].as_str().unwrap().len(), 64);
    // Its failed evaluation rollouts are kept as recordings beside the demos of their scenes.
    let recordings = out.join("push-cup/runs/SAIL-seed0/recordings/rollouts-from30000-1x20");
    if cell["rollouts"][0]["success"] == false {
        assert!(
            recordings.join("push-cup-30000-rollout.mcap").is_file()
                && recordings.join("push-cup-30000-scripted-demo.mcap").is_file()
        );
    } else {
        assert!(!recordings.join("push-cup-30000-rollout.mcap").exists(), "a success is not recorded");
    }

    // Again with a few rows: their cells are current, so nothing is trained, labelled or run.
    let again = bench(&["--rows", "action-d2,sail,xlarge"]);
    let printed = stdout(&again);
    assert_eq!(again.status.code(), Some(0), "{printed}\n{}", stderr(&again));
    for command in ["$ volt train ", "$ volt sim demos ", "$ volt label ", "$ volt sim replay ", "$ volt deploy "] {
        assert!(!printed.contains(command), "{command} again:\n{printed}");
    }
    assert!(printed.contains("SAIL (seed 0): "), "{printed}");
    let rows = report_rows();
    assert!(rows.len() == 4 && rows[..2] == ["Normal Speed", "SAIL"] && rows[3] == "Action-D ×2", "{rows:?}");
    assert!(rows[2].starts_with("VOLT xLarge"), "{rows:?}");

    // Other chunk filters: new rollouts in their own files, the same policies.
    let filtered = bench(&["--rows", "sail", "--smooth-sigma", "1", "--blend-steps", "0", "--guidance", "0.5"]);
    let printed = stdout(&filtered);
    assert_eq!(filtered.status.code(), Some(0), "{printed}\n{}", stderr(&filtered));
    let deploys: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt deploy ")).collect();
    assert!(deploys.len() == 2 && deploys.iter().all(|d| d.contains("--smooth-sigma 1 --blend-steps 0")), "{printed}");
    assert!(!printed.contains("$ volt train "), "{printed}");
    assert!(out.join("push-cup/runs/SAIL-seed0/rollouts-from30000-1x20-sigma1-blend0.json").is_file());
    assert!(out.join("push-cup/runs/SAIL-seed0/rollouts-from30000-1x20.json").is_file());

    // Several smoothing widths: each policy runs them all on its validation scenes (those at σ 2
    // ran above), then its evaluation at the one it chose (with nothing succeeding, the first
    // listed).
    let tuned = bench(&["--rows", "sail", "--smooth-sigma", "1,2", "--guidance", "0.5"]);
    let printed = stdout(&tuned);
    assert_eq!(tuned.status.code(), Some(0), "{printed}\n{}", stderr(&tuned));
    let deploys: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt deploy ")).collect();
    let validations = deploys.iter().filter(|d| d.contains("--seeds 20000..20001")).count();
    assert!(deploys.len() == 4 && validations == 2, "{printed}");
    assert!(
        printed.contains("SAIL (seed 0) on the validation scenes: σ 1 0/1, σ 2 0/1; evaluated at σ 1"),
        "{printed}"
    );
    let sail_has_files = |files: &[&str]| {
        for file in files {
            assert!(out.join("push-cup/runs/SAIL-seed0").join(file).is_file(), "{file}");
        }
    };
    sail_has_files(&[
        "validation-1x20-sigma1-blend3.json",
        "validation-1x20-sigma2-blend3.json",
        "rollouts-from30000-1x20-sigma1-blend3.json",
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let sail = &report["tasks"][0]["rows"][1];
    assert_eq!(sail["smooth_sigma"], serde_json::json!([1.0]), "{sail}");
    assert_eq!(sail["validation"][0]["candidates"].as_array().unwrap().len(), 2, "{sail}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| failures | smoothing σ |") && md.contains("chosen from 1, 2 on 1 validation scenes"),
        "{md}"
    );

    // The weights listed the other way round: the validations of the first run are reused, the
    // first listed (0) chosen, the weight in the files' and lines' names where it is not 0.5.
    let weighted = bench(&["--rows", "sail", "--guidance", "0,0.5"]);
    let printed = stdout(&weighted);
    assert_eq!(weighted.status.code(), Some(0), "{printed}\n{}", stderr(&weighted));
    let deploys: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt deploy ")).collect();
    assert!(!deploys.iter().any(|d| d.contains("--seeds 20000..20001")), "{printed}");
    assert!(
        deploys
            .iter()
            .any(|d| d.contains("SAIL-seed0") && d.contains("--seeds 30000..30001 ") && d.contains("--guidance 0 ")),
        "{printed}"
    );
    assert!(
        printed.contains("SAIL (seed 0) on the validation scenes: σ 2 w 0 0/1, σ 2 w 0.5 0/1; evaluated at σ 2 w 0"),
        "{printed}"
    );
    sail_has_files(&[
        "validation-1x20-sigma2-blend3-w0.json",
        "validation-1x20-sigma2-blend3.json",
        "rollouts-from30000-1x20-w0.json",
    ]);
    let cell: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cells.join("push-cup/sail-seed0.json")).unwrap()).unwrap();
    assert_eq!(
        (cell["guidance"].as_f64(), cell["config"]["run"]["deploy"]["guidance"].clone()),
        (Some(0.0), serde_json::json!([0.0, 0.5]))
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| smoothing σ, EAG weight w |") && md.contains("| σ 2 w 0 |"), "{md}");

    // Labels newer than the policy trained on them: that policy is trained again from the start.
    let later = std::time::SystemTime::now() + std::time::Duration::from_secs(5);
    let sail_report = out.join("push-cup/labels/sail/volt-label.json");
    std::fs::File::options().append(true).open(&sail_report).unwrap().set_modified(later).unwrap();
    let relabelled = bench(&["--rows", "sail"]);
    let printed = stdout(&relabelled);
    assert_eq!(relabelled.status.code(), Some(0), "{printed}\n{}", stderr(&relabelled));
    let trained: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt train ")).collect();
    assert!(trained.len() == 1 && trained[0].contains("SAIL-seed0") && !trained[0].contains("--resume"), "{printed}");
    assert!(printed.contains("$ volt deploy ") && !printed.contains("$ volt label "), "{printed}");

    // The report from the cells alone: nothing runs, every row is there.
    std::fs::remove_dir_all(&out).unwrap();
    let report = bench(&["--report"]);
    let printed = stdout(&report);
    assert_eq!(report.status.code(), Some(0), "{printed}\n{}", stderr(&report));
    assert!(!printed.contains("$ volt "), "{printed}");
    let rows = report_rows();
    assert!(rows.len() == 15 && rows[0] == "Normal Speed" && rows[3] == "SAIL", "{rows:?}");
    assert_eq!(rows[4], "VLM (no cell: runs with --endpoint)", "every row of the paper, the missing ones said");
    // A cell whose totals do not match its rollouts is refused.
    let path = cells.join("push-cup/sail-seed0.json");
    let mut cell: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    cell["successes"] = serde_json::json!(cell["rollout_count"].as_u64().unwrap() + 1);
    std::fs::write(&path, cell.to_string()).unwrap();
    let refused = bench(&["--report"]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(stderr(&refused).contains("do not match its rollouts"), "{}", stderr(&refused));
}

#[test]
fn the_vlm_row_labels_the_demos_videos_through_the_endpoint() {
    const MODEL: &str = "Qwen/Qwen3-VL-8B-Instruct-FP8";
    let server = volt_tests::standin::StandIn::start(MODEL);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let cells = tmp.path().join("cells");
    let bench = || {
        let mut args = vec!["bench", "policies", "--tasks", "push-cup", "--demos", "2", "--seeds", "1"];
        args.extend(["--rollouts", "1", "--validation-rollouts", "1", "--steps", "4", "--max-steps", "20"]);
        args.extend(["--rows", "normal,vlm"]);
        args.extend(["--endpoint", &server.url, "--model", MODEL, "--out", out.to_str().unwrap()]);
        args.extend(["--cells", cells.to_str().unwrap()]);
        volt(&args)
    };
    let run = bench();
    let printed = stdout(&run);
    assert_eq!(run.status.code(), Some(0), "{printed}\n{}", stderr(&run));
    // The policies' demos have no cameras; the VLM watched a recording of the same demos with them.
    assert_eq!(server.requests().len(), 2, "one request per demo");
    let asked = serde_json::to_string(&server.requests()[0]).unwrap();
    assert!(asked.contains("data:video/jpeg;base64,"), "the request carries the demo's video");
    let cameras_of = |folder: &str| -> serde_json::Value {
        let sim: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("push-cup").join(folder).join("sim.json")).unwrap())
                .unwrap();
        sim["cameras"].clone()
    };
    assert_eq!(cameras_of("demos"), serde_json::json!([]), "the policies' demos have no cameras");
    assert_eq!(cameras_of("videos").as_array().unwrap().len(), 2, "front and wrist for the VLM");
    let trained: Vec<&str> = printed.lines().filter(|l| l.starts_with("$ volt train ")).collect();
    assert!(trained.iter().any(|t| t.contains("labels/vlm --rates speed-up=4,maintain-speed=2")), "{printed}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = report["tasks"][0]["rows"].as_array().unwrap();
    let vlm = rows.iter().find(|r| r["row"] == "VOLT (VLM)").expect("a VLM row");
    let accuracy = vlm["frame_accuracy"].as_f64().unwrap();
    // The stand-in marks only each demo's last second maintain-speed: it agrees with the ground
    // truth in part.
    assert!(accuracy > 0.0 && accuracy < 1.0, "{vlm}");

    // Again: the videos, the labels and the policies are reused, nothing is asked twice.
    let again = bench();
    let printed = stdout(&again);
    assert_eq!(again.status.code(), Some(0), "{printed}\n{}", stderr(&again));
    for command in ["$ volt sim demos ", "$ volt label ", "$ volt train "] {
        assert!(!printed.contains(command), "{command} again:\n{printed}");
    }
    assert_eq!(server.requests().len(), 2);
}
