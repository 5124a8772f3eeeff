//! `volt label --method volt --endpoint …` against the stand-in vLLM server (volt_tests::standin):
//! labels, retries, re-asks, saved replies, resume, and the errors a user sees.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

use serde_json::Value;
use volt_core::labels::schema::Labels;
use volt_tests::standin::{default_answer, Behavior, StandIn};
use volt_tests::{repo, stderr, stdout, volt};

const MODEL: &str = "Qwen/Qwen3-VL-32B-Instruct-FP8";

fn dataset() -> PathBuf {
    repo().join("tests/fixtures/datasets/lerobot_v30")
}

fn label(url: &str, out: &Path, extra: &[&str]) -> Output {
    let (data, out) = (dataset(), out.to_path_buf());
    let mut args =
        vec!["label", data.to_str().unwrap(), "--method", "volt", "--endpoint", url, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    volt(&args)
}

fn read_labels(out: &Path, id: &str) -> Labels {
    Labels::from_json(&std::fs::read_to_string(out.join(format!("{id}.labels.json"))).unwrap()).unwrap().labels
}

fn run_log(out: &Path) -> Vec<Value> {
    std::fs::read_to_string(out.join("volt-run.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn labels_every_episode_and_a_rerun_sends_nothing() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &[]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stdout(&output).contains("labelled        2"), "{}", stdout(&output));
    let labels = read_labels(&out, "episode_000000");
    assert_eq!(labels.provenance.labeller, "volt");
    assert_eq!(labels.provenance.model.as_deref(), Some(MODEL));
    assert_eq!(labels.frame_count, 40);
    assert_eq!(labels.segments.last().unwrap().kind, volt_core::labels::schema::SegmentKind::MaintainSpeed);
    assert_eq!(server.requests().len(), 2);
    let body = &server.requests()[0];
    assert_eq!(body["seed"], 3047);
    assert_eq!(body["top_k"], 20);
    assert!(out.join("replies/episode_000000.json").is_file());
    assert_eq!(run_log(&out).len(), 2);

    let again = label(&server.url, &out, &[]);
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
    assert!(stdout(&again).contains("done before     2"), "{}", stdout(&again));
    assert_eq!(server.requests().len(), 2, "nothing is sent again");
}

/// Labels made with another prompt are not taken for this prompt's: the request key hashes the
/// whole body, so a rerun with the paper's prompt over labels of our earlier wording asks again,
/// and each label file's provenance names the prompt and its hash.
#[test]
fn labels_of_another_prompt_are_asked_for_again() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let ours = label(&server.url, &out, &["--prompt", "volt-rs"]);
    assert_eq!(ours.status.code(), Some(0), "{}", stderr(&ours));
    let before = read_labels(&out, "episode_000000").provenance;
    assert_eq!(server.requests().len(), 2);
    assert!(server.requests()[0]["messages"][0]["content"].as_str().unwrap().starts_with("You segment videos"));

    let paper = label(&server.url, &out, &[]);
    assert_eq!(paper.status.code(), Some(0), "{}", stderr(&paper));
    assert!(stdout(&paper).contains("labelled        2"), "{}", stdout(&paper));
    assert_eq!(server.requests().len(), 4, "both episodes asked again");
    let system = server.requests()[2]["messages"][0]["content"].as_str().unwrap().to_string();
    assert!(system.starts_with("You are a helpful assistant that generates labels"), "{system}");
    let after = read_labels(&out, "episode_000000").provenance;
    assert!(after.prompt_hash.is_some() && after.prompt_hash != before.prompt_hash);
    assert_eq!(after.parameters["prompt"], "paper");
    assert_eq!(before.parameters["prompt"], "volt-rs");
}

#[test]
fn retries_errors_and_reasks_bad_replies() {
    let server = StandIn::start(MODEL);
    server.script("pick up the cube", vec![Behavior::Status(500, "{}".into()), Behavior::TooMany(0), Behavior::Drop]);
    server.script("push the cup", vec![Behavior::Reply("I think the robot moves.".into())]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--retries", "4"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let log = run_log(&out);
    let first = log.iter().find(|l| l["episode"] == "episode_000000").unwrap();
    assert_eq!(first["attempts"], 4, "500, 429 and a dropped connection, then an answer");
    let second = log.iter().find(|l| l["episode"] == "episode_000001").unwrap();
    assert_eq!(second["reasked"], true);
    // The re-ask continues the conversation with the parser's message.
    let reask = server
        .requests()
        .into_iter()
        .find(|b| StandIn::user_text(b).starts_with("Your answer could not be used"))
        .unwrap();
    let messages = reask["messages"].as_array().unwrap();
    assert_eq!(messages[messages.len() - 2]["content"], "I think the robot moves.");
    assert!(out.join("episode_000001.labels.json").is_file());
}

#[test]
fn a_reply_that_stays_bad_is_a_failure_and_the_others_are_kept() {
    let server = StandIn::start(MODEL);
    server.script("push the cup", vec![Behavior::Reply("no".into()), Behavior::Reply("still no".into())]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &[]);
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    assert!(stderr(&output).contains("episode episode_000001"), "{}", stderr(&output));
    assert!(out.join("episode_000000.labels.json").is_file());
    assert!(!out.join("episode_000001.labels.json").exists());
    assert!(!out.join("volt-label.json").exists(), "no report while an episode is unlabelled");
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replies/episode_000001.json")).unwrap()).unwrap();
    assert_eq!(saved["raw_reply"], "still no");
    // A rerun asks again only for the failed episode.
    let before = server.requests().len();
    let again = label(&server.url, &out, &[]);
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
    assert_eq!(server.requests().len(), before + 1);
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("volt-label.json")).unwrap()).unwrap();
    let episodes: Vec<&str> =
        report["episodes"].as_array().unwrap().iter().map(|e| e["episode"].as_str().unwrap()).collect();
    assert_eq!(episodes, ["episode_000000", "episode_000001"], "the report covers both runs' episodes");
    assert_eq!(report["episodes"][1]["file"], "episode_000001.labels.json");
}

#[test]
fn a_saved_reply_is_used_without_asking_again() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    assert_eq!(label(&server.url, &out, &[]).status.code(), Some(0));
    // As if the run was killed after the reply arrived but before the labels were written.
    std::fs::remove_file(out.join("episode_000001.labels.json")).unwrap();
    let before = server.requests().len();
    let output = label(&server.url, &out, &[]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stdout(&output).contains("1 from saved replies"), "{}", stdout(&output));
    assert_eq!(server.requests().len(), before);
    assert!(out.join("episode_000001.labels.json").is_file());
}

