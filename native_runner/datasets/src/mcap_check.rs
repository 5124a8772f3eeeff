//! The layout pass over an MCAP file, before any reader trusts a length in it.
//!
//! Every top-level record's length must fit in the bytes that follow it; every chunk's header
//! must fit in its record, name a compression this build reads, and claim a compressed size
//! inside the chunk and an uncompressed size its compression can produce from it. A chunk that
//! claims more than [`SANE_RATIO`] times its compressed size is decompressed here (counting the
//! bytes, keeping none) and must produce exactly what it claims. What survives bounds every
//! record inside the file: [`McapLayout::record_limit_bytes`] is handed to the mcap crate's own
//! record-length limit, so no allocation is ever sized by an unchecked field.
//!
//! [`check_fields`] walks one record's own length-prefixed fields (strings, maps, data) and
//! checks each against the record: the mcap crate sizes a string's buffer by its prefix, so a
//! lying prefix must never reach it. The layout pass runs it on every top-level record but
//! messages and chunks; the streaming reader on every record inside a chunk.
//!
//! Errors name the byte offset of the record at fault and what was wrong with it.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::DatasetError;

/// The eight bytes that open and close every MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
pub const OPCODE_HEADER: u8 = 0x01;
pub const OPCODE_FOOTER: u8 = 0x02;
pub const OPCODE_SCHEMA: u8 = 0x03;
pub const OPCODE_CHANNEL: u8 = 0x04;
pub const OPCODE_MESSAGE: u8 = 0x05;
pub const OPCODE_CHUNK: u8 = 0x06;
pub const OPCODE_MESSAGE_INDEX: u8 = 0x07;
pub const OPCODE_CHUNK_INDEX: u8 = 0x08;
pub const OPCODE_ATTACHMENT: u8 = 0x09;
pub const OPCODE_ATTACHMENT_INDEX: u8 = 0x0a;
pub const OPCODE_STATISTICS: u8 = 0x0b;
pub const OPCODE_METADATA: u8 = 0x0c;
pub const OPCODE_METADATA_INDEX: u8 = 0x0d;
pub const OPCODE_DATA_END: u8 = 0x0f;
/// Opcode and length in front of every record.
const RECORD_PREFIX_BYTES: u64 = 9;
/// Start and end time, uncompressed size, uncompressed CRC, compression length: the fixed part
/// of a chunk header before the compression name; the compressed size follows the name.
const CHUNK_FIXED_HEADER_BYTES: u64 = 8 + 8 + 8 + 4 + 4;
/// Robot recordings (joint states, JPEG and raw images) compress by 2-20×; a chunk claiming more
/// than this is decompressed in the layout pass to prove it.
pub const SANE_RATIO: u64 = 100;

/// What the layout pass learned about a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct McapLayout {
    pub file_bytes: u64,
    /// No record in the file, top-level or inside a chunk, can be longer than this.
    pub record_limit_bytes: u64,
}

/// A refusal: where in the file and what.
fn at(path: &Path, offset: u64, problem: impl std::fmt::Display) -> DatasetError {
    DatasetError::file(path, format!("not a readable MCAP file (truncated or corrupt?): byte {offset}: {problem}"))
}

/// Reads exactly `buf.len()` bytes at the current position, or says the file ends early.
fn read_at(
    path: &Path,
    file: &mut BufReader<File>,
    offset: u64,
    buf: &mut [u8],
    what: &str,
) -> Result<(), DatasetError> {
    file.read_exact(buf).map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => at(path, offset, format!("the file ends inside {what} (truncated?)")),
        _ => DatasetError::file(path, format!("cannot read: {e}")),
    })
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().expect("eight bytes"))
}

