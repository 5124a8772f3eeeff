//! Seeded mutations of a file's bytes: the blind ones (bit flips, byte runs, truncation,
//! duplication, lying integers) and the format-aware ones (MCAP record and chunk headers,
//! JSON values). Each returns the mutated bytes and a one-line description for the report.

use serde_json::Value;

/// Integers that break length, count and offset fields.
const INTERESTING_U64: [u64; 12] = [
    0,
    1,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
    0x1_0000_0000,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
    u64::MAX - 8,
    5_764_629_513_354_871_129,
];

/// The blind mutations, any format.
pub fn blind(bytes: &[u8], rng: &mut fastrand::Rng) -> (Vec<u8>, String) {
    let mut out = bytes.to_vec();
    if out.is_empty() {
        return (vec![rng.u8(..)], "a byte in an empty file".into());
    }
    let len = out.len();
    let what = match rng.u8(0..6) {
        0 => {
            let flips = rng.usize(1..=16);
            for _ in 0..flips {
                let at = rng.usize(..len);
                out[at] ^= 1 << rng.u8(0..8);
            }
            format!("{flips} bit flips")
        }
        1 | 2 => {
            let at = rng.usize(..len);
            let run = rng.usize(1..=4096).min(len - at);
            let zero = rng.bool();
            for b in &mut out[at..at + run] {
                *b = if zero { 0 } else { rng.u8(..) };
            }
            format!("{} run of {run} bytes at {at}", if zero { "zeroed" } else { "random" })
        }
        3 => {
            let keep = rng.usize(..len);
            out.truncate(keep);
            format!("truncated to {keep} bytes")
        }
        4 => {
            let from = rng.usize(..len);
            let run = rng.usize(1..=4096).min(len - from);
            let to = rng.usize(..=len);
            let copy = out[from..from + run].to_vec();
            out.splice(to..to, copy);
            format!("{run} bytes from {from} duplicated at {to}")
        }
        _ => {
            let (at, what) = lying_integer(&mut out, rng.usize(..len), rng);
            format!("{what} at {at}")
        }
    };
    (out, what)
}

/// Writes an interesting integer (1, 2, 4 or 8 bytes, little-endian) at `at` or as near as fits.
fn lying_integer(out: &mut [u8], at: usize, rng: &mut fastrand::Rng) -> (usize, String) {
    let width = [1usize, 2, 4, 8][rng.usize(0..4)].min(out.len());
    let at = at.min(out.len() - width);
    let value = INTERESTING_U64[rng.usize(..INTERESTING_U64.len())];
    out[at..at + width].copy_from_slice(&value.to_le_bytes()[..width]);
    (at, format!("{width}-byte integer {value:#x}"))
}

/// A top-level MCAP record: where it starts and its opcode and body length.
struct Record {
    at: usize,
    opcode: u8,
    len: usize,
}

fn mcap_records(bytes: &[u8]) -> Vec<Record> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        let Some(len) = usize::try_from(len).ok().filter(|l| at + 9 + l <= bytes.len()) else { break };
        out.push(Record { at, opcode, len });
        if opcode == 0x02 {
            break;
        }
        at += 9 + len;
    }
    out
}

/// A mutation of one MCAP record's header: its length, or a chunk's sizes, CRC and compression
/// name, or a length, count or offset field near the start of another record's body.
pub fn mcap_header(bytes: &[u8], rng: &mut fastrand::Rng) -> (Vec<u8>, String) {
    let records = mcap_records(bytes);
    if records.is_empty() {
        return blind(bytes, rng);
    }
    let mut out = bytes.to_vec();
    let record = &records[rng.usize(..records.len())];
    let value = INTERESTING_U64[rng.usize(..INTERESTING_U64.len())];
    let body = record.at + 9;
    let put = |out: &mut Vec<u8>, at: usize, width: usize, value: u64| {
        if at + width <= out.len() {
            out[at..at + width].copy_from_slice(&value.to_le_bytes()[..width]);
        }
    };
    let what = if record.opcode == 0x06 && record.len >= 40 && rng.u8(0..4) != 0 {
        let name_len = u32::from_le_bytes(out[body + 28..body + 32].try_into().unwrap()) as usize;
        match rng.u8(0..6) {
            0 => {
                put(&mut out, body + 16, 8, value);
                format!("chunk at {}: uncompressed size {value:#x}", record.at)
            }
            1 => {
                put(&mut out, body + 32 + name_len, 8, value);
                format!("chunk at {}: compressed size {value:#x}", record.at)
            }
            2 => {
                put(&mut out, body + 28, 4, value);
                format!("chunk at {}: compression name length {:#x}", record.at, value as u32)
            }
            3 => {
                put(&mut out, body + 24, 4, rng.u32(..) as u64);
                format!("chunk at {}: uncompressed CRC", record.at)
            }
            4 => {
                let names: [&[u8]; 4] = [b"zstd", b"lz4\0", b"brot", b"ZSTD"];
                let name = names[rng.usize(..names.len())];
                let n = name_len.min(name.len());
                out[body + 32..body + 32 + n].copy_from_slice(&name[..n]);
                format!("chunk at {}: compression name {:?}", record.at, String::from_utf8_lossy(&name[..n]))
            }
            _ => {
                put(&mut out, body + rng.usize(0..2) * 8, 8, value);
                format!("chunk at {}: start or end time {value:#x}", record.at)
            }
        }
    } else if rng.bool() {
        put(&mut out, record.at + 1, 8, value);
        format!("record at {} (opcode {:#04x}): length {value:#x}", record.at, record.opcode)
    } else {
        // Channel, schema, index and statistics records open with ids, counts, string and map
        // lengths and offsets: a field in the first 64 bytes of the body.
        let width = [2usize, 4, 8][rng.usize(0..3)];
        let at = body + rng.usize(..record.len.clamp(1, 64));
        put(&mut out, at, width, value);
        format!("record at {} (opcode {:#04x}): {width}-byte field at {at} = {value:#x}", record.at, record.opcode)
    };
    (out, what)
}

