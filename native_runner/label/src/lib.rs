//! Labelling every episode of a dataset (`volt label`): the VLM run ([`vlm`]: live against
//! vLLM servers, or through offline batch files) and the baselines ([`baselines`]: SAIL,
//! DemoSpeedup with its proxy policy, uniform, all-maintain), each writing one
//! `<episode id>.labels.json` per episode and a report. Also the VLM's prompt as it would be
//! sent ([`prompts`]) and in-context examples made from labelled episodes ([`examples`]).

pub mod baselines;
mod error;
pub mod examples;
pub mod prompts;
mod proxy;
mod report;
pub mod vlm;

use std::path::PathBuf;

pub use error::LabelError;
pub use proxy::ProxySettings;

/// Where a labelling run reads and writes.
#[derive(Clone, Debug)]
pub struct LabelSpec {
    /// The dataset, as it is named in errors and the report.
    pub dataset: PathBuf,
    /// The labels directory.
    pub out_dir: PathBuf,
    /// Replace an existing labels directory (the runs that write it whole).
    pub force: bool,
}

/// The rate video frames are sent at must be a rate.
pub fn check_video_fps(fps: f64) -> Result<(), LabelError> {
    if fps.is_finite() && fps > 0.0 {
        Ok(())
    } else {
        Err(LabelError::invalid("--fps must be a positive frame rate, e.g. 2"))
    }
}
