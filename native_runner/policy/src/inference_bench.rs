//! `volt bench inference`: the policy's performance figures — the latency of one action chunk
//! (10 DDIM steps) through ONNX Runtime and through burn for the same untrained `paper` model
//! (state only, and with two 224×224 cameras), training throughput of both presets, and the
//! 1 kHz control tick of the core (interpolation + limit shaping).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use serde_json::{json, Value};
use volt_core::policy_math::diffusion::Ddim;
use volt_core::robot::control::{ControlConfig, LimitShaper, TargetInterpolator};
use volt_core::robot::{JOINTS, PANDA_LIMITS};
use volt_core::sim::demonstrator::start_configuration;
use volt_files::output::{write_atomic, write_json_atomic};

use crate::check::random_query;
use crate::deploy::delay_steps;
use crate::model::{Denoiser, DenoiserInput};
use crate::onnx_runtime::{default_threads, find_library, OnnxPolicy};
use crate::sampler::{sample_chunk, BurnPredictor, NoisePredictor};
use crate::{onnx, percentiles, PolicyError, PolicySpec, Preset};

/// A benchmark run as asked for.
#[derive(Clone, Debug)]
pub struct InferenceBenchSpec {
    /// Chunks timed per model (burn runs a quarter as many).
    pub chunks: usize,
    /// ONNX Runtime's intra-op threads (None: every core).
    pub threads: Option<usize>,
    /// Training steps timed per preset.
    pub train_steps: usize,
    /// Control ticks timed.
    pub ticks: usize,
    /// Where the figures go as JSON too.
    pub json: Option<PathBuf>,
    /// libonnxruntime.so (None: the default places).
    pub onnxruntime: Option<PathBuf>,
}

