//! One shard of a batch (a few samples, one thread): the forward pass keeping what the
//! backward needs, and the backward pass into the shard's own gradient vector.

use crate::batch::Batch;
use crate::kernels::{
    add_column_sums, fill_rows, gelu, gelu_derivative, layer_norm, layer_norm_backward, matmul, mish, mish_derivative,
    MaskRng,
};
use crate::layout::{AttentionSpan, LayerSpan, LinearSpan, NormSpan};
use crate::{Layout, Shape};

/// Dropout of one step: masks drawn from the step's seed, per sample.
#[derive(Clone, Copy)]
pub struct Dropout {
    pub step_seed: u64,
    /// Index in the whole batch of the shard's first sample.
    pub first_sample: usize,
    pub keep_probability: f32,
}

/// Dropout sites of one layer (the seed's `site` is `layer · SITES + site`).
const SITES: u64 = 8;
const SELF_WEIGHTS: u64 = 0;
const SELF_RESIDUAL: u64 = 1;
const CROSS_WEIGHTS: u64 = 2;
const CROSS_RESIDUAL: u64 = 3;
const FEEDFORWARD_HIDDEN: u64 = 4;
const FEEDFORWARD_RESIDUAL: u64 = 5;

/// Fills `keep` (samples × `per_sample`) with the masks of `site`, or all 1 without dropout.
#[inline(always)]
fn draw_masks(keep: &mut [u8], per_sample: usize, dropout: Option<Dropout>, site: u64) {
    match dropout {
        Some(d) => {
            for (s, chunk) in keep.chunks_mut(per_sample).enumerate() {
                MaskRng::new(d.step_seed, site, (d.first_sample + s) as u64).fill(chunk, d.keep_probability);
            }
        }
        None => keep.fill(1),
    }
}

fn inverse_keep(dropout: Option<Dropout>) -> f32 {
    dropout.map_or(1.0, |d| 1.0 / d.keep_probability)
}

/// The sizes one shard works with.
#[derive(Clone, Copy)]
struct Dims {
    /// Samples.
    b: usize,
    h: usize,
    /// Condition tokens.
    c: usize,
    to: usize,
    f: usize,
    a: usize,
    d: usize,
    ff: usize,
    heads: usize,
}

impl Dims {
    fn new(shape: &Shape, samples: usize) -> Self {
        Dims {
            b: samples,
            h: shape.pred_horizon,
            c: shape.condition_tokens(),
            to: shape.obs_horizon,
            f: shape.future_horizon,
            a: shape.action_dim,
            d: shape.width,
            ff: shape.feedforward,
            heads: shape.heads,
        }
    }
    /// Action-token rows.
    fn r(&self) -> usize {
        self.b * self.h
    }
    /// Condition-token rows.
    fn rc(&self) -> usize {
        self.b * self.c
    }
}

/// What one attention block's backward needs from its forward: its LayerNorm, projections,
/// softmax weights (before dropout), the attended values and the dropout masks.
struct AttentionTape {
    h: Vec<f32>,
    mean: Vec<f32>,
    rstd: Vec<f32>,
    q: Vec<f32>,
    /// Keys and values: of the action tokens (self-attention) or the memory (cross).
    k: Vec<f32>,
    v: Vec<f32>,
    weights: Vec<f32>,
    keep_weights: Vec<u8>,
    attended: Vec<f32>,
    keep: Vec<u8>,
}

impl AttentionTape {
    fn new(m: Dims, key_rows: usize, keys_per_sample: usize) -> Self {
        let (r, d) = (m.r(), m.d);
        let weights = m.b * m.heads * m.h * keys_per_sample;
        AttentionTape {
            h: vec![0.0; r * d],
            mean: vec![0.0; r],
            rstd: vec![0.0; r],
            q: vec![0.0; r * d],
            k: vec![0.0; key_rows * d],
            v: vec![0.0; key_rows * d],
            weights: vec![0.0; weights],
            keep_weights: vec![0; weights],
            attended: vec![0.0; r * d],
            keep: vec![0; r * d],
        }
    }
}