/// Checks the layout of the MCAP file at `path`.
pub fn check(path: &Path) -> Result<McapLayout, DatasetError> {
    let file = File::open(path).map_err(|e| DatasetError::file(path, format!("cannot open: {e}")))?;
    let file_bytes = file.metadata().map_err(|e| DatasetError::file(path, e))?.len();
    let mut file = BufReader::with_capacity(1 << 16, file);
    let mut magic = [0u8; 8];
    read_at(path, &mut file, 0, &mut magic, "the start magic")?;
    if &magic != MAGIC {
        return Err(at(path, 0, "does not start with the MCAP magic (is it an MCAP file?)"));
    }
    let mut offset = MAGIC.len() as u64;
    let mut record_limit_bytes = file_bytes;
    loop {
        let remaining = file_bytes - offset;
        if remaining == 0 {
            return Err(at(path, offset, "the file ends without a footer and end magic (truncated?)"));
        }
        let mut prefix = [0u8; RECORD_PREFIX_BYTES as usize];
        read_at(path, &mut file, offset, &mut prefix, "a record's opcode and length")?;
        let opcode = prefix[0];
        let len = u64_at(&prefix, 1);
        let body_at = offset + RECORD_PREFIX_BYTES;
        let room = file_bytes - body_at;
        if len > room {
            return Err(at(
                path,
                offset,
                format!("record (opcode 0x{opcode:02x}) claims {len} bytes but only {room} follow in the file"),
            ));
        }
        match opcode {
            OPCODE_CHUNK => {
                let uncompressed = check_chunk(path, &mut file, offset, len)?;
                record_limit_bytes = record_limit_bytes.max(uncompressed);
            }
            OPCODE_FOOTER => {
                file.seek_relative(len as i64).map_err(|e| DatasetError::file(path, e))?;
                let end = body_at + len;
                let mut tail = [0u8; 8];
                read_at(path, &mut file, end, &mut tail, "the end magic")?;
                if &tail != MAGIC {
                    return Err(at(path, end, "the footer is not followed by the MCAP end magic"));
                }
                return Ok(McapLayout { file_bytes, record_limit_bytes });
            }
            // Messages hold fixed fields and their data; message indexes are read without
            // sizing anything by a field. Everything else is read and its fields checked.
            OPCODE_MESSAGE | OPCODE_MESSAGE_INDEX => {
                file.seek_relative(len as i64).map_err(|e| DatasetError::file(path, e))?
            }
            _ => {
                let mut body = vec![0u8; len as usize];
                read_at(path, &mut file, body_at, &mut body, "a record")?;
                check_fields(opcode, &body).map_err(|e| at(path, offset, e))?;
            }
        }
        offset = body_at + len;
    }
}

/// Checks the chunk record at `offset` (its body, `len` bytes, starts at the reader's position)
/// and leaves the reader after it. Returns the chunk's uncompressed size.
fn check_chunk(path: &Path, file: &mut BufReader<File>, offset: u64, len: u64) -> Result<u64, DatasetError> {
    let body_at = offset + RECORD_PREFIX_BYTES;
    if len < CHUNK_FIXED_HEADER_BYTES + 8 {
        return Err(at(path, offset, format!("chunk record of {len} bytes is shorter than a chunk header")));
    }
    let mut fixed = [0u8; CHUNK_FIXED_HEADER_BYTES as usize];
    read_at(path, file, body_at, &mut fixed, "a chunk header")?;
    let uncompressed = u64_at(&fixed, 16);
    let name_bytes = u64::from(u32::from_le_bytes(fixed[28..32].try_into().expect("four bytes")));
    let header_bytes = CHUNK_FIXED_HEADER_BYTES + name_bytes + 8;
    if header_bytes > len {
        return Err(at(
            path,
            offset,
            format!("chunk header claims a compression name of {name_bytes} bytes, longer than its {len}-byte record"),
        ));
    }
    let mut name = vec![0u8; name_bytes as usize];
    read_at(path, file, body_at + CHUNK_FIXED_HEADER_BYTES, &mut name, "a chunk's compression name")?;
    let compression = String::from_utf8_lossy(&name).into_owned();
    let mut size = [0u8; 8];
    read_at(path, file, body_at + CHUNK_FIXED_HEADER_BYTES + name_bytes, &mut size, "a chunk header")?;
    let compressed = u64::from_le_bytes(size);
    let room = len - header_bytes;
    if compressed > room {
        return Err(at(
            path,
            offset,
            format!("chunk claims {compressed} compressed bytes but its record holds {room}"),
        ));
    }
    let claimed = |why: &str| {
        at(
            path,
            offset,
            format!(
                "chunk ({compression:?}) claims {uncompressed} uncompressed bytes from {compressed} compressed: {why}"
            ),
        )
    };
    match compression.as_str() {
        "" if uncompressed != compressed => return Err(claimed("an uncompressed chunk holds exactly what it claims")),
        "" | "zstd" | "lz4" => {}
        other => {
            return Err(at(
                path,
                offset,
                format!("chunk compression {other:?} is not one this reader knows (zstd, lz4 or none); convert the file with `mcap convert`"),
            ))
        }
    }
    if compression.is_empty() || uncompressed <= compressed.saturating_mul(SANE_RATIO) {
        file.seek_relative((len - header_bytes) as i64).map_err(|e| DatasetError::file(path, e))?;
        return Ok(uncompressed);
    }
    // An unusual ratio: decompress, counting, and compare.
    let mut data = file.by_ref().take(compressed);
    let produced = match compression.as_str() {
        "zstd" => count_decompressed(zstd::stream::read::Decoder::new(&mut data), uncompressed),
        _ => count_decompressed(lz4::Decoder::new(&mut data), uncompressed),
    }
    .map_err(|e| claimed(&format!("its data does not decompress ({e})")))?;
    if produced != uncompressed {
        return Err(claimed(&format!("it decompresses to {produced}")));
    }
    // Past what the decoders took of the chunk and any padding after the compressed data.
    let consumed = compressed - data.limit();
    file.seek_relative((room - consumed) as i64).map_err(|e| DatasetError::file(path, e))?;
    Ok(uncompressed)
}

