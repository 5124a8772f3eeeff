//! Reading MCAP recordings into episodes.
//!
//! One streaming pass over the file (memory bounded by the largest chunk, not the file): joint
//! states are decoded and kept, images are only counted and stamped. Then the topics are
//! mapped (see `topics`), the file is split at episode markers, and every stream is aligned
//! onto the control-rate grid. A camera frame in the episode is a reference `TOPIC#ORDINAL`
//! (the ordinal-th message of that topic in the file); the writer fetches it in its own pass.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use serde::Serialize;
use volt_core::episode::align::{self, AlignmentError};
use volt_core::episode::{Camera, Episode, Series};

use super::mcap_check::{self, McapLayout, Tracked, OPCODE_CHANNEL, OPCODE_DATA_END, OPCODE_MESSAGE, OPCODE_SCHEMA};
use super::messages::{Carries, Codec, JointSample};
use super::topics::{self, ChannelInfo, TopicMap, TopicOverrides};
use crate::DatasetError;

/// Which clock places a message on the timeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum TimeBase {
    /// The MCAP log time (when the recorder received the message).
    Log,
    /// The stamp in the message header (when the sensor took it).
    Header,
}

/// The control rate MCAP recordings are aligned onto unless told otherwise.
pub const DEFAULT_RATE_HZ: f64 = 20.0;

/// How to read a recording.
#[derive(Clone, Debug)]
pub struct ReadOptions {
    /// The control rate every stream is aligned onto; `None`: each format's own (MCAP
    /// [`DEFAULT_RATE_HZ`], robomimic its `env_args`, ALOHA 50 Hz).
    pub rate_hz: Option<f64>,
    pub time_base: TimeBase,
    pub overrides: TopicOverrides,
}

/// The joint-state messages of one topic.
#[derive(Clone, Debug)]
pub struct JointStream {
    pub topic: String,
    pub codec: Codec,
    pub times_ns: Vec<u64>,
    pub samples: Vec<JointSample>,
}

/// Where a block of episode columns comes from, so the writer can put it back.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointPart {
    pub topic: String,
    pub names: Vec<String>,
    /// For each episode frame, the nearest source message (its velocity, effort, frame id).
    pub nearest_sample: Vec<usize>,
}

/// One episode of a recording, with what the writer needs to write it back.
#[derive(Clone, Debug)]
pub struct McapEpisode {
    pub episode: Episode,
    /// Time of the episode's first frame.
    pub start_ns: u64,
    /// The state columns: the state topic, then the gripper topic if there is one.
    pub state_parts: Vec<JointPart>,
    pub commanded_part: Option<JointPart>,
    /// Alignment error of each mapped topic.
    pub alignment: BTreeMap<String, AlignmentError>,
}

/// A whole MCAP file, read.
#[derive(Debug)]
pub struct McapRecording {
    pub path: PathBuf,
    pub channels: Vec<ChannelInfo>,
    /// The chunk compression of the file ("zstd", "lz4" or "" for none), when its summary says.
    pub compression: Option<String>,
    pub map: TopicMap,
    pub joints: HashMap<String, JointStream>,
    pub episodes: Vec<McapEpisode>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub file_bytes: u64,
}

impl McapRecording {
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Parses a camera frame reference `TOPIC#ORDINAL`.
pub fn parse_frame_ref(reference: &str) -> Option<(&str, u64)> {
    let (topic, ordinal) = reference.rsplit_once('#')?;
    Some((topic, ordinal.parse().ok()?))
}

/// The messages of a file in file order, streamed after its layout check ([`mcap_check`]): no
/// record longer than the file can hold is ever buffered, every record's own fields are checked
/// before the mcap crate parses it, and an error names the file and how far the reader had come.
pub struct Messages {
    path: PathBuf,
    source: Tracked<BufReader<File>>,
    consumed: Arc<AtomicU64>,
    reader: LinearReader,
    channels: ChannelAccumulator<'static>,
    /// Past the data section: the summary repeats schemas and channels and holds no messages.
    past_data_end: bool,
    done: bool,
}

impl Messages {
    fn fail(&self, problem: impl std::fmt::Display) -> DatasetError {
        let reached = self.consumed.load(Ordering::Relaxed);
        corrupt(&self.path, format!("in the first {reached} bytes: {problem}"))
    }

