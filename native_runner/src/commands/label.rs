//! `volt label --method sail|demospeedup|uniform|all-maintain`: the baseline labellers over
//! every episode of a dataset, one `<episode id>.labels.json` per episode (`--method volt`
//! is in `vlm_label`).

use indicatif::{ProgressBar, ProgressStyle};
use volt_core::baselines::constant::constant_labels;
use volt_core::baselines::demospeedup::{demospeedup_labels, DemoSpeedupParams, Samples};
use volt_core::baselines::sail::{sail_labels, tcp_rows_from_joints, SailParams, SpanRule};
use volt_core::episode::Episode;
use volt_core::robot::JOINTS;

use super::dataset::read_episodes;
use super::prelude::*;
use volt_datasets::output_dir::OutputDir;

/// The report a labelling writes beside its labels (method, settings, per-episode summary).
pub const LABEL_REPORT: &str = "volt-label.json";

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

fn label_sail(episode: &Episode, args: &LabelArgs, created_at: &str) -> Result<(Labels, serde_json::Value), String> {
    let (poses, pose_source) = tcp_poses(episode)?;
    let gripper = gripper_signal(episode, args.sail.gripper_column.as_deref())?;
    let params = SailParams {
        awe_threshold: args.sail.awe_threshold,
        dbscan_eps_m: args.sail.eps,
        dbscan_min_samples: args.sail.min_samples,
        span_rule: match args.sail.span_rule {
            SpanRuleChoice::AnyCluster => SpanRule::AnyCluster,
            SpanRuleChoice::SameCluster => SpanRule::SameCluster,
        },
    };
    let mut result = sail_labels(&episode.id, episode.fps, &poses, gripper.as_deref(), &params, created_at)
        .map_err(|e| e.to_string())?;
    result.labels.provenance.parameters.insert("poses".into(), json!(pose_source));
    let detail = json!({"waypoints": result.waypoints, "clusters": result.clusters, "poses": pose_source});
    Ok((result.labels, detail))
}

/// The proxy policy of a DemoSpeedup run and the scenes of a simulated dataset.
pub(crate) struct Proxy {
    pub policy: crate::policy::onnx_runtime::OnnxPolicy,
    pub path: std::path::PathBuf,
    pub layouts: std::collections::BTreeMap<String, volt_core::sim::tasks::Layout>,
}

impl Proxy {
    fn open(args: &LabelArgs, path: &Path) -> Result<Self, CliError> {
        let library = crate::policy::onnx_runtime::find_library(args.demospeedup.onnxruntime.as_deref())?;
        let threads = crate::policy::onnx_runtime::default_threads();
        let policy = crate::policy::onnx_runtime::OnnxPolicy::open(path, &library, threads)?;
        let sim = args.path.join(volt_datasets::sim_dir::SIM_FILE);
        let layouts =
            if sim.is_file() { volt_datasets::sim_dir::read_layouts(&args.path)? } else { Default::default() };
        if !policy.spec.obs.objects.is_empty() && layouts.is_empty() {
            return Err(CliError::file(path, "observes simulated object poses but the dataset has no sim.json"));
        }
        Ok(Proxy { policy, path: path.to_path_buf(), layouts })
    }

    /// Samples [T, S, A] along `episode`.
    fn samples(&mut self, episode: &Episode, args: &LabelArgs) -> Result<(Vec<usize>, Vec<f64>), CliError> {
        let spec = self.policy.spec.clone();
        let extra = match self.layouts.get(&episode.id) {
            Some(layout) if !spec.obs.objects.is_empty() => {
                crate::policy::data::object_features(layout, &spec.obs.objects)
                    .map_err(|e| CliError::file(&self.path, e))?
            }
            None if !spec.obs.objects.is_empty() => {
                return Err(CliError::file(&args.path, format!("sim.json has no layout for episode {}", episode.id)))
            }
            _ => Vec::new(),
        };
        let samples = args.demospeedup.samples_per_step.max(2);
        let data = crate::policy::proxy::proxy_samples(
            &mut self.policy,
            &spec,
            episode,
            &extra,
            samples,
            args.demospeedup.query_every,
            0,
        )
        .map_err(|e| CliError::file(&self.path, e))?;
        Ok((vec![episode.frame_count(), samples, spec.model.action_dim], data))
    }
}

fn label_demospeedup(
    episode: &Episode,
    args: &LabelArgs,
    proxy: Option<&mut Proxy>,
    created_at: &str,
) -> Result<(Labels, serde_json::Value), CliError> {
    let (file, (shape, data)) = match (proxy, &args.demospeedup.samples) {
        (Some(proxy), _) => (proxy.path.clone(), proxy.samples(episode, args)?),
        (None, Some(samples_path)) => {
            let file = if samples_path.is_dir() {
                samples_path.join(format!("{}.npy", episode.id))
            } else {
                samples_path.clone()
            };
            let read = volt_datasets::matrix_input::read_npy_array(&file)?;
            (file, read)
        }
        (None, None) => {
            return Err(CliError::usage(
                "--method demospeedup needs --policy FILE (a Normal Speed policy from `volt export`, sampled along each demo) or --samples: .npy action samples of shape [T, S, A] per episode",
            ))
        }
    };
    let [steps, samples, dims] = shape[..] else {
        return Err(CliError::file(&file, format!("has shape {shape:?}; expected [steps, samples, action dims]")));
    };
    if steps != episode.frame_count() {
        return Err(CliError::file(
            &file,
            format!("has {steps} steps but episode {} has {} frames", episode.id, episode.frame_count()),
        ));
    }
    let params = DemoSpeedupParams {
        bandwidth: args.demospeedup.bandwidth,
        min_cluster_size: args.demospeedup.min_cluster_size,
        casual_prefix_steps: args.demospeedup.casual_prefix,
    };
    let result = demospeedup_labels(
        &episode.id,
        episode.fps,
        &Samples { steps, samples, dims, data: &data },
        &params,
        created_at,
    )
    .map_err(|e| CliError::file(&file, e))?;
    let mut labels = result.labels;
    let source = if args.demospeedup.policy.is_some() { "proxy_policy" } else { "samples" };
    labels.provenance.parameters.insert(source.into(), json!(file.display().to_string()));
    Ok((labels, json!({"entropy": result.entropy, "clusters": result.clusters})))
}

