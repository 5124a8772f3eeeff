//! The denoising network of the diffusion policy, in burn: the transformer-for-diffusion of
//! REFERENCE §4 (condition tokens through an MLP encoder, a pre-norm decoder over the action
//! tokens with causal self-attention and a masked cross-attention) plus the EAG future-action
//! tokens and an optional small CNN over camera images, trained from scratch.
//!
//! Every layer is written out here from burn's primitives (no opaque `nn::transformer`), so the
//! ONNX exporter (`onnx.rs`) can emit the same computation node for node; masks are additive
//! biases of 0 and `MASKED` in both.

use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{
    Dropout, DropoutConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d,
};
use burn::prelude::*;
use burn::tensor::activation::{gelu, mish, relu, softmax};
use serde::{Deserialize, Serialize};

/// The additive attention bias of a masked pair (large enough that softmax gives exactly 0).
pub const MASKED: f32 = -1.0e9;
/// LayerNorm's epsilon (torch's and burn's default).
pub const LAYER_NORM_EPSILON: f64 = 1e-5;

/// The camera path of the observation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageConfig {
    /// Camera names, in the order their features are concatenated.
    pub cameras: Vec<String>,
    pub height_px: usize,
    pub width_px: usize,
    /// Output channels of the three stride-2 convolutions.
    pub channels: [usize; 3],
    /// Features per camera after global average pooling and a linear layer.
    pub features: usize,
}

/// The shape of the network (saved with every checkpoint and checked against the dataset).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// Observation steps the policy sees (To).
    pub obs_horizon: usize,
    /// Actions predicted per chunk (H).
    pub pred_horizon: usize,
    /// Width of one action row.
    pub action_dim: usize,
    /// Width of one low-dimensional observation row (joint state, gripper, object poses...).
    pub obs_dim: usize,
    pub layers: usize,
    pub heads: usize,
    /// The embedding width d.
    pub width: usize,
    /// Hidden width of the feed-forward blocks and of the condition encoder (4 d in the paper).
    pub feedforward: usize,
    pub attention_dropout: f64,
    /// Future actions of the previous plan given as condition tokens (EAG); 0 turns them off.
    pub future_horizon: usize,
    pub image: Option<ImageConfig>,
}

impl ModelConfig {
    /// Condition tokens: time, the observations, the future actions.
    pub fn condition_tokens(&self) -> usize {
        1 + self.obs_horizon + self.future_horizon
    }

    /// Features of one observation step entering the observation embedding.
    pub fn obs_features(&self) -> usize {
        self.obs_dim + self.image.as_ref().map_or(0, |i| i.cameras.len() * i.features)
    }

    /// Checks what would otherwise fail deep inside a forward pass.
    pub fn check(&self) -> Result<(), String> {
        if self.width == 0 || self.heads == 0 || !self.width.is_multiple_of(self.heads) {
            return Err(format!("width {} is not a multiple of heads {}", self.width, self.heads));
        }
        if !self.width.is_multiple_of(2) {
            return Err(format!("width {} must be even (sinusoidal time embedding)", self.width));
        }
        if self.obs_horizon == 0 || self.pred_horizon < self.obs_horizon {
            return Err(format!(
                "prediction horizon {} must be at least the observation horizon {} (and that at least 1)",
                self.pred_horizon, self.obs_horizon
            ));
        }
        if !(0.0..1.0).contains(&self.attention_dropout) {
            return Err(format!("attention dropout {} is not in [0, 1)", self.attention_dropout));
        }
        if let Some(image) = &self.image {
            if image.cameras.is_empty() || image.height_px < 8 || image.width_px < 8 {
                return Err("the image path needs at least one camera of at least 8×8 pixels".into());
            }
        }
        Ok(())
    }
}

/// One batch of network inputs (all normalised; images in [0, 1]).
#[derive(Clone, Debug)]
pub struct DenoiserInput {
    /// Noisy actions [B, H, A].
    pub sample: Tensor<3>,
    /// Diffusion timestep of each sample [B].
    pub timestep: Tensor<1>,
    /// Low-dimensional observations [B, To, S].
    pub obs: Tensor<3>,
    /// Camera images [B, To, cameras, 3, h, w] when the model has the image path.
    pub images: Option<Tensor<6>>,
    /// Future actions of the previous plan [B, F, A].
    pub future: Tensor<3>,
    /// 1 where `future` is used, 0 where the learned null tokens replace it [B].
    pub future_on: Tensor<1>,
}

