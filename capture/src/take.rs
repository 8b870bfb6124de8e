//! The take directory (DESIGN.md §3) and its reader.
//!
//! ```text
//! takes/<take-id>/take.json            manifest, written atomically at start and at stop
//! takes/<take-id>/markers-NNN.arrows   Arrow IPC stream segments, one row per VICON frame
//! takes/<take-id>/headset-NNN.arrows   one row per headset sample
//! takes/<take-id>/events-NNN.arrows    one row per session event
//! takes/<take-id>/checksums.crc32c     one line per IPC message written: file, span, CRC32C
//! ```
//!
//! Host times in the segments map to UTC through the manifest as
//! `unix_ns = host_epoch_unix_ns + host_ns` (`start_unix_ns` is the take's start, not the
//! host clock's origin).
//!
//! Every segment is a complete Arrow IPC *stream* (one schema message, then record batches,
//! then, after a clean stop, the end-of-stream marker). A segment whose tail was cut off by a
//! crash is detected by walking the IPC framing ([`scan_segment`]) and reported as needing
//! repair ([`TakeError::NeedsRepair`]); `repair` cuts it at the last whole batch.
//!
//! Every message the recorder writes is also logged with its CRC32C in `checksums.crc32c`
//! ([`checksums`]); the reader checks each batch against it as it decodes, and a damaged
//! batch is [`TakeError::Damaged`], naming the segment and the batch.

pub mod checksums;

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use arrow_ipc::reader::StreamReader;
use lingo_schemas::{
    HeadsetSample, ManifestError, Record, SchemaError, SessionEvent, TakeManifest, ViconFrame,
};

use checksums::{CheckedReader, Mismatch, SegmentSums, TakeSums};

/// File name of the manifest inside a take directory.
pub const MANIFEST_FILE: &str = "take.json";
/// Extension of segment files.
pub const SEGMENT_EXT: &str = "arrows";
/// The IPC continuation marker that starts every encapsulated message.
const CONTINUATION: [u8; 4] = [0xFF; 4];

/// The three recorded streams of a take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stream {
    /// VICON frames (`markers-NNN.arrows`).
    Markers,
    /// Headset samples (`headset-NNN.arrows`).
    Headset,
    /// Session events (`events-NNN.arrows`).
    Events,
}

impl Stream {
    /// Every stream, in the order they are listed in the manifest.
    pub const ALL: [Stream; 3] = [Stream::Markers, Stream::Headset, Stream::Events];

    /// The file-name prefix and manifest name of this stream.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Markers => "markers",
            Stream::Headset => "headset",
            Stream::Events => "events",
        }
    }

    /// The segment file name for segment `index`, e.g. `markers-003.arrows`.
    pub fn segment_file_name(self, index: u32) -> String {
        format!("{}-{index:03}.{SEGMENT_EXT}", self.name())
    }

    /// Parses a segment file name back into its stream and index.
    pub fn parse_segment_file_name(name: &str) -> Option<(Stream, u32)> {
        let stem = name.strip_suffix(&format!(".{SEGMENT_EXT}"))?;
        let (prefix, digits) = stem.rsplit_once('-')?;
        if digits.len() < 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let stream = Stream::ALL.into_iter().find(|s| s.name() == prefix)?;
        Some((stream, digits.parse().ok()?))
    }
}

