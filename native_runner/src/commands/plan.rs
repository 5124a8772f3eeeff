//! `volt plan`: the resampling plan of a labelling, as JSON.

use super::labels::load_input;
use super::labels::InputArgs;
use super::prelude::*;
use clap::Args;

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The labelling to plan from (label file, or raw reply with --fps and --frames).
    #[arg(long)]
    pub labels: PathBuf,
    /// Downsampling rate per kind, e.g. speed-up=4,maintain-speed=2 (×1 keeps every frame).
    #[arg(long, default_value = "speed-up=4,maintain-speed=2")]
    pub rates: Rates,
    /// Steps over which the rate changes at a boundary (e.g. 1 gives 4→3→2).
    #[arg(long, default_value_t = 0)]
    pub ramp: usize,
    /// Also print every version's source positions.
    #[arg(long)]
    pub index_map: bool,
    #[command(flatten)]
    pub input: InputArgs,
}

/// `volt plan`.
pub(crate) fn run(args: &PlanArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let rates = args.rates;
    let (loaded, _) = load_input(&args.labels, &args.input)?;
    print_warnings(err, &args.labels, &loaded.warnings);
    let map = plan(&loaded.labels, rates, args.ramp).map_err(|e| CliError::file(&args.labels, e))?;
    let mut report =
        serde_json::to_value(summarize(&loaded.labels, rates, args.ramp, &map)).expect("summary serialises");
    if args.index_map {
        report["index_map"] = serde_json::to_value(&map).expect("index map serialises");
    }
    let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("report serialises"));
    Ok(0)
}
