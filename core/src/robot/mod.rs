//! The Franka Emika Panda: modified-DH forward kinematics (Craig's convention), the hand
//! offset, and the published joint limits. Units are in the names: metres, radians, seconds.

pub mod control;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Number of arm joints.
pub const JOINTS: usize = 7;

/// One row of a modified DH table: the transform from frame i−1 to frame i is
/// `RotX(alpha) · TransX(a) · RotZ(theta) · TransZ(d)`, with `theta` the joint angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhRow {
    pub a_m: f64,
    pub d_m: f64,
    pub alpha_rad: f64,
}

impl DhRow {
    /// The transform of this row at joint angle `theta_rad`.
    pub fn transform(&self, theta_rad: f64) -> Isometry3<f64> {
        let twist = Isometry3::from_parts(
            Translation3::new(self.a_m, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha_rad),
        );
        let joint = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, self.d_m),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta_rad),
        );
        twist * joint
    }
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// The Panda's modified DH table: joints 1–7, then the flange (a fixed row).
pub const PANDA_DH: [DhRow; JOINTS + 1] = [
    DhRow { a_m: 0.0, d_m: 0.333, alpha_rad: 0.0 },
    DhRow { a_m: 0.0, d_m: 0.0, alpha_rad: -HALF_PI },
    DhRow { a_m: 0.0, d_m: 0.316, alpha_rad: HALF_PI },
    DhRow { a_m: 0.0825, d_m: 0.0, alpha_rad: HALF_PI },
    DhRow { a_m: -0.0825, d_m: 0.384, alpha_rad: -HALF_PI },
    DhRow { a_m: 0.0, d_m: 0.0, alpha_rad: HALF_PI },
    DhRow { a_m: 0.088, d_m: 0.0, alpha_rad: HALF_PI },
    DhRow { a_m: 0.0, d_m: 0.107, alpha_rad: 0.0 },
];

/// The Franka Hand's tool centre point relative to the flange: 0.1034 m along z, −π/4 about z.
pub fn hand_offset() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.1034),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4),
    )
}

/// The pose of every frame in the base frame: joints 1–7, then the flange.
pub fn link_poses(q_rad: &[f64; JOINTS]) -> [Isometry3<f64>; JOINTS + 1] {
    let mut poses = [Isometry3::identity(); JOINTS + 1];
    let mut pose = Isometry3::identity();
    for (i, row) in PANDA_DH.iter().enumerate() {
        pose *= row.transform(q_rad.get(i).copied().unwrap_or(0.0));
        poses[i] = pose;
    }
    poses
}

/// The flange pose in the base frame.
pub fn flange_pose(q_rad: &[f64; JOINTS]) -> Isometry3<f64> {
    link_poses(q_rad)[JOINTS]
}

/// The hand's tool centre point (between the fingertips) in the base frame.
///
/// ```
/// let tcp = volt_core::robot::hand_pose(&[0.0; 7]);
/// assert!((tcp.translation.vector - nalgebra::Vector3::new(0.088, 0.0, 0.8226)).norm() < 1e-9);
/// ```
pub fn hand_pose(q_rad: &[f64; JOINTS]) -> Isometry3<f64> {
    flange_pose(q_rad) * hand_offset()
}

/// The Panda's published joint limits, per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub q_min_rad: [f64; JOINTS],
    pub q_max_rad: [f64; JOINTS],
    pub dq_max_rad_s: [f64; JOINTS],
    pub ddq_max_rad_s2: [f64; JOINTS],
    pub dddq_max_rad_s3: [f64; JOINTS],
    pub tau_max_nm: [f64; JOINTS],
}

/// The Panda's joint limits (Franka's datasheet).
pub const PANDA_LIMITS: JointLimits = JointLimits {
    q_min_rad: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
    q_max_rad: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
    dq_max_rad_s: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
    ddq_max_rad_s2: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
    dddq_max_rad_s3: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
    tau_max_nm: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
};

/// The Panda's Cartesian limits: translation (m/s, m/s², m/s³) and rotation (rad/s, …).
pub const PANDA_CARTESIAN_LIMITS: CartesianLimits = CartesianLimits {
    velocity_m_s: 1.7,
    acceleration_m_s2: 13.0,
    jerk_m_s3: 6500.0,
    angular_velocity_rad_s: 2.5,
    angular_acceleration_rad_s2: 25.0,
    angular_jerk_rad_s3: 12500.0,
};

/// Limits of the end effector's motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartesianLimits {
    pub velocity_m_s: f64,
    pub acceleration_m_s2: f64,
    pub jerk_m_s3: f64,
    pub angular_velocity_rad_s: f64,
    pub angular_acceleration_rad_s2: f64,
    pub angular_jerk_rad_s3: f64,
}

