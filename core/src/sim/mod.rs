//! The rapier3d simulation: the Franka Panda on a table, the paper's tasks, a scripted
//! human-paced demonstrator, and open-loop replay of (accelerated) demonstrations.
//!
//! - [`franka`]: the URDF-loaded arm in a physics world.

pub mod franka;

/// Why a simulation cannot be built or run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("Franka URDF: {0}")]
    Urdf(String),
}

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
            let err_m = ((sim.translation.x as f64 - p.x).powi(2) + (sim.translation.y as f64 - p.y).powi(2) + (sim.translation.z as f64 - p.z).powi(2)).sqrt();
            assert!(err_m < 1e-5, "TCP position differs by {err_m} m at {q:?}");
            let r = dh.rotation.to_rotation_matrix();
            let sim_r = sim.rotation;
            for (axis, column) in [(Vector::X, 0), (Vector::Y, 1), (Vector::Z, 2)] {
                let s = sim_r * axis;
                let d = r.matrix().column(column);
                let cross = [s.y as f64 * d[2] - s.z as f64 * d[1], s.z as f64 * d[0] - s.x as f64 * d[2], s.x as f64 * d[1] - s.y as f64 * d[0]];
                let angle_rad = cross.iter().map(|c| c * c).sum::<f64>().sqrt();
                assert!(angle_rad < 1e-5, "TCP axis {column} is {angle_rad} rad off at {q:?}");
            }
        }
    }
}
#[cfg(test)]
mod timing_probe {
    use super::franka::*;
    use rapier3d::prelude::*;
    #[test]
    fn probe() { for it in [1usize,2,4] {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = 0.001; world.integration_parameters.num_solver_iterations = it; eprintln!("it {it}");
        let arm = Arm::insert(&mut world, PANDA_URDF, InteractionGroups::all()).unwrap();
        let table = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(ColliderBuilder::cuboid(1.0, 1.0, 0.02).translation(Vector::new(0.5, 0.0, -0.02)), Some(table));
        for i in 0..5 {
            let b = world.insert_body(RigidBodyBuilder::dynamic().translation(Vector::new(0.4 + 0.06 * i as f32, 0.2, 0.021)));
            world.insert_collider(ColliderBuilder::cuboid(0.02, 0.02, 0.02), Some(b));
        }
        let q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
        let g = MotorGains::default();
        arm.set_configuration(&mut world, &q, 0.08, &g);
        let t = std::time::Instant::now();
        for k in 0..5000 {
            let mut qq = q;
            qq[0] = 0.5 * (k as f64 * 0.001).sin();
            arm.command(&mut world, &qq, &[0.0; 7], 0.08, &g);
            world.step();
        }
        let (qr, w) = arm.configuration(&world);
        eprintln!("5000 steps {:?}; q {:?} w {w}", t.elapsed(), qr);
        let t = std::time::Instant::now();
        for _ in 0..5000 { world.step(); }
        eprintln!("5000 steps {:?}; q {:?} w {w}", t.elapsed(), arm.configuration(&world).0);
    }}
}
