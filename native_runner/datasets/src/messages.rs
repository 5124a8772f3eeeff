//! The message types VOLT reads from and writes to MCAP: ROS 2 (`sensor_msgs/msg/JointState`,
//! `sensor_msgs/msg/CompressedImage`, CDR) and Foxglove (`foxglove.JointState` with name and
//! position arrays, `foxglove.JointStates` with one entry per joint as the Foxglove SDK writes
//! it, `foxglove.CompressedImage`, `foxglove.RawImage`; JSON or protobuf).
//!
//! A [`Codec`] is chosen per channel from its schema name and encodings. Images are never
//! decoded on the way through: they are copied with only their header stamp rewritten.

use base64::Engine;
use serde::{Deserialize, Serialize};

use prost_reflect::MessageDescriptor;

use super::{cdr, protobuf};

/// How the messages of one channel are encoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Codec {
    Ros2JointState,
    Ros2CompressedImage,
    /// `foxglove.JointState` in JSON: `{timestamp, name[], position[], velocity[], effort[]}`.
    FoxgloveJointState,
    /// `foxglove.JointStates` in JSON: `{timestamp, joints: [{name, position, velocity, effort}]}`.
    FoxgloveJointStates,
    FoxgloveCompressedImage,
    FoxgloveRawImage,
    /// A Foxglove schema in protobuf, with the file's own descriptor.
    Protobuf(ProtoKind, MessageDescriptor),
}

/// The Foxglove protobuf schemas VOLT reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProtoKind {
    JointStates,
    CompressedImage,
    RawImage,
}

/// What a channel carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Carries {
    Joints,
    Image,
}

impl Codec {
    /// The codec of a channel, or `None` for schemas VOLT does not read. Protobuf schemas need
    /// their descriptor set (`schema_data`).
    pub fn detect(schema_name: &str, message_encoding: &str, schema_data: &[u8]) -> Option<Codec> {
        let name = schema_name.replace("/msg/", "/");
        match (name.as_str(), message_encoding) {
            ("sensor_msgs/JointState", "cdr") => Some(Codec::Ros2JointState),
            ("sensor_msgs/CompressedImage", "cdr") => Some(Codec::Ros2CompressedImage),
            ("foxglove.JointState", "json") => Some(Codec::FoxgloveJointState),
            ("foxglove.JointStates", "json") => Some(Codec::FoxgloveJointStates),
            ("foxglove.CompressedImage", "json") => Some(Codec::FoxgloveCompressedImage),
            ("foxglove.RawImage", "json") => Some(Codec::FoxgloveRawImage),
            (proto, "protobuf") => {
                let kind = match proto {
                    "foxglove.JointStates" => ProtoKind::JointStates,
                    "foxglove.CompressedImage" => ProtoKind::CompressedImage,
                    "foxglove.RawImage" => ProtoKind::RawImage,
                    _ => return None,
                };
                protobuf::descriptor(proto, schema_data).ok().map(|d| Codec::Protobuf(kind, d))
            }
            _ => None,
        }
    }

    pub fn carries(&self) -> Carries {
        match self {
            Codec::Ros2JointState | Codec::FoxgloveJointState | Codec::FoxgloveJointStates => Carries::Joints,
            Codec::Protobuf(ProtoKind::JointStates, _) => Carries::Joints,
            _ => Carries::Image,
        }
    }

    /// Reads a joint state message.
    pub fn decode_joints(&self, data: &[u8]) -> Result<JointSample, String> {
        match self {
            Codec::Ros2JointState => {
                let m = cdr::JointState::decode(data)?;
                Ok(JointSample {
                    stamp_ns: m.stamp.to_ns(),
                    frame_id: m.frame_id,
                    names: m.name,
                    position: m.position,
                    velocity: m.velocity,
                    effort: m.effort,
                })
            }
            Codec::FoxgloveJointState => {
                let m: FoxgloveJointState = json_decode(data)?;
                Ok(JointSample {
                    stamp_ns: m.timestamp.map(|t| t.to_ns()).unwrap_or(0),
                    frame_id: String::new(),
                    names: m.name,
                    position: m.position,
                    velocity: m.velocity,
                    effort: m.effort,
                })
            }
            Codec::FoxgloveJointStates => {
                let m: FoxgloveJointStates = json_decode(data)?;
                Ok(JointSample {
                    stamp_ns: m.timestamp.map(|t| t.to_ns()).unwrap_or(0),
                    frame_id: String::new(),
                    names: m.joints.iter().map(|j| j.name.clone()).collect(),
                    position: m.joints.iter().map(|j| j.position).collect(),
                    velocity: m.joints.iter().map(|j| j.velocity).collect(),
                    effort: m.joints.iter().map(|j| j.effort).collect(),
                })
            }
            Codec::Protobuf(ProtoKind::JointStates, desc) => protobuf::decode_joint_states(desc, data),
            _ => Err("not a joint state message".into()),
        }
    }

