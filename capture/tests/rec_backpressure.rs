//! A stalled writer: a tiny queue drops frames explicitly, counts them, records a gap event
//! with exactly the dropped frame range, and raises a disk-stall alarm.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::{Backpressure, Recorder, RecorderConfig};
use lingo_capture::take::TakeReader;
use lingo_capture::validate::validate_take;
use lingo_schemas::EventKind;
use rec_common::*;

#[test]
fn a_stalled_writer_drops_counts_and_records_the_gap() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("stall");
    let clock = HostClock::new();
    let cfg = RecorderConfig {
        queue_capacity: 4,
        stall_threshold: Duration::from_millis(10),
        ..fast_config()
    };
    let (recorder, handle) =
        Recorder::start(&dir, manifest("stall", &clock), cfg, clock.clone()).unwrap();
    let pause = recorder.pause_hook();
    pause.pause();
    // Frame 0 reaches the writer, which then blocks in its write.
    handle.record_vicon(frame(0, 2, clock.now_ns())).unwrap();
    assert!(wait_until(|| pause.is_blocked()), "writer never blocked");

    let mut accepted = vec![0u32];
    let mut dropped = Vec::new();
    for n in 1..=30u32 {
        match handle.record_vicon(frame(n, 2, clock.now_ns())) {
            Ok(()) => accepted.push(n),
            Err(Backpressure::QueueFull) => dropped.push(n),
            Err(other) => panic!("frame {n}: {other:?}"),
        }
    }
    // The writer is blocked, so exactly the queue's capacity got in.
    assert_eq!(accepted.len(), 1 + 4);
    assert_eq!(dropped.len(), 30 - 4);
    assert_eq!(handle.stats().frames_dropped, dropped.len() as u64);
    assert_eq!(handle.stats().queue_depth, 4);
    std::thread::sleep(Duration::from_millis(30)); // longer than the stall threshold
    // The stall in progress shows in the live counters before its event can be written.
    assert!(handle.stats().write_in_progress_ms >= 30.0);
    pause.resume();

    // After the stall, frames flow again.
    for n in 31..40u32 {
        assert!(wait_until(|| handle.stats().queue_depth < 4));
        handle.record_vicon(frame(n, 2, clock.now_ns())).unwrap();
        accepted.push(n);
    }
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    assert_eq!(summary.stats.write_in_progress_ms, 0.0);
    assert_eq!(summary.stats.frames_written, accepted.len() as u64);
    assert!(summary.stats.disk_stalls >= 1);
    assert!(summary.stats.frames_held_back >= 4);

    let reader = TakeReader::open(&dir).unwrap();
    let numbers: Vec<u32> = reader.vicon_frames().unwrap().iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, accepted);
    let events = reader.events().unwrap();
    let gaps: Vec<(u64, u64, u64)> = events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::SourceGap { first_missing, last_missing, count, .. } => {
                Some((*first_missing, *last_missing, *count))
            }
            _ => None,
        })
        .collect();
    // The dropped frames are consecutive here, so they form one run.
    let (first, last) = (u64::from(dropped[0]), u64::from(*dropped.last().unwrap()));
    assert_eq!(gaps, vec![(first, last, dropped.len() as u64)]);
    assert!(events.iter().any(
        |e| matches!(e.kind, EventKind::DiskStall { stall_ns, .. } if stall_ns >= 10_000_000)
    ));

    // Validation sees the hole and that a gap event explains it.
    let report = validate_take(&dir).unwrap();
    assert_eq!(report.frame_gaps.len(), 1);
    let g = &report.frame_gaps[0];
    assert_eq!((g.first_missing, g.last_missing, g.count), (first, last, dropped.len() as u64));
    assert!(g.explained);
    assert_eq!(report.gap_events, 1);
}

#[test]
fn headset_drops_are_recorded_by_offer_index() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("hs");
    let clock = HostClock::new();
    let cfg = RecorderConfig { queue_capacity: 2, ..fast_config() };
    let (recorder, handle) =
        Recorder::start(&dir, manifest("hs", &clock), cfg, clock.clone()).unwrap();
    let pause = recorder.pause_hook();
    pause.pause();
    handle.record_headset(sample(0, clock.now_ns())).unwrap(); // offer index 0
    assert!(wait_until(|| pause.is_blocked()));
    let results: Vec<bool> =
        (1..8).map(|k| handle.record_headset(sample(k, clock.now_ns())).is_ok()).collect();
    pause.resume();
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    // Offer indices 1 and 2 fit the queue; 3..=7 are dropped.
    assert_eq!(results, vec![true, true, false, false, false, false, false]);
    assert_eq!(summary.stats.headset_dropped, 5);
    let events = TakeReader::open(&dir).unwrap().events().unwrap();
    let gap = events.iter().find_map(|e| match &e.kind {
        EventKind::SourceGap { source, first_missing, last_missing, .. } => {
            Some((source.clone(), *first_missing, *last_missing))
        }
        _ => None,
    });
    assert_eq!(gap, Some(("headset".to_string(), 3, 7)));
}
