use volt_core::sim::demonstrator::{demonstrate, DemoConfig};
use volt_core::sim::replay::{replay_sped_up, Speedup};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tasks::TaskKind;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task: TaskKind = args[1].parse().unwrap();
    let seeds: u64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(3);
    let sim = SimConfig::default();
    let first: u64 = std::env::var("FIRST").map_or(0, |v| v.parse().unwrap());
    for seed in first..first + seeds {
        let t = std::time::Instant::now();
        let demo = match demonstrate(task, seed, &sim, &DemoConfig::default(), "now") {
            Ok(d) => d,
            Err(e) => { println!("seed {seed}: {e}"); continue; }
        };
        smoothness(&demo.episode);
        let frames = demo.episode.frame_count();
        println!("seed {seed}: demo {} frames {:.1}s ok={} ({}) in {:?}; gt segs {}", frames, frames as f64 / 20.0, demo.outcome.success, demo.outcome.detail, t.elapsed(), demo.ground_truth.segments.len());
        let rates = task.paper_rates();
        for (name, s) in [("x1", Speedup::Original), ("x4", Speedup::Uniform(4)), ("gt", Speedup::Labels(&demo.ground_truth, rates, 0))] {
            if std::env::var("ONLY").map_or(false, |o| o != name) { continue; }
            let r = replay_sped_up(&demo.layout, &demo.episode, &s, &sim).unwrap();
            if name == "x1" { println!("      hits {:?}", r.limit_hits); }
            println!("   {name}: ok={} {:.1}s done={:?} tcp mean {:.2} max {:.1} mm hits {} clamp {:?} dist {:.1} | {}", r.success, r.duration_s, r.completion_time_s.map(|t| (t * 10.0).round() / 10.0), r.tcp_error_mean_mm, r.tcp_error_max_mm, r.limit_hits_total, r.clamped_targets.iter().sum::<u64>(), r.disturbance_mm, r.detail);
        }
    }
}
#[allow(dead_code)]
pub fn smoothness(e: &volt_core::episode::Episode) {
    let c = e.commanded.as_ref().unwrap();
    let dt = 0.05;
    for j in 0..7 {
        let mut worst = (0.0f64, 0usize);
        let mut vmax = 0.0f64;
        for k in 1..c.rows() - 1 {
            let a = (c.row(k + 1)[j] - 2.0 * c.row(k)[j] + c.row(k - 1)[j]) / (dt * dt);
            vmax = vmax.max(((c.row(k + 1)[j] - c.row(k)[j]) / dt).abs());
            if a.abs() > worst.0 { worst = (a.abs(), k); }
        }
        println!("  joint {}: max accel {:.2} at frame {} vmax {:.2}", j + 1, worst.0, worst.1, vmax);
    }
}