#[test]
fn a_slow_answer_times_out_and_is_retried() {
    let server = StandIn::start(MODEL);
    let answer = default_answer("Video: 00:00.00 - 00:02.00");
    server.script("pick up the cube", vec![Behavior::Slow(Duration::from_secs(3), answer)]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--timeout", "1"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let log = run_log(&out);
    assert_eq!(log.iter().find(|l| l["episode"] == "episode_000000").unwrap()["attempts"], 2);
}

#[test]
fn a_server_that_is_down_or_serves_another_model_stops_the_run_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let down = label("http://127.0.0.1:9", &out, &[]);
    assert_eq!(down.status.code(), Some(2));
    assert!(stderr(&down).contains("does not answer") && stderr(&down).contains("vllm serve"), "{}", stderr(&down));
    assert!(!out.exists());
    let server = StandIn::start("Qwen/Qwen3-VL-8B-Instruct-FP8");
    let wrong = label(&server.url, &out, &[]);
    assert_eq!(wrong.status.code(), Some(2));
    assert!(
        stderr(&wrong).contains("Qwen3-VL-8B-Instruct-FP8") && stderr(&wrong).contains("--model"),
        "{}",
        stderr(&wrong)
    );
    assert!(server.requests().is_empty());
}

#[test]
fn the_video_can_go_as_an_mp4() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--video", "mp4", "--camera", "wrist"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let body = &server.requests()[0];
    let user = body["messages"].as_array().unwrap().last().unwrap();
    assert!(user["content"][0]["video_url"]["url"].as_str().unwrap().starts_with("data:video/mp4;base64,AAAA"));
    assert_eq!(body["mm_processor_kwargs"]["fps"], 2.0);
    assert_eq!(read_labels(&out, "episode_000000").provenance.parameters["camera"], "wrist");
}

