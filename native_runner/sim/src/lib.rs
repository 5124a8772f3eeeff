//! The simulated tabletop in batches (`volt sim`), on native threads:
//!
//! - [`demos`]: demos recorded into MCAP files or a LeRobot dataset, cameras rendered offscreen.
//! - [`replay`]: demo directories replayed as recorded, Demo-D or by labels; per-segment
//!   rates tuned.
//! - [`calibrate`]: the calibration table over many seeds.
//!
//! The physics, the demonstrator and the tasks are `volt_core::sim` (shared with the browser).

pub mod calibrate;
pub mod demos;
mod error;
mod jobs;
pub mod replay;

pub use error::SimError;
