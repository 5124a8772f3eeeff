//! The training loop: the MSE of the ε (or clean-window) prediction on DDIM-noised action
//! windows, AdamW with decay only on weights, linear warm-up then cosine learning rate stepped
//! per batch, an EMA copy of the weights (diffusion_policy's schedule), the future-action
//! tokens dropped to the null token at random, checkpoints that resume exactly, and the loss
//! curve as CSV and PNG. Two engines take the steps: burn's autodiff and optimiser (every
//! model and device; burn-train does not build from this registry) and `volt-fused`, the
//! state network's step written out for the CPU (see docs/guide/policy.md, "Training backends").

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::ParamGroup;
use burn::module::{ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};
use volt_core::policy_math::diffusion::{ema_decay, lr_multiplier, Ddim};

use super::data::{TrainingSet, Windows};
use super::model::{Denoiser, DenoiserInput};
use super::{PolicySpec, Prediction};
use crate::PolicyError;

pub const SPEC_FILE: &str = "run.json";
pub const CHECKPOINT_DIR: &str = "checkpoints";
pub const FINAL_MODEL: &str = "model.bpk";
const STATE_FILE: &str = "state.json";
/// The fused engine's AdamW state (the burn engine's is `optimizer.bpk`).
const FUSED_OPTIMIZER_FILE: &str = "optimizer.fused";
const LOSS_CSV: &str = "loss.csv";
const LOSS_PNG: &str = "loss.png";

/// Which engine takes the training steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// burn's autodiff on the chosen device: every model, every device.
    #[default]
    Burn,
    /// `volt-fused` on the CPU: models without cameras.
    Fused,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Burn => "burn",
            Backend::Fused => "fused",
        }
    }
}

/// How a run goes, besides its spec.
pub struct TrainOptions {
    pub out: PathBuf,
    /// Continue from the run's last checkpoint.
    pub resume: bool,
    /// The burn engine's device (the fused engine runs on the CPU).
    pub device: Device,
    pub backend: Backend,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Stop (with a checkpoint to resume from) after this many steps of this invocation.
    pub stop_after: Option<u64>,
}

/// What a finished run reports.
#[derive(Clone, Debug, Serialize)]
pub struct TrainReport {
    /// Steps done so far, and whether that is the whole run (else resume it).
    pub steps: u64,
    pub finished: bool,
    pub resumed_from: u64,
    pub final_loss: f64,
    /// Mean loss over the last tenth of the steps.
    pub tail_loss: f64,
    pub seconds: f64,
    pub samples_per_second: f64,
    pub parameters: usize,
    pub backend: Backend,
}

#[derive(Serialize, Deserialize)]
struct CheckpointState {
    step: u64,
    /// Runs of earlier versions were all burn's.
    #[serde(default)]
    backend: Backend,
    /// The fused engine's shard count (its gradient sums depend on it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shards: Option<usize>,
}

/// One row of the loss curve.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct LossRow {
    pub step: u64,
    pub loss: f64,
    pub learning_rate: f64,
}

/// The ParamGroup of weights that get weight decay: linear and convolution weights, not
/// biases, norms or embeddings.
fn decayed() -> ParamGroup {
    ParamGroup::from_predicate("weight")
}

fn optimizer(spec: &PolicySpec) -> ModuleOptimizer {
    let train = &spec.preset.train;
    let adamw = |decay: f64| {
        AdamWConfig::new()
            .with_beta_1(train.adam_betas.0 as f32)
            .with_beta_2(train.adam_betas.1 as f32)
            .with_epsilon(1e-8)
            .with_weight_decay(decay as f32)
    };
    adamw(0.0).init().with_group(decayed(), adamw(train.weight_decay).build(), None)
}

/// Flattened copies of a module's float parameters, in visiting order.
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let n = value.shape().num_elements();
        self.0.push(value.reshape([n]));
    }
}

/// ema ← decay·ema + (1 − decay)·current, parameter by parameter.
struct EmaUpdate {
    current: std::vec::IntoIter<Tensor<1>>,
    decay: f64,
}

impl ModuleMapper for EmaUpdate {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let current = self.current.next().expect("the EMA model has the trained model's parameters");
        let decay = self.decay;
        param.map(|ema| {
            let dims = ema.dims();
            ema * decay + current.reshape(dims) * (1.0 - decay)
        })
    }
}

