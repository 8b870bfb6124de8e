//! `lingo capture validate TAKE`: checks a take against its schemas and reports gaps.
//!
//! The take must open ([`TakeReader::open`]: no truncated or corrupt segment). Then each
//! stream is checked with the schemas' `validate` (finite values, unit quaternions, monotonic
//! times, unique event ids), VICON frame numbers are checked for holes, and every hole is
//! matched against the `source_gap` events that explain it (a drop the recorder or the
//! runner saw and recorded) or the frames a repair recorded as cut. Before any row is
//! decoded, every message is checked against the take's checksum log: a damaged batch is
//! reported by segment and batch index (old takes without a log say "no checksums"). A
//! recorder failure recorded in the manifest fails validation. The report is
//! serde-serialisable for JSON output.

use std::path::Path;

use lingo_schemas::{
    EventKind, HeadsetSample, Record, RecorderFailure, RepairCut, SessionEvent, SourceKind,
    TakeManifest, ViconFrame,
};
use serde::Serialize;

use crate::take::{DamagedMessage, Stream, TakeError, TakeReader, verify_segment};

/// A hole in a source's frame numbers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FrameGap {
    /// The source (the take's VICON source name).
    pub source: String,
    /// First missing frame number.
    pub first_missing: u64,
    /// Last missing frame number.
    pub last_missing: u64,
    /// Missing frame count.
    pub count: u64,
    /// True when `source_gap` events (or the frames a repair recorded as cut) cover every
    /// missing frame of this hole.
    pub explained: bool,
}

/// Rows and segments of one stream.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StreamSummary {
    /// The stream.
    pub stream: Stream,
    /// Segment files.
    pub segments: usize,
    /// Rows.
    pub rows: u64,
    /// The schema check's error, if any (names table, row and field).
    pub schema_error: Option<String>,
}

/// The result of validating a take.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidationReport {
    /// Take id from the manifest.
    pub take_id: String,
    /// Whether the manifest records a clean stop.
    pub stopped_cleanly: bool,
    /// Per stream.
    pub streams: Vec<StreamSummary>,
    /// Holes in VICON frame numbers.
    pub frame_gaps: Vec<FrameGap>,
    /// `source_gap` events recorded in the take.
    pub gap_events: u64,
    /// First and last VICON frame numbers, if any frames.
    pub frame_range: Option<(u32, u32)>,
    /// Events whose host time goes backwards (row index in the events stream).
    pub events_out_of_order: Vec<usize>,
    /// Rows in the manifest's segment list that disagree with the files (file, manifest, found).
    pub manifest_mismatches: Vec<(String, u64, u64)>,
    /// Segment files the manifest lists that are not on disk.
    pub missing_segments: Vec<String>,
    /// Marker observations that are not occluded (labeled and unlabeled, over all frames).
    pub visible_markers: u64,
    /// `verified` (every message checked against the checksum log) or `no checksums` (a take
    /// written before the log existed: nothing could be checked).
    pub checksums: String,
    /// Messages whose bytes differ from their logged checksum.
    pub damaged_batches: Vec<DamagedMessage>,
    /// Batches with no logged checksum (segment file, batch index): the last batches of a
    /// take that crashed between a batch's sync and its log line.
    pub unchecked_batches: Vec<(String, usize)>,
    /// The recorder's failure, as the manifest records it.
    pub recorder_failure: Option<RecorderFailure>,
    /// What repairs cut, as the manifest records it.
    pub repairs: Vec<RepairCut>,
    /// True when no batch is damaged, the recorder did not fail, and there is no schema
    /// error, frame gap (explained or not), ordering problem, row-count mismatch, missing segment,
    /// or (in a cleanly stopped take with a checksum log) unchecked batch; and a take with marker
    /// frames sees some marker (a take whose every marker is occluded holds nothing to fit: a
    /// misread file, a dead system).
    pub ok: bool,
}

/// What the checksum pass found over a whole take.
struct Integrity {
    checksums: String,
    damaged: Vec<DamagedMessage>,
    unchecked: Vec<(String, usize)>,
}

