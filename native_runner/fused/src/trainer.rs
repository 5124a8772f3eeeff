//! One training step over a whole batch: the batch cut into shards (contiguous samples), each
//! shard's forward and backward on its own thread, the shards' gradients summed in a fixed
//! order — so a step's result depends on the shard count, never on thread timing.

use rayon::prelude::*;

use crate::batch::Batch;
use crate::shard::{Dropout, Shard};
use crate::{FusedError, Layout, Shape};

/// The network's shape, its layout and the shards' buffers for batches of one size.
pub struct Trainer {
    shape: Shape,
    layout: Layout,
    batch_size: usize,
    shards: Vec<(std::ops::Range<usize>, Shard)>,
    gradients: Vec<f32>,
}

/// Elements per parallel chunk of the gradient sum.
const CHUNK: usize = 1 << 14;

impl Trainer {
    /// Buffers for batches of `batch_size` cut into `shards` parts (at most one per sample).
    pub fn new(shape: Shape, batch_size: usize, shards: usize) -> Result<Self, FusedError> {
        shape.check()?;
        if batch_size == 0 {
            return Err(FusedError::Shape("the batch size must be at least 1".into()));
        }
        let layout = Layout::new(&shape);
        let count = shards.clamp(1, batch_size);
        let shards = (0..count)
            .map(|i| {
                let range = i * batch_size / count..(i + 1) * batch_size / count;
                let shard = Shard::new(&shape, range.len(), layout.len);
                (range, shard)
            })
            .collect();
        Ok(Trainer { gradients: vec![0.0; layout.len], shape, layout, batch_size, shards })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn shard_count(&self) -> usize {
        self.shards.len()
    }

    fn check_parameters(&self, params: &[f32]) -> Result<(), FusedError> {
        if params.len() != self.layout.len {
            return Err(FusedError::ParameterCount {
                what: "parameters",
                expected: self.layout.len,
                got: params.len(),
            });
        }
        Ok(())
    }

    /// The mean squared error of the prediction against `batch.target` and its gradient
    /// (in [`Trainer::gradients`]); dropout masks come from `dropout_seed` when given.
    pub fn loss_and_gradients(
        &mut self,
        params: &[f32],
        batch: &Batch,
        dropout_seed: Option<u64>,
    ) -> Result<f64, FusedError> {
        self.check_parameters(params)?;
        batch.check(&self.shape, self.batch_size)?;
        let (shape, layout) = (&self.shape, &self.layout);
        let total_values = self.batch_size * shape.pred_horizon * shape.action_dim;
        let keep_probability = 1.0 - shape.dropout;
        let sums: Vec<f64> = self
            .shards
            .par_iter_mut()
            .map(|(range, shard)| {
                let part = batch.samples(shape, range.clone());
                let dropout = dropout_seed.filter(|_| shape.dropout > 0.0).map(|step_seed| Dropout {
                    step_seed,
                    first_sample: range.start,
                    keep_probability,
                });
                shard.forward(shape, layout, params, &part, dropout);
                shard.backward(shape, layout, params, &part, dropout, total_values)
            })
            .collect();
        let shards = &self.shards;
        self.gradients.par_chunks_mut(CHUNK).enumerate().for_each(|(i, out)| {
            let at = i * CHUNK;
            out.copy_from_slice(&shards[0].1.gradients[at..at + out.len()]);
            for (_, shard) in &shards[1..] {
                for (o, g) in out.iter_mut().zip(&shard.gradients[at..]) {
                    *o += g;
                }
            }
        });
        Ok(sums.iter().sum::<f64>() / total_values as f64)
    }

    /// ∂loss/∂params of the last [`Trainer::loss_and_gradients`].
    pub fn gradients(&self) -> &[f32] {
        &self.gradients
    }

    /// The network's output `[B, H, A]` without dropout (`batch.target` is not read).
    pub fn predict(&mut self, params: &[f32], batch: &Batch) -> Result<Vec<f32>, FusedError> {
        self.check_parameters(params)?;
        let target = vec![0.0; self.batch_size * self.shape.pred_horizon * self.shape.action_dim];
        let batch = Batch { target: &target, ..*batch };
        batch.check(&self.shape, self.batch_size)?;
        let (shape, layout) = (&self.shape, &self.layout);
        let parts: Vec<Vec<f32>> = self
            .shards
            .par_iter_mut()
            .map(|(range, shard)| {
                shard.forward(shape, layout, params, &batch.samples(shape, range.clone()), None);
                shard.pred.clone()
            })
            .collect();
        Ok(parts.concat())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny network with every part present (two layers, EAG tokens, causal masks).
    fn tiny_shape(dropout: f32) -> Shape {
        let (h, to, f) = (4, 2, 2);
        let c = 1 + to + f;
        let cross_visible = (0..h * c).map(|i| (i % c > to) || i / c + 1 >= i % c).collect();
        Shape {
            obs_horizon: to,
            pred_horizon: h,
            action_dim: 3,
            obs_dim: 5,
            layers: 2,
            heads: 2,
            width: 8,
            feedforward: 16,
            future_horizon: f,
            dropout,
            layer_norm_epsilon: 1e-5,
            time_frequencies: vec![1.0, 0.1, 0.01, 0.001],
            self_visible: (0..h * h).map(|i| i % h <= i / h).collect(),
            cross_visible,
        }
    }

    fn values(n: usize, seed: u64, amplitude: f32) -> Vec<f32> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((state >> 33) as f32 / (1u64 << 31) as f32 * 2.0 - 1.0) * amplitude
            })
            .collect()
    }

    struct Data {
        sample: Vec<f32>,
        timestep: Vec<f32>,
        obs: Vec<f32>,
        future: Vec<f32>,
        future_on: Vec<f32>,
        target: Vec<f32>,
    }

    impl Data {
        fn new(shape: &Shape, b: usize) -> Self {
            let (h, a) = (shape.pred_horizon, shape.action_dim);
            Data {
                sample: values(b * h * a, 1, 1.0),
                timestep: (0..b).map(|i| (i * 37 % 100) as f32).collect(),
                obs: values(b * shape.obs_horizon * shape.obs_dim, 2, 1.0),
                future: values(b * shape.future_horizon * a, 3, 1.0),
                future_on: (0..b).map(|i| (i % 3 != 0) as u8 as f32).collect(),
                target: values(b * h * a, 4, 1.0),
            }
        }

        fn batch(&self) -> Batch<'_> {
            Batch {
                sample: &self.sample,
                timestep: &self.timestep,
                obs: &self.obs,
                future: &self.future,
                future_on: &self.future_on,
                target: &self.target,
            }
        }
    }

    fn parameters(layout: &Layout) -> Vec<f32> {
        let mut p = values(layout.len, 5, 0.4);
        // Norm scales near 1 as trained networks have them.
        for layer in &layout.layers {
            for n in [layer.norm_self, layer.norm_cross, layer.norm_feedforward] {
                p[n.gamma.range()].iter_mut().for_each(|g| *g += 1.0);
            }
        }
        p
    }

    #[test]
    fn gradients_match_finite_differences_of_the_loss() {
        let shape = tiny_shape(0.0);
        let b = 3;
        let mut trainer = Trainer::new(shape.clone(), b, 2).unwrap();
        let data = Data::new(&shape, b);
        let mut p = parameters(trainer.layout());
        trainer.loss_and_gradients(&p, &data.batch(), None).unwrap();
        let grads = trainer.gradients().to_vec();
        let step = 1e-2f32;
        let mut worst = 0.0f32;
        for i in 0..p.len() {
            let original = p[i];
            p[i] = original + step;
            let plus = trainer.loss_and_gradients(&p, &data.batch(), None).unwrap();
            p[i] = original - step;
            let minus = trainer.loss_and_gradients(&p, &data.batch(), None).unwrap();
            p[i] = original;
            let numeric = ((plus - minus) / (2.0 * step as f64)) as f32;
            let error = (numeric - grads[i]).abs() / (numeric.abs().max(grads[i].abs()).max(1e-2));
            assert!(error < 2e-2, "parameter {i}: numeric {numeric}, analytic {}", grads[i]);
            worst = worst.max(error);
        }
        assert!(worst > 0.0, "the check compared something");
    }

    #[test]
    fn a_samples_masks_and_outputs_do_not_depend_on_the_shard_count() {
        let shape = tiny_shape(0.3);
        let b = 5;
        let data = Data::new(&shape, b);
        let mut one = Trainer::new(shape.clone(), b, 1).unwrap();
        let mut three = Trainer::new(shape.clone(), b, 3).unwrap();
        let p = parameters(one.layout());
        let loss_one = one.loss_and_gradients(&p, &data.batch(), Some(11)).unwrap();
        let loss_three = three.loss_and_gradients(&p, &data.batch(), Some(11)).unwrap();
        assert!((loss_one - loss_three).abs() < 1e-6 * loss_one, "{loss_one} vs {loss_three}");
        for (a, b) in one.gradients().iter().zip(three.gradients()) {
            assert!((a - b).abs() <= 1e-5 * a.abs().max(1e-3), "{a} vs {b}");
        }
        let again = one.loss_and_gradients(&p, &data.batch(), Some(11)).unwrap();
        assert_eq!(again, loss_one, "the same seed gives the same step");
        let other = one.loss_and_gradients(&p, &data.batch(), Some(12)).unwrap();
        assert_ne!(other, loss_one, "dropout is drawn from the seed");
        let without = one.loss_and_gradients(&p, &data.batch(), None).unwrap();
        let predicted = one.predict(&p, &data.batch()).unwrap();
        let sse: f64 = predicted.iter().zip(&data.target).map(|(p, t)| ((p - t) * (p - t)) as f64).sum();
        assert!((sse / data.target.len() as f64 - without).abs() < 1e-9);
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let shape = tiny_shape(0.0);
        let mut trainer = Trainer::new(shape.clone(), 2, 2).unwrap();
        let data = Data::new(&shape, 3);
        let p = parameters(trainer.layout());
        assert!(matches!(
            trainer.loss_and_gradients(&p, &data.batch(), None),
            Err(FusedError::BatchField { field: "sample", .. })
        ));
        assert!(matches!(
            trainer.loss_and_gradients(&p[1..], &data.batch(), None),
            Err(FusedError::ParameterCount { .. })
        ));
        assert!(Trainer::new(Shape { width: 7, ..shape }, 2, 1).is_err());
    }
}
