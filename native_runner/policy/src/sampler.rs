//! One action chunk from a noise predictor: the DDIM loop of the core's scheduler over a
//! network run by burn or by ONNX Runtime, with Error-Adaptive Guidance towards the previous
//! plan's next actions when asked (the core's `guided_epsilon`: ε = ε_u + (1 + w)(ε_c − ε_u)).

use burn::prelude::*;
use volt_core::policy_math::chunk_schedule::guided_epsilon;
use volt_core::policy_math::diffusion::Ddim;

use super::model::{Denoiser, DenoiserInput};
use super::{PolicySpec, Prediction};

/// The network's inputs for one sample, normalised (images in [0, 1]).
#[derive(Clone, Debug)]
pub struct NetInput<'a> {
    /// [H × A]
    pub sample: &'a [f32],
    pub timestep: f32,
    /// [To × S]
    pub obs: &'a [f32],
    /// [To × cameras × 3 × h × w]
    pub images: Option<&'a [f32]>,
    /// [F × A]
    pub future: &'a [f32],
    pub future_on: f32,
}

/// Something that predicts the noise of samples, several at once (one network call): the burn
/// model or an ONNX session.
pub trait NoisePredictor {
    /// One noise prediction [H × A] per input.
    fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String>;
}

/// A borrowed predictor predicts as its owner's (a deployment then borrows its policy).
impl<P: NoisePredictor + ?Sized> NoisePredictor for &mut P {
    fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String> {
        (**self).predict(inputs)
    }
}

/// Inputs stacked along the batch, each row-major.
pub struct Stacked {
    pub batch: usize,
    pub sample: Vec<f32>,
    pub timestep: Vec<f32>,
    pub obs: Vec<f32>,
    pub images: Option<Vec<f32>>,
    pub future: Vec<f32>,
    pub future_on: Vec<f32>,
}

impl Stacked {
    pub fn of(inputs: &[NetInput], sees_images: bool) -> Result<Self, String> {
        let images = if sees_images {
            let mut all = Vec::new();
            for input in inputs {
                all.extend_from_slice(input.images.ok_or("the policy sees cameras but no images were given")?);
            }
            Some(all)
        } else {
            None
        };
        Ok(Stacked {
            batch: inputs.len(),
            sample: inputs.iter().flat_map(|i| i.sample.iter().copied()).collect(),
            timestep: inputs.iter().map(|i| i.timestep).collect(),
            obs: inputs.iter().flat_map(|i| i.obs.iter().copied()).collect(),
            images,
            future: inputs.iter().flat_map(|i| i.future.iter().copied()).collect(),
            future_on: inputs.iter().map(|i| i.future_on).collect(),
        })
    }

    /// Splits a batch output back into one vector per input.
    pub fn split(&self, output: &[f32]) -> Vec<Vec<f32>> {
        let each = output.len() / self.batch.max(1);
        output.chunks(each.max(1)).map(<[f32]>::to_vec).collect()
    }
}

/// The burn model as a predictor (inference on a plain device, dropout off).
pub struct BurnPredictor<'a> {
    pub model: &'a Denoiser,
    pub spec: &'a PolicySpec,
    pub device: Device,
}

impl NoisePredictor for BurnPredictor<'_> {
    fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String> {
        let m = &self.spec.model;
        let d = &self.device;
        let x = Stacked::of(inputs, m.image.is_some())?;
        let b = x.batch;
        let tensor3 = |v: Vec<f32>, shape: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, shape), d);
        let images = match (&m.image, x.images.clone()) {
            (Some(image), Some(pixels)) => Some(Tensor::<6>::from_data(
                TensorData::new(pixels, [b, m.obs_horizon, image.cameras.len(), 3, image.height_px, image.width_px]),
                d,
            )),
            _ => None,
        };
        let out = self.model.forward(DenoiserInput {
            sample: tensor3(x.sample.clone(), [b, m.pred_horizon, m.action_dim]),
            timestep: Tensor::from_data(TensorData::new(x.timestep.clone(), [b]), d),
            obs: tensor3(x.obs.clone(), [b, m.obs_horizon, m.obs_dim]),
            images,
            future: tensor3(x.future.clone(), [b, m.future_horizon, m.action_dim]),
            future_on: Tensor::from_data(TensorData::new(x.future_on.clone(), [b]), d),
        });
        let values = out.into_data().try_to_vec::<f32>().map_err(|e| format!("{e:?}"))?;
        Ok(x.split(&values))
    }
}

/// What a chunk is predicted from.
#[derive(Clone, Debug)]
pub struct ChunkQuery {
    /// The last To raw observation rows [To × S].
    pub obs: Vec<f32>,
    pub images: Option<Vec<f32>>,
    /// The previous plan's next F raw actions, for EAG; None runs unconditioned (null tokens).
    pub future: Option<Vec<f32>>,
    /// EAG's guidance weight w (0 = the conditional prediction alone).
    pub guidance_weight: f32,
    /// The initial noise [H × A], drawn by the caller (so runs can be compared).
    pub noise: Vec<f32>,
}

/// Every intermediate sample of a chunk, for comparing two predictors step by step.
pub struct ChunkTrace {
    /// Raw actions [H rows of A].
    pub actions: Vec<Vec<f32>>,
    /// The normalised sample after each DDIM step.
    pub samples: Vec<Vec<f32>>,
}