fn check_integrity(reader: &TakeReader) -> Result<Integrity, TakeError> {
    if !reader.has_checksums() {
        let checksums = "no checksums (take written before checksum logs)".to_string();
        return Ok(Integrity { checksums, damaged: Vec::new(), unchecked: Vec::new() });
    }
    let mut damaged = Vec::new();
    let mut unchecked = Vec::new();
    let mut verified = 0;
    for info in reader.segments() {
        let sums = info.sums.clone().unwrap_or_default();
        let check = verify_segment(&info.path, &info.scan, &sums)?;
        verified += check.verified;
        damaged.extend(check.damaged);
        unchecked.extend(check.unchecked.into_iter().map(|k| (info.scan.file.clone(), k)));
    }
    Ok(Integrity { checksums: format!("verified ({verified} messages)"), damaged, unchecked })
}

fn schema_check<T: Record>(rows: &[T]) -> Option<String> {
    T::validate(rows).err().map(|e| e.to_string())
}

/// Holes in consecutive frame numbers (`frames` in recorded order).
pub fn frame_gaps(source: &str, frames: &[ViconFrame]) -> Vec<FrameGap> {
    let mut gaps = Vec::new();
    for pair in frames.windows(2) {
        let (a, b) = (u64::from(pair[0].frame_number), u64::from(pair[1].frame_number));
        if b > a + 1 {
            gaps.push(FrameGap {
                source: source.to_string(),
                first_missing: a + 1,
                last_missing: b - 1,
                count: b - a - 1,
                explained: false,
            });
        }
    }
    gaps
}

/// True when the intervals (sorted by start) cover every integer of `first..=last`.
fn covered(first: u64, last: u64, sorted: &[(u64, u64)]) -> bool {
    let mut need = first;
    for &(a, b) in sorted {
        if a <= need && b >= need {
            match b.checked_add(1) {
                Some(next) => need = next,
                None => return true,
            }
        }
        if need > last {
            return true;
        }
    }
    need > last
}

/// Validates the take at `dir` (see the module docs).
pub fn validate_take(dir: &Path) -> Result<ValidationReport, TakeError> {
    let reader = TakeReader::open(dir)?;
    let integrity = check_integrity(&reader)?;
    if !integrity.damaged.is_empty() {
        return Ok(damaged_report(&reader, integrity));
    }
    let manifest = reader.manifest();
    let frames: Vec<ViconFrame> = reader.vicon_frames()?;
    let samples: Vec<HeadsetSample> = reader.headset_samples()?;
    let events: Vec<SessionEvent> = reader.events()?;

    let streams = stream_summaries(&reader, &frames, &samples, &events);
    let (gaps, gap_events) = explained_gaps(manifest, &frames, &events);
    let events_out_of_order: Vec<usize> = events
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[1].host_ns < w[0].host_ns)
        .map(|(k, _)| k + 1)
        .collect();
    let manifest_mismatches = manifest_mismatches(&reader);
    // Every file the manifest lists must be on disk, also in a take that did not stop cleanly.
    let missing_segments: Vec<String> = manifest
        .segments
        .iter()
        .flat_map(|l| &l.files)
        .filter(|f| !dir.join(&f.file).is_file())
        .map(|f| f.file.clone())
        .collect();

    let visible_markers = visible_markers(&frames);
    let unchecked_matter = manifest.stop_unix_ns.is_some() && !integrity.unchecked.is_empty();
    let ok = streams.iter().all(|s| s.schema_error.is_none())
        && (frames.is_empty() || visible_markers > 0)
        && gaps.is_empty()
        && manifest.recorder_failure.is_none()
        && !unchecked_matter
        && events_out_of_order.is_empty()
        && manifest_mismatches.is_empty()
        && missing_segments.is_empty();
    Ok(ValidationReport {
        take_id: manifest.take_id.clone(),
        stopped_cleanly: manifest.stop_unix_ns.is_some(),
        streams,
        frame_range: frames
            .first()
            .zip(frames.last())
            .map(|(a, b)| (a.frame_number, b.frame_number)),
        frame_gaps: gaps,
        gap_events,
        events_out_of_order,
        manifest_mismatches,
        missing_segments,
        visible_markers,
        checksums: integrity.checksums,
        damaged_batches: integrity.damaged,
        unchecked_batches: integrity.unchecked,
        recorder_failure: manifest.recorder_failure.clone(),
        repairs: manifest.repairs.clone(),
        ok,
    })
}

