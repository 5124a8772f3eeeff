//! Writing resampled episodes back to MCAP, with the input's schemas and compression.
//!
//! Joint states, commands and VOLT's own topics are encoded from the resampled episode;
//! images are copied from the input, byte for byte apart from their header stamp. The input is
//! streamed once per version offset (all episodes of a version in one pass), so memory stays
//! bounded on large files.
//!
//! Besides the input's topics the output holds `/volt/action` (the training action of each
//! step: the state at the next kept step), `/volt/segments` (one `foxglove.Event` per label
//! segment, for Foxglove and Rerun), `/volt/episode_start` when it holds several episodes, and
//! a `volt` metadata record saying all this.

use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata};
use volt_core::episode::Episode;
use volt_core::labels::schema::Labels;
use volt_core::labels::timecode::nearest_frame;

use super::mcap_read::{messages, parse_frame_ref, JointPart, McapEpisode, McapRecording};
use super::messages::{segment_event, Codec, JointSample, EVENT_SCHEMA};
use super::topics::{ACTION_TOPIC, MARKER_TOPIC, SEGMENTS_TOPIC};
use crate::DatasetError;

/// Output chunk size: 16 MiB lets zstd split each chunk over two or more workers, which made
/// ×1 resampling 25 % faster on 2 cores than the 1 MiB default (scripts/bench-resample.sh).
const CHUNK_BYTES: u64 = 16 << 20;

/// Gap between consecutive episodes in one output file.
const EPISODE_GAP_NS: u64 = 1_000_000_000;

/// One episode to write: a version of a source episode.
pub struct OutputEpisode<'a> {
    pub source: &'a McapEpisode,
    pub resampled: Episode,
    /// The version offset (episodes of one offset are written in one pass over the input).
    pub version: usize,
    /// The labels in the output timeline, written as events.
    pub labels: Option<Labels>,
}

/// What was written.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WriteReport {
    pub messages: u64,
    pub image_messages: u64,
    pub bytes: u64,
}

/// Chunk compression by name: `zstd`, `lz4`, or `none`/empty.
pub fn compression(name: &str) -> Result<Option<mcap::Compression>, String> {
    match name {
        "zstd" => Ok(Some(mcap::Compression::Zstd)),
        "lz4" => Ok(Some(mcap::Compression::Lz4)),
        "" | "none" => Ok(None),
        other => Err(format!("compression {other:?} is not one of zstd, lz4, none")),
    }
}

/// Writes messages with a sequence number per channel (1, 2, …), log and publish time alike.
#[derive(Default)]
pub(super) struct Sequenced {
    sequence: HashMap<u16, u32>,
}

impl Sequenced {
    pub(super) fn write<W: Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        channel_id: u16,
        at_ns: u64,
        data: &[u8],
    ) -> Result<(), mcap::McapError> {
        let sequence = self.sequence.entry(channel_id).or_insert(0);
        *sequence += 1;
        let header = MessageHeader { channel_id, sequence: *sequence, log_time: at_ns, publish_time: at_ns };
        writer.write_to_known_channel(&header, data)
    }
}