fn one(mut outputs: Vec<Vec<f32>>) -> Result<Vec<f32>, String> {
    outputs.pop().ok_or_else(|| "the predictor returned no output".to_string())
}

/// Runs the DDIM loop of `ddim`'s timesteps.
pub fn sample_chunk(
    predictor: &mut dyn NoisePredictor,
    spec: &PolicySpec,
    ddim: &Ddim,
    query: &ChunkQuery,
) -> Result<ChunkTrace, String> {
    let m = &spec.model;
    let (h, a) = (m.pred_horizon, m.action_dim);
    if query.noise.len() != h * a || query.obs.len() != m.obs_horizon * m.obs_dim {
        return Err(format!(
            "a chunk needs {} noise values and {} observation values; got {} and {}",
            h * a,
            m.obs_horizon * m.obs_dim,
            query.noise.len(),
            query.obs.len()
        ));
    }
    let latest_obs = &query.obs[(m.obs_horizon - 1) * m.obs_dim..];
    let obs = spec.obs_normalizer.normalize(&query.obs);
    let null_future = vec![0.0; m.future_horizon * a];
    let future = query.future.as_ref().map(|f| {
        let mut f = f.clone();
        spec.relative_actions(&mut f, latest_obs);
        spec.action_normalizer.normalize(&f)
    });
    if let Some(f) = &future {
        if f.len() != null_future.len() {
            return Err(format!("EAG needs {} future actions of {a} values", m.future_horizon));
        }
    }
    let mut sample = query.noise.clone();
    let mut samples = Vec::with_capacity(ddim.timesteps.len());
    for &t in &ddim.timesteps {
        fn input<'a>(
            sample: &'a [f32],
            t: usize,
            obs: &'a [f32],
            images: Option<&'a [f32]>,
            future: &'a [f32],
            on: f32,
        ) -> NetInput<'a> {
            NetInput { sample, timestep: t as f32, obs, images, future, future_on: on }
        }
        let images = query.images.as_deref();
        let conditional = input(&sample, t, &obs, images, future.as_deref().unwrap_or(&null_future), 1.0);
        let unconditional = input(&sample, t, &obs, images, &null_future, 0.0);
        let prediction = match &future {
            Some(_) if m.future_horizon > 0 && query.guidance_weight == 0.0 => one(predictor.predict(&[conditional])?)?,
            // Both passes of guidance in one call.
            Some(_) if m.future_horizon > 0 => {
                let mut both = predictor.predict(&[conditional, unconditional])?.into_iter();
                let (c, u) = (both.next(), both.next());
                let (c, u) = c.zip(u).ok_or("the predictor returned fewer outputs than inputs")?;
                guided_epsilon(&u, &c, query.guidance_weight)
            }
            _ => one(predictor.predict(&[unconditional])?)?,
        };
        // Guidance is linear, so mixing x̂0 predictions and then converting equals converting first.
        let epsilon = match spec.preset.train.prediction {
            Prediction::Epsilon => prediction,
            Prediction::Sample => ddim.epsilon_from_original(&prediction, t, &sample),
        };
        sample = ddim.step(&epsilon, t, &sample).map_err(|e| e.to_string())?;
        samples.push(sample.clone());
    }
    let actions = sample
        .chunks(a)
        .map(|row| {
            let mut row = spec.action_normalizer.unnormalize(row);
            spec.absolute_actions(&mut row, latest_obs);
            row
        })
        .collect();
    Ok(ChunkTrace { actions, samples })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::spec;

    /// Predicts the same clean window whatever it is given.
    struct Constant(Vec<f32>);

    impl NoisePredictor for Constant {
        fn predict(&mut self, inputs: &[NetInput]) -> Result<Vec<Vec<f32>>, String> {
            Ok(inputs.iter().map(|_| self.0.clone()).collect())
        }
    }

    #[test]
    fn a_sample_predicting_network_is_stepped_to_its_clean_window() {
        let mut spec = spec();
        spec.preset.train.prediction = Prediction::Sample;
        let m = &spec.model;
        let n = m.pred_horizon * m.action_dim;
        let clean: Vec<f32> = (0..n).map(|i| (i as f32 / n as f32) * 1.6 - 0.8).collect();
        let ddim = Ddim::squaredcos_cap_v2(100, 10).unwrap();
        let query = ChunkQuery {
            obs: vec![0.0; m.obs_horizon * m.obs_dim],
            images: None,
            future: None,
            guidance_weight: 0.0,
            noise: (0..n).map(|i| if i % 2 == 0 { 1.3 } else { -0.7 }).collect(),
        };
        let trace = sample_chunk(&mut Constant(clean.clone()), &spec, &ddim, &query).unwrap();
        let last = trace.samples.last().unwrap();
        for (got, want) in last.iter().zip(&clean) {
            assert!((got - want).abs() < 1e-3, "{got} vs {want}");
        }
        // The same output read as noise steps elsewhere.
        spec.preset.train.prediction = Prediction::Epsilon;
        let as_noise = sample_chunk(&mut Constant(clean.clone()), &spec, &ddim, &query).unwrap();
        assert!(as_noise.samples.last().unwrap().iter().zip(&clean).any(|(a, b)| (a - b).abs() > 0.1));
    }
}
