//! Simulation speed on one core: the real-time factor of the arm with the table-sorting
//! objects at 1 kHz (the arm sweeping; the objects asleep, so it steps with the free-space
//! substeps), and demonstration throughput per task (recording and replaying, mostly in or
//! near contact; physics only; with cameras, time `volt sim demos`, which renders them).
//! Run: `cargo bench -p volt-core --bench sim` (prints a table; no timing is asserted).

use std::time::Instant;

use volt_core::resample::speedup::Speedup;
use volt_core::robot::PANDA_READY_RAD;
use volt_core::sim::demonstrator::{demonstrate, DemoConfig};
use volt_core::sim::replay::replay_sped_up;
use volt_core::sim::scene::{Scene, SimConfig};
use volt_core::sim::tasks::{layout, TaskKind};

fn main() {
    let sim = SimConfig::default();
    let objects = layout(TaskKind::TableSorting, 0).objects;
    let mut scene = Scene::new(&sim, &objects, PANDA_READY_RAD, 0.08).expect("a valid scene");
    let simulated_s = 20.0;
    let started = Instant::now();
    let periods = (simulated_s * sim.control.target_hz) as usize;
    for k in 0..periods {
        let mut q = PANDA_READY_RAD;
        q[0] = 0.4 * (k as f64 / periods as f64 * std::f64::consts::TAU).sin();
        scene.step_target(q, 0.08);
    }
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "arm + {} objects at {} Hz: {simulated_s} s simulated in {wall_s:.2} s wall, real-time factor {:.1}×",
        objects.len(),
        sim.physics_hz,
        simulated_s / wall_s
    );
    println!("{:<16} {:>8} {:>10} {:>12} {:>12}", "task", "frames", "demo s", "record s", "replay s");
    for task in TaskKind::ALL {
        let started = Instant::now();
        let demo = demonstrate(task, 0, &sim, &DemoConfig::default(), "bench").expect("a demo");
        let record_s = started.elapsed().as_secs_f64();
        let started = Instant::now();
        replay_sped_up(&demo.layout, &demo.episode, &Speedup::Original, &sim).expect("a replay");
        let replay_s = started.elapsed().as_secs_f64();
        let frames = demo.episode.frame_count();
        println!(
            "{:<16} {frames:>8} {:>10.1} {record_s:>12.2} {replay_s:>12.2}",
            task.name(),
            frames as f64 / demo.episode.fps
        );
    }
}
