//! volt-core: the logic shared by the browser app and the native runner.
//!
//! Pure code only: no files, no threads, no clock (the caller passes creation times in).
//! Everything here builds for `wasm32-unknown-unknown` and its tests also run in a browser.
//!
//! - [`labels`]: segments and label files, time codes, validation and repair, agreement.
//! - [`episode`]: the in-memory episode, applying an index map to it, recorded streams aligned
//!   onto the control-rate grid.
//! - [`resample`]: Demo-D, per-segment rates (VOLT), Action-D, ramps, index maps; the actions
//!   of resampled steps.
//! - [`vlm`]: the VLM labeller's prompts, requests, chunks and reply parsing.
//! - [`baselines`]: AWE waypoints and the rival labellers (SAIL, DemoSpeedup).
//! - [`robot`]: Franka Panda kinematics and limits; 20 Hz targets to 1 kHz references.
//! - [`policy_math`]: DDIM, normalisers, the asynchronous chunk schedule.
//! - [`sim`]: the rapier3d simulation of the arm, the tasks, demonstrations and replay.

pub mod baselines;
pub mod episode;
pub mod labels;
pub mod policy_math;
pub mod resample;
pub mod robot;
pub mod sim;
pub mod vlm;

#[cfg(test)]
mod test_support;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