    fn next_message(&mut self) -> Result<Option<mcap::Message<'static>>, DatasetError> {
        while let Some(event) = self.reader.next_event() {
            let (opcode, data) = match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let read = loop {
                        match self.source.read(self.reader.insert(need)) {
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            other => break other,
                        }
                    };
                    let read = read.map_err(|e| DatasetError::file(&self.path, format!("cannot read: {e}")))?;
                    self.reader.notify_read(read);
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
                Err(e) => return Err(self.fail(e)),
            };
            if let Err(problem) = mcap_check::check_fields(opcode, data) {
                return Err(self.fail(problem));
            }
            let record = match opcode {
                OPCODE_DATA_END => {
                    self.past_data_end = true;
                    continue;
                }
                OPCODE_SCHEMA | OPCODE_CHANNEL | OPCODE_MESSAGE if !self.past_data_end => {
                    mcap::parse_record(opcode, data)
                }
                OPCODE_MESSAGE => {
                    return Err(self.fail("a message follows the data end record (a stray data end inside a chunk?)"))
                }
                _ => continue,
            };
            let added = match record {
                Ok(Record::Schema { header, data }) => self.channels.add_schema(header, Cow::Owned(data.into_owned())),
                Ok(Record::Channel(channel)) => self.channels.add_channel(channel),
                Ok(Record::Message { header, data }) => {
                    let Some(channel) = self.channels.get(header.channel_id) else {
                        let problem = format!(
                            "message {} is on channel {}, which no channel record defined before it",
                            header.sequence, header.channel_id
                        );
                        return Err(self.fail(problem));
                    };
                    return Ok(Some(mcap::Message {
                        channel,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: Cow::Owned(data.into_owned()),
                    }));
                }
                Ok(_) => Ok(()),
                Err(e) => Err(e),
            };
            if let Err(e) = added {
                return Err(self.fail(e));
            }
        }
        Ok(None)
    }
}

impl Iterator for Messages {
    type Item = Result<mcap::Message<'static>, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_message().transpose();
        // The first error ends the stream, as the end of the file does.
        self.done = !matches!(item, Some(Ok(_)));
        item
    }
}

/// Checks the layout of the file at `path` and opens it for the streaming message reader.
pub fn messages(path: &Path) -> Result<Messages, DatasetError> {
    checked_messages(path, &mcap_check::check(path)?)
}

/// The messages of a file whose layout was checked.
fn checked_messages(path: &Path, layout: &McapLayout) -> Result<Messages, DatasetError> {
    let file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?;
    let (source, consumed) = Tracked::new(BufReader::with_capacity(1 << 20, file));
    let options = LinearReaderOptions::default().with_record_length_limit(record_limit(layout));
    Ok(Messages {
        path: path.to_path_buf(),
        source,
        consumed,
        reader: LinearReader::new_with_options(options),
        channels: ChannelAccumulator::default(),
        past_data_end: false,
        done: false,
    })
}

/// The mcap crate's record-length limit for a checked file.
fn record_limit(layout: &McapLayout) -> usize {
    usize::try_from(layout.record_limit_bytes).unwrap_or(usize::MAX)
}

/// Names the problem with a file the MCAP reader refused.
pub fn corrupt(path: &Path, error: impl std::fmt::Display) -> DatasetError {
    DatasetError::file(path, format!("not a readable MCAP file (truncated or corrupt?): {error}"))
}

/// The summary section (channels, statistics, chunk indexes), if the file has one; the file's
/// layout must have been checked.
fn read_summary(path: &Path, layout: &McapLayout) -> Result<Option<mcap::Summary>, DatasetError> {
    let mut file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?;
    let options = SummaryReaderOptions::default()
        .with_file_size(layout.file_bytes)
        .with_record_length_limit(record_limit(layout));
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| corrupt(path, format!("summary section: {e}")))? {
            SummaryReadEvent::ReadRequest(need) => {
                let read = file.read(reader.insert(need)).map_err(|e| DatasetError::file(path, e))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(|e| DatasetError::file(path, e))?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish())
}

/// What the streaming pass collected.
struct Scan {
    channels: Vec<ChannelInfo>,
    times_ns: HashMap<String, Vec<u64>>,
    joints: HashMap<String, JointStream>,
}

