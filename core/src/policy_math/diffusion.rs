//! The diffusion policy's math without a framework: the DDIM scheduler as HuggingFace
//! diffusers' `DDIMScheduler` computes it (`squaredcos_cap_v2` betas, "leading" timestep
//! spacing, ε-prediction, η = 0, `clip_sample`, `set_alpha_to_one`), in f32 like diffusers'
//! tensors, the forward noising used in training, and the training schedules: the EMA decay
//! and the warm-up + cosine learning-rate multiplier; also the policy's sinusoidal timestep
//! embedding and its per-dimension normaliser of states and actions to [−1, 1].

/// Why a scheduler cannot be used as asked.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DiffusionError {
    #[error("{steps} inference steps: give 1 to {train} (the number of training steps)")]
    BadStepCount { steps: usize, train: usize },
    #[error("timestep {t} is not below the {train} training steps")]
    BadTimestep { t: usize, train: usize },
    #[error("the model output has {output} values, the sample {sample}")]
    Mismatch { output: usize, sample: usize },
}

/// ᾱ(t) of the `squaredcos_cap_v2` schedule, t in [0, 1].
fn alpha_bar(t: f64) -> f64 {
    ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos().powi(2)
}

/// The largest β of the schedule.
const MAX_BETA: f64 = 0.999;
/// diffusers' `clip_sample_range`.
const CLIP_RANGE: f32 = 1.0;

/// A DDIM scheduler over `train_steps` training steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Ddim {
    pub betas: Vec<f32>,
    pub alphas_cumprod: Vec<f32>,
    /// The inference timesteps, first to last (e.g. 90, 80, …, 0).
    pub timesteps: Vec<usize>,
    /// Training steps between two inference timesteps.
    step_ratio: usize,
}

impl Ddim {
    /// The `squaredcos_cap_v2` schedule: β_i = min(1 − ᾱ((i+1)/N)/ᾱ(i/N), 0.999) in f64, then
    /// cast to f32; ᾱ is the f32 cumulative product of 1 − β. Timesteps are set for
    /// `inference_steps`.
    pub fn squaredcos_cap_v2(train_steps: usize, inference_steps: usize) -> Result<Self, DiffusionError> {
        let n = train_steps as f64;
        let betas: Vec<f32> = (0..train_steps)
            .map(|i| (1.0 - alpha_bar((i + 1) as f64 / n) / alpha_bar(i as f64 / n)).min(MAX_BETA) as f32)
            .collect();
        let mut product = 1.0f32;
        let alphas_cumprod = betas
            .iter()
            .map(|b| {
                product *= 1.0 - b;
                product
            })
            .collect();
        let mut ddim = Ddim { betas, alphas_cumprod, timesteps: Vec::new(), step_ratio: 1 };
        ddim.set_timesteps(inference_steps)?;
        Ok(ddim)
    }

    pub fn train_steps(&self) -> usize {
        self.alphas_cumprod.len()
    }

    /// "Leading" spacing: r = N / n (integer division), timesteps i·r for i < n, last first.
    pub fn set_timesteps(&mut self, inference_steps: usize) -> Result<(), DiffusionError> {
        let train = self.train_steps();
        if inference_steps == 0 || inference_steps > train {
            return Err(DiffusionError::BadStepCount { steps: inference_steps, train });
        }
        self.step_ratio = train / inference_steps;
        self.timesteps = (0..inference_steps).rev().map(|i| i * self.step_ratio).collect();
        Ok(())
    }

    /// ᾱ at the timestep before `t` (1 before the first: `set_alpha_to_one`).
    fn alpha_prev(&self, t: usize) -> f32 {
        t.checked_sub(self.step_ratio).map_or(1.0, |p| self.alphas_cumprod[p])
    }

    /// One DDIM step from timestep `t`: the sample at the previous timestep, given the model's
    /// noise prediction ε̂ for `sample`.
    pub fn step(&self, epsilon: &[f32], t: usize, sample: &[f32]) -> Result<Vec<f32>, DiffusionError> {
        if t >= self.train_steps() {
            return Err(DiffusionError::BadTimestep { t, train: self.train_steps() });
        }
        if epsilon.len() != sample.len() {
            return Err(DiffusionError::Mismatch { output: epsilon.len(), sample: sample.len() });
        }
        let alpha_t = self.alphas_cumprod[t];
        let alpha_prev = self.alpha_prev(t);
        let (sqrt_alpha_t, sqrt_beta_t) = (alpha_t.sqrt(), (1.0 - alpha_t).sqrt());
        let (sqrt_alpha_prev, sqrt_beta_prev) = (alpha_prev.sqrt(), (1.0 - alpha_prev).sqrt());
        Ok(sample
            .iter()
            .zip(epsilon)
            .map(|(&x, &e)| {
                let x0 = ((x - sqrt_beta_t * e) / sqrt_alpha_t).clamp(-CLIP_RANGE, CLIP_RANGE);
                sqrt_alpha_prev * x0 + sqrt_beta_prev * e
            })
            .collect())
    }

