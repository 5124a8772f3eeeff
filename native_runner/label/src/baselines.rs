//! The baseline labellers over every episode of a dataset: SAIL (AWE waypoints of the
//! end-effector poses, DBSCAN), DemoSpeedup (entropy of proxy-policy action samples, HDBSCAN),
//! uniform and all-maintain. Every episode is labelled before anything is written; then one
//! `<episode id>.labels.json` each and the report, into a directory that appears whole.

use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use volt_core::baselines::constant::constant_labels;
use volt_core::baselines::demospeedup::{demospeedup_labels, DemoSpeedupParams, Samples};
use volt_core::baselines::sail::{sail_labels, tcp_rows_from_joints, SailParams};
use volt_core::episode::Episode;
use volt_core::labels::schema::{labels_file_name, Labels, SegmentKind};
use volt_core::robot::JOINTS;
use volt_datasets::labels_input::LABEL_REPORT;
use volt_datasets::output_dir::OutputDir;
use volt_files::output::{write_atomic, write_json_atomic};

use crate::proxy::{Proxy, ProxySettings};
use crate::report::{episode_summary, maintain_frames};
use crate::{LabelError, LabelSpec};

/// A baseline labeller and its settings.
#[derive(Clone, Debug)]
pub enum Baseline {
    Sail(SailSettings),
    DemoSpeedup(DemoSpeedupSettings),
    /// Every frame speed-up.
    Uniform,
    /// Every frame maintain-speed.
    AllMaintain,
}

impl Baseline {
    /// The method's name, as `--method` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::Sail(_) => "sail",
            Baseline::DemoSpeedup(_) => "demospeedup",
            Baseline::Uniform => "uniform",
            Baseline::AllMaintain => "all-maintain",
        }
    }
}

#[derive(Clone, Debug)]
pub struct SailSettings {
    pub params: SailParams,
    /// The gripper column whose open/close changes force waypoints (`None`: the first column
    /// named like gripper or finger, commands first), or "none".
    pub gripper_column: Option<String>,
}

#[derive(Clone, Debug)]
pub struct DemoSpeedupSettings {
    pub samples: SampleSource,
    pub params: DemoSpeedupParams,
}

/// Where DemoSpeedup's proxy-policy action samples come from.
#[derive(Clone, Debug)]
pub enum SampleSource {
    /// Sampled before: a .npy of shape [T, S, A], or a directory of `<episode id>.npy` files.
    Files(PathBuf),
    /// The proxy policy itself, sampled here along each demo.
    Policy(ProxySettings),
}

/// Labels every episode with `baseline` and writes the labels directory `spec.out_dir`:
/// a line per episode on `err`, the directory and count on `out`.
pub fn label_with_baseline(
    episodes: &[Episode],
    baseline: &Baseline,
    spec: &LabelSpec,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), LabelError> {
    let labelled = label_all(episodes, baseline, &spec.dataset)?;
    let output = OutputDir::create(&spec.out_dir, spec.force)?;
    let mut summary = Vec::new();
    for (labels, detail) in labelled {
        let name = labels_file_name(&labels.episode_id).expect("checked when labelled");
        write_atomic(&output.path().join(&name), labels.to_json().as_bytes())?;
        let _ = writeln!(
            err,
            "  {}: {} frames, {} segments, {:.0}% maintain-speed",
            labels.episode_id,
            labels.frame_count,
            labels.segments.len(),
            100.0 * maintain_frames(&labels) as f64 / labels.frame_count as f64
        );
        summary.push(episode_summary(&labels, &name, detail));
    }
    let method = baseline.name();
    let report = json!({"method": method, "dataset": spec.dataset, "episodes": summary});
    write_json_atomic(&output.path().join(LABEL_REPORT), &report)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled by {method}", target.display(), episodes.len());
    Ok(())
}

/// Every episode's labels and the labeller's detail for the report, with a progress bar.
fn label_all(episodes: &[Episode], baseline: &Baseline, dataset: &Path) -> Result<Vec<(Labels, Value)>, LabelError> {
    let created_at = volt_files::now_rfc3339();
    let bar = ProgressBar::new(episodes.len() as u64);
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}").unwrap().progress_chars("=> "));
    bar.set_prefix(format!("labelling ({})", baseline.name()));
    let mut labeller = Labeller::open(baseline, dataset)?;
    let mut labelled = Vec::with_capacity(episodes.len());
    for episode in episodes {
        bar.set_message(episode.id.clone());
        let fail = |e: String| LabelError::file(dataset, format!("episode {}: {e}", episode.id));
        let (labels, detail) = labeller.label(episode, &created_at, fail)?;
        labels_file_name(&labels.episode_id).map_err(|e| fail(e.to_string()))?;
        labelled.push((labels, detail));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(labelled)
}