/// Why a take could not be read or repaired; every variant names the file (and byte offset).
#[derive(Debug, thiserror::Error)]
pub enum TakeError {
    /// An I/O error on a file of the take.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// The manifest is missing or invalid.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// A segment's tail is cut off (a crash during a write): run `lingo capture repair`.
    #[error(
        "{file}: truncated at byte {offset} ({reason}); the take needs repair (`lingo capture repair`)"
    )]
    NeedsRepair {
        /// The segment.
        file: String,
        /// Byte offset where the incomplete message starts (the last whole batch ends there).
        offset: u64,
        /// What is incomplete.
        reason: String,
    },
    /// A segment holds bytes that are not a valid IPC message at this offset.
    #[error("{file}: corrupt IPC stream at byte {offset}: {reason}")]
    Corrupt {
        /// The segment.
        file: String,
        /// Byte offset of the bad message.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A segment's schema message is itself incomplete or invalid: nothing in it can be read.
    #[error("{file}: unreadable segment, schema message at byte {offset}: {reason}")]
    Unreadable {
        /// The segment.
        file: String,
        /// Byte offset of the schema message (0).
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A batch decoded as Arrow but not as the lingo table it should be.
    #[error("{file}: batch {batch} at byte {offset}: {source}")]
    Schema {
        /// The segment.
        file: String,
        /// Batch index in the segment.
        batch: usize,
        /// Byte offset of the batch message.
        offset: u64,
        /// The decoding error (names row and field).
        source: Box<SchemaError>,
    },
    /// A message's bytes differ from the checksum the recorder logged for them.
    #[error("{file}: {what} at byte {offset} is damaged: {reason}")]
    Damaged {
        /// The segment.
        file: String,
        /// Which message: `schema message` or `batch N` (0-based within the segment).
        what: String,
        /// Byte offset of the message.
        offset: u64,
        /// The checksums that differ.
        reason: String,
    },
    /// Segment numbering has a hole (e.g. `markers-000` and `markers-002` but no `001`).
    #[error("{dir}: stream `{stream}` is missing segment {missing}")]
    MissingSegment {
        /// The take directory.
        dir: String,
        /// The stream.
        stream: &'static str,
        /// The missing file name.
        missing: String,
    },
}

impl TakeError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> TakeError {
        TakeError::Io { file: path.display().to_string(), source }
    }
}

/// The directory of one take and the paths inside it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TakeDir {
    root: PathBuf,
}

impl TakeDir {
    /// A take directory at `root` (not checked).
    pub fn new(root: impl Into<PathBuf>) -> TakeDir {
        TakeDir { root: root.into() }
    }

    /// `takes_root/<take_id>`.
    pub fn under(takes_root: &Path, take_id: &str) -> TakeDir {
        TakeDir::new(takes_root.join(take_id))
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Path of `take.json`.
    pub fn manifest_path(&self) -> PathBuf {
        self.root.join(MANIFEST_FILE)
    }

    /// Path of segment `index` of `stream`.
    pub fn segment_path(&self, stream: Stream, index: u32) -> PathBuf {
        self.root.join(stream.segment_file_name(index))
    }

    /// The segment files of `stream` present on disk, in index order; a hole in the numbering
    /// is an error (a segment was lost).
    pub fn segments(&self, stream: Stream) -> Result<Vec<PathBuf>, TakeError> {
        let entries = std::fs::read_dir(&self.root).map_err(|e| TakeError::io(&self.root, e))?;
        let mut found: Vec<u32> = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|e| TakeError::io(&self.root, e))?;
            let name = entry.file_name();
            if let Some((s, index)) = name.to_str().and_then(Stream::parse_segment_file_name)
                && s == stream
            {
                found.push(index);
            }
        }
        found.sort_unstable();
        for (expected, &index) in found.iter().enumerate() {
            if u32::try_from(expected).ok() != Some(index) {
                return Err(TakeError::MissingSegment {
                    dir: self.root.display().to_string(),
                    stream: stream.name(),
                    missing: stream.segment_file_name(u32::try_from(expected).unwrap_or(0)),
                });
            }
        }
        Ok(found.into_iter().map(|i| self.segment_path(stream, i)).collect())
    }
}

/// Writes `take.json` atomically: a temporary file in the same directory, fsync, rename over
/// the old manifest, fsync of the directory. A crash leaves either the old or the new manifest.
pub fn write_manifest_atomic(dir: &Path, manifest: &TakeManifest) -> Result<(), TakeError> {
    let final_path = dir.join(MANIFEST_FILE);
    let tmp_path = dir.join(format!("{MANIFEST_FILE}.tmp"));
    let text = manifest.to_json_pretty()?;
    let mut file = File::create(&tmp_path).map_err(|e| TakeError::io(&tmp_path, e))?;
    file.write_all(text.as_bytes()).map_err(|e| TakeError::io(&tmp_path, e))?;
    file.write_all(b"\n").map_err(|e| TakeError::io(&tmp_path, e))?;
    file.sync_all().map_err(|e| TakeError::io(&tmp_path, e))?;
    drop(file);
    std::fs::rename(&tmp_path, &final_path).map_err(|e| TakeError::io(&final_path, e))?;
    sync_dir(dir)
}

