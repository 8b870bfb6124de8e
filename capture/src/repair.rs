//! Repair of a damaged take: every whole, intact batch is kept, whatever is damaged is cut.
//!
//! A segment's messages are found by walking its IPC framing; where the framing breaks (a
//! crash tail, or invalid bytes), the walk resumes at the next message the checksum log
//! names, if any. A batch whose bytes differ from their logged CRC32C, or that does not
//! decode, is cut; so are bytes that are no message. A segment that loses only its tail is
//! truncated in place; one that loses a message in the middle is rewritten (temp file, fsync,
//! rename) with the later batches moved up, and the checksum log is rewritten to match. The
//! cut bytes go to a side file `<segment>.cut` (appended, never overwritten), the manifest's
//! segment list gets the rows now on disk, and every cut is recorded in its `repairs`, with
//! the VICON frames lost where the batches around the cut tell. Repair is idempotent.
//!
//! A segment whose schema message is itself incomplete, invalid or damaged cannot be read at
//! all; it is reported as [`TakeError::Unreadable`] and nothing in the take is changed.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use arrow_ipc::reader::StreamReader;
use lingo_schemas::{Record, RepairCut, SegmentFile, StreamSegments, TakeManifest, ViconFrame};
use serde::Serialize;

use crate::take::checksums::{CHECKSUM_FILE, SegmentSums, TakeSums, crc_of, log_line};
use crate::take::{
    MANIFEST_FILE, MessageKind, MessageSpan, SegmentTail, Stream, TakeDir, TakeError, check_scan,
    scan_segment, sync_dir, write_manifest_atomic,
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
    /// Bytes cut (0 when the segment was whole).
    pub bytes_cut: u64,
    /// Whole record batches kept.
    pub batches_kept: usize,
    /// Whole batches cut because they were damaged (checksum or decoding).
    pub batches_cut: usize,
    /// Rows the cut batches' headers state.
    pub rows_cut: u64,
    /// Why bytes were cut (`None` when nothing was cut).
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
    /// Whether the manifest was rewritten with the new row counts and the cuts (`false` when
    /// nothing was cut, or the manifest is missing or unreadable: see `manifest_note`).
    pub manifest_updated: bool,
    /// Why the manifest was not updated although something was cut.
    pub manifest_note: Option<String>,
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

/// The 8-byte end-of-stream marker.
const END_MARKER: [u8; 8] = [0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0];

/// A message found in a segment and whether it stays.
#[derive(Debug, Clone)]
struct Found {
    span: MessageSpan,
    /// Batch index in the original segment (`None` for the schema message).
    batch: Option<usize>,
    /// Why it is cut (`None`: kept).
    cut: Option<String>,
    /// Its logged checksum, if any.
    logged: Option<u32>,
}

/// What to do with one segment.
struct Plan {
    stream: Stream,
    path: PathBuf,
    name: String,
    bytes: Vec<u8>,
    found: Vec<Found>,
    /// Byte ranges that are no message (a torn tail, invalid bytes), with why.
    junk: Vec<(u64, u64, String)>,
    /// The segment ended with the end-of-stream marker.
    finished: bool,
}

impl Plan {
    fn kept(&self) -> impl Iterator<Item = &Found> {
        self.found.iter().filter(|f| f.cut.is_none())
    }

    /// The segment's bytes after repair.
    fn output(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.bytes.len());
        for f in self.kept() {
            out.extend_from_slice(&self.bytes[f.span.start as usize..f.span.end as usize]);
        }
        if self.finished {
            out.extend_from_slice(&END_MARKER);
        }
        out
    }

    /// The bytes that are cut, in file order.
    fn cut_bytes(&self) -> Vec<u8> {
        let mut ranges: Vec<(u64, u64)> = self.junk.iter().map(|j| (j.0, j.1)).collect();
        ranges.extend(
            self.found.iter().filter(|f| f.cut.is_some()).map(|f| (f.span.start, f.span.end)),
        );
        ranges.sort_unstable();
        ranges
            .iter()
            .flat_map(|&(a, b)| self.bytes[a as usize..b as usize].iter().copied())
            .collect()
    }

    fn reason(&self) -> Option<String> {
        let mut why: Vec<String> = self
            .found
            .iter()
            .filter_map(|f| {
                f.cut.as_ref().map(|c| {
                    format!("batch {} at byte {}: {c}", f.batch.unwrap_or(0), f.span.start)
                })
            })
            .collect();
        why.extend(self.junk.iter().map(|(a, _, r)| format!("bytes from {a}: {r}")));
        (!why.is_empty()).then(|| why.join("; "))
    }
}

