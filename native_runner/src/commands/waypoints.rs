//! `volt waypoints`: AWE waypoints of a trajectory file.

use super::prelude::*;
use clap::Args;

/// Which AWE algorithm to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaypointMode {
    /// robot-awe's dynamic programme exactly as its `dp_waypoint_selection` computes it
    /// (what SAIL uses), quirks included.
    Reference,
    /// The true minimum number of waypoints within the threshold (dynamic programming).
    Exact,
    /// Add the frame of largest error until every frame is within the threshold.
    Greedy,
}

#[derive(Args, Debug)]
pub struct WaypointsArgs {
    /// The trajectory, one row per frame (.csv, .npy or .json).
    #[arg(long)]
    pub input: PathBuf,
    /// Largest reconstruction error allowed (e.g. 0.005 for end-effector poses).
    #[arg(long)]
    pub threshold: f64,
    #[arg(long, value_enum, default_value = "exact")]
    pub mode: WaypointMode,
    /// Error on the whole row (e.g. joints and gripper); without it rows are
    /// [x, y, z, qx, qy, qz, qw] and rotation error counts too.
    #[arg(long)]
    pub pos_only: bool,
    /// A column (from 0) holding the gripper state: every change forces a waypoint (the frame
    /// before it). It is taken out of the rows in the geometric mode and kept in them with
    /// --pos-only, where the reference mode, like robot-awe, forces nothing.
    #[arg(long, value_name = "K")]
    pub gripper_column: Option<usize>,
}

/// `volt waypoints`.
pub(crate) fn run(args: &WaypointsArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    use volt_core::baselines::awe::{extract, AweOptions, Metric, Mode, Trajectory};
    let table = volt_datasets::matrix_input::read_matrix(&args.input)?;
    let (rows, gripper) = match args.gripper_column {
        Some(k) if k >= table.width => {
            return Err(CliError::file(
                &args.input,
                format!("has {} columns; --gripper-column {k} is past them", table.width),
            ))
        }
        Some(k) if !args.pos_only => {
            let (rest, column) = table.split_column(k);
            (rest, Some(column))
        }
        Some(k) => {
            let column = table.split_column(k).1;
            (table, Some(column))
        }
        None => (table, None),
    };
    let options = AweOptions {
        threshold: args.threshold,
        metric: if args.pos_only { Metric::PosOnly } else { Metric::Geometric },
        gripper,
    };
    let mode = match args.mode {
        WaypointMode::Reference => Mode::Reference,
        WaypointMode::Exact => Mode::Exact,
        WaypointMode::Greedy => Mode::Greedy,
    };
    let trajectory = Trajectory { width: rows.width, data: &rows.data };
    let waypoints = extract(&trajectory, &options, mode).map_err(|e| CliError::file(&args.input, e))?;
    let report = json!({"waypoints": waypoints.indices, "max_error": waypoints.max_error, "frames": rows.rows()});
    let _ = writeln!(out, "{report}");
    Ok(0)
}
