//! Round trips through the recorder and the take reader, and segment rotation.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::{Backpressure, Recorder, RecorderConfig};
use lingo_capture::take::{
    SegmentTail, Stream, TakeDir, TakeReader, read_segment_bytes, scan_segment,
};
use rec_common::*;

#[test]
fn frames_samples_and_events_come_back_exactly_and_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("take-1");
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(&dir, manifest("take-1", &clock), fast_config(), clock.clone()).unwrap();
    let mut frames = Vec::new();
    let mut samples = Vec::new();
    let mut events = Vec::new();
    for n in 0..600u32 {
        let f = frame(n, 5, clock.now_ns());
        frames.push(f.clone());
        handle.record_vicon(f).unwrap();
        if n % 3 == 0 {
            let s = sample(i64::from(n / 3), clock.now_ns());
            samples.push(s.clone());
            handle.record_headset(s).unwrap();
        }
        if n % 100 == 0 {
            let e = note(u64::from(n), clock.now_ns(), &format!("event {n}"));
            events.push(e.clone());
            handle.record_event(e).unwrap();
        }
        if n % 50 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let stop = clock.origin_unix_ns() + clock.now_ns();
    let summary = recorder.stop(stop).unwrap();
    assert_eq!(summary.stats.frames_written, 600);
    assert_eq!(summary.stats.frames_dropped, 0);

    let reader = TakeReader::open(&dir).unwrap();
    assert_eq!(reader.vicon_frames().unwrap(), frames);
    assert_eq!(reader.headset_samples().unwrap(), samples);
    assert_eq!(reader.events().unwrap(), events);
    let m = reader.manifest();
    assert_eq!(m.stop_unix_ns, Some(stop));
    let listed: u64 = m
        .segments
        .iter()
        .filter(|s| s.stream == "markers")
        .flat_map(|s| &s.files)
        .map(|f| f.rows)
        .sum();
    assert_eq!(listed, 600);
    // A clean stop closes every segment with the end-of-stream marker.
    for info in reader.segments() {
        assert_eq!(info.scan.tail, SegmentTail::Finished, "{}", info.path.display());
    }
    // Rows offered after stop are refused and counted.
    assert_eq!(handle.record_vicon(frame(600, 5, clock.now_ns())), Err(Backpressure::Stopped));
    assert_eq!(handle.stats().frames_dropped, 1);
}

#[test]
fn segments_rotate_by_size_and_each_is_a_whole_stream() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("take-rot");
    let clock = HostClock::new();
    // Every flush that wrote rows pushes the segment past 1 byte, so each rotates.
    let cfg = RecorderConfig { segment_max_bytes: 1, ..fast_config() };
    let (recorder, handle) =
        Recorder::start(&dir, manifest("take-rot", &clock), cfg, clock.clone()).unwrap();
    let mut frames = Vec::new();
    for n in 0..40u32 {
        let f = frame(n, 3, clock.now_ns());
        frames.push(f.clone());
        handle.record_vicon(f).unwrap();
        if n % 10 == 9 {
            // Let a flush happen between chunks.
            let written = u64::from(n) + 1;
            assert!(wait_until(|| handle.stats().frames_written == written));
        }
    }
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    let take = TakeDir::new(&dir);
    let files = take.segments(Stream::Markers).unwrap();
    assert!(files.len() >= 4, "{} marker segments", files.len());
    let markers = summary.segments.iter().find(|s| s.stream == "markers").unwrap();
    assert_eq!(markers.files.len(), files.len());
    // Each file on its own: a schema message first, rows as the manifest says.
    let mut rows_total = 0;
    for (path, listed) in files.iter().zip(&markers.files) {
        let bytes = read_segment_bytes(path).unwrap();
        let scan = scan_segment(&path.display().to_string(), &bytes);
        assert!(scan.has_schema());
        assert_eq!(scan.tail, SegmentTail::Finished);
        let one =
            arrow_ipc::reader::StreamReader::try_new(std::io::Cursor::new(bytes), None).unwrap();
        let rows: usize = one.map(|b| b.unwrap().num_rows()).sum();
        assert_eq!(rows as u64, listed.rows, "{}", path.display());
        assert_eq!(path.file_name().unwrap().to_str().unwrap(), listed.file);
        rows_total += rows;
    }
    assert_eq!(rows_total, 40);
    assert_eq!(TakeReader::open(&dir).unwrap().vicon_frames().unwrap(), frames);
}

#[test]
fn a_take_directory_is_never_overwritten() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("take-x");
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(&dir, manifest("take-x", &clock), fast_config(), clock.clone()).unwrap();
    handle.record_vicon(frame(0, 2, clock.now_ns())).unwrap();
    recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    let before = std::fs::read(dir.join("markers-000.arrows")).unwrap();
    let again = Recorder::start(&dir, manifest("take-x", &clock), fast_config(), clock.clone());
    assert!(matches!(again, Err(lingo_capture::recorder::RecorderError::TakeExists { .. })));
    assert_eq!(std::fs::read(dir.join("markers-000.arrows")).unwrap(), before);
}
