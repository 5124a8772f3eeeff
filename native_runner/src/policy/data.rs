//! Training samples of the diffusion policy from demonstrations: per step, a window of the
//! last To observations and the next H actions (diffusion_policy's sequence sampler, edges
//! padded by repeating the first observation and the last action), normalised to [−1, 1].
//!
//! Observations are the episode's state row (joints, gripper), then, when asked, the initial
//! pose of each object of the simulated scene (x, y, z, yaw) — constant over an episode — and
//! camera images scaled to the policy's size. Actions are the episode's action rows (a
//! resampled episode pairs each kept step with the state n steps later) or, for a raw
//! recording, the next state: the reached pose, as in the paper.

use burn::prelude::*;
use volt_core::diffusion::Normalizer;
use volt_core::episode::Episode;
use volt_core::sim::tasks::Layout;

use super::model::{ImageConfig, ModelConfig};
use super::ObsLayout;

/// One demonstration ready for sampling.
#[derive(Clone, Debug)]
pub struct Demo {
    pub id: String,
    /// Raw observation rows [T × S].
    pub obs: Vec<f32>,
    /// Raw action rows [T × A].
    pub actions: Vec<f32>,
    /// Camera images [T × cameras × 3 × h × w], RGB bytes, when the policy sees images.
    pub images: Option<Vec<u8>>,
    pub steps: usize,
}

/// An episode with what training needs besides it.
pub struct SourceEpisode<'a> {
    pub episode: &'a Episode,
    /// Its simulated scene, for the object poses in the observation.
    pub layout: Option<&'a Layout>,
    /// Per camera of the image path, per step, an RGB image of the policy's size.
    pub images: Option<Vec<Vec<image::RgbImage>>>,
}

/// The initial pose features of a layout's objects, in `objects` order.
pub fn object_features(layout: &Layout, objects: &[String]) -> Result<Vec<f32>, String> {
    let mut out = Vec::with_capacity(objects.len() * 4);
    for name in objects {
        let object = layout.objects.iter().find(|o| &o.name == name).ok_or_else(|| {
            format!("the {} layout (seed {}) has no object \"{name}\"", layout.task.name(), layout.seed)
        })?;
        out.extend(object.position_m.iter().map(|v| *v as f32));
        out.push(object.yaw_rad as f32);
    }
    Ok(out)
}

/// The objects a layout's observation lists: the free ones, in layout order.
pub fn observed_objects(layout: &Layout) -> Vec<String> {
    layout.objects.iter().filter(|o| !o.fixed).map(|o| o.name.clone()).collect()
}

/// Demonstrations, their layout of observations and actions, and the normalisers fitted to them.
pub struct TrainingSet {
    pub demos: Vec<Demo>,
    pub obs: ObsLayout,
    pub action_columns: Vec<String>,
    pub obs_normalizer: Normalizer,
    pub action_normalizer: Normalizer,
    pub image: Option<ImageConfig>,
}

/// One batch as tensors.
pub struct Batch {
    pub obs: Tensor<3>,
    pub images: Option<Tensor<6>>,
    pub actions: Tensor<3>,
    pub future: Tensor<3>,
}

impl TrainingSet {
    /// Builds the set. `with_objects` adds the layout's object poses to the observation (every
    /// episode then needs its layout); `image` is the camera path (every episode then needs its
    /// images).
    pub fn new(sources: &[SourceEpisode], with_objects: bool, image: Option<ImageConfig>) -> Result<Self, String> {
        let first = sources.first().ok_or("the dataset has no episodes")?.episode;
        let state_columns = first.state.names.clone();
        let action_columns = first.action.as_ref().map_or(state_columns.clone(), |a| a.names.clone());
        let objects = match (with_objects, sources[0].layout) {
            (false, _) => Vec::new(),
            (true, Some(layout)) => observed_objects(layout),
            (true, None) => {
                return Err(format!(
                    "episode {}: object poses were asked for but the dataset has no simulated layout (sim.json)",
                    first.id
                ))
            }
        };
        let obs = ObsLayout { state_columns, objects };
        let mut demos = Vec::with_capacity(sources.len());
        for source in sources {
            demos.push(demo(source, &obs, &action_columns, image.as_ref())?);
        }
        let obs_rows: Vec<f32> = demos.iter().flat_map(|d| d.obs.iter().copied()).collect();
        let action_rows: Vec<f32> = demos.iter().flat_map(|d| d.actions.iter().copied()).collect();
        Ok(TrainingSet {
            obs_normalizer: Normalizer::fit(&obs_rows, obs.width()),
            action_normalizer: Normalizer::fit(&action_rows, action_columns.len()),
            demos,
            obs,
            action_columns,
            image,
        })
    }

    /// (demo, step) of every sample.
    pub fn samples(&self) -> Vec<(usize, usize)> {
        self.demos.iter().enumerate().flat_map(|(d, demo)| (0..demo.steps).map(move |t| (d, t))).collect()
    }