/// Fsyncs a directory so that a rename or a new file in it is durable.
pub fn sync_dir(dir: &Path) -> Result<(), TakeError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| TakeError::io(dir, e))?;
    dir_sync_probe::note(dir);
    Ok(())
}

/// Creates `dir` (and any missing directories above it) durably: after the creation each
/// new directory's parent is fsynced, and so is `dir`'s parent even if `dir` already existed
/// (a take made visible there must survive a power loss, not only its files).
pub fn create_dir_durable(dir: &Path) -> Result<(), TakeError> {
    let mut missing = Vec::new();
    let mut cur = Some(dir);
    while let Some(p) = cur {
        if p.as_os_str().is_empty() || p.exists() {
            break;
        }
        missing.push(p.to_path_buf());
        cur = p.parent();
    }
    std::fs::create_dir_all(dir).map_err(|e| TakeError::io(dir, e))?;
    let parent_of = |p: &Path| match p.parent() {
        Some(q) if !q.as_os_str().is_empty() => q.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Deepest first; `dir` itself is first when it was missing.
    let mut to_sync: Vec<PathBuf> = missing.iter().map(|p| parent_of(p)).collect();
    let own_parent = parent_of(dir);
    if !to_sync.contains(&own_parent) {
        to_sync.insert(0, own_parent);
    }
    for p in &to_sync {
        sync_dir(p)?;
    }
    Ok(())
}

/// A record of the directories [`sync_dir`] has fsynced, for tests and drills that check a
/// path is durable (a new take needs its parent directory synced, not only itself).
///
/// Nothing is recorded unless a [`DirSyncProbe`](dir_sync_probe::DirSyncProbe) is alive, so
/// the recorder pays one atomic load per directory sync. The record is process-wide: a test
/// looks only for paths under its own temporary directory.
pub mod dir_sync_probe {
    use std::path::{Path, PathBuf};
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};

    static ACTIVE: AtomicUsize = AtomicUsize::new(0);
    static SYNCED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    /// The most paths kept; older ones are dropped first.
    const CAP: usize = 100_000;

    pub(crate) fn note(dir: &Path) {
        if ACTIVE.load(Ordering::Acquire) == 0 {
            return;
        }
        let mut v = SYNCED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if v.len() >= CAP {
            v.drain(..CAP / 2);
        }
        v.push(dir.to_path_buf());
    }

    /// While alive, directory fsyncs are recorded.
    #[derive(Debug)]
    pub struct DirSyncProbe(());

    impl DirSyncProbe {
        /// Starts recording.
        pub fn start() -> Self {
            ACTIVE.fetch_add(1, Ordering::AcqRel);
            DirSyncProbe(())
        }

        /// Whether `dir` has been fsynced since any live probe started (compared after
        /// canonicalising both sides where possible).
        pub fn synced(&self, dir: &Path) -> bool {
            let want = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
            let v = SYNCED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            v.iter().any(|p| p == dir || std::fs::canonicalize(p).is_ok_and(|c| c == want))
        }
    }

    impl Drop for DirSyncProbe {
        fn drop(&mut self) {
            ACTIVE.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

/// Kind of an IPC message found in a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MessageKind {
    /// The schema message.
    Schema,
    /// A record batch.
    RecordBatch,
    /// Any other message type (dictionary batch, tensor); lingo writes none.
    Other,
}

/// One whole IPC message: where it starts and ends in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct MessageSpan {
    /// What it is.
    pub kind: MessageKind,
    /// Byte offset of its continuation marker.
    pub start: u64,
    /// Byte offset just past its body.
    pub end: u64,
    /// Rows, for a record batch (from its header).
    pub rows: u64,
}

/// How a segment's bytes end.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum SegmentTail {
    /// The file ends with the end-of-stream marker (a clean stop).
    Finished,
    /// The file ends at a message boundary without the marker (live, or killed between
    /// writes): nothing is lost.
    Open,
    /// The last message is incomplete from `offset` on.
    Truncated {
        /// Where the incomplete message starts.
        offset: u64,
        /// What is incomplete.
        reason: String,
    },
    /// Bytes from `offset` on are not a valid IPC message.
    Corrupt {
        /// Where the bad bytes start.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
}

/// The framing of one segment: whole messages and how the file ends.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct SegmentScan {
    /// The file (for messages).
    pub file: String,
    /// File length, bytes.
    pub len: u64,
    /// The whole messages, in order (the first is the schema message if the segment is
    /// readable at all).
    pub messages: Vec<MessageSpan>,
    /// How the bytes end.
    pub tail: SegmentTail,
}

