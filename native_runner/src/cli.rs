//! The `volt` command line: the commands (clap; each command's arguments live beside it in
//! `crate::commands`) and the dispatch to them.
//!
//! Exit status: 0 success; 1 a check or batch found problems (`labels check` repairs to make,
//! `label` episodes that failed, `export --check` over its tolerance, `sim calibrate` failures);
//! 2 bad input or usage (one line on stderr naming the file and the problem; nothing written);
//! 3 `deploy` on the fake or real arm ended in a safety stop.

use std::io::Write;

use clap::{Parser, Subcommand};

use crate::commands::app::AppArgs;
use crate::commands::bench::BenchInferenceArgs;
use crate::commands::bench_policies::BenchPoliciesArgs;
use crate::commands::dataset::{FramesArgs, InfoArgs};
use crate::commands::demo::DemoArgs;
use crate::commands::deploy::DeployArgs;
use crate::commands::label::LabelArgs;
use crate::commands::labels::{CheckArgs, CompareArgs, ShowArgs};
use crate::commands::plan::PlanArgs;
use crate::commands::prompt::{ExamplesArgs, PromptArgs};
use crate::commands::resample::ResampleArgs;
use crate::commands::serve::ServeArgs;
use crate::commands::sim::{SimCalibrateArgs, SimDemosArgs, SimReplayArgs, SimTuneArgs};
use crate::commands::train::{ExportArgs, TrainArgs};
use crate::commands::waypoints::WaypointsArgs;
use crate::commands::{dataset, label, labels, plan, prompt, resample, serve, sim, waypoints};

#[derive(Parser, Debug)]
#[command(name = "volt", version, about = "VOLT: faster-than-demonstration robot policies from speed-labelled demos")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check, repair and show label files and raw VLM replies.
    #[command(subcommand)]
    Labels(LabelsCommand),
    /// Print the resampling plan of a labelling as JSON: versions, durations, speed-up.
    Plan(PlanArgs),
    /// Render the VLM prompt for a task, as it would be sent, with its hash.
    Prompt(PromptArgs),
    /// Make in-context examples for the VLM from labelled episodes (task, video, answer), laid
    /// out like prompts/examples/ for --prompts DIR.
    Examples(ExamplesArgs),
    /// AWE waypoints of a trajectory, printed as JSON {"waypoints": [...], "max_error": e}.
    Waypoints(WaypointsArgs),
    /// The main job on the bundled simulated demos: label them (SAIL, and the VLM with
    /// --endpoint), compare with the ground truth, resample, replay in physics, write a report,
    /// then serve the label editor.
    Demo(DemoArgs),
    /// Open the label editor in a desktop window on a dataset or label files.
    App(AppArgs),
    /// Episodes, frames, rate, cameras and topics of a dataset (MCAP file or directory).
    Info(InfoArgs),
    /// Write the dataset resampled by its labels: speed-up segments downsampled harder.
    Resample(ResampleArgs),
    /// Export one camera of one episode as JPEG frames at a chosen rate (what the VLM sees).
    Frames(FramesArgs),
    /// Label every episode of a dataset: with the VLM (volt) or a baseline (SAIL, DemoSpeedup,
    /// uniform, all-maintain); one <episode id>.labels.json per episode.
    Label(Box<LabelArgs>),
    /// The simulated Franka tabletop (rapier): record human-paced demos of the paper's tasks,
    /// replay them sped up in physics, tune per-segment rates, check the calibration.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Serve the label editor (the built web app) and an API over a dataset and its labellings.
    Serve(ServeArgs),
    /// Train the diffusion policy on a dataset (optionally resampled on the fly by labels or
    /// uniformly): checkpoints, loss curve, the EMA model in RUN/model.bpk.
    Train(Box<TrainArgs>),
    /// Export a trained run's denoising network to ONNX (the DDIM loop stays in Rust).
    Export(ExportArgs),
    /// Run an exported policy on an arm: the simulated Franka in a task's scene, the fake arm,
    /// or the real Franka (franka://IP).
    Deploy(Box<DeployArgs>),
    /// Benchmarks: the policy's inference, training and control-loop figures.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Chunk latency through ONNX Runtime and burn for the paper's model, training throughput
    /// of both presets, and the 1 kHz control tick.
    Inference(BenchInferenceArgs),
    /// The paper's comparison in simulation: policies trained on Normal Speed, Demo-D, each
    /// labelling and VOLT xLarge, Action-D at execution time; success, completion time, ANOVA.
    Policies(Box<BenchPoliciesArgs>),
}