/// What one layer's backward needs from its forward.
struct LayerTape {
    self_block: AttentionTape,
    cross_block: AttentionTape,
    h_ff: Vec<f32>,
    mean_ff: Vec<f32>,
    rstd_ff: Vec<f32>,
    /// Pre-activation of the hidden layer [R, ff].
    z: Vec<f32>,
    keep_hidden: Vec<u8>,
    /// GELU(z) after dropout: the input of the second linear layer.
    hidden: Vec<f32>,
    keep_ff: Vec<u8>,
}

impl LayerTape {
    fn new(m: Dims) -> Self {
        let (r, d) = (m.r(), m.d);
        LayerTape {
            self_block: AttentionTape::new(m, r, m.h),
            cross_block: AttentionTape::new(m, m.rc(), m.c),
            h_ff: vec![0.0; r * d],
            mean_ff: vec![0.0; r],
            rstd_ff: vec![0.0; r],
            z: vec![0.0; r * m.ff],
            keep_hidden: vec![0; r * m.ff],
            hidden: vec![0.0; r * m.ff],
            keep_ff: vec![0; r * d],
        }
    }
}

/// One pre-norm attention block's place in the network: its parameters, sizes, mask, the
/// dropout sites of its weights and residual, and the memory it attends to (None: itself).
#[derive(Clone, Copy)]
struct Block<'a> {
    norm: NormSpan,
    attention: AttentionSpan,
    dims: AttentionDims,
    visible: &'a [bool],
    sites: (u64, u64),
    memory: Option<&'a [f32]>,
    epsilon: f32,
}

/// A layer's self- and cross-attention blocks.
fn layer_blocks<'a>(
    shape: &'a Shape,
    spans: &LayerSpan,
    self_dims: AttentionDims,
    cross_dims: AttentionDims,
    site: u64,
    memory: &'a [f32],
) -> (Block<'a>, Block<'a>) {
    let self_block = Block {
        norm: spans.norm_self,
        attention: spans.self_attention,
        dims: self_dims,
        visible: &shape.self_visible,
        sites: (site + SELF_WEIGHTS, site + SELF_RESIDUAL),
        memory: None,
        epsilon: shape.layer_norm_epsilon,
    };
    let cross_block = Block {
        norm: spans.norm_cross,
        attention: spans.cross_attention,
        dims: cross_dims,
        visible: &shape.cross_visible,
        sites: (site + CROSS_WEIGHTS, site + CROSS_RESIDUAL),
        memory: Some(memory),
        epsilon: shape.layer_norm_epsilon,
    };
    (self_block, cross_block)
}

/// x_out = x + dropout(attention(LN(x), keys)).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block_forward(
    tape: &mut AttentionTape,
    tmp: &mut [f32],
    x: &[f32],
    x_out: &mut [f32],
    block: Block,
    p: &[f32],
    dropout: Option<Dropout>,
    inv_keep: f32,
) {
    let m = block.dims;
    let (r, d) = (m.b * m.lq, m.d);
    norm(&mut tape.h, &mut tape.mean, &mut tape.rstd, x, block.norm, p, block.epsilon);
    let AttentionSpan { query, key, value, output } = block.attention;
    linear(&mut tape.q, &tape.h, r, query, p);
    let keys = block.memory.unwrap_or(&tape.h);
    linear(&mut tape.k, keys, m.b * m.lk, key, p);
    linear(&mut tape.v, keys, m.b * m.lk, value, p);
    draw_masks(&mut tape.keep_weights, m.heads * m.lq * m.lk, dropout, block.sites.0);
    attention_forward(
        &mut tape.weights,
        &tape.keep_weights,
        &mut tape.attended,
        (&tape.q, &tape.k, &tape.v),
        m,
        block.visible,
        inv_keep,
    );
    linear(tmp, &tape.attended, r, output, p);
    draw_masks(&mut tape.keep, m.lq * d, dropout, block.sites.1);
    residual(x_out, x, tmp, &tape.keep, inv_keep);
}

