//! `volt train` and `volt export`: a dataset (resampled on the fly as asked) into training
//! samples, the training loop, and the ONNX export of the finished run (with an optional
//! check against the burn model in ONNX Runtime).

use clap::Args;
use std::collections::BTreeMap;

use burn::prelude::*;
use volt_core::episode::Episode;
use volt_core::resample::speedup::Speedup;
use volt_core::sim::tasks::Layout;

use super::dataset::RecordingArgs;
use super::prelude::*;
use super::resample::labels_for;
use volt_datasets::frames::rgb_frames;
use volt_datasets::sim_dir::{read_layouts, SIM_FILE};
use volt_datasets::Dataset;
use volt_policy::check::{compare_with_onnx, device};
use volt_policy::data::{SetOptions, SourceEpisode, TrainingSet};
use volt_policy::train::{checkpoint_backend, load_model, read_spec, Backend, TrainOptions, FINAL_MODEL};
use volt_policy::{onnx, onnx_runtime, ActionSource, ActionSpace, PolicySpec, Preset};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// The dataset: MCAP (a file or a directory of them), LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    /// The run directory (run.json, checkpoints/, loss.csv, loss.png, model.bpk).
    #[arg(long)]
    pub out: PathBuf,
    /// paper (the paper's policy, for a GPU) or cpu (small, trains on 2 cores in minutes).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Optimiser steps (default: the preset's: 1000 epochs for paper, 3000 steps for cpu).
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub learning_rate: Option<f64>,
    /// What the network predicts: epsilon (the noise, the paper's) or sample (the clean action
    /// window); default: the preset's.
    #[arg(long, value_parser = ["epsilon", "sample"])]
    pub prediction: Option<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train on the dataset resampled by these labels (a directory of <episode id>.labels.json)
    /// with --rates: VOLT (or SAIL, DemoSpeedup...), every version of every demo.
    #[arg(long, conflicts_with = "uniform")]
    pub labels: Option<PathBuf>,
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: Rates,
    /// Steps over which the rate changes at a label boundary.
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// Train on Demo-D: every demo split into N versions keeping every N-th step.
    #[arg(long)]
    pub uniform: Option<usize>,
    /// Add the simulated scene's initial object poses (from sim.json) to the observation: a
    /// state-only policy cannot find randomised objects from joints alone.
    #[arg(long)]
    pub object_poses: bool,
    /// Add each object's initial position relative to the hand's tool centre point (object −
    /// hand, m) to the observation: the reach as one feature. Implies --object-poses and
    /// --hand-pose.
    #[arg(long)]
    pub object_offsets: bool,
    /// Add the hand's pose (tool centre point position and orientation, by forward kinematics
    /// of the joints) to the observation, as robomimic's low-dimensional observations do.
    #[arg(long)]
    pub hand_pose: bool,
    /// What the policy learns to output: `commanded` (the recorded command that led to each
    /// next kept state; the default when every episode records commands, as simulated demos
    /// do) or `reached` (that state itself, the paper's choice).
    #[arg(long, value_parser = ["commanded", "reached"])]
    pub actions: Option<String>,
    /// relative: the joints' actions are learned as offsets from the latest observed joint
    /// positions (the gripper stays absolute); absolute: as the positions themselves.
    #[arg(long, default_value = "relative", value_parser = ["relative", "absolute"])]
    pub action_frame: String,
    /// joints: the actions are the arm's joint targets (the paper's); cartesian: the hand's
    /// target pose (tool centre point and orientation; relative: its position as an offset from
    /// the observed hand), which `volt deploy` turns into joint targets by inverse kinematics.
    /// Implies --hand-pose.
    #[arg(long, default_value = "joints", value_parser = ["joints", "cartesian"])]
    pub action_space: String,
    /// Train on the episodes of this simulated task only (sim.json names each episode's task).
    #[arg(long)]
    pub task: Option<String>,
    /// Cameras the policy sees, comma-separated (default: every camera with the paper preset,
    /// none with cpu); "none" for none.
    #[arg(long)]
    pub cameras: Option<String>,
    /// Continue from the run's last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Stop after this many steps (checkpointed; continue with --resume): training in slices.
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// The burn device: cpu (flex), wgpu or cuda (built with `--features wgpu|cuda`).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// The engine of the training steps (docs/guide/policy.md, "Training backends").
    #[arg(long, value_enum, default_value_t = TrainBackend::Auto)]
    pub backend: TrainBackend,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// A run directory written by `volt train`.
    pub run: PathBuf,
    /// The ONNX file to write.
    #[arg(long)]
    pub onnx: PathBuf,
    /// Also run the file in ONNX Runtime and compare a whole 10-step chunk with the burn model.
    #[arg(long)]
    pub check: bool,
    /// libonnxruntime.so (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/ of the checkout).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

