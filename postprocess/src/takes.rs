//! Reading raw takes (DESIGN.md §3): `take.json` plus the Arrow IPC stream segments
//! `markers-NNN.arrows`, `headset-NNN.arrows` and `events-NNN.arrows`.
//!
//! This is a small pure reader on the `schemas` types, so that post-processing does not depend
//! on the capture daemon. It reads whole segments; a segment whose tail was cut by a crash
//! fails with the file and the batch where decoding stopped (repair it with
//! `lingo capture repair` first), and the take is reported as bad. Each message is checked
//! against the take's checksum log (`checksums.crc32c`, [`lingo_schemas::checksums`]) as it is
//! read, so a damaged batch fails the take naming the segment and the batch; a take without
//! the log (written before it) reads unchecked.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use arrow_ipc::reader::StreamReader;
use lingo_schemas::checksums::{CheckedReader, ChecksumLogError, Mismatch, SegmentSums, TakeSums};
use lingo_schemas::{HeadsetSample, Record, SessionEvent, TakeManifest, ViconFrame};
use sha2::{Digest, Sha256};

use crate::events::TakeEvents;

/// File name of a take's manifest.
pub const MANIFEST_FILE: &str = "take.json";

/// Why a take could not be read; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum TakeReadError {
    /// An I/O error.
    #[error("{file}: {source}")]
    Io {
        /// The file or directory.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// The manifest is missing or invalid.
    #[error(transparent)]
    Manifest(#[from] lingo_schemas::ManifestError),
    /// A segment is no valid Arrow IPC stream (or is cut off).
    #[error("{file}: batch {batch}: not a readable Arrow IPC stream: {reason}")]
    Ipc {
        /// The segment.
        file: String,
        /// Index of the batch where reading failed.
        batch: usize,
        /// Arrow's description.
        reason: String,
    },
    /// A message's bytes differ from the checksum the recorder logged for them.
    #[error(
        "{file}: {what} at byte {offset} is damaged (crc32c logged {expected:08x}, found \
         {found:08x}); `lingo capture repair` cuts it"
    )]
    Damaged {
        /// The segment.
        file: String,
        /// Which message: `schema message` or `batch N` (0-based within the segment).
        what: String,
        /// Byte offset of the message.
        offset: u64,
        /// The logged checksum.
        expected: u32,
        /// The checksum of the bytes on disk.
        found: u32,
    },
    /// The take's checksum log is unreadable or not in its format.
    #[error(transparent)]
    ChecksumLog(#[from] ChecksumLogError),
    /// A batch is Arrow but not the lingo table it should hold.
    #[error("{file}: batch {batch}: {source}")]
    Schema {
        /// The segment.
        file: String,
        /// Batch index.
        batch: usize,
        /// The decoding error (names row and field).
        source: Box<lingo_schemas::SchemaError>,
    },
    /// Segment numbering has a hole.
    #[error("{dir}: stream `{stream}` has no segment {missing} but later ones")]
    MissingSegment {
        /// The take directory.
        dir: String,
        /// Stream name.
        stream: &'static str,
        /// The missing file name.
        missing: String,
    },
    /// The take has no marker frames at all.
    #[error("{dir}: no marker frames (markers-NNN.arrows empty or absent)")]
    NoFrames {
        /// The take directory.
        dir: String,
    },
}

fn io(path: &Path, source: std::io::Error) -> TakeReadError {
    TakeReadError::Io { file: path.display().to_string(), source }
}

/// A raw take read into memory.
#[derive(Debug, Clone)]
pub struct RawTake {
    /// The take directory.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: TakeManifest,
    /// VICON frames in file order.
    pub frames: Vec<ViconFrame>,
    /// Headset samples in file order.
    pub headset: Vec<HeadsetSample>,
    /// Session events in file order.
    pub events: Vec<SessionEvent>,
}

