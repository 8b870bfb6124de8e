//! `validate_take` on clean takes and takes with holes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::validate::validate_take;
use rec_common::*;

fn record(dir: &std::path::Path, numbers: impl Iterator<Item = u32>) {
    let clock = HostClock::new();
    let id = dir.file_name().unwrap().to_str().unwrap().to_string();
    let (recorder, handle) =
        Recorder::start(dir, manifest(&id, &clock), fast_config(), clock.clone()).unwrap();
    for (k, n) in numbers.enumerate() {
        handle.record_vicon(frame(n, 3, clock.now_ns())).unwrap();
        if k % 4 == 0 {
            handle.record_headset(sample(k as i64, clock.now_ns())).unwrap();
        }
    }
    handle.record_event(note(1, clock.now_ns(), "hello")).unwrap();
    recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
}

#[test]
fn a_clean_take_validates() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("clean");
    record(&dir, 100..150);
    let report = validate_take(&dir).unwrap();
    assert!(report.ok, "{report:?}");
    assert!(report.frame_gaps.is_empty());
    assert_eq!(report.frame_range, Some((100, 149)));
    assert_eq!(report.streams[0].rows, 50);
    assert!(report.stopped_cleanly);
    // The report serialises (for `lingo capture validate --json`).
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["ok"], serde_json::Value::Bool(true));
}

#[test]
fn holes_in_frame_numbers_are_reported_with_their_ranges() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("holes");
    // 0..=10, then 15..=20, then 22..=24: holes 11..=14 and 21.
    record(&dir, (0..=10).chain(15..=20).chain(22..=24));
    let report = validate_take(&dir).unwrap();
    assert!(!report.ok);
    let gaps: Vec<(u64, u64, u64, bool)> = report
        .frame_gaps
        .iter()
        .map(|g| (g.first_missing, g.last_missing, g.count, g.explained))
        .collect();
    assert_eq!(gaps, vec![(11, 14, 4, false), (21, 21, 1, false)]);
    assert_eq!(report.frame_gaps[0].source, "vicon");
}

#[test]
fn a_listed_segment_that_is_missing_fails_validation() {
    // issue 15 item 4: a segment the manifest lists but the disk lacks was skipped silently
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("missing");
    record(&dir, 0..40);
    let headset: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("headset-"))
        .collect();
    assert!(!headset.is_empty());
    std::fs::remove_file(&headset[0]).unwrap();
    let report = validate_take(&dir).unwrap();
    assert!(!report.ok, "{report:?}");
    let name = headset[0].file_name().unwrap().to_str().unwrap();
    assert_eq!(report.missing_segments, vec![name.to_string()]);
}
