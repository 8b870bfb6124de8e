//! Damaged segments (issue 15 items 3 and 5): per-message CRC32C checked by the reader,
//! `validate` and `repair`; repair keeps every whole intact batch, before and after the
//! damage, updates the manifest and records what it cut.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::path::{Path, PathBuf};

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::repair::repair_take;
use lingo_capture::take::checksums::CHECKSUM_FILE;
use lingo_capture::take::{MessageKind, MessageSpan, TakeError, TakeReader, scan_segment};
use lingo_capture::validate::validate_take;
use lingo_schemas::{TakeManifest, ViconFrame};
use rec_common::*;

const GROUPS: u32 = 6;
const PER_GROUP: u32 = 20;
const MARKERS: usize = 10;

/// A cleanly stopped take whose markers segment holds at least `GROUPS` batches (each group
/// of `PER_GROUP` frames is waited on until it is durable; a flush tick may split one).
/// Returns the frames, numbered by their index.
fn record(dir: &Path) -> Vec<ViconFrame> {
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(dir, manifest("integrity", &clock), fast_config(), clock.clone()).unwrap();
    let mut all = Vec::new();
    for g in 0..GROUPS {
        for n in g * PER_GROUP..(g + 1) * PER_GROUP {
            let f = frame(n, MARKERS, clock.now_ns());
            handle.record_vicon(f.clone()).unwrap();
            all.push(f);
        }
        let want = u64::from((g + 1) * PER_GROUP);
        assert!(wait_until(|| handle.stats().frames_written == want));
    }
    handle.record_event(note(1, clock.now_ns(), "end")).unwrap();
    recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    all
}

fn markers_path(dir: &Path) -> PathBuf {
    dir.join("markers-000.arrows")
}

/// The record batch messages of the markers segment.
fn batches(dir: &Path) -> (Vec<u8>, Vec<MessageSpan>) {
    let bytes = std::fs::read(markers_path(dir)).unwrap();
    let scan = scan_segment("markers", &bytes);
    let spans: Vec<MessageSpan> =
        scan.messages.into_iter().filter(|m| m.kind == MessageKind::RecordBatch).collect();
    assert!(spans.len() >= GROUPS as usize, "at least one batch per group");
    (bytes, spans)
}

/// The frame indices (= frame numbers) batch `k` holds, from the batch headers.
fn rows_of(spans: &[MessageSpan], k: usize) -> std::ops::Range<usize> {
    let start: u64 = spans[..k].iter().map(|m| m.rows).sum();
    start as usize..(start + spans[k].rows) as usize
}

/// Where a message's body starts (after the prefix and the metadata flatbuffer).
fn body_start(bytes: &[u8], span: &MessageSpan) -> usize {
    let s = span.start as usize;
    let meta = i32::from_le_bytes(bytes[s + 4..s + 8].try_into().unwrap()) as usize;
    s + 8 + meta
}

fn without(frames: &[ViconFrame], lost: std::ops::Range<usize>) -> Vec<ViconFrame> {
    frames.iter().filter(|f| !lost.contains(&(f.frame_number as usize))).cloned().collect()
}

#[test]
fn flipped_bytes_in_a_batch_are_named_by_the_reader_validate_and_repair() {
    // The repro: 100 bytes flipped inside a segment's data changed marker
    // coordinates (some to about 1e-304) and validate, repair and the reader accepted it.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("flip");
    let frames = record(&dir);
    let (mut bytes, spans) = batches(&dir);
    // The first marker's x of a frame in the middle of batch 2, flipped in its lowest bit
    // over 100 bytes: every value stays finite, so no schema check can notice.
    let lost = rows_of(&spans, 2);
    let mid = (lost.start + lost.end) / 2;
    let target = &frames[mid].subjects[0].markers[0].xyz[0].to_le_bytes();
    let body = body_start(&bytes, &spans[2]);
    let at =
        body + bytes[body..spans[2].end as usize].windows(8).position(|w| w == target).unwrap();
    assert!(at + 100 <= spans[2].end as usize);
    for b in &mut bytes[at..at + 100] {
        *b ^= 0x01;
    }
    std::fs::write(markers_path(&dir), &bytes).unwrap();

    let report = validate_take(&dir).unwrap();
    assert!(!report.ok, "{report:?}");
    assert_eq!(report.damaged_batches.len(), 1, "{report:?}");
    let d = &report.damaged_batches[0];
    assert!(d.file.ends_with("markers-000.arrows") && d.batch == Some(2), "{d:?}");
    match TakeReader::open(&dir).unwrap().vicon_frames() {
        Err(TakeError::Damaged { file, what, .. }) => {
            assert!(file.ends_with("markers-000.arrows") && what == "batch 2", "{file} {what}");
        }
        other => panic!("the reader must refuse the damaged batch: {other:?}"),
    }

    let r = repair_take(&dir).unwrap();
    let seg = r.segments.iter().find(|s| s.file.ends_with("markers-000.arrows")).unwrap();
    let n = spans.len();
    let rows = lost.len() as u64;
    assert_eq!((seg.batches_cut, seg.rows_cut, seg.batches_kept), (1, rows, n - 1), "{seg:?}");
    assert!(r.manifest_updated);
    // Every whole batch before and after the damaged one is kept, exactly.
    let reader = TakeReader::open(&dir).unwrap();
    assert_eq!(reader.vicon_frames().unwrap(), without(&frames, lost.clone()));
    let m = TakeManifest::load(&dir.join("take.json")).unwrap();
    assert_eq!(m.repairs.len(), 1);
    assert_eq!(m.repairs[0].frames_cut, vec![[lost.start as u64, lost.end as u64 - 1]]);
    assert_eq!(m.repairs[0].rows_cut, rows);
    // Validation now finds intact checksums and the hole, which the repair explains.
    let after = validate_take(&dir).unwrap();
    assert!(after.damaged_batches.is_empty() && after.checksums.starts_with("verified"));
    assert!(after.manifest_mismatches.is_empty(), "{after:?}");
    assert_eq!(after.frame_gaps.len(), 1);
    assert!(after.frame_gaps[0].explained, "{after:?}");
    assert!(repair_take(&dir).unwrap().was_clean(), "repair is idempotent");
}

