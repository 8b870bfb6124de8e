//! Per-message integrity of segments: the take's checksum log `checksums.crc32c`.
//!
//! The recorder appends one line per IPC message it writes (each segment's schema message and
//! every record batch) and syncs the log right after the segments:
//!
//! ```text
//! <segment file> <start byte> <end byte> <crc32c, 8 hex digits>
//! ```
//!
//! The CRC32C (Castagnoli) covers the message's bytes `start..end`, from its continuation
//! marker to the end of its body, exactly the span [`scan_with`](super::scan_with) finds. A
//! later line for the same file and start wins (repair appends lines for messages it moves).
//! A last line without its newline is a write cut by a crash and is ignored. Takes written
//! before the log existed have no file: their segments read as before, unchecked.

use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::TakeError;

/// File name of the checksum log inside a take directory.
pub const CHECKSUM_FILE: &str = "checksums.crc32c";

/// The checksum of one message of a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct MessageSum {
    /// Byte offset of the message's continuation marker.
    pub start: u64,
    /// Byte offset just past its body.
    pub end: u64,
    /// CRC32C of the bytes `start..end`.
    pub crc: u32,
}

/// The checksums of one segment, by message start offset.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct SegmentSums {
    by_start: BTreeMap<u64, MessageSum>,
}

impl SegmentSums {
    /// The checksum of the message starting at `start`, if one was logged.
    pub fn get(&self, start: u64) -> Option<MessageSum> {
        self.by_start.get(&start).copied()
    }

    /// Number of logged messages.
    pub fn len(&self) -> usize {
        self.by_start.len()
    }

    /// True when nothing is logged for the segment.
    pub fn is_empty(&self) -> bool {
        self.by_start.is_empty()
    }

    /// The logged messages in offset order.
    pub fn iter(&self) -> impl Iterator<Item = &MessageSum> {
        self.by_start.values()
    }

    /// Start offsets of logged messages after `offset`, in order (where a walk of the framing
    /// can resume after bytes that are no message).
    pub fn starts_after(&self, offset: u64) -> impl Iterator<Item = u64> + '_ {
        self.by_start.range(offset + 1..).map(|(&s, _)| s)
    }
}

/// The checksum log of a take, per segment file name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TakeSums {
    by_file: HashMap<String, SegmentSums>,
}

impl TakeSums {
    /// Loads `dir/checksums.crc32c`; `None` when the take has no log (written before it).
    pub fn load(dir: &Path) -> Result<Option<TakeSums>, TakeError> {
        let path = dir.join(CHECKSUM_FILE);
        let mut text = String::new();
        match File::open(&path) {
            Ok(mut f) => f.read_to_string(&mut text).map_err(|e| TakeError::io(&path, e))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(TakeError::io(&path, e)),
        };
        Self::parse(&path, &text).map(Some)
    }

    fn parse(path: &Path, text: &str) -> Result<TakeSums, TakeError> {
        let mut sums = TakeSums::default();
        // Only lines ended by a newline were written whole.
        let whole = text.rfind('\n').map_or("", |k| &text[..k]);
        for (k, line) in whole.lines().enumerate() {
            let bad = |why: &str| TakeError::Corrupt {
                file: path.display().to_string(),
                offset: 0,
                reason: format!("line {}: {why}: {line:?}", k + 1),
            };
            let fields: Vec<&str> = line.split(' ').collect();
            let [file, start, end, crc] = fields[..] else {
                return Err(bad("expected `<file> <start> <end> <crc32c>`"));
            };
            let start: u64 = start.parse().map_err(|_| bad("bad start offset"))?;
            let end: u64 = end.parse().map_err(|_| bad("bad end offset"))?;
            let crc = u32::from_str_radix(crc, 16).map_err(|_| bad("bad crc32c"))?;
            if end <= start {
                return Err(bad("end offset not after start"));
            }
            sums.by_file
                .entry(file.to_string())
                .or_default()
                .by_start
                .insert(start, MessageSum { start, end, crc });
        }
        Ok(sums)
    }

    /// Every segment file with logged checksums, sorted by name.
    pub fn files(&self) -> Vec<(&str, &SegmentSums)> {
        let mut v: Vec<(&str, &SegmentSums)> =
            self.by_file.iter().map(|(k, v)| (k.as_str(), v)).collect();
        v.sort_by_key(|(k, _)| *k);
        v
    }

    /// The checksums of the segment named `file` (empty when none were logged).
    pub fn segment(&self, file: &str) -> SegmentSums {
        self.by_file.get(file).cloned().unwrap_or_default()
    }
}

/// One line of the log.
pub fn log_line(file: &str, sum: &MessageSum) -> String {
    format!("{file} {} {} {:08x}\n", sum.start, sum.end, sum.crc)
}