fn linear(d_in: usize, d_out: usize, device: &Device) -> Linear {
    LinearConfig::new(d_in, d_out).with_initializer(Initializer::Normal { mean: 0.0, std: 0.02 }).init(device)
}

fn embedding(shape: [usize; 3], device: &Device) -> Param<Tensor<3>> {
    Initializer::Normal { mean: 0.0, std: 0.02 }.init(shape, device)
}

fn layer_norm(width: usize, device: &Device) -> LayerNorm {
    LayerNormConfig::new(width).with_epsilon(LAYER_NORM_EPSILON).init(device)
}

/// Multi-head scaled dot-product attention with separate query/key/value projections.
#[derive(Module, Debug)]
pub struct Attention {
    pub query: Linear,
    pub key: Linear,
    pub value: Linear,
    pub output: Linear,
    pub dropout: Dropout,
    pub heads: usize,
}

impl Attention {
    fn new(width: usize, heads: usize, dropout: f64, device: &Device) -> Self {
        Attention {
            query: linear(width, width, device),
            key: linear(width, width, device),
            value: linear(width, width, device),
            output: linear(width, width, device),
            dropout: DropoutConfig::new(dropout).init(),
            heads,
        }
    }

    /// `x` [B, L, d] attends to `memory` [B, S, d] with the additive `bias` [L, S].
    pub fn forward(&self, x: Tensor<3>, memory: Tensor<3>, bias: Tensor<2>) -> Tensor<3> {
        let [batch, len, width] = x.dims();
        let [_, mem_len, _] = memory.dims();
        let head_width = width / self.heads;
        let split = |t: Tensor<3>, l: usize| t.reshape([batch, l, self.heads, head_width]).swap_dims(1, 2);
        let q = split(self.query.forward(x), len);
        let k = split(self.key.forward(memory.clone()), mem_len);
        let v = split(self.value.forward(memory), mem_len);
        let scores = q.matmul(k.swap_dims(2, 3)) * (1.0 / (head_width as f64).sqrt());
        let scores = scores + bias.unsqueeze_dims::<4>(&[0, 1]);
        let weights = self.dropout.forward(softmax(scores, 3));
        let out = weights.matmul(v).swap_dims(1, 2).reshape([batch, len, width]);
        self.output.forward(out)
    }
}

/// One pre-norm decoder layer: self-attention, cross-attention to the condition, feed-forward.
#[derive(Module, Debug)]
pub struct DecoderLayer {
    pub norm_self: LayerNorm,
    pub self_attention: Attention,
    pub norm_cross: LayerNorm,
    pub cross_attention: Attention,
    pub norm_feedforward: LayerNorm,
    pub feedforward_in: Linear,
    pub feedforward_out: Linear,
    pub dropout: Dropout,
}

impl DecoderLayer {
    fn new(config: &ModelConfig, device: &Device) -> Self {
        let (d, p) = (config.width, config.attention_dropout);
        DecoderLayer {
            norm_self: layer_norm(d, device),
            self_attention: Attention::new(d, config.heads, p, device),
            norm_cross: layer_norm(d, device),
            cross_attention: Attention::new(d, config.heads, p, device),
            norm_feedforward: layer_norm(d, device),
            feedforward_in: linear(d, config.feedforward, device),
            feedforward_out: linear(config.feedforward, d, device),
            dropout: DropoutConfig::new(p).init(),
        }
    }

    fn forward(&self, x: Tensor<3>, memory: Tensor<3>, self_bias: Tensor<2>, cross_bias: Tensor<2>) -> Tensor<3> {
        let h = self.norm_self.forward(x.clone());
        let x = x + self.dropout.forward(self.self_attention.forward(h.clone(), h, self_bias));
        let h = self.norm_cross.forward(x.clone());
        let x = x + self.dropout.forward(self.cross_attention.forward(h, memory, cross_bias));
        let h = self.norm_feedforward.forward(x.clone());
        let h = self.feedforward_out.forward(self.dropout.forward(gelu(self.feedforward_in.forward(h))));
        x + self.dropout.forward(h)
    }
}

/// A small convolutional encoder of one camera image: three stride-2 convolutions with ReLU,
/// global average pooling, a linear layer. Shared by all cameras.
#[derive(Module, Debug)]
pub struct ImageEncoder {
    pub conv1: Conv2d,
    pub conv2: Conv2d,
    pub conv3: Conv2d,
    pub project: Linear,
}

