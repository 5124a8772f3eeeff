//! Training samples of the diffusion policy from demonstrations: per step, a window of the
//! last To observations and the next H actions (diffusion_policy's sequence sampler, edges
//! padded by repeating the first observation and the last action), normalised to [−1, 1].
//!
//! Observations are the episode's state row (joints, gripper), then, when asked, the initial
//! pose of each object of the simulated scene (x, y, z, yaw) — constant over an episode — and
//! camera images scaled to the policy's size. Actions are the episode's action rows (a
//! resampled episode pairs each kept step with the state n steps later, the reached pose as in
//! the paper, or with the recorded command that led there) or, for a raw recording, the next
//! state.

use burn::prelude::*;
use volt_core::episode::{is_gripper_column, Episode};
use volt_core::policy_math::diffusion::Normalizer;
use volt_core::sim::tasks::Layout;

use super::model::{ImageConfig, ModelConfig};
use super::{hand_pose_features, ActionSpace, ObsLayout, CARTESIAN_ACTION_COLUMNS};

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
    /// (action column, observation column) of the actions learned relative to the latest
    /// observation (see `PolicySpec::relative_actions`).
    pub relative: Vec<(usize, usize)>,
    pub obs_normalizer: Normalizer,
    /// Fitted to the actions as the network sees them (offsets for the relative columns).
    pub action_normalizer: Normalizer,
    pub image: Option<ImageConfig>,
}

/// One batch's windows, row-major: obs [B, To, S], images [B, To, cameras, 3, h, w] (empty
/// without cameras), actions [B, H, A], future [B, min(F, H), A].
pub struct Windows {
    pub obs: Vec<f32>,
    pub images: Vec<f32>,
    pub actions: Vec<f32>,
    pub future: Vec<f32>,
}

/// One batch as tensors.
pub struct Batch {
    pub obs: Tensor<3>,
    pub images: Option<Tensor<6>>,
    pub actions: Tensor<3>,
    pub future: Tensor<3>,
}

/// What a training set's observations and actions hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetOptions {
    /// Add the hand's pose computed from the joints (the state's first 7 columns must be the
    /// Franka's joints); implied by Cartesian actions.
    pub hand_pose: bool,
    /// Add the layout's object poses to the observation (every episode then needs its layout).
    pub object_poses: bool,
    /// Add each object's position relative to the hand too (implies the object poses and the
    /// hand pose).
    pub object_offsets: bool,
    /// Learn the joints' actions (Cartesian: the hand's position) as offsets from the latest
    /// observation; the gripper (and the hand's rotation) stay absolute.
    pub relative: bool,
    pub action_space: ActionSpace,
    pub obs_horizon: usize,
    pub pred_horizon: usize,
}

