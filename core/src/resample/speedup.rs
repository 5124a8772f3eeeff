//! How a demo is sped up (as recorded, Demo-D, or VOLT by its labels) and the index map that
//! speed-up gives an episode of so many frames: what replay, training and the editor share.

use crate::labels::schema::Labels;
use crate::resample::{demo_d, plan, IndexMap, Rates, ResampleError};

/// How a demo is sped up.
#[derive(Clone, Debug, PartialEq)]
pub enum Speedup<'a> {
    /// Every step, as recorded.
    Original,
    /// Demo-D: every n-th step everywhere.
    Uniform(usize),
    /// VOLT: per-kind rates from labels, with a ramp of this many steps at rate changes.
    Labels(&'a Labels, Rates, usize),
}

impl Speedup<'_> {
    /// The index map of this speed-up over an episode of `frames` frames at `fps`.
    pub fn index_map(&self, frames: u64, fps: f64) -> Result<IndexMap, ResampleError> {
        match self {
            Speedup::Original => demo_d(frames, 1, fps),
            Speedup::Uniform(n) => demo_d(frames, *n, fps),
            Speedup::Labels(labels, rates, ramp_steps) => {
                if labels.frame_count != frames {
                    return Err(ResampleError::LabelsMismatch {
                        episode_id: labels.episode_id.clone(),
                        labelled_frames: labels.frame_count,
                        frames,
                    });
                }
                plan(labels, *rates, *ramp_steps)
            }
        }
    }
}