#[test]
fn a_middle_batch_that_does_not_decode_is_cut_and_the_later_batches_kept() {
    // Before: repair exited with an error and kept nothing though the other batches are whole.
    for with_log in [true, false] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("garbled");
        let frames = record(&dir);
        if !with_log {
            std::fs::remove_file(dir.join(CHECKSUM_FILE)).unwrap();
        }
        let (mut bytes, spans) = batches(&dir);
        let body = body_start(&bytes, &spans[3]);
        bytes[body..spans[3].end as usize].fill(0xFF);
        std::fs::write(markers_path(&dir), &bytes).unwrap();
        assert!(TakeReader::open(&dir).unwrap().vicon_frames().is_err());

        let r = repair_take(&dir).unwrap();
        let seg = r.segments.iter().find(|s| s.file.ends_with("markers-000.arrows")).unwrap();
        let n = spans.len();
        assert_eq!((seg.batches_cut, seg.batches_kept), (1, n - 1), "log {with_log}: {seg:?}");
        let kept = TakeReader::open(&dir).unwrap().vicon_frames().unwrap();
        assert_eq!(kept, without(&frames, rows_of(&spans, 3)), "log {with_log}");
        let report = validate_take(&dir).unwrap();
        assert!(report.manifest_mismatches.is_empty(), "{report:?}");
        assert!(report.frame_gaps.iter().all(|g| g.explained), "{report:?}");
    }
}

#[test]
fn broken_framing_in_the_middle_resumes_at_the_next_logged_message() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("framing");
    let frames = record(&dir);
    let (mut bytes, spans) = batches(&dir);
    // Batch 1's continuation marker is gone: the framing walk stops there.
    let s = spans[1].start as usize;
    bytes[s..s + 4].fill(0);
    std::fs::write(markers_path(&dir), &bytes).unwrap();
    assert!(matches!(TakeReader::open(&dir), Err(TakeError::Corrupt { .. })));
    let r = repair_take(&dir).unwrap();
    let seg = r.segments.iter().find(|s| s.file.ends_with("markers-000.arrows")).unwrap();
    assert_eq!(seg.batches_kept, spans.len() - 1, "{seg:?}");
    let cut = std::fs::read(seg.cut_file.as_ref().unwrap()).unwrap();
    assert_eq!(cut, &bytes[s..spans[1].end as usize], "exactly the broken message is set aside");
    let kept = TakeReader::open(&dir).unwrap().vicon_frames().unwrap();
    assert_eq!(kept, without(&frames, rows_of(&spans, 1)));
}

#[test]
fn a_cleanly_stopped_take_with_a_torn_tail_is_repaired_and_then_validates() {
    // Before: repair cut the tail but left the manifest's row count, so the take never
    // validated again (the manifest said 120 rows, the file held fewer).
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("torn");
    let frames = record(&dir);
    let (bytes, spans) = batches(&dir);
    let last = spans[spans.len() - 1];
    let cut_at = (last.start + last.end) as usize / 2;
    std::fs::write(markers_path(&dir), &bytes[..cut_at]).unwrap();
    assert!(matches!(validate_take(&dir), Err(TakeError::NeedsRepair { .. })));
    let r = repair_take(&dir).unwrap();
    assert!(r.manifest_updated && !r.was_clean());
    let report = validate_take(&dir).unwrap();
    assert!(report.ok, "{report:?}");
    let kept = rows_of(&spans, spans.len() - 1).start as u64;
    assert_eq!(report.streams[0].rows, kept);
    assert_eq!(
        TakeReader::open(&dir).unwrap().vicon_frames().unwrap(),
        frames[..kept as usize].to_vec()
    );
    let m = TakeManifest::load(&dir.join("take.json")).unwrap();
    let listed = &m.segments.iter().find(|s| s.stream == "markers").unwrap().files[0];
    assert_eq!(listed.rows, kept);
    assert_eq!(m.repairs.len(), 1);
    assert_eq!(m.repairs[0].offset, last.start);
    assert_eq!(m.repairs[0].bytes, cut_at as u64 - last.start);
}

#[test]
fn a_take_without_a_checksum_log_still_reads_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("old");
    let frames = record(&dir);
    std::fs::remove_file(dir.join(CHECKSUM_FILE)).unwrap();
    assert_eq!(TakeReader::open(&dir).unwrap().vicon_frames().unwrap(), frames);
    let report = validate_take(&dir).unwrap();
    assert!(report.ok, "{report:?}");
    assert!(report.checksums.starts_with("no checksums"), "{}", report.checksums);
}

#[test]
fn a_recorded_take_has_a_checksum_for_every_message() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sums");
    record(&dir);
    let report = validate_take(&dir).unwrap();
    assert!(report.ok && report.unchecked_batches.is_empty(), "{report:?}");
    // 3 schema messages, the marker batches (one or more per group) and an event batch.
    let n: usize = report
        .checksums
        .trim_start_matches("verified (")
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(n > 3 + GROUPS as usize, "{}", report.checksums);
}