fn ema_step(ema: Denoiser, model: &Denoiser, decay: f64) -> Denoiser {
    let mut collect = Collect(Vec::new());
    model.valid().visit(&mut collect);
    ema.map(&mut EmaUpdate { current: collect.0.into_iter(), decay })
}

fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join(CHECKPOINT_DIR)
}

fn record_error(path: &Path, e: impl std::fmt::Display) -> PolicyError {
    PolicyError::file(path, format!("{e}"))
}

/// Saves a module through a temporary file renamed into place.
fn save_module<M: Module>(module: M, path: &Path) -> Result<(), PolicyError> {
    let tmp = path.with_extension("tmp.bpk");
    module.save_file(&tmp).map_err(|e| record_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| record_error(path, e))
}

/// Loads a model of `spec`'s shape from a burnpack file.
pub fn load_model(spec: &PolicySpec, path: &Path, device: &Device) -> Result<Denoiser, PolicyError> {
    let model = Denoiser::new(&spec.model, device).map_err(|e| PolicyError::file(path, e))?;
    model.try_load_file(path).map_err(|e| {
        PolicyError::file(
            path,
            format!("does not hold this run's model ({e}); was it written by another version or preset?"),
        )
    })
}

/// Reads a run's spec.
pub fn read_spec(run: &Path) -> Result<PolicySpec, PolicyError> {
    let path = run.join(SPEC_FILE);
    if !path.is_file() {
        return Err(PolicyError::file(run, format!("has no {SPEC_FILE}: give a directory written by `volt train`")));
    }
    let spec: PolicySpec = serde_json::from_value(volt_files::output::read_json(&path)?)
        .map_err(|e| PolicyError::file(&path, format!("{e}; it was not written by this version of `volt train`")))?;
    spec.check().map_err(|e| PolicyError::file(&path, format!("{e}; train the run again")))?;
    Ok(spec)
}

fn save_checkpoint(out: &Path, engine: &dyn Engine, step: u64, losses: &[LossRow]) -> Result<(), PolicyError> {
    let root = checkpoint_dir(out);
    let dir = step_dir(out, step);
    std::fs::create_dir_all(&dir).map_err(|e| record_error(&dir, e))?;
    engine.save(&dir)?;
    write_losses(out, losses)?;
    // The step goes last: a checkpoint is complete once state.json names it, and until then
    // the previous one (its own folder) is still whole. Then the older folders go.
    let state = CheckpointState { step, backend: engine.backend(), shards: engine.shards() };
    volt_files::output::write_json_atomic(&root.join(STATE_FILE), &serde_json::to_value(state).unwrap())?;
    for entry in std::fs::read_dir(&root).map_err(|e| record_error(&root, e))?.flatten() {
        let path = entry.path();
        let older = path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with(STEP_PREFIX));
        if older && path != dir && path.is_dir() {
            std::fs::remove_dir_all(&path).map_err(|e| record_error(&path, e))?;
        }
    }
    Ok(())
}

/// The engine of a run's last checkpoint, if it has one.
pub fn checkpoint_backend(out: &Path) -> Option<Backend> {
    let state = volt_files::output::read_json(&checkpoint_dir(out).join(STATE_FILE)).ok()?;
    serde_json::from_value::<CheckpointState>(state).ok().map(|s| s.backend)
}

/// The folder of step `step`'s checkpoint: model, EMA model and optimiser state.
fn step_dir(out: &Path, step: u64) -> PathBuf {
    checkpoint_dir(out).join(format!("{STEP_PREFIX}{step}"))
}

const STEP_PREFIX: &str = "step-";

fn write_losses(out: &Path, losses: &[LossRow]) -> Result<(), PolicyError> {
    let mut csv = String::from("step,loss,learning_rate\n");
    for row in losses {
        csv.push_str(&format!("{},{},{}\n", row.step, row.loss, row.learning_rate));
    }
    Ok(volt_files::output::write_atomic(&out.join(LOSS_CSV), csv.as_bytes())?)
}

/// Reads `loss.csv`.
pub fn read_losses(out: &Path) -> Result<Vec<LossRow>, PolicyError> {
    let path = out.join(LOSS_CSV);
    let mut reader = csv::Reader::from_path(&path).map_err(|e| record_error(&path, e))?;
    reader.deserialize().collect::<Result<Vec<LossRow>, _>>().map_err(|e| record_error(&path, e))
}

