//! The diffusion policy's arithmetic that the browser and the native runner share: DDIM
//! schedules, normalisers and EMA/learning-rate curves ([`diffusion`]); the asynchronous chunk
//! schedule, EAG gating and chunk smoothing ([`chunk_schedule`]).

pub mod chunk_schedule;
pub mod diffusion;