impl SegmentScan {
    /// Offset just past the last whole message (where a repair cuts).
    pub fn valid_end(&self) -> u64 {
        self.messages.last().map_or(0, |m| m.end)
    }

    /// Bytes a repair keeps: everything for a finished or open segment, else the whole
    /// messages before the bad tail.
    pub fn keep_len(&self) -> u64 {
        match self.tail {
            SegmentTail::Finished | SegmentTail::Open => self.len,
            SegmentTail::Truncated { .. } | SegmentTail::Corrupt { .. } => self.valid_end(),
        }
    }

    /// Number of whole record batches.
    pub fn batches(&self) -> usize {
        self.messages.iter().filter(|m| m.kind == MessageKind::RecordBatch).count()
    }

    /// True when the schema message is whole, so the batches can be decoded.
    pub fn has_schema(&self) -> bool {
        self.messages.first().is_some_and(|m| m.kind == MessageKind::Schema)
    }
}

/// Walks the IPC stream framing of `bytes` (the whole file in memory); see [`scan_with`].
pub fn scan_segment(file: &str, bytes: &[u8]) -> SegmentScan {
    let mut read = |offset: u64, n: usize| -> std::io::Result<Vec<u8>> {
        let start = usize::try_from(offset).unwrap_or(usize::MAX).min(bytes.len());
        Ok(bytes[start..start.saturating_add(n).min(bytes.len())].to_vec())
    };
    // Reading from memory cannot fail.
    scan_with(file, bytes.len() as u64, &mut read).unwrap_or_else(|e| SegmentScan {
        file: file.to_string(),
        len: bytes.len() as u64,
        messages: Vec::new(),
        tail: SegmentTail::Corrupt { offset: 0, reason: e.to_string() },
    })
}

/// Walks the IPC stream framing of a segment file, reading only message prefixes and
/// metadata (bodies are skipped by their stated length), so a large segment scans quickly.
pub fn scan_segment_file(path: &Path) -> Result<SegmentScan, TakeError> {
    let mut file = File::open(path).map_err(|e| TakeError::io(path, e))?;
    let len = file.metadata().map_err(|e| TakeError::io(path, e))?.len();
    let mut read = |offset: u64, n: usize| -> std::io::Result<Vec<u8>> {
        file.seek(SeekFrom::Start(offset))?;
        let mut buf = Vec::with_capacity(n);
        (&mut file).take(n as u64).read_to_end(&mut buf)?;
        Ok(buf)
    };
    scan_with(&path.display().to_string(), len, &mut read).map_err(|e| TakeError::io(path, e))
}

