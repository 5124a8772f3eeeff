//! `volt bench inference`: its arguments, as the spec of volt-policy's
//! [`inference_bench`](volt_policy::inference_bench).

use clap::Args;

use super::prelude::*;
use volt_policy::inference_bench::{self, InferenceBenchSpec};

#[derive(Args, Debug)]
pub struct BenchInferenceArgs {
    /// Chunks timed per model (burn runs a quarter as many).
    #[arg(long, default_value_t = 40)]
    pub chunks: usize,
    /// ONNX Runtime intra-op threads (default: every core, as `volt deploy`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Training steps timed per preset.
    #[arg(long, default_value_t = 5)]
    pub train_steps: usize,
    /// Control ticks timed.
    #[arg(long, default_value_t = 200_000)]
    pub ticks: usize,
    /// Also write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

pub(crate) fn inference(args: &BenchInferenceArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let spec = InferenceBenchSpec {
        chunks: args.chunks,
        threads: args.threads,
        train_steps: args.train_steps,
        ticks: args.ticks,
        json: args.json.clone(),
        onnxruntime: args.onnxruntime.clone(),
    };
    inference_bench::run(&spec, out)?;
    Ok(0)
}