    /// The noise ε̂ that a predicted clean sample x̂0 implies for `sample` at timestep `t`:
    /// (x_t − √ᾱ_t·x̂0)/√(1−ᾱ_t), what diffusers' DDIM steps with for `prediction_type="sample"`.
    pub fn epsilon_from_original(&self, original: &[f32], t: usize, sample: &[f32]) -> Vec<f32> {
        let alpha_t = self.alphas_cumprod[t.min(self.train_steps() - 1)];
        let (sqrt_alpha_t, sqrt_beta_t) = (alpha_t.sqrt(), (1.0 - alpha_t).sqrt().max(1e-12));
        sample.iter().zip(original).map(|(&x, &x0)| (x - sqrt_alpha_t * x0) / sqrt_beta_t).collect()
    }

    /// The predicted clean sample x̂0 at timestep `t` (unclipped), for inspection.
    pub fn predicted_original(&self, epsilon: f32, t: usize, sample: f32) -> f32 {
        let alpha_t = self.alphas_cumprod[t];
        (sample - (1.0 - alpha_t).sqrt() * epsilon) / alpha_t.sqrt()
    }

    /// Training's forward process: x_t = √ᾱ_t·x0 + √(1−ᾱ_t)·ε.
    pub fn add_noise(&self, x0: &[f32], noise: &[f32], t: usize) -> Result<Vec<f32>, DiffusionError> {
        if t >= self.train_steps() {
            return Err(DiffusionError::BadTimestep { t, train: self.train_steps() });
        }
        if x0.len() != noise.len() {
            return Err(DiffusionError::Mismatch { output: noise.len(), sample: x0.len() });
        }
        let alpha = self.alphas_cumprod[t];
        let (a, b) = (alpha.sqrt(), (1.0 - alpha).sqrt());
        Ok(x0.iter().zip(noise).map(|(x, e)| a * x + b * e).collect())
    }
}

/// The EMA decay at optimiser step `step` (diffusion_policy's EMAModel): with s = step − 1,
/// 0 for s ≤ 0, else 1 − (1 + s/inv_gamma)^(−power), clamped to [0, max_decay].
pub fn ema_decay(step: u64, inv_gamma: f64, power: f64, max_decay: f64) -> f64 {
    let s = step.saturating_sub(1) as f64;
    if s <= 0.0 {
        return 0.0;
    }
    (1.0 - (1.0 + s / inv_gamma).powf(-power)).clamp(0.0, max_decay)
}

/// The learning-rate multiplier at `step` of `total`: linear warm-up over `warmup` steps, then
/// half a cosine down to 0 (diffusers' `get_cosine_schedule_with_warmup`).
pub fn lr_multiplier(step: u64, warmup: u64, total: u64) -> f64 {
    if step < warmup {
        return step as f64 / warmup.max(1) as f64;
    }
    let progress = (step - warmup) as f64 / (total.saturating_sub(warmup)).max(1) as f64;
    (0.5 * (1.0 + (std::f64::consts::PI * progress).cos())).max(0.0)
}

/// The frequencies of the sinusoidal timestep embedding of `dim` features
/// (diffusion_policy's `SinusoidalPosEmb`): f_k = exp(−k·ln(10000)/(dim/2 − 1)), k < dim/2.
pub fn timestep_frequencies(dim: usize) -> Vec<f32> {
    let half = dim / 2;
    let step = (10000f32).ln() / (half.max(2) - 1) as f32;
    (0..half).map(|k| (-(k as f32) * step).exp()).collect()
}

/// The sinusoidal embedding of a diffusion timestep: [sin(t·f), cos(t·f)] over
/// [`timestep_frequencies`].
pub fn timestep_embedding(t: f32, dim: usize) -> Vec<f32> {
    let angles: Vec<f32> = timestep_frequencies(dim).iter().map(|f| t * f).collect();
    angles.iter().map(|a| a.sin()).chain(angles.iter().map(|a| a.cos())).collect()
}

/// Per-dimension affine map of the data's range onto [−1, 1] (diffusion_policy's
/// `LinearNormalizer`, mode "limits"): dimensions whose range is under 1e-4 are only shifted
/// (their minimum goes to 0).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalizer {
    pub scale: Vec<f32>,
    pub offset: Vec<f32>,
}

/// Ranges below this are treated as constant.
const RANGE_EPS: f32 = 1e-4;

