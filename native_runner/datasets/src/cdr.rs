//! The two ROS 2 messages VOLT reads and writes, in CDR (the ROS 2 wire format): a 4-byte
//! encapsulation header, then each field aligned to its own size from the end of the header;
//! strings and sequences are a `u32` count followed by the items (strings end with a NUL).
//!
//! Written by hand rather than with a serde CDR crate: the one on crates.io allocates whatever
//! length a corrupt message claims (up to 4 GiB) before checking it; here every count is
//! checked against the bytes that are left first.

/// The `ros2msg` schema text of `sensor_msgs/msg/JointState`, with the definitions it uses,
/// as ROS 2 bags store it.
pub const JOINT_STATE_MSG: &str = concat!(
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    "================================================================================\n",
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
    "================================================================================\n",
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
);

/// The `ros2msg` schema text of `sensor_msgs/msg/CompressedImage`, with the definitions it uses.
pub const COMPRESSED_IMAGE_MSG: &str = concat!(
    "std_msgs/Header header\nstring format\nuint8[] data\n",
    "================================================================================\n",
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
    "================================================================================\n",
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
);

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn to_ns(self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + self.nanosec as u64
    }

    pub fn from_ns(ns: u64) -> Self {
        Time { sec: (ns / 1_000_000_000) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Clone, Debug, PartialEq)]
pub struct JointState {
    pub stamp: Time,
    pub frame_id: String,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedImage {
    pub stamp: Time,
    pub frame_id: String,
    pub format: String,
    pub data: Vec<u8>,
}

struct Reader<'a> {
    body: &'a [u8],
    at: usize,
    little_endian: bool,
}

impl<'a> Reader<'a> {
    fn new(message: &'a [u8]) -> Result<Self, String> {
        if message.len() < 4 {
            return Err("message is shorter than its CDR header".into());
        }
        let little_endian = match (message[0], message[1]) {
            (0, 0) => false,
            (0, 1) => true,
            (a, b) => return Err(format!("unknown CDR encapsulation {a:#04x} {b:#04x} (plain CDR expected)")),
        };
        Ok(Reader { body: &message[4..], at: 0, little_endian })
    }

    fn take(&mut self, len: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(len).filter(|end| *end <= self.body.len());
        match end {
            Some(end) => {
                let bytes = &self.body[self.at..end];
                self.at = end;
                Ok(bytes)
            }
            None => {
                Err(format!("message ends inside {what} (needs {len} more bytes, {} left)", self.body.len() - self.at))
            }
        }
    }

