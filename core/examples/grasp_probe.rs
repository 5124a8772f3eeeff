use nalgebra::{Isometry3, Translation3};
use volt_core::robot::{solve_ik, PANDA_READY_RAD};
use volt_core::sim::demonstrator::hand_down;
use volt_core::sim::scene::{ObjectSpec, Part, PartShape, Scene, SimConfig};

fn main() {
    let cube = ObjectSpec { name: "cube".into(), parts: vec![Part { shape: PartShape::Cuboid { half_extents_m: [0.02, 0.02, 0.025] }, offset_m: [0.0, 0.0, 0.025] }], mass_kg: 0.08, fixed: false, position_m: [0.45, 0.0, 0.0], yaw_rad: 0.0, friction: 0.6, color: [1.0; 3] };
    let sim = SimConfig::default();
    let pose = |z: f64| Isometry3::from_parts(Translation3::new(0.45, 0.0, z), hand_down(0.0));
    let q_hi = solve_ik(&pose(0.15), &PANDA_READY_RAD).unwrap();
    let q_lo = solve_ik(&pose(0.025), &q_hi).unwrap();
    let mut scene = Scene::new(&sim, &[cube], q_hi, 0.08).unwrap();
    for k in 0..=100 {
        let s = k as f64 / 100.0;
        let q: [f64; 7] = std::array::from_fn(|j| q_hi[j] + (q_lo[j] - q_hi[j]) * s);
        scene.step_target(q, 0.08);
    }
    for k in 0..40 {
        scene.step_target(q_lo, 0.0);
        if k % 5 == 0 {
            let tcp = scene.arm.tcp_pose(&scene.world).translation;
            eprintln!("close {k}: w {:.4} grasped {} tcp z {:.4} cube {:?}", scene.measured().1, scene.grasped("cube"), tcp.z, scene.position_of("cube"));
        }
    }
    for k in 0..=60 {
        let s = k as f64 / 60.0;
        let q: [f64; 7] = std::array::from_fn(|j| q_lo[j] + (q_hi[j] - q_lo[j]) * s);
        scene.step_target(q, 0.0);
        if k % 10 == 0 {
            eprintln!("lift {k}: w {:.4} grasped {} cube {:?} hits {:?}", scene.measured().1, scene.grasped("cube"), scene.position_of("cube").z, scene.stats.limit_hits);
        }
    }
}