fn scan(path: &Path, layout: &McapLayout, time_base: TimeBase) -> Result<Scan, DatasetError> {
    let mut channels: Vec<ChannelInfo> = Vec::new();
    let mut index_of: HashMap<u16, usize> = HashMap::new();
    let mut times_ns: HashMap<String, Vec<u64>> = HashMap::new();
    let mut joints: HashMap<String, JointStream> = HashMap::new();
    for message in checked_messages(path, layout)? {
        let message = message?;
        let slot = *index_of.entry(message.channel.id).or_insert_with(|| {
            let schema = message.channel.schema.as_deref();
            let schema_name = schema.map(|s| s.name.clone()).unwrap_or_default();
            let schema_data = schema.map(|s| s.data.to_vec()).unwrap_or_default();
            channels.push(ChannelInfo {
                id: message.channel.id,
                topic: message.channel.topic.clone(),
                codec: Codec::detect(&schema_name, &message.channel.message_encoding, &schema_data),
                schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                schema_name,
                message_encoding: message.channel.message_encoding.clone(),
                schema_data,
                messages: 0,
            });
            channels.len() - 1
        });
        let channel = &mut channels[slot];
        let ordinal = channel.messages;
        channel.messages += 1;
        let topic = &channel.topic;
        let problem = |e: String| DatasetError::file(path, format!("topic {topic}, message {ordinal}: {e}"));
        let mut time = message.log_time;
        match &channel.codec {
            Some(codec) if codec.carries() == Carries::Joints => {
                let sample = codec.decode_joints(&message.data).map_err(problem)?;
                if time_base == TimeBase::Header {
                    time = sample.stamp_ns;
                }
                let stream = joints.entry(topic.clone()).or_insert_with(|| JointStream {
                    topic: topic.clone(),
                    codec: codec.clone(),
                    times_ns: Vec::new(),
                    samples: Vec::new(),
                });
                stream.times_ns.push(time);
                stream.samples.push(sample);
            }
            Some(codec) if time_base == TimeBase::Header => {
                time = codec.image_stamp_ns(&message.data).map_err(problem)?;
            }
            _ => {}
        }
        times_ns.entry(topic.clone()).or_default().push(time);
    }
    Ok(Scan { channels, times_ns, joints })
}

fn read_metadata(
    path: &Path,
    layout: &McapLayout,
    summary: Option<&mcap::Summary>,
) -> Result<BTreeMap<String, BTreeMap<String, String>>, DatasetError> {
    // Metadata records sit in the data section; the summary indexes them.
    let Some(summary) = summary else { return Ok(BTreeMap::new()) };
    if summary.metadata_indexes.is_empty() {
        return Ok(BTreeMap::new());
    }
    let mut file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?;
    let mut out = BTreeMap::new();
    for index in &summary.metadata_indexes {
        // The index gives the whole record: opcode, length, body, all inside the file.
        let inside = index.offset.checked_add(index.length).is_some_and(|end| end <= layout.file_bytes);
        if !inside {
            return Err(corrupt(
                path,
                format!(
                    "metadata index {:?} points at {} bytes from byte {}, past the end of the {}-byte file",
                    index.name, index.length, index.offset, layout.file_bytes
                ),
            ));
        }
        let mut record = vec![0u8; index.length as usize];
        file.seek(std::io::SeekFrom::Start(index.offset))
            .and_then(|_| file.read_exact(&mut record))
            .map_err(|e| corrupt(path, format!("metadata {:?}: {e}", index.name)))?;
        if record.len() < 9 {
            return Err(corrupt(path, format!("metadata {:?}: record too short", index.name)));
        }
        match mcap::parse_record(record[0], &record[9..]).map_err(|e| corrupt(path, e))? {
            mcap::records::Record::Metadata(m) => {
                out.insert(m.name, m.metadata);
            }
            _ => {
                return Err(corrupt(
                    path,
                    format!("metadata index {:?} does not point at a metadata record", index.name),
                ))
            }
        }
    }
    Ok(out)
}

