//! Repair of a take after a crash: each segment whose tail is incomplete (or holds bytes that
//! are no IPC message) is cut just after its last whole message, so every whole batch is kept.
//! The cut bytes are moved to a side file `<segment>.cut` (appended, never overwritten), and
//! the report says exactly what was cut. Repair is idempotent: a repaired take needs none.
//!
//! A segment whose schema message is itself incomplete or invalid cannot be read at all; it is
//! reported as [`TakeError::Unreadable`] and nothing in the take is changed (no guessing).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use serde::Serialize;

use crate::take::{
    SegmentScan, SegmentTail, Stream, TakeDir, TakeError, check_scan, for_each_batch,
    scan_segment_file, sync_dir,
};

/// What repair did to one segment.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SegmentRepair {
    /// The stream.
    pub stream: Stream,
    /// The segment file.
    pub file: String,
    /// Bytes kept (the file's new length).
    pub bytes_kept: u64,
    /// Bytes cut off its tail (0 when the segment was whole).
    pub bytes_cut: u64,
    /// Whole record batches kept.
    pub batches_kept: usize,
    /// Why the tail was cut (`None` when nothing was cut).
    pub reason: Option<String>,
    /// The side file holding the cut bytes, if any were cut.
    pub cut_file: Option<String>,
}

/// What repair did to a take.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RepairReport {
    /// The take directory.
    pub dir: String,
    /// Every segment, cut or not.
    pub segments: Vec<SegmentRepair>,
    /// Leftover `*.tmp` files (a crash while a segment or the manifest was being created);
    /// reported, never read or deleted.
    pub stray_temp_files: Vec<String>,
}

impl RepairReport {
    /// Total bytes cut.
    pub fn bytes_cut(&self) -> u64 {
        self.segments.iter().map(|s| s.bytes_cut).sum()
    }

    /// True when nothing needed cutting.
    pub fn was_clean(&self) -> bool {
        self.bytes_cut() == 0
    }
}

/// Repairs the take at `dir` (see the module docs). The manifest is not needed (a take killed
/// before its first manifest write still has its segments repaired).
pub fn repair_take(dir: &Path) -> Result<RepairReport, TakeError> {
    let take = TakeDir::new(dir);
    // First pass: scan everything and refuse before touching anything.
    let mut planned: Vec<(Stream, std::path::PathBuf, SegmentScan)> = Vec::new();
    for stream in Stream::ALL {
        for path in take.segments(stream)? {
            let scan = scan_segment_file(&path)?;
            if !scan.has_schema() {
                // Reports the schema problem as unreadable; nothing is touched.
                check_scan(&scan)?;
            }
            // Whole messages must decode; a bad batch in the middle is not a crash tail.
            for_each_batch(&path, &scan, |_, _, _| Ok(()))?;
            planned.push((stream, path, scan));
        }
    }
    let mut segments = Vec::with_capacity(planned.len());
    for (stream, path, scan) in planned {
        let keep = scan.keep_len();
        let cut = scan.len - keep;
        let reason = match &scan.tail {
            SegmentTail::Truncated { offset, reason } => {
                Some(format!("truncated message at byte {offset}: {reason}"))
            }
            SegmentTail::Corrupt { offset, reason } => {
                Some(format!("invalid bytes at byte {offset}: {reason}"))
            }
            SegmentTail::Finished | SegmentTail::Open => None,
        };
        let mut cut_file = None;
        if cut > 0 {
            let cut_path = path.with_file_name(format!(
                "{}.cut",
                path.file_name().and_then(|n| n.to_str()).unwrap_or("segment")
            ));
            let mut tail = Vec::new();
            File::open(&path)
                .and_then(|mut f| {
                    f.seek(SeekFrom::Start(keep))?;
                    f.read_to_end(&mut tail)
                })
                .map_err(|e| TakeError::io(&path, e))?;
            let mut side = OpenOptions::new()
                .create(true)
                .append(true)
                .open(&cut_path)
                .map_err(|e| TakeError::io(&cut_path, e))?;
            side.write_all(&tail).map_err(|e| TakeError::io(&cut_path, e))?;
            side.sync_all().map_err(|e| TakeError::io(&cut_path, e))?;
            let file =
                OpenOptions::new().write(true).open(&path).map_err(|e| TakeError::io(&path, e))?;
            file.set_len(keep).map_err(|e| TakeError::io(&path, e))?;
            file.sync_all().map_err(|e| TakeError::io(&path, e))?;
            tracing::warn!(file = %path.display(), bytes_cut = cut, bytes_kept = keep, "repair cut a segment tail");
            cut_file = Some(cut_path.display().to_string());
        }
        segments.push(SegmentRepair {
            stream,
            file: scan.file.clone(),
            bytes_kept: keep,
            bytes_cut: cut,
            batches_kept: scan.batches(),
            reason,
            cut_file,
        });
    }
    if segments.iter().any(|s| s.bytes_cut > 0) {
        sync_dir(dir)?;
    }
    let mut stray_temp_files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| TakeError::io(dir, e))? {
        let entry = entry.map_err(|e| TakeError::io(dir, e))?;
        if entry.file_name().to_str().is_some_and(|n| n.ends_with(".tmp")) {
            stray_temp_files.push(entry.path().display().to_string());
        }
    }
    stray_temp_files.sort();
    Ok(RepairReport { dir: dir.display().to_string(), segments, stray_temp_files })
}
