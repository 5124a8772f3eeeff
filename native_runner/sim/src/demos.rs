//! Recording demos (`volt sim demos`): the scripted demonstrator of each task over a run of
//! seeds, rendered by the offscreen cameras, written as one ROS 2 MCAP file per demo or as
//! one LeRobot v3.0 dataset, with the ground-truth labels and `sim.json` beside them.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;
use volt_core::episode::{Camera, Episode};
use volt_core::labels::schema::labels_file_name;
use volt_core::resample::demo_d;
use volt_core::robot::JOINTS;
use volt_core::sim::demonstrator::{demonstrate, Demo, DemoConfig};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::{Layout, TaskKind};
use volt_core::sim::view::{default_cameras, CameraSpec};
use volt_datasets::frames::FrameSource;
use volt_datasets::lerobot_write::{self, LeRobotOutput, Source};
use volt_datasets::mcap_export::{self, ExportEpisode};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::sim_dir::{GROUND_TRUTH_DIR, SIM_FILE};
use volt_datasets::DatasetError;
use volt_files::output::{write_atomic, write_json_atomic};
use volt_render::offscreen::Offscreen;

use crate::jobs::run_all;
use crate::SimError;

/// How the demos are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoFormat {
    /// One ROS 2 MCAP file per demo.
    Mcap,
    /// One LeRobot v3.0 dataset (AV1 videos).
    LeRobot,
}

/// What to record.
#[derive(Clone, Debug)]
pub struct DemosSpec {
    pub tasks: Vec<TaskKind>,
    /// Successful demos wanted per task.
    pub demos_per_task: usize,
    /// Demo k of a task uses seed `first_seed + k` (a seed whose demo fails is skipped).
    pub first_seed: u64,
    pub out: PathBuf,
    /// Replace an existing output directory.
    pub force: bool,
    pub demonstrator: DemoConfig,
    /// The cameras' image size (width, height); `None` records no cameras.
    pub camera_size_px: Option<(u32, u32)>,
    pub format: DemoFormat,
    pub sim: SimConfig,
    pub threads: usize,
}

/// Rendered demos: each demo with each camera's JPEG frames.
type Rendered = Vec<(Demo, Vec<Vec<Vec<u8>>>)>;

/// Records the demos into `spec.out`; one line per demo on `out`, skipped seeds on `err`.
/// Returns the number of demos written.
pub fn record_demos(spec: &DemosSpec, out: &mut dyn Write, err: &mut dyn Write) -> Result<usize, SimError> {
    let lerobot = spec.format == DemoFormat::LeRobot;
    let cameras = spec.camera_size_px.map_or_else(Vec::new, |(w, h)| default_cameras(w, h));
    let mut offscreen = match cameras.first() {
        Some(c) => Some(Offscreen::new(c.width_px, c.height_px)?),
        None => None,
    };
    let output = OutputDir::create(&spec.out, spec.force)?;
    std::fs::create_dir_all(output.path().join(GROUND_TRUTH_DIR))
        .map_err(|e| SimError::file(output.path(), format!("cannot create {GROUND_TRUTH_DIR}/: {e}")))?;
    let created_at = volt_files::now_rfc3339();
    let mut episodes = Vec::new();
    let mut skipped = Vec::new();
    // LeRobot output: the demos and their frames, written together at the end.
    let mut rendered: Rendered = Vec::new();
    for &task in &spec.tasks {
        for demo in successful_demos(spec, task, &created_at, &mut skipped, err)? {
            let jpegs = match &mut offscreen {
                Some(offscreen) => render_demo(&demo, &cameras, offscreen)?,
                None => Vec::new(),
            };
            // In a LeRobot dataset the episodes are episode_000000, …: the ground truth and
            // sim.json use those ids, and say which demo each one is.
            let id = if lerobot { format!("episode_{:06}", rendered.len()) } else { demo.episode.id.clone() };
            let mut ground_truth = demo.ground_truth.clone();
            ground_truth.episode_id = id.clone();
            let name = labels_file_name(&id).map_err(|e| SimError::file(output.path(), e))?;
            write_atomic(&output.path().join(GROUND_TRUTH_DIR).join(name), ground_truth.to_json().as_bytes())?;
            let _ = writeln!(
                out,
                "{}: {} frames, {:.1} s, {} ground-truth segments",
                demo.episode.id,
                demo.episode.frame_count(),
                demo.episode.frame_count() as f64 / demo.episode.fps,
                demo.ground_truth.segments.len()
            );
            let mut entry = sim_episode(&id, &demo.layout, demo.episode.frame_count(), json!(demo.outcome));
            entry["demo"] = json!(demo.episode.id);
            episodes.push(entry);
            if lerobot {
                rendered.push((demo, jpegs));
            } else {
                write_demo(output.path(), &demo, &cameras, jpegs)?;
            }
        }
    }
    if lerobot {
        write_lerobot_demos(output.path(), &rendered, &cameras)?;
    }
    let sim_json = json!({
        "generator": concat!("volt-rs ", env!("CARGO_PKG_VERSION")),
        "created_at": created_at,
        "sim": spec.sim,
        "demonstrator": spec.demonstrator,
        "cameras": cameras,
        "renderer": offscreen.as_ref().map(|o| o.adapter.clone()),
        "episodes": episodes,
        "skipped": skipped,
    });
    write_json_atomic(&output.path().join(SIM_FILE), &sim_json)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{} demos in {}", episodes.len(), target.display());
    Ok(episodes.len())
}