/// Repairs the take at `dir` (see the module docs). The manifest is not needed (a take killed
/// before its first manifest write still has its segments repaired).
pub fn repair_take(dir: &Path) -> Result<RepairReport, TakeError> {
    let take = TakeDir::new(dir);
    let sums = TakeSums::load(dir)?;
    // First: plan everything and refuse before touching anything.
    let mut plans = Vec::new();
    for stream in Stream::ALL {
        for path in take.segments(stream)? {
            plans.push(plan_segment(stream, &path, sums.as_ref())?);
        }
    }
    let mut segments = Vec::with_capacity(plans.len());
    let mut cuts = Vec::new();
    let mut rewritten = false;
    for plan in &plans {
        let (report, cut, moved) = apply(plan)?;
        rewritten |= moved;
        cuts.extend(cut);
        segments.push(report);
    }
    let any_cut = segments.iter().any(|s| s.bytes_cut > 0);
    if any_cut {
        sync_dir(dir)?;
    }
    if rewritten && let Some(sums) = &sums {
        rewrite_sums(dir, sums, &plans)?;
    }
    let (manifest_updated, manifest_note) =
        if any_cut { update_manifest(dir, &plans, cuts)? } else { (false, None) };
    Ok(RepairReport {
        dir: dir.display().to_string(),
        segments,
        stray_temp_files: stray_temp_files(dir)?,
        manifest_updated,
        manifest_note,
    })
}

/// Finds a segment's messages (resuming after broken framing where the log allows), checks
/// each batch and decides what to cut.
fn plan_segment(stream: Stream, path: &Path, sums: Option<&TakeSums>) -> Result<Plan, TakeError> {
    let file = path.display().to_string();
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
    let bytes = std::fs::read(path).map_err(|e| TakeError::io(path, e))?;
    let seg_sums = sums.map(|s| s.segment(&name)).unwrap_or_default();
    let (spans, junk, finished) = walk(&file, &bytes, &seg_sums)?;
    let schema = spans[0];
    let schema_bytes = &bytes[schema.start as usize..schema.end as usize];
    if let Some(l) = seg_sums.get(schema.start)
        && (l.end != schema.end || l.crc != crc_of(schema_bytes))
    {
        let reason = "the schema message differs from its logged checksum".to_string();
        return Err(TakeError::Unreadable { file, offset: 0, reason });
    }
    let mut found = Vec::with_capacity(spans.len());
    let mut batch = 0usize;
    for span in spans {
        let index = (span.kind == MessageKind::RecordBatch).then_some(batch);
        batch += usize::from(index.is_some());
        let body = &bytes[span.start as usize..span.end as usize];
        let logged = seg_sums.get(span.start);
        let crc = crc_of(body);
        let cut = match logged {
            Some(l) if l.end != span.end || l.crc != crc => Some(format!(
                "damaged: crc32c logged {:08x} over bytes {}..{}, found {crc:08x} over {}..{}",
                l.crc, l.start, l.end, span.start, span.end
            )),
            _ if index.is_some() => decode_error(schema_bytes, body),
            _ => None,
        };
        found.push(Found { span, batch: index, cut, logged: logged.map(|l| l.crc) });
    }
    Ok(Plan { stream, path: path.to_path_buf(), name, bytes, found, junk, finished })
}

type Walk = (Vec<MessageSpan>, Vec<(u64, u64, String)>, bool);