    /// Writes a joint state message.
    pub fn encode_joints(&self, sample: &JointSample) -> Result<Vec<u8>, String> {
        match self {
            Codec::Ros2JointState => Ok(cdr::JointState {
                stamp: cdr::Time::from_ns(sample.stamp_ns),
                frame_id: sample.frame_id.clone(),
                name: sample.names.clone(),
                position: sample.position.clone(),
                velocity: sample.velocity.clone(),
                effort: sample.effort.clone(),
            }
            .encode()),
            Codec::FoxgloveJointState => {
                let m = FoxgloveJointState {
                    timestamp: Some(FoxgloveTime::from_ns(sample.stamp_ns)),
                    name: sample.names.clone(),
                    position: sample.position.clone(),
                    velocity: sample.velocity.clone(),
                    effort: sample.effort.clone(),
                };
                serde_json::to_vec(&m).map_err(|e| e.to_string())
            }
            Codec::FoxgloveJointStates => {
                let joints = (0..sample.position.len())
                    .map(|k| FoxgloveJoint {
                        name: sample.names.get(k).cloned().unwrap_or_default(),
                        position: sample.position[k],
                        velocity: sample.velocity.get(k).copied().unwrap_or(0.0),
                        effort: sample.effort.get(k).copied().unwrap_or(0.0),
                    })
                    .collect();
                let m = FoxgloveJointStates { timestamp: Some(FoxgloveTime::from_ns(sample.stamp_ns)), joints };
                serde_json::to_vec(&m).map_err(|e| e.to_string())
            }
            Codec::Protobuf(ProtoKind::JointStates, desc) => protobuf::encode_joint_states(desc, sample),
            _ => Err("not a joint state channel".into()),
        }
    }

    /// The header stamp of an image message, in nanoseconds.
    pub fn image_stamp_ns(&self, data: &[u8]) -> Result<u64, String> {
        match self {
            Codec::Ros2CompressedImage => Ok(cdr::CompressedImage::stamp(data)?.to_ns()),
            Codec::FoxgloveCompressedImage | Codec::FoxgloveRawImage => {
                let m: FoxgloveStampOnly = json_decode(data)?;
                Ok(m.timestamp.map(|t| t.to_ns()).unwrap_or(0))
            }
            Codec::Protobuf(ProtoKind::CompressedImage | ProtoKind::RawImage, desc) => {
                protobuf::image_stamp_ns(desc, data)
            }
            _ => Err("not an image message".into()),
        }
    }

    /// The same image message with its header stamp set to `stamp_ns` (CDR: in place).
    pub fn restamp_image(&self, data: Vec<u8>, stamp_ns: u64) -> Result<Vec<u8>, String> {
        match self {
            Codec::Ros2CompressedImage => cdr::CompressedImage::restamped(data, cdr::Time::from_ns(stamp_ns)),
            Codec::FoxgloveCompressedImage | Codec::FoxgloveRawImage => {
                let mut value: serde_json::Value = json_decode(&data)?;
                let object = value.as_object_mut().ok_or("the message is not a JSON object")?;
                object.insert("timestamp".into(), serde_json::to_value(FoxgloveTime::from_ns(stamp_ns)).unwrap());
                serde_json::to_vec(&value).map_err(|e| e.to_string())
            }
            Codec::Protobuf(ProtoKind::CompressedImage | ProtoKind::RawImage, desc) => {
                protobuf::restamp(desc, &data, stamp_ns)
            }
            _ => Err("not an image channel".into()),
        }
    }

    /// The picture in an image message: its file format and bytes.
    pub fn decode_image(&self, data: &[u8]) -> Result<Picture, String> {
        match self {
            Codec::Ros2CompressedImage => {
                let m = cdr::CompressedImage::decode(data)?;
                Ok(Picture::Encoded { format: image_format(&m.format)?, bytes: m.data })
            }
            Codec::FoxgloveCompressedImage => {
                let m: FoxgloveCompressedImage = json_decode(data)?;
                Ok(Picture::Encoded { format: image_format(&m.format)?, bytes: base64_decode(&m.data)? })
            }
            Codec::FoxgloveRawImage => {
                let m: FoxgloveRawImage = json_decode(data)?;
                Ok(Picture::Raw {
                    width: m.width,
                    height: m.height,
                    encoding: m.encoding,
                    step: m.step,
                    pixels: base64_decode(&m.data)?,
                })
            }
            Codec::Protobuf(ProtoKind::CompressedImage, desc) => {
                let (format, bytes) = protobuf::decode_compressed(desc, data)?;
                Ok(Picture::Encoded { format: image_format(&format)?, bytes })
            }
            Codec::Protobuf(ProtoKind::RawImage, desc) => protobuf::decode_raw(desc, data),
            _ => Err("not an image message".into()),
        }
    }
}

/// A joint state in either encoding.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSample {
    pub stamp_ns: u64,
    pub frame_id: String,
    pub names: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// The file format of a compressed image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PictureFormat {
    Jpeg,
    Png,
}

/// An image as a message holds it.
#[derive(Clone, Debug, PartialEq)]
pub enum Picture {
    Encoded { format: PictureFormat, bytes: Vec<u8> },
    Raw { width: u32, height: u32, encoding: String, step: u32, pixels: Vec<u8> },
}

