//! The diffusion policy's denoising network (REFERENCE §4 with the EAG future-action tokens,
//! the network of `volt_policy::model`) trained on the CPU with its forward and backward
//! written out: every linear layer one sgemm over the whole batch, attention, LayerNorm, GELU,
//! Mish and dropout fused in loops over rows, the batch split into shards that run on their
//! own threads, then AdamW and the EMA over one flat parameter vector. It holds no model
//! format of its own: parameters are one `f32` vector in burn's order ([`Layout`]), and the
//! caller converts checkpoints.
//!
//! Only the state-observation network: the camera path (convolutions) trains through burn.

mod batch;
mod kernels;
mod layout;
mod optim;
mod shard;
mod trainer;

pub use batch::Batch;
pub use layout::{AttentionSpan, LayerSpan, Layout, LinearSpan, NormSpan, Span};
pub use optim::{ema_update, AdamW};
pub use trainer::Trainer;

/// What can be wrong with a request (never with the numbers themselves).
#[derive(Debug, thiserror::Error)]
pub enum FusedError {
    #[error("network shape: {0}")]
    Shape(String),
    #[error("batch field {field}: {got} values where the network's shape needs {expected}")]
    BatchField { field: &'static str, expected: usize, got: usize },
    #[error("{what}: {got} values where the network has {expected} parameters")]
    ParameterCount { what: &'static str, expected: usize, got: usize },
}

/// The network's shape and the fixed tables of its forward.
#[derive(Clone, Debug)]
pub struct Shape {
    /// Observation steps To.
    pub obs_horizon: usize,
    /// Action tokens H.
    pub pred_horizon: usize,
    pub action_dim: usize,
    /// Width of one observation row.
    pub obs_dim: usize,
    pub layers: usize,
    pub heads: usize,
    /// Embedding width d.
    pub width: usize,
    /// Hidden width of the feed-forward blocks and the condition encoder.
    pub feedforward: usize,
    /// Future-action tokens F (EAG); 0 turns them off.
    pub future_horizon: usize,
    /// Dropout probability of attention weights, residual branches and the feed-forward's
    /// hidden layer.
    pub dropout: f32,
    /// LayerNorm's ε.
    pub layer_norm_epsilon: f32,
    /// The sinusoidal time embedding's frequencies (width / 2 of them).
    pub time_frequencies: Vec<f32>,
    /// `[H × H]`: whether action token i attends to action token j.
    pub self_visible: Vec<bool>,
    /// `[H × (1 + To + F)]`: whether action token i attends to condition token j.
    pub cross_visible: Vec<bool>,
}

impl Shape {
    /// Condition tokens: time, the observations, the future actions.
    pub fn condition_tokens(&self) -> usize {
        1 + self.obs_horizon + self.future_horizon
    }

    pub fn check(&self) -> Result<(), FusedError> {
        let fail = |m: String| Err(FusedError::Shape(m));
        if self.width == 0 || self.heads == 0 || !self.width.is_multiple_of(self.heads) || !self.width.is_multiple_of(2)
        {
            return fail(format!("width {} must be even and a multiple of heads {}", self.width, self.heads));
        }
        if self.obs_horizon == 0 || self.pred_horizon == 0 || self.future_horizon > self.pred_horizon {
            return fail(format!(
                "horizons To {}, H {}, F {}: To and H must be at least 1 and F at most H",
                self.obs_horizon, self.pred_horizon, self.future_horizon
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return fail(format!("dropout {} is not in [0, 1)", self.dropout));
        }
        if self.time_frequencies.len() != self.width / 2 {
            return fail(format!("{} time frequencies for width {}", self.time_frequencies.len(), self.width));
        }
        let h = self.pred_horizon;
        if self.self_visible.len() != h * h || self.cross_visible.len() != h * self.condition_tokens() {
            return fail("the attention masks do not match the horizons".into());
        }
        // Each action token must see at least one token, or its softmax has nothing to weigh.
        let sees = |mask: &[bool], columns: usize| mask.chunks(columns).all(|row| row.iter().any(|&v| v));
        if !sees(&self.self_visible, h) || !sees(&self.cross_visible, self.condition_tokens()) {
            return fail("an action token attends to nothing".into());
        }
        Ok(())
    }
}

/// One shard per thread of the pool the steps run on.
pub fn default_shards() -> usize {
    rayon::current_num_threads()
}
