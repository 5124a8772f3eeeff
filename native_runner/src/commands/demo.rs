//! `volt demo`: the whole product on the bundled simulated demos (or fresh ones): the steps
//! of `volt_bench::demo` (label, compare, resample, replay, report), then the label editor
//! served over the demos with every labelling as a lane.

use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;

use super::app::AppArgs;
use super::dataset::RecordingArgs;
use super::prelude::*;
use super::serve::{LaneArgs, ListenArgs};
use volt_bench::demo::{run_demo, DemoData, DemoSpec};
use volt_bench::steps::Runner;
use volt_datasets::mcap_read::TimeBase;
use volt_datasets::Dataset;
use volt_serve::catalog::Catalog;

/// The bundled simulated demos (four tasks with front and wrist cameras).
pub const BUNDLED_DEMOS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/demos/sim");

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A `volt sim demos` directory to run on (default: the bundled demos).
    #[arg(long, conflicts_with = "generate")]
    pub data: Option<PathBuf>,
    /// Record fresh simulated demos instead (see --tasks, --n, --seed).
    #[arg(long)]
    pub generate: bool,
    /// With --generate: the tasks, comma-separated.
    #[arg(long, default_value = "pick-and-place,push-cup,tower-transfer,plug-insertion")]
    pub tasks: String,
    /// With --generate: demos per task.
    #[arg(long, default_value_t = 2)]
    pub n: usize,
    /// With --generate: the first seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A vLLM server (OpenAI-compatible) for the VOLT labeller; repeat for more. Without one
    /// the VLM lane is left out.
    #[arg(long, value_name = "URL")]
    pub endpoint: Vec<String>,
    /// The model the server serves.
    #[arg(long, default_value = "Qwen/Qwen3-VL-32B-Instruct-FP8")]
    pub model: String,
    /// Add DemoSpeedup's lane: train its proxy, a Normal Speed policy (`cpu` preset, the joints
    /// and the hand pose), for this many steps, export it and label with it (queried every 4th
    /// step). 0: left out. The proxy's entropy means something after a few thousand steps
    /// (training runs at 120–160 samples/s per core here: 3000 steps of 64 take 20–27 min);
    /// fewer only show the steps.
    #[arg(long, default_value_t = 0)]
    pub demospeedup_steps: u64,
    /// Rates of the resampling and the replays.
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: Rates,
    /// Where labels, resampled data, replay reports and report.md go (replaced).
    #[arg(long, default_value = "volt-demo")]
    pub out: PathBuf,
    /// Stop after the report.
    #[arg(long)]
    pub no_serve: bool,
    /// Open the desktop window instead of serving the browser app.
    #[arg(long, conflicts_with = "no_serve")]
    pub desktop: bool,
    #[command(flatten)]
    pub listen: ListenArgs,
}

/// `volt demo`.
pub(crate) fn run(args: &DemoArgs, run: Runner, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let data = if args.generate {
        DemoData::Generate { tasks: args.tasks.clone(), demos_per_task: args.n, first_seed: args.seed }
    } else {
        // The bundled demos as the repository names them when run from its root.
        let bundled = if Path::new("assets/demos/sim/sim.json").is_file() {
            PathBuf::from("assets/demos/sim")
        } else {
            PathBuf::from(BUNDLED_DEMOS)
        };
        DemoData::Dir(args.data.clone().unwrap_or(bundled))
    };
    let spec = DemoSpec {
        data,
        endpoints: args.endpoint.clone(),
        model: args.model.clone(),
        demospeedup_steps: args.demospeedup_steps,
        rates: args.rates,
        out: args.out.clone(),
    };
    let outcome = run_demo(&spec, run, out, err)?;
    if args.no_serve {
        return Ok(0);
    }

    // The editor over the demos, every labelling a lane (the ground truth inside the data
    // folder is found by the catalog), human labels saved under OUT/human.
    let (data, lanes) = (outcome.data, outcome.labellers);
    let human = args.out.join("human");
    let recording = RecordingArgs { rate: None, time: TimeBase::Log, topics: None, camera_role: None };
    if args.desktop {
        let app = AppArgs {
            paths: vec![data.clone()],
            lanes: LaneArgs { labels: lanes.iter().map(|(n, d)| format!("{n}={}", d.display())).collect(), human },
            recording,
        };
        super::app::run(&app)?;
        return Ok(0);
    }
    let dataset = Dataset::open(&data, &recording.read_options()?)?;
    let catalog = Arc::new(Catalog::new(dataset, &data, lanes, human)?);
    volt_serve::server::serve(catalog, &data, &args.listen.listen(), out)?;
    Ok(0)
}
