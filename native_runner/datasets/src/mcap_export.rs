//! Writing episodes that did not come from MCAP (LeRobot datasets) as a ROS 2 MCAP file:
//! `/joint_states` (the state), `/joint_command` (the recorded action, when there is one),
//! `/<camera>/image_raw/compressed` (JPEG), and VOLT's own `/volt/action`, `/volt/segments`
//! and `/volt/episode_start`, the same as an MCAP → MCAP resample writes.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use mcap::records::Metadata;
use volt_core::episode::{Episode, Series};
use volt_core::labels::schema::Labels;

use super::cdr::{CompressedImage, JointState, Time, COMPRESSED_IMAGE_MSG, JOINT_STATE_MSG};
use super::mcap_write::{volt_channels, Sequenced};
use super::messages::segment_event;
use super::topics::ACTION_TOPIC;
use crate::DatasetError;

/// One episode to write, with its cameras' frames as JPEG (one per step, in camera order),
/// and its labels as `/volt/segments` events when it has them.
pub struct ExportEpisode {
    pub episode: Episode,
    pub labels: Option<Labels>,
    pub jpegs: Vec<Vec<Vec<u8>>>,
}

/// Where the episodes start: 2026-01-01, one second apart.
const START_NS: u64 = 1_767_225_600_000_000_000;
const GAP_NS: u64 = 1_000_000_000;

fn joint_message(series: &Series, row: usize, stamp_ns: u64) -> Vec<u8> {
    JointState {
        stamp: Time::from_ns(stamp_ns),
        frame_id: String::new(),
        name: series.names.clone(),
        position: series.row(row).to_vec(),
        velocity: vec![],
        effort: vec![],
    }
    .encode()
}

/// Writes the episodes (in order, each after the previous) to `path`.
pub fn write(
    path: &Path,
    episodes: impl Iterator<Item = Result<ExportEpisode, DatasetError>>,
    cameras: &[String],
    compression: Option<mcap::Compression>,
    several: bool,
    metadata: BTreeMap<String, String>,
) -> Result<u64, DatasetError> {
    let fail = |e: mcap::McapError| DatasetError::file(path, format!("cannot write: {e}"));
    let file = std::fs::File::create(path).map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2")
        .library(concat!("volt-rs ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(fail)?;
    let js = writer.add_schema("sensor_msgs/msg/JointState", "ros2msg", JOINT_STATE_MSG.as_bytes()).map_err(fail)?;
    let img = writer
        .add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", COMPRESSED_IMAGE_MSG.as_bytes())
        .map_err(fail)?;
    let none = BTreeMap::new();
    let state_ch = writer.add_channel(js, "/joint_states", "cdr", &none).map_err(fail)?;
    let command_ch = writer.add_channel(js, "/joint_command", "cdr", &none).map_err(fail)?;
    let action_ch = writer.add_channel(js, ACTION_TOPIC, "cdr", &none).map_err(fail)?;
    let camera_ch: Vec<u16> = cameras
        .iter()
        .map(|c| writer.add_channel(img, &format!("/{c}/image_raw/compressed"), "cdr", &none))
        .collect::<Result<_, _>>()
        .map_err(fail)?;
    let (segments_ch, marker_ch) = volt_channels(&mut writer, true, several).map_err(fail)?;
    let segments_ch = segments_ch.expect("asked for");
    let mut sequenced = Sequenced::default();
    let mut put = |writer: &mut mcap::Writer<_>, channel: u16, at: u64, data: &[u8]| -> Result<(), DatasetError> {
        sequenced.write(writer, channel, at, data).map_err(fail)
    };
    let mut start = START_NS;
    for export in episodes {
        let export = export?;
        let e = &export.episode;
        let stamp = |i: usize| start + (i as f64 * 1e9 / e.fps).round() as u64;
        if let Some(marker) = marker_ch {
            put(&mut writer, marker, start, b"{}")?;
        }
        let mut events: Vec<(u64, Vec<u8>)> = export
            .labels
            .iter()
            .flat_map(|labels| labels.segments.iter())
            .map(|segment| {
                let at = stamp(segment.start_frame as usize);
                let duration = stamp(segment.end_frame as usize + 1) - at;
                (at, segment_event(&e.id, segment, at, duration))
            })
            .collect();
        events.reverse();
        for i in 0..e.frame_count() {
            let t = stamp(i);
            while events.last().is_some_and(|(at, _)| *at <= t) {
                let (at, data) = events.pop().unwrap();
                put(&mut writer, segments_ch, at, &data)?;
            }
            put(&mut writer, state_ch, t, &joint_message(&e.state, i, t))?;
            if let Some(commanded) = &e.commanded {
                put(&mut writer, command_ch, t, &joint_message(commanded, i, t))?;
            }
            if let Some(action) = &e.action {
                put(&mut writer, action_ch, t, &joint_message(action, i, t))?;
            }
            for (c, &channel) in camera_ch.iter().enumerate() {
                let image = CompressedImage {
                    stamp: Time::from_ns(t),
                    frame_id: cameras[c].clone(),
                    format: "jpeg".into(),
                    data: export.jpegs[c][i].clone(),
                };
                put(&mut writer, channel, t, &image.encode())?;
            }
        }
        start = stamp(e.frame_count()) + GAP_NS;
    }
    writer.write_metadata(&Metadata { name: "volt".into(), metadata }).map_err(fail)?;
    writer.finish().map_err(fail)?;
    writer.into_inner().flush().map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    Ok(std::fs::metadata(path).map(|m| m.len()).unwrap_or(0))
}
