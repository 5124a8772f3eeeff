//! The scripted demonstrator: a simulated teleoperator who follows a task's plan at human
//! pace — slowly, with minimum-jerk reaches, a wobble that grows with speed, and pauses to
//! hesitate in free space — recorded at 20 Hz like a GELLO session: the state `x_t` (measured
//! joints and gripper width) and the commanded target `a_t`.
//!
//! Speed alone does not give precision away: carrying the full cup or the tower is smooth and
//! not especially slow, yet precise; hesitating is slow, yet free. Each demo records its
//! ground-truth phases as labels (labeller `ground-truth`) for evaluation only.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::episode::{Episode, Series};
use crate::labels::schema::{Labels, Provenance, Segment, SegmentKind, GROUND_TRUTH_LABELLER};
use crate::robot::{solve_ik, JOINTS, PANDA_READY_RAD};
use crate::sim::franka::GRIPPER_MAX_WIDTH_M;
use crate::sim::scene::{Scene, SimConfig};
use crate::sim::tasks::{layout, plan, Layout, Leg, Outcome, TaskKind, TaskMonitor};
use crate::sim::SimError;

/// The names of the recorded state columns: seven joints (rad) and the gripper width (m).
pub fn state_names() -> Vec<String> {
    let mut names: Vec<String> = (1..=JOINTS).map(|j| format!("panda_joint{j}")).collect();
    names.push("gripper_width".into());
    names
}

/// How the simulated person behaves.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DemoConfig {
    pub fps: f64,
    /// Multiplies every speed of the plan (1 = the typical pace).
    pub pace: f64,
    /// Multiplies the wobble and tremor.
    pub noise: f64,
    /// Probability of a hesitation before each free leg (at least one happens per demo).
    pub hesitation_probability: f64,
    /// Seconds the person holds still at the end.
    pub final_hold_s: f64,
    /// How far (m) a free reach may end from where the plan wants it, uniformly over a
    /// horizontal disc: the precise approach that follows lines the hand up again, so the demos
    /// show a policy how to correct a misplaced hand (0: every reach ends on its mark).
    pub aim_error_m: f64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            fps: 20.0,
            pace: 1.0,
            noise: 1.0,
            hesitation_probability: 0.4,
            final_hold_s: 0.5,
            aim_error_m: 0.0,
        }
    }
}

/// One simulated demonstration.
#[derive(Clone, Debug)]
pub struct Demo {
    pub layout: Layout,
    pub episode: Episode,
    /// Every object's pose at every recorded frame (objects in the layout's order), so that
    /// any frame can be drawn again: the arm from the state, the objects from these.
    pub object_poses: Vec<Vec<Isometry3<f64>>>,
    pub ground_truth: Labels,
    /// Whether the demonstrator itself succeeded.
    pub outcome: Outcome,
}

/// The id of a task's demo for a seed, e.g. `tower-transfer-0007`.
pub fn episode_id(task: TaskKind, seed: u64) -> String {
    format!("{}-{seed:04}", task.name())
}

/// The hand's orientation: pointing down, turned `yaw_rad` about the vertical.
pub fn hand_down(yaw_rad: f64) -> UnitQuaternion<f64> {
    hand_orientation(yaw_rad, 0.0)
}