/// Milliseconds per chunk of `chunks` chunks (random queries; with `eag`, guided: two passes a
/// step), after two that warm the session up.
pub fn chunk_latencies(
    predictor: &mut dyn NoisePredictor,
    spec: &PolicySpec,
    chunks: usize,
    eag: bool,
) -> Result<Vec<f64>, String> {
    let train = &spec.preset.train;
    let ddim =
        Ddim::squaredcos_cap_v2(train.train_diffusion_steps, train.inference_steps).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(chunks);
    for k in 0..chunks + 2 {
        let query = random_query(spec, k as u64, eag);
        let started = Instant::now();
        sample_chunk(predictor, spec, &ddim, &query)?;
        // The first two warm the caches and the allocator up.
        if k >= 2 {
            out.push(started.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(out)
}

/// Times everything, printing the figures to `out` (and writing them as JSON when asked).
pub fn run(spec: &InferenceBenchSpec, out: &mut dyn Write) -> Result<(), PolicyError> {
    let chunks = chunk_figures(spec, out)?;
    writeln!(out, "training throughput (flex CPU backend, synthetic batches):").ok();
    let mut training = Vec::new();
    for preset in [Preset::cpu(), Preset::paper()] {
        let samples_per_s = training_throughput(&PolicySpec::untrained(preset.clone(), &[]), spec.train_steps)?;
        writeln!(out, "  {:<6} batch {:>3}: {samples_per_s:8.0} samples/s", preset.name, preset.train.batch_size).ok();
        training.push(json!({"preset": preset.name, "samples_per_s": samples_per_s}));
    }
    let mut ticks = control_ticks(spec.ticks);
    let (t50, t99) = percentiles(&mut ticks);
    writeln!(
        out,
        "1 kHz control tick (interpolation + limit shaping): p50 {:.2} µs, p99 {:.2} µs",
        t50 * 1e3,
        t99 * 1e3
    )
    .ok();
    if let Some(path) = &spec.json {
        write_json_atomic(
            path,
            &json!({"chunks": chunks, "training": training, "control_tick_us_p50": t50 * 1e3, "control_tick_us_p99": t99 * 1e3}),
        )?;
    }
    Ok(())
}

/// The chunk latencies of the untrained `paper` model, state only and with two cameras, each
/// unguided and guided: printed, and as JSON rows.
fn chunk_figures(spec: &InferenceBenchSpec, out: &mut dyn Write) -> Result<Vec<Value>, PolicyError> {
    let library = find_library(spec.onnxruntime.as_deref())?;
    let threads = spec.threads.unwrap_or_else(default_threads);
    let device = Device::default();
    let dir = tempfile::tempdir().map_err(|e| PolicyError::invalid(format!("a temporary directory: {e}")))?;
    writeln!(
        out,
        "chunk latency: 32 actions (paper: H 32) × 10 DDIM steps, {} chunks each, {threads} ONNX Runtime thread(s); periods: the p50 in 20 Hz periods, rounded up (volt deploy's default inference delay)",
        spec.chunks
    )
    .ok();
    let cameras = ["front".to_string(), "wrist".to_string()];
    let mut rows = Vec::new();
    for (name, cams) in [("paper, state", &cameras[..0]), ("paper, 2 cameras 224×224", &cameras[..])] {
        let policy = PolicySpec::untrained(Preset::paper(), cams);
        device.seed(0);
        let model = Denoiser::new(&policy.model, &device).map_err(PolicyError::Invalid)?;
        let path = dir.path().join("bench.onnx");
        write_atomic(&path, &onnx::export(&model, &policy))?;
        let mut ort = OnnxPolicy::open(&path, &library, threads)?;
        for eag in [false, true] {
            let label = format!("{name}{}", if eag { ", EAG (2 passes a step)" } else { "" });
            let mut ort_ms = chunk_latencies(&mut ort, &policy, spec.chunks, eag).map_err(PolicyError::Invalid)?;
            let mut burn = BurnPredictor { model: &model, spec: &policy, device: device.clone() };
            let burn_chunks = spec.chunks.div_ceil(4).max(3);
            let mut burn_ms = chunk_latencies(&mut burn, &policy, burn_chunks, eag).map_err(PolicyError::Invalid)?;
            let (o50, o99) = percentiles(&mut ort_ms);
            let (b50, b99) = percentiles(&mut burn_ms);
            let periods = delay_steps(o50);
            writeln!(
                out,
                "  {label:<44} ort p50 {o50:7.1} ms  p99 {o99:7.1} ms ({periods} period{})   burn p50 {b50:7.1} ms  p99 {b99:7.1} ms",
                if periods == 1 { "" } else { "s" }
            )
            .ok();
            rows.push(json!({
                "model": label, "ort_threads": threads, "ort_ms_p50": o50, "ort_ms_p99": o99, "ort_periods": periods,
                "burn_ms_p50": b50, "burn_ms_p99": b99
            }));
        }
    }
    Ok(rows)
}

/// Samples per second of the training step on random batches.
fn training_throughput(spec: &PolicySpec, steps: usize) -> Result<f64, PolicyError> {
    use burn::optim::{AdamWConfig, GradientsParams};
    use burn::tensor::Distribution;
    let device = Device::default().autodiff();
    let m = &spec.model;
    let b = spec.preset.train.batch_size;
    let mut model = Denoiser::new(m, &device).map_err(PolicyError::Invalid)?;
    let mut optim = AdamWConfig::new().init();
    let mut elapsed = 0.0;
    for step in 0..steps + 1 {
        let started = Instant::now();
        let input = DenoiserInput {
            sample: Tensor::random([b, m.pred_horizon, m.action_dim], Distribution::Normal(0.0, 1.0), &device),
            timestep: Tensor::random([b], Distribution::Uniform(0.0, 99.0), &device),
            obs: Tensor::random([b, m.obs_horizon, m.obs_dim], Distribution::Uniform(-1.0, 1.0), &device),
            images: None,
            future: Tensor::random([b, m.future_horizon, m.action_dim], Distribution::Uniform(-1.0, 1.0), &device),
            future_on: Tensor::ones([b], &device),
        };
        let noise = Tensor::random([b, m.pred_horizon, m.action_dim], Distribution::Normal(0.0, 1.0), &device);
        let loss = (model.forward(input) - noise).powi_scalar(2).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-4, model, grads);
        // The first step is a warm-up.
        if step > 0 {
            elapsed += started.elapsed().as_secs_f64();
        }
    }
    Ok((steps * b) as f64 / elapsed.max(1e-9))
}

/// Milliseconds per 1 kHz control tick over `ticks` ticks of a moving target.
fn control_ticks(ticks: usize) -> Vec<f64> {
    let config = ControlConfig::default();
    let q0 = start_configuration().unwrap_or([0.0; JOINTS]);
    let mut interpolator = TargetInterpolator::new(&config, q0);
    let mut shaper = LimitShaper::new(&config, &PANDA_LIMITS, q0);
    let per_target = config.ticks_per_target();
    let dt = config.control_dt_s();
    let mut out = Vec::with_capacity(ticks);
    for tick in 0..ticks {
        if tick % per_target == 0 {
            let k = (tick / per_target) as f64;
            interpolator.push(std::array::from_fn(|j| q0[j] + 0.3 * (0.05 * k + j as f64).sin()));
        }
        let started = Instant::now();
        let (q, dq) = interpolator.sample((tick % per_target) as f64 * dt);
        let shaped = shaper.step(&q, &dq);
        std::hint::black_box(shaped);
        out.push(started.elapsed().as_secs_f64() * 1e3);
    }
    out
}