/// One episode's entry in the report (`volt-label.json`): its labels file, frames, segments and
/// maintain-speed frames, and what the labeller adds (`detail`).
pub(crate) fn episode_summary(labels: &Labels, file: &str, detail: serde_json::Value) -> serde_json::Value {
    json!({
        "episode": labels.episode_id,
        "file": file,
        "frames": labels.frame_count,
        "segments": labels.segments.len(),
        "maintain_frames": maintain_frames(labels),
        "detail": detail,
    })
}

/// Frames of an episode's maintain-speed segments.
fn maintain_frames(labels: &Labels) -> u64 {
    labels.segments.iter().filter(|s| s.kind == SegmentKind::MaintainSpeed).map(|s| s.len_frames()).sum()
}

/// The labels directory of a run that writes labels.
pub(crate) fn out_dir(args: &LabelArgs) -> Result<&Path, CliError> {
    args.out.as_deref().ok_or_else(|| CliError::usage("give the labels directory to write with --out DIR"))
}

/// `volt label`.
pub(crate) fn run(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    if args.method == LabelMethod::Volt {
        return match (&args.volt.write_batch, &args.volt.read_batch, args.volt.endpoint.is_empty()) {
            (Some(batch), None, true) => super::vlm_label::write_batch(args, batch, out, err),
            (None, Some(results), true) => super::vlm_label::read_batch(args, results, out, err),
            (None, None, false) => super::vlm_label::run_live(args, out, err),
            _ => Err(CliError::usage(
                "--method volt needs one of --endpoint URL (live), --write-batch FILE.jsonl (requests for vllm run-batch) or --read-batch RESULTS.jsonl (its output)",
            )),
        };
    }
    let out_dir = out_dir(args)?;
    let episodes = read_episodes(&args.path, &args.recording)?;
    let created_at = now();
    // Everything is labelled before anything is written.
    let bar = ProgressBar::new(episodes.len() as u64);
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}").unwrap().progress_chars("=> "));
    let method = clap::ValueEnum::to_possible_value(&args.method).expect("no skipped variants").get_name().to_string();
    bar.set_prefix(format!("labelling ({method})"));
    let mut proxy = match (&args.method, &args.demospeedup.policy) {
        (LabelMethod::Demospeedup, Some(path)) => Some(Proxy::open(args, path)?),
        _ => None,
    };
    let mut labelled = Vec::new();
    for episode in &episodes {
        bar.set_message(episode.id.clone());
        let fail = |e: String| CliError::file(&args.path, format!("episode {}: {e}", episode.id));
        let (labels, detail) = match args.method {
            LabelMethod::Uniform | LabelMethod::AllMaintain => {
                let kind =
                    if args.method == LabelMethod::Uniform { SegmentKind::SpeedUp } else { SegmentKind::MaintainSpeed };
                let labels = constant_labels(&episode.id, episode.fps, episode.frame_count() as u64, kind, &created_at)
                    .map_err(|e| fail(e.to_string()))?;
                (labels, serde_json::Value::Null)
            }
            LabelMethod::Sail => label_sail(episode, args, &created_at).map_err(fail)?,
            LabelMethod::Demospeedup => label_demospeedup(episode, args, proxy.as_mut(), &created_at)?,
            LabelMethod::Volt => unreachable!("handled above"),
        };
        labels_file_name(&labels.episode_id).map_err(|e| fail(e.to_string()))?;
        labelled.push((labels, detail));
        bar.inc(1);
    }
    bar.finish_and_clear();

    let output = OutputDir::create(out_dir, args.force)?;
    let mut summary = Vec::new();
    for (labels, detail) in &labelled {
        let name = labels_file_name(&labels.episode_id).expect("checked above");
        write_atomic(&output.path().join(&name), labels.to_json().as_bytes())?;
        let _ = writeln!(
            err,
            "  {}: {} frames, {} segments, {:.0}% maintain-speed",
            labels.episode_id,
            labels.frame_count,
            labels.segments.len(),
            100.0 * maintain_frames(labels) as f64 / labels.frame_count as f64
        );
        summary.push(episode_summary(labels, &name, detail.clone()));
    }
    let report = json!({"method": method, "dataset": args.path, "episodes": summary});
    write_json_atomic(&output.path().join(LABEL_REPORT), &report)?;
    let target = output.commit()?;
    let _ = writeln!(out, "{}: {} episodes labelled by {method}", target.display(), labelled.len());
    Ok(0)
}
