use volt_core::sim::demonstrator::{demonstrate, DemoConfig};
use volt_core::sim::scene::SimConfig;
use volt_core::sim::tune::{tune_rates, TuneOptions};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = args[1].parse().unwrap();
    let sim = SimConfig::default();
    let demo = demonstrate(task, 0, &sim, &DemoConfig::default(), "now").unwrap();
    let t = std::time::Instant::now();
    let tuning = tune_rates(&demo.layout, &demo.episode, &demo.ground_truth, &sim, &TuneOptions::default()).unwrap();
    for s in &tuning.segments { println!("{}-{} {:?} {} -> x{}", s.start_frame, s.end_frame, s.kind, s.subtask, s.rate); }
    println!("speedup {:.2} replays {} in {:?}; tuned ok {} hits {} base hits {}", tuning.speedup, tuning.replays, t.elapsed(), tuning.tuned.success, tuning.tuned.limit_hits_total, tuning.baseline.limit_hits_total);
}