#[derive(Subcommand, Debug)]
pub enum SimCommand {
    /// Record scripted human-paced demonstrations: one ROS 2 MCAP file per episode, their
    /// ground-truth labels in ground_truth/, and sim.json (task, seed, object layout).
    Demos(SimDemosArgs),
    /// Replay the demos of a `volt sim demos` directory in physics, as recorded or sped up.
    Replay(SimReplayArgs),
    /// Choose per segment the largest rate that still succeeds in replay within the Franka's
    /// limits.
    TuneRates(SimTuneArgs),
    /// Success rates per task at ×1, uniform Demo-D and ground-truth labels, over many seeds.
    Calibrate(SimCalibrateArgs),
}

#[derive(Subcommand, Debug)]
pub enum LabelsCommand {
    /// Validate a label file or a raw VLM reply; print every repair. Exit 0 if it is clean,
    /// 1 if it needs repairs (see --fix), 2 if it cannot be used.
    Check(CheckArgs),
    /// Print a text timeline of the segments.
    Show(ShowArgs),
    /// Agreement of two labellings (files, or labels directories matched by episode id):
    /// frame accuracy, IoU per kind, boundary distance, switches.
    Compare(CompareArgs),
}

/// Runs the command line with `args` (including the program name), writing to the given
/// streams; returns the exit status.
pub fn run(args: Vec<String>, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = if e.use_stderr() { write!(err, "{e}") } else { write!(out, "{e}") };
            return code;
        }
    };
    let result = match cli.command {
        Command::Labels(LabelsCommand::Check(args)) => labels::check(&args, out, err),
        Command::Labels(LabelsCommand::Show(args)) => labels::show(&args, out, err),
        Command::Labels(LabelsCommand::Compare(args)) => labels::compare(&args, out, err),
        Command::Plan(args) => plan::run(&args, out, err),
        Command::Prompt(args) => prompt::run(&args, out, err),
        Command::Examples(args) => prompt::examples(&args, out),
        Command::Waypoints(args) => waypoints::run(&args, out),
        Command::Demo(args) => crate::commands::demo::run(&args, run, out, err),
        Command::App(args) => crate::commands::app::run(&args).map(|()| 0),
        Command::Info(args) => dataset::info(&args, out),
        Command::Resample(args) => resample::run(&args, out, err),
        Command::Frames(args) => dataset::frames(&args, out),
        Command::Label(args) => label::run(&args, out, err),
        Command::Sim(SimCommand::Demos(args)) => sim::demos(&args, out, err),
        Command::Sim(SimCommand::Replay(args)) => sim::replay(&args, out, err),
        Command::Sim(SimCommand::TuneRates(args)) => sim::tune_rates(&args, out, err),
        Command::Sim(SimCommand::Calibrate(args)) => sim::calibrate(&args, out, err),
        Command::Serve(args) => serve::run(&args, out),
        Command::Train(args) => crate::commands::train::train(&args, out, err),
        Command::Export(args) => crate::commands::train::export(&args, out),
        Command::Deploy(args) => crate::commands::deploy::run(&args, out),
        Command::Bench(BenchCommand::Inference(args)) => crate::commands::bench::inference(&args, out),
        Command::Bench(BenchCommand::Policies(args)) => crate::commands::bench_policies::policies(&args, run, out, err),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            2
        }
    }
}
