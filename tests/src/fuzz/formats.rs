//! Every format VOLT reads, as the harness sees it: the committed fixtures a case starts from,
//! and the reader run on the mutated copy, in-process, through the same functions the `volt`
//! commands call.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use volt_app::api::Precondition;
use volt_datasets::frames::rgb_frames;
use volt_datasets::labels_input::{self, ReplyOptions};
use volt_datasets::mcap_read::{ReadOptions, TimeBase};
use volt_datasets::Dataset;
use volt_serve::catalog::Catalog;

/// One format: its fixtures (relative to the repository root; a directory is copied whole and
/// one file in it mutated) and its reader.
pub struct Format {
    pub name: &'static str,
    pub fixtures: &'static [&'static str],
    /// Reads the case (the mutated copy of a fixture): Ok with a summary, Err with the message.
    pub read: fn(&Path) -> Result<String, String>,
    /// Readers run per case, each allowed [`super::TIME_LIMIT`].
    pub readers: u32,
}

/// Where the harness keeps the fixtures it makes itself (an lz4 MCAP, a trained run's
/// run.json and ONNX file), under the work directory: set once by the worker.
pub static GENERATED: OnceLock<PathBuf> = OnceLock::new();

/// The `volt` binary, for the formats read through the command line: set once by the worker.
pub static VOLT: OnceLock<PathBuf> = OnceLock::new();

/// The formats, in report order.
pub const FORMATS: &[Format] = &[
    Format {
        name: "mcap",
        fixtures: &[
            "tests/fixtures/datasets/ros2_fr3.mcap",
            "tests/fixtures/datasets/ros2_two_episodes.mcap",
            "tests/fixtures/datasets/foxglove_json.mcap",
            "tests/fixtures/datasets/foxglove_sdk_protobuf.mcap",
            "generated/ros2_fr3_lz4.mcap",
            "assets/demos/sim/push-cup-0000.mcap",
        ],
        read: read_dataset,
        readers: 1,
    },
    Format { name: "lerobot-v3.0", fixtures: &["tests/fixtures/datasets/lerobot_v30"], read: read_dataset, readers: 1 },
    Format { name: "lerobot-v2.1", fixtures: &["tests/fixtures/datasets/lerobot_v21"], read: read_dataset, readers: 1 },
    Format {
        name: "robomimic",
        fixtures: &["tests/fixtures/datasets/robomimic_lift.hdf5"],
        read: read_dataset,
        readers: 1,
    },
    Format { name: "aloha", fixtures: &["tests/fixtures/datasets/aloha_sim"], read: read_dataset, readers: 1 },
    Format {
        name: "labels",
        fixtures: &[
            "assets/demos/sim/ground_truth/push-cup-0000.labels.json",
            "assets/demos/sim/ground_truth/tower-transfer-0000.labels.json",
        ],
        read: read_labels,
        readers: 1,
    },
    Format {
        name: "vlm-reply",
        fixtures: &[
            "tests/fixtures/fuzz/replies/paper_style.txt",
            "tests/fixtures/fuzz/replies/plain_json.txt",
            "tests/fixtures/fuzz/replies/thinking.txt",
            "tests/fixtures/fuzz/replies/chat_completion.json",
        ],
        read: read_reply,
        readers: 1,
    },
    Format { name: "sim-json", fixtures: &["assets/demos/sim/sim.json"], read: read_sim_json, readers: 1 },
    Format { name: "run-json", fixtures: &["generated/run/run.json"], read: read_run_json, readers: 1 },
    Format { name: "onnx", fixtures: &["generated/run/policy.onnx"], read: read_onnx, readers: 1 },
    Format {
        name: "server",
        fixtures: &[
            "assets/demos/sim/ground_truth/push-cup-0000.labels.json",
            "assets/demos/sim/ground_truth/pick-and-place-0000.labels.json",
        ],
        read: save_through_server,
        readers: 1,
    },
    Format {
        name: "cli-mcap",
        fixtures: &["assets/demos/sim/push-cup-0000.mcap"],
        read: through_the_commands,
        readers: 3,
    },
];

/// A fixture's path on disk: `generated/…` lies in [`GENERATED`], the rest in the repository.
pub fn fixture_path(fixture: &str) -> PathBuf {
    match fixture.strip_prefix("generated/") {
        Some(rest) => GENERATED.get().expect("the worker sets the generated fixtures' folder").join(rest),
        None => crate::repo().join(fixture),
    }
}

fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Any dataset: opened as `volt info` opens it, then the first and last frame of every camera
/// of its first episode decoded (images, video frames, HDF5 stacks).
fn read_dataset(path: &Path) -> Result<String, String> {
    let options = ReadOptions { rate_hz: None, time_base: TimeBase::Log, overrides: Default::default() };
    let dataset = Dataset::open(path, &options).map_err(text)?;
    let episodes = dataset.episodes();
    let Some(first) = episodes.first() else { return Ok("no episodes".into()) };
    let last = first.frame_count().saturating_sub(1);
    for camera in &first.cameras {
        rgb_frames(&dataset, 0, &camera.name, &[0, last]).map_err(text)?;
    }
    Ok(format!("{} episodes", episodes.len()))
}

fn read_labels(path: &Path) -> Result<String, String> {
    let labels = labels_input::read_label_file(path).map_err(text)?;
    Ok(format!("{} segments", labels.labels.segments.len()))
}

/// A raw reply or a saved chat completion, as `volt labels check --fps --frames` reads it.
fn read_reply(path: &Path) -> Result<String, String> {
    let options = ReplyOptions { fps: Some(20.0), frames: Some(240), ..Default::default() };
    let (labels, _) = labels_input::load(path, &options, "2026-01-01T00:00:00Z").map_err(text)?;
    Ok(format!("{} segments", labels.labels.segments.len()))
}

/// A `volt sim demos` directory's sim.json (the case's folder holds the copy).
fn read_sim_json(path: &Path) -> Result<String, String> {
    let layouts =
        volt_datasets::sim_dir::read_layouts(path.parent().expect("sim.json lies in a folder")).map_err(text)?;
    Ok(format!("{} layouts", layouts.len()))
}

fn read_run_json(path: &Path) -> Result<String, String> {
    let spec = volt_policy::train::read_spec(path.parent().expect("run.json lies in a run")).map_err(text)?;
    Ok(format!("preset {}", spec.preset.name))
}

/// An exported policy through ONNX Runtime, as `volt deploy` opens it.
fn read_onnx(path: &Path) -> Result<String, String> {
    let library = volt_policy::onnx_runtime::find_library(None).map_err(text)?;
    let policy = volt_policy::onnx_runtime::OnnxPolicy::open(path, &library, 1).map_err(text)?;
    Ok(format!("{} actions", policy.spec.action_columns.len()))
}

/// The editor's save request: the body PUT to /api/episodes/{id}/labels/human, for the episode
/// the unmutated fixture names, through the catalog `volt serve` answers with.
fn save_through_server(path: &Path) -> Result<String, String> {
    static CATALOG: OnceLock<(Catalog, tempfile::TempDir)> = OnceLock::new();
    let (catalog, _) = CATALOG.get_or_init(|| {
        let demos = crate::repo().join("assets/demos/sim");
        let options = ReadOptions { rate_hz: None, time_base: TimeBase::Log, overrides: Default::default() };
        let dataset = Dataset::open(&demos, &options).expect("the bundled demos read");
        let human = tempfile::tempdir().expect("a temporary folder");
        let catalog = Catalog::new(dataset, &demos, Vec::new(), human.path().to_path_buf()).expect("a catalog");
        (catalog, human)
    });
    let body = std::fs::read(path).map_err(text)?;
    let episode = labels_input::episode_id_from_path(path);
    let saved = catalog.save_human(&episode, &body, Precondition::None).map_err(|f| f.message)?;
    Ok(format!("saved revision {}", saved.revision))
}

/// A recording through `volt info`, `volt label --method sail` and `volt resample`, each a
/// process of its own: exit status 0 is read, 2 a refusal; a signal, a panic or another status
/// is a crash (raised here as a panic, which the harness counts as one).
fn through_the_commands(path: &Path) -> Result<String, String> {
    let volt = VOLT.get().expect("the worker sets the volt binary");
    let out = path.with_file_name("out");
    let labels = crate::repo().join("assets/demos/sim/ground_truth");
    let (file, out_dir) = (path.display().to_string(), out.display().to_string());
    let runs: [Vec<&str>; 3] = [
        vec!["info", &file],
        vec!["label", &file, "--method", "sail", "--out", &out_dir, "--force"],
        vec![
            "resample",
            &file,
            "--labels",
            labels.to_str().unwrap(),
            "--rates",
            "speed-up=4,maintain-speed=2",
            "--out",
            &out_dir,
            "--force",
        ],
    ];
    let mut refusals = Vec::new();
    for args in &runs {
        let started = std::time::Instant::now();
        let output = std::process::Command::new(volt).args(args).output().map_err(text)?;
        if started.elapsed() > super::TIME_LIMIT {
            panic!("volt {} took {:.1} s", args[0], started.elapsed().as_secs_f64());
        }
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = super::last_line(&stderr);
        match output.status.code() {
            Some(0) => {}
            Some(2) if !stderr.contains("panicked") => refusals.push(format!("volt {}: {last}", args[0])),
            _ => panic!("volt {} ended with {}: {last}", args[0], output.status),
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    if refusals.is_empty() {
        Ok("read by all three".into())
    } else {
        Err(refusals.join("; "))
    }
}