fn plot_losses(out: &Path, losses: &[LossRow]) -> Result<(), PolicyError> {
    let raw: Vec<(f64, f64)> = losses.iter().map(|r| (r.step as f64, r.loss)).collect();
    // A running mean over 1 % of the run shows the trend through the batch noise.
    let window = (losses.len() / 100).max(1);
    let smooth: Vec<(f64, f64)> =
        raw.windows(window).map(|w| (w[w.len() - 1].0, w.iter().map(|p| p.1).sum::<f64>() / w.len() as f64)).collect();
    volt_files::plot::line_chart(
        &out.join(LOSS_PNG),
        "diffusion policy: training loss (noise-prediction MSE)",
        "optimiser step",
        "loss",
        true,
        &[
            volt_files::plot::Line { label: "per batch", points: &raw },
            volt_files::plot::Line { label: "running mean", points: &smooth },
        ],
    )?;
    Ok(())
}

/// What every step reads.
struct StepContext<'a> {
    set: &'a TrainingSet,
    spec: &'a PolicySpec,
    ddim: &'a Ddim,
    samples: &'a [(usize, usize)],
}

/// A step's random choices: windows, timesteps, the future tokens' switch. They come from the
/// seed and the step only, so a resumed run draws what the uninterrupted one would have.
struct Draws {
    picks: Vec<(usize, usize)>,
    timesteps: Vec<usize>,
    future_on: Vec<f32>,
    /// Further draws of the step (the fused engine's noise and dropout).
    rng: fastrand::Rng,
}

fn draws(ctx: &StepContext, step: u64) -> Draws {
    let train = &ctx.spec.preset.train;
    let batch_size = train.batch_size;
    let mut rng = fastrand::Rng::with_seed(ctx.spec.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ step);
    let picks = (0..batch_size).map(|_| ctx.samples[rng.usize(..ctx.samples.len())]).collect();
    let timesteps = (0..batch_size).map(|_| rng.usize(..ctx.ddim.train_steps())).collect();
    let future_on =
        (0..batch_size).map(|_| if rng.f64() < train.future_null_probability { 0.0 } else { 1.0 }).collect();
    Draws { picks, timesteps, future_on, rng }
}

/// One engine's model, EMA model and optimiser state.
trait Engine {
    /// One optimiser step and EMA update; the batch's loss before the step.
    fn step(&mut self, ctx: &StepContext, step: u64, learning_rate: f64, ema_decay: f64) -> Result<f32, PolicyError>;
    /// Writes the model, the EMA model and the optimiser state into a checkpoint folder.
    fn save(&self, dir: &Path) -> Result<(), PolicyError>;
    fn ema_model(&self) -> Result<Denoiser, PolicyError>;
    fn parameters(&self) -> usize;
    fn backend(&self) -> Backend;
    fn shards(&self) -> Option<usize>;
}

/// burn's autodiff and AdamW on any device.
struct BurnEngine {
    /// Always present between steps (taken and put back by the optimiser's step).
    model: Option<Denoiser>,
    ema: Denoiser,
    optim: ModuleOptimizer,
    device: Device,
}

impl BurnEngine {
    fn new(spec: &PolicySpec, device: &Device) -> Result<Self, PolicyError> {
        let device = device.clone().autodiff();
        // The initial weights come from the seed too.
        device.seed(spec.seed);
        let model = Denoiser::new(&spec.model, &device).map_err(PolicyError::invalid)?;
        Ok(BurnEngine { ema: model.valid(), model: Some(model), optim: optimizer(spec), device })
    }

    fn load(spec: &PolicySpec, dir: &Path, plain: &Device) -> Result<Self, PolicyError> {
        let device = plain.clone().autodiff();
        let optimizer_path = dir.join("optimizer.bpk");
        if !optimizer_path.is_file() {
            return Err(PolicyError::file(
                dir,
                "holds no burn optimiser state (optimizer.bpk): the run was trained with --backend fused; resume it with that",
            ));
        }
        Ok(BurnEngine {
            model: Some(load_model(spec, &dir.join("model.bpk"), &device)?),
            ema: load_model(spec, &dir.join("ema.bpk"), plain)?,
            optim: optimizer(spec).load(&optimizer_path).map_err(|e| record_error(&optimizer_path, e))?,
            device,
        })
    }

