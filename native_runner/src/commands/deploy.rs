//! `volt deploy`: its arguments, as the spec of volt-policy's
//! [`deploy_run`](volt_policy::deploy_run).

use clap::Args;

use super::prelude::*;
use volt_policy::deploy::ActionDStart;
use volt_policy::deploy_run::{self, DeployEnd, DeploySpec};
use volt_policy::record::RecordWhich;
use volt_policy::robots::FakeArmConfig;

#[derive(Args, Debug)]
pub struct DeployArgs {
    /// The exported policy (volt export RUN --onnx FILE).
    #[arg(long)]
    pub policy: PathBuf,
    /// sim (the rapier Franka in --task's scene), fake (a fake arm) or franka://IP.
    #[arg(long, default_value = "sim")]
    pub robot: String,
    /// The simulated task (default: the policy's, from its training demos).
    #[arg(long)]
    pub task: Option<String>,
    /// Seeds of the simulated scenes: one rollout each, e.g. 0..20 or 3,5,8.
    #[arg(long, default_value = "0")]
    pub seeds: String,
    /// Periods (20 Hz) before a rollout is stopped.
    #[arg(long, default_value_t = 1200)]
    pub max_steps: usize,
    /// Actions of each chunk executed (default: the policy's action horizon).
    #[arg(long)]
    pub executed_steps: Option<usize>,
    /// Request the next chunk this many periods before the running one ends (the inference
    /// time it hides; SAIL's 4 + 8 is --executed-steps 12 --request-lead 4).
    #[arg(long, default_value_t = 4)]
    pub request_lead: usize,
    /// With the simulated arm: the periods a chunk takes to arrive (the world waits for it).
    /// Default: this policy's measured chunk latency on this machine at the 20 Hz clock,
    /// rounded up (at least 1; a few chunks timed before the first rollout, with EAG's two
    /// passes where the run guides).
    #[arg(long)]
    pub inference_delay_steps: Option<usize>,
    /// EAG's guidance weight towards the previous chunk's next actions.
    #[arg(long, default_value_t = 0.5)]
    pub guidance: f32,
    /// No conditioning on the previous chunk.
    #[arg(long)]
    pub no_eag: bool,
    /// Action-D: execute every N-th action of each chunk (unguided: EAG needs the previous chunk's
    /// actions at the policy's own rate).
    #[arg(long, default_value_t = 1)]
    pub action_d: usize,
    /// Where Action-D's grid starts: window (every N-th from the window's first, past action)
    /// or current (a_1, a_{1+N}, … from the observation step's action, as the paper writes).
    #[arg(long, value_enum, default_value = "window")]
    pub action_d_start: ActionDStart,
    /// Cross-fade over this many periods from the replaced chunk's actions to the new one's
    /// (0: switch at once).
    #[arg(long, default_value_t = 0)]
    pub blend_steps: usize,
    /// Smooth each chunk's joint targets along time: a local linear fit with Gaussian weights
    /// of this width in periods (0: as sampled).
    #[arg(long, default_value_t = 0.0)]
    pub smooth_sigma: f64,
    /// A Cartesian policy's inverse kinematics: the damping (m) of its damped least-squares
    /// steps from the previous target (at most 20 per period). Near a singularity a larger
    /// value moves the joints less and leaves the hand a little short of its target.
    #[arg(long, default_value_t = volt_policy::deploy::DEFAULT_IK_DAMPING_M)]
    pub ik_damping: f64,
    /// The hand's command: binary (grasp below 35 % of the way from the training actions'
    /// narrowest to widest width, open above 65 %, else keep the last command) or continuous
    /// (the predicted width as the target).
    #[arg(long, default_value = "binary", value_parser = ["binary", "continuous"])]
    pub gripper: String,
    /// Stop when a joint lags its target by more than this (rad).
    #[arg(long, default_value_t = 0.5)]
    pub tracking_stop_rad: f64,
    /// Stop after this many periods without a fresh chunk (0: hold and wait).
    #[arg(long, default_value_t = 0)]
    pub watchdog_stop: usize,
    /// The fake arm: latency per period (ms), jitter (ms), probability a command is lost.
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// The fake arm: joint 1 blocks after N periods / the link fails after N periods.
    #[arg(long)]
    pub stuck_after: Option<usize>,
    #[arg(long)]
    pub unreachable_after: Option<usize>,
    /// libonnxruntime.so (default: $ORT_DYLIB_PATH, else .tools/onnxruntime/ of the checkout).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// ONNX Runtime's intra-op threads (default: every core).
    #[arg(long)]
    pub inference_threads: Option<usize>,
    /// Write every period's measured state and sent target as CSV (one row per period, all
    /// rollouts, with their seed).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Write each simulated rollout into DIR as an MCAP recording (states, targets, the front
    /// and wrist cameras, each chunk's arrival and whether EAG guided it, the outcome) beside
    /// the scripted demo of the same scene; `volt serve DIR` or `volt app DIR` opens them.
    /// DIR is replaced when the run ends.
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// With --record: only the rollouts that failed.
    #[arg(long, requires = "record")]
    pub record_failed_only: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

impl DeployArgs {
    /// The arguments as volt-policy's spec of a deployment.
    fn spec(&self) -> DeploySpec {
        DeploySpec {
            policy: self.policy.clone(),
            robot: self.robot.clone(),
            task: self.task.clone(),
            seeds: self.seeds.clone(),
            max_steps: self.max_steps,
            executed_steps: self.executed_steps,
            request_lead_steps: self.request_lead,
            inference_delay_steps: self.inference_delay_steps,
            guidance_weight: self.guidance,
            eag: !self.no_eag,
            action_d: self.action_d,
            action_d_start: self.action_d_start,
            blend_steps: self.blend_steps,
            smooth_sigma_steps: self.smooth_sigma,
            ik_damping_m: self.ik_damping,
            continuous_gripper: self.gripper == "continuous",
            tracking_stop_rad: self.tracking_stop_rad,
            watchdog_stop_steps: self.watchdog_stop,
            fake_arm: FakeArmConfig {
                latency_ms: self.latency_ms,
                jitter_ms: self.jitter_ms,
                drop_probability: self.drop,
                stuck_after: self.stuck_after,
                unreachable_after: self.unreachable_after,
                ..Default::default()
            },
            onnxruntime: self.onnxruntime.clone(),
            inference_threads: self.inference_threads,
            trace: self.trace.clone(),
            record: self.record.clone(),
            record_which: if self.record_failed_only { RecordWhich::Failures } else { RecordWhich::All },
            json: self.json,
        }
    }
}

pub(crate) fn run(args: &DeployArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    Ok(match deploy_run::run(&args.spec(), out)? {
        DeployEnd::Completed => 0,
        // A safety stop is an outcome the caller must see.
        DeployEnd::SafetyStop => 3,
    })
}