/// A mutation of one JSON value (parsed, changed, written back): another type, an extreme
/// number, an empty or huge string or list, a missing key. Not JSON: a blind mutation.
pub fn json_value(bytes: &[u8], rng: &mut fastrand::Rng) -> (Vec<u8>, String) {
    let Ok(mut value) = serde_json::from_slice::<Value>(bytes) else { return blind(bytes, rng) };
    let count = count_nodes(&value);
    let target = rng.usize(..count);
    let mut seen = 0;
    let mut what = String::new();
    mutate_node(&mut value, target, &mut seen, rng, "", &mut what);
    (serde_json::to_vec_pretty(&value).expect("JSON values serialise"), what)
}

fn count_nodes(value: &Value) -> usize {
    1 + match value {
        Value::Array(items) => items.iter().map(count_nodes).sum(),
        Value::Object(map) => map.values().map(count_nodes).sum(),
        _ => 0,
    }
}

fn mutate_node(
    value: &mut Value,
    target: usize,
    seen: &mut usize,
    rng: &mut fastrand::Rng,
    at: &str,
    what: &mut String,
) {
    if *seen == target {
        let replacement = match rng.u8(0..12) {
            0 => Value::Null,
            1 => Value::from(-1),
            2 => Value::from(u64::MAX),
            3 => serde_json::json!(1e308),
            4 => serde_json::json!(-0.0),
            5 => Value::String(String::new()),
            6 => Value::String("x".repeat(rng.usize(1000..100_000))),
            7 => Value::Array(Vec::new()),
            8 => Value::Object(Default::default()),
            9 => Value::Bool(rng.bool()),
            10 => match value {
                // A list repeated many times over, or a string turned into a number.
                Value::Array(items) if !items.is_empty() => {
                    let copies = rng.usize(2..200);
                    Value::Array(items.iter().cycle().take(items.len() * copies).cloned().collect())
                }
                _ => Value::from(rng.i64(-1_000_000..1_000_000)),
            },
            _ => match value {
                Value::Object(map) if !map.is_empty() => {
                    let key = map.keys().nth(rng.usize(..map.len())).unwrap().clone();
                    let mut map = map.clone();
                    map.remove(&key);
                    *what = format!("{at}: key {key:?} removed");
                    *value = Value::Object(map);
                    *seen += 1;
                    return;
                }
                Value::Number(n) => serde_json::json!(n.as_f64().unwrap_or(0.0) * -1e6),
                _ => Value::String("NaN".into()),
            },
        };
        *what = format!("{} = {}", if at.is_empty() { "/" } else { at }, short(&replacement));
        *value = replacement;
        *seen += 1;
        return;
    }
    *seen += 1;
    match value {
        Value::Array(items) => {
            for (i, item) in items.iter_mut().enumerate() {
                mutate_node(item, target, seen, rng, &format!("{at}/{i}"), what);
            }
        }
        Value::Object(map) => {
            for (key, item) in map.iter_mut() {
                mutate_node(item, target, seen, rng, &format!("{at}/{key}"), what);
            }
        }
        _ => {}
    }
}

fn short(value: &Value) -> String {
    let text = value.to_string();
    if text.len() > 40 {
        format!("{}… ({} chars)", &text[..40], text.len())
    } else {
        text
    }
}