    fn model(&self) -> &Denoiser {
        self.model.as_ref().expect("the model is back after every step")
    }
}

impl Engine for BurnEngine {
    fn step(&mut self, ctx: &StepContext, step: u64, learning_rate: f64, ema_decay: f64) -> Result<f32, PolicyError> {
        let (spec, device) = (ctx.spec, &self.device);
        let train = &spec.preset.train;
        let batch_size = train.batch_size;
        device.seed(spec.seed.wrapping_add(step.wrapping_mul(7919)));
        let draws = draws(ctx, step);
        let batch = ctx.set.batch(&draws.picks, &spec.model, device);
        let coefficient = |f: fn(f32) -> f32| {
            let values: Vec<f32> = draws.timesteps.iter().map(|&t| f(ctx.ddim.alphas_cumprod[t])).collect();
            Tensor::<3>::from_data(TensorData::new(values, [batch_size, 1, 1]), device)
        };
        let noise = Tensor::<3>::random(batch.actions.shape(), Distribution::Normal(0.0, 1.0), device);
        let target = match train.prediction {
            Prediction::Epsilon => noise.clone(),
            Prediction::Sample => batch.actions.clone(),
        };
        let noisy = batch.actions * coefficient(|a| a.sqrt()) + noise * coefficient(|a| (1.0 - a).sqrt());
        let timesteps: Vec<f32> = draws.timesteps.iter().map(|&t| t as f32).collect();
        let input = DenoiserInput {
            sample: noisy,
            timestep: Tensor::from_data(TensorData::new(timesteps, [batch_size]), device),
            obs: batch.obs,
            images: batch.images,
            future: batch.future,
            future_on: Tensor::from_data(TensorData::new(draws.future_on, [batch_size]), device),
        };
        let model = self.model.take().expect("the model is back after every step");
        let loss = (model.forward(input) - target).powi_scalar(2).mean();
        let loss_value: f32 = loss.clone().into_scalar();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let model = self.optim.step(learning_rate, model, grads);
        self.ema = ema_step(self.ema.clone(), &model, ema_decay);
        self.model = Some(model);
        Ok(loss_value)
    }

    fn save(&self, dir: &Path) -> Result<(), PolicyError> {
        save_module(self.model().clone(), &dir.join("model.bpk"))?;
        save_module(self.ema.clone(), &dir.join("ema.bpk"))?;
        let optim_path = dir.join("optimizer.bpk");
        let tmp = dir.join("optimizer.tmp.bpk");
        self.optim.save(&tmp).map_err(|e| record_error(&tmp, e))?;
        std::fs::rename(&tmp, &optim_path).map_err(|e| record_error(&optim_path, e))
    }

    fn ema_model(&self) -> Result<Denoiser, PolicyError> {
        Ok(self.ema.clone())
    }

    fn parameters(&self) -> usize {
        self.ema.num_params()
    }

    fn backend(&self) -> Backend {
        Backend::Burn
    }

    fn shards(&self) -> Option<usize> {
        None
    }
}

/// `volt-fused`'s step on the CPU over flat parameter vectors.
struct FusedEngine {
    config: super::model::ModelConfig,
    trainer: volt_fused::Trainer,
    params: Vec<f32>,
    ema: Vec<f32>,
    adamw: volt_fused::AdamW,
}

impl FusedEngine {
    fn trainer(spec: &PolicySpec, shards: usize) -> Result<volt_fused::Trainer, PolicyError> {
        let shape =
            super::fused::shape(&spec.model).map_err(|e| PolicyError::invalid(format!("--backend fused: {e}")))?;
        volt_fused::Trainer::new(shape, spec.preset.train.batch_size, shards)
            .map_err(|e| PolicyError::invalid(format!("--backend fused: {e}")))
    }

    fn adamw(spec: &PolicySpec, layout: &volt_fused::Layout) -> volt_fused::AdamW {
        let train = &spec.preset.train;
        let betas = (train.adam_betas.0 as f32, train.adam_betas.1 as f32);
        volt_fused::AdamW::new(layout, betas, 1e-8, train.weight_decay as f32)
    }

