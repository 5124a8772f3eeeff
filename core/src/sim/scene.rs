//! One simulated tabletop: the physics world, the arm, the table and the task's objects, and
//! the control loop that turns 20 Hz joint targets into 1 kHz motor commands
//! ([`crate::robot::control`]), with tracking error and limit hits accumulated as it runs.
//!
//! Frames: world z up, the table top at z = 0, the arm's base at the origin, x forward.
//!
//! Contact model (rapier's defaults otherwise): friction table 0.5, objects 0.6, the hand and
//! finger pads 1.0, combined by averaging; no restitution; 0.5 mm allowed penetration and
//! 120 Hz contact stiffness (centimetre-sized objects); the Franka Hand squeezes with up to 20 N
//! per finger. Objects are compounds of boxes, cylinders and balls, their mass spread by volume.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::robot::control::{ControlConfig, LimitHits, LimitShaper, TargetInterpolator};
use crate::robot::{hand_pose, JOINTS, PANDA_LIMITS};
use crate::sim::franka::{Arm, MotorGains, GRIPPER_MAX_WIDTH_M, PANDA_URDF};
use crate::sim::SimError;

/// How the physics and the controller run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimConfig {
    pub physics_hz: f64,
    /// Rapier solver iterations (substeps) per physics step while anything is in or near
    /// contact: 4, because with 2 (or 3) a grasped object creeps (turns slowly between the
    /// finger pads), which open-loop replay cannot follow.
    pub solver_iterations: usize,
    /// Substeps per physics step while nothing is near contact: no object awake and neither the
    /// hand nor a finger pad within contact distance of an object or the table (so the arm
    /// moves alone). Each substep rebuilds the arm's mass matrix, most of a step's cost; 2 track
    /// the arm's motion as closely (the joint motors are stiff but far from unstable).
    /// Equal to `solver_iterations`, every step runs alike.
    pub free_space_solver_iterations: usize,
    pub control: ControlConfig,
    #[serde(skip)]
    pub gains: MotorGains,
    /// The URDF text of the arm (the embedded Panda unless a caller passes another).
    #[serde(skip)]
    pub urdf: String,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            physics_hz: 1000.0,
            solver_iterations: 4,
            free_space_solver_iterations: 2,
            control: ControlConfig::default(),
            gains: MotorGains::default(),
            urdf: PANDA_URDF.to_string(),
        }
    }
}

/// A primitive shape. Cylinders stand along z.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case")]
pub enum PartShape {
    Cuboid { half_extents_m: [f64; 3] },
    Cylinder { radius_m: f64, half_height_m: f64 },
    Ball { radius_m: f64 },
}

impl PartShape {
    fn volume_m3(&self) -> f64 {
        match *self {
            PartShape::Cuboid { half_extents_m: [x, y, z] } => 8.0 * x * y * z,
            PartShape::Cylinder { radius_m, half_height_m } => {
                std::f64::consts::PI * radius_m * radius_m * 2.0 * half_height_m
            }
            PartShape::Ball { radius_m } => 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3),
        }
    }

    fn shared_shape(&self) -> SharedShape {
        match *self {
            PartShape::Cuboid { half_extents_m: [x, y, z] } => SharedShape::cuboid(x as Real, y as Real, z as Real),
            PartShape::Cylinder { radius_m, half_height_m } => {
                SharedShape::cylinder(half_height_m as Real, radius_m as Real)
            }
            PartShape::Ball { radius_m } => SharedShape::ball(radius_m as Real),
        }
    }

    /// Rapier's cylinders stand along y; ours along z.
    fn local_rotation(&self) -> Rotation {
        match self {
            PartShape::Cylinder { .. } => Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
            _ => Rotation::IDENTITY,
        }
    }
}

/// One primitive of an object, placed in the object's frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Part {
    #[serde(flatten)]
    pub shape: PartShape,
    pub offset_m: [f64; 3],
}

/// An object of a task: its shape, mass and initial pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSpec {
    pub name: String,
    pub parts: Vec<Part>,
    pub mass_kg: f64,
    /// Fixed to the table (sockets, platforms) rather than free.
    pub fixed: bool,
    pub position_m: [f64; 3],
    pub yaw_rad: f64,
    pub friction: f64,
    /// Display colour (linear RGB), for the renderer.
    pub color: [f32; 3],
}

/// An object in the world.
#[derive(Clone, Debug)]
pub struct SceneObject {
    pub spec: ObjectSpec,
    pub body: RigidBodyHandle,
    pub collider: ColliderHandle,
}

/// Tracking and limits over the control ticks run so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TrackingStats {
    pub ticks: u64,
    /// Tool-centre-point distance between the interpolated target and the measured pose (m).
    pub tcp_error_sum_m: f64,
    pub tcp_error_max_m: f64,
    /// Largest joint error between the interpolated target and the measured angle (rad).
    pub joint_error_max_rad: f64,
    pub limit_hits: LimitHits,
    /// The largest tool-centre-point error during the last high-level period (m).
    pub last_period_tcp_error_max_m: f64,
}