    /// The normalised windows of `picks` as tensors on `device`.
    pub fn batch(&self, picks: &[(usize, usize)], model: &ModelConfig, device: &Device) -> Batch {
        let (to, h, f) = (model.obs_horizon, model.pred_horizon, model.future_horizon);
        let (s, a) = (self.obs.width(), self.action_columns.len());
        let mut obs = Vec::with_capacity(picks.len() * to * s);
        let mut actions = Vec::with_capacity(picks.len() * h * a);
        let mut images = Vec::new();
        for &(d, t) in picks {
            let demo = &self.demos[d];
            let last = demo.steps - 1;
            for k in 0..to {
                let i = (t + k).saturating_sub(to - 1);
                obs.extend(self.obs_normalizer.normalize(&demo.obs[i * s..(i + 1) * s]));
                if let Some(pixels) = &demo.images {
                    let frame = pixels.len() / demo.steps;
                    images.extend(pixels[i * frame..(i + 1) * frame].iter().map(|p| *p as f32 / 255.0));
                }
            }
            for k in 0..h {
                let i = (t + k).saturating_sub(to - 1).min(last);
                actions.extend(self.action_normalizer.normalize(&demo.actions[i * a..(i + 1) * a]));
            }
        }
        let b = picks.len();
        let future: Vec<f32> = actions.chunks(h * a).flat_map(|chunk| chunk[..f.min(h) * a].iter().copied()).collect();
        Batch {
            obs: Tensor::from_data(TensorData::new(obs, [b, to, s]), device),
            images: self.image.as_ref().map(|image| {
                let shape = [b, to, image.cameras.len(), 3, image.height_px, image.width_px];
                Tensor::from_data(TensorData::new(images, shape), device)
            }),
            actions: Tensor::from_data(TensorData::new(actions, [b, h, a]), device),
            future: Tensor::from_data(TensorData::new(future, [b, f.min(h), a]), device),
        }
    }
}

/// Channel-first bytes of one image [3 × h × w].
pub fn chw_bytes(image: &image::RgbImage) -> Vec<u8> {
    let (w, h) = image.dimensions();
    let mut out = vec![0u8; 3 * (w * h) as usize];
    for (x, y, pixel) in image.enumerate_pixels() {
        for c in 0..3 {
            out[c * (w * h) as usize + (y * w + x) as usize] = pixel[c];
        }
    }
    out
}

fn demo(
    source: &SourceEpisode,
    obs: &ObsLayout,
    action_columns: &[String],
    image: Option<&ImageConfig>,
) -> Result<Demo, String> {
    let episode = source.episode;
    let id = &episode.id;
    if episode.state.names != obs.state_columns {
        return Err(format!(
            "episode {id}: its state columns ({}) differ from the first episode's ({}); train on one robot's demos",
            episode.state.names.join(", "),
            obs.state_columns.join(", ")
        ));
    }
    let steps = episode.frame_count();
    if steps < 2 {
        return Err(format!("episode {id}: {steps} steps are too few to train on"));
    }
    let objects = match source.layout {
        Some(layout) if !obs.objects.is_empty() => object_features(layout, &obs.objects)?,
        None if !obs.objects.is_empty() => {
            return Err(format!("episode {id}: no simulated layout for its object poses"))
        }
        _ => Vec::new(),
    };
    let mut obs_rows = Vec::with_capacity(steps * obs.width());
    let mut actions = Vec::with_capacity(steps * action_columns.len());
    for t in 0..steps {
        obs_rows.extend(episode.state.row(t).iter().map(|v| *v as f32));
        obs_rows.extend(&objects);
        let row = match &episode.action {
            Some(action) => {
                if action.names != action_columns {
                    return Err(format!("episode {id}: its action columns differ from the first episode's"));
                }
                action.row(t)
            }
            None => episode.state.row((t + 1).min(steps - 1)),
        };
        actions.extend(row.iter().map(|v| *v as f32));
    }
    if let Some(i) = obs_rows.iter().chain(&actions).position(|v| !v.is_finite()) {
        return Err(format!("episode {id}: value {i} of its observations or actions is not a finite number"));
    }
    let images = match (image, &source.images) {
        (None, _) => None,
        (Some(config), Some(cameras)) => {
            let mut pixels = Vec::with_capacity(steps * cameras.len() * 3 * config.width_px * config.height_px);
            for t in 0..steps {
                for frames in cameras {
                    let frame =
                        frames.get(t).ok_or_else(|| format!("episode {id}: camera frames end before step {t}"))?;
                    if frame.dimensions() != (config.width_px as u32, config.height_px as u32) {
                        return Err(format!("episode {id}: an image is not {}×{}", config.width_px, config.height_px));
                    }
                    pixels.extend(chw_bytes(frame));
                }
            }
            Some(pixels)
        }
        (Some(_), None) => {
            return Err(format!("episode {id}: the policy sees cameras but the episode's images are missing"))
        }
    };
    Ok(Demo { id: id.clone(), obs: obs_rows, actions, images, steps })
}