    fn new(spec: &PolicySpec, shards: usize) -> Result<Self, PolicyError> {
        let trainer = Self::trainer(spec, shards)?;
        // The same initial weights as the burn engine's: burn draws them from the seed.
        let device = Device::default();
        device.seed(spec.seed);
        let model = Denoiser::new(&spec.model, &device).map_err(PolicyError::invalid)?;
        let params = super::fused::flatten(&model, trainer.layout()).map_err(PolicyError::invalid)?;
        Ok(FusedEngine {
            config: spec.model.clone(),
            adamw: Self::adamw(spec, trainer.layout()),
            ema: params.clone(),
            params,
            trainer,
        })
    }

    fn load(spec: &PolicySpec, dir: &Path, shards: usize) -> Result<Self, PolicyError> {
        let trainer = Self::trainer(spec, shards)?;
        let device = Device::default();
        let read = |name: &str| -> Result<Vec<f32>, PolicyError> {
            let path = dir.join(name);
            let model = load_model(spec, &path, &device)?;
            super::fused::flatten(&model, trainer.layout()).map_err(|e| PolicyError::file(&path, e))
        };
        let (params, ema) = (read("model.bpk")?, read("ema.bpk")?);
        let mut adamw = Self::adamw(spec, trainer.layout());
        let path = dir.join(FUSED_OPTIMIZER_FILE);
        if !path.is_file() {
            return Err(PolicyError::file(
                dir,
                format!(
                    "holds no {FUSED_OPTIMIZER_FILE}: the run was trained with --backend burn; resume it with that"
                ),
            ));
        }
        let (time, moment_1, moment_2) = read_fused_optimizer(&path, trainer.layout().len)?;
        adamw.restore(time, moment_1, moment_2).map_err(|e| PolicyError::file(&path, e.to_string()))?;
        Ok(FusedEngine { config: spec.model.clone(), trainer, params, ema, adamw })
    }

    fn model(&self, values: &[f32]) -> Result<Denoiser, PolicyError> {
        super::fused::to_model(&self.config, self.trainer.layout(), values, &Device::default())
            .map_err(PolicyError::invalid)
    }
}

impl Engine for FusedEngine {
    fn step(&mut self, ctx: &StepContext, step: u64, learning_rate: f64, ema_decay: f64) -> Result<f32, PolicyError> {
        let spec = ctx.spec;
        let mut draws = draws(ctx, step);
        let Windows { obs, actions, future, .. } = ctx.set.windows(&draws.picks, &spec.model);
        let noise = super::proxy::normal_noise(&mut draws.rng, actions.len());
        let window = actions.len() / draws.picks.len();
        let mut sample = vec![0.0; actions.len()];
        for (b, &t) in draws.timesteps.iter().enumerate() {
            let alpha = ctx.ddim.alphas_cumprod[t];
            let (signal, spread) = (alpha.sqrt(), (1.0 - alpha).sqrt());
            for i in b * window..(b + 1) * window {
                sample[i] = actions[i] * signal + noise[i] * spread;
            }
        }
        let target = match spec.preset.train.prediction {
            Prediction::Epsilon => &noise,
            Prediction::Sample => &actions,
        };
        let timesteps: Vec<f32> = draws.timesteps.iter().map(|&t| t as f32).collect();
        let batch = volt_fused::Batch {
            sample: &sample,
            timestep: &timesteps,
            obs: &obs,
            future: &future,
            future_on: &draws.future_on,
            target,
        };
        let dropout_seed = draws.rng.u64(..);
        let loss = self
            .trainer
            .loss_and_gradients(&self.params, &batch, Some(dropout_seed))
            .map_err(|e| PolicyError::invalid(format!("fused training step: {e}")))?;
        self.adamw
            .step(&mut self.params, self.trainer.gradients(), learning_rate)
            .map_err(|e| PolicyError::invalid(format!("fused optimiser step: {e}")))?;
        volt_fused::ema_update(&mut self.ema, &self.params, ema_decay);
        Ok(loss as f32)
    }

    fn save(&self, dir: &Path) -> Result<(), PolicyError> {
        save_module(self.model(&self.params)?, &dir.join("model.bpk"))?;
        save_module(self.model(&self.ema)?, &dir.join("ema.bpk"))?;
        let mut bytes = Vec::with_capacity(FUSED_HEADER + 8 * self.params.len());
        bytes.extend_from_slice(FUSED_MAGIC);
        bytes.extend_from_slice(&self.adamw.time.to_le_bytes());
        bytes.extend_from_slice(&(self.params.len() as u64).to_le_bytes());
        for m in [&self.adamw.moment_1, &self.adamw.moment_2] {
            bytes.extend(m.iter().flat_map(|v| v.to_le_bytes()));
        }
        Ok(volt_files::output::write_atomic(&dir.join(FUSED_OPTIMIZER_FILE), &bytes)?)
    }