/// One episode of a demo directory's `sim.json`: its id, task, seed, frame count, object
/// layout (what the editor replays it in) and outcome.
pub fn sim_episode(id: &str, layout: &Layout, frames: usize, outcome: serde_json::Value) -> serde_json::Value {
    json!({
        "id": id,
        "task": layout.task,
        "seed": layout.seed,
        "frames": frames,
        "layout": layout,
        "outcome": outcome,
    })
}

/// Up to `demos_per_task` successful demos of `task`: seeds in rounds until enough succeeded
/// (at most three times as many seeds); each failed seed is noted on `err` and in `skipped`.
fn successful_demos(
    spec: &DemosSpec,
    task: TaskKind,
    created_at: &str,
    skipped: &mut Vec<serde_json::Value>,
    err: &mut dyn Write,
) -> Result<Vec<Demo>, SimError> {
    let n = spec.demos_per_task;
    let mut kept: Vec<Demo> = Vec::new();
    let mut next_seed = spec.first_seed;
    while kept.len() < n && next_seed < spec.first_seed + 3 * n as u64 {
        let seeds: Vec<u64> = (next_seed..next_seed + (n - kept.len()) as u64).collect();
        next_seed += seeds.len() as u64;
        let results = run_all(&seeds, spec.threads, &format!("{} demos", task.name()), |&seed| {
            demonstrate(task, seed, &spec.sim, &spec.demonstrator, created_at)
        });
        for (seed, result) in seeds.iter().zip(results) {
            // A layout whose scripted path the arm cannot follow (its inverse kinematics fails on
            // the way) is skipped like a demo that fails its task; any other error stops.
            let failed = match result {
                Ok(demo) if demo.outcome.success => {
                    kept.push(demo);
                    continue;
                }
                Ok(demo) => demo.outcome.detail,
                Err(volt_core::sim::SimError::Demo(detail)) => detail,
                Err(e) => return Err(SimError::invalid(format!("{} seed {seed}: {e}", task.name()))),
            };
            let _ = writeln!(err, "note: {} seed {seed}: the demonstrator failed ({failed}); skipped", task.name());
            skipped.push(json!({"task": task.name(), "seed": seed, "detail": failed}));
        }
    }
    Ok(kept)
}

/// Every camera's view of every frame of a demo, as JPEG.
pub fn render_demo(
    demo: &Demo,
    cameras: &[CameraSpec],
    offscreen: &mut Offscreen,
) -> Result<Vec<Vec<Vec<u8>>>, SimError> {
    let state = &demo.episode.state;
    let states: Vec<[f64; JOINTS + 1]> = (0..demo.object_poses.len())
        .map(|frame| state.row(frame)[..=JOINTS].try_into().expect("sim states are the 7 joints and the gripper"))
        .collect();
    offscreen
        .render_run_jpegs(&demo.layout, &states, &demo.object_poses, cameras)
        .map_err(|e| SimError::invalid(format!("{}: {e}", demo.episode.id)))
}

