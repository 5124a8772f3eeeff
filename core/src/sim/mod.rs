//! The rapier3d simulation: the Franka Panda on a table, the paper's tasks, a scripted
//! human-paced demonstrator, and open-loop replay of (accelerated) demonstrations.
//!
//! - [`franka`]: the URDF-loaded arm in a physics world.
//! - [`scene`]: the tabletop world and the 20 Hz → 1 kHz control loop running in it.
//! - [`tasks`]: the five tasks: object layouts, the demonstrator's plans, success predicates.
//! - [`demonstrator`]: human-paced demonstrations with ground-truth phases.
//! - [`replay`]: open-loop replay of (sped-up) demonstrations, with metrics.
//! - [`tune`]: automatic per-segment rate selection by replay.
//! - [`urdf_fusion`]: links on fixed joints fused into their parents before the multibody is built.
//! - [`view`]: what a renderer draws: the bodies as placed unit solids, and the cameras.

pub mod demonstrator;
pub mod franka;
pub mod replay;
pub mod scene;
pub mod tasks;
pub mod tune;
pub mod urdf_fusion;
pub mod view;

/// Why a simulation cannot be built or run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("Franka URDF: {0}")]
    Urdf(String),
    #[error("simulation settings: {0}")]
    Config(String),
    #[error("demonstrator: {0}")]
    Demo(String),
    #[error("replay: {0}")]
    Replay(String),
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod task_tests;

#[cfg(test)]
mod tests {
    use super::franka::*;
    use crate::robot::{hand_pose, JOINTS, PANDA_LIMITS};
    use rapier3d::prelude::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn world_with_arm() -> (PhysicsWorld, Arm) {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = 0.001;
        let arm = Arm::insert(&mut world, PANDA_URDF, InteractionGroups::all()).unwrap();
        (world, arm)
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn broken_urdfs_are_refused_with_what_is_wrong() {
        let mut world = PhysicsWorld::new();
        let error = Arm::insert(&mut world, "<robot name=\"x\"><link name=\"a\"/></robot>", InteractionGroups::all())
            .unwrap_err();
        assert!(error.to_string().contains("no joint `panda_joint1`"), "{error}");
        let error = Arm::insert(&mut world, "not xml at all <", InteractionGroups::all()).unwrap_err();
        assert!(error.to_string().starts_with("Franka URDF:"), "{error}");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_arm_holds_a_pose_under_gravity_within_a_millimetre() {
        use crate::sim::scene::{Scene, SimConfig};
        let q = crate::robot::PANDA_READY_RAD;
        let mut scene = Scene::new(&SimConfig::default(), &[], q, 0.08).unwrap();
        scene.hold(0.5);
        let (measured, width) = scene.measured();
        let drift_m = (hand_pose(&measured).translation.vector - hand_pose(&q).translation.vector).norm();
        assert!(drift_m < 1e-3, "the hand sagged {drift_m} m");
        assert!((width - 0.08).abs() < 1e-3);
        assert_eq!(scene.stats.limit_hits.total(), 0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn urdf_tcp_matches_the_dh_forward_kinematics() {
        let (mut world, arm) = world_with_arm();
        let mut rng = fastrand::Rng::with_seed(7);
        for _ in 0..25 {
            let q: [f64; JOINTS] = std::array::from_fn(|j| {
                let (lo, hi) = (PANDA_LIMITS.q_min_rad[j], PANDA_LIMITS.q_max_rad[j]);
                lo + (hi - lo) * rng.f64()
            });
            arm.set_configuration(&mut world, &q, 0.04, &MotorGains::default());
            let (read, width) = arm.configuration(&world);
            for j in 0..JOINTS {
                assert!((read[j] - q[j]).abs() < 1e-5, "joint {j}: {} vs {}", read[j], q[j]);
            }
            assert!((width - 0.04).abs() < 1e-6);
            let sim = arm.tcp_pose(&world);
            let dh = hand_pose(&q);
            let p = dh.translation.vector;
            let err_m = ((sim.translation.x as f64 - p.x).powi(2)
                + (sim.translation.y as f64 - p.y).powi(2)
                + (sim.translation.z as f64 - p.z).powi(2))
            .sqrt();
            assert!(err_m < 1e-5, "TCP position differs by {err_m} m at {q:?}");
            let r = dh.rotation.to_rotation_matrix();
            let sim_r = sim.rotation;
            for (axis, column) in [(Vector::X, 0), (Vector::Y, 1), (Vector::Z, 2)] {
                let s = sim_r * axis;
                let d = r.matrix().column(column);
                let cross = [
                    s.y as f64 * d[2] - s.z as f64 * d[1],
                    s.z as f64 * d[0] - s.x as f64 * d[2],
                    s.x as f64 * d[1] - s.y as f64 * d[0],
                ];
                let angle_rad = cross.iter().map(|c| c * c).sum::<f64>().sqrt();
                assert!(angle_rad < 1e-5, "TCP axis {column} is {angle_rad} rad off at {q:?}");
            }
        }
    }
}