    fn ema_model(&self) -> Result<Denoiser, PolicyError> {
        self.model(&self.ema)
    }

    fn parameters(&self) -> usize {
        self.params.len()
    }

    fn backend(&self) -> Backend {
        Backend::Fused
    }

    fn shards(&self) -> Option<usize> {
        Some(self.trainer.shard_count())
    }
}

/// `optimizer.fused`: magic, steps taken (u64), parameter count (u64), then both moments as
/// little-endian f32.
const FUSED_MAGIC: &[u8; 8] = b"VOLTADW1";
const FUSED_HEADER: usize = 24;

fn read_fused_optimizer(path: &Path, parameters: usize) -> Result<(u64, Vec<f32>, Vec<f32>), PolicyError> {
    let bytes = std::fs::read(path).map_err(|e| record_error(path, e))?;
    if bytes.len() < FUSED_HEADER || &bytes[..8] != FUSED_MAGIC {
        return Err(PolicyError::file(path, "is not a fused optimiser state (bad header); train the run again"));
    }
    let word = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    let (time, count) = (word(8), word(16));
    if count != parameters as u64 {
        return Err(PolicyError::file(
            path,
            format!("holds {count} parameters' moments where this run's model has {parameters}; train the run again"),
        ));
    }
    if bytes.len() != FUSED_HEADER + 8 * parameters {
        return Err(PolicyError::file(
            path,
            format!(
                "is {} bytes where {parameters} parameters' moments take {}; the file is cut or corrupt",
                bytes.len(),
                FUSED_HEADER + 8 * parameters
            ),
        ));
    }
    let floats = |at: usize| -> Vec<f32> {
        bytes[at..at + 4 * parameters]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect()
    };
    Ok((time, floats(FUSED_HEADER), floats(FUSED_HEADER + 4 * parameters)))
}