/// Which engine trains the policy.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainBackend {
    /// A resumed run's own engine; else fused where it applies (the CPU, a model without
    /// cameras), else burn.
    Auto,
    /// The state network's step written out over sgemm (volt-fused): CPU only, no cameras.
    Fused,
    /// burn's autodiff: every model, every --device.
    Burn,
}

/// Episodes resampled as a training run asks: every version of every demo.
pub(crate) struct Resampled {
    pub episodes: Vec<Episode>,
    /// For each, its place among the dataset's episodes.
    pub sources: Vec<usize>,
}

/// Resamples `episodes` by `speedup_of` each (×1 still pairs each step with the next state),
/// with `actions` as the action column.
pub(crate) fn resample_all<'a>(
    episodes: &[&'a Episode],
    actions: ActionSource,
    mut speedup_of: impl FnMut(&'a Episode) -> Result<Speedup<'a>, CliError>,
) -> Result<Resampled, CliError> {
    let mut out = Resampled { episodes: Vec::new(), sources: Vec::new() };
    for (k, episode) in episodes.iter().enumerate() {
        let speedup = speedup_of(episode)?;
        let map = speedup
            .index_map(episode.frame_count() as u64, episode.fps)
            .map_err(|e| CliError::usage(format!("episode {}: {e}", episode.id)))?;
        for version in &map.versions {
            if version.steps.len() >= 2 {
                let mut resampled = episode.resampled(version);
                if actions == ActionSource::Commanded {
                    resampled.action = Some(episode.commanded_actions(version).ok_or_else(|| {
                        CliError::usage(format!(
                            "episode {}: --actions commanded, but it records no commands; use --actions reached",
                            episode.id
                        ))
                    })?);
                }
                out.episodes.push(resampled);
                out.sources.push(k);
            }
        }
    }
    if out.episodes.is_empty() && !episodes.is_empty() {
        return Err(CliError::usage(
            "every episode resampled to fewer than 2 steps: the speed-up (--uniform or --rates) is too high for demos this short; give a lower one",
        ));
    }
    Ok(out)
}

/// Camera images of the policy's size for every step of `resampled`, decoded once per source.
fn camera_images(
    dataset: &Dataset,
    resampled: &Resampled,
    chosen: &[usize],
    cameras: &[String],
    size: (usize, usize),
) -> Result<Vec<Vec<Vec<image::RgbImage>>>, CliError> {
    let episodes = dataset.episodes();
    let mut decoded: BTreeMap<usize, Vec<Vec<image::RgbImage>>> = BTreeMap::new();
    let mut out = Vec::with_capacity(resampled.episodes.len());
    for (episode, &k) in resampled.episodes.iter().zip(&resampled.sources) {
        let source = chosen[k];
        if let std::collections::btree_map::Entry::Vacant(slot) = decoded.entry(source) {
            let all: Vec<usize> = (0..episodes[source].frame_count()).collect();
            let mut per_camera = Vec::new();
            for camera in cameras {
                let frames = rgb_frames(dataset, source, camera, &all)?;
                per_camera.push(
                    frames
                        .iter()
                        .map(|f| {
                            image::imageops::resize(
                                f,
                                size.0 as u32,
                                size.1 as u32,
                                image::imageops::FilterType::Triangle,
                            )
                        })
                        .collect(),
                );
            }
            slot.insert(per_camera);
        }
        let frames = episode.source_frames();
        out.push(decoded[&source].iter().map(|camera| frames.iter().map(|&f| camera[f].clone()).collect()).collect());
    }
    Ok(out)
}

/// The cameras the policy sees: asked for by name, or the preset's default (the first
/// episode's); every episode must have them.
fn chosen_cameras(asked: Option<&str>, preset: &Preset, episodes: &[&Episode]) -> Result<Vec<String>, CliError> {
    let names: Vec<String> = match asked {
        Some("none") => Vec::new(),
        Some(list) => list.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect(),
        None if preset.name == "paper" => episodes[0].cameras.iter().map(|c| c.name.clone()).collect(),
        None => Vec::new(),
    };
    for episode in episodes {
        let available: Vec<&str> = episode.cameras.iter().map(|c| c.name.as_str()).collect();
        if let Some(missing) = names.iter().find(|n| !available.contains(&n.as_str())) {
            return Err(CliError::usage(format!(
                "--cameras: episode {} has no camera \"{missing}\" (it has: {}); give cameras every episode has, or none",
                episode.id,
                if available.is_empty() { "none".to_string() } else { available.join(", ") }
            )));
        }
    }
    Ok(names)
}

/// What `volt train` needs, assembled: the training set and the spec.
pub(crate) struct Prepared {
    pub set: TrainingSet,
    pub spec: PolicySpec,
}

/// Reads and resamples the dataset, fits the normalisers and fills in the spec.
pub(crate) fn prepare(args: &TrainArgs) -> Result<Prepared, CliError> {
    let mut preset = Preset::named(&args.preset).map_err(|e| CliError::usage(format!("--preset: {e}")))?;
    if let Some(b) = args.batch_size {
        preset.train.batch_size = b.max(1);
    }
    if let Some(lr) = args.learning_rate {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(CliError::usage(format!(
                "--learning-rate {lr}: give a finite rate above 0 (the paper's is 1e-4)"
            )));
        }
        preset.train.learning_rate = lr;
    }
    if let Some(prediction) = &args.prediction {
        preset.train.prediction = prediction.parse().map_err(|e| CliError::usage(format!("--prediction: {e}")))?;
    }
    let object_poses = args.object_poses || args.object_offsets;
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let layouts: BTreeMap<String, Layout> =
        if args.path.join(SIM_FILE).is_file() { read_layouts(&args.path)? } else { BTreeMap::new() };
    let mut chosen: Vec<usize> = (0..dataset.episodes().len()).collect();
    if let Some(task) = &args.task {
        let task: volt_core::sim::tasks::TaskKind =
            task.parse().map_err(|e| CliError::usage(format!("--task: {e}")))?;
        let all = dataset.episodes();
        chosen.retain(|&k| layouts.get(&all[k].id).is_some_and(|l| l.task == task));
        if chosen.is_empty() {
            return Err(CliError::file(&args.path, format!("has no {} episodes (by its {SIM_FILE})", task.name())));
        }
    }
    let all = dataset.episodes();
    let episodes: Vec<&Episode> = chosen.iter().map(|&k| all[k]).collect();
    let first = *episodes.first().ok_or_else(|| CliError::file(&args.path, "has no episodes"))?;
    if object_poses {
        let tasks: std::collections::BTreeSet<&str> =
            episodes.iter().filter_map(|e| layouts.get(&e.id)).map(|l| l.task.name()).collect();
        if tasks.len() > 1 {
            return Err(CliError::file(
                &args.path,
                format!(
                    "mixes tasks ({}): object poses differ per task; train on one with --task NAME",
                    tasks.into_iter().collect::<Vec<_>>().join(", ")
                ),
            ));
        }
    }
    let rates = args.rates;
    let labels: Vec<Labels> = match &args.labels {
        Some(dir) => episodes.iter().map(|e| labels_for(dir, e, episodes.len() == 1)).collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    let actions = match args.actions.as_deref() {
        Some("reached") => ActionSource::Reached,
        Some(_) => ActionSource::Commanded,
        None if episodes.iter().all(|e| e.commanded.is_some()) => ActionSource::Commanded,
        None => ActionSource::Reached,
    };
    let mut next = 0;
    let resampled = resample_all(&episodes, actions, |_| {
        let k = next;
        next += 1;
        Ok(match (&args.labels, args.uniform) {
            (Some(_), _) => Speedup::Labels(&labels[k], rates, args.ramp),
            (None, Some(n)) if n >= 1 => Speedup::Uniform(n),
            (None, Some(_)) => return Err(CliError::usage("--uniform: give a rate of at least 1")),
            (None, None) => Speedup::Original,
        })
    })?;
    if object_poses && layouts.is_empty() {
        return Err(CliError::file(
            &args.path,
            format!("has no {SIM_FILE}: --object-poses and --object-offsets need simulated demos (volt sim demos)"),
        ));
    }
    let cameras = chosen_cameras(args.cameras.as_deref(), &preset, &episodes)?;
    let images = if cameras.is_empty() {
        None
    } else {
        Some(camera_images(&dataset, &resampled, &chosen, &cameras, preset.image_size_px)?)
    };
    let sources: Vec<SourceEpisode> = resampled
        .episodes
        .iter()
        .enumerate()
        .map(|(i, episode)| SourceEpisode {
            episode,
            layout: layouts.get(&episode.id),
            images: images.as_ref().map(|all| all[i].clone()),
        })
        .collect();
    let draft = preset.model(0, 0, &cameras);
    let action_space: ActionSpace =
        args.action_space.parse().map_err(|e| CliError::usage(format!("--action-space: {e}")))?;
    let options = SetOptions {
        hand_pose: args.hand_pose,
        object_poses,
        object_offsets: args.object_offsets,
        relative: args.action_frame == "relative",
        action_space,
        obs_horizon: preset.obs_horizon,
        pred_horizon: preset.pred_horizon,
    };
    let set = TrainingSet::new(&sources, options, draft.image.clone()).map_err(|e| CliError::file(&args.path, e))?;
    let model = preset.model(set.obs.width(), set.action_columns.len(), &cameras);
    let samples = set.samples().len() as u64;
    let total_steps = match (args.steps, preset.epochs) {
        (Some(steps), _) => steps,
        (None, Some(epochs)) => epochs * samples.div_ceil(preset.train.batch_size as u64),
        (None, None) => preset.train.steps,
    }
    .max(1);
    // The simulated cameras as recorded, in the policy's order.
    let sim_cameras = if cameras.is_empty() || layouts.is_empty() {
        Vec::new()
    } else {
        let recorded = volt_datasets::sim_dir::read_cameras(&args.path)?;
        cameras.iter().filter_map(|name| recorded.iter().find(|c| &c.name == name).cloned()).collect()
    };
    let spec = PolicySpec {
        model,
        obs: set.obs.clone(),
        action_columns: set.action_columns.clone(),
        actions,
        action_space,
        relative_actions: set.relative.clone(),
        obs_normalizer: set.obs_normalizer.clone(),
        action_normalizer: set.action_normalizer.clone(),
        task: first.task.clone(),
        sim_task: layouts.get(&first.id).map(|l| l.task.name().to_string()),
        sim_cameras,
        dataset: args.path.display().to_string(),
        seed: args.seed,
        total_steps,
        preset,
    };
    Ok(Prepared { set, spec })
}

pub(crate) fn train(args: &TrainArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let device = device(&args.device)?;
    let Prepared { set, spec } = prepare(args)?;
    if !args.json {
        writeln!(
            err,
            "{}: {} demos, {} samples; preset {} ({} layers × {}, H {}), obs {} values{}, actions {}; {} steps of {}",
            args.path.display(),
            set.demos.len(),
            set.samples().len(),
            spec.preset.name,
            spec.model.layers,
            spec.model.width,
            spec.model.pred_horizon,
            spec.model.obs_dim,
            spec.model.image.as_ref().map_or(String::new(), |i| format!(" + cameras {}", i.cameras.join(", "))),
            spec.model.action_dim,
            spec.total_steps,
            spec.preset.train.batch_size,
        )
        .ok();
    }
    let resumed_backend = args.resume.then(|| checkpoint_backend(&args.out)).flatten();
    let backend = match args.backend {
        TrainBackend::Burn => Backend::Burn,
        TrainBackend::Fused => Backend::Fused,
        // A resumed run keeps its engine (the optimiser states differ).
        TrainBackend::Auto if resumed_backend.is_some() => resumed_backend.unwrap_or_default(),
        TrainBackend::Auto if args.device == "cpu" && spec.model.image.is_none() => Backend::Fused,
        TrainBackend::Auto => Backend::Burn,
    };
    if backend == Backend::Fused && args.device != "cpu" {
        return Err(CliError::usage(format!(
            "--backend fused runs on the CPU; drop --device {} or use --backend burn",
            args.device
        )));
    }
    let options = TrainOptions {
        out: args.out.clone(),
        resume: args.resume,
        device,
        backend,
        progress: !args.quiet && !args.json,
        stop_after: args.stop_after,
    };
    let report = volt_policy::train::train(&set, &spec, &options)?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report).unwrap()).ok();
    } else {
        writeln!(
            out,
            "trained {} steps{} in {:.1} s ({:.0} samples/s): loss {:.4} (last tenth {:.4}); {} parameters; {}",
            report.steps,
            if report.resumed_from > 0 { format!(" (resumed at {})", report.resumed_from) } else { String::new() },
            report.seconds,
            report.samples_per_second,
            report.final_loss,
            report.tail_loss,
            report.parameters,
            if report.finished {
                format!("EMA model in {}", args.out.join(FINAL_MODEL).display())
            } else {
                format!("stopped at step {} of {}: continue with --resume", report.steps, spec.total_steps)
            }
        )
        .ok();
    }
    Ok(0)
}

