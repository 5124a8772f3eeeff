//! `volt bench policies`: the paper's comparison, run by volt-bench over its parsed flags.

use clap::Args;
use volt_bench::BenchSpec;
use volt_core::sim::tasks::TaskKind;

use super::prelude::*;

#[derive(Args, Debug)]
pub struct BenchPoliciesArgs {
    /// Simulated tasks, comma-separated (push-cup first: the task where the cpu preset's Normal
    /// Speed policy succeeds often enough for the comparison to mean something).
    #[arg(long, default_value = "push-cup,pick-and-place")]
    pub tasks: String,
    /// cpu (2 cores), mid (the cpu preset's training at 4 layers of width 192) or paper (a GPU).
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// Demos recorded per task.
    #[arg(long, default_value_t = 100)]
    pub demos: usize,
    /// Training seeds per row.
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Seeded rollouts per trained policy.
    #[arg(long, default_value_t = 20)]
    pub rollouts: usize,
    /// Optimiser steps per policy (default with cpu and mid: what each task's Normal Speed policy of 100
    /// demos needed to pass 70 % here — 12000 for pick-and-place, which also learns Cartesian
    /// targets, and tower-transfer, 6000 for the others; with paper: the preset's epochs).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Periods (20 Hz) before a rollout is stopped. Default: each task's own, about twice its
    /// demos (900, 45 s; table-sorting 3600, 180 s).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// `volt deploy --smooth-sigma` for every row's rollouts (the default lifted a cpu-preset
    /// pick-and-place policy from 0 to 4 of 20 successes); rollouts at another value are kept
    /// in their own files. Several values, comma-separated (e.g. 1,2,4,6): each policy first
    /// runs every one on the validation scenes (`--validation-rollouts`, none of them an
    /// evaluation scene) and is evaluated at the one that succeeded most often there (then the
    /// fastest, then the first listed).
    #[arg(long, value_delimiter = ',', default_value = "2")]
    pub smooth_sigma: Vec<f64>,
    /// `volt deploy --guidance` (EAG's weight) for every row's rollouts. Several values,
    /// comma-separated: each policy runs every weight with every width on the validation scenes
    /// and is evaluated at the pair that succeeded most often there (then the fastest, then the
    /// first listed). The default compares 0.5 with 0: the weight that works differs by task
    /// and policy (docs/results/ablations.md).
    #[arg(long, value_delimiter = ',', default_value = "0.5,0")]
    pub guidance: Vec<f64>,
    /// Seeded validation scenes per policy and execution (width, weight) when --smooth-sigma or
    /// --guidance lists several.
    #[arg(long, default_value_t = 10)]
    pub validation_rollouts: usize,
    /// `volt deploy --blend-steps` for every row's rollouts.
    #[arg(long, default_value_t = 3)]
    pub blend_steps: usize,
    /// A vLLM endpoint: adds the VLM's labels as a row.
    #[arg(long)]
    pub endpoint: Option<String>,
    #[arg(long)]
    pub model: Option<String>,
    /// The output directory (demos, labels, runs, report.md, report.json, one PNG per task);
    /// what it already holds is reused: demos in <task>/demos (your own `volt sim demos`
    /// recording works), finished runs in <task>/runs.
    #[arg(long, default_value = "bench-policies")]
    pub out: PathBuf,
    /// Policies trained (then evaluated) at once, as child processes of about one core each.
    /// Default: the cores.
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    pub jobs: usize,
    /// The rows to train and report, comma-separated, of: normal, demo-d2, demo-d4, sail, vlm
    /// (with --endpoint), gt, volt-x2, volt-x4 (the ground truth, only speed-up downsampled),
    /// xlarge, tuned (the ground truth at rates chosen in closed loop on validation scenes),
    /// demospeedup, action-d2, action-d4, action-d2-a1, action-d4-a1 (Action-D from a_1, as the
    /// paper writes it) (default: all). Normal Speed is always in: the other rows are
    /// compared with it, Action-D runs it and DemoSpeedup's proxy is it.
    #[arg(long)]
    pub rows: Option<String>,
    /// libonnxruntime.so for the rollouts and DemoSpeedup's proxy (default: $ORT_DYLIB_PATH, else
    /// .tools/onnxruntime/ of the checkout); looked for before anything is trained.
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// The burn device every policy trains on: cpu (flex), wgpu or cuda (a volt built with
    /// `--features wgpu|cuda`; checked before anything is trained).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// The committed results: one JSON cell per task, row and training seed. A cell already
    /// there at this run's configuration is not trained or rolled out again.
    #[arg(long, default_value = volt_bench::cells::DEFAULT_CELLS_DIR)]
    pub cells: PathBuf,
    /// Render the report (tables, figures) from the cells alone: nothing is trained or run;
    /// missing cells and cells of another configuration are marked.
    #[arg(long)]
    pub report: bool,
}

/// `volt bench policies`; `run` is the dispatcher its in-process steps go through.
pub(crate) fn policies(
    args: &BenchPoliciesArgs,
    run: volt_bench::steps::Runner,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, CliError> {
    let tasks: Vec<TaskKind> = args
        .tasks
        .split(',')
        .map(|t| t.trim().parse().map_err(|e| CliError::usage(format!("--tasks: {e}"))))
        .collect::<Result<_, _>>()?;
    let spec = BenchSpec {
        tasks,
        preset: args.preset.clone(),
        demos: args.demos,
        seeds: args.seeds,
        rollouts: args.rollouts,
        steps: args.steps,
        max_steps: args.max_steps,
        smooth_sigma: args.smooth_sigma.clone(),
        guidance: args.guidance.clone(),
        validation_rollouts: args.validation_rollouts,
        blend_steps: args.blend_steps,
        endpoint: args.endpoint.clone(),
        model: args.model.clone(),
        out: args.out.clone(),
        jobs: args.jobs,
        rows: args.rows.clone(),
        onnxruntime: args.onnxruntime.clone(),
        device: args.device.clone(),
        cells: args.cells.clone(),
        report_only: args.report,
    };
    volt_bench::policies::run(&spec, run, out, err)?;
    Ok(0)
}