/// The backward of [`block_forward`]: `sc.dx` holds ∂L/∂x_out and becomes ∂L/∂x; the memory's
/// gradient, for a cross block, accumulates in `sc.dmemory`.
#[inline(always)]
fn block_backward(
    tape: &AttentionTape,
    sc: &mut Scratch,
    g: &mut [f32],
    x: &[f32],
    block: Block,
    p: &[f32],
    inv_keep: f32,
) {
    let m = block.dims;
    let (r, key_rows, d) = (m.b * m.lq, m.b * m.lk, m.d);
    let AttentionSpan { query, key, value, output } = block.attention;
    masked(&mut sc.tmp, &sc.dx, &tape.keep, inv_keep);
    linear_backward(g, Some((&mut sc.dattended, false)), &sc.tmp, &tape.attended, r, output, p);
    sc.dq.fill(0.0);
    sc.dk[..key_rows * d].fill(0.0);
    sc.dv[..key_rows * d].fill(0.0);
    attention_backward(
        (&mut sc.dq, &mut sc.dk, &mut sc.dv),
        &mut sc.drow,
        &sc.dattended,
        &tape.weights,
        &tape.keep_weights,
        (&tape.q, &tape.k, &tape.v),
        m,
        block.visible,
        inv_keep,
    );
    linear_backward(g, Some((&mut sc.dh, false)), &sc.dq, &tape.h, r, query, p);
    match block.memory {
        Some(memory) => {
            linear_backward(g, Some((&mut sc.dmemory, true)), &sc.dk, memory, key_rows, key, p);
            linear_backward(g, Some((&mut sc.dmemory, true)), &sc.dv, memory, key_rows, value, p);
        }
        None => {
            linear_backward(g, Some((&mut sc.dh, true)), &sc.dk, &tape.h, r, key, p);
            linear_backward(g, Some((&mut sc.dh, true)), &sc.dv, &tape.h, r, value, p);
        }
    }
    norm_backward(g, &mut sc.dx, &sc.dh, x, &tape.mean, &tape.rstd, block.norm, p);
}

/// Buffers of the backward (and a few of the forward) reused every step.
struct Scratch {
    tmp: Vec<f32>,
    dx: Vec<f32>,
    dh: Vec<f32>,
    dattended: Vec<f32>,
    dq: Vec<f32>,
    dk: Vec<f32>,
    dv: Vec<f32>,
    dhidden: Vec<f32>,
    dmemory: Vec<f32>,
    dencoder: Vec<f32>,
    dcondition: Vec<f32>,
    obs_rows: Vec<f32>,
    future_rows: Vec<f32>,
    dpred: Vec<f32>,
    drow: Vec<f32>,
}

pub struct Shard {
    dims: Dims,
    pub gradients: Vec<f32>,
    /// Condition tokens entering the encoder [Rc, d].
    condition: Vec<f32>,
    encoder_z: Vec<f32>,
    encoder_a: Vec<f32>,
    memory: Vec<f32>,
    /// The residual stream: 3 states per layer plus the output [R, d] each.
    stream: Vec<Vec<f32>>,
    layers: Vec<LayerTape>,
    h_final: Vec<f32>,
    mean_final: Vec<f32>,
    rstd_final: Vec<f32>,
    pub pred: Vec<f32>,
    scratch: Scratch,
}

#[inline(always)]
fn linear(out: &mut [f32], x: &[f32], rows: usize, lin: LinearSpan, p: &[f32]) {
    let out = &mut out[..rows * lin.d_out];
    fill_rows(out, &p[lin.bias.range()]);
    matmul(out, x, &p[lin.weight.range()], (rows, lin.d_out, lin.d_in), false, false, true);
}

