use nalgebra::{Isometry3, Translation3};
use volt_core::robot::solve_ik;
use volt_core::sim::demonstrator::hand_orientation;
fn main() {
    let seed = [0.09, 1.07, 0.07, -1.60, 0.15, 1.10, 0.92 + 1.5707963];
    for z in [0.025, 0.06, 0.12] {
        for x in [0.3, 0.35, 0.4, 0.45, 0.5] {
            let row: Vec<&str> = [-0.2, -0.1, 0.0, 0.1, 0.2, 0.3].iter().map(|&y| {
                let t = Isometry3::from_parts(Translation3::new(x, y, z), hand_orientation(1.5707963, -1.5707963));
                if solve_ik(&t, &seed).is_ok() { "ok" } else { "--" }
            }).collect();
            println!("z {z} x {x}: {}", row.join(" "));
        }
    }
}