fn image_format(format: &str) -> Result<PictureFormat, String> {
    // ROS 2 writes e.g. "jpeg", "png", or "rgb8; jpeg compressed bgr8".
    let lower = format.to_ascii_lowercase();
    if lower.contains("jpeg") || lower.contains("jpg") {
        Ok(PictureFormat::Jpeg)
    } else if lower.contains("png") {
        Ok(PictureFormat::Png)
    } else {
        Err(format!("image format {format:?} is not supported (use jpeg or png)"))
    }
}

fn json_decode<T: for<'de> Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
    serde_json::from_slice(data).map_err(|e| format!("bad JSON message: {e}"))
}

fn base64_decode(text: &str) -> Result<Vec<u8>, String> {
    base64::engine::general_purpose::STANDARD.decode(text).map_err(|e| format!("image data is not base64: {e}"))
}

#[derive(Serialize, Deserialize)]
struct FoxgloveTime {
    sec: u64,
    nsec: u64,
}

impl FoxgloveTime {
    fn to_ns(&self) -> u64 {
        self.sec * 1_000_000_000 + self.nsec
    }
    fn from_ns(ns: u64) -> Self {
        FoxgloveTime { sec: ns / 1_000_000_000, nsec: ns % 1_000_000_000 }
    }
}

#[derive(Serialize, Deserialize)]
struct FoxgloveJointState {
    timestamp: Option<FoxgloveTime>,
    #[serde(default)]
    name: Vec<String>,
    #[serde(default)]
    position: Vec<f64>,
    #[serde(default)]
    velocity: Vec<f64>,
    #[serde(default)]
    effort: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct FoxgloveJoint {
    #[serde(default)]
    name: String,
    #[serde(default)]
    position: f64,
    #[serde(default)]
    velocity: f64,
    #[serde(default)]
    effort: f64,
}

#[derive(Serialize, Deserialize)]
struct FoxgloveJointStates {
    timestamp: Option<FoxgloveTime>,
    #[serde(default)]
    joints: Vec<FoxgloveJoint>,
}

#[derive(Deserialize)]
struct FoxgloveStampOnly {
    timestamp: Option<FoxgloveTime>,
}

#[derive(Deserialize)]
struct FoxgloveCompressedImage {
    format: String,
    data: String,
}

#[derive(Deserialize)]
struct FoxgloveRawImage {
    width: u32,
    height: u32,
    encoding: String,
    step: u32,
    data: String,
}

/// A label segment as a `foxglove.Event` in JSON, from `start_ns` for `duration_ns`: its kind
/// is the event type; episode, kind, subtask, reasoning and frames are its properties.
pub fn segment_event(
    episode_id: &str,
    segment: &volt_core::labels::schema::Segment,
    start_ns: u64,
    duration_ns: u64,
) -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({
        "timestamp": FoxgloveTime::from_ns(start_ns),
        "duration": FoxgloveTime::from_ns(duration_ns),
        "event_type": segment.kind.as_str(),
        "event_properties": {
            "episode": episode_id,
            "kind": segment.kind.as_str(),
            "subtask": segment.subtask,
            "reasoning": segment.reasoning,
            "start_frame": segment.start_frame.to_string(),
            "end_frame": segment.end_frame.to_string(),
        },
    }))
    .expect("JSON values serialise")
}

/// The JSON schema of `foxglove.Event` as written beside the events.
pub const EVENT_SCHEMA: &str = r#"{"title":"foxglove.Event","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"duration":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"event_type":{"type":"string"},"event_properties":{"type":"object","additionalProperties":{"type":"string"}}}}"#;

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> JointSample {
        JointSample {
            stamp_ns: 1_700_000_000_250_000_000,
            frame_id: "base".into(),
            names: vec!["j1".into(), "j2".into()],
            position: vec![0.5, -1.25],
            velocity: vec![],
            effort: vec![0.0, 1.0],
        }
    }

    #[test]
    fn joint_states_round_trip_in_every_json_and_cdr_form() {
        for codec in [Codec::Ros2JointState, Codec::FoxgloveJointState, Codec::FoxgloveJointStates] {
            let mut expected = sample();
            if codec != Codec::Ros2JointState {
                expected.frame_id.clear(); // Foxglove joint states have no frame id
            }
            if codec == Codec::FoxgloveJointStates {
                expected.velocity = vec![0.0, 0.0]; // one entry per joint: missing values are 0
            }
            let bytes = codec.encode_joints(&sample()).unwrap();
            assert_eq!(codec.decode_joints(&bytes).unwrap(), expected);
        }
    }

    #[test]
    fn corrupt_messages_are_errors_not_panics() {
        assert!(Codec::Ros2JointState.decode_joints(&[0, 1, 0, 0, 1]).is_err());
        assert!(Codec::Ros2CompressedImage.restamp_image(vec![0, 1], 0).is_err());
        assert!(Codec::FoxgloveCompressedImage.decode_image(b"{\"format\":\"webp\",\"data\":\"\"}").is_err());
        assert!(Codec::FoxgloveJointState.decode_joints(b"not json").is_err());
    }
}