/// dW += xᵀ dy, db += Σ dy, and, when asked, dx (+)= dy Wᵀ.
#[inline(always)]
fn linear_backward(
    grads: &mut [f32],
    dx: Option<(&mut [f32], bool)>,
    dy: &[f32],
    x: &[f32],
    rows: usize,
    lin: LinearSpan,
    p: &[f32],
) {
    let dy = &dy[..rows * lin.d_out];
    matmul(&mut grads[lin.weight.range()], x, dy, (lin.d_in, lin.d_out, rows), true, false, true);
    add_column_sums(&mut grads[lin.bias.range()], dy);
    if let Some((dx, accumulate)) = dx {
        matmul(dx, dy, &p[lin.weight.range()], (rows, lin.d_in, lin.d_out), false, true, accumulate);
    }
}

#[inline(always)]
fn norm(out: &mut [f32], mean: &mut [f32], rstd: &mut [f32], x: &[f32], n: NormSpan, p: &[f32], epsilon: f32) {
    layer_norm(out, mean, rstd, x, (&p[n.gamma.range()], &p[n.beta.range()]), epsilon);
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn norm_backward(
    grads: &mut [f32],
    dx: &mut [f32],
    dy: &[f32],
    x: &[f32],
    mean: &[f32],
    rstd: &[f32],
    n: NormSpan,
    p: &[f32],
) {
    let (beta_at, gamma_at) = (n.beta.range(), n.gamma.range());
    // gamma precedes beta in the layout: split the borrow there.
    let (head, tail) = grads.split_at_mut(beta_at.start);
    layer_norm_backward(dx, &mut head[gamma_at], &mut tail[..n.beta.len], dy, x, mean, rstd, &p[n.gamma.range()]);
}

#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    // Eight partial sums so the loop vectorises without reassociating floats.
    let mut acc = [0.0f32; 8];
    let chunks = a.len() / 8;
    for i in 0..chunks {
        for l in 0..8 {
            acc[l] += a[i * 8 + l] * b[i * 8 + l];
        }
    }
    let mut sum = acc.iter().sum::<f32>();
    for i in chunks * 8..a.len() {
        sum += a[i] * b[i];
    }
    sum
}

#[inline(always)]
fn axpy(y: &mut [f32], alpha: f32, x: &[f32]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

/// The sizes of one attention: `lq` query tokens attend to `lk` key tokens per sample.
#[derive(Clone, Copy)]
struct AttentionDims {
    b: usize,
    lq: usize,
    lk: usize,
    heads: usize,
    d: usize,
}

/// Softmax of the scaled scores over the visible keys, dropout on the weights, the weighted
/// values: `weights` keeps the softmax before dropout.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn attention_forward(
    weights: &mut [f32],
    keep: &[u8],
    out: &mut [f32],
    (q, k, v): (&[f32], &[f32], &[f32]),
    m: AttentionDims,
    visible: &[bool],
    inv_keep: f32,
) {
    let hd = m.d / m.heads;
    let scale = 1.0 / (hd as f32).sqrt();
    for s in 0..m.b {
        for head in 0..m.heads {
            let base = (s * m.heads + head) * m.lq * m.lk;
            for i in 0..m.lq {
                let qi = &q[(s * m.lq + i) * m.d + head * hd..][..hd];
                let row = &mut weights[base + i * m.lk..][..m.lk];
                let seen = &visible[i * m.lk..][..m.lk];
                let mut max = f32::NEG_INFINITY;
                for j in 0..m.lk {
                    if seen[j] {
                        let score = dot(qi, &k[(s * m.lk + j) * m.d + head * hd..][..hd]) * scale;
                        row[j] = score;
                        max = max.max(score);
                    }
                }
                let mut sum = 0.0;
                for j in 0..m.lk {
                    row[j] = if seen[j] { crate::kernels::exp(row[j] - max) } else { 0.0 };
                    sum += row[j];
                }
                let inv = 1.0 / sum;
                let o = &mut out[(s * m.lq + i) * m.d + head * hd..][..hd];
                o.fill(0.0);
                let kept = &keep[base + i * m.lk..][..m.lk];
                for j in 0..m.lk {
                    row[j] *= inv;
                    let w = row[j] * kept[j] as f32 * inv_keep;
                    if w != 0.0 {
                        axpy(o, w, &v[(s * m.lk + j) * m.d + head * hd..][..hd]);
                    }
                }
            }
        }
    }
}