/// Walks the IPC stream framing message by message: continuation marker `0xFFFFFFFF`,
/// little-endian metadata length, the `Message` flatbuffer (verified), then the body whose
/// length the message header states. `read(offset, n)` returns up to `n` bytes at `offset`
/// (fewer only at the end of the file). Never panics on any input.
pub fn scan_with(
    file: &str,
    len: u64,
    read: &mut dyn FnMut(u64, usize) -> std::io::Result<Vec<u8>>,
) -> std::io::Result<SegmentScan> {
    let mut messages = Vec::new();
    let mut pos = 0u64;
    let truncated = |pos: u64, reason: String| SegmentTail::Truncated { offset: pos, reason };
    let corrupt = |pos: u64, reason: String| SegmentTail::Corrupt { offset: pos, reason };
    let tail = loop {
        let remaining = len - pos;
        if remaining == 0 {
            break SegmentTail::Open;
        }
        let prefix = read(pos, 8)?;
        if prefix.len() < 8 {
            // A piece of a continuation marker and length (or of the end-of-stream marker).
            let prefix_ok = prefix.iter().take(4).all(|&b| b == 0xFF);
            break if prefix_ok {
                truncated(pos, format!("{} of 8 bytes of a message prefix", prefix.len()))
            } else {
                corrupt(pos, "expected the continuation marker 0xFFFFFFFF".into())
            };
        }
        if prefix[..4] != CONTINUATION {
            break corrupt(pos, "expected the continuation marker 0xFFFFFFFF".into());
        }
        let meta_len = i32::from_le_bytes([prefix[4], prefix[5], prefix[6], prefix[7]]);
        if meta_len == 0 {
            break if pos + 8 == len {
                SegmentTail::Finished
            } else {
                corrupt(pos + 8, format!("{} bytes after the end-of-stream marker", len - pos - 8))
            };
        }
        let Ok(meta_len) = u64::try_from(meta_len) else {
            break corrupt(pos, format!("negative metadata length {meta_len}"));
        };
        let meta_start = pos + 8;
        let meta_end = meta_start + meta_len;
        if meta_end > len {
            break truncated(
                pos,
                format!("metadata of {meta_len} bytes, only {} present", len - meta_start),
            );
        }
        let meta = read(meta_start, meta_len as usize)?;
        let message = match arrow_ipc::root_as_message(&meta) {
            Ok(m) => m,
            Err(e) => break corrupt(pos, format!("invalid message flatbuffer: {e}")),
        };
        let body_len = message.bodyLength();
        let Ok(body) = u64::try_from(body_len) else {
            break corrupt(pos, format!("negative body length {body_len}"));
        };
        let (kind, rows) = match message.header_type() {
            arrow_ipc::MessageHeader::Schema => (MessageKind::Schema, 0),
            arrow_ipc::MessageHeader::RecordBatch => (
                MessageKind::RecordBatch,
                message.header_as_record_batch().map_or(0, |b| b.length().max(0) as u64),
            ),
            _ => (MessageKind::Other, 0),
        };
        if messages.is_empty() && kind != MessageKind::Schema {
            break corrupt(pos, "the first message is not a schema message".into());
        }
        if !messages.is_empty() && kind == MessageKind::Schema {
            break corrupt(pos, "a second schema message".into());
        }
        let Some(end) = meta_end.checked_add(body).filter(|&e| e <= len) else {
            break truncated(
                pos,
                format!("message body of {body} bytes, only {} present", len - meta_end),
            );
        };
        messages.push(MessageSpan { kind, start: pos, end, rows });
        pos = end;
    };
    Ok(SegmentScan { file: file.to_string(), len, messages, tail })
}

/// Reads a segment file whole.
pub fn read_segment_bytes(path: &Path) -> Result<Vec<u8>, TakeError> {
    std::fs::read(path).map_err(|e| TakeError::io(path, e))
}

/// Checks a scan for a readable segment: a schema message and no bad tail.
pub fn check_scan(scan: &SegmentScan) -> Result<(), TakeError> {
    let file = scan.file.clone();
    if !scan.has_schema() {
        let reason = match &scan.tail {
            SegmentTail::Truncated { reason, .. } | SegmentTail::Corrupt { reason, .. } => {
                reason.clone()
            }
            _ => "empty file, no schema message".into(),
        };
        return Err(TakeError::Unreadable { file, offset: 0, reason });
    }
    match &scan.tail {
        SegmentTail::Finished | SegmentTail::Open => Ok(()),
        SegmentTail::Truncated { offset, reason } => {
            Err(TakeError::NeedsRepair { file, offset: *offset, reason: reason.clone() })
        }
        SegmentTail::Corrupt { offset, reason } => {
            Err(TakeError::Corrupt { file, offset: *offset, reason: reason.clone() })
        }
    }
}