/// A baseline ready to label episodes (DemoSpeedup's proxy policy loaded).
enum Labeller<'a> {
    Constant(SegmentKind),
    Sail(&'a SailSettings),
    SampleFiles(&'a Path, &'a DemoSpeedupParams),
    Proxy(Box<Proxy>, &'a DemoSpeedupParams),
}

impl<'a> Labeller<'a> {
    fn open(baseline: &'a Baseline, dataset: &Path) -> Result<Self, LabelError> {
        Ok(match baseline {
            Baseline::Uniform => Labeller::Constant(SegmentKind::SpeedUp),
            Baseline::AllMaintain => Labeller::Constant(SegmentKind::MaintainSpeed),
            Baseline::Sail(settings) => Labeller::Sail(settings),
            Baseline::DemoSpeedup(DemoSpeedupSettings { samples: SampleSource::Files(path), params }) => {
                Labeller::SampleFiles(path, params)
            }
            Baseline::DemoSpeedup(DemoSpeedupSettings { samples: SampleSource::Policy(proxy), params }) => {
                Labeller::Proxy(Box::new(Proxy::open(proxy, dataset)?), params)
            }
        })
    }

    /// One episode's labels and detail; `fail` makes an error about the episode.
    fn label(
        &mut self,
        episode: &Episode,
        created_at: &str,
        fail: impl Fn(String) -> LabelError,
    ) -> Result<(Labels, Value), LabelError> {
        match self {
            Labeller::Constant(kind) => {
                let labels = constant_labels(&episode.id, episode.fps, episode.frame_count() as u64, *kind, created_at)
                    .map_err(|e| fail(e.to_string()))?;
                Ok((labels, Value::Null))
            }
            Labeller::Sail(settings) => label_sail(episode, settings, created_at).map_err(fail),
            Labeller::SampleFiles(path, params) => {
                let file = if path.is_dir() { path.join(format!("{}.npy", episode.id)) } else { path.to_path_buf() };
                let samples = volt_datasets::matrix_input::read_npy_array(&file)?;
                label_demospeedup(episode, &file, "samples", samples, params, created_at)
            }
            Labeller::Proxy(proxy, params) => {
                let samples = proxy.samples(episode)?;
                label_demospeedup(episode, &proxy.path, "proxy_policy", samples, params, created_at)
            }
        }
    }
}

/// The gripper signal SAIL forces waypoints at: the named (or first gripper-like) column of
/// the commands, else of the state, made binary at the middle of its range (open / closed),
/// since a measured finger width changes a little on every frame.
fn gripper_signal(episode: &Episode, column: Option<&str>) -> Result<Option<Vec<f64>>, String> {
    if column == Some("none") {
        return Ok(None);
    }
    let sources = [episode.commanded.as_ref(), Some(&episode.state)];
    let found = sources.iter().flatten().find_map(|series| {
        let k = match column {
            Some(name) => series.names.iter().position(|n| n == name)?,
            None => series.gripper_column()?,
        };
        Some((0..series.rows()).map(|r| series.row(r)[k]).collect::<Vec<f64>>())
    });
    let Some(values) = found else {
        return match column {
            Some(name) => {
                Err(format!("--gripper-column {name}: no such column (state: {})", episode.state.names.join(", ")))
            }
            None => Ok(None),
        };
    };
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    let middle = (lo + hi) / 2.0;
    Ok(Some(values.iter().map(|v| if hi > lo && *v > middle { 1.0 } else { 0.0 }).collect()))
}

/// The end-effector poses SAIL clusters: the recorded ones (robomimic's `robot0_eef_pos` and
/// `robot0_eef_quat`), else the forward kinematics of the Franka joints; and which it was.
fn tcp_poses(episode: &Episode) -> Result<(Vec<f64>, &'static str), String> {
    if let Some(pose) = &episode.tcp_pose {
        return Ok((pose.data.clone(), "recorded end-effector poses"));
    }
    if episode.state.width() < JOINTS {
        return Err(format!(
            "SAIL needs end-effector poses, or the 7 Franka joint positions as the first state columns; the state has {} ({})",
            episode.state.width(),
            episode.state.names.join(", ")
        ));
    }
    let joints: Vec<Vec<f64>> = (0..episode.frame_count()).map(|r| episode.state.row(r)[..JOINTS].to_vec()).collect();
    Ok((tcp_rows_from_joints(&joints).map_err(|e| e.to_string())?, "forward kinematics of the Franka joints"))
}

fn label_sail(episode: &Episode, settings: &SailSettings, created_at: &str) -> Result<(Labels, Value), String> {
    let (poses, pose_source) = tcp_poses(episode)?;
    let gripper = gripper_signal(episode, settings.gripper_column.as_deref())?;
    let mut result = sail_labels(&episode.id, episode.fps, &poses, gripper.as_deref(), &settings.params, created_at)
        .map_err(|e| e.to_string())?;
    result.labels.provenance.parameters.insert("poses".into(), json!(pose_source));
    let detail = json!({"waypoints": result.waypoints, "clusters": result.clusters, "poses": pose_source});
    Ok((result.labels, detail))
}

/// DemoSpeedup's labels from action samples (`shape` [T, S, A]) read from `file`, which the
/// provenance names under `source`.
fn label_demospeedup(
    episode: &Episode,
    file: &Path,
    source: &str,
    (shape, data): (Vec<usize>, Vec<f64>),
    params: &DemoSpeedupParams,
    created_at: &str,
) -> Result<(Labels, Value), LabelError> {
    let [steps, samples, dims] = shape[..] else {
        return Err(LabelError::file(file, format!("has shape {shape:?}; expected [steps, samples, action dims]")));
    };
    if steps != episode.frame_count() {
        return Err(LabelError::file(
            file,
            format!("has {steps} steps but episode {} has {} frames", episode.id, episode.frame_count()),
        ));
    }
    let samples = Samples { steps, samples, dims, data: &data };
    let result = demospeedup_labels(&episode.id, episode.fps, &samples, params, created_at)
        .map_err(|e| LabelError::file(file, e))?;
    let mut labels = result.labels;
    labels.provenance.parameters.insert(source.into(), json!(file.display().to_string()));
    Ok((labels, json!({"entropy": result.entropy, "clusters": result.clusters})))
}