impl JointLimits {
    /// The first joint outside its position range, as (joint index, value).
    pub fn position_violation(&self, q_rad: &[f64; JOINTS]) -> Option<(usize, f64)> {
        (0..JOINTS).find(|&j| !(self.q_min_rad[j]..=self.q_max_rad[j]).contains(&q_rad[j])).map(|j| (j, q_rad[j]))
    }

    /// An arm's refusal of a joint target outside the position ranges (NaN included).
    pub fn check_target(&self, q_rad: &[f64; JOINTS]) -> Result<(), RobotError> {
        match self.position_violation(q_rad) {
            Some((joint, value)) => {
                Err(RobotError::BadTarget(format!("joint {} target {value:.3} rad is outside its range", joint + 1)))
            }
            None => Ok(()),
        }
    }
}

/// The configuration the arm rests in: hand down in front of the base.
pub const PANDA_READY_RAD: [f64; JOINTS] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// Inverse kinematics did not reach the pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("inverse kinematics: {position_error_m:.4} m / {rotation_error_rad:.4} rad from the target after {iterations} iterations (out of reach or at a joint limit)")]
pub struct IkError {
    pub position_error_m: f64,
    pub rotation_error_rad: f64,
    pub iterations: usize,
    /// The joints where the search stopped, within the limits: the nearest it got.
    pub nearest_rad: [f64; JOINTS],
}