/// The hand pointing down (`pitch_rad` 0) or tipped up towards the horizontal along its yaw
/// (`pitch_rad` π/2: a side grasp), turned `yaw_rad` about the vertical.
pub fn hand_orientation(yaw_rad: f64, pitch_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// Where every demo starts: the hand 25 cm above the table in front of the base.
pub const START_TCP_M: [f64; 3] = [0.35, 0.0, 0.25];

fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// A stretch of the recorded motion: a plan leg or an inserted hesitation.
struct Stretch {
    from_m: Vector3<f64>,
    to_m: Vector3<f64>,
    from_yaw: f64,
    to_yaw: f64,
    from_pitch: f64,
    to_pitch: f64,
    gripper_m: f64,
    duration_s: f64,
    precise: bool,
    subtask: String,
    guide: Option<&'static str>,
}

/// Smooth, seeded wobble: three sinusoids per axis.
struct Wobble {
    waves: Vec<([f64; 3], f64, f64)>,
}

impl Wobble {
    fn new(rng: &mut fastrand::Rng) -> Self {
        let waves = (0..3)
            .map(|_| {
                let mut direction = [rng.f64() - 0.5, rng.f64() - 0.5, (rng.f64() - 0.5) * 0.5];
                let norm = direction.iter().map(|d| d * d).sum::<f64>().sqrt().max(1e-9);
                direction.iter_mut().for_each(|d| *d /= norm);
                (direction, 0.3 + 1.2 * rng.f64(), std::f64::consts::TAU * rng.f64())
            })
            .collect();
        Wobble { waves }
    }

    fn at(&self, t_s: f64) -> Vector3<f64> {
        self.waves.iter().fold(Vector3::zeros(), |sum, (d, f, phase)| {
            sum + Vector3::from(*d) * (std::f64::consts::TAU * f * t_s + phase).sin() / 3.0_f64.sqrt()
        })
    }
}

/// Hesitation: 0.6–1.6 s of slow drift (1–2 cm) in free space.
fn hesitation(at: Vector3<f64>, yaw: f64, pitch: f64, gripper_m: f64, rng: &mut fastrand::Rng) -> [Stretch; 2] {
    let angle = std::f64::consts::TAU * rng.f64();
    let reach = 0.01 + 0.01 * rng.f64();
    let aside = at + Vector3::new(angle.cos() * reach, angle.sin() * reach, 0.005 * (rng.f64() - 0.5));
    let half = 0.3 + 0.5 * rng.f64();
    let drift = |from: Vector3<f64>, to: Vector3<f64>| Stretch {
        from_m: from,
        to_m: to,
        from_yaw: yaw,
        to_yaw: yaw,
        from_pitch: pitch,
        to_pitch: pitch,
        gripper_m,
        duration_s: half,
        precise: false,
        subtask: "hesitate".into(),
        guide: None,
    };
    [drift(at, aside), drift(aside, at)]
}

fn stretches(legs: &[Leg], config: &DemoConfig, rng: &mut fastrand::Rng) -> Vec<Stretch> {
    let pace = config.pace * (0.85 + 0.3 * rng.f64());
    let mut position = Vector3::from(START_TCP_M);
    let mut yaw = 0.0;
    let mut pitch = 0.0;
    let mut gripper = GRIPPER_MAX_WIDTH_M;
    let eligible: Vec<usize> = (0..legs.len()).filter(|&i| legs[i].may_hesitate).collect();
    let forced = eligible.get(rng.usize(..eligible.len().max(1))).copied();
    let mut out = Vec::new();
    for (i, leg) in legs.iter().enumerate() {
        if leg.may_hesitate && (Some(i) == forced || rng.f64() < config.hesitation_probability) {
            out.extend(hesitation(position, yaw, pitch, gripper, rng));
        }
        let mut to = Vector3::from(leg.to_m);
        // Only free legs miss; with no aim error nothing is drawn, so such demos stay as before.
        if leg.may_hesitate && config.aim_error_m > 0.0 {
            let (radius, angle) = (config.aim_error_m * rng.f64().sqrt(), std::f64::consts::TAU * rng.f64());
            to += Vector3::new(radius * angle.cos(), radius * angle.sin(), 0.0);
        }
        let distance = (to - position).norm() + 0.05 * ((leg.yaw_rad - yaw).abs() + (leg.pitch_rad - pitch).abs());
        let speed = leg.speed_m_s * pace * (0.9 + 0.2 * rng.f64());
        let duration_s = (distance / speed).max(leg.min_duration_s);
        out.push(Stretch {
            from_m: position,
            to_m: to,
            from_yaw: yaw,
            to_yaw: leg.yaw_rad,
            from_pitch: pitch,
            to_pitch: leg.pitch_rad,
            gripper_m: leg.gripper_m,
            duration_s,
            precise: leg.precise,
            subtask: leg.subtask.to_string(),
            guide: leg.guide,
        });
        position = to;
        yaw = leg.yaw_rad;
        pitch = leg.pitch_rad;
        gripper = leg.gripper_m;
    }
    out.push(Stretch {
        from_m: position,
        to_m: position,
        from_yaw: yaw,
        to_yaw: yaw,
        from_pitch: pitch,
        to_pitch: pitch,
        gripper_m: gripper,
        duration_s: config.final_hold_s,
        precise: false,
        subtask: "hold still".into(),
        guide: None,
    });
    out
}

/// One recorded frame of the plan: the hand pose wanted, the gripper command, the phase.
struct PlannedFrame {
    pose: Isometry3<f64>,
    gripper_m: f64,
    precise: bool,
    stretch: usize,
}

fn sample_frames(stretches: &[Stretch], fps: f64, wobble: &Wobble, noise: f64) -> Vec<PlannedFrame> {
    let mut frames = Vec::new();
    let mut t0 = 0.0;
    for (index, s) in stretches.iter().enumerate() {
        let n = (s.duration_s * fps).round().max(1.0) as usize;
        for k in 1..=n {
            let tau = k as f64 / n as f64;
            let blend = min_jerk(tau);
            let position = s.from_m + (s.to_m - s.from_m) * blend;
            // Speed along the leg (m/s): the wobble grows with it; a small tremor always.
            let speed = (s.to_m - s.from_m).norm() / s.duration_s * 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
            let t = t0 + k as f64 / fps;
            let amplitude = noise * (0.0003 + 0.02 * speed);
            let wobbly = position + wobble.at(t) * amplitude;
            let yaw = s.from_yaw + (s.to_yaw - s.from_yaw) * blend;
            let pitch = s.from_pitch + (s.to_pitch - s.from_pitch) * blend;
            frames.push(PlannedFrame {
                pose: Isometry3::from_parts(Translation3::from(wobbly), hand_orientation(yaw, pitch)),
                gripper_m: s.gripper_m,
                precise: s.precise,
                stretch: index,
            });
        }
        t0 += n as f64 / fps;
    }
    frames
}

/// How far ahead of a precise phase its ground-truth label starts: the paper's rule for
/// labellers, "allow enough frames on slow segments when switching type so the robot can
/// decelerate smoothly".
pub const PRECISION_LEAD_S: f64 = 0.5;

/// Ground-truth labels from per-frame phases.
fn ground_truth(
    id: &str,
    fps: f64,
    frames: &[PlannedFrame],
    stretches: &[Stretch],
    task: TaskKind,
    seed: u64,
    created_at: &str,
) -> Labels {
    // Frame 0 is the start pose; it belongs to the first stretch.
    let planned: Vec<&PlannedFrame> = std::iter::once(frames.first()).flatten().chain(frames.iter()).collect();
    let mut precise: Vec<bool> = planned.iter().map(|f| f.precise).collect();
    let lead = (PRECISION_LEAD_S * fps).round() as usize;
    for i in 0..planned.len() {
        if planned[i].precise && i > 0 && !planned[i - 1].precise {
            precise[i.saturating_sub(lead)..i].iter_mut().for_each(|p| *p = true);
        }
    }
    let mut segments: Vec<Segment> = Vec::new();
    for (i, (frame, &is_precise)) in planned.iter().zip(&precise).enumerate() {
        let kind = if is_precise { SegmentKind::MaintainSpeed } else { SegmentKind::SpeedUp };
        match segments.last_mut() {
            Some(last) if last.kind == kind => last.end_frame = i as u64,
            _ => {
                // A maintain segment is named after the precise stretch it leads into.
                let stretch = if is_precise {
                    planned[i..].iter().find(|f| f.precise).map_or(frame.stretch, |f| f.stretch)
                } else {
                    frame.stretch
                };
                segments.push(Segment {
                    start_frame: i as u64,
                    end_frame: i as u64,
                    kind,
                    subtask: stretches[stretch].subtask.clone(),
                    reasoning: if is_precise {
                        "ground truth: this part needs precision".into()
                    } else {
                        "ground truth: free motion".into()
                    },
                })
            }
        }
    }
    let mut provenance = Provenance::new(GROUND_TRUTH_LABELLER, env!("CARGO_PKG_VERSION"), created_at);
    provenance.parameters.insert("task".into(), task.name().into());
    provenance.parameters.insert("seed".into(), seed.into());
    provenance.parameters.insert("precision_lead_s".into(), PRECISION_LEAD_S.into());
    Labels { episode_id: id.into(), fps, frame_count: planned.len() as u64, segments, provenance }
}

/// Records one demonstration of `task` with `seed` (which places the objects and shapes the
/// person's behaviour).
/// The arm's configuration at the start of every demo (and of every policy rollout): the hand
/// pointing down over the table's centre.
pub fn start_configuration() -> Result<[f64; JOINTS], SimError> {
    let start = Isometry3::from_parts(Translation3::from(Vector3::from(START_TCP_M)), hand_down(0.0));
    solve_ik(&start, &PANDA_READY_RAD).map_err(|e| SimError::Demo(format!("start pose: {e}")))
}

pub fn demonstrate(
    task: TaskKind,
    seed: u64,
    sim: &SimConfig,
    config: &DemoConfig,
    created_at: &str,
) -> Result<Demo, SimError> {
    if !(config.fps > 0.0 && config.pace > 0.0 && config.noise >= 0.0 && (0.0..=0.1).contains(&config.aim_error_m)) {
        return Err(SimError::Config(format!(
            "demonstrator: fps {}, pace {} and noise {} must be positive and the aim error {} m within [0, 0.1]",
            config.fps, config.pace, config.noise, config.aim_error_m
        )));
    }
    let layout = layout(task, seed);
    let mut rng = fastrand::Rng::with_seed(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ task as u64);
    let stretches = stretches(&plan(&layout), config, &mut rng);
    let wobble = Wobble::new(&mut rng);
    let frames = sample_frames(&stretches, config.fps, &wobble, config.noise);

    let q0 = start_configuration()?;
    let mut scene = Scene::new(sim, &layout.objects, q0, GRIPPER_MAX_WIDTH_M)?;
    let mut monitor = TaskMonitor::new(&layout);
    let period_s = 1.0 / config.fps;
    let mut states = Vec::with_capacity(frames.len() + 1);
    let mut commanded = Vec::with_capacity(frames.len() + 1);
    let mut object_poses = Vec::with_capacity(frames.len() + 1);
    let record = |scene: &Scene, object_poses: &mut Vec<Vec<Isometry3<f64>>>| {
        let (q, width) = scene.measured();
        let mut row = q.to_vec();
        row.push(width);
        object_poses.push(scene.objects.iter().map(|o| scene.pose_of(&o.spec.name)).collect());
        row
    };
    let mut seed_q = q0;
    // The person watches the held object on guided legs and keeps nudging the hand until the
    // object (not the hand) is where the plan wants it: an integral correction of what they
    // see, which absorbs both the grasp offset and the arm's tracking error. Once an object
    // has been lined up, the rest of the motion keeps the correction.
    let mut correction = Vector3::zeros();
    for (i, frame) in frames.iter().enumerate() {
        states.push(record(&scene, &mut object_poses));
        let mut pose = frame.pose;
        if let Some(object) = stretches[frame.stretch].guide {
            let seen = scene.position_of(object);
            let error = Vector3::new(pose.translation.x - seen.x, pose.translation.y - seen.y, 0.0);
            correction += error.map(|e| e.clamp(-0.004, 0.004)) * 0.25;
        }
        pose.translation.vector += correction;
        let q =
            solve_ik(&pose, &seed_q).map_err(|e| SimError::Demo(format!("{} frame {}: {e}", task.name(), i + 1)))?;
        seed_q = q;
        let mut command = q.to_vec();
        command.push(frame.gripper_m);
        commanded.push(command);
        scene.step_target(q, frame.gripper_m);
        monitor.observe(&scene, period_s);
    }
    // The last frame: the final state, commanding to stay.
    states.push(record(&scene, &mut object_poses));
    commanded.push(commanded.last().cloned().unwrap_or_else(|| states[0].clone()));
    let outcome = monitor.outcome(&scene);

    let id = episode_id(task, seed);
    let ground_truth = ground_truth(&id, config.fps, &frames, &stretches, task, seed, created_at);
    let names = state_names();
    let episode = Episode {
        id: id.clone(),
        task: task.description().into(),
        fps: config.fps,
        timestamps_s: (0..states.len()).map(|i| i as f64 / config.fps).collect(),
        state: Series::from_rows(names.clone(), &states).map_err(SimError::Demo)?,
        action: None,
        commanded: Some(Series::from_rows(names, &commanded).map_err(SimError::Demo)?),
        tcp_pose: None,
        cameras: Vec::new(),
        source_position: None,
    };
    Ok(Demo { layout, episode, object_poses, ground_truth, outcome })
}