/// The backward of [`attention_forward`]: dq, dk, dv accumulate (zero them first).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn attention_backward(
    (dq, dk, dv): (&mut [f32], &mut [f32], &mut [f32]),
    drow: &mut [f32],
    dout: &[f32],
    weights: &[f32],
    keep: &[u8],
    (q, k, v): (&[f32], &[f32], &[f32]),
    m: AttentionDims,
    visible: &[bool],
    inv_keep: f32,
) {
    let hd = m.d / m.heads;
    let scale = 1.0 / (hd as f32).sqrt();
    for s in 0..m.b {
        for head in 0..m.heads {
            let base = (s * m.heads + head) * m.lq * m.lk;
            for i in 0..m.lq {
                let at_q = (s * m.lq + i) * m.d + head * hd;
                let doi = &dout[at_q..][..hd];
                let row = &weights[base + i * m.lk..][..m.lk];
                let kept = &keep[base + i * m.lk..][..m.lk];
                let seen = &visible[i * m.lk..][..m.lk];
                let dp = &mut drow[..m.lk];
                let mut row_dot = 0.0;
                for j in 0..m.lk {
                    if seen[j] {
                        let at_k = (s * m.lk + j) * m.d + head * hd;
                        let mask = kept[j] as f32 * inv_keep;
                        axpy(&mut dv[at_k..][..hd], row[j] * mask, doi);
                        dp[j] = dot(doi, &v[at_k..][..hd]) * mask;
                        row_dot += row[j] * dp[j];
                    }
                }
                for j in 0..m.lk {
                    if seen[j] {
                        let at_k = (s * m.lk + j) * m.d + head * hd;
                        let ds = row[j] * (dp[j] - row_dot) * scale;
                        axpy(&mut dq[at_q..][..hd], ds, &k[at_k..][..hd]);
                        axpy(&mut dk[at_k..][..hd], ds, &q[at_q..][..hd]);
                    }
                }
            }
        }
    }
}

/// out = x + mask · branch.
#[inline(always)]
fn residual(out: &mut [f32], x: &[f32], branch: &[f32], keep: &[u8], inv_keep: f32) {
    for (((o, x), b), k) in out.iter_mut().zip(x).zip(branch).zip(keep) {
        *o = x + b * (*k as f32 * inv_keep);
    }
}

/// out = dy · mask.
#[inline(always)]
fn masked(out: &mut [f32], dy: &[f32], keep: &[u8], inv_keep: f32) {
    for ((o, d), k) in out.iter_mut().zip(dy).zip(keep) {
        *o = d * (*k as f32 * inv_keep);
    }
}

/// Whether this CPU runs the AVX2 build of the element-wise loops (the same arithmetic, eight
/// lanes wide instead of four).
#[cfg(target_arch = "x86_64")]
fn avx2() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// The stream states before and after one block.
fn stream_pair(stream: &mut [Vec<f32>], before: usize) -> (&[f32], &mut [f32]) {
    let (head, tail) = stream.split_at_mut(before + 1);
    (&head[before], &mut tail[0])
}