impl Normalizer {
    /// Fitted to `rows` of `width` values (row-major).
    pub fn fit(data: &[f32], width: usize) -> Self {
        let (mut low, mut high) = (vec![f32::INFINITY; width], vec![f32::NEG_INFINITY; width]);
        for row in data.chunks_exact(width.max(1)) {
            for (d, v) in row.iter().enumerate() {
                low[d] = low[d].min(*v);
                high[d] = high[d].max(*v);
            }
        }
        let (scale, offset) = low
            .iter()
            .zip(&high)
            .map(|(&lo, &hi)| {
                if !(lo.is_finite() && hi.is_finite()) || hi - lo < RANGE_EPS {
                    (1.0, if lo.is_finite() { -lo } else { 0.0 })
                } else {
                    let scale = 2.0 / (hi - lo);
                    (scale, -1.0 - scale * lo)
                }
            })
            .unzip();
        Normalizer { scale, offset }
    }

    pub fn normalize(&self, row: &[f32]) -> Vec<f32> {
        row.iter().zip(self.scale.iter().cycle()).zip(self.offset.iter().cycle()).map(|((x, s), o)| x * s + o).collect()
    }

    /// The [lowest, highest] value of dimension `d` that the normaliser was fitted to; None for
    /// a constant (only shifted) dimension or one it does not have.
    pub fn range(&self, d: usize) -> Option<(f64, f64)> {
        let (scale, offset) = (*self.scale.get(d)? as f64, *self.offset.get(d)? as f64);
        if scale == 1.0 || scale <= 0.0 || !scale.is_finite() || !offset.is_finite() {
            return None;
        }
        Some(((-1.0 - offset) / scale, (1.0 - offset) / scale))
    }