/// The segment files of `stream` (`markers`, `headset`, `events`) in `dir`, in index order.
pub fn segment_files(dir: &Path, stream: &'static str) -> Result<Vec<PathBuf>, TakeReadError> {
    let mut found: Vec<(u32, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| io(dir, e))? {
        let entry = entry.map_err(|e| io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(stem) = name.strip_suffix(".arrows") else { continue };
        let Some((prefix, digits)) = stem.rsplit_once('-') else { continue };
        if prefix != stream || digits.len() < 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Ok(index) = digits.parse::<u32>() {
            found.push((index, entry.path()));
        }
    }
    found.sort();
    for (expected, (index, _)) in found.iter().enumerate() {
        if u32::try_from(expected).ok() != Some(*index) {
            return Err(TakeReadError::MissingSegment {
                dir: dir.display().to_string(),
                stream,
                missing: format!("{stream}-{expected:03}.arrows"),
            });
        }
    }
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// Reads every row of one segment file as records of `T`, checking each message logged in
/// `sums` (the segment's lines of the take's checksum log; `None` for a take without one).
pub fn read_segment<T: Record>(
    path: &Path,
    sums: Option<&SegmentSums>,
) -> Result<Vec<T>, TakeReadError> {
    let file_name = path.display().to_string();
    let file = File::open(path).map_err(|e| io(path, e))?;
    let empty = SegmentSums::default();
    let mut checked = CheckedReader::new(BufReader::new(file), sums.unwrap_or(&empty));
    let damaged = |m: Mismatch, what: String| TakeReadError::Damaged {
        file: file_name.clone(),
        what,
        offset: m.start,
        expected: m.expected,
        found: m.found,
    };
    let mut reader = match StreamReader::try_new(&mut checked, None) {
        Ok(r) => r,
        Err(e) => {
            if let Some(m) = checked.mismatch() {
                return Err(damaged(m, "schema message".into()));
            }
            let reason = e.to_string();
            return Err(TakeReadError::Ipc { file: file_name.clone(), batch: 0, reason });
        }
    };
    let mut rows = Vec::new();
    let mut batch = 0usize;
    while let Some(next) = reader.next() {
        let b = match next {
            Ok(b) => b,
            Err(e) => {
                if let Some(m) = reader.get_ref().mismatch() {
                    return Err(damaged(m, format!("batch {batch}")));
                }
                let reason = e.to_string();
                return Err(TakeReadError::Ipc { file: file_name.clone(), batch, reason });
            }
        };
        let decoded = T::from_record_batch(&b).map_err(|e| TakeReadError::Schema {
            file: file_name.clone(),
            batch,
            source: Box::new(e),
        })?;
        rows.extend(decoded);
        batch += 1;
    }
    Ok(rows)
}

fn read_stream<T: Record>(
    dir: &Path,
    stream: &'static str,
    sums: Option<&TakeSums>,
) -> Result<Vec<T>, TakeReadError> {
    let mut rows = Vec::new();
    for f in segment_files(dir, stream)? {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let seg = sums.map(|s| s.segment(name));
        rows.extend(read_segment::<T>(&f, seg.as_ref())?);
    }
    Ok(rows)
}

impl RawTake {
    /// Reads a take directory: manifest and all three streams, each message checked against
    /// the take's checksum log where it has one.
    pub fn read(dir: &Path) -> Result<RawTake, TakeReadError> {
        let manifest = TakeManifest::load(&dir.join(MANIFEST_FILE))?;
        let sums = TakeSums::load(dir)?;
        let frames: Vec<ViconFrame> = read_stream(dir, "markers", sums.as_ref())?;
        if frames.is_empty() {
            return Err(TakeReadError::NoFrames { dir: dir.display().to_string() });
        }
        let headset = read_stream(dir, "headset", sums.as_ref())?;
        let events = read_stream(dir, "events", sums.as_ref())?;
        Ok(RawTake { dir: dir.to_path_buf(), manifest, frames, headset, events })
    }
}

/// The take directories under `root`, sorted by name (so that shards and reports are
/// stable): every direct subdirectory holding a `take.json` or any `.arrows` segment. A
/// folder of segments whose `take.json` is lost is listed so that it fails and is reported,
/// not skipped in silence; folders with neither are not takes.
pub fn list_takes(root: &Path) -> Result<Vec<PathBuf>, TakeReadError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(root).map_err(|e| io(root, e))? {
        let entry = entry.map_err(|e| io(root, e))?;
        let path = entry.path();
        if path.is_dir() && (path.join(MANIFEST_FILE).is_file() || has_segments(&path)) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

/// Whether a folder holds any Arrow IPC segment (`*.arrows`).
fn has_segments(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .is_ok_and(|it| it.flatten().any(|e| e.path().extension().is_some_and(|x| x == "arrows")))
}

/// SHA-256 over a take's effective inputs, what post-processing reads of it: the manifest
/// without its wall-clock and file bookkeeping (`start_unix_ns`, `stop_unix_ns`,
/// `host_epoch_unix_ns`, `segments`), every marker frame without its host stamps, and the
/// instruction advances and hand marks at their times on the take's own timeline
/// (`time_of`: host ns to seconds from the first frame, as the pipeline places them).
///
/// A change that can change the store changes the hash; the host clock and the recorder's
/// batch and segment boundaries do not. So a seeded simulation recorded twice unpaced (whose
/// frames arrive at other host times) makes the same store, byte for byte.
pub fn effective_input_hash(
    take: &RawTake,
    events: &TakeEvents,
    time_of: impl Fn(i64) -> f64,
) -> Result<String, serde_json::Error> {
    let mut h = Sha256::new();
    let mut put = |bytes: &[u8]| {
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    let mut manifest = serde_json::to_value(&take.manifest)?;
    if let Some(m) = manifest.as_object_mut() {
        for key in ["start_unix_ns", "stop_unix_ns", "host_epoch_unix_ns", "segments"] {
            m.remove(key);
        }
    }
    put(&serde_json::to_vec(&manifest)?);
    for f in &take.frames {
        let unstamped = ViconFrame { host_receive_ns: 0, est_capture_ns: 0, ..f.clone() };
        put(&serde_json::to_vec(&unstamped)?);
    }
    for (t, instruction) in &events.advances {
        put(&time_of(*t).to_le_bytes());
        put(&serde_json::to_vec(instruction)?);
    }
    for m in &events.marks {
        put(&time_of(m.host_ns).to_le_bytes());
        put(&serde_json::to_vec(&(m.grasp, m.hand, &m.object_id))?);
    }
    Ok(hex::encode(h.finalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_take_folder_without_take_json_is_listed_so_that_it_is_reported() {
        // issue 15 item 18: such a folder was skipped and never reported
        let root = tempfile::tempdir().unwrap();
        for (name, file) in [("a", MANIFEST_FILE), ("b", "markers-000.arrows"), ("c", "notes.txt")]
        {
            std::fs::create_dir_all(root.path().join(name)).unwrap();
            std::fs::write(root.path().join(name).join(file), b"x").unwrap();
        }
        let names: Vec<String> = list_takes(root.path())
            .unwrap()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["a", "b"]);
        let err = RawTake::read(&root.path().join("b")).unwrap_err().to_string();
        assert!(err.contains("take.json"), "{err}");
    }
}
