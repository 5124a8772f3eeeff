//! One action chunk from a noise predictor: the DDIM loop of the core's scheduler over a
//! network run by burn or by ONNX Runtime, with Error-Adaptive Guidance towards the previous
//! plan's next actions when asked (the core's `guided_epsilon`: ε = ε_u + (1 + w)(ε_c − ε_u)).

use burn::prelude::*;
use volt_core::chunk_schedule::guided_epsilon;
use volt_core::diffusion::Ddim;

use super::model::{Denoiser, DenoiserInput};
use super::PolicySpec;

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

/// Something that predicts the noise of a sample: the burn model or an ONNX session.
pub trait NoisePredictor {
    fn predict(&mut self, input: &NetInput) -> Result<Vec<f32>, String>;
}

/// The burn model as a predictor (inference on a plain device, dropout off).
pub struct BurnPredictor<'a> {
    pub model: &'a Denoiser,
    pub spec: &'a PolicySpec,
    pub device: Device,
}

impl NoisePredictor for BurnPredictor<'_> {
    fn predict(&mut self, input: &NetInput) -> Result<Vec<f32>, String> {
        let m = &self.spec.model;
        let d = &self.device;
        let tensor3 = |v: &[f32], shape: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v.to_vec(), shape), d);
        let images = match (&m.image, input.images) {
            (Some(image), Some(pixels)) => Some(Tensor::<6>::from_data(
                TensorData::new(
                    pixels.to_vec(),
                    [1, m.obs_horizon, image.cameras.len(), 3, image.height_px, image.width_px],
                ),
                d,
            )),
            (Some(_), None) => return Err("the policy sees cameras but no images were given".into()),
            _ => None,
        };
        let out = self.model.forward(DenoiserInput {
            sample: tensor3(input.sample, [1, m.pred_horizon, m.action_dim]),
            timestep: Tensor::from_data(TensorData::new(vec![input.timestep], [1]), d),
            obs: tensor3(input.obs, [1, m.obs_horizon, m.obs_dim]),
            images,
            future: tensor3(input.future, [1, m.future_horizon, m.action_dim]),
            future_on: Tensor::from_data(TensorData::new(vec![input.future_on], [1]), d),
        });
        out.into_data().try_to_vec::<f32>().map_err(|e| format!("{e:?}"))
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
    let obs = spec.obs_normalizer.normalize(&query.obs);
    let null_future = vec![0.0; m.future_horizon * a];
    let future = query.future.as_ref().map(|f| spec.action_normalizer.normalize(f));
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
        let epsilon = match &future {
            Some(f) if m.future_horizon > 0 => {
                let conditional = predictor.predict(&input(&sample, t, &obs, images, f, 1.0))?;
                if query.guidance_weight == 0.0 {
                    conditional
                } else {
                    let unconditional = predictor.predict(&input(&sample, t, &obs, images, &null_future, 0.0))?;
                    guided_epsilon(&unconditional, &conditional, query.guidance_weight)
                }
            }
            _ => predictor.predict(&input(&sample, t, &obs, images, &null_future, 0.0))?,
        };
        sample = ddim.step(&epsilon, t, &sample).map_err(|e| e.to_string())?;
        samples.push(sample.clone());
    }
    let actions = sample.chunks(a).map(|row| spec.action_normalizer.unnormalize(row)).collect();
    Ok(ChunkTrace { actions, samples })
}
