//! Crash tails: truncation at every byte offset of the last batch, repair, garbage segments.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::path::{Path, PathBuf};

use arrow_ipc::writer::StreamWriter;
use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::repair::repair_take;
use lingo_capture::take::{
    SegmentTail, TakeError, TakeReader, scan_segment, write_manifest_atomic,
};
use lingo_schemas::{Record, ViconFrame};
use rec_common::*;

/// A take whose `markers-000.arrows` holds `batches` batches of 2 one-marker frames, written by arrow's
/// own writer with no end marker (a live segment). Returns the directory, the frames per batch
/// and the byte offset where each message ends (schema first), taken from the writer's output
/// length after each write.
fn live_take(root: &Path, batches: usize) -> (PathBuf, Vec<Vec<ViconFrame>>, Vec<usize>, Vec<u8>) {
    let dir = root.join("live");
    std::fs::create_dir_all(&dir).unwrap();
    let clock = HostClock::new();
    write_manifest_atomic(&dir, &manifest("live", &clock)).unwrap();
    let mut writer = StreamWriter::try_new(Vec::new(), &ViconFrame::schema()).unwrap();
    let mut ends = vec![writer.get_ref().len()];
    let mut per_batch = Vec::new();
    for b in 0..batches {
        let rows: Vec<ViconFrame> =
            (0..2).map(|k| frame((b * 2 + k) as u32, 1, (b * 2 + k) as i64 * 1000)).collect();
        writer.write(&ViconFrame::to_record_batch(&rows).unwrap()).unwrap();
        ends.push(writer.get_ref().len());
        per_batch.push(rows);
    }
    let bytes = writer.into_inner().unwrap();
    std::fs::write(dir.join("markers-000.arrows"), &bytes).unwrap();
    (dir, per_batch, ends, bytes)
}

#[test]
fn every_cut_inside_the_last_batch_keeps_exactly_the_whole_batches_before_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, per_batch, ends, bytes) = live_take(tmp.path(), 3);
    // The whole take opens as it is.
    let all: Vec<ViconFrame> = per_batch.concat();
    assert_eq!(TakeReader::open(&dir).unwrap().vicon_frames().unwrap(), all);

    let last_start = ends[ends.len() - 2];
    let last_end = ends[ends.len() - 1];
    let kept_frames: Vec<ViconFrame> = per_batch[..per_batch.len() - 1].concat();
    // Every offset: the framing scan finds the incomplete batch and keeps exactly the bytes
    // before it (in memory, fast).
    for cut_at in last_start + 1..last_end {
        let scan = scan_segment("m", &bytes[..cut_at]);
        assert!(
            matches!(scan.tail, SegmentTail::Truncated { offset, .. } if offset == last_start as u64),
            "cut at {cut_at}: {:?}",
            scan.tail
        );
        assert_eq!(scan.keep_len(), last_start as u64, "cut at {cut_at}");
        assert_eq!(scan.batches(), per_batch.len() - 1, "cut at {cut_at}");
    }
    // Files on disk (each repair syncs three times, so a spread of offsets rather than all):
    // the first and last bytes, the 8-byte prefix edges, and every 61st offset between.
    let mut offsets: Vec<usize> = (last_start + 1..last_end).step_by(61).collect();
    offsets.extend([
        last_start + 1,
        last_start + 4,
        last_start + 7,
        last_start + 8,
        last_start + 9,
    ]);
    offsets.extend([last_end - 2, last_end - 1]);
    let work = copy_dir(&dir, &tmp.path().join("work"));
    let seg = work.join("markers-000.arrows");
    for cut_at in offsets {
        std::fs::write(&seg, &bytes[..cut_at]).unwrap();

        match TakeReader::open(&work) {
            Err(TakeError::NeedsRepair { file, offset, .. }) => {
                assert!(file.ends_with("markers-000.arrows"), "{file}");
                assert_eq!(offset, last_start as u64, "cut at {cut_at}");
            }
            other => panic!("cut at {cut_at}: expected NeedsRepair, got {other:?}"),
        }
        let report = repair_take(&work).unwrap();
        let r = report.segments.iter().find(|s| s.file.ends_with("markers-000.arrows")).unwrap();
        assert_eq!(r.bytes_kept, last_start as u64, "cut at {cut_at}");
        assert_eq!(r.bytes_cut, (cut_at - last_start) as u64, "cut at {cut_at}");
        assert_eq!(r.batches_kept, per_batch.len() - 1);
        assert!(r.reason.is_some());
        // The cut bytes are kept aside, byte for byte.
        let side = std::fs::read(r.cut_file.as_ref().unwrap()).unwrap();
        assert_eq!(side, &bytes[last_start..cut_at]);
        assert_eq!(std::fs::metadata(&seg).unwrap().len(), last_start as u64);

        let reader = TakeReader::open(&work).unwrap();
        assert_eq!(reader.vicon_frames().unwrap(), kept_frames, "cut at {cut_at}");
        // Idempotent: a second repair finds nothing to cut.
        let again = repair_take(&work).unwrap();
        assert!(again.was_clean(), "cut at {cut_at}: {again:?}");
        std::fs::remove_file(r.cut_file.as_ref().unwrap()).unwrap();
    }
}