/// The 6-vector (position; rotation as a scaled axis) that moves `from` onto `to`.
fn pose_error(from: &Isometry3<f64>, to: &Isometry3<f64>) -> nalgebra::Vector6<f64> {
    let dp = to.translation.vector - from.translation.vector;
    let dr = (to.rotation * from.rotation.inverse()).scaled_axis();
    nalgebra::Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// The geometric Jacobian of the tool centre point (6 × 7), by central differences.
pub fn hand_jacobian(q_rad: &[f64; JOINTS]) -> nalgebra::SMatrix<f64, 6, JOINTS> {
    const STEP_RAD: f64 = 1e-6;
    let mut jacobian = nalgebra::SMatrix::<f64, 6, JOINTS>::zeros();
    for j in 0..JOINTS {
        let (mut plus, mut minus) = (*q_rad, *q_rad);
        plus[j] += STEP_RAD;
        minus[j] -= STEP_RAD;
        let column = pose_error(&hand_pose(&minus), &hand_pose(&plus)) / (2.0 * STEP_RAD);
        jacobian.set_column(j, &column);
    }
    jacobian
}

/// Joint angles that put the tool centre point at `target`, starting from `seed_rad`:
/// damped least squares, the redundancy pulled towards `seed_rad`, joints kept in range.
/// Tolerances: 10 µm and 50 µrad (tight, so that consecutive solutions along a path are smooth).
///
/// ```
/// use volt_core::robot::{hand_pose, solve_ik, PANDA_READY_RAD};
/// let mut target = hand_pose(&PANDA_READY_RAD);
/// target.translation.vector.x += 0.1;
/// let q = solve_ik(&target, &PANDA_READY_RAD).unwrap();
/// assert!((hand_pose(&q).translation.vector - target.translation.vector).norm() < 1e-4);
/// ```
pub fn solve_ik(target: &Isometry3<f64>, seed_rad: &[f64; JOINTS]) -> Result<[f64; JOINTS], IkError> {
    const MAX_ITERATIONS: usize = 500;
    const DAMPING: f64 = 1e-3;
    let search = damped_least_squares(target, seed_rad, DAMPING, MAX_ITERATIONS);
    if search.converged {
        Ok(search.q_rad)
    } else {
        Err(search.error)
    }
}

/// Joints that move the tool centre point towards a hand target that moves a little each
/// period (a policy's Cartesian actions): at most `max_iterations` damped least-squares steps
/// from `from_rad` (the previous target), each step's damping `damping` (m, or rad) large
/// enough that near a singularity — where the exact solution swings the joints far for a
/// millimetre of hand motion — the joints move little and the hand falls a little short
/// instead, as a Cartesian velocity controller does. Returns the joints and, when the target
/// was not reached to 10 µm / 50 µrad, how far off they leave the hand.
pub fn track_hand_target(
    target: &Isometry3<f64>,
    from_rad: &[f64; JOINTS],
    damping: f64,
    max_iterations: usize,
) -> ([f64; JOINTS], Option<IkError>) {
    let search = damped_least_squares(target, from_rad, damping, max_iterations.max(1));
    (search.q_rad, (!search.converged).then_some(search.error))
}

/// Where a damped least-squares search ended.
struct IkSearch {
    q_rad: [f64; JOINTS],
    converged: bool,
    /// The residual (meaningful when not converged).
    error: IkError,
}

fn damped_least_squares(
    target: &Isometry3<f64>,
    seed_rad: &[f64; JOINTS],
    damping: f64,
    max_iterations: usize,
) -> IkSearch {
    const MAX_STEP_RAD: f64 = 0.1;
    const NULLSPACE_GAIN: f64 = 0.2;
    let mut q = *seed_rad;
    let mut error = pose_error(&hand_pose(&q), target);
    let mut iteration = 0;
    loop {
        let (position_error_m, rotation_error_rad) = (error.fixed_rows::<3>(0).norm(), error.fixed_rows::<3>(3).norm());
        let converged = position_error_m < 1e-5 && rotation_error_rad < 5e-5;
        let residual = IkError { position_error_m, rotation_error_rad, iterations: iteration, nearest_rad: q };
        if converged || iteration == max_iterations {
            return IkSearch { q_rad: q, converged, error: residual };
        }
        let jacobian = hand_jacobian(&q);
        let jjt = jacobian * jacobian.transpose() + nalgebra::Matrix6::identity() * damping * damping;
        let Some(jjt_inverse) = jjt.try_inverse() else {
            return IkSearch { q_rad: q, converged: false, error: residual };
        };
        let pseudo_inverse = jacobian.transpose() * jjt_inverse;
        let towards_seed = nalgebra::SVector::<f64, JOINTS>::from_fn(|j, _| seed_rad[j] - q[j]) * NULLSPACE_GAIN;
        let nullspace = nalgebra::SMatrix::<f64, JOINTS, JOINTS>::identity() - pseudo_inverse * jacobian;
        let mut step = pseudo_inverse * error + nullspace * towards_seed;
        // Small steps: a full Newton step far from the solution runs into the joint limits.
        let largest = step.amax();
        if largest > MAX_STEP_RAD {
            step *= MAX_STEP_RAD / largest;
        }
        for j in 0..JOINTS {
            q[j] = (q[j] + step[j]).clamp(PANDA_LIMITS.q_min_rad[j], PANDA_LIMITS.q_max_rad[j]);
        }
        error = pose_error(&hand_pose(&q), target);
        iteration += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Vector4};
    use wasm_bindgen_test::wasm_bindgen_test;

    /// The modified DH product written out with plain 4×4 matrices, independent of the
    /// Isometry code path above.
    fn by_matrices(q: &[f64; JOINTS]) -> Matrix4<f64> {
        let mut t = Matrix4::identity();
        for (i, row) in PANDA_DH.iter().enumerate() {
            let theta = q.get(i).copied().unwrap_or(0.0);
            let (ca, sa, ct, st) = (row.alpha_rad.cos(), row.alpha_rad.sin(), theta.cos(), theta.sin());
            #[rustfmt::skip]
            let step = Matrix4::new(
                ct,      -st,      0.0,  row.a_m,
                st * ca,  ct * ca, -sa,  -sa * row.d_m,
                st * sa,  ct * sa,  ca,   ca * row.d_m,
                0.0,      0.0,      0.0,  1.0,
            );
            t *= step;
        }
        t
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn zero_pose_by_hand() {
        // At q = 0 the arm stands upright with the flange pointing down: x = a4 + a5 + a7,
        // z = d1 + d3 + d5 − d_flange, and the hand adds 0.1034 m downwards.
        let flange = flange_pose(&[0.0; JOINTS]);
        assert!((flange.translation.vector - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12);
        let down = flange.rotation * Vector3::z();
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let tcp = hand_pose(&[0.0; JOINTS]);
        assert!((tcp.translation.vector - Vector3::new(0.088, 0.0, 0.8226)).norm() < 1e-12);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn isometries_match_the_matrix_product() {
        let configurations = [
            [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            [1.0, 0.5, -0.7, -1.2, 2.0, 3.0, -2.5],
            [-2.8, 1.7, 2.8, -3.0, -2.8, 0.0, 2.8],
        ];
        for q in configurations {
            let m = by_matrices(&q);
            let pose = flange_pose(&q).to_homogeneous();
            assert!((m - pose).abs().max() < 1e-12, "{q:?}");
            let origin = m * Vector4::new(0.0, 0.0, 0.0, 1.0);
            assert!((origin.xyz() - flange_pose(&q).translation.vector).norm() < 1e-12);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn ik_reaches_poses_around_the_table_and_refuses_unreachable_ones() {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let mut seed = PANDA_READY_RAD;
        for (x, y, z, yaw) in
            [(0.4, 0.0, 0.2, 0.0), (0.6, 0.25, 0.05, 0.5), (0.35, -0.3, 0.1, -0.8), (0.5, 0.1, 0.02, 1.2)]
        {
            let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * down;
            let target = Isometry3::from_parts(Translation3::new(x, y, z), rotation);
            let q = solve_ik(&target, &seed).unwrap();
            let reached = hand_pose(&q);
            assert!((reached.translation.vector - target.translation.vector).norm() < 1e-4);
            assert!(reached.rotation.angle_to(&target.rotation) < 1e-3);
            assert_eq!(PANDA_LIMITS.position_violation(&q), None);
            seed = q;
        }
        let far = Isometry3::from_parts(Translation3::new(1.5, 0.0, 0.2), down);
        let error = solve_ik(&far, &PANDA_READY_RAD).unwrap_err();
        // The nearest it got: within the limits, the hand stretched towards the target.
        assert_eq!(PANDA_LIMITS.position_violation(&error.nearest_rad), None);
        let nearest = hand_pose(&error.nearest_rad).translation.vector;
        assert!((nearest - far.translation.vector).norm() - error.position_error_m < 1e-9);
        assert!(nearest.x > hand_pose(&PANDA_READY_RAD).translation.vector.x + 0.2, "{nearest}");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn tracking_a_hand_target_near_a_singularity_moves_the_joints_less_than_exact_ik() {
        // Joint 2 near zero lines joints 1 and 3 up (the shoulder singularity).
        let q = [0.0, 0.02, 0.0, -1.6, 0.0, 1.6, 0.785];
        let mut target = hand_pose(&q);
        target.translation.vector.y += 0.003;
        let exact = solve_ik(&target, &q).unwrap();
        let (tracked, miss) = track_hand_target(&target, &q, 0.05, 20);
        let moved = |to: &[f64; JOINTS]| (0..JOINTS).map(|j| (to[j] - q[j]).abs()).fold(0.0, f64::max);
        assert!(moved(&tracked) < moved(&exact), "tracked {} rad, exact {} rad", moved(&tracked), moved(&exact));
        let reached = hand_pose(&tracked).translation.vector;
        assert!((reached - target.translation.vector).norm() < 0.003, "it still moves the hand most of the way");
        if let Some(miss) = miss {
            assert!(miss.position_error_m < 0.003 && miss.iterations == 20, "{miss:?}");
        }
        // Away from singularities a small damping reaches the target as exact IK does.
        let seed = PANDA_READY_RAD;
        let mut target = hand_pose(&seed);
        target.translation.vector.x += 0.02;
        let (q, miss) = track_hand_target(&target, &seed, 0.01, 50);
        assert_eq!(miss, None);
        assert!((hand_pose(&q).translation.vector - target.translation.vector).norm() < 1e-5);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn limits_are_checked() {
        assert_eq!(PANDA_LIMITS.position_violation(&[0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]), None);
        assert_eq!(PANDA_LIMITS.position_violation(&[0.0; JOINTS]), Some((3, 0.0)));
        let refused = PANDA_LIMITS.check_target(&[0.0, 0.0, 0.0, f64::NAN, 0.0, 1.0, 0.0]).unwrap_err();
        assert_eq!(refused.to_string(), "the target is unsafe: joint 4 target NaN rad is outside its range");
    }
}

/// What an arm reports after a 20 Hz period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    /// Measured joint angles.
    pub q_rad: [f64; JOINTS],
    /// Measured gripper opening.
    pub gripper_m: f64,
    /// Seconds since the arm started (its own clock).
    pub time_s: f64,
}

/// Why an arm refused or stopped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RobotError {
    #[error("the robot cannot be reached: {0}")]
    Unreachable(String),
    #[error("the robot stopped: {0}")]
    Stopped(String),
    #[error("the target is unsafe: {0}")]
    BadTarget(String),
}

/// An arm driven at the high-level rate (20 Hz): the simulated Franka, the fake arm of the
/// tests and the real Franka implement it. Each call runs one period: the backend fills in
/// the 1 kHz loop (interpolation, limit shaping, joint control) itself.
pub trait Robot {
    /// The arm's state now, before any command.
    fn state(&mut self) -> Result<ArmState, RobotError>;
    /// Tracks the joint target and gripper width for one period; the state after it.
    fn step(&mut self, q_target_rad: [f64; JOINTS], gripper_m: f64) -> Result<ArmState, RobotError>;
    /// Holds the last commanded position for one period (the watchdog's and a stop's action).
    fn hold(&mut self) -> Result<ArmState, RobotError>;
}