/// VOLT's own channels: `/volt/segments` (when there are labels) and `/volt/episode_start`
/// (when the file holds several episodes).
pub(super) fn volt_channels<W: Write + std::io::Seek>(
    writer: &mut mcap::Writer<W>,
    segments: bool,
    several: bool,
) -> Result<(Option<u16>, Option<u16>), mcap::McapError> {
    let none = BTreeMap::new();
    let segments_id = if segments {
        let schema = writer.add_schema("foxglove.Event", "jsonschema", EVENT_SCHEMA.as_bytes())?;
        Some(writer.add_channel(schema, SEGMENTS_TOPIC, "json", &none)?)
    } else {
        None
    };
    let marker_id = if several {
        let schema = writer.add_schema("volt.EpisodeStart", "jsonschema", br#"{"type":"object"}"#)?;
        Some(writer.add_channel(schema, MARKER_TOPIC, "json", &none)?)
    } else {
        None
    };
    Ok((segments_id, marker_id))
}

/// Writes `outputs` (in order) to `path`, streaming the images from `recording`'s file.
pub fn write(
    recording: &McapRecording,
    outputs: &[OutputEpisode],
    path: &Path,
    compression: Option<mcap::Compression>,
    metadata: BTreeMap<String, String>,
) -> Result<WriteReport, DatasetError> {
    let file = std::fs::File::create(path).map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    let fail = |e: mcap::McapError| DatasetError::file(path, format!("cannot write: {e}"));
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .profile(if recording.channels.iter().any(|c| c.message_encoding == "cdr") { "ros2" } else { "" })
        .library(concat!("volt-rs ", env!("CARGO_PKG_VERSION")))
        // Chunks big enough for zstd to compress each on several cores.
        .chunk_size(Some(CHUNK_BYTES))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(fail)?;

    // Channels: the mapped input topics with their schemas, then VOLT's own.
    let mut ids: HashMap<String, u16> = HashMap::new();
    let mut sequenced = Sequenced::default();
    let map = &recording.map;
    let mut copied: Vec<&str> = vec![map.state.as_str()];
    copied.extend(map.gripper.as_deref());
    copied.extend(map.commanded.as_deref());
    copied.extend(map.cameras.iter().map(|c| c.topic.as_str()));
    for topic in copied {
        let info = recording.channel(topic).expect("mapped topics exist");
        let schema = writer.add_schema(&info.schema_name, &info.schema_encoding, &info.schema_data).map_err(fail)?;
        let id = writer.add_channel(schema, topic, &info.message_encoding, &BTreeMap::new()).map_err(fail)?;
        ids.insert(topic.to_string(), id);
    }
    let state_info = recording.channel(&map.state).unwrap();
    let schema = writer
        .add_schema(&state_info.schema_name, &state_info.schema_encoding, &state_info.schema_data)
        .map_err(fail)?;
    let action_id =
        writer.add_channel(schema, ACTION_TOPIC, &state_info.message_encoding, &BTreeMap::new()).map_err(fail)?;
    let (segments_id, marker_id) =
        volt_channels(&mut writer, outputs.iter().any(|o| o.labels.is_some()), outputs.len() > 1).map_err(fail)?;
    let state_codec = &recording.joints[&map.state].codec;

    // Where each output episode starts on the output timeline.
    let mut starts_ns = Vec::with_capacity(outputs.len());
    let mut next_start = recording.episodes.first().map(|e| e.start_ns).unwrap_or(0);
    for output in outputs {
        starts_ns.push(next_start);
        next_start += step_ns(output.resampled.fps, output.resampled.frame_count()) + EPISODE_GAP_NS;
    }

    let mut report = WriteReport { messages: 0, image_messages: 0, bytes: 0 };
    let mut passes: Vec<usize> = outputs.iter().map(|o| o.version).collect();
    passes.sort_unstable();
    passes.dedup();
    for pass in passes {
        let members: Vec<usize> = (0..outputs.len()).filter(|&j| outputs[j].version == pass).collect();
        // Everything but the images, in time order.
        let mut synthetic: Vec<(u64, u16, Vec<u8>)> = Vec::new();
        // topic → ordinal → output stamps of that image.
        let mut wanted: HashMap<String, HashMap<u64, Vec<u64>>> = HashMap::new();
        for &j in &members {
            let output = &outputs[j];
            let start = starts_ns[j];
            let stamp = |i: usize| start + step_ns(output.resampled.fps, i);
            if let Some(id) = marker_id {
                synthetic.push((start, id, b"{}".to_vec()));
            }
            let fail_encode = |e: String| DatasetError::file(path, format!("cannot encode: {e}"));
            let episode = &output.resampled;
            let positions = episode.source_position.as_ref().expect("resampled episodes know their positions");
            let mut column = 0;
            for part in &output.source.state_parts {
                let width = part.names.len();
                let codec = &recording.joints[&part.topic].codec;
                let id = ids[&part.topic];
                for (i, &p) in positions.iter().enumerate() {
                    let row = &episode.state.row(i)[column..column + width];
                    let sample = joint_message(recording, part, nearest_frame(p), stamp(i), row);
                    synthetic.push((stamp(i), id, codec.encode_joints(&sample).map_err(fail_encode)?));
                }
                column += width;
            }
            if let (Some(part), Some(commanded)) = (&output.source.commanded_part, &episode.commanded) {
                let codec = &recording.joints[&part.topic].codec;
                let id = ids[&part.topic];
                for (i, &p) in positions.iter().enumerate() {
                    let sample = joint_message(recording, part, nearest_frame(p), stamp(i), commanded.row(i));
                    synthetic.push((stamp(i), id, codec.encode_joints(&sample).map_err(fail_encode)?));
                }
            }
            if let Some(action) = &episode.action {
                let frame_id = state_frame_id(recording, &output.source.state_parts[0], positions[0]);
                for i in 0..positions.len() {
                    let sample = JointSample {
                        stamp_ns: stamp(i),
                        frame_id: frame_id.clone(),
                        names: action.names.clone(),
                        position: action.row(i).to_vec(),
                        velocity: vec![],
                        effort: vec![],
                    };
                    synthetic.push((stamp(i), action_id, state_codec.encode_joints(&sample).map_err(fail_encode)?));
                }
            }
            if let (Some(id), Some(labels)) = (segments_id, &output.labels) {
                for segment in &labels.segments {
                    let duration = step_ns(episode.fps, segment.len_frames() as usize);
                    let at = stamp(segment.start_frame as usize);
                    synthetic.push((at, id, segment_event(&episode.id, segment, at, duration)));
                }
            }
            for camera in &episode.cameras {
                for (i, reference) in camera.frames.iter().enumerate() {
                    let (topic, ordinal) = parse_frame_ref(reference)
                        .ok_or_else(|| DatasetError::file(path, format!("bad frame reference {reference:?}")))?;
                    wanted.entry(topic.to_string()).or_default().entry(ordinal).or_default().push(stamp(i));
                }
            }
        }
        synthetic.sort_by_key(|(t, _, _)| *t);

        let mut pending = synthetic.into_iter().peekable();
        let mut ordinals: HashMap<u16, u64> = HashMap::new();
        let camera_codec: HashMap<&str, Codec> = map
            .cameras
            .iter()
            .map(|c| {
                (
                    c.topic.as_str(),
                    recording.channel(&c.topic).and_then(|i| i.codec.clone()).expect("cameras have codecs"),
                )
            })
            .collect();
        for message in messages(&recording.path)? {
            let message = message?;
            let ordinal = ordinals.entry(message.channel.id).or_insert(0);
            let this = *ordinal;
            *ordinal += 1;
            let Some(codec) = camera_codec.get(message.channel.topic.as_str()) else { continue };
            let Some(stamps) = wanted.get(message.channel.topic.as_str()).and_then(|w| w.get(&this)) else { continue };
            let id = ids[&message.channel.topic];
            let mut data = Some(message.data.into_owned());
            for (k, &t) in stamps.iter().enumerate() {
                while pending.peek().is_some_and(|(at, _, _)| *at <= t) {
                    let (at, channel, data) = pending.next().unwrap();
                    sequenced.write(&mut writer, channel, at, &data).map_err(fail)?;
                    report.messages += 1;
                }
                // The last use takes the message's own buffer; earlier ones a copy.
                let bytes = if k + 1 == stamps.len() { data.take().unwrap() } else { data.clone().unwrap() };
                let data = codec.restamp_image(bytes, t).map_err(|e| {
                    DatasetError::file(&recording.path, format!("topic {}, message {this}: {e}", message.channel.topic))
                })?;
                sequenced.write(&mut writer, id, t, &data).map_err(fail)?;
                report.messages += 1;
                report.image_messages += 1;
            }
        }
        for (at, channel, data) in pending {
            sequenced.write(&mut writer, channel, at, &data).map_err(fail)?;
            report.messages += 1;
        }
    }
    writer.write_metadata(&Metadata { name: "volt".into(), metadata }).map_err(fail)?;
    writer.finish().map_err(fail)?;
    let mut inner = writer.into_inner();
    inner.flush().map_err(|e| DatasetError::file(path, format!("cannot write: {e}")))?;
    report.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(report)
}

fn step_ns(fps: f64, steps: usize) -> u64 {
    (steps as f64 * 1e9 / fps).round() as u64
}

fn state_frame_id(recording: &McapRecording, part: &JointPart, position: f64) -> String {
    let frame = (nearest_frame(position) as usize).min(part.nearest_sample.len() - 1);
    recording.joints[&part.topic].samples[part.nearest_sample[frame]].frame_id.clone()
}

/// A joint message for one output step: its positions from the episode, its names, frame id,
/// velocity and effort from the source message nearest the step's source frame (velocity
/// and effort are copied, not rescaled to the new timing).
fn joint_message(
    recording: &McapRecording,
    part: &JointPart,
    frame: u64,
    stamp_ns: u64,
    position: &[f64],
) -> JointSample {
    let frame = (frame as usize).min(part.nearest_sample.len() - 1);
    let source = &recording.joints[&part.topic].samples[part.nearest_sample[frame]];
    JointSample {
        stamp_ns,
        frame_id: source.frame_id.clone(),
        names: source.names.clone(),
        position: position.to_vec(),
        velocity: source.velocity.clone(),
        effort: source.effort.clone(),
    }
}