/// Trains (or resumes) a run of `spec` on `set`, writing into `options.out`.
pub fn train(set: &TrainingSet, spec: &PolicySpec, options: &TrainOptions) -> Result<TrainReport, PolicyError> {
    let out = &options.out;
    std::fs::create_dir_all(out).map_err(|e| record_error(out, e))?;
    let train = &spec.preset.train;
    let ddim = Ddim::squaredcos_cap_v2(train.train_diffusion_steps, train.inference_steps)
        .map_err(|e| PolicyError::invalid(format!("preset {}: {e}", spec.preset.name)))?;

    let mut losses = Vec::new();
    let mut start = 0;
    let state_path = checkpoint_dir(out).join(STATE_FILE);
    let mut engine: Box<dyn Engine> = if options.resume && state_path.is_file() {
        let saved = read_spec(out)?;
        // The weights go with the normalisers and columns they were trained with: a resumed
        // run must see the same data the same way (only its planned steps may grow).
        let differs = [
            ("preset", saved.preset != spec.preset),
            ("model", saved.model != spec.model),
            ("observation layout", saved.obs != spec.obs),
            ("action columns", saved.action_columns != spec.action_columns),
            ("actions (--actions)", saved.actions != spec.actions),
            ("action space (--action-space)", saved.action_space != spec.action_space),
            ("relative actions (--action-frame)", saved.relative_actions != spec.relative_actions),
            ("observation normaliser (the data)", saved.obs_normalizer != spec.obs_normalizer),
            (
                "action normaliser (the data, --labels/--rates/--uniform)",
                saved.action_normalizer != spec.action_normalizer,
            ),
            ("seed", saved.seed != spec.seed),
        ];
        if let Some((what, _)) = differs.iter().find(|(_, differs)| *differs) {
            return Err(PolicyError::file(
                &out.join(SPEC_FILE),
                format!(
                    "the run was started with another {what}; resume with the same dataset and options or use a new --out"
                ),
            ));
        }
        let state: CheckpointState = serde_json::from_value(volt_files::output::read_json(&state_path)?)
            .map_err(|e| record_error(&state_path, e))?;
        if state.backend != options.backend {
            return Err(PolicyError::file(
                &state_path,
                format!(
                    "the run was trained with the {} backend; resume it with --backend {}",
                    state.backend.name(),
                    state.backend.name()
                ),
            ));
        }
        // Runs of earlier versions kept one checkpoint in the folder itself.
        let dir = Some(step_dir(out, state.step)).filter(|d| d.is_dir()).unwrap_or_else(|| checkpoint_dir(out));
        losses = read_losses(out)?;
        losses.retain(|r| r.step < state.step);
        start = state.step;
        match state.backend {
            Backend::Burn => Box::new(BurnEngine::load(spec, &dir, &options.device)?),
            Backend::Fused => {
                let shards = state.shards.unwrap_or_else(volt_fused::default_shards);
                Box::new(FusedEngine::load(spec, &dir, shards)?)
            }
        }
    } else if options.resume {
        return Err(PolicyError::file(out, "has no checkpoint to resume from; drop --resume to start the run"));
    } else {
        // A fresh run: an earlier run's final model or checkpoints in --out would otherwise be
        // exported, or resumed, as this one's.
        let stale_model = out.join(FINAL_MODEL);
        if stale_model.is_file() {
            std::fs::remove_file(&stale_model).map_err(|e| record_error(&stale_model, e))?;
        }
        let stale_checkpoints = checkpoint_dir(out);
        if stale_checkpoints.is_dir() {
            std::fs::remove_dir_all(&stale_checkpoints).map_err(|e| record_error(&stale_checkpoints, e))?;
        }
        match options.backend {
            Backend::Burn => Box::new(BurnEngine::new(spec, &options.device)?),
            Backend::Fused => Box::new(FusedEngine::new(spec, volt_fused::default_shards())?),
        }
    };
    volt_files::output::write_json_atomic(&out.join(SPEC_FILE), &serde_json::to_value(spec).unwrap())?;

    let samples = set.samples();
    let ctx = StepContext { set, spec, ddim: &ddim, samples: &samples };
    let total = spec.total_steps;
    let batch_size = train.batch_size;
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps, {msg}, eta {eta}")
                .unwrap()
                .progress_chars("=> "),
        );
        bar.set_prefix("training");
        bar.set_position(start);
        bar
    });
    let began = Instant::now();
    let end = options.stop_after.map_or(total, |n| (start + n).min(total));
    for step in start..end {
        let learning_rate = train.learning_rate * lr_multiplier(step, train.warmup_steps, total);
        let decay = ema_decay(step, train.ema_inv_gamma, train.ema_power, train.ema_max_decay);
        let loss_value = engine.step(&ctx, step, learning_rate, decay)?;
        if !loss_value.is_finite() {
            return Err(PolicyError::invalid(format!(
                "the loss became {loss_value} at step {step}: lower the learning rate (preset {})",
                spec.preset.name
            )));
        }
        losses.push(LossRow { step, loss: loss_value as f64, learning_rate });
        if let Some(bar) = &bar {
            bar.set_position(step + 1);
            bar.set_message(format!("loss {loss_value:.4}"));
        }
        let done = step + 1;
        if done % train.checkpoint_every == 0 && done < end {
            save_checkpoint(out, engine.as_ref(), done, &losses)?;
        }
    }
    if let Some(bar) = bar {
        bar.finish();
    }
    let seconds = began.elapsed().as_secs_f64();
    save_checkpoint(out, engine.as_ref(), end, &losses)?;
    let finished = end == total;
    if finished {
        save_module(engine.ema_model()?, &out.join(FINAL_MODEL))?;
    }
    if !losses.is_empty() {
        // The run is done and loss.csv holds the curve: a failed plot is no failed training.
        if let Err(e) = plot_losses(out, &losses) {
            eprintln!("warning: the loss plot was not drawn: {e}");
        }
    }
    let tail = &losses[losses.len() - (losses.len() / 10).max(1).min(losses.len())..];
    let ran = end.saturating_sub(start);
    Ok(TrainReport {
        steps: end,
        finished,
        resumed_from: start,
        final_loss: losses.last().map_or(f64::NAN, |r| r.loss),
        tail_loss: tail.iter().map(|r| r.loss).sum::<f64>() / tail.len().max(1) as f64,
        seconds,
        samples_per_second: (ran * batch_size as u64) as f64 / seconds.max(1e-9),
        parameters: engine.parameters(),
        backend: engine.backend(),
    })
}