/// Kernel size and padding of each convolution (stride 2 throughout).
pub const CONV_KERNELS: [(usize, usize); 3] = [(5, 2), (3, 1), (3, 1)];

impl ImageEncoder {
    fn new(image: &ImageConfig, device: &Device) -> Self {
        let conv = |c_in: usize, c_out: usize, (k, pad): (usize, usize)| {
            Conv2dConfig::new([c_in, c_out], [k, k])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .init(device)
        };
        let [c1, c2, c3] = image.channels;
        ImageEncoder {
            conv1: conv(3, c1, CONV_KERNELS[0]),
            conv2: conv(c1, c2, CONV_KERNELS[1]),
            conv3: conv(c2, c3, CONV_KERNELS[2]),
            project: linear(c3, image.features, device),
        }
    }

    /// `images` [N, 3, h, w] in [0, 1] → features [N, f].
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        let x = relu(self.conv1.forward(images));
        let x = relu(self.conv2.forward(x));
        let x = relu(self.conv3.forward(x));
        let [n, c, h, w] = x.dims();
        let pooled = x.reshape([n, c, h * w]).mean_dim(2).reshape([n, c]);
        self.project.forward(pooled)
    }
}

/// The whole denoising network: ε̂ = f(noisy actions, t, observation, future actions).
#[derive(Module, Debug)]
pub struct Denoiser {
    pub image_encoder: Option<ImageEncoder>,
    pub obs_embedding: Linear,
    pub future_embedding: Linear,
    /// Replaces the future-action tokens when they are off [1, F, d].
    pub future_null: Param<Tensor<3>>,
    /// [1, 1 + To + F, d]
    pub condition_position: Param<Tensor<3>>,
    pub encoder_in: Linear,
    pub encoder_out: Linear,
    pub action_embedding: Linear,
    /// [1, H, d]
    pub action_position: Param<Tensor<3>>,
    pub layers: Vec<DecoderLayer>,
    pub final_norm: LayerNorm,
    pub head: Linear,
    pub width: usize,
}

impl Denoiser {
    pub fn new(config: &ModelConfig, device: &Device) -> Result<Self, String> {
        config.check()?;
        let d = config.width;
        Ok(Denoiser {
            image_encoder: config.image.as_ref().map(|i| ImageEncoder::new(i, device)),
            obs_embedding: linear(config.obs_features(), d, device),
            future_embedding: linear(config.action_dim, d, device),
            future_null: embedding([1, config.future_horizon.max(1), d], device),
            condition_position: embedding([1, config.condition_tokens(), d], device),
            encoder_in: linear(d, config.feedforward, device),
            encoder_out: linear(config.feedforward, d, device),
            action_embedding: linear(config.action_dim, d, device),
            action_position: embedding([1, config.pred_horizon, d], device),
            layers: (0..config.layers).map(|_| DecoderLayer::new(config, device)).collect(),
            final_norm: layer_norm(d, device),
            head: linear(d, config.action_dim, device),
            width: d,
        })
    }

    /// The predicted noise [B, H, A].
    pub fn forward(&self, input: DenoiserInput) -> Tensor<3> {
        let device = input.sample.device();
        let [batch, horizon, _] = input.sample.dims();
        let [_, obs_horizon, obs_dim] = input.obs.dims();
        let [_, future_len, _] = input.future.dims();

        let time = time_embedding(input.timestep, self.width).unsqueeze_dim::<3>(1);
        let obs = match (&self.image_encoder, input.images) {
            (Some(encoder), Some(images)) => {
                let [_, _, cameras, channels, h, w] = images.dims();
                let features = encoder.forward(images.reshape([batch * obs_horizon * cameras, channels, h, w]));
                let [_, f] = features.dims();
                Tensor::cat(vec![input.obs, features.reshape([batch, obs_horizon, cameras * f])], 2)
            }
            _ => input.obs,
        };
        debug_assert!(obs.dims()[2] >= obs_dim);
        let obs = self.obs_embedding.forward(obs);
        let mut tokens = vec![time, obs];
        if future_len > 0 {
            let on = input.future_on.reshape([batch, 1, 1]);
            let future =
                self.future_embedding.forward(input.future) * on.clone() + self.future_null.val() * (on.neg() + 1.0);
            tokens.push(future);
        }
        let condition = Tensor::cat(tokens, 1) + self.condition_position.val();
        let memory = self.encoder_out.forward(mish(self.encoder_in.forward(condition)));

        let mut x = self.action_embedding.forward(input.sample) + self.action_position.val();
        let self_bias = Tensor::from_data(TensorData::new(causal_bias(horizon), [horizon, horizon]), &device);
        let tokens = 1 + obs_horizon + future_len;
        let cross_bias = Tensor::from_data(
            TensorData::new(memory_bias(horizon, obs_horizon, future_len), [horizon, tokens]),
            &device,
        );
        for layer in &self.layers {
            x = layer.forward(x, memory.clone(), self_bias.clone(), cross_bias.clone());
        }
        self.head.forward(self.final_norm.forward(x))
    }
}

