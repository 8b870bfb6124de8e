//! The recorder benchmark function: a short smoke run checks its accounting; the long runs
//! (ignored; `cargo test --release -p lingo-capture --test rec_bench -- --ignored --nocapture`)
//! print JSON lines for the 50 ms default and a 1 ms flush interval.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use lingo_capture::recorder::RecorderConfig;
use lingo_capture::recorder::bench::{bench_recorder, bench_recorder_with};
use lingo_capture::take::TakeReader;

#[test]
fn bench_accounting_matches_the_take_it_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let r = bench_recorder(0.25, 2000.0, 10, 90.0, tmp.path(), Duration::from_millis(5)).unwrap();
    assert_eq!(r.frames_offered, 500);
    assert_eq!(r.frames_written + r.frames_lost, r.frames_offered);
    // The take on disk holds exactly what the report says was written.
    let take = std::fs::read_dir(tmp.path()).unwrap().next().unwrap().unwrap().path();
    let reader = TakeReader::open(&take).unwrap();
    assert_eq!(reader.vicon_frames().unwrap().len() as u64, r.frames_written);
    assert_eq!(reader.headset_samples().unwrap().len() as u64, r.headset_written);
    assert_eq!(r.latency.count, r.frames_written + r.headset_written);
    assert!(r.latency.p50_ms <= r.latency.p99_ms && r.latency.p99_ms <= r.latency.max_ms);
    assert!(r.bytes_per_s > 0.0);
    // The disk under the take is named and its own sync latency measured in the same run.
    let fs = r.disk.filesystem.as_ref().expect("the take directory's filesystem is named");
    assert!(!fs.fstype.is_empty() && !fs.device.is_empty(), "{fs:?}");
    assert_eq!(r.disk.fdatasync.count, 200);
    assert!(r.disk.fdatasync.p50_ms <= r.disk.fdatasync.p99_ms);
    let ratio = r.p99_over_disk_p99.expect("a ratio to the disk's p99");
    let expected = r.latency.p99_ms / r.disk.fdatasync.p99_ms;
    assert!((ratio - expected).abs() <= 1e-9 * expected.max(1.0), "{ratio} vs {expected}");
    if fs.fstype == "tmpfs" {
        assert!(r.disk.sync_is_noop, "tmpfs syncs reach no device");
    }
}

#[test]
fn a_memory_filesystem_is_no_durability_figure() {
    // issue 15 item 21: on tmpfs the bench reported its latency target met, though fsync
    // there does nothing. /dev/shm is tmpfs on Linux; skip where it is not.
    let shm = std::path::Path::new("/dev/shm");
    let on_tmpfs =
        lingo_capture::recorder::bench::filesystem_of(shm).is_some_and(|f| f.fstype == "tmpfs");
    if !on_tmpfs {
        println!("skipped: /dev/shm is not a tmpfs here");
        return;
    }
    let tmp = tempfile::tempdir_in(shm).unwrap();
    let d = lingo_capture::recorder::bench::probe_disk(tmp.path(), 50).unwrap();
    assert!(d.sync_is_noop, "{d:?}");
    assert_eq!(d.filesystem.unwrap().fstype, "tmpfs");
}

#[test]
fn group_commit_writes_everything_too() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = RecorderConfig { sync_when_idle: true, ..RecorderConfig::default() };
    let r = bench_recorder_with(0.2, 1000.0, 5, 90.0, tmp.path(), cfg).unwrap();
    assert_eq!(r.frames_offered, 200);
    assert_eq!(r.frames_written, 200);
    assert_eq!(r.headset_written, r.headset_offered);
}

#[test]
#[ignore = "benchmark: minutes of wall time; prints JSON lines"]
fn bench_default_and_short_flush_intervals() {
    let secs: f64 =
        std::env::var("REC_BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0);
    for (ms, idle) in [(50.0, false), (5.0, false), (1.0, false), (50.0, true)] {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            flush_interval: Duration::from_secs_f64(ms / 1e3),
            sync_when_idle: idle,
            ..RecorderConfig::default()
        };
        let r = bench_recorder_with(secs, 2000.0, 100, 90.0, tmp.path(), cfg).unwrap();
        println!("{}", serde_json::to_string(&r).unwrap());
    }
}
