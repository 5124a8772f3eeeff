//! The bridge to `volt-fused`, the hand-written training step: the network's shape from a
//! [`ModelConfig`], and burn models to and from the flat parameter vector (checkpoints stay
//! burnpack files, so export, sampling and deploy read fused runs like any other).

use burn::module::{ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use volt_fused::{Layout, Shape};

use super::model::{causal_bias, memory_bias, Denoiser, ModelConfig, LAYER_NORM_EPSILON};

/// The fused network's shape, or why this model trains through burn instead.
pub fn shape(config: &ModelConfig) -> Result<Shape, String> {
    if config.image.is_some() {
        return Err("the fused training step has no camera path; models that see cameras train through burn".into());
    }
    let (h, to, f) = (config.pred_horizon, config.obs_horizon, config.future_horizon);
    let shape = Shape {
        obs_horizon: to,
        pred_horizon: h,
        action_dim: config.action_dim,
        obs_dim: config.obs_dim,
        layers: config.layers,
        heads: config.heads,
        width: config.width,
        feedforward: config.feedforward,
        future_horizon: f,
        dropout: config.attention_dropout as f32,
        layer_norm_epsilon: LAYER_NORM_EPSILON as f32,
        time_frequencies: volt_core::policy_math::diffusion::timestep_frequencies(config.width),
        self_visible: causal_bias(h).iter().map(|&b| b == 0.0).collect(),
        cross_visible: memory_bias(h, to, f).iter().map(|&b| b == 0.0).collect(),
    };
    shape.check().map_err(|e| e.to_string())?;
    Ok(shape)
}

/// Each float parameter's shape in visiting order and, when asked, the values flattened and
/// concatenated.
struct Flatten {
    values: Option<Vec<f32>>,
    shapes: Vec<Vec<usize>>,
}

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        self.shapes.push(value.dims().to_vec());
        if let Some(values) = &mut self.values {
            values.extend(value.into_data().iter::<f32>());
        }
    }
}

/// The model's parameters as the fused layout's flat vector.
pub fn flatten(model: &Denoiser, layout: &Layout) -> Result<Vec<f32>, String> {
    let mut visit = Flatten { values: Some(Vec::with_capacity(layout.len)), shapes: Vec::new() };
    model.visit(&mut visit);
    if visit.shapes != layout.shapes {
        return Err(format!(
            "the model's parameter shapes ({} tensors) differ from the fused layout's ({} tensors)",
            visit.shapes.len(),
            layout.shapes.len()
        ));
    }
    Ok(visit.values.unwrap_or_default())
}

/// Replaces each float parameter, in visiting order, by the next slice of `values`.
struct Unflatten<'a> {
    values: &'a [f32],
    at: usize,
    device: Device,
}

impl ModuleMapper for Unflatten<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (values, device) = (self.values, self.device.clone());
        let at = &mut self.at;
        param.map(|tensor| {
            let dims = tensor.dims();
            let n: usize = dims.iter().product();
            let data = TensorData::new(values[*at..*at + n].to_vec(), dims);
            *at += n;
            let tracked = tensor.is_require_grad();
            let tensor = Tensor::from_data(data, &device);
            if tracked {
                tensor.require_grad()
            } else {
                tensor
            }
        })
    }
}

