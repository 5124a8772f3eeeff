//! The burn device a run trains on, and the check that an exported graph computes what the
//! burn model does (`volt export --check`, `volt bench inference`'s queries).

use burn::prelude::*;
use volt_core::policy_math::diffusion::Ddim;

use crate::sampler::{sample_chunk, BurnPredictor, ChunkQuery};
use crate::{onnx_runtime, PolicyError, PolicySpec};

/// The burn device named on the command line.
pub fn device(name: &str) -> Result<Device, PolicyError> {
    match name {
        "cpu" => Ok(Device::default()),
        #[cfg(feature = "wgpu")]
        "wgpu" => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "wgpu"))]
        "wgpu" => Err(built_without(name)),
        #[cfg(feature = "cuda")]
        "cuda" => Ok(Device::cuda(0)),
        #[cfg(not(feature = "cuda"))]
        "cuda" => Err(built_without(name)),
        other => Err(PolicyError::invalid(format!("--device {other}: use cpu, wgpu or cuda"))),
    }
}

#[cfg(not(all(feature = "wgpu", feature = "cuda")))]
fn built_without(device: &str) -> PolicyError {
    PolicyError::invalid(format!(
        "--device {device}: this volt was built without it; rebuild with `cargo build --release -p volt --features {device}`"
    ))
}

/// A query of random observations and noise for comparing two predictors.
pub fn random_query(spec: &PolicySpec, seed: u64, with_future: bool) -> ChunkQuery {
    let mut rng = fastrand::Rng::with_seed(seed);
    let m = &spec.model;
    // Observations inside the data's range: unnormalise uniform values in [−1, 1].
    let obs_norm: Vec<f32> = (0..m.obs_horizon * m.obs_dim).map(|_| rng.f32() * 2.0 - 1.0).collect();
    let future_norm: Vec<f32> = (0..m.future_horizon * m.action_dim).map(|_| rng.f32() * 2.0 - 1.0).collect();
    ChunkQuery {
        obs: spec.obs_normalizer.unnormalize(&obs_norm),
        images: m
            .image
            .as_ref()
            .map(|i| (0..m.obs_horizon * i.cameras.len() * 3 * i.height_px * i.width_px).map(|_| rng.f32()).collect()),
        future: with_future.then(|| spec.action_normalizer.unnormalize(&future_norm)),
        guidance_weight: 1.5,
        noise: crate::proxy::normal_noise(&mut rng, m.pred_horizon * m.action_dim),
    }
}

/// The largest difference between burn and ONNX Runtime over every DDIM step of one chunk,
/// with and without the future-action conditioning.
pub fn compare_with_onnx(
    spec: &PolicySpec,
    model: &crate::model::Denoiser,
    policy: &mut onnx_runtime::OnnxPolicy,
) -> Result<f32, String> {
    let ddim = Ddim::squaredcos_cap_v2(spec.preset.train.train_diffusion_steps, spec.preset.train.inference_steps)
        .map_err(|e| e.to_string())?;
    let mut burn = BurnPredictor { model, spec, device: Device::default() };
    let mut worst = 0.0f32;
    for (seed, future) in [(1, false), (2, true)] {
        let query = random_query(spec, seed, future);
        let a = sample_chunk(&mut burn, spec, &ddim, &query)?;
        let b = sample_chunk(policy, spec, &ddim, &query)?;
        for (x, y) in a.samples.iter().flatten().zip(b.samples.iter().flatten()) {
            // A NaN on either side is no agreement (f32::max would skip it).
            let difference = (x - y).abs();
            worst = if difference.is_nan() { f32::INFINITY } else { worst.max(difference) };
        }
    }
    Ok(worst)
}