/// Walks the framing from byte 0; where it breaks, resumes at the next logged message start.
fn walk(file: &str, bytes: &[u8], sums: &SegmentSums) -> Result<Walk, TakeError> {
    let scan = scan_segment(file, bytes);
    if !scan.has_schema() {
        check_scan(&scan)?;
    }
    let schema = scan.messages[0];
    let schema_bytes = &bytes[..schema.end as usize];
    let len = bytes.len() as u64;
    let mut spans = scan.messages.clone();
    let mut junk = Vec::new();
    let mut tail = scan.tail;
    loop {
        let (offset, reason) = match tail {
            SegmentTail::Finished => return Ok((spans, junk, true)),
            SegmentTail::Open => return Ok((spans, junk, false)),
            SegmentTail::Truncated { offset, reason } => (offset, format!("truncated: {reason}")),
            SegmentTail::Corrupt { offset, reason } => (offset, format!("invalid: {reason}")),
        };
        let next = sums.starts_after(offset).find(|&s| s < len);
        let Some(next) = next else {
            junk.push((offset, len, reason));
            return Ok((spans, junk, false));
        };
        junk.push((offset, next, reason));
        // Scan the rest behind a copy of the schema message, then shift back.
        let mut sub = schema_bytes.to_vec();
        sub.extend_from_slice(&bytes[next as usize..]);
        let rest = scan_segment(file, &sub);
        let shift = |o: u64| o - schema.end + next;
        spans.extend(rest.messages.iter().skip(1).map(|m| MessageSpan {
            start: shift(m.start),
            end: shift(m.end),
            ..*m
        }));
        tail = match rest.tail {
            SegmentTail::Truncated { offset, reason } => {
                SegmentTail::Truncated { offset: shift(offset), reason }
            }
            SegmentTail::Corrupt { offset, reason } => {
                SegmentTail::Corrupt { offset: shift(offset.max(schema.end)), reason }
            }
            other => other,
        };
    }
}

/// Why a batch does not decode on its own behind the schema message (`None` when it does).
fn decode_error(schema: &[u8], batch: &[u8]) -> Option<String> {
    let mut stream = schema.to_vec();
    stream.extend_from_slice(batch);
    let mut reader = match StreamReader::try_new(&stream[..], None) {
        Ok(r) => r,
        Err(e) => return Some(format!("does not decode: {e}")),
    };
    match reader.next() {
        Some(Ok(_)) => None,
        Some(Err(e)) => Some(format!("does not decode: {e}")),
        None => Some("does not decode: no batch".into()),
    }
}

/// Carries out a plan: truncates or rewrites the segment and saves the cut bytes. Returns the
/// report, the cuts for the manifest and whether messages moved.
fn apply(plan: &Plan) -> Result<(SegmentRepair, Option<RepairCut>, bool), TakeError> {
    let out = plan.output();
    let batches_kept = plan.kept().filter(|f| f.batch.is_some()).count();
    let cut_batches: Vec<&Found> = plan.found.iter().filter(|f| f.cut.is_some()).collect();
    let rows_cut = cut_batches.iter().map(|f| f.span.rows).sum();
    let mut report = SegmentRepair {
        stream: plan.stream,
        file: plan.path.display().to_string(),
        bytes_kept: out.len() as u64,
        bytes_cut: 0,
        batches_kept,
        batches_cut: cut_batches.len(),
        rows_cut,
        reason: None,
        cut_file: None,
    };
    if out == plan.bytes {
        return Ok((report, None, false));
    }
    let path = &plan.path;
    let cut = plan.cut_bytes();
    let cut_path = path.with_file_name(format!("{}.cut", plan.name));
    let mut side = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&cut_path)
        .map_err(|e| TakeError::io(&cut_path, e))?;
    side.write_all(&cut).map_err(|e| TakeError::io(&cut_path, e))?;
    side.sync_all().map_err(|e| TakeError::io(&cut_path, e))?;
    let moved = !plan.bytes.starts_with(&out);
    if moved {
        let tmp = path.with_file_name(format!("{}.repair.tmp", plan.name));
        let mut f = File::create(&tmp).map_err(|e| TakeError::io(&tmp, e))?;
        f.write_all(&out).map_err(|e| TakeError::io(&tmp, e))?;
        f.sync_all().map_err(|e| TakeError::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| TakeError::io(path, e))?;
    } else {
        let f = OpenOptions::new().write(true).open(path).map_err(|e| TakeError::io(path, e))?;
        f.set_len(out.len() as u64).map_err(|e| TakeError::io(path, e))?;
        f.sync_all().map_err(|e| TakeError::io(path, e))?;
    }
    report.bytes_cut = cut.len() as u64;
    report.reason = plan.reason();
    report.cut_file = Some(cut_path.display().to_string());
    tracing::warn!(file = %path.display(), bytes_cut = cut.len(), batches_cut = cut_batches.len(), "repair cut a segment");
    let record = RepairCut {
        file: plan.name.clone(),
        offset: first_cut_offset(plan),
        bytes: cut.len() as u64,
        batches_cut: cut_batches.len() as u64,
        rows_cut,
        reason: report.reason.clone().unwrap_or_default(),
        frames_cut: frames_cut(plan),
        repaired_unix_ns: crate::session::unix_now_ns(),
    };
    Ok((report, Some(record), moved))
}