/// The segment count, row count and schema check of each stream, decoded rows in hand.
fn stream_summaries(
    reader: &TakeReader,
    frames: &[ViconFrame],
    samples: &[HeadsetSample],
    events: &[SessionEvent],
) -> Vec<StreamSummary> {
    let count_segments = |s: Stream| reader.segments().filter(|i| i.stream == s).count();
    vec![
        StreamSummary {
            stream: Stream::Markers,
            segments: count_segments(Stream::Markers),
            rows: frames.len() as u64,
            schema_error: schema_check(frames),
        },
        StreamSummary {
            stream: Stream::Headset,
            segments: count_segments(Stream::Headset),
            rows: samples.len() as u64,
            schema_error: schema_check(samples),
        },
        StreamSummary {
            stream: Stream::Events,
            segments: count_segments(Stream::Events),
            rows: events.len() as u64,
            schema_error: schema_check(events),
        },
    ]
}

/// The marker source's frame gaps, each marked explained when `source_gap` events or repair
/// cuts cover it, with the number of `source_gap` events.
fn explained_gaps(
    manifest: &TakeManifest,
    frames: &[ViconFrame],
    events: &[SessionEvent],
) -> (Vec<FrameGap>, u64) {
    let source = manifest
        .sources
        .iter()
        .find(|s| matches!(s.kind, SourceKind::Vicon | SourceKind::Simulated | SourceKind::Replay))
        .map_or_else(|| Stream::Markers.name().to_string(), |s| s.name.clone());
    let mut gaps = frame_gaps(&source, frames);
    let recorded: Vec<(u64, u64)> = events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::SourceGap { first_missing, last_missing, .. } => {
                Some((*first_missing, *last_missing))
            }
            _ => None,
        })
        .collect();
    let mut sorted = recorded.clone();
    sorted.extend(manifest.repairs.iter().flat_map(|r| r.frames_cut.iter().map(|c| (c[0], c[1]))));
    sorted.sort_unstable();
    for gap in &mut gaps {
        gap.explained = covered(gap.first_missing, gap.last_missing, &sorted);
    }
    (gaps, recorded.len() as u64)
}

/// Segment files whose rows differ from the manifest's count: (file, listed, on disk). Only
/// a cleanly stopped take's manifest lists final row counts (the start manifest lists the
/// first segments with 0 rows).
fn manifest_mismatches(reader: &TakeReader) -> Vec<(String, u64, u64)> {
    let manifest = reader.manifest();
    let mut manifest_mismatches = Vec::new();
    let listed_segments =
        if manifest.stop_unix_ns.is_some() { &manifest.segments[..] } else { &[] };
    for listed in listed_segments {
        for file in &listed.files {
            if let Some(info) = reader
                .segments()
                .find(|i| i.path.file_name().and_then(|n| n.to_str()) == Some(file.file.as_str()))
                && info.rows != file.rows
            {
                manifest_mismatches.push((file.file.clone(), file.rows, info.rows));
            }
        }
    }
    manifest_mismatches
}

/// Marker observations not flagged occluded, over all frames.
fn visible_markers(frames: &[ViconFrame]) -> u64 {
    let labeled =
        |f: &ViconFrame| f.subjects.iter().flat_map(|s| &s.markers).filter(|m| !m.occluded).count();
    frames.iter().map(|f| (labeled(f) + f.unlabeled_markers.len()) as u64).sum()
}

/// The report of a take with damaged batches: row counts from the batch headers only (the
/// rows are not decoded), not ok.
fn damaged_report(reader: &TakeReader, integrity: Integrity) -> ValidationReport {
    let manifest = reader.manifest();
    let streams = Stream::ALL
        .iter()
        .map(|&s| StreamSummary {
            stream: s,
            segments: reader.stream_segments(s).count(),
            rows: reader.row_count(s),
            schema_error: None,
        })
        .collect();
    ValidationReport {
        take_id: manifest.take_id.clone(),
        stopped_cleanly: manifest.stop_unix_ns.is_some(),
        streams,
        frame_gaps: Vec::new(),
        gap_events: 0,
        frame_range: None,
        events_out_of_order: Vec::new(),
        manifest_mismatches: Vec::new(),
        missing_segments: Vec::new(),
        visible_markers: 0,
        checksums: integrity.checksums,
        damaged_batches: integrity.damaged,
        unchecked_batches: integrity.unchecked,
        recorder_failure: manifest.recorder_failure.clone(),
        repairs: manifest.repairs.clone(),
        ok: false,
    }
}
