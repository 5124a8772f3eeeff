//! `volt deploy --record DIR`: simulated rollouts as MCAP recordings that the editor (`volt
//! serve DIR`, `volt app DIR`) opens like demos — the arm's states and the targets sent, the
//! front and wrist cameras rendered from the logged periods, and a `rollout` metadata record
//! with the outcome and every chunk (the period it answers, the period it arrived, whether
//! EAG guided it) — each beside the scripted demonstrator's demo of the same scene, so a
//! failure can be watched next to how the scene was meant to be done. The folder has the
//! `sim.json` of a demo directory, so the editor replays each recording in its scene.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::json;
use volt_core::episode::{Episode, Series};
use volt_core::robot::JOINTS;
use volt_core::sim::demonstrator::{demonstrate, state_names, DemoConfig};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::{layout, TaskKind};
use volt_core::sim::view::{default_cameras, CameraSpec};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::sim_dir::SIM_FILE;
use volt_render::offscreen::Offscreen;
use volt_sim::demos::{render_demo, sim_episode, write_run_mcap};

use crate::deploy_run::Rollout;
use crate::robots::RunLog;
use crate::PolicyError;

/// The recorded cameras' size: that of `volt sim demos`' default recordings, so a rollout
/// and the demos look alike in the editor.
pub const RECORDED_CAMERA_SIZE_PX: (u32, u32) = (192, 144);

/// Which rollouts are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordWhich {
    All,
    /// Only the failed ones (what the bench keeps).
    Failures,
}

/// The recordings of one `volt deploy` run, written into a folder that appears whole when
/// the run ends (`finish`), or not at all.
pub struct Recorder {
    output: OutputDir,
    which: RecordWhich,
    policy: PathBuf,
    cameras: Vec<CameraSpec>,
    offscreen: Offscreen,
    created_at: String,
    /// `sim.json`'s episodes: each recording's id, task, seed, layout and outcome.
    episodes: Vec<serde_json::Value>,
    written: usize,
}

impl Recorder {
    /// Starts the recordings of `policy`'s rollouts in `dir` (replacing an earlier recording
    /// there, never another folder: see [`check_record_dir`]).
    pub fn create(dir: &Path, which: RecordWhich, policy: &Path) -> Result<Self, PolicyError> {
        check_record_dir(dir)?;
        let (width_px, height_px) = RECORDED_CAMERA_SIZE_PX;
        let offscreen = Offscreen::new(width_px, height_px)?;
        Ok(Recorder {
            output: OutputDir::create(dir, true)?,
            which,
            policy: policy.to_path_buf(),
            cameras: default_cameras(width_px, height_px),
            offscreen,
            created_at: volt_files::now_rfc3339(),
            episodes: Vec::new(),
            written: 0,
        })
    }

    /// Writes `<task>-<seed>-rollout.mcap` and `<task>-<seed>-scripted-demo.mcap` (listed
    /// together, the rollout first) if this rollout is one to keep.
    pub(crate) fn keep(&mut self, task: TaskKind, rollout: &Rollout, log: &RunLog) -> Result<(), PolicyError> {
        if self.which == RecordWhich::Failures && rollout.success {
            return Ok(());
        }
        let scene = layout(task, rollout.seed);
        let id = format!("{}-{}-rollout", task.name(), rollout.seed);
        let demo_id = format!("{}-{}-scripted-demo", task.name(), rollout.seed);
        let period_s = log.times_s.get(1).zip(log.times_s.first()).map_or(0.05, |(b, a)| b - a);
        let episode = rollout_episode(&id, task, log, period_s)?;
        let jpegs = self.offscreen.render_run_jpegs(&scene, &log.states, &log.object_poses, &self.cameras)?;
        let chunks: Vec<_> = rollout
            .report
            .chunks
            .iter()
            .map(|c| {
                json!({
                    "observed_at_step": c.observed_at_step,
                    "accepted_at_step": c.accepted_at_step,
                    "accepted_at_s": c.accepted_at_step as f64 * period_s,
                    "guided": c.guided,
                })
            })
            .collect();
        let record = json!({
            "policy": self.policy,
            "task": task.name(),
            "seed": rollout.seed,
            "success": rollout.success,
            "failure": rollout.failure,
            "detail": rollout.detail,
            "completion_time_s": rollout.completion_time_s,
            "stopped": rollout.report.stopped,
            "period_s": period_s,
            "inference_delay_steps": rollout.inference_delay_steps,
            "chunks": chunks,
            "phase": "not known: the policy predicts actions only",
            "demo": demo_id,
        });
        let metadata = BTreeMap::from([("rollout".to_string(), record.to_string())]);
        let path = self.output.path().join(format!("{id}.mcap"));
        write_run_mcap(&path, &episode, &scene, &self.cameras, jpegs, metadata)?;
        let outcome = json!({"success": rollout.success, "failure": rollout.failure, "detail": rollout.detail});
        self.episodes.push(sim_episode(&id, &scene, episode.frame_count(), outcome));

        // The scripted demonstrator in the same scene, whether or not it succeeds there.
        let mut demo = demonstrate(task, rollout.seed, &SimConfig::default(), &DemoConfig::default(), &self.created_at)
            .map_err(|e| PolicyError::invalid(format!("the demo of {} seed {}: {e}", task.name(), rollout.seed)))?;
        demo.episode.id = demo_id;
        let jpegs = render_demo(&demo, &self.cameras, &mut self.offscreen)?;
        let metadata = BTreeMap::from([(
            "demo".to_string(),
            json!({"success": demo.outcome.success, "detail": demo.outcome.detail, "rollout": id}).to_string(),
        )]);
        let path = self.output.path().join(format!("{}.mcap", demo.episode.id));
        write_run_mcap(&path, &demo.episode, &demo.layout, &self.cameras, jpegs, metadata)?;
        self.episodes.push(sim_episode(
            &demo.episode.id,
            &demo.layout,
            demo.episode.frame_count(),
            json!(demo.outcome),
        ));
        self.written += 1;
        Ok(())
    }