    pub fn unnormalize(&self, row: &[f32]) -> Vec<f32> {
        row.iter()
            .zip(self.scale.iter().cycle())
            .zip(self.offset.iter().cycle())
            .map(|((y, s), o)| (y - o) / s)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn close(a: f32, b: f32, relative: f32) -> bool {
        (a - b).abs() <= relative * b.abs().max(1e-30)
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_schedule_matches_diffusers_reference_values() {
        let ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        assert!(close(ddim.betas[0], 6.31282e-4, 1e-5), "{}", ddim.betas[0]);
        assert_eq!(ddim.betas[99], 0.999);
        // REFERENCE §3's values as printed (f64: more digits than an f32 holds).
        let reference: [(usize, f64); 5] =
            [(0, 0.999368727), (12, 0.954610527), (50, 0.478264421), (84, 0.0536592193), (99, 2.42854e-7)];
        for (t, expected) in reference {
            let (got, expected) = (ddim.alphas_cumprod[t], expected as f32);
            assert!(close(got, expected, 2e-6), "acp[{t}] = {got:e}, diffusers {expected:e}");
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn timesteps_use_leading_spacing() {
        let mut ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        assert_eq!(ddim.timesteps, vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
        ddim.set_timesteps(8).unwrap();
        assert_eq!(ddim.timesteps, vec![84, 72, 60, 48, 36, 24, 12, 0]);
        assert!(ddim.set_timesteps(0).is_err());
        assert!(ddim.set_timesteps(101).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_step_matches_the_reference_step() {
        let ddim = Ddim::squaredcos_cap_v2(100, 8).unwrap();
        assert!(close(ddim.predicted_original(0.1, 84, 0.5), 1.738525, 1e-5));
        let previous = ddim.step(&[0.1], 84, &[0.5]).unwrap();
        assert!(close(previous[0], 0.4997528, 1e-6), "{}", previous[0]);
        // The last step (t = 0) goes to ᾱ = 1: the clipped x̂0 itself.
        let last = ddim.step(&[0.0], 0, &[0.3]).unwrap();
        assert!(close(last[0], 0.3 / ddim.alphas_cumprod[0].sqrt(), 1e-6));
        assert!(ddim.step(&[0.1, 0.2], 84, &[0.5]).is_err());
        assert!(ddim.step(&[0.1], 100, &[0.5]).is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_predicted_clean_sample_implies_the_noise_that_steps_to_it() {
        let ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        for t in [0, 50, 90] {
            let (x0, sample) = ([0.4f32, -0.7], [0.9f32, 0.1]);
            let epsilon = ddim.epsilon_from_original(&x0, t, &sample);
            for k in 0..2 {
                let back = ddim.predicted_original(epsilon[k], t, sample[k]);
                assert!((back - x0[k]).abs() < 2e-4, "t {t}: {back} vs {}", x0[k]);
            }
        }
        // The last step of DDIM returns the predicted clean sample itself.
        let last = ddim.step(&ddim.epsilon_from_original(&[0.25], 0, &[0.6]), 0, &[0.6]).unwrap();
        assert!((last[0] - 0.25).abs() < 1e-4, "{}", last[0]);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn noising_then_denoising_with_the_true_noise_recovers_x0() {
        let ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        let x0 = [0.25f32, -0.5, 0.9];
        let noise = [0.3f32, -1.2, 0.05];
        let mut x = ddim.add_noise(&x0, &noise, 90).unwrap();
        for &t in &ddim.timesteps {
            x = ddim.step(&noise, t, &x).unwrap();
        }
        for (got, want) in x.iter().zip(x0) {
            assert!((got - want).abs() < 1e-4, "{x:?}");
        }
    }

    /// Made by `tests/fixtures/diffusion/make_ddim_fixture.py` with diffusers itself.
    const DIFFUSERS: &str = include_str!("../../../tests/fixtures/diffusion/ddim_reference.json");

    #[wasm_bindgen_test(unsupported = test)]
    fn equals_diffusers_over_the_whole_schedule_and_a_ten_step_denoising() {
        let reference: serde_json::Value = serde_json::from_str(DIFFUSERS).unwrap();
        let floats = |v: &serde_json::Value| -> Vec<f32> {
            v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
        };
        let ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        assert_eq!(ddim.betas, floats(&reference["betas"]), "betas");
        for (t, (got, want)) in ddim.alphas_cumprod.iter().zip(floats(&reference["alphas_cumprod"])).enumerate() {
            assert!(close(*got, want, 1e-6), "alphas_cumprod[{t}]: {got:e} vs diffusers {want:e}");
        }
        let timesteps: Vec<usize> =
            reference["timesteps_10"].as_array().unwrap().iter().map(|t| t.as_u64().unwrap() as usize).collect();
        assert_eq!(ddim.timesteps, timesteps);
        let trajectory: Vec<Vec<f32>> = reference["trajectory"].as_array().unwrap().iter().map(floats).collect();
        let mut x = trajectory[0].clone();
        for (k, &t) in ddim.timesteps.iter().enumerate() {
            let eps: Vec<f32> = (0..x.len()).map(|i| 0.5 * (0.7 * i as f32 + 1.3 * k as f32).sin()).collect();
            x = ddim.step(&eps, t, &x).unwrap();
            for (i, (got, want)) in x.iter().zip(&trajectory[k + 1]).enumerate() {
                assert!((got - want).abs() <= 1e-5, "step {k} (t = {t}), value {i}: {got} vs diffusers {want}");
            }
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn timestep_embedding_is_sin_then_cos_of_geometric_frequencies() {
        let e = timestep_embedding(10.0, 256);
        assert_eq!(e.len(), 256);
        assert!((e[0] - 10f32.sin()).abs() < 1e-6 && (e[128] - 10f32.cos()).abs() < 1e-6);
        // The last frequency is 1/10000.
        assert!((e[127] - (10.0f32 * 1e-4).sin()).abs() < 1e-7);
        let f1 = (-(10000f32).ln() / 127.0).exp();
        assert!((e[1] - (10.0 * f1).sin()).abs() < 1e-6);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_normalizer_maps_ranges_to_minus_one_one_and_back() {
        // Two columns: 0..4 and a constant 7.
        let data = [0.0, 7.0, 4.0, 7.0, 2.0, 7.0];
        let n = Normalizer::fit(&data, 2);
        assert_eq!(n.normalize(&[0.0, 7.0]), vec![-1.0, 0.0]);
        assert_eq!(n.normalize(&[4.0, 7.0]), vec![1.0, 0.0]);
        assert_eq!(n.normalize(&[2.0, 8.0]), vec![0.0, 1.0], "a constant column is only shifted");
        let back = n.unnormalize(&n.normalize(&[3.0, 6.5, 1.0, 7.0]));
        for (a, b) in back.iter().zip([3.0, 6.5, 1.0, 7.0]) {
            assert!((a - b).abs() < 1e-6);
        }
        assert_eq!(n.range(0), Some((0.0, 4.0)));
        assert_eq!(n.range(1), None, "a constant column has no range");
        assert_eq!(n.range(2), None);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn ema_and_learning_rate_schedules() {
        assert_eq!(ema_decay(0, 1.0, 0.75, 0.9999), 0.0);
        assert_eq!(ema_decay(1, 1.0, 0.75, 0.9999), 0.0);
        assert!((ema_decay(2, 1.0, 0.75, 0.9999) - (1.0 - 2f64.powf(-0.75))).abs() < 1e-12);
        assert_eq!(ema_decay(100_000_000, 1.0, 0.75, 0.9999), 0.9999);
        assert_eq!(lr_multiplier(0, 1000, 10_000), 0.0);
        assert_eq!(lr_multiplier(500, 1000, 10_000), 0.5);
        assert_eq!(lr_multiplier(1000, 1000, 10_000), 1.0);
        assert!((lr_multiplier(5500, 1000, 10_000) - 0.5).abs() < 1e-12);
        assert!(lr_multiplier(10_000, 1000, 10_000).abs() < 1e-12);
    }
}
