//! `volt waypoints`: AWE waypoints of a trajectory file.

use super::prelude::*;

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
