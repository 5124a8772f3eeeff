//! DemoSpeedup's proxy-policy samples: a policy trained on the Normal Speed demos is queried
//! along each stored demo (its recorded observations replayed, no physics) and sampled several
//! times per query; the actions of every sample, in the policy's normalised action space, are
//! what the DemoSpeedup labeller turns into per-step entropy. Querying every k-th step, the
//! steps in between take the later actions of the chunks predicted at the query (the chunks
//! cover them anyway, as with temporal aggregation).

use volt_core::episode::Episode;
use volt_core::policy_math::diffusion::Ddim;

use super::sampler::{sample_chunk, ChunkQuery, NoisePredictor};
use super::PolicySpec;

/// Standard normal draws (Box–Muller) from `rng`.
pub fn normal_noise(rng: &mut fastrand::Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let (u, v) = (rng.f32().max(1e-7), rng.f32());
            (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
        })
        .collect()
}

/// Samples [T × samples × A] (normalised actions) along `episode`, whose observation rows are
/// its state (and hand pose) followed by `extra_obs`.
pub fn proxy_samples(
    predictor: &mut dyn NoisePredictor,
    spec: &PolicySpec,
    episode: &Episode,
    extra_obs: &[f32],
    samples: usize,
    every: usize,
    seed: u64,
) -> Result<Vec<f64>, String> {
    let m = &spec.model;
    if episode.state.names != spec.obs.state_columns {
        return Err(format!(
            "episode {}: its state columns ({}) are not the policy's ({})",
            episode.id,
            episode.state.names.join(", "),
            spec.obs.state_columns.join(", ")
        ));
    }
    if m.image.is_some() {
        return Err(
            "the proxy policy sees camera images; sample with a state policy (train with --cameras none)".into()
        );
    }
    let ddim = Ddim::squaredcos_cap_v2(spec.preset.train.train_diffusion_steps, spec.preset.train.inference_steps)
        .map_err(|e| e.to_string())?;
    let steps = episode.frame_count();
    let every = every.max(1);
    let row = |t: usize| spec.obs.row(episode.state.row(t), extra_obs);
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut out = vec![0.0; steps * samples * m.action_dim];
    for query_step in (0..steps).step_by(every) {
        let obs: Vec<f32> =
            (0..m.obs_horizon).flat_map(|k| row((query_step + k).saturating_sub(m.obs_horizon - 1))).collect();
        for k in 0..samples {
            let query = ChunkQuery {
                obs: obs.clone(),
                images: None,
                future: None,
                guidance_weight: 0.0,
                noise: normal_noise(&mut rng, m.pred_horizon * m.action_dim),
            };
            let trace = sample_chunk(predictor, spec, &ddim, &query)?;
            let chunk = trace.samples.last().ok_or("the scheduler has no timesteps")?;
            for t in query_step..(query_step + every).min(steps) {
                let index = (m.obs_horizon - 1 + t - query_step).min(m.pred_horizon - 1);
                let action = &chunk[index * m.action_dim..(index + 1) * m.action_dim];
                let at = (t * samples + k) * m.action_dim;
                for (slot, value) in out[at..at + m.action_dim].iter_mut().zip(action) {
                    *slot = *value as f64;
                }
            }
        }
    }
    Ok(out)
}