fn first_cut_offset(plan: &Plan) -> u64 {
    let junk = plan.junk.iter().map(|j| j.0);
    let bad = plan.found.iter().filter(|f| f.cut.is_some()).map(|f| f.span.start);
    junk.chain(bad).min().unwrap_or(plan.bytes.len() as u64)
}

/// For a markers segment, the frame numbers lost in cuts between two kept batches: from the
/// last frame before the cut to the first after it (a cut tail loses an unknown number).
fn frames_cut(plan: &Plan) -> Vec<[u64; 2]> {
    if plan.stream != Stream::Markers {
        return Vec::new();
    }
    let schema = &plan.bytes[..plan.found[0].span.end as usize];
    let frames_of = |f: &Found| -> Option<(u64, u64)> {
        let mut stream = schema.to_vec();
        stream.extend_from_slice(&plan.bytes[f.span.start as usize..f.span.end as usize]);
        let batch = StreamReader::try_new(&stream[..], None).ok()?.next()?.ok()?;
        let rows = ViconFrame::from_record_batch(&batch).ok()?;
        Some((u64::from(rows.first()?.frame_number), u64::from(rows.last()?.frame_number)))
    };
    let batches: Vec<&Found> = plan.found.iter().filter(|f| f.batch.is_some()).collect();
    let mut out = Vec::new();
    let mut prev: Option<u64> = None;
    let mut in_cut = false;
    for f in batches {
        if f.cut.is_some() {
            in_cut = true;
            continue;
        }
        let Some((first, last)) = frames_of(f) else { continue };
        if in_cut
            && let Some(p) = prev
            && first > p + 1
        {
            out.push([p + 1, first - 1]);
        }
        in_cut = false;
        prev = Some(last);
    }
    out
}

/// Rewrites the checksum log atomically: each rewritten segment's kept messages at their new
/// offsets, every other line as it was.
fn rewrite_sums(dir: &Path, sums: &TakeSums, plans: &[Plan]) -> Result<(), TakeError> {
    let mut text = String::new();
    for (file, seg) in sums.files() {
        let plan = plans.iter().find(|p| p.name == file);
        match plan {
            Some(p) if !p.bytes.starts_with(&p.output()) => {
                let mut pos = 0u64;
                for f in p.kept() {
                    let len = f.span.end - f.span.start;
                    if let Some(crc) = f.logged {
                        let sum =
                            crate::take::checksums::MessageSum { start: pos, end: pos + len, crc };
                        text.push_str(&log_line(file, &sum));
                    }
                    pos += len;
                }
            }
            _ => {
                for sum in seg.iter() {
                    text.push_str(&log_line(file, sum));
                }
            }
        }
    }
    let path = dir.join(CHECKSUM_FILE);
    let tmp = dir.join(format!("{CHECKSUM_FILE}.tmp"));
    let mut f = File::create(&tmp).map_err(|e| TakeError::io(&tmp, e))?;
    f.write_all(text.as_bytes()).map_err(|e| TakeError::io(&tmp, e))?;
    f.sync_all().map_err(|e| TakeError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| TakeError::io(&path, e))?;
    sync_dir(dir)
}

/// Rewrites the manifest with the rows now on disk and the cuts; a missing or unreadable
/// manifest is left alone and said so.
fn update_manifest(
    dir: &Path,
    plans: &[Plan],
    cuts: Vec<RepairCut>,
) -> Result<(bool, Option<String>), TakeError> {
    let path = dir.join(MANIFEST_FILE);
    let mut manifest = match TakeManifest::load(&path) {
        Ok(m) => m,
        Err(e) => return Ok((false, Some(format!("manifest not updated: {e}")))),
    };
    manifest.segments = Stream::ALL
        .iter()
        .map(|&s| StreamSegments {
            stream: s.name().to_string(),
            files: plans
                .iter()
                .filter(|p| p.stream == s)
                .map(|p| SegmentFile {
                    file: p.name.clone(),
                    rows: p.kept().map(|f| f.span.rows).sum(),
                })
                .collect(),
        })
        .collect();
    manifest.repairs.extend(cuts);
    write_manifest_atomic(dir, &manifest)?;
    Ok((true, None))
}

fn stray_temp_files(dir: &Path) -> Result<Vec<String>, TakeError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| TakeError::io(dir, e))? {
        let entry = entry.map_err(|e| TakeError::io(dir, e))?;
        if entry.file_name().to_str().is_some_and(|n| n.ends_with(".tmp")) {
            out.push(entry.path().display().to_string());
        }
    }
    out.sort();
    Ok(out)
}
