//! `volt serve`: the label editor over one dataset, through volt-serve's catalog and server.

use clap::Args;
use std::sync::Arc;

use volt_datasets::Dataset;
use volt_serve::catalog::{labellings_arg, Catalog};
use volt_serve::server::Listen;

use super::dataset::RecordingArgs;
use super::prelude::*;

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// The dataset: MCAP, LeRobot, robomimic or ALOHA.
    pub path: PathBuf,
    #[command(flatten)]
    pub lanes: LaneArgs,
    #[command(flatten)]
    pub listen: ListenArgs,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// The editor's lanes over a dataset.
#[derive(Args, Debug, Clone)]
pub struct LaneArgs {
    /// A labels directory to show as a read-only lane, `DIR` (named after it) or `NAME=DIR`;
    /// repeat for more.
    #[arg(long)]
    pub labels: Vec<String>,
    /// Where human labellings are saved (created if missing; earlier versions go to history/).
    #[arg(long, default_value = "human_labels")]
    pub human: PathBuf,
}

/// Where the editor is served.
#[derive(Args, Debug, Clone)]
pub struct ListenArgs {
    /// The built web app (trunk's output).
    #[arg(long, default_value = "dist")]
    pub web: PathBuf,
    /// The address to bind; 127.0.0.1 keeps the server to this machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The port (0: any free one, printed at start).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
}

impl ListenArgs {
    pub(crate) fn listen(&self) -> Listen {
        Listen { web: self.web.clone(), host: self.host.clone(), port: self.port }
    }
}

/// `volt serve`.
pub(crate) fn run(args: &ServeArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let catalog =
        Arc::new(Catalog::new(dataset, &args.path, labellings_arg(&args.lanes.labels)?, args.lanes.human.clone())?);
    volt_serve::server::serve(catalog, &args.path, &args.listen.listen(), out)?;
    Ok(0)
}