/// Decodes, one by one, the record batches of the whole messages of a scanned segment file
/// and hands each to `f` with its index and the byte offset of its message. Each message with
/// a logged checksum in `sums` is checked as it is read. Errors name the file and the offset
/// of the batch that fails.
pub fn for_each_batch(
    path: &Path,
    scan: &SegmentScan,
    sums: Option<&SegmentSums>,
    mut f: impl FnMut(usize, u64, RecordBatch) -> Result<(), TakeError>,
) -> Result<(), TakeError> {
    let file = &scan.file;
    let handle = File::open(path).map_err(|e| TakeError::io(path, e))?;
    let limited = BufReader::with_capacity(1 << 20, handle.take(scan.valid_end()));
    let empty = SegmentSums::default();
    let mut checked = CheckedReader::new(limited, sums.unwrap_or(&empty));
    let damaged = |m: Mismatch, what: String| TakeError::Damaged {
        file: file.clone(),
        what,
        offset: m.start,
        reason: format!("crc32c logged {:08x}, found {:08x}", m.expected, m.found),
    };
    let opened = StreamReader::try_new(&mut checked, None);
    let mut reader = match opened {
        Ok(r) => r,
        Err(e) => {
            if let Some(m) = checked.mismatch() {
                return Err(damaged(m, "schema message".into()));
            }
            let reason = e.to_string();
            return Err(TakeError::Unreadable { file: file.clone(), offset: 0, reason });
        }
    };
    let offsets = scan.messages.iter().filter(|m| m.kind == MessageKind::RecordBatch);
    for (k, span) in offsets.enumerate() {
        let offset = span.start;
        match reader.next() {
            Some(Ok(batch)) => f(k, offset, batch)?,
            Some(Err(e)) => {
                if let Some(m) = reader.get_ref().mismatch() {
                    return Err(damaged(m, format!("batch {k}")));
                }
                return Err(TakeError::Corrupt {
                    file: file.clone(),
                    offset,
                    reason: format!("batch {k} does not decode: {e}"),
                });
            }
            None => {
                return Err(TakeError::Corrupt {
                    file: file.clone(),
                    offset,
                    reason: format!("batch {k} missing from the decoded stream"),
                });
            }
        }
    }
    Ok(())
}

/// A message of a segment whose bytes differ from their logged checksum.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DamagedMessage {
    /// The segment file.
    pub file: String,
    /// Batch index within the segment (`None` for the schema message).
    pub batch: Option<usize>,
    /// Byte range of the message.
    pub start: u64,
    /// End of the message.
    pub end: u64,
    /// Rows its header states (0 for the schema message).
    pub rows: u64,
}

/// What checking a segment against its logged checksums found.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct SegmentCheck {
    /// Messages whose checksum matches.
    pub verified: usize,
    /// Messages whose bytes differ from the logged checksum.
    pub damaged: Vec<DamagedMessage>,
    /// Batch indices with no logged checksum (a crash between a batch's sync and its log
    /// line leaves the last ones so).
    pub unchecked: Vec<usize>,
}

/// Reads every whole message of a scanned segment and compares its CRC32C with `sums`.
pub fn verify_segment(
    path: &Path,
    scan: &SegmentScan,
    sums: &SegmentSums,
) -> Result<SegmentCheck, TakeError> {
    let mut file = File::open(path).map_err(|e| TakeError::io(path, e))?;
    let mut check = SegmentCheck::default();
    let mut batch = 0usize;
    let mut buf = Vec::new();
    for m in &scan.messages {
        let index = (m.kind == MessageKind::RecordBatch).then_some(batch);
        batch += usize::from(index.is_some());
        let Some(logged) = sums.get(m.start).filter(|s| s.end == m.end) else {
            check.unchecked.extend(index);
            continue;
        };
        buf.resize(usize::try_from(m.end - m.start).unwrap_or(0), 0);
        file.seek(SeekFrom::Start(m.start))
            .and_then(|_| file.read_exact(&mut buf))
            .map_err(|e| TakeError::io(path, e))?;
        if checksums::crc_of(&buf) == logged.crc {
            check.verified += 1;
        } else {
            check.damaged.push(DamagedMessage {
                file: scan.file.clone(),
                batch: index,
                start: m.start,
                end: m.end,
                rows: m.rows,
            });
        }
    }
    Ok(check)
}

/// One segment as opened: its path, framing and rows.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SegmentInfo {
    /// The stream it belongs to.
    pub stream: Stream,
    /// File path.
    pub path: PathBuf,
    /// Framing.
    pub scan: SegmentScan,
    /// Rows in its batches (from the batch headers).
    pub rows: u64,
    /// Its logged checksums; `None` when the take has no checksum log (written before it).
    pub sums: Option<SegmentSums>,
}

impl SegmentInfo {
    /// Decodes this segment's rows.
    pub fn read_rows<T: Record>(&self) -> Result<Vec<T>, TakeError> {
        let mut out = Vec::new();
        let file = self.path.display().to_string();
        for_each_batch(&self.path, &self.scan, self.sums.as_ref(), |k, offset, batch| {
            let rows = T::from_record_batch(&batch).map_err(|source| TakeError::Schema {
                file: file.clone(),
                batch: k,
                offset,
                source: Box::new(source),
            })?;
            out.extend(rows);
            Ok(())
        })?;
        Ok(out)
    }
}