/// Bytes a decoder produces, up to one past `limit` (stops there: the claim is already false).
fn count_decompressed<D: Read>(decoder: std::io::Result<D>, limit: u64) -> std::io::Result<u64> {
    let mut decoder = decoder?;
    let mut buffer = vec![0u8; 1 << 16];
    let mut produced = 0u64;
    while produced <= limit {
        match decoder.read(&mut buffer)? {
            0 => break,
            n => produced += n as u64,
        }
    }
    Ok(produced)
}

/// A cursor over one record's body that checks each length-prefixed field against what is left.
struct Fields<'a> {
    body: &'a [u8],
    at: usize,
    record: &'static str,
}

impl Fields<'_> {
    fn take(&mut self, bytes: u64, field: &str) -> Result<(), String> {
        let left = (self.body.len() - self.at) as u64;
        if bytes > left {
            return Err(format!(
                "{} record: field {field} needs {bytes} bytes but only {left} are left in it",
                self.record
            ));
        }
        self.at += bytes as usize;
        Ok(())
    }

    fn number(&mut self, width: usize, field: &str) -> Result<u64, String> {
        let at = self.at;
        self.take(width as u64, field)?;
        let mut bytes = [0u8; 8];
        bytes[..width].copy_from_slice(&self.body[at..at + width]);
        Ok(u64::from_le_bytes(bytes))
    }

    fn fixed(&mut self, bytes: u64, field: &str) -> Result<(), String> {
        self.take(bytes, field)
    }

    /// A string or byte array: a u32 (u64 with `wide`) length, then that many bytes.
    fn prefixed(&mut self, field: &str, wide: bool) -> Result<(), String> {
        let len = self.number(if wide { 8 } else { 4 }, field)?;
        self.take(len, field)
    }

    fn string(&mut self, field: &str) -> Result<(), String> {
        self.prefixed(field, false)
    }

    /// A map: a u32 length in bytes, then entries, each `entry` long or two strings.
    fn map(&mut self, field: &str, entry: Option<u64>) -> Result<(), String> {
        let len = self.number(4, field)?;
        let end = self.at as u64 + len;
        if end > self.body.len() as u64 {
            self.take(len, field)?;
        }
        while (self.at as u64) < end {
            match entry {
                Some(bytes) => self.fixed(bytes, field)?,
                None => {
                    self.string(field)?;
                    self.string(field)?;
                }
            }
        }
        if self.at as u64 != end {
            return Err(format!("{} record: field {field}: its entries overrun its {len}-byte length", self.record));
        }
        Ok(())
    }
}

/// Checks that every length-prefixed field of a record of `opcode` lies inside `body`, so that
/// parsing it sizes nothing by a lie. Records of unknown opcodes are skipped by readers: fine.
pub fn check_fields(opcode: u8, body: &[u8]) -> Result<(), String> {
    let record = match opcode {
        OPCODE_HEADER => "header",
        OPCODE_SCHEMA => "schema",
        OPCODE_CHANNEL => "channel",
        OPCODE_CHUNK_INDEX => "chunk index",
        OPCODE_ATTACHMENT => "attachment",
        OPCODE_ATTACHMENT_INDEX => "attachment index",
        OPCODE_STATISTICS => "statistics",
        OPCODE_METADATA => "metadata",
        OPCODE_METADATA_INDEX => "metadata index",
        _ => return Ok(()),
    };
    let mut f = Fields { body, at: 0, record };
    match opcode {
        OPCODE_HEADER => {
            f.string("profile")?;
            f.string("library")?;
        }
        OPCODE_SCHEMA => {
            f.fixed(2, "id")?;
            f.string("name")?;
            f.string("encoding")?;
            f.string("data")?;
        }
        OPCODE_CHANNEL => {
            f.fixed(4, "id and schema id")?;
            f.string("topic")?;
            f.string("message encoding")?;
            f.map("metadata", None)?;
        }
        OPCODE_CHUNK_INDEX => {
            f.fixed(32, "times, chunk offset and length")?;
            f.map("message index offsets", Some(10))?;
            f.fixed(8, "message index length")?;
            f.string("compression")?;
            f.fixed(16, "compressed and uncompressed sizes")?;
        }
        OPCODE_ATTACHMENT => {
            f.fixed(16, "log and create times")?;
            f.string("name")?;
            f.string("media type")?;
            f.prefixed("data", true)?;
            f.fixed(4, "crc")?;
        }
        OPCODE_ATTACHMENT_INDEX => {
            f.fixed(40, "offset, length, times and data size")?;
            f.string("name")?;
            f.string("media type")?;
        }
        OPCODE_STATISTICS => {
            f.fixed(8 + 2 + 4 * 4 + 16, "counts and times")?;
            f.map("channel message counts", Some(10))?;
        }
        OPCODE_METADATA => {
            f.string("name")?;
            f.map("metadata", None)?;
        }
        _ => {
            f.fixed(16, "offset and length")?;
            f.string("name")?;
        }
    }
    Ok(())
}

