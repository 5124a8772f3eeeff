//! The simulated Franka Panda: the URDF in `assets/franka/` loaded with rapier3d-urdf into one
//! multibody (7 revolute joints, 2 prismatic fingers), with joint motors, reading and setting the
//! configuration, and the pose of the hand.
//!
//! Units: metres, radians, seconds. The base stands at the world origin on the table top, z up.

use nalgebra::Isometry3;
use rapier3d::prelude::*;
use rapier3d_urdf::{urdf_rs, UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use crate::robot::JOINTS;
use crate::sim::urdf_fusion::fuse_fixed_links;
use crate::sim::SimError;

/// The Panda's URDF, embedded at build time.
pub const PANDA_URDF: &str = include_str!("../../../assets/franka/panda.urdf");

/// URDF names of the arm joints, in order.
pub const ARM_JOINT_NAMES: [&str; JOINTS] =
    ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5", "panda_joint6", "panda_joint7"];
/// URDF names of the two finger joints.
pub const FINGER_JOINT_NAMES: [&str; 2] = ["panda_finger_joint1", "panda_finger_joint2"];
/// Widest opening of the hand (both fingers at 0.04 m).
pub const GRIPPER_MAX_WIDTH_M: f64 = 0.08;
/// The tool centre point relative to the hand link.
pub const TCP_IN_HAND_M: f64 = 0.1034;

/// Gains of the joint motors and the finger force.
///
/// Each arm joint is a PD controller through a rapier motor (force-based: N·m/rad and
/// N·m·s/rad) whose gains follow the joint's current reflected inertia (the diagonal of the
/// mass matrix M(q)), so every joint tracks like a mass-spring-damper of the same natural
/// frequency. Rapier's own acceleration-based scaling uses the diagonal of M⁻¹ instead, which
/// goes soft where two joint axes line up (joints 1 and 3 near q2 = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorGains {
    pub arm_natural_frequency_hz: f64,
    pub arm_damping_ratio: f64,
    pub finger_stiffness: f32,
    pub finger_damping: f32,
    /// Squeeze per finger (the Franka Hand manages 70 N continuous in all; 2 × 20 N holds
    /// every object here without crushing the soft contacts).
    pub finger_max_force_n: f32,
}

impl Default for MotorGains {
    fn default() -> Self {
        // 25 Hz, critically damped: stiff enough to track 20 Hz targets closely.
        MotorGains {
            arm_natural_frequency_hz: 25.0,
            arm_damping_ratio: 1.0,
            finger_stiffness: 2500.0,
            finger_damping: 100.0,
            finger_max_force_n: 20.0,
        }
    }
}

/// Handles of the arm in a physics world.
#[derive(Clone, Debug)]
pub struct Arm {
    /// Multibody link ids of joints 1–7 and of the two fingers.
    joint_links: [usize; JOINTS + 2],
    /// One handle of the multibody (any of its joints).
    multibody: MultibodyJointHandle,
    /// The body that carries the hand (the flange link, once the fixed hand is fused into it),
    /// and the hand's frame in that body.
    pub hand: RigidBodyHandle,
    hand_in_body: Pose,
    pub fingers: [RigidBodyHandle; 2],
    /// Colliders of the hand's body (the palm) and of the finger pads.
    pub hand_colliders: Vec<ColliderHandle>,
    pub finger_colliders: [ColliderHandle; 2],
    pub torque_limits_nm: [f32; JOINTS],
    /// Every link's mass properties, read once (they do not change).
    link_masses: Vec<LinkMass>,
}

/// A link's mass, centre of mass and inertia in its own frame.
#[derive(Clone, Debug)]
struct LinkMass {
    link_id: usize,
    body: RigidBodyHandle,
    mass_kg: Real,
    local_com: Vector,
    inertia: rapier3d::math::Matrix,
}

