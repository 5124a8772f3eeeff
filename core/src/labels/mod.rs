//! Labels: the segments of one episode and their JSON forms ([`schema`]), `mm:ss.ff` time
//! codes and the time ↔ frame rule ([`timecode`]), validation and repair into a gap-free
//! cover ([`normalize`]; a label file is read through it, `read.rs`), and how far two labellings agree ([`agreement`]).

pub mod agreement;
pub mod normalize;
mod read;
pub mod schema;
pub mod timecode;