/// A reader that counts the bytes handed on, so that an error of the streaming reader can say
/// how far into the file it was.
pub struct Tracked<R> {
    inner: R,
    consumed: Arc<AtomicU64>,
}

impl<R> Tracked<R> {
    /// The reader and a handle on its byte count.
    pub fn new(inner: R) -> (Self, Arc<AtomicU64>) {
        let consumed = Arc::new(AtomicU64::new(0));
        (Tracked { inner, consumed: consumed.clone() }, consumed)
    }
}

impl<R: Read> Read for Tracked<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.consumed.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/datasets/ros2_fr3.mcap");

    fn write(bytes: &[u8]) -> tempfile::NamedTempFile {
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), bytes).unwrap();
        file
    }

    /// Offsets of the top-level records of a well-formed file.
    fn records(bytes: &[u8]) -> Vec<(usize, u8)> {
        let mut out = Vec::new();
        let mut at = 8;
        while at + 9 <= bytes.len() {
            let len = u64_at(bytes, at + 1) as usize;
            out.push((at, bytes[at]));
            if bytes[at] == OPCODE_FOOTER {
                break;
            }
            at += 9 + len;
        }
        out
    }

    #[test]
    fn a_good_file_passes_and_bounds_its_records() {
        let bytes = std::fs::read(FIXTURE).unwrap();
        let layout = check(write(&bytes).path()).unwrap();
        assert_eq!(layout.file_bytes, bytes.len() as u64);
        assert!(layout.record_limit_bytes >= layout.file_bytes);
    }

    #[test]
    fn a_lying_record_length_is_refused_with_its_offset() {
        let mut bytes = std::fs::read(FIXTURE).unwrap();
        let (at_byte, _) = records(&bytes)[1];
        bytes[at_byte + 1..at_byte + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        let file = write(&bytes);
        let err = check(file.path()).unwrap_err().to_string();
        assert!(err.contains(&format!("byte {at_byte}:")) && err.contains("only"), "{err}");
    }

    #[test]
    fn an_absurd_uncompressed_size_is_refused_before_anything_allocates() {
        let mut bytes = std::fs::read(FIXTURE).unwrap();
        let (chunk, _) = *records(&bytes).iter().find(|(_, op)| *op == OPCODE_CHUNK).expect("a chunk");
        // The uncompressed size sits 16 bytes into the chunk body.
        let field = chunk + 9 + 16;
        bytes[field..field + 8].copy_from_slice(&5_764_629_513_354_871_129u64.to_le_bytes());
        let err = check(write(&bytes).path()).unwrap_err().to_string();
        assert!(err.contains(&format!("byte {chunk}:")) && err.contains("uncompressed"), "{err}");
    }

    #[test]
    fn a_string_longer_than_its_record_is_refused() {
        let mut bytes = std::fs::read(FIXTURE).unwrap();
        let (channel, _) = *records(&bytes).iter().find(|(_, op)| *op == OPCODE_CHANNEL).expect("a summary channel");
        // id, schema id, then the topic's u32 length.
        let field = channel + 9 + 4;
        bytes[field..field + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = check(write(&bytes).path()).unwrap_err().to_string();
        assert!(err.contains(&format!("byte {channel}:")) && err.contains("channel record: field topic"), "{err}");
        assert!(check_fields(OPCODE_ATTACHMENT, &[0u8; 30]).unwrap_err().contains("attachment record"));
        assert_eq!(check_fields(OPCODE_METADATA, &[1, 0, 0, 0, b'a', 0, 0, 0, 0]), Ok(()));
    }

    #[test]
    fn truncation_and_foreign_files_are_named() {
        let bytes = std::fs::read(FIXTURE).unwrap();
        let err = check(write(&bytes[..bytes.len() - 5]).path()).unwrap_err().to_string();
        assert!(err.contains("end magic") || err.contains("truncated"), "{err}");
        let err = check(write(b"PAR1 not an mcap").path()).unwrap_err().to_string();
        assert!(err.contains("MCAP magic"), "{err}");
    }
}