#[test]
fn a_cut_at_a_batch_boundary_needs_no_repair() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, per_batch, ends, bytes) = live_take(tmp.path(), 3);
    std::fs::write(dir.join("markers-000.arrows"), &bytes[..ends[2]]).unwrap();
    let frames = TakeReader::open(&dir).unwrap().vicon_frames().unwrap();
    assert_eq!(frames, per_batch[..2].concat());
    assert!(repair_take(&dir).unwrap().was_clean());
}

#[test]
fn a_segment_cut_inside_its_schema_is_unreadable_and_nothing_is_changed() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _, ends, bytes) = live_take(tmp.path(), 2);
    for cut_at in [1, 7, 8, 9, ends[0] / 2, ends[0] - 1] {
        let seg = dir.join("markers-000.arrows");
        std::fs::write(&seg, &bytes[..cut_at]).unwrap();
        match repair_take(&dir) {
            Err(TakeError::Unreadable { file, offset, .. }) => {
                assert!(file.ends_with("markers-000.arrows"));
                assert_eq!(offset, 0);
            }
            other => panic!("cut at {cut_at}: expected Unreadable, got {other:?}"),
        }
        assert_eq!(std::fs::read(&seg).unwrap(), &bytes[..cut_at], "repair must not touch it");
        assert!(matches!(TakeReader::open(&dir), Err(TakeError::Unreadable { .. })));
    }
}

#[test]
fn garbage_gives_an_error_naming_the_file_and_offset() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _, ends, bytes) = live_take(tmp.path(), 2);
    let seg = dir.join("markers-000.arrows");

    // Wholly garbage: unreadable at byte 0.
    std::fs::write(&seg, b"this is not an arrow stream at all, just text").unwrap();
    let err = TakeReader::open(&dir).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, TakeError::Unreadable { offset: 0, .. }), "{err:?}");
    assert!(text.contains("markers-000.arrows") && text.contains("byte 0"), "{text}");

    // Whole batches, then garbage: corrupt at the first garbage byte.
    let mut spoiled = bytes[..ends[2]].to_vec();
    spoiled.extend_from_slice(&[0x13; 40]);
    std::fs::write(&seg, &spoiled).unwrap();
    let err = TakeReader::open(&dir).unwrap_err();
    match &err {
        TakeError::Corrupt { file, offset, .. } => {
            assert!(file.ends_with("markers-000.arrows"));
            assert_eq!(*offset, ends[2] as u64);
        }
        other => panic!("expected Corrupt, got {other:?}"),
    }
    assert!(err.to_string().contains(&format!("byte {}", ends[2])), "{err}");

    // A metadata flatbuffer that does not verify: corrupt at the message start.
    let mut bad_meta = bytes[..ends[1]].to_vec();
    bad_meta.extend_from_slice(&[0xFF, 0xFF, 0xFF, 0xFF, 16, 0, 0, 0]);
    bad_meta.extend_from_slice(&[0xAB; 16]);
    std::fs::write(&seg, &bad_meta).unwrap();
    match TakeReader::open(&dir) {
        Err(TakeError::Corrupt { offset, .. }) => assert_eq!(offset, ends[1] as u64),
        other => panic!("expected Corrupt, got {other:?}"),
    }
}

#[test]
fn a_recorded_take_cut_in_its_end_marker_is_repaired() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(&dir, manifest("rec", &clock), fast_config(), clock.clone()).unwrap();
    let frames: Vec<ViconFrame> = (0..20).map(|n| frame(n, 4, clock.now_ns())).collect();
    for f in &frames {
        handle.record_vicon(f.clone()).unwrap();
    }
    recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    let seg = dir.join("markers-000.arrows");
    let bytes = std::fs::read(&seg).unwrap();
    // Drop 3 of the 8 bytes of the end-of-stream marker.
    std::fs::write(&seg, &bytes[..bytes.len() - 3]).unwrap();
    assert!(matches!(TakeReader::open(&dir), Err(TakeError::NeedsRepair { .. })));
    // A crash while creating the next segment leaves its temp file: reported, not touched.
    std::fs::write(dir.join("markers-001.arrows.tmp"), b"\xff\xff").unwrap();
    let report = repair_take(&dir).unwrap();
    assert_eq!(report.bytes_cut(), 5, "{report:#?}");
    assert_eq!(report.stray_temp_files.len(), 1);
    assert!(report.stray_temp_files[0].ends_with("markers-001.arrows.tmp"));
    assert!(dir.join("markers-001.arrows.tmp").exists());
    assert_eq!(TakeReader::open(&dir).unwrap().vicon_frames().unwrap(), frames);
}