/// A take opened for reading: the manifest and the framing of every segment, checked whole.
/// Rows are decoded on request (per stream, or per segment for long takes).
#[derive(Debug, Clone)]
pub struct TakeReader {
    dir: TakeDir,
    manifest: TakeManifest,
    segments: Vec<SegmentInfo>,
}

impl TakeReader {
    /// Opens a take: loads `take.json` and scans every segment's framing. A truncated tail is
    /// [`TakeError::NeedsRepair`] naming the file and offset; bad bytes are
    /// [`TakeError::Corrupt`] or, in a schema message, [`TakeError::Unreadable`].
    pub fn open(dir: impl AsRef<Path>) -> Result<TakeReader, TakeError> {
        let dir = TakeDir::new(dir.as_ref());
        let manifest = TakeManifest::load(&dir.manifest_path())?;
        let sums = TakeSums::load(dir.root())?;
        let mut segments = Vec::new();
        for stream in Stream::ALL {
            for path in dir.segments(stream)? {
                let scan = scan_segment_file(&path)?;
                check_scan(&scan)?;
                let rows = scan.messages.iter().map(|m| m.rows).sum();
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                let sums = sums.as_ref().map(|s| s.segment(name));
                segments.push(SegmentInfo { stream, path, scan, rows, sums });
            }
        }
        Ok(TakeReader { dir, manifest, segments })
    }

    /// The take directory.
    pub fn dir(&self) -> &TakeDir {
        &self.dir
    }

    /// The manifest.
    pub fn manifest(&self) -> &TakeManifest {
        &self.manifest
    }

    /// True when the take has a checksum log (takes written before it have none).
    pub fn has_checksums(&self) -> bool {
        self.segments.iter().any(|s| s.sums.is_some())
            || self.dir.root().join(checksums::CHECKSUM_FILE).is_file()
    }

    /// The segments, per stream in index order.
    pub fn segments(&self) -> impl Iterator<Item = &SegmentInfo> {
        self.segments.iter()
    }

    /// The segments of one stream, in index order.
    pub fn stream_segments(&self, stream: Stream) -> impl Iterator<Item = &SegmentInfo> {
        self.segments.iter().filter(move |s| s.stream == stream)
    }

    /// Rows of one stream (from the batch headers, without decoding).
    pub fn row_count(&self, stream: Stream) -> u64 {
        self.stream_segments(stream).map(|s| s.rows).sum()
    }

    fn rows<T: Record>(&self, stream: Stream) -> Result<Vec<T>, TakeError> {
        let mut out = Vec::new();
        for info in self.stream_segments(stream) {
            out.extend(info.read_rows::<T>()?);
        }
        Ok(out)
    }

    /// Every VICON frame of the take, in recorded order.
    pub fn vicon_frames(&self) -> Result<Vec<ViconFrame>, TakeError> {
        self.rows(Stream::Markers)
    }

    /// Every headset sample, in recorded order.
    pub fn headset_samples(&self) -> Result<Vec<HeadsetSample>, TakeError> {
        self.rows(Stream::Headset)
    }

    /// Every session event, in recorded order.
    pub fn events(&self) -> Result<Vec<SessionEvent>, TakeError> {
        self.rows(Stream::Events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_names_round_trip() {
        for s in Stream::ALL {
            for i in [0, 7, 999, 1234] {
                assert_eq!(Stream::parse_segment_file_name(&s.segment_file_name(i)), Some((s, i)));
            }
        }
        assert_eq!(Stream::parse_segment_file_name("markers-01.arrows"), None);
        assert_eq!(Stream::parse_segment_file_name("markers-001.arrows.tmp"), None);
        assert_eq!(Stream::parse_segment_file_name("other-001.arrows"), None);
    }

    #[test]
    fn scan_never_panics_on_short_or_garbage_input() {
        for n in 0..64usize {
            let ones = vec![0xFFu8; n];
            let _ = scan_segment("x", &ones);
            let seq: Vec<u8> = (0..n as u8).collect();
            let _ = scan_segment("x", &seq);
        }
        assert_eq!(scan_segment("x", &[]).tail, SegmentTail::Open);
        assert!(!scan_segment("x", &[]).has_schema());
    }
}
