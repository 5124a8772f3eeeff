//! Labels: the segments of one episode and their JSON forms ([`schema`]), `mm:ss.ff` time
//! codes and the time ↔ frame rule ([`timecode`]), validation and repair into a gap-free
//! cover ([`normalize`]; a label file is read through it, `read.rs`), how far two labellings agree ([`agreement`]), and the
//! text timeline of one ([`timeline`]).

pub mod agreement;
pub mod normalize;
mod read;
pub mod schema;
pub mod timecode;
pub mod timeline;