/// One demo as `<id>.mcap` in `dir`.
fn write_demo(dir: &Path, demo: &Demo, cameras: &[CameraSpec], jpegs: Vec<Vec<Vec<u8>>>) -> Result<(), SimError> {
    let path = dir.join(format!("{}.mcap", demo.episode.id));
    write_run_mcap(&path, &demo.episode, &demo.layout, cameras, jpegs, BTreeMap::new())
}

/// A run in the simulated scene of `layout` — a demo, or a policy's rollout — as one ROS 2
/// MCAP file at `path`: the episode's states and commands, each camera's JPEG frames, and the
/// `sim` metadata (task, seed, cameras) that lets the editor replay it in its scene; `extra`
/// adds metadata records. Callers write into an [`OutputDir`], which appears whole or not at all.
pub fn write_run_mcap(
    path: &Path,
    episode: &Episode,
    layout: &Layout,
    cameras: &[CameraSpec],
    jpegs: Vec<Vec<Vec<u8>>>,
    extra: BTreeMap<String, String>,
) -> Result<(), SimError> {
    let mut metadata = extra;
    metadata
        .insert("sim".to_string(), json!({"task": layout.task, "seed": layout.seed, "cameras": cameras}).to_string());
    metadata.insert("task".to_string(), episode.task.clone());
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let export = ExportEpisode { episode: episode.clone(), labels: None, jpegs };
    mcap_export::write(path, std::iter::once(Ok(export)), &names, Some(mcap::Compression::Zstd), false, metadata)?;
    Ok(())
}

/// Rendered demos as a frame source: each camera's JPEG frames, decoded on request.
struct RenderedFrames<'a> {
    demos: &'a Rendered,
    cameras: &'a [CameraSpec],
    dir: &'a Path,
}

impl FrameSource for RenderedFrames<'_> {
    fn rgb_frames(&self, episode: usize, camera: &str, picks: &[usize]) -> Result<Vec<image::RgbImage>, DatasetError> {
        let k = self.cameras.iter().position(|c| c.name == camera).expect("camera names come from the episode");
        let frames = &self.demos[episode].1[k];
        picks
            .iter()
            .map(|&f| {
                image::load_from_memory_with_format(&frames[f], image::ImageFormat::Jpeg)
                    .map(|i| i.to_rgb8())
                    .map_err(|e| DatasetError::file(self.dir, format!("camera {camera} frame {f}: {e}")))
            })
            .collect()
    }

    fn path_of(&self, _episode: usize) -> PathBuf {
        self.dir.to_path_buf()
    }
}

/// The demos as one LeRobot v3.0 dataset (AV1 videos of both cameras): `action` is the state
/// at the next frame, the commanded targets are `volt.commanded_action`.
fn write_lerobot_demos(dir: &Path, demos: &Rendered, cameras: &[CameraSpec]) -> Result<(), SimError> {
    // The episodes with their cameras (the frames come from the rendered JPEGs).
    let episodes: Vec<Episode> = demos
        .iter()
        .map(|(demo, _)| {
            let mut episode = demo.episode.clone();
            episode.cameras = cameras
                .iter()
                .map(|c| Camera {
                    name: c.name.clone(),
                    role: c.role,
                    frames: vec![String::new(); episode.frame_count()],
                })
                .collect();
            episode
        })
        .collect();
    let outputs: Vec<LeRobotOutput> = episodes
        .iter()
        .enumerate()
        .map(|(k, episode)| {
            let identity = demo_d(episode.frame_count() as u64, 1, episode.fps).map_err(SimError::invalid)?;
            let resampled = episode.resampled(&identity.versions[0]);
            Ok(LeRobotOutput { source: episode, videos: None, extras: None, number: k, resampled, labels: None })
        })
        .collect::<Result<_, SimError>>()?;
    let frames = RenderedFrames { demos, cameras, dir };
    let source = Source::Frames { frames: &frames, codec: "av1".into() };
    let meta = json!({"action": volt_datasets::ACTION_MEANING, "source": "volt sim demos"});
    lerobot_write::write(&source, &outputs, dir, meta)?;
    Ok(())
}