impl Shard {
    pub fn new(shape: &Shape, samples: usize, parameters: usize) -> Self {
        let m = Dims::new(shape, samples);
        let (r, rc, d) = (m.r(), m.rc(), m.d);
        let f = |n: usize| vec![0.0f32; n];
        Shard {
            dims: m,
            gradients: f(parameters),
            condition: f(rc * d),
            encoder_z: f(rc * m.ff),
            encoder_a: f(rc * m.ff),
            memory: f(rc * d),
            stream: (0..3 * shape.layers + 1).map(|_| f(r * d)).collect(),
            layers: (0..shape.layers).map(|_| LayerTape::new(m)).collect(),
            h_final: f(r * d),
            mean_final: f(r),
            rstd_final: f(r),
            pred: f(r * m.a),
            scratch: Scratch {
                tmp: f(r * d),
                dx: f(r * d),
                dh: f(r * d),
                dattended: f(r * d),
                dq: f(r * d),
                dk: f(r.max(rc) * d),
                dv: f(r.max(rc) * d),
                dhidden: f(r * m.ff),
                dmemory: f(rc * d),
                dencoder: f(rc * m.ff),
                dcondition: f(rc * d),
                obs_rows: f(m.b * m.to * d),
                future_rows: f(m.b * m.f * d),
                dpred: f(r * m.a),
                drow: f(m.h.max(m.c)),
            },
        }
    }