impl TrackingStats {
    pub fn tcp_error_mean_m(&self) -> f64 {
        if self.ticks == 0 {
            0.0
        } else {
            self.tcp_error_sum_m / self.ticks as f64
        }
    }
}

/// The table top: 1.2 m × 1.4 m, its surface at z = 0.
pub const TABLE_HALF_EXTENTS_M: [f64; 3] = [0.6, 0.7, 0.02];
pub const TABLE_CENTRE_M: [f64; 3] = [0.45, 0.0, -0.02];

/// The physics world, the arm, and the controller's state.
pub struct Scene {
    pub world: PhysicsWorld,
    pub arm: Arm,
    pub objects: Vec<SceneObject>,
    pub table: ColliderHandle,
    config: SimConfig,
    interpolator: TargetInterpolator,
    shaper: LimitShaper,
    gripper_target_m: f64,
    pub stats: TrackingStats,
    pub time_s: f64,
}

fn to_pose(position_m: [f64; 3], yaw_rad: f64) -> Pose {
    Pose::from_parts(
        Vector::new(position_m[0] as Real, position_m[1] as Real, position_m[2] as Real),
        Rotation::from_rotation_z(yaw_rad as Real),
    )
}

/// A rapier pose as a double-precision nalgebra isometry.
pub fn to_isometry(pose: &Pose) -> Isometry3<f64> {
    let q = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(pose.translation.x as f64, pose.translation.y as f64, pose.translation.z as f64),
        UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64)),
    )
}

impl Scene {
    /// Builds the world with the arm at `q_rad` (gripper `width_m` open) and `objects`.
    pub fn new(
        config: &SimConfig,
        objects: &[ObjectSpec],
        q_rad: [f64; JOINTS],
        width_m: f64,
    ) -> Result<Scene, SimError> {
        if !(config.physics_hz >= config.control.control_hz && config.physics_hz.is_finite()) {
            return Err(SimError::Config(format!(
                "physics rate {} Hz: it must be finite and at least the control rate ({} Hz)",
                config.physics_hz, config.control.control_hz
            )));
        }
        if let Some((joint, value)) = PANDA_LIMITS.position_violation(&q_rad) {
            return Err(SimError::Config(format!("initial joint {} = {value} rad is outside its range", joint + 1)));
        }
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = (1.0 / config.physics_hz) as Real;
        world.integration_parameters.num_solver_iterations = config.solver_iterations.max(1);
        // Centimetre-sized objects: 0.5 mm of allowed penetration instead of 5 mm, and stiffer
        // contacts (the fingers weigh 15 g and squeeze with several newtons).
        world.integration_parameters.length_unit = 0.1;
        world.integration_parameters.contact_softness.natural_frequency = 120.0;
        world.integration_parameters.static_contact_softness.natural_frequency = 240.0;
        let arm = Arm::insert(&mut world, &config.urdf, InteractionGroups::all())?;
        let table_body = world.insert_body(RigidBodyBuilder::fixed());
        let [hx, hy, hz] = TABLE_HALF_EXTENTS_M.map(|v| v as Real);
        let table = world.insert_collider(
            ColliderBuilder::cuboid(hx, hy, hz).position(to_pose(TABLE_CENTRE_M, 0.0)).friction(0.5),
            Some(table_body),
        );
        let mut scene_objects = Vec::with_capacity(objects.len());
        for spec in objects {
            let volume: f64 = spec.parts.iter().map(|p| p.shape.volume_m3()).sum();
            let builder = if spec.fixed { RigidBodyBuilder::fixed() } else { RigidBodyBuilder::dynamic() };
            // Objects at rest sleep (a contact with the moving hand wakes them and whatever they
            // touch): the solver then skips the resting ones, about half the cost of a step.
            let body = world.insert_body(builder.pose(to_pose(spec.position_m, spec.yaw_rad)).can_sleep(true));
            let shapes: Vec<(Pose, SharedShape)> = spec
                .parts
                .iter()
                .map(|part| {
                    let [x, y, z] = part.offset_m.map(|v| v as Real);
                    (Pose::from_parts(Vector::new(x, y, z), part.shape.local_rotation()), part.shape.shared_shape())
                })
                .collect();
            let shape = if shapes.len() == 1 && shapes[0].0 == Pose::IDENTITY {
                shapes[0].1.clone()
            } else {
                SharedShape::compound(shapes)
            };
            let density = if spec.fixed || volume <= 0.0 { 0.0 } else { spec.mass_kg / volume };
            let collider = world.insert_collider(
                ColliderBuilder::new(shape).density(density as Real).friction(spec.friction as Real),
                Some(body),
            );
            scene_objects.push(SceneObject { spec: spec.clone(), body, collider });
        }
        arm.set_configuration(&mut world, &q_rad, width_m, &config.gains);
        Ok(Scene {
            world,
            arm,
            objects: scene_objects,
            table,
            interpolator: TargetInterpolator::new(&config.control, q_rad),
            shaper: LimitShaper::new(&config.control, &PANDA_LIMITS, q_rad),
            gripper_target_m: width_m,
            config: config.clone(),
            stats: TrackingStats::default(),
            time_s: 0.0,
        })
    }