/// Reads a recording: scans it, maps its topics, splits and aligns its episodes.
pub fn read(path: &Path, options: &ReadOptions) -> Result<McapRecording, DatasetError> {
    let layout = mcap_check::check(path)?;
    let file_bytes = layout.file_bytes;
    let summary = read_summary(path, &layout)?;
    let compression = summary.as_ref().and_then(|s| s.chunk_indexes.first()).map(|c| c.compression.clone());
    let scan = scan(path, &layout, options.time_base)?;
    let metadata = read_metadata(path, &layout, summary.as_ref())?;
    if scan.channels.is_empty() {
        return Err(DatasetError::file(path, "the file holds no messages"));
    }
    let map = topics::detect(&scan.channels, &options.overrides).map_err(|e| DatasetError::file(path, e))?;
    for topic in map.topics() {
        let times = scan.times_ns.get(topic).map(Vec::as_slice).unwrap_or(&[]);
        align::check_monotonic(times).map_err(|e| DatasetError::file(path, format!("topic {topic}: {e}")))?;
    }
    for stream in scan.joints.values().filter(|s| map.topics().contains(&s.topic.as_str())) {
        check_joint_layout(stream).map_err(|e| DatasetError::file(path, e))?;
    }

    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "episode".into());
    let task = metadata
        .get("volt")
        .and_then(|m| m.get("task"))
        .or_else(|| metadata.get("task").and_then(|m| m.get("task")))
        .cloned()
        .unwrap_or_default();
    let state_times = &scan.joints[&map.state].times_ns;
    let mut windows: Vec<(u64, u64)> = Vec::new();
    match map.marker.as_ref().and_then(|m| scan.times_ns.get(m)) {
        Some(markers) if !markers.is_empty() => {
            let mut bounds = vec![0];
            bounds.extend(markers.iter().copied());
            bounds.push(u64::MAX);
            for pair in bounds.windows(2) {
                let (from, to) = (pair[0], pair[1]);
                // Before the first marker there is only an episode if the robot was recorded.
                let states = state_times.iter().filter(|t| **t >= from && **t < to).count();
                if (from > 0 || states >= 2) && states > 0 {
                    windows.push((from, to));
                }
            }
        }
        _ => windows.push((0, u64::MAX)),
    }
    let mut episodes = Vec::new();
    for (k, &(from, to)) in windows.iter().enumerate() {
        let id = if windows.len() == 1 { stem.clone() } else { format!("{stem}#{k}") };
        let episode = build_episode(&scan, &map, &id, &task, from, to, options.rate_hz.unwrap_or(DEFAULT_RATE_HZ))
            .map_err(|e| DatasetError::file(path, format!("episode {id}: {e}")))?;
        episodes.push(episode);
    }
    Ok(McapRecording {
        path: path.to_path_buf(),
        channels: scan.channels,
        compression,
        map,
        joints: scan.joints,
        episodes,
        metadata,
        file_bytes,
    })
}

/// Every message of a joint topic must name the same joints, one position per name.
fn check_joint_layout(stream: &JointStream) -> Result<(), String> {
    let first = &stream.samples[0];
    for (i, sample) in stream.samples.iter().enumerate() {
        if sample.position.len() != first.position.len() || sample.names != first.names {
            return Err(format!(
                "topic {}: message {i} has {} joints ({}) but message 0 has {} ({}); the joint count and names must not change",
                stream.topic,
                sample.position.len(),
                sample.names.join(", "),
                first.position.len(),
                first.names.join(", ")
            ));
        }
        if !sample.names.is_empty() && sample.names.len() != sample.position.len() {
            return Err(format!(
                "topic {}: message {i} names {} joints but has {} positions",
                stream.topic,
                sample.names.len(),
                sample.position.len()
            ));
        }
        if let Some(bad) = sample.position.iter().position(|v| !v.is_finite()) {
            return Err(format!("topic {}: message {i}: position {bad} is not a finite number", stream.topic));
        }
    }
    Ok(())
}

fn joint_names(stream: &JointStream) -> Vec<String> {
    let first = &stream.samples[0];
    if first.names.is_empty() {
        (0..first.position.len()).map(|j| format!("{}_{j}", topics::camera_name(&stream.topic))).collect()
    } else {
        first.names.clone()
    }
}

/// The positions of a joint stream inside `[from, to)`, on the grid.
fn aligned_joints(
    stream: &JointStream,
    range: std::ops::Range<usize>,
    grid: &[u64],
) -> (Series, JointPart, AlignmentError) {
    let names = joint_names(stream);
    let width = names.len();
    let times = &stream.times_ns[range.clone()];
    let rows: Vec<f64> = stream.samples[range.clone()].iter().flat_map(|s| s.position.iter().copied()).collect();
    let (brackets, error) = align::brackets(times, grid);
    let data = align::interpolate(&rows, width, &brackets);
    let (nearest, _) = align::nearest(times, grid);
    let part = JointPart {
        topic: stream.topic.clone(),
        names: names.clone(),
        nearest_sample: nearest.into_iter().map(|k| k + range.start).collect(),
    };
    (Series { names, data }, part, error)
}

fn window(times: &[u64], from: u64, to: u64) -> std::ops::Range<usize> {
    times.partition_point(|t| *t < from)..times.partition_point(|t| *t < to)
}

