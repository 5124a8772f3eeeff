//! One batch of the training step, row-major and normalised, and its cut into the samples one
//! shard runs.

use crate::{FusedError, Shape};

/// One batch, row-major, all normalised.
#[derive(Clone, Copy)]
pub struct Batch<'a> {
    /// Noisy action windows `[B, H, A]`.
    pub sample: &'a [f32],
    /// Diffusion timestep of each sample `[B]`.
    pub timestep: &'a [f32],
    /// Observations `[B, To, S]`.
    pub obs: &'a [f32],
    /// Future actions of the previous plan `[B, F, A]`.
    pub future: &'a [f32],
    /// 1 where `future` is used, 0 where the null tokens replace it `[B]`.
    pub future_on: &'a [f32],
    /// What the network should predict `[B, H, A]` (the noise, or the clean window).
    pub target: &'a [f32],
}

impl<'a> Batch<'a> {
    pub(crate) fn samples(&self, shape: &Shape, range: std::ops::Range<usize>) -> Batch<'a> {
        let (h, a, to, s, f) =
            (shape.pred_horizon, shape.action_dim, shape.obs_horizon, shape.obs_dim, shape.future_horizon);
        let cut = |x: &'a [f32], per: usize| &x[range.start * per..range.end * per];
        Batch {
            sample: cut(self.sample, h * a),
            timestep: cut(self.timestep, 1),
            obs: cut(self.obs, to * s),
            future: cut(self.future, f * a),
            future_on: cut(self.future_on, 1),
            target: cut(self.target, h * a),
        }
    }

    pub(crate) fn check(&self, shape: &Shape, batch_size: usize) -> Result<(), FusedError> {
        let (h, a) = (shape.pred_horizon, shape.action_dim);
        let fields = [
            ("sample", self.sample.len(), h * a),
            ("timestep", self.timestep.len(), 1),
            ("obs", self.obs.len(), shape.obs_horizon * shape.obs_dim),
            ("future", self.future.len(), shape.future_horizon * a),
            ("future_on", self.future_on.len(), 1),
            ("target", self.target.len(), h * a),
        ];
        for (field, got, per_sample) in fields {
            if got != per_sample * batch_size {
                return Err(FusedError::BatchField { field, expected: per_sample * batch_size, got });
            }
        }
        Ok(())
    }
}