#[test]
fn task_texts_can_come_from_a_file() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let tasks = dir.path().join("tasks.json");
    std::fs::write(&tasks, r#"{"episode_000001": "stack the red block on the blue one"}"#).unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--tasks", tasks.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let texts: Vec<String> = server.requests().iter().map(StandIn::user_text).collect();
    assert!(texts.iter().any(|t| t.contains("stack the red block on the blue one")), "{texts:?}");
    assert!(texts.iter().any(|t| t.contains("pick up the cube")), "the dataset's own task for the other episode");
    std::fs::write(&tasks, "not json").unwrap();
    let bad = label(&server.url, &dir.path().join("x"), &["--tasks", tasks.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("tasks.json") && stderr(&bad).contains("episode id"), "{}", stderr(&bad));
}

/// A body with its video data URLs masked (decoded pixels may differ between ffmpeg builds).
fn masked(mut body: Value) -> Value {
    for message in body["messages"].as_array_mut().unwrap() {
        for part in message["content"].as_array_mut().into_iter().flatten() {
            if let Some(url) = part.pointer_mut("/video_url/url") {
                let kind = url.as_str().unwrap().split(',').next().unwrap().to_string();
                *url = Value::String(format!("{kind},<data>"));
            }
        }
    }
    body
}

#[test]
fn the_request_body_is_the_one_vllm_validated() {
    // tests/fixtures/vlm/check_requests_with_vllm.py validated this body with vLLM's own
    // ChatCompletionRequest (result in vllm_request_check.json).
    let dir = tempfile::tempdir().unwrap();
    let batch = dir.path().join("requests.jsonl");
    let output =
        volt(&["label", dataset().to_str().unwrap(), "--method", "volt", "--write-batch", batch.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let first: Value = serde_json::from_str(std::fs::read_to_string(&batch).unwrap().lines().next().unwrap()).unwrap();
    let recorded: Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join("tests/fixtures/vlm/request_body.json")).unwrap())
            .unwrap();
    assert_eq!(masked(first["body"].clone()), masked(recorded));
}

#[test]
fn long_episodes_go_in_overlapping_chunks_and_come_back_merged() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    // 40 frames in chunks of 16 sharing 4: 0-15, 12-27, 24-39; 30 frames: 0-15, 12-27, 24-29.
    let output = label(&server.url, &out, &["--chunk-frames", "16", "--chunk-overlap", "4"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert_eq!(server.requests().len(), 6);
    let lengths: Vec<String> =
        server.requests().iter().map(|b| StandIn::user_text(b).split(" - ").nth(1).unwrap()[..8].to_string()).collect();
    assert!(lengths.iter().all(|l| l == "00:00.80" || l == "00:00.30"), "{lengths:?}");
    for (id, frames) in [("episode_000000", 40), ("episode_000001", 30)] {
        let labels = read_labels(&out, id);
        assert_eq!(labels.frame_count, frames);
        assert_eq!(labels.provenance.parameters["chunks"].as_array().unwrap().len(), 3);
        let check = volt(&["labels", "check", out.join(format!("{id}.labels.json")).to_str().unwrap()]);
        assert_eq!(check.status.code(), Some(0), "{}", stderr(&check));
        // Each chunk's answer ends maintain-speed and starts speed-up: the merge keeps both.
        assert!(labels.segments.len() >= 3, "{:?}", labels.segments);
    }
    assert!(out.join("replies/episode_000000@chunk2.json").is_file());
    // A rerun with the same chunking sends nothing; another chunking asks again.
    assert_eq!(label(&server.url, &out, &["--chunk-frames", "16", "--chunk-overlap", "4"]).status.code(), Some(0));
    assert_eq!(server.requests().len(), 6);

    // Batches split the same way, with one custom id per chunk.
    let batch = dir.path().join("requests.jsonl");
    let data = dataset();
    let args = ["label", data.to_str().unwrap(), "--method", "volt", "--chunk-frames", "16", "--chunk-overlap", "4"];
    let written = volt(&[&args[..], &["--write-batch", batch.to_str().unwrap()]].concat());
    assert_eq!(written.status.code(), Some(0), "{}", stderr(&written));
    let ids: Vec<String> = std::fs::read_to_string(&batch)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["custom_id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(ids[..3], ["episode_000000@chunk0", "episode_000000@chunk1", "episode_000000@chunk2"]);
    let results: String = std::fs::read_to_string(&batch)
        .unwrap()
        .lines()
        .map(|l| {
            let request: Value = serde_json::from_str(l).unwrap();
            let answer = default_answer(&StandIn::user_text(&request["body"]));
            let line = serde_json::json!({"custom_id": request["custom_id"], "error": null, "response": {"status_code": 200,
                "body": {"model": MODEL, "choices": [{"index": 0, "message": {"role": "assistant", "content": answer}, "finish_reason": "stop"}]}}});
            format!("{line}\n")
        })
        .collect();
    let results_path = dir.path().join("results.jsonl");
    std::fs::write(&results_path, results).unwrap();
    let manifest = format!("{}.manifest.json", batch.display());
    let from_batch = dir.path().join("from_batch");
    let read = volt(
        &[
            &args[..],
            &[
                "--read-batch",
                results_path.to_str().unwrap(),
                "--manifest",
                &manifest,
                "--out",
                from_batch.to_str().unwrap(),
            ],
        ]
        .concat(),
    );
    assert_eq!(read.status.code(), Some(0), "{}", stderr(&read));
    assert_eq!(read_labels(&from_batch, "episode_000000").segments, read_labels(&out, "episode_000000").segments);
}

#[test]
fn cameras_can_be_tiled_and_an_episode_without_the_camera_fails_alone() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--camera", "front,wrist"]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let url = server.requests()[0]["messages"].as_array().unwrap().last().unwrap()["content"][0]["video_url"]["url"]
        .as_str()
        .unwrap()
        .to_string();
    use base64::Engine;
    let first = base64::engine::general_purpose::STANDARD
        .decode(url.trim_start_matches("data:video/jpeg;base64,").split(',').next().unwrap())
        .unwrap();
    let image = image::load_from_memory(&first).unwrap();
    assert_eq!((image.width(), image.height()), (192, 64), "two 96×64 cameras side by side");

    // Two recordings with different cameras: only the one with cam_high can be labelled.
    let data = dir.path().join("mixed");
    std::fs::create_dir(&data).unwrap();
    for name in ["ros2_fr3.mcap", "foxglove_json.mcap"] {
        std::fs::copy(repo().join("tests/fixtures/datasets").join(name), data.join(name)).unwrap();
    }
    let out = dir.path().join("mixed_labels");
    let args = ["label", data.to_str().unwrap(), "--method", "volt", "--endpoint", &server.url, "--camera", "cam_high"];
    let output = volt(&[&args[..], &["--task", "pick up the cube", "--out", out.to_str().unwrap()]].concat());
    assert_eq!(output.status.code(), Some(1), "{}", stderr(&output));
    assert!(stderr(&output).contains("foxglove_json: has no camera cam_high"), "{}", stderr(&output));
    assert!(out.join("ros2_fr3.labels.json").is_file());
}

#[test]
fn examples_can_carry_their_own_videos() {
    let server = StandIn::start(MODEL);
    let dir = tempfile::tempdir().unwrap();
    let prompts = dir.path().join("prompts");
    std::fs::create_dir_all(prompts.join("examples")).unwrap();
    for name in ["system.md", "user.md"] {
        std::fs::copy(repo().join("prompts").join(name), prompts.join(name)).unwrap();
    }
    let mut example: Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join("prompts/examples/drawer.json")).unwrap()).unwrap();
    example["video"] = Value::from("drawer.mp4");
    std::fs::write(prompts.join("examples/drawer.json"), example.to_string()).unwrap();
    let video =
        repo().join("tests/fixtures/datasets/lerobot_v21/videos/chunk-000/observation.images.front/episode_000000.mp4");
    std::fs::copy(video, prompts.join("examples/drawer.mp4")).unwrap();
    let out = dir.path().join("labels");
    let output = label(&server.url, &out, &["--examples", "video", "--prompts", prompts.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    let messages = server.requests()[0]["messages"].as_array().unwrap().clone();
    assert_eq!(messages.len(), 4, "system, example user + assistant, user");
    assert!(messages[1]["content"][0]["video_url"]["url"].as_str().unwrap().starts_with("data:video/mp4;base64,"));
    assert!(messages[1]["content"][1]["text"].as_str().unwrap().contains("drawer"));

    // Examples without videos: --examples video says what to do; by default they go as text.
    std::fs::copy(repo().join("prompts/examples/drawer.json"), prompts.join("examples/drawer.json")).unwrap();
    let prompts_arg = prompts.to_str().unwrap();
    let none = label(&server.url, &dir.path().join("x"), &["--examples", "video", "--prompts", prompts_arg]);
    assert_eq!(none.status.code(), Some(2));
    assert!(stderr(&none).contains("--prompts DIR"), "{}", stderr(&none));
    let asked = server.requests().len();
    let text = label(&server.url, &dir.path().join("y"), &["--prompts", prompts_arg]);
    assert_eq!(text.status.code(), Some(0), "{}", stderr(&text));
    assert!(server.requests()[asked]["messages"][1]["content"].is_string(), "a text turn");

    // The bundled examples: the simulated demos go with their videos by default.
    let asked = server.requests().len();
    let bundled = label(&server.url, &dir.path().join("z"), &[]);
    assert_eq!(bundled.status.code(), Some(0), "{}", stderr(&bundled));
    let messages = server.requests()[asked]["messages"].as_array().unwrap().clone();
    let with_video = messages
        .iter()
        .filter(|m| {
            m["role"] == "user"
                && m["content"][0]["video_url"]["url"].as_str().is_some_and(|u| u.starts_with("data:video/mp4"))
        })
        .count();
    assert_eq!(with_video, 4, "the four simulated demos' videos");
}

#[test]
fn a_killed_run_resumes_where_it_stopped() {
    let server = StandIn::start(MODEL);
    let answer = default_answer("Video: 00:00.00 - 00:01.50");
    server.script("push the cup", vec![Behavior::Slow(Duration::from_secs(30), answer)]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels");
    let data = dataset();
    let mut child = std::process::Command::new(volt_tests::volt_binary())
        .args([
            "label",
            data.to_str().unwrap(),
            "--method",
            "volt",
            "--endpoint",
            &server.url,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = out.join("episode_000000.labels.json");
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while !first.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(first.exists(), "the first episode was written before the kill");
    assert!(!out.join("episode_000001.labels.json").exists());
    let sent = server.requests().len();
    let output = label(&server.url, &out, &[]);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    assert!(stdout(&output).contains("done before     1"), "{}", stdout(&output));
    assert_eq!(server.requests().len(), sent + 1, "only the unfinished episode is asked again");
    assert!(out.join("episode_000001.labels.json").exists());
}
