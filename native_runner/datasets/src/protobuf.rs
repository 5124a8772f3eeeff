//! Foxglove's protobuf schemas, as the Foxglove SDK records them: `foxglove.JointStates`
//! (one entry per joint), `foxglove.CompressedImage` and `foxglove.RawImage`. MCAP files carry
//! each schema as a `FileDescriptorSet`, so messages are decoded and encoded through
//! prost-reflect's dynamic messages against the file's own descriptor.

use prost_reflect::prost::Message;
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage, Value};

use super::messages::{JointSample, Picture};

/// The message type `name` from a schema's `FileDescriptorSet`.
pub fn descriptor(name: &str, file_descriptor_set: &[u8]) -> Result<MessageDescriptor, String> {
    let pool =
        DescriptorPool::decode(file_descriptor_set).map_err(|e| format!("schema {name}: bad descriptor set: {e}"))?;
    pool.get_message_by_name(name).ok_or_else(|| format!("schema {name}: its descriptor set does not define {name}"))
}

fn decode(desc: &MessageDescriptor, data: &[u8]) -> Result<DynamicMessage, String> {
    DynamicMessage::decode(desc.clone(), data).map_err(|e| format!("bad protobuf message: {e}"))
}

fn field<'a>(m: &'a DynamicMessage, name: &str) -> Result<std::borrow::Cow<'a, Value>, String> {
    m.get_field_by_name(name).ok_or_else(|| format!("the schema has no field {name:?}"))
}

fn stamp_ns(m: &DynamicMessage) -> Result<u64, String> {
    let value = field(m, "timestamp")?;
    let Some(ts) = value.as_message() else { return Err("timestamp is not a message".into()) };
    let seconds = ts.get_field_by_name("seconds").and_then(|v| v.as_i64()).unwrap_or(0);
    let nanos = ts.get_field_by_name("nanos").and_then(|v| v.as_i32()).unwrap_or(0);
    Ok(seconds.max(0) as u64 * 1_000_000_000 + nanos.max(0) as u64)
}

fn set_stamp(m: &mut DynamicMessage, ns: u64) -> Result<(), String> {
    let desc = m.descriptor();
    let ts_field = desc.get_field_by_name("timestamp").ok_or("the schema has no field \"timestamp\"")?;
    let prost_reflect::Kind::Message(ts_desc) = ts_field.kind() else {
        return Err("timestamp is not a message".into());
    };
    let mut ts = DynamicMessage::new(ts_desc);
    ts.set_field_by_name("seconds", Value::I64((ns / 1_000_000_000) as i64));
    ts.set_field_by_name("nanos", Value::I32((ns % 1_000_000_000) as i32));
    m.set_field_by_name("timestamp", Value::Message(ts));
    Ok(())
}

fn string(m: &DynamicMessage, name: &str) -> Result<String, String> {
    Ok(field(m, name)?.as_str().unwrap_or_default().to_string())
}

fn bytes(m: &DynamicMessage, name: &str) -> Result<Vec<u8>, String> {
    Ok(field(m, name)?.as_bytes().map(|b| b.to_vec()).unwrap_or_default())
}

fn number(m: &DynamicMessage, name: &str) -> Result<f64, String> {
    let v = field(m, name)?;
    v.as_f64().or(v.as_f32().map(f64::from)).ok_or_else(|| format!("field {name:?} is not a number"))
}

fn unsigned(m: &DynamicMessage, name: &str) -> Result<u32, String> {
    let v = field(m, name)?;
    v.as_u32().or(v.as_i32().map(|x| x.max(0) as u32)).ok_or_else(|| format!("field {name:?} is not an integer"))
}

/// A `foxglove.JointStates` as one joint sample (joints in message order).
pub fn decode_joint_states(desc: &MessageDescriptor, data: &[u8]) -> Result<JointSample, String> {
    let m = decode(desc, data)?;
    let joints = field(&m, "joints")?;
    let list = joints.as_list().ok_or("joints is not a list")?;
    let mut sample = JointSample {
        stamp_ns: stamp_ns(&m)?,
        frame_id: String::new(),
        names: vec![],
        position: vec![],
        velocity: vec![],
        effort: vec![],
    };
    for joint in list {
        let j = joint.as_message().ok_or("a joint is not a message")?;
        sample.names.push(string(j, "name")?);
        sample.position.push(number(j, "position")?);
        sample.velocity.push(number(j, "velocity")?);
        sample.effort.push(number(j, "effort")?);
    }
    Ok(sample)
}

/// A joint sample as `foxglove.JointStates` (missing velocities and efforts are 0).
pub fn encode_joint_states(desc: &MessageDescriptor, sample: &JointSample) -> Result<Vec<u8>, String> {
    let mut m = DynamicMessage::new(desc.clone());
    set_stamp(&mut m, sample.stamp_ns)?;
    let joints_field = desc.get_field_by_name("joints").ok_or("the schema has no field \"joints\"")?;
    let prost_reflect::Kind::Message(joint_desc) = joints_field.kind() else {
        return Err("joints is not a message list".into());
    };
    let joints = (0..sample.position.len())
        .map(|k| {
            let mut j = DynamicMessage::new(joint_desc.clone());
            j.set_field_by_name("name", Value::String(sample.names.get(k).cloned().unwrap_or_default()));
            j.set_field_by_name("position", Value::F64(sample.position[k]));
            j.set_field_by_name("velocity", Value::F64(sample.velocity.get(k).copied().unwrap_or(0.0)));
            j.set_field_by_name("effort", Value::F64(sample.effort.get(k).copied().unwrap_or(0.0)));
            Value::Message(j)
        })
        .collect();
    m.set_field_by_name("joints", Value::List(joints));
    Ok(m.encode_to_vec())
}

/// The header stamp of an image message.
pub fn image_stamp_ns(desc: &MessageDescriptor, data: &[u8]) -> Result<u64, String> {
    stamp_ns(&decode(desc, data)?)
}

/// The same message with its stamp replaced.
pub fn restamp(desc: &MessageDescriptor, data: &[u8], ns: u64) -> Result<Vec<u8>, String> {
    let mut m = decode(desc, data)?;
    set_stamp(&mut m, ns)?;
    Ok(m.encode_to_vec())
}

/// The picture in a `foxglove.CompressedImage` (format string, bytes) or `foxglove.RawImage`.
pub fn decode_compressed(desc: &MessageDescriptor, data: &[u8]) -> Result<(String, Vec<u8>), String> {
    let m = decode(desc, data)?;
    Ok((string(&m, "format")?, bytes(&m, "data")?))
}

pub fn decode_raw(desc: &MessageDescriptor, data: &[u8]) -> Result<Picture, String> {
    let m = decode(desc, data)?;
    Ok(Picture::Raw {
        width: unsigned(&m, "width")?,
        height: unsigned(&m, "height")?,
        encoding: string(&m, "encoding")?,
        step: unsigned(&m, "step")?,
        pixels: bytes(&m, "data")?,
    })
}