/// A burn model of `config`'s shape holding `values` (a flat vector of `layout`).
pub fn to_model(config: &ModelConfig, layout: &Layout, values: &[f32], device: &Device) -> Result<Denoiser, String> {
    if values.len() != layout.len {
        return Err(format!("{} parameters where the model has {}", values.len(), layout.len));
    }
    let model = Denoiser::new(config, device)?;
    let mut visit = Flatten { values: None, shapes: Vec::new() };
    model.visit(&mut visit);
    if visit.shapes != layout.shapes {
        return Err("the model's parameter shapes differ from the fused layout's".into());
    }
    Ok(model.map(&mut Unflatten { values, at: 0, device: device.clone() }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::DenoiserInput;

    /// The test network with two layers, so a layer's output feeding the next is covered too.
    fn config() -> ModelConfig {
        let mut config = crate::test_support::spec().model;
        config.layers = 2;
        config.obs_dim = 5;
        config.action_dim = 3;
        config.attention_dropout = 0.0;
        config
    }

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = fastrand::Rng::with_seed(seed);
        (0..n).map(|_| rng.f32() * 2.0 - 1.0).collect()
    }

    struct Inputs {
        sample: Vec<f32>,
        timestep: Vec<f32>,
        obs: Vec<f32>,
        future: Vec<f32>,
        future_on: Vec<f32>,
        target: Vec<f32>,
    }

    const BATCH: usize = 3;

    fn inputs(c: &ModelConfig) -> Inputs {
        let window = c.pred_horizon * c.action_dim;
        Inputs {
            sample: values(BATCH * window, 1),
            timestep: vec![3.0, 40.0, 97.0],
            obs: values(BATCH * c.obs_horizon * c.obs_dim, 2),
            future: values(BATCH * c.future_horizon * c.action_dim, 3),
            future_on: vec![1.0, 0.0, 1.0],
            target: values(BATCH * window, 4),
        }
    }

    fn burn_input(c: &ModelConfig, i: &Inputs, device: &Device) -> DenoiserInput {
        let t3 = |v: &[f32], rows: usize, width: usize| {
            Tensor::<3>::from_data(TensorData::new(v.to_vec(), [BATCH, rows, width]), device)
        };
        let t1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [BATCH]), device);
        DenoiserInput {
            sample: t3(&i.sample, c.pred_horizon, c.action_dim),
            timestep: t1(&i.timestep),
            obs: t3(&i.obs, c.obs_horizon, c.obs_dim),
            images: None,
            future: t3(&i.future, c.future_horizon, c.action_dim),
            future_on: t1(&i.future_on),
        }
    }

    fn fused_batch(i: &Inputs) -> volt_fused::Batch<'_> {
        volt_fused::Batch {
            sample: &i.sample,
            timestep: &i.timestep,
            obs: &i.obs,
            future: &i.future,
            future_on: &i.future_on,
            target: &i.target,
        }
    }

    /// Each parameter's gradient in visiting order, flattened.
    struct Gradients<'a> {
        grads: &'a burn::tensor::Gradients,
        values: Vec<f32>,
    }

    impl ModuleVisitor for Gradients<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let grad = param.val().grad(self.grads).expect("every parameter has a gradient");
            self.values.extend(grad.into_data().iter::<f32>());
        }
    }

    #[test]
    fn the_fused_step_computes_burns_forward_and_gradients() {
        let c = config();
        let device = Device::default().autodiff();
        device.seed(5);
        let model = Denoiser::new(&c, &device).unwrap();
        let shape = shape(&c).unwrap();
        let mut trainer = volt_fused::Trainer::new(shape, BATCH, 2).unwrap();
        let params = flatten(&model, trainer.layout()).unwrap();
        let i = inputs(&c);

        // Through a model rebuilt from the flat vector: the round trip is exact.
        let rebuilt = to_model(&c, trainer.layout(), &params, &device).unwrap();
        assert_eq!(flatten(&rebuilt, trainer.layout()).unwrap(), params);

        let predicted = rebuilt.forward(burn_input(&c, &i, &device));
        let burn_out: Vec<f32> = predicted.clone().into_data().iter::<f32>().collect();
        let fused_out = trainer.predict(&params, &fused_batch(&i)).unwrap();
        for (k, (a, b)) in burn_out.iter().zip(&fused_out).enumerate() {
            assert!((a - b).abs() < 1e-5, "output {k}: burn {a}, fused {b}");
        }

        let target =
            Tensor::<3>::from_data(TensorData::new(i.target.clone(), [BATCH, c.pred_horizon, c.action_dim]), &device);
        let loss = (predicted - target).powi_scalar(2).mean();
        let burn_loss: f32 = loss.clone().into_scalar();
        let grads = loss.backward();
        let mut visit = Gradients { grads: &grads, values: Vec::new() };
        rebuilt.visit(&mut visit);
        let fused_loss = trainer.loss_and_gradients(&params, &fused_batch(&i), None).unwrap();
        assert!((burn_loss as f64 - fused_loss).abs() < 1e-5, "loss: burn {burn_loss}, fused {fused_loss}");
        let scale = visit.values.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        for (k, (a, b)) in visit.values.iter().zip(trainer.gradients()).enumerate() {
            assert!((a - b).abs() <= 1e-4 * scale, "gradient {k}: burn {a}, fused {b} (largest {scale})");
        }
    }

    #[test]
    fn camera_models_are_refused_with_the_reason() {
        let spec = crate::PolicySpec::untrained(crate::Preset::cpu(), &["front".to_string()]);
        let error = shape(&spec.model).unwrap_err();
        assert!(error.contains("cameras train through burn"), "{error}");
    }
}