    /// The forward pass over the shard's samples; `self.pred` holds the predicted noise.
    pub fn forward(&mut self, shape: &Shape, layout: &Layout, p: &[f32], batch: &Batch, dropout: Option<Dropout>) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked at run time).
            return unsafe { self.forward_avx2(shape, layout, p, batch, dropout) };
        }
        self.forward_any(shape, layout, p, batch, dropout)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_avx2(
        &mut self,
        shape: &Shape,
        layout: &Layout,
        p: &[f32],
        batch: &Batch,
        dropout: Option<Dropout>,
    ) {
        self.forward_any(shape, layout, p, batch, dropout)
    }

    #[inline(always)]
    fn forward_any(&mut self, shape: &Shape, layout: &Layout, p: &[f32], batch: &Batch, dropout: Option<Dropout>) {
        let m = self.dims;
        let (r, rc, d, c) = (m.r(), m.rc(), m.d, m.c);
        let inv_keep = inverse_keep(dropout);

        // The condition tokens: time, observations, future actions (or the null tokens).
        let half = d / 2;
        for s in 0..m.b {
            let row = &mut self.condition[s * c * d..][..d];
            for (j, freq) in shape.time_frequencies.iter().enumerate() {
                let angle = batch.timestep[s] * freq;
                row[j] = angle.sin();
                row[half + j] = angle.cos();
            }
        }
        let obs_rows = &mut self.scratch.obs_rows;
        linear(obs_rows, batch.obs, m.b * m.to, layout.obs_embedding, p);
        for s in 0..m.b {
            self.condition[(s * c + 1) * d..][..m.to * d].copy_from_slice(&obs_rows[s * m.to * d..][..m.to * d]);
        }
        if m.f > 0 {
            let future_rows = &mut self.scratch.future_rows;
            linear(future_rows, batch.future, m.b * m.f, layout.future_embedding, p);
            let null = &p[layout.future_null.range()];
            for s in 0..m.b {
                let on = batch.future_on[s];
                let rows = &mut self.condition[(s * c + 1 + m.to) * d..][..m.f * d];
                for ((o, e), n) in rows.iter_mut().zip(&future_rows[s * m.f * d..]).zip(null) {
                    *o = e * on + n * (1.0 - on);
                }
            }
        }
        let position = &p[layout.condition_position.range()];
        for tokens in self.condition.chunks_exact_mut(c * d) {
            axpy(tokens, 1.0, position);
        }
        linear(&mut self.encoder_z, &self.condition, rc, layout.encoder_in, p);
        for (a, z) in self.encoder_a.iter_mut().zip(&self.encoder_z) {
            *a = mish(*z);
        }
        linear(&mut self.memory, &self.encoder_a, rc, layout.encoder_out, p);

        // The action tokens.
        linear(&mut self.stream[0], batch.sample, r, layout.action_embedding, p);
        let position = &p[layout.action_position.range()];
        for tokens in self.stream[0].chunks_exact_mut(m.h * d) {
            axpy(tokens, 1.0, position);
        }

        let self_dims = AttentionDims { b: m.b, lq: m.h, lk: m.h, heads: m.heads, d };
        let cross_dims = AttentionDims { lk: c, ..self_dims };
        for (l, (spans, tape)) in layout.layers.iter().zip(self.layers.iter_mut()).enumerate() {
            let site = l as u64 * SITES;
            let tmp = &mut self.scratch.tmp;
            let (self_block, cross_block) = layer_blocks(shape, spans, self_dims, cross_dims, site, &self.memory);
            let (x, x1) = stream_pair(&mut self.stream, 3 * l);
            block_forward(&mut tape.self_block, tmp, x, x1, self_block, p, dropout, inv_keep);
            let (x1, x2) = stream_pair(&mut self.stream, 3 * l + 1);
            block_forward(&mut tape.cross_block, tmp, x1, x2, cross_block, p, dropout, inv_keep);
            // Feed-forward.
            let (x2, x3) = stream_pair(&mut self.stream, 3 * l + 2);
            norm(
                &mut tape.h_ff,
                &mut tape.mean_ff,
                &mut tape.rstd_ff,
                x2,
                spans.norm_feedforward,
                p,
                shape.layer_norm_epsilon,
            );
            linear(&mut tape.z, &tape.h_ff, r, spans.feedforward_in, p);
            draw_masks(&mut tape.keep_hidden, m.h * m.ff, dropout, site + FEEDFORWARD_HIDDEN);
            for ((hidden, z), k) in tape.hidden.iter_mut().zip(&tape.z).zip(&tape.keep_hidden) {
                *hidden = gelu(*z) * (*k as f32 * inv_keep);
            }
            linear(tmp, &tape.hidden, r, spans.feedforward_out, p);
            draw_masks(&mut tape.keep_ff, m.h * d, dropout, site + FEEDFORWARD_RESIDUAL);
            residual(x3, x2, tmp, &tape.keep_ff, inv_keep);
        }
        let last = &self.stream[3 * shape.layers];
        norm(
            &mut self.h_final,
            &mut self.mean_final,
            &mut self.rstd_final,
            last,
            layout.final_norm,
            p,
            shape.layer_norm_epsilon,
        );
        linear(&mut self.pred, &self.h_final, r, layout.head, p);
    }

    /// The sum of squared errors against `batch.target`, and the backward pass of
    /// `loss = SSE / total_values` into `self.gradients` (overwritten).
    pub fn backward(
        &mut self,
        shape: &Shape,
        layout: &Layout,
        p: &[f32],
        batch: &Batch,
        dropout: Option<Dropout>,
        total_values: usize,
    ) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked at run time).
            return unsafe { self.backward_avx2(shape, layout, p, batch, dropout, total_values) };
        }
        self.backward_any(shape, layout, p, batch, dropout, total_values)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn backward_avx2(
        &mut self,
        shape: &Shape,
        layout: &Layout,
        p: &[f32],
        batch: &Batch,
        dropout: Option<Dropout>,
        total_values: usize,
    ) -> f64 {
        self.backward_any(shape, layout, p, batch, dropout, total_values)
    }

    #[inline(always)]
    fn backward_any(
        &mut self,
        shape: &Shape,
        layout: &Layout,
        p: &[f32],
        batch: &Batch,
        dropout: Option<Dropout>,
        total_values: usize,
    ) -> f64 {
        let m = self.dims;
        let (r, rc, d, c) = (m.r(), m.rc(), m.d, m.c);
        let inv_keep = inverse_keep(dropout);
        let g = &mut self.gradients;
        g.fill(0.0);
        let sc = &mut self.scratch;

        let mut sse = 0.0f64;
        let scale = 2.0 / total_values as f32;
        for ((dp, pred), target) in sc.dpred.iter_mut().zip(&self.pred).zip(batch.target) {
            let e = pred - target;
            sse += (e * e) as f64;
            *dp = e * scale;
        }
        linear_backward(g, Some((&mut sc.dh, false)), &sc.dpred, &self.h_final, r, layout.head, p);
        sc.dx.fill(0.0);
        let last = &self.stream[3 * shape.layers];
        norm_backward(g, &mut sc.dx, &sc.dh, last, &self.mean_final, &self.rstd_final, layout.final_norm, p);
        sc.dmemory.fill(0.0);

        let self_dims = AttentionDims { b: m.b, lq: m.h, lk: m.h, heads: m.heads, d };
        let cross_dims = AttentionDims { lk: c, ..self_dims };
        for (l, (spans, tape)) in layout.layers.iter().zip(self.layers.iter()).enumerate().rev() {
            let site = l as u64 * SITES;
            let (x, x1, x2) = (&self.stream[3 * l], &self.stream[3 * l + 1], &self.stream[3 * l + 2]);
            // Feed-forward: dx holds ∂L/∂x3 and becomes ∂L/∂x2.
            masked(&mut sc.tmp, &sc.dx, &tape.keep_ff, inv_keep);
            linear_backward(g, Some((&mut sc.dhidden, false)), &sc.tmp, &tape.hidden, r, spans.feedforward_out, p);
            for ((dz, z), k) in sc.dhidden.iter_mut().zip(&tape.z).zip(&tape.keep_hidden) {
                *dz *= (*k as f32 * inv_keep) * gelu_derivative(*z);
            }
            linear_backward(g, Some((&mut sc.dh, false)), &sc.dhidden, &tape.h_ff, r, spans.feedforward_in, p);
            norm_backward(g, &mut sc.dx, &sc.dh, x2, &tape.mean_ff, &tape.rstd_ff, spans.norm_feedforward, p);
            let (self_block, cross_block) = layer_blocks(shape, spans, self_dims, cross_dims, site, &self.memory);
            // Cross-attention: ∂L/∂x2 → ∂L/∂x1, and the memory's gradient.
            block_backward(&tape.cross_block, sc, g, x1, cross_block, p, inv_keep);
            // Self-attention: ∂L/∂x1 → ∂L/∂x.
            block_backward(&tape.self_block, sc, g, x, self_block, p, inv_keep);
        }

        // The action tokens' embedding and positions.
        linear_backward(g, None, &sc.dx, batch.sample, r, layout.action_embedding, p);
        add_column_sums(&mut g[layout.action_position.range()], &sc.dx[..r * d]);

        // The condition encoder, then its tokens.
        linear_backward(g, Some((&mut sc.dencoder, false)), &sc.dmemory, &self.encoder_a, rc, layout.encoder_out, p);
        for (de, z) in sc.dencoder.iter_mut().zip(&self.encoder_z) {
            *de *= mish_derivative(*z);
        }
        linear_backward(g, Some((&mut sc.dcondition, false)), &sc.dencoder, &self.condition, rc, layout.encoder_in, p);
        add_column_sums(&mut g[layout.condition_position.range()], &sc.dcondition[..rc * d]);
        for s in 0..m.b {
            sc.obs_rows[s * m.to * d..][..m.to * d].copy_from_slice(&sc.dcondition[(s * c + 1) * d..][..m.to * d]);
        }
        linear_backward(g, None, &sc.obs_rows, batch.obs, m.b * m.to, layout.obs_embedding, p);
        if m.f > 0 {
            let null_at = layout.future_null.start;
            for s in 0..m.b {
                let on = batch.future_on[s];
                let rows = &sc.dcondition[(s * c + 1 + m.to) * d..][..m.f * d];
                for (i, v) in rows.iter().enumerate() {
                    sc.future_rows[s * m.f * d + i] = v * on;
                    g[null_at + i] += v * (1.0 - on);
                }
            }
            linear_backward(g, None, &sc.future_rows, batch.future, m.b * m.f, layout.future_embedding, p);
        }
        sse
    }
}