    fn align(&mut self, size: usize) {
        self.at = self.at.next_multiple_of(size).min(self.body.len());
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.align(4);
        let b: [u8; 4] = self.take(4, what)?.try_into().unwrap();
        Ok(if self.little_endian { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }

    fn f64(&mut self, what: &str) -> Result<f64, String> {
        self.align(8);
        let b: [u8; 8] = self.take(8, what)?.try_into().unwrap();
        Ok(if self.little_endian { f64::from_le_bytes(b) } else { f64::from_be_bytes(b) })
    }

    fn time(&mut self) -> Result<Time, String> {
        Ok(Time { sec: self.u32("header.stamp.sec")? as i32, nanosec: self.u32("header.stamp.nanosec")? })
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let len = self.u32(what)? as usize;
        let bytes = self.take(len, what)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }

    /// A sequence count, checked against the bytes left (each item takes at least `min_size`).
    fn count(&mut self, what: &str, min_size: usize) -> Result<usize, String> {
        let count = self.u32(what)? as usize;
        let left = self.body.len() - self.at;
        if count.saturating_mul(min_size) > left {
            return Err(format!("{what} claims {count} items but only {left} bytes are left"));
        }
        Ok(count)
    }

    fn strings(&mut self, what: &str) -> Result<Vec<String>, String> {
        let n = self.count(what, 4)?;
        (0..n).map(|_| self.string(what)).collect()
    }

    fn f64s(&mut self, what: &str) -> Result<Vec<f64>, String> {
        let n = self.count(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    fn bytes(&mut self, what: &str) -> Result<Vec<u8>, String> {
        let n = self.count(what, 1)?;
        Ok(self.take(n, what)?.to_vec())
    }
}

#[derive(Default)]
struct Writer {
    out: Vec<u8>,
}

impl Writer {
    fn new() -> Self {
        Writer { out: vec![0x00, 0x01, 0x00, 0x00] } // plain CDR, little endian
    }

    fn align(&mut self, size: usize) {
        let body = self.out.len() - 4;
        self.out.resize(4 + body.next_multiple_of(size), 0);
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    fn header(&mut self, stamp: Time, frame_id: &str) {
        self.u32(stamp.sec as u32);
        self.u32(stamp.nanosec);
        self.string(frame_id);
    }

    fn f64s(&mut self, values: &[f64]) {
        self.u32(values.len() as u32);
        values.iter().for_each(|v| self.f64(*v));
    }
}

impl JointState {
    pub fn decode(message: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(message)?;
        Ok(JointState {
            stamp: r.time()?,
            frame_id: r.string("header.frame_id")?,
            name: r.strings("name")?,
            position: r.f64s("position")?,
            velocity: r.f64s("velocity")?,
            effort: r.f64s("effort")?,
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(self.stamp, &self.frame_id);
        w.u32(self.name.len() as u32);
        self.name.iter().for_each(|n| w.string(n));
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.f64s(&self.effort);
        w.out
    }
}

impl CompressedImage {
    pub fn decode(message: &[u8]) -> Result<Self, String> {
        let mut r = Reader::new(message)?;
        Ok(CompressedImage {
            stamp: r.time()?,
            frame_id: r.string("header.frame_id")?,
            format: r.string("format")?,
            data: r.bytes("data")?,
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(self.stamp, &self.frame_id);
        w.string(&self.format);
        w.u32(self.data.len() as u32);
        w.out.extend_from_slice(&self.data);
        w.out
    }

    /// The header stamp alone (the first field, so nothing else is read).
    pub fn stamp(message: &[u8]) -> Result<Time, String> {
        Reader::new(message)?.time()
    }

    /// The message with its header stamp replaced, all other bytes as they were (in place).
    pub fn restamped(mut message: Vec<u8>, stamp: Time) -> Result<Vec<u8>, String> {
        let little_endian = Reader::new(&message)?.little_endian;
        if message.len() < 12 {
            return Err("message ends inside header.stamp".into());
        }
        let (sec, nanosec) = if little_endian {
            ((stamp.sec as u32).to_le_bytes(), stamp.nanosec.to_le_bytes())
        } else {
            ((stamp.sec as u32).to_be_bytes(), stamp.nanosec.to_be_bytes())
        };
        message[4..8].copy_from_slice(&sec);
        message[8..12].copy_from_slice(&nanosec);
        Ok(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_states_round_trip_with_alignment_padding() {
        let m = JointState {
            stamp: Time { sec: 1_700_000_000, nanosec: 250_000_000 },
            frame_id: "base".into(), // 5 bytes with NUL: the name count is padded to 4
            name: vec!["fr3_joint1".into(), "j".into()],
            position: vec![0.5, -1.25], // padded to 8
            velocity: vec![],
            effort: vec![1.0, 2.0],
        };
        let bytes = m.encode();
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(JointState::decode(&bytes).unwrap(), m);
    }

    #[test]
    fn a_hand_encoded_image_reads_and_restamps() {
        // Little-endian CDR of {stamp {5, 7}, frame_id "cam", format "jpeg", data [1, 2, 3]}.
        let bytes: Vec<u8> = [
            &[0u8, 1, 0, 0][..],
            &[5, 0, 0, 0, 7, 0, 0, 0],
            &[4, 0, 0, 0, b'c', b'a', b'm', 0],
            &[5, 0, 0, 0, b'j', b'p', b'e', b'g', 0, 0, 0, 0],
            &[3, 0, 0, 0, 1, 2, 3],
        ]
        .concat();
        let image = CompressedImage::decode(&bytes).unwrap();
        assert_eq!(image.format, "jpeg");
        assert_eq!(image.data, vec![1, 2, 3]);
        assert_eq!(image.encode(), bytes);
        let restamped = CompressedImage::restamped(bytes.clone(), Time { sec: 9, nanosec: 1 }).unwrap();
        assert_eq!(CompressedImage::stamp(&restamped).unwrap(), Time { sec: 9, nanosec: 1 });
        assert_eq!(&restamped[12..], &bytes[12..]);
    }

    #[test]
    fn corrupt_counts_are_errors_before_any_allocation() {
        let huge = [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 255, 255, 255, 255];
        assert!(JointState::decode(&huge).unwrap_err().contains("header.frame_id"));
        let many_names = [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 255, 255, 255, 255];
        assert!(JointState::decode(&many_names).unwrap_err().contains("claims"));
        assert!(CompressedImage::restamped(vec![0, 1], Time { sec: 0, nanosec: 0 }).is_err());
        assert!(JointState::decode(&[7, 7, 0, 0]).unwrap_err().contains("encapsulation"));
    }
}