pub(crate) fn export(args: &ExportArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let spec = read_spec(&args.run)?;
    let weights = args.run.join(FINAL_MODEL);
    if !weights.is_file() {
        return Err(CliError::file(
            &args.run,
            format!("has no {FINAL_MODEL}: the run has not finished; resume it with `volt train … --resume`"),
        ));
    }
    let model = load_model(&spec, &weights, &Device::default())?;
    let bytes = onnx::export(&model, &spec);
    write_atomic(&args.onnx, &bytes)?;
    writeln!(
        out,
        "{}: {} bytes, opset {}, inputs {}",
        args.onnx.display(),
        bytes.len(),
        onnx::OPSET,
        onnx::input_names(&spec).join(", ")
    )
    .ok();
    if args.check {
        let library = onnx_runtime::find_library(args.onnxruntime.as_deref())?;
        let mut policy = onnx_runtime::OnnxPolicy::open(&args.onnx, &library, 1)?;
        let worst = compare_with_onnx(&spec, &model, &mut policy).map_err(|e| CliError::file(&args.onnx, e))?;
        let ok = worst <= 1e-4;
        writeln!(
            out,
            "check: ONNX Runtime vs burn over {} DDIM steps of a chunk (with and without EAG): max |Δ| = {worst:.2e} ({})",
            spec.preset.train.inference_steps,
            if ok { "within 1e-4" } else { "OVER 1e-4" }
        )
        .ok();
        if !ok {
            return Ok(1);
        }
    }
    Ok(0)
}