    /// The object called `name`.
    pub fn object(&self, name: &str) -> &SceneObject {
        self.objects.iter().find(|o| o.spec.name == name).unwrap_or_else(|| panic!("the scene has no object `{name}`"))
    }

    /// An object's pose in the world.
    pub fn pose_of(&self, name: &str) -> Isometry3<f64> {
        to_isometry(self.world.bodies[self.object(name).body].position())
    }

    /// An object's position in the world (m).
    pub fn position_of(&self, name: &str) -> Vector3<f64> {
        self.pose_of(name).translation.vector
    }

    /// How far an object's up axis is tilted from the world's (rad).
    pub fn tilt_of(&self, name: &str) -> f64 {
        let up = self.pose_of(name).rotation * Vector3::z();
        up.z.clamp(-1.0, 1.0).acos()
    }

    /// Measured joint angles (rad) and gripper width (m).
    pub fn measured(&self) -> ([f64; JOINTS], f64) {
        self.arm.configuration(&self.world)
    }

    /// Whether two colliders touch (an active contact).
    pub fn touching(&self, a: ColliderHandle, b: ColliderHandle) -> bool {
        self.world.narrow_phase.contact_pair(a, b).is_some_and(|pair| pair.has_any_active_contact())
    }

    /// Whether any part of the hand (palm or fingers) touches the object.
    pub fn hand_touches(&self, name: &str) -> bool {
        let object = self.object(name).collider;
        self.arm.hand_colliders.iter().chain(self.arm.finger_colliders.iter()).any(|&c| self.touching(c, object))
    }

    /// Whether both finger pads touch the object.
    pub fn grasped(&self, name: &str) -> bool {
        let object = self.object(name).collider;
        self.arm.finger_colliders.iter().all(|&c| self.touching(c, object))
    }

    /// Whether the next physics step may involve a contact: a free object is awake (carried,
    /// pushed, settling), or the hand or a finger pad overlaps an object or the table within
    /// the broad phase's margin (a contact pair exists before the shapes touch).
    pub fn near_contact(&self) -> bool {
        let world = &self.world;
        let awake = self.objects.iter().any(|o| !o.spec.fixed && !world.bodies[o.body].is_sleeping());
        awake
            || self.arm.hand_colliders.iter().chain(self.arm.finger_colliders.iter()).any(|&arm| {
                world.narrow_phase.contact_pairs_with(arm).any(|pair| {
                    let other = if pair.collider1 == arm { pair.collider2 } else { pair.collider1 };
                    other == self.table || self.objects.iter().any(|o| o.collider == other)
                })
            })
    }

    /// Runs one high-level period (1 / target rate) towards the joint target and gripper width,
    /// through the interpolator, the limit shaper and the joint motors.
    pub fn step_target(&mut self, q_target_rad: [f64; JOINTS], gripper_width_m: f64) {
        self.interpolator.push(q_target_rad);
        self.gripper_target_m = gripper_width_m.clamp(0.0, GRIPPER_MAX_WIDTH_M);
        let control = self.config.control;
        let physics_per_tick = (self.config.physics_hz / control.control_hz).round().max(1.0) as usize;
        self.stats.last_period_tcp_error_max_m = 0.0;
        for tick in 1..=control.ticks_per_target() {
            let (q_wanted, dq_wanted) = self.interpolator.sample(tick as f64 * control.control_dt_s());
            let (q_ref, dq_ref) = self.shaper.step(&q_wanted, &dq_wanted);
            let inertias = self.arm.reflected_inertias(&self.world);
            self.arm.command(&mut self.world, &q_ref, &dq_ref, self.gripper_target_m, &self.config.gains, &inertias);
            for _ in 0..physics_per_tick {
                let substeps = if self.near_contact() {
                    self.config.solver_iterations
                } else {
                    self.config.free_space_solver_iterations
                };
                self.world.integration_parameters.num_solver_iterations = substeps.max(1);
                self.world.step();
            }
            self.time_s += control.control_dt_s();
            let (q, _) = self.measured();
            let tcp_error_m = (hand_pose(&q_wanted).translation.vector - hand_pose(&q).translation.vector).norm();
            let joint_error = (0..JOINTS).map(|j| (q_wanted[j] - q[j]).abs()).fold(0.0, f64::max);
            let stats = &mut self.stats;
            stats.ticks += 1;
            stats.tcp_error_sum_m += tcp_error_m;
            stats.tcp_error_max_m = stats.tcp_error_max_m.max(tcp_error_m);
            stats.last_period_tcp_error_max_m = stats.last_period_tcp_error_max_m.max(tcp_error_m);
            stats.joint_error_max_rad = stats.joint_error_max_rad.max(joint_error);
        }
        self.stats.limit_hits = self.shaper.hits;
    }

    /// Holds the last target for `seconds`.
    pub fn hold(&mut self, seconds: f64) {
        let target = self.interpolator.latest();
        let periods = (seconds * self.config.control.target_hz).ceil() as usize;
        for _ in 0..periods {
            self.step_target(target, self.gripper_target_m);
        }
    }
}