impl TrainingSet {
    /// Builds the set; `image` is the camera path (every episode then needs its images).
    pub fn new(sources: &[SourceEpisode], options: SetOptions, image: Option<ImageConfig>) -> Result<Self, String> {
        let first = sources.first().ok_or("the dataset has no episodes")?.episode;
        let state_columns = first.state.names.clone();
        let recorded_actions = first.action.as_ref().map_or(state_columns.clone(), |a| a.names.clone());
        let objects = match (options.object_poses || options.object_offsets, sources[0].layout) {
            (false, _) => Vec::new(),
            (true, Some(layout)) => observed_objects(layout),
            (true, None) => {
                return Err(format!(
                    "episode {}: object poses were asked for but the dataset has no simulated layout (sim.json)",
                    first.id
                ))
            }
        };
        let cartesian = options.action_space == ActionSpace::Cartesian;
        let hand_pose = options.hand_pose || cartesian || options.object_offsets;
        let franka_joints = |columns: &[String]| {
            columns.iter().take(volt_core::robot::JOINTS).filter(|c| !is_gripper_column(c)).count()
                == volt_core::robot::JOINTS
        };
        if hand_pose && !franka_joints(&state_columns) {
            return Err(format!(
                "episode {}: the hand pose needs the Franka's 7 joints as the first state columns, the state has {}",
                first.id,
                state_columns.join(", ")
            ));
        }
        if cartesian && !franka_joints(&recorded_actions) {
            return Err(format!(
                "episode {}: Cartesian actions need the Franka's 7 joints as the first action columns, the actions are {}",
                first.id,
                recorded_actions.join(", ")
            ));
        }
        let action_columns: Vec<String> = if cartesian {
            CARTESIAN_ACTION_COLUMNS
                .iter()
                .map(|c| c.to_string())
                .chain(recorded_actions[volt_core::robot::JOINTS..].iter().cloned())
                .collect()
        } else {
            recorded_actions.clone()
        };
        let obs = ObsLayout { state_columns, hand_pose, objects, object_offsets: options.object_offsets };
        let mut demos = Vec::with_capacity(sources.len());
        for source in sources {
            demos.push(demo(source, &obs, &recorded_actions, options.action_space, image.as_ref())?);
        }
        let relative: Vec<(usize, usize)> = if !options.relative {
            Vec::new()
        } else if cartesian {
            // The hand's position against the observed hand position.
            (0..3).map(|k| (k, obs.state_columns.len() + k)).collect()
        } else {
            action_columns
                .iter()
                .enumerate()
                // The gripper stays absolute.
                .filter(|(_, name)| !is_gripper_column(name))
                .filter_map(|(a, name)| Some((a, obs.state_columns.iter().position(|s| s == name)?)))
                .collect()
        };
        let obs_rows: Vec<f32> = demos.iter().flat_map(|d| d.obs.iter().copied()).collect();
        let mut obs_normalizer = Normalizer::fit(&obs_rows, obs.width());
        for c in obs.unit_columns() {
            obs_normalizer.scale[c] = 1.0;
            obs_normalizer.offset[c] = 0.0;
        }
        let mut set = TrainingSet {
            obs_normalizer,
            action_normalizer: Normalizer {
                scale: vec![1.0; action_columns.len()],
                offset: vec![0.0; action_columns.len()],
            },
            relative,
            demos,
            obs,
            action_columns,
            image,
        };
        // The action normaliser covers every window as the network sees it.
        let mut action_rows = Vec::new();
        for (d, t) in set.samples() {
            action_rows.extend(set.window_actions(d, t, options.obs_horizon, options.pred_horizon));
        }
        set.action_normalizer = Normalizer::fit(&action_rows, set.action_columns.len());
        Ok(set)
    }

    /// The raw actions of sample (d, t)'s window [H × A], offsets from the latest observation
    /// in the relative columns.
    fn window_actions(&self, d: usize, t: usize, to: usize, h: usize) -> Vec<f32> {
        let demo = &self.demos[d];
        let (s, a) = (self.obs.width(), self.action_columns.len());
        let last = demo.steps - 1;
        let mut actions = Vec::with_capacity(h * a);
        for k in 0..h {
            let i = (t + k).saturating_sub(to - 1).min(last);
            actions.extend_from_slice(&demo.actions[i * a..(i + 1) * a]);
        }
        super::to_relative(&mut actions, a, &self.relative, &demo.obs[t * s..(t + 1) * s]);
        actions
    }

    /// (demo, step) of every sample.
    pub fn samples(&self) -> Vec<(usize, usize)> {
        self.demos.iter().enumerate().flat_map(|(d, demo)| (0..demo.steps).map(move |t| (d, t))).collect()
    }

    /// The normalised windows of `picks` as flat row-major vectors.
    pub fn windows(&self, picks: &[(usize, usize)], model: &ModelConfig) -> Windows {
        let (to, h, f) = (model.obs_horizon, model.pred_horizon, model.future_horizon);
        let (s, a) = (self.obs.width(), self.action_columns.len());
        let mut obs = Vec::with_capacity(picks.len() * to * s);
        let mut actions = Vec::with_capacity(picks.len() * h * a);
        let mut images = Vec::new();
        for &(d, t) in picks {
            let demo = &self.demos[d];
            for k in 0..to {
                let i = (t + k).saturating_sub(to - 1);
                obs.extend(self.obs_normalizer.normalize(&demo.obs[i * s..(i + 1) * s]));
                if let Some(pixels) = &demo.images {
                    let frame = pixels.len() / demo.steps;
                    images.extend(pixels[i * frame..(i + 1) * frame].iter().map(|p| *p as f32 / 255.0));
                }
            }
            actions.extend(self.action_normalizer.normalize(&self.window_actions(d, t, to, h)));
        }
        let future: Vec<f32> = actions.chunks(h * a).flat_map(|chunk| chunk[..f.min(h) * a].iter().copied()).collect();
        Windows { obs, images, actions, future }
    }