impl Arm {
    /// Loads `urdf_text` into `world` as a multibody whose root is fixed at the world origin,
    /// each link held by a fixed joint fused into its parent (see [`crate::sim::urdf_fusion`]).
    pub fn insert(
        world: &mut PhysicsWorld,
        urdf_text: &str,
        collision_groups: InteractionGroups,
    ) -> Result<Arm, SimError> {
        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .friction(1.0)
                .collision_groups(collision_groups),
            ..Default::default()
        };
        let mut urdf = urdf_rs::read_from_string(urdf_text).map_err(|e| SimError::Urdf(format!("{e:#}")))?;
        let fused = fuse_fixed_links(&mut urdf).map_err(SimError::Urdf)?;
        let robot = UrdfRobot::from_robot(&urdf, options, std::path::Path::new(""));
        let link_names: Vec<String> = robot.links.iter().map(|l| urdf.links[l.urdf_link_index].name.clone()).collect();
        let joint_names: Vec<String> =
            robot.joints.iter().map(|j| urdf.joints[j.urdf_joint_index].name.clone()).collect();
        let torque_limits_nm = ARM_JOINT_NAMES
            .map(|name| urdf.joints.iter().find(|j| j.name == name).map(|j| j.limit.effort as f32).unwrap_or(0.0));
        let handles = robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        // A link's body, its colliders, and the link's frame in the body (not the identity
        // where the link was fused into another).
        type LinkBody<'h> = (RigidBodyHandle, &'h [rapier3d_urdf::UrdfColliderHandle], Pose);
        let link_body = |name: &str| -> Result<LinkBody<'_>, SimError> {
            let (carrier, offset) = match fused.iter().find(|f| f.name == name) {
                Some(f) => (f.into.as_str(), to_pose_f32(&f.offset)),
                None => (name, Pose::IDENTITY),
            };
            let i = link_names
                .iter()
                .position(|n| n == carrier)
                .ok_or_else(|| SimError::Urdf(format!("the URDF has no link `{name}`")))?;
            Ok((handles.links[i].body, &handles.links[i].colliders, offset))
        };
        let joint = |name: &str| -> Result<(MultibodyJointHandle, usize), SimError> {
            let i = joint_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| SimError::Urdf(format!("the URDF has no joint `{name}`")))?;
            let handle = handles.joints[i]
                .joint
                .ok_or_else(|| SimError::Urdf(format!("joint `{name}` could not become a multibody joint")))?;
            let (_, link) = world
                .multibody_joints
                .get(handle)
                .ok_or_else(|| SimError::Urdf(format!("joint `{name}` is missing")))?;
            Ok((handle, link))
        };
        let mut joint_links = [0; JOINTS + 2];
        let mut multibody = None;
        for (slot, name) in joint_links.iter_mut().zip(ARM_JOINT_NAMES.iter().chain(FINGER_JOINT_NAMES.iter())) {
            let (handle, link) = joint(name)?;
            *slot = link;
            multibody.get_or_insert(handle);
        }
        // The Franka Hand drives both fingers through one rack and pinion: they move together,
        // which keeps a grasped object centred between them.
        let (mb, _) =
            world.multibody_joints.get_mut(multibody.expect("nine joints were found")).expect("just inserted");
        mb.add_dof_coupling(MultibodyDofCoupling {
            link1: joint_links[JOINTS],
            dof1: 0,
            axis1: 0,
            link2: joint_links[JOINTS + 1],
            dof2: 0,
            axis2: 0,
            coeff: 1.0,
            offset: 0.0,
        });
        let (hand, hand_colliders, hand_in_body) = link_body("panda_hand")?;
        let hand_colliders: Vec<ColliderHandle> = hand_colliders.iter().map(|c| c.handle).collect();
        let (left, left_colliders, _) = link_body("panda_leftfinger")?;
        let (right, right_colliders, _) = link_body("panda_rightfinger")?;
        let pad = |colliders: &[rapier3d_urdf::UrdfColliderHandle], name: &str| {
            colliders
                .first()
                .map(|c| c.handle)
                .ok_or_else(|| SimError::Urdf(format!("link `{name}` has no collision shape")))
        };
        let finger_colliders = [pad(left_colliders, "panda_leftfinger")?, pad(right_colliders, "panda_rightfinger")?];
        // Rapier folds the URDF's inertials into the bodies on the next step; do it now, so the
        // masses read here (and the first step's gains) are the real ones.
        for link in &handles.links {
            world.bodies[link.body].recompute_mass_properties_from_colliders(&world.colliders);
        }
        let (mb, _) = world.multibody_joints.get(multibody.expect("nine joints were found")).expect("just inserted");
        let link_masses = mb
            .links()
            .map(|l| {
                let body = &world.bodies[l.rigid_body_handle()];
                let props = &body.mass_properties().local_mprops;
                LinkMass {
                    link_id: l.link_id(),
                    body: l.rigid_body_handle(),
                    mass_kg: body.mass(),
                    local_com: props.local_com,
                    inertia: props.reconstruct_inertia_matrix(),
                }
            })
            .collect();
        Ok(Arm {
            joint_links,
            multibody: multibody.expect("nine joints were found"),
            hand,
            hand_in_body,
            fingers: [left, right],
            hand_colliders,
            finger_colliders,
            torque_limits_nm,
            link_masses,
        })
    }

    fn multibody<'w>(&self, world: &'w PhysicsWorld) -> &'w Multibody {
        world.multibody_joints.get(self.multibody).expect("the arm's multibody is in its world").0
    }

    /// Joint angles (rad) and the gripper width (m, both fingers together).
    pub fn configuration(&self, world: &PhysicsWorld) -> ([f64; JOINTS], f64) {
        let mb = self.multibody(world);
        let coord =
            |slot: usize, axis: usize| mb.link(self.joint_links[slot]).expect("arm link").joint.coords()[axis] as f64;
        let q = std::array::from_fn(|j| coord(j, 3));
        (q, coord(JOINTS, 0) + coord(JOINTS + 1, 0))
    }

    /// Places the arm at `q_rad` with the gripper `width_m` open, at rest, and holds it there.
    pub fn set_configuration(&self, world: &mut PhysicsWorld, q_rad: &[f64; JOINTS], width_m: f64, gains: &MotorGains) {
        let (q_now, width_now) = self.configuration(world);
        let (mb, _) = world.multibody_joints.get_mut(self.multibody).expect("the arm's multibody is in its world");
        let mut displacement: Vec<Real> = vec![0.0; mb.ndofs()];
        let finger = (width_m / 2.0).clamp(0.0, GRIPPER_MAX_WIDTH_M / 2.0);
        for (slot, &link_id) in self.joint_links.iter().enumerate() {
            let link = mb.link(link_id).expect("arm link");
            let delta = if slot < JOINTS { q_rad[slot] - q_now[slot] } else { finger - width_now / 2.0 };
            displacement[link.assembly_id()] = delta as Real;
        }
        mb.apply_displacements(&displacement);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&world.bodies, false);
        mb.update_rigid_bodies(&mut world.bodies, true);
        let inertias = self.reflected_inertias(world);
        self.command(world, q_rad, &[0.0; JOINTS], width_m, gains, &inertias);
    }

    /// Each arm joint's reflected inertia about its axis (kg·m²): the links beyond it, rigidly
    /// held, seen from the joint — the diagonal of the mass matrix at the current configuration.
    pub fn reflected_inertias(&self, world: &PhysicsWorld) -> [f64; JOINTS] {
        let mb = self.multibody(world);
        std::array::from_fn(|j| {
            let first = self.joint_links[j];
            let link = mb.link(first).expect("arm link");
            let frame = link.local_to_world() * link.joint().data.local_frame2;
            let axis = frame.rotation * Vector::X;
            let on_axis = frame.translation;
            self.link_masses
                .iter()
                .filter(|m| m.link_id >= first)
                .map(|m| {
                    let pose = world.bodies[m.body].position();
                    let axis_local = pose.rotation.inverse() * axis;
                    let spin = axis_local.dot(m.inertia * axis_local);
                    let lever = (pose * m.local_com - on_axis).cross(axis);
                    (spin + m.mass_kg * lever.length_squared()) as f64
                })
                .sum()
        })
    }

    /// Sets the joint motors' targets: positions and feed-forward velocities of the arm, and the
    /// gripper width; the arm's gains follow `inertias` (from [`Arm::reflected_inertias`],
    /// which change slowly enough to be refreshed once per high-level period).
    pub fn command(
        &self,
        world: &mut PhysicsWorld,
        q_rad: &[f64; JOINTS],
        dq_rad_s: &[f64; JOINTS],
        width_m: f64,
        gains: &MotorGains,
        inertias: &[f64; JOINTS],
    ) {
        let omega = std::f64::consts::TAU * gains.arm_natural_frequency_hz;
        let (mb, _) = world.multibody_joints.get_mut(self.multibody).expect("the arm's multibody is in its world");
        for j in 0..JOINTS {
            let inertia = inertias[j].max(1e-3);
            let data = &mut mb.link_mut(self.joint_links[j]).expect("arm link").joint.data;
            data.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
            data.set_motor(
                JointAxis::AngX,
                q_rad[j] as Real,
                dq_rad_s[j] as Real,
                (inertia * omega * omega) as Real,
                (2.0 * gains.arm_damping_ratio * inertia * omega) as Real,
            );
            data.set_motor_max_force(JointAxis::AngX, self.torque_limits_nm[j]);
        }
        let finger = (width_m / 2.0).clamp(0.0, GRIPPER_MAX_WIDTH_M / 2.0) as Real;
        for slot in [JOINTS, JOINTS + 1] {
            let data = &mut mb.link_mut(self.joint_links[slot]).expect("finger link").joint.data;
            data.set_motor(JointAxis::LinX, finger, 0.0, gains.finger_stiffness, gains.finger_damping);
            data.set_motor_model(JointAxis::LinX, MotorModel::ForceBased);
            data.set_motor_max_force(JointAxis::LinX, gains.finger_max_force_n);
        }
    }

    /// The pose of the tool centre point in the world.
    pub fn tcp_pose(&self, world: &PhysicsWorld) -> Pose {
        world.bodies[self.hand].position()
            * self.hand_in_body
            * Pose::from_translation(Vector::new(0.0, 0.0, TCP_IN_HAND_M as Real))
    }
}

/// A double-precision nalgebra isometry as a rapier pose.
pub fn to_pose_f32(iso: &Isometry3<f64>) -> Pose {
    let (t, q) = (iso.translation.vector, iso.rotation);
    Pose::from_parts(
        Vector::new(t.x as Real, t.y as Real, t.z as Real),
        Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real),
    )
}
