//! volt-core: the logic shared by the browser app and the native runner.
//!
//! Pure code only: no files, no threads, no clock (the caller passes creation times in).
//! Everything here builds for `wasm32-unknown-unknown` and its tests also run in a browser.
//!
//! - [`align`]: recorded streams onto the control-rate grid, with the alignment error.
//! - [`agreement`]: how far two labellings of an episode agree.
//! - [`baselines`]: AWE waypoints and the rival labellers.
//! - [`control`]: 20 Hz targets to 1 kHz references within the Franka's limits.
//! - [`timecode`]: `mm:ss.ff` time codes and the time ↔ frame rule.
//! - [`schema`]: segments, labels of one episode, their two JSON forms.
//! - [`normalize`]: validation and repair of a segment list into a gap-free cover.
//! - [`vlm`]: extracting and parsing segment lists from VLM replies.
//! - [`vlm_chunks`]: long demos in overlapping chunks, and merging their labels.
//! - [`vlm_request`]: the chat-completion request for a vLLM server, its cache key, batch lines.
//! - [`resample`]: Demo-D, per-segment rates (VOLT), Action-D, ramps, index maps.
//! - [`episode`]: the in-memory episode and applying an index map to it.
//! - [`step_actions`]: recorded actions of resampled steps (absolute targets, composed deltas).
//! - [`prompts`]: prompt templates and examples, rendering and hashing.
//! - [`robot`]: Franka Panda kinematics and limits.
//! - [`sim`]: the rapier3d simulation of the arm, the tasks, demonstrations and replay.

pub mod agreement;
pub mod align;
pub mod baselines;
pub mod chunk_schedule;
pub mod control;
pub mod diffusion;
pub mod episode;
pub mod normalize;
pub mod prompts;
pub mod resample;
pub mod robot;
pub mod schema;
pub mod sim;
pub mod step_actions;
pub mod timecode;
pub mod vlm;
pub mod vlm_chunks;
pub mod vlm_request;

#[cfg(test)]
mod test_support;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
