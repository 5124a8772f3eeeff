//! AdamW (decoupled weight decay on the linear weights only, bias-corrected moments, burn's and
//! torch's formula) and the EMA of the weights, over flat parameter vectors in parallel chunks.

use rayon::prelude::*;

use crate::{FusedError, Layout};

/// Elements per parallel chunk of the element-wise updates.
const CHUNK: usize = 1 << 14;

/// AdamW's settings and state.
pub struct AdamW {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub weight_decay: f32,
    /// Steps taken so far.
    pub time: u64,
    pub moment_1: Vec<f32>,
    pub moment_2: Vec<f32>,
    /// 1 where the parameter is decayed.
    decayed: Vec<bool>,
}

impl AdamW {
    pub fn new(layout: &Layout, betas: (f32, f32), epsilon: f32, weight_decay: f32) -> Self {
        let mut decayed = vec![false; layout.len];
        for span in &layout.decayed {
            decayed[span.range()].fill(true);
        }
        AdamW {
            beta_1: betas.0,
            beta_2: betas.1,
            epsilon,
            weight_decay,
            time: 0,
            moment_1: vec![0.0; layout.len],
            moment_2: vec![0.0; layout.len],
            decayed,
        }
    }

    /// Puts back a saved state (its moments must be this network's length).
    pub fn restore(&mut self, time: u64, moment_1: Vec<f32>, moment_2: Vec<f32>) -> Result<(), FusedError> {
        for (what, m) in [("optimizer first moment", &moment_1), ("optimizer second moment", &moment_2)] {
            if m.len() != self.decayed.len() {
                return Err(FusedError::ParameterCount { what, expected: self.decayed.len(), got: m.len() });
            }
        }
        (self.time, self.moment_1, self.moment_2) = (time, moment_1, moment_2);
        Ok(())
    }

    /// One step: p ← p·(1 − lr·λ) − lr · m̂ / (√v̂ + ε), λ only on decayed parameters.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], learning_rate: f64) -> Result<(), FusedError> {
        for (what, v) in [("parameters", params.len()), ("gradients", grads.len())] {
            if v != self.decayed.len() {
                return Err(FusedError::ParameterCount { what, expected: self.decayed.len(), got: v });
            }
        }
        self.time += 1;
        let t = self.time.min(i32::MAX as u64) as i32;
        let (b1, b2, eps) = (self.beta_1, self.beta_2, self.epsilon);
        let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        let lr = learning_rate as f32;
        let decay = (1.0 - learning_rate * self.weight_decay as f64) as f32;
        params
            .par_chunks_mut(CHUNK)
            .zip(grads.par_chunks(CHUNK))
            .zip(self.moment_1.par_chunks_mut(CHUNK))
            .zip(self.moment_2.par_chunks_mut(CHUNK))
            .zip(self.decayed.par_chunks(CHUNK))
            .for_each(|((((p, g), m1), m2), decayed)| {
                for i in 0..p.len() {
                    m1[i] = m1[i] * b1 + g[i] * (1.0 - b1);
                    m2[i] = m2[i] * b2 + g[i] * g[i] * (1.0 - b2);
                    let delta = (m1[i] / c1) / ((m2[i] / c2).sqrt() + eps);
                    let kept = if decayed[i] { p[i] * decay } else { p[i] };
                    p[i] = kept - delta * lr;
                }
            });
        Ok(())
    }
}

/// ema ← decay · ema + (1 − decay) · params.
pub fn ema_update(ema: &mut [f32], params: &[f32], decay: f64) {
    let (keep, take) = (decay as f32, (1.0 - decay) as f32);
    ema.par_chunks_mut(CHUNK).zip(params.par_chunks(CHUNK)).for_each(|(e, p)| {
        for (e, p) in e.iter_mut().zip(p) {
            *e = *e * keep + p * take;
        }
    });
}