    /// Writes `sim.json` (as `volt sim demos` does: the editor replays each recording in its
    /// scene from it), moves the folder into place; returns it and the rollouts written.
    pub fn finish(self) -> Result<(PathBuf, usize), PolicyError> {
        let sim_json = json!({
            "generator": format!("volt-rs {} {GENERATOR_MARK}", env!("CARGO_PKG_VERSION")),
            "created_at": self.created_at,
            "policy": self.policy,
            "sim": SimConfig::default(),
            "demonstrator": DemoConfig::default(),
            "cameras": self.cameras,
            "renderer": self.offscreen.adapter,
            "episodes": self.episodes,
            "skipped": [],
        });
        volt_files::output::write_json_atomic(&self.output.path().join(SIM_FILE), &sim_json)?;
        Ok((self.output.commit()?, self.written))
    }
}

/// What `sim.json`'s generator says in a folder of recordings.
const GENERATOR_MARK: &str = "(volt deploy --record)";

/// Refuses a `--record` folder that exists and is not an earlier recording (whose
/// `sim.json` this module wrote), since the run replaces it; an empty folder is fine.
pub fn check_record_dir(dir: &Path) -> Result<(), PolicyError> {
    if !dir.exists() {
        return Ok(());
    }
    let refuse = || {
        PolicyError::file(
            dir,
            "exists and is not a recording of `volt deploy --record` (which --record replaces): give a new folder",
        )
    };
    if !dir.is_dir() {
        return Err(refuse());
    }
    let empty =
        std::fs::read_dir(dir).map_err(|e| PolicyError::file(dir, format!("cannot read: {e}")))?.next().is_none();
    if empty {
        return Ok(());
    }
    let generator = volt_files::output::read_json(&dir.join(SIM_FILE))
        .ok()
        .and_then(|sim| sim["generator"].as_str().map(str::to_string));
    match generator {
        Some(g) if g.ends_with(GENERATOR_MARK) => Ok(()),
        _ => Err(refuse()),
    }
}

/// The rollout as an episode: the states reached and, as the commanded targets, what was sent
/// from each frame on (a held period keeps the previous command, the first the state itself).
fn rollout_episode(id: &str, task: TaskKind, log: &RunLog, period_s: f64) -> Result<Episode, PolicyError> {
    let states: Vec<Vec<f64>> = log.states.iter().map(|s| s.to_vec()).collect();
    let mut commanded = Vec::with_capacity(states.len());
    let mut last: Vec<f64> = states[0].clone();
    for k in 0..states.len() {
        // The target sent in the period that starts at frame k ends at frame k + 1.
        if let Some(Some(target)) = log.targets.get(k + 1) {
            last = target.to_vec();
        }
        commanded.push(last.clone());
    }
    let names = state_names();
    debug_assert_eq!(names.len(), JOINTS + 1);
    let series = |rows: &[Vec<f64>]| Series::from_rows(names.clone(), rows).map_err(PolicyError::invalid);
    Ok(Episode {
        id: id.to_string(),
        task: task.description().into(),
        fps: 1.0 / period_s,
        timestamps_s: log.times_s.iter().map(|t| t - log.times_s[0]).collect(),
        state: series(&states)?,
        action: None,
        commanded: Some(series(&commanded)?),
        tcp_pose: None,
        cameras: Vec::new(),
        source_position: None,
    })
}