/// Appends lines to a take's checksum log and syncs it (repair; the recorder keeps its own
/// handle open).
pub fn append_sums(dir: &Path, lines: &[String]) -> Result<(), TakeError> {
    if lines.is_empty() {
        return Ok(());
    }
    let path: PathBuf = dir.join(CHECKSUM_FILE);
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|e| TakeError::io(&path, e))?;
    f.write_all(lines.concat().as_bytes()).map_err(|e| TakeError::io(&path, e))?;
    f.sync_data().map_err(|e| TakeError::io(&path, e))
}

/// A checksum that does not match its message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mismatch {
    /// The message.
    pub start: u64,
    /// The logged checksum.
    pub expected: u32,
    /// The checksum of the bytes on disk.
    pub found: u32,
}

/// A reader over a segment's bytes that checks each logged message's CRC32C as the bytes
/// pass: a read never crosses a message end, and the read that completes a message whose
/// checksum differs fails (and the mismatch is kept for the caller's error).
pub struct CheckedReader<R> {
    inner: R,
    pos: u64,
    /// Logged messages not yet reached, in order.
    pending: std::collections::VecDeque<MessageSum>,
    /// The logged message being read, and the CRC of its bytes so far.
    active: Option<(MessageSum, u32)>,
    mismatch: Option<Mismatch>,
}

impl<R: Read> CheckedReader<R> {
    /// Wraps `inner`, positioned at byte 0 of the segment.
    pub fn new(inner: R, sums: &SegmentSums) -> Self {
        CheckedReader {
            inner,
            pos: 0,
            pending: sums.by_start.values().copied().collect(),
            active: None,
            mismatch: None,
        }
    }

    /// The first mismatch seen, if any.
    pub fn mismatch(&self) -> Option<Mismatch> {
        self.mismatch
    }

    /// Starts the logged message that begins here, dropping any whose start was passed
    /// inside another message (stale lines of a rewritten segment).
    fn activate(&mut self) {
        if self.active.is_some() {
            return;
        }
        while self.pending.front().is_some_and(|m| m.start < self.pos) {
            self.pending.pop_front();
        }
        if self.pending.front().is_some_and(|m| m.start == self.pos) {
            self.active = self.pending.pop_front().map(|m| (m, 0));
        }
    }
}

impl<R: Read> Read for CheckedReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if let Some(m) = self.mismatch {
            return Err(mismatch_error(&m));
        }
        self.activate();
        let room = |to: u64, pos: u64| usize::try_from(to - pos).unwrap_or(usize::MAX);
        let limit = match (&self.active, self.pending.front()) {
            (Some((m, _)), _) => room(m.end, self.pos),
            // Stop at the next logged message's start, so its CRC starts there.
            (None, Some(next)) => room(next.start, self.pos),
            (None, None) => buf.len(),
        }
        .min(buf.len());
        let n = self.inner.read(&mut buf[..limit])?;
        self.pos += n as u64;
        let Some((m, crc)) = self.active.as_mut() else {
            return Ok(n);
        };
        *crc = crc32c::crc32c_append(*crc, &buf[..n]);
        if self.pos == m.end {
            let (m, crc) = (*m, *crc);
            self.active = None;
            if crc != m.crc {
                let bad = Mismatch { start: m.start, expected: m.crc, found: crc };
                self.mismatch = Some(bad);
                return Err(mismatch_error(&bad));
            }
        }
        Ok(n)
    }
}

fn mismatch_error(m: &Mismatch) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!(
            "checksum mismatch in the message at byte {}: logged {:08x}, found {:08x}",
            m.start, m.expected, m.found
        ),
    )
}

/// CRC32C of `bytes`.
pub fn crc_of(bytes: &[u8]) -> u32 {
    crc32c::crc32c(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_ignores_a_torn_last_line_and_last_line_wins() {
        let p = Path::new("x");
        let text = "m.arrows 0 10 0000000a\nm.arrows 10 30 0000001e\nm.arrows 0 10 000000ff\nm.ar";
        let sums = TakeSums::parse(p, text).unwrap();
        let seg = sums.segment("m.arrows");
        assert_eq!(seg.len(), 2);
        assert_eq!(seg.get(0).unwrap().crc, 0xff);
        assert!(TakeSums::parse(p, "m.arrows 5 x 00\n").is_err());
        assert!(sums.segment("other").is_empty());
    }

    #[test]
    fn checked_reader_passes_good_bytes_and_names_the_bad_message() {
        let bytes: Vec<u8> = (0..100u8).collect();
        let spans = [(0u64, 40u64), (40, 100)];
        let mut sums = SegmentSums::default();
        for (a, b) in spans {
            let crc = crc_of(&bytes[a as usize..b as usize]);
            sums.by_start.insert(a, MessageSum { start: a, end: b, crc });
        }
        let mut out = Vec::new();
        CheckedReader::new(&bytes[..], &sums).read_to_end(&mut out).unwrap();
        assert_eq!(out, bytes);
        let mut bad = bytes.clone();
        bad[57] ^= 0x10;
        let mut r = CheckedReader::new(&bad[..], &sums);
        let err = r.read_to_end(&mut Vec::new()).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidData);
        assert_eq!(r.mismatch().map(|m| m.start), Some(40));
    }
}