    /// The normalised windows of `picks` as tensors on `device`.
    pub fn batch(&self, picks: &[(usize, usize)], model: &ModelConfig, device: &Device) -> Batch {
        let (to, h, f) = (model.obs_horizon, model.pred_horizon, model.future_horizon);
        let (s, a) = (self.obs.width(), self.action_columns.len());
        let Windows { obs, images, actions, future } = self.windows(picks, model);
        let b = picks.len();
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

/// One demo's rows; `action_columns` are the recorded ones, turned into the hand's pose when
/// the action space is Cartesian.
fn demo(
    source: &SourceEpisode,
    obs: &ObsLayout,
    action_columns: &[String],
    action_space: ActionSpace,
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
        obs_rows.extend(obs.row(episode.state.row(t), &objects));
        let row = match &episode.action {
            Some(action) => {
                if action.names != action_columns {
                    return Err(format!("episode {id}: its action columns differ from the first episode's"));
                }
                action.row(t)
            }
            None => episode.state.row((t + 1).min(steps - 1)),
        };
        match action_space {
            ActionSpace::Joints => actions.extend(row.iter().map(|v| *v as f32)),
            ActionSpace::Cartesian => {
                actions.extend(hand_pose_features(row));
                actions.extend(row[volt_core::robot::JOINTS..].iter().map(|v| *v as f32));
            }
        }
    }
    let not_finite = |what: String, i: usize, width: usize| {
        format!("episode {id}: step {}, {what}: not a finite number; mend or leave out the episode", i / width.max(1))
    };
    let width = obs.width();
    if let Some(i) = obs_rows.iter().position(|v| !v.is_finite()) {
        let column = match obs.state_columns.get(i % width) {
            Some(name) => format!("state column {name}"),
            None => format!("observation value {} (the hand's pose or an object's)", i % width),
        };
        return Err(not_finite(column, i, width));
    }
    let width = actions.len() / steps;
    if let Some(i) = actions.iter().position(|v| !v.is_finite()) {
        return Err(not_finite(format!("action value {}", i % width), i, width));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand_pose_from_features;
    use volt_core::episode::Series;
    use volt_core::robot::hand_pose;

    /// Two joints and a gripper over five frames: joint 1 at 10·t, joint 2 at −t, the gripper
    /// open then closed.
    fn episode() -> Episode {
        let names = vec!["j1".to_string(), "j2".to_string(), "gripper".to_string()];
        let rows: Vec<Vec<f64>> =
            (0..5).map(|t| vec![10.0 * t as f64, -(t as f64), if t < 3 { 0.08 } else { 0.0 }]).collect();
        Episode {
            id: "e".into(),
            task: "t".into(),
            fps: 20.0,
            timestamps_s: (0..5).map(|t| t as f64 / 20.0).collect(),
            state: Series::from_rows(names, &rows).unwrap(),
            action: None,
            commanded: None,
            tcp_pose: None,
            cameras: Vec::new(),
            source_position: None,
        }
    }

    #[test]
    fn relative_actions_are_offsets_from_the_latest_observation_except_the_gripper() {
        let episode = episode();
        let source = SourceEpisode { episode: &episode, layout: None, images: None };
        let set = TrainingSet::new(&[source], options(false, true, ActionSpace::Joints), None).unwrap();
        assert_eq!(set.relative, vec![(0, 0), (1, 1)]);
        // Sample t = 2: observations of frames 1 and 2, actions the next states of frames 1..3
        // (states 2, 3, 4) less frame 2's joints.
        let window = set.window_actions(0, 2, 2, 3);
        assert_eq!(window, vec![0.0, 0.0, 0.08, 10.0, -1.0, 0.0, 20.0, -2.0, 0.0]);
        // The spec's inverse gives the absolute targets back.
        let mut absolute = window.clone();
        crate::to_absolute(&mut absolute, 3, &set.relative, &set.demos[0].obs[2 * 3..3 * 3]);
        assert_eq!(absolute, vec![20.0, -2.0, 0.08, 30.0, -3.0, 0.0, 40.0, -4.0, 0.0]);
        // The normaliser covers the offsets, not the positions: joint 1 spans [0, 20] rather
        // than [10, 40].
        let lo = (-1.0 - set.action_normalizer.offset[0]) / set.action_normalizer.scale[0];
        assert!(lo.abs() < 1e-4, "{lo}");
        let absolute_set = TrainingSet::new(
            &[SourceEpisode { episode: &episode, layout: None, images: None }],
            options(false, false, ActionSpace::Joints),
            None,
        )
        .unwrap();
        assert!(absolute_set.relative.is_empty());
        assert_eq!(absolute_set.window_actions(0, 2, 2, 3)[..3], [20.0, -2.0, 0.08]);
    }

    #[test]
    fn the_hand_pose_follows_the_state_and_needs_the_franka_joints() {
        let names: Vec<String> = (1..=7).map(|j| format!("panda_joint{j}")).chain(["gripper".to_string()]).collect();
        let q = [0.1, -0.4, 0.2, -2.1, 0.05, 1.9, 0.7];
        let rows: Vec<Vec<f64>> = (0..5).map(|_| q.iter().copied().chain([0.08]).collect()).collect();
        let franka = Episode { state: Series::from_rows(names, &rows).unwrap(), ..episode() };
        let source = SourceEpisode { episode: &franka, layout: None, images: None };
        let set = TrainingSet::new(&[source], options(true, true, ActionSpace::Joints), None).unwrap();
        assert_eq!(set.obs.width(), 8 + crate::HAND_POSE_WIDTH);
        let row = &set.demos[0].obs[..set.obs.width()];
        let pose = volt_core::robot::hand_pose(&q);
        let rotation = pose.rotation.to_rotation_matrix();
        for (k, expected) in pose.translation.vector.iter().chain(rotation.matrix().column(0).iter()).enumerate() {
            assert!((row[8 + k] as f64 - expected).abs() < 1e-6, "feature {k}: {} vs {expected}", row[8 + k]);
        }
        // The rotation's unit-vector components are not stretched to their (here: zero) range.
        assert_eq!(set.obs.unit_columns(), 11..17);
        for c in 11..17 {
            assert_eq!((set.obs_normalizer.scale[c], set.obs_normalizer.offset[c]), (1.0, 0.0), "column {c}");
        }
        let three_columns = episode();
        let source = SourceEpisode { episode: &three_columns, layout: None, images: None };
        let error = TrainingSet::new(&[source], options(true, true, ActionSpace::Joints), None).err().unwrap();
        assert!(error.contains("7 joints"), "{error}");
        let error = TrainingSet::new(
            &[SourceEpisode { episode: &three_columns, layout: None, images: None }],
            options(false, true, ActionSpace::Cartesian),
            None,
        )
        .err()
        .unwrap();
        assert!(error.contains("7 joints"), "{error}");
    }

    /// A Franka episode whose joints move: q(t) = q0 + 0.05 t on every joint.
    fn moving_franka() -> (Episode, impl Fn(usize) -> [f64; 7]) {
        let names: Vec<String> = (1..=7).map(|j| format!("panda_joint{j}")).chain(["gripper".to_string()]).collect();
        let q0 = [0.1, -0.4, 0.2, -2.1, 0.05, 1.9, 0.7];
        let q = move |t: usize| q0.map(|v| v + 0.05 * t as f64);
        let rows: Vec<Vec<f64>> = (0..5).map(|t| q(t).iter().copied().chain([0.08]).collect()).collect();
        (Episode { state: Series::from_rows(names, &rows).unwrap(), ..episode() }, q)
    }

    #[test]
    fn cartesian_actions_are_the_hand_pose_of_each_target_relative_in_position() {
        let (franka, q) = moving_franka();
        let source = SourceEpisode { episode: &franka, layout: None, images: None };
        // Without --hand-pose: Cartesian actions imply it.
        let set = TrainingSet::new(&[source], options(false, true, ActionSpace::Cartesian), None).unwrap();
        assert!(set.obs.hand_pose);
        assert_eq!(set.action_columns.len(), crate::HAND_POSE_WIDTH + 1);
        assert_eq!(set.action_columns[..3], ["tcp_x_m", "tcp_y_m", "tcp_z_m"]);
        assert_eq!(set.action_columns[9], "gripper");
        assert_eq!(set.relative, vec![(0, 8), (1, 9), (2, 10)]);
        // Sample t = 2, first action: the target is the next state, frame 2 + 0 − 1 + 1 = 2.
        let window = set.window_actions(0, 2, 2, 3);
        let (observed, target) = (hand_pose(&q(2)), hand_pose(&q(2)));
        let expected = target.translation.vector - observed.translation.vector;
        for k in 0..3 {
            assert!((window[k] as f64 - expected[k]).abs() < 1e-6, "position {k}: {}", window[k]);
        }
        // The second action is frame 3's pose: offset from frame 2's position, rotation absolute.
        let next = hand_pose(&q(3));
        let offset = next.translation.vector - observed.translation.vector;
        let row = &window[10..20];
        assert!((nalgebra::Vector3::new(row[0], row[1], row[2]).cast::<f64>() - offset).norm() < 1e-6);
        let mut absolute = row.to_vec();
        crate::to_absolute(&mut absolute, 10, &set.relative, &set.demos[0].obs[2 * 17..3 * 17]);
        let back = hand_pose_from_features(&absolute).unwrap();
        assert!((back.translation.vector - next.translation.vector).norm() < 1e-5);
        assert!(back.rotation.angle_to(&next.rotation) < 1e-5);
        assert!((row[9] - 0.08).abs() < 1e-7, "the gripper stays as recorded");
    }

    #[test]
    fn hand_poses_come_back_from_their_features_even_when_skewed() {
        let q = [0.3, -0.2, 0.1, -1.9, 0.2, 1.7, 0.4];
        let pose = hand_pose(&q);
        let mut features = hand_pose_features(&q);
        let back = hand_pose_from_features(&features).unwrap();
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-5);
        // A network's output: the columns a little too long and not quite orthogonal.
        for (k, v) in features[3..].iter_mut().enumerate() {
            *v = *v * 1.05 + if k == 4 { 0.02 } else { 0.0 };
        }
        let skewed = hand_pose_from_features(&features).unwrap();
        let m = skewed.rotation.to_rotation_matrix();
        assert!((m.matrix().transpose() * m.matrix() - nalgebra::Matrix3::identity()).norm() < 1e-9);
        assert!(skewed.rotation.angle_to(&pose.rotation) < 0.05);
        // Parallel columns have no rotation.
        let mut parallel = features;
        parallel.copy_within(3..6, 6);
        assert!(hand_pose_from_features(&parallel).is_none());
        assert!(hand_pose_from_features(&features[..8]).is_none());
        let mut not_finite = features;
        not_finite[1] = f32::NAN;
        assert!(hand_pose_from_features(&not_finite).is_none());
    }

    #[test]
    fn object_offsets_are_each_objects_position_less_the_hands() {
        let names: Vec<String> = (1..=7).map(|j| format!("panda_joint{j}")).chain(["gripper".to_string()]).collect();
        let q = |t: usize| [0.1 + 0.05 * t as f64, -0.4, 0.2, -2.1, 0.05, 1.9, 0.7];
        let rows: Vec<Vec<f64>> = (0..5).map(|t| q(t).iter().copied().chain([0.08]).collect()).collect();
        let franka = Episode { state: Series::from_rows(names, &rows).unwrap(), ..episode() };
        let layout = volt_core::sim::tasks::layout(volt_core::sim::tasks::TaskKind::PickAndPlace, 3);
        let source = || SourceEpisode { episode: &franka, layout: Some(&layout), images: None };
        let offsets = SetOptions { object_offsets: true, ..options(false, true, ActionSpace::Joints) };
        let set = TrainingSet::new(&[source()], offsets, None).unwrap();
        // The offsets imply the hand pose and the object poses.
        assert!(set.obs.hand_pose && set.obs.object_offsets);
        assert_eq!(set.obs.objects, ["cup", "plate"]);
        let poses = 8 + crate::HAND_POSE_WIDTH + 4 * 2;
        assert_eq!(set.obs.width(), poses + 3 * 2);
        let width = set.obs.width();
        for t in [0, 4] {
            let row = &set.demos[0].obs[t * width..(t + 1) * width];
            let hand = hand_pose(&q(t)).translation.vector;
            for (k, name) in ["cup", "plate"].iter().enumerate() {
                let object = layout.objects.iter().find(|o| &o.name == name).unwrap().position_m;
                for axis in 0..3 {
                    let offset = row[poses + 3 * k + axis] as f64;
                    assert!((offset - (object[axis] - hand[axis])).abs() < 1e-6, "{name} axis {axis} at t {t}");
                }
            }
        }
        let plain = TrainingSet::new(&[source()], options(false, true, ActionSpace::Joints), None).unwrap();
        assert_eq!(plain.obs.width(), 8, "no objects unless asked for");
    }

    #[test]
    fn a_value_that_is_not_finite_is_named_by_episode_step_and_column() {
        let mut episode = episode();
        let width = episode.state.names.len();
        episode.state.data[3 * width + 1] = f64::NAN;
        let source = SourceEpisode { episode: &episode, layout: None, images: None };
        let error = TrainingSet::new(&[source], options(false, false, ActionSpace::Joints), None).err().unwrap();
        assert!(error.contains("episode e: step 3, state column j2: not a finite number"), "{error}");
    }

    fn options(hand_pose: bool, relative: bool, action_space: ActionSpace) -> SetOptions {
        SetOptions {
            hand_pose,
            object_poses: false,
            object_offsets: false,
            relative,
            action_space,
            obs_horizon: 2,
            pred_horizon: 3,
        }
    }
}