/// [sin(t f), cos(t f)] of each timestep [B] → [B, width].
fn time_embedding(timestep: Tensor<1>, width: usize) -> Tensor<2> {
    let device = timestep.device();
    let frequencies = volt_core::policy_math::diffusion::timestep_frequencies(width);
    let half = frequencies.len();
    let frequencies = Tensor::<2>::from_data(TensorData::new(frequencies, [1, half]), &device);
    let [batch] = timestep.dims();
    let angles = timestep.reshape([batch, 1]).matmul(frequencies);
    Tensor::cat(vec![angles.clone().sin(), angles.cos()], 1)
}

/// Causal self-attention: action token t sees tokens s ≤ t.
pub fn causal_bias(horizon: usize) -> Vec<f32> {
    let mut bias = vec![0.0; horizon * horizon];
    for t in 0..horizon {
        for s in t + 1..horizon {
            bias[t * horizon + s] = MASKED;
        }
    }
    bias
}

/// Cross-attention: action token t sees the time and observation token s when t ≥ s − 1
/// (diffusion_policy's rule); the future-action tokens are seen by every action token.
pub fn memory_bias(horizon: usize, obs_horizon: usize, future: usize) -> Vec<f32> {
    let tokens = 1 + obs_horizon + future;
    let mut bias = vec![0.0; horizon * tokens];
    for t in 0..horizon {
        for s in 0..1 + obs_horizon {
            if t + 1 < s {
                bias[t * tokens + s] = MASKED;
            }
        }
    }
    bias
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_tokens_see_the_condition_tokens_of_their_time_and_every_future_token() {
        // To = 2: tokens [time, obs1, obs2, future1]; action token t sees s when t ≥ s − 1.
        let bias = memory_bias(3, 2, 1);
        let visible = |t: usize, s: usize| bias[t * 4 + s] == 0.0;
        assert!(visible(0, 0) && visible(0, 1) && !visible(0, 2) && visible(0, 3));
        assert!((0..4).all(|s| visible(1, s) && visible(2, s)));
        let causal = causal_bias(3);
        assert_eq!(causal, vec![0.0, MASKED, MASKED, 0.0, 0.0, MASKED, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn the_network_predicts_noise_of_the_sample_shape_and_uses_the_future_switch() {
        let spec = crate::test_support::spec();
        let device = Device::default();
        device.seed(7);
        let model = Denoiser::new(&spec.model, &device).unwrap();
        let m = &spec.model;
        let input = |on: f32| DenoiserInput {
            sample: Tensor::ones([2, m.pred_horizon, m.action_dim], &device),
            timestep: Tensor::from_data(TensorData::new(vec![3.0f32, 50.0], [2]), &device),
            obs: Tensor::zeros([2, m.obs_horizon, m.obs_dim], &device),
            images: None,
            future: Tensor::ones([2, m.future_horizon, m.action_dim], &device),
            future_on: Tensor::from_data(TensorData::new(vec![on; 2], [2]), &device),
        };
        let with = model.forward(input(1.0));
        assert_eq!(with.dims(), [2, m.pred_horizon, m.action_dim]);
        let without = model.forward(input(0.0));
        let difference: f32 = (with - without).abs().max().into_scalar();
        // Through small N(0, 0.02) weights the effect is small, but any effect means the switch
        // reaches the output.
        assert!(difference > 0.0, "the null tokens replace the future actions");
        let bad = ModelConfig { width: 30, heads: 4, ..spec.model.clone() };
        assert!(Denoiser::new(&bad, &device).is_err());
    }
}