fn build_episode(
    scan: &Scan,
    map: &TopicMap,
    id: &str,
    task: &str,
    from: u64,
    to: u64,
    rate_hz: f64,
) -> Result<McapEpisode, String> {
    let mut ranges: Vec<(&str, std::ops::Range<usize>)> = Vec::new();
    for topic in map.topics().into_iter().filter(|t| Some(*t) != map.marker.as_deref()) {
        let times = scan.times_ns.get(topic).map(Vec::as_slice).unwrap_or(&[]);
        let range = window(times, from, to);
        if range.is_empty() {
            return Err(format!("topic {topic} has no messages in this episode"));
        }
        ranges.push((topic, range));
    }
    let times_of = |topic: &str| scan.times_ns[topic].as_slice();
    // The grid starts on a state sample, so that a recording made at the control rate keeps
    // its states exactly; streams that start or end within half a period of it still count.
    let half_period_ns = (0.5e9 / rate_hz) as u64;
    let latest_start = ranges.iter().map(|(t, r)| times_of(t)[r.start]).max().unwrap();
    let earliest_end = ranges.iter().map(|(t, r)| times_of(t)[r.end - 1]).min().unwrap();
    let state_range = ranges[0].1.clone();
    let state_times = &times_of(&map.state)[state_range];
    let start = state_times.iter().copied().find(|t| *t + half_period_ns >= latest_start);
    let end = earliest_end + half_period_ns;
    let start = match start {
        Some(start) if start <= end => start,
        _ => return Err("its topics do not overlap in time".into()),
    };
    let grid = align::grid_ns(start, end, rate_hz).map_err(|e| e.to_string())?;
    let range_of = |topic: &str| ranges.iter().find(|(t, _)| *t == topic).unwrap().1.clone();
    let mut alignment = BTreeMap::new();

    let (mut state, state_part, error) = aligned_joints(&scan.joints[&map.state], range_of(&map.state), &grid);
    alignment.insert(map.state.clone(), error);
    let mut state_parts = vec![state_part];
    if let Some(gripper) = &map.gripper {
        let (extra, part, error) = aligned_joints(&scan.joints[gripper], range_of(gripper), &grid);
        alignment.insert(gripper.clone(), error);
        state = concat_columns(&state, &extra);
        state_parts.push(part);
    }
    let mut aligned_optional = |topic: &Option<String>| {
        topic.as_ref().map(|t| {
            let (series, part, error) = aligned_joints(&scan.joints[t], range_of(t), &grid);
            alignment.insert(t.clone(), error);
            (series, part)
        })
    };
    let commanded = aligned_optional(&map.commanded);
    let action = aligned_optional(&map.action);
    let mut cameras = Vec::new();
    for camera in &map.cameras {
        let range = range_of(&camera.topic);
        let (nearest, error) = align::nearest(&times_of(&camera.topic)[range.clone()], &grid);
        alignment.insert(camera.topic.clone(), error);
        cameras.push(Camera {
            name: camera.name.clone(),
            role: camera.role,
            frames: nearest.into_iter().map(|k| format!("{}#{}", camera.topic, k + range.start)).collect(),
        });
    }
    let episode = Episode {
        id: id.to_string(),
        task: task.to_string(),
        fps: rate_hz,
        timestamps_s: grid.iter().map(|t| (t - start) as f64 / 1e9).collect(),
        state,
        action: action.map(|(s, _)| s),
        commanded: commanded.as_ref().map(|(s, _)| s.clone()),
        tcp_pose: None,
        cameras,
        source_position: None,
    };
    episode.check()?;
    Ok(McapEpisode { episode, start_ns: grid[0], state_parts, commanded_part: commanded.map(|(_, p)| p), alignment })
}

fn concat_columns(a: &Series, b: &Series) -> Series {
    let mut names = a.names.clone();
    names.extend(b.names.iter().cloned());
    let data = (0..a.rows()).flat_map(|r| a.row(r).iter().chain(b.row(r)).copied().collect::<Vec<_>>()).collect();
    Series { names, data }
}

/// Streams the file once and hands every wanted image (`(topic, ordinal)`) to `each`.
pub fn for_each_image(
    recording: &McapRecording,
    wanted: &std::collections::HashSet<(String, u64)>,
    mut each: impl FnMut(&str, u64, super::messages::Picture) -> Result<(), DatasetError>,
) -> Result<(), DatasetError> {
    let path = &recording.path;
    // Counted per topic, as the scan's frame references are (a topic may span channels).
    let mut ordinals: HashMap<String, u64> = HashMap::new();
    for message in messages(path)? {
        let message = message?;
        let topic = message.channel.topic.as_str();
        let ordinal = ordinals.entry(topic.to_string()).or_insert(0);
        let this = *ordinal;
        *ordinal += 1;
        if !wanted.contains(&(topic.to_string(), this)) {
            continue;
        }
        let codec = recording.channel(topic).and_then(|c| c.codec.as_ref()).ok_or_else(|| {
            DatasetError::file(path, format!("topic {topic} has no image codec (the file changed since it was read?)"))
        })?;
        let picture = codec
            .decode_image(&message.data)
            .map_err(|e| DatasetError::file(path, format!("topic {topic}, message {this}: {e}")))?;
        each(topic, this, picture)?;
    }
    Ok(())
}
