//! Replay of a take written here segment by segment (Arrow IPC stream format): frames and
//! samples come back with their source stamps, host times re-stamped and paced; a truncated
//! segment is reported with its file and the byte offset of the broken message.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;

use arrow_ipc::writer::StreamWriter;
use lingo_capture::clock::HostClock;
use lingo_capture::source::replay::{
    ReplayHeadsetSource, ReplayMarkerSource, ReplaySpeed, ReplayTiming, read_stream,
};
use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};
use lingo_capture::source::{HeadsetSource, MarkerSource, SourceError};
use lingo_schemas::{HeadsetSample, LocationFlags, Record, ViconFrame};

/// Writes `batches` to `path` as one IPC stream and returns the byte offset of each batch.
fn write_segment<T: Record>(path: &Path, batches: &[&[T]]) -> Vec<usize> {
    let mut w = StreamWriter::try_new(Vec::new(), &T::schema()).unwrap();
    let mut offsets = Vec::new();
    for rows in batches {
        offsets.push(w.get_ref().len());
        w.write(&T::to_record_batch(rows).unwrap()).unwrap();
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().unwrap()).unwrap();
    offsets
}

fn frames() -> Vec<ViconFrame> {
    let src = SyntheticMarkerSource::new(SyntheticConfig {
        rate_hz: 240.0,
        markers: 5,
        ..SyntheticConfig::default()
    });
    // Recorded host times on the old clock: 240 Hz from 7 s.
    (0..150)
        .map(|k| src.frame_at(k, 7_000_000_000 + (k as f64 * 1e9 / 240.0).round() as i64))
        .collect()
}

fn samples() -> Vec<HeadsetSample> {
    (0..40)
        .map(|i| {
            let host = 7_000_000_000 + (i as f64 * 1e9 / 90.0).round() as i64 + 300_000;
            HeadsetSample {
                xr_time_ns: 9_000_000_000 + i * 11_111_111,
                host_receive_ns: host,
                est_capture_ns: host - 1_500_000,
                position: [0.1 * i as f32, 1.6, 0.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                flags: LocationFlags::from_bits(0xF),
                space: "view".into(),
                left_grip: None,
                right_grip: None,
            }
        })
        .collect()
}

fn write_take(dir: &Path) -> Vec<usize> {
    let f = frames();
    write_segment(&dir.join("markers-000.arrows"), &[&f[..60], &f[60..100]]);
    let offsets = write_segment(&dir.join("markers-001.arrows"), &[&f[100..120], &f[120..150]]);
    let s = samples();
    write_segment(&dir.join("headset-000.arrows"), &[&s[..]]);
    offsets
}

#[test]
fn replay_at_max_reproduces_the_frames() {
    let dir = tempfile::tempdir().unwrap();
    write_take(dir.path());
    let mut src = ReplayMarkerSource::open(dir.path(), ReplaySpeed::Max).unwrap();
    assert_eq!(src.info().nominal_rate_hz, Some(240.0));
    let clock = HostClock::new();
    src.connect(&clock).unwrap();
    let original = frames();
    let mut got = Vec::new();
    while let Some(f) = src.next_frame(&clock).unwrap() {
        got.push(f);
    }
    assert_eq!(got.len(), original.len());
    for (g, o) in got.iter().zip(&original) {
        // Source stamps and data kept; host times re-stamped on the new clock.
        assert_eq!(g.frame_number, o.frame_number);
        assert_eq!(g.hardware_frame_number, o.hardware_frame_number);
        assert_eq!(g.subjects, o.subjects);
        assert_eq!(g.unlabeled_markers, o.unlabeled_markers);
        assert_eq!(g.host_receive_ns - g.est_capture_ns, o.host_receive_ns - o.est_capture_ns);
        assert!(g.host_receive_ns < 7_000_000_000, "stamped on the replaying clock");
    }
    lingo_schemas::vicon::validate(&got).unwrap();
    // The helper reads the same rows.
    assert_eq!(read_stream::<ViconFrame>(dir.path(), "markers").unwrap(), original);
}

#[test]
fn replay_at_speed_keeps_the_original_spacing() {
    let dir = tempfile::tempdir().unwrap();
    write_take(dir.path());
    let clock = HostClock::new();
    let start = clock.now_ns() + 1_000_000;
    let mut timing = ReplayTiming::for_take(dir.path(), ReplaySpeed::Factor(4.0)).unwrap();
    assert_eq!(timing.take_origin_ns, 7_000_000_000, "the earliest host time over both streams");
    timing.start_host_ns = Some(start);
    let mut markers = ReplayMarkerSource::open_with(dir.path(), timing).unwrap();
    let mut headset = ReplayHeadsetSource::open_with(dir.path(), timing).unwrap();
    markers.connect(&clock).unwrap();
    headset.connect(&clock).unwrap();
    let original = frames();
    let mut n = 0;
    while let Some(f) = markers.next_frame(&clock).unwrap() {
        let due =
            start + ((original[n].host_receive_ns - 7_000_000_000) as f64 / 4.0).round() as i64;
        assert!(clock.now_ns() >= due, "frame {n} played before its time");
        assert_eq!(f.host_receive_ns, due, "frame {n} is stamped with its due time");
        n += 1;
    }
    assert_eq!(n, 150);
    let s_orig = samples();
    let mut m = 0;
    while let Some(s) = headset.next_sample(&clock).unwrap() {
        assert_eq!(s.xr_time_ns, s_orig[m].xr_time_ns);
        assert_eq!(s.position, s_orig[m].position);
        assert_eq!(s.host_receive_ns - s.est_capture_ns, 1_500_000);
        let due = start + ((s_orig[m].host_receive_ns - 7_000_000_000) as f64 / 4.0).round() as i64;
        assert!(clock.now_ns() >= due, "sample {m} played before its time");
        assert_eq!(s.host_receive_ns, due, "sample {m} is stamped with its due time");
        m += 1;
    }
    assert_eq!(m, 40);
}

#[test]
fn truncated_segment_names_file_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let offsets = write_take(dir.path());
    let path = dir.path().join("markers-001.arrows");
    let bytes = std::fs::read(&path).unwrap();
    // Cut inside the second batch of the second segment.
    std::fs::write(&path, &bytes[..offsets[1] + 40]).unwrap();
    let mut src = ReplayMarkerSource::open(dir.path(), ReplaySpeed::Max).unwrap();
    let clock = HostClock::new();
    src.connect(&clock).unwrap();
    let mut ok = 0;
    let err = loop {
        match src.next_frame(&clock) {
            Ok(Some(_)) => ok += 1,
            Ok(None) => panic!("the truncation was not noticed"),
            Err(e) => break e,
        }
    };
    // Every frame before the broken batch came through.
    assert_eq!(ok, 120);
    match &err {
        SourceError::BadInput { message, .. } => {
            assert!(message.contains("markers-001.arrows"), "{message}");
            assert!(message.contains(&format!("byte offset {}", offsets[1])), "{message}");
        }
        other => panic!("expected BadInput, got {other:?}"),
    }
}

#[test]
fn speed_parses() {
    assert_eq!(ReplaySpeed::parse("max"), Some(ReplaySpeed::Max));
    assert_eq!(ReplaySpeed::parse("1"), Some(ReplaySpeed::Factor(1.0)));
    assert_eq!(ReplaySpeed::parse("2.5"), Some(ReplaySpeed::Factor(2.5)));
    assert_eq!(ReplaySpeed::parse("0"), None);
    assert_eq!(ReplaySpeed::parse("fast"), None);
}
