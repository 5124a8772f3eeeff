//! Where each parameter of the denoising network lives in one flat `f32` vector. The order is
//! burn's visiting order of `volt_policy::model::Denoiser` (fields in declaration order, a
//! linear layer's weight `[d_in, d_out]` then its bias, a norm's gamma then beta), so a model
//! converts to and from this vector parameter by parameter.

use crate::Shape;

/// A run of consecutive parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    pub start: usize,
    pub len: usize,
}

impl Span {
    pub fn range(self) -> std::ops::Range<usize> {
        self.start..self.start + self.len
    }
}

/// y = x W + b with W stored `[d_in, d_out]` row-major.
#[derive(Clone, Copy, Debug)]
pub struct LinearSpan {
    pub weight: Span,
    pub bias: Span,
    pub d_in: usize,
    pub d_out: usize,
}

#[derive(Clone, Copy, Debug)]
pub struct NormSpan {
    pub gamma: Span,
    pub beta: Span,
}

#[derive(Clone, Copy, Debug)]
pub struct AttentionSpan {
    pub query: LinearSpan,
    pub key: LinearSpan,
    pub value: LinearSpan,
    pub output: LinearSpan,
}

#[derive(Clone, Copy, Debug)]
pub struct LayerSpan {
    pub norm_self: NormSpan,
    pub self_attention: AttentionSpan,
    pub norm_cross: NormSpan,
    pub cross_attention: AttentionSpan,
    pub norm_feedforward: NormSpan,
    pub feedforward_in: LinearSpan,
    pub feedforward_out: LinearSpan,
}

/// Every parameter's place, and the shapes in order (what a converter checks against).
#[derive(Clone, Debug)]
pub struct Layout {
    pub obs_embedding: LinearSpan,
    pub future_embedding: LinearSpan,
    /// `[1, max(F, 1), d]`
    pub future_null: Span,
    /// `[1, 1 + To + F, d]`
    pub condition_position: Span,
    pub encoder_in: LinearSpan,
    pub encoder_out: LinearSpan,
    pub action_embedding: LinearSpan,
    /// `[1, H, d]`
    pub action_position: Span,
    pub layers: Vec<LayerSpan>,
    pub final_norm: NormSpan,
    pub head: LinearSpan,
    /// Each parameter tensor's shape, in order.
    pub shapes: Vec<Vec<usize>>,
    /// Linear weights: the parameters AdamW decays.
    pub decayed: Vec<Span>,
    pub len: usize,
}

struct Builder {
    shapes: Vec<Vec<usize>>,
    decayed: Vec<Span>,
    len: usize,
}

impl Builder {
    fn tensor(&mut self, shape: &[usize]) -> Span {
        let span = Span { start: self.len, len: shape.iter().product() };
        self.len += span.len;
        self.shapes.push(shape.to_vec());
        span
    }

    fn linear(&mut self, d_in: usize, d_out: usize) -> LinearSpan {
        let weight = self.tensor(&[d_in, d_out]);
        self.decayed.push(weight);
        LinearSpan { weight, bias: self.tensor(&[d_out]), d_in, d_out }
    }

    fn norm(&mut self, width: usize) -> NormSpan {
        NormSpan { gamma: self.tensor(&[width]), beta: self.tensor(&[width]) }
    }

    fn attention(&mut self, width: usize) -> AttentionSpan {
        AttentionSpan {
            query: self.linear(width, width),
            key: self.linear(width, width),
            value: self.linear(width, width),
            output: self.linear(width, width),
        }
    }
}

impl Layout {
    pub fn new(shape: &Shape) -> Self {
        let (d, f) = (shape.width, shape.feedforward);
        let mut b = Builder { shapes: Vec::new(), decayed: Vec::new(), len: 0 };
        let obs_embedding = b.linear(shape.obs_dim, d);
        let future_embedding = b.linear(shape.action_dim, d);
        let future_null = b.tensor(&[1, shape.future_horizon.max(1), d]);
        let condition_position = b.tensor(&[1, shape.condition_tokens(), d]);
        let encoder_in = b.linear(d, f);
        let encoder_out = b.linear(f, d);
        let action_embedding = b.linear(shape.action_dim, d);
        let action_position = b.tensor(&[1, shape.pred_horizon, d]);
        let layers = (0..shape.layers)
            .map(|_| LayerSpan {
                norm_self: b.norm(d),
                self_attention: b.attention(d),
                norm_cross: b.norm(d),
                cross_attention: b.attention(d),
                norm_feedforward: b.norm(d),
                feedforward_in: b.linear(d, f),
                feedforward_out: b.linear(f, d),
            })
            .collect();
        let final_norm = b.norm(d);
        let head = b.linear(d, shape.action_dim);
        Layout {
            obs_embedding,
            future_embedding,
            future_null,
            condition_position,
            encoder_in,
            encoder_out,
            action_embedding,
            action_position,
            layers,
            final_norm,
            head,
            shapes: b.shapes,
            decayed: b.decayed,
            len: b.len,
        }
    }
}
