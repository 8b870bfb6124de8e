//! A recorder process killed with SIGKILL: after repair the take opens, holds frames 0..R in
//! order with no hole, and R covers every frame the recorder had reported durable before
//! the kill. The child is this test binary itself, re-run with an environment variable.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::{Recorder, RecorderConfig};
use lingo_capture::repair::repair_take;
use lingo_capture::take::{TakeError, TakeReader};
use lingo_capture::validate::validate_take;
use rec_common::*;

const CHILD_ENV: &str = "LINGO_REC_CRASH_CHILD_DIR";

/// The child: records until killed (bounded at 60 s), printing the durable count.
#[test]
fn child_records_until_killed() {
    let Ok(dir) = std::env::var(CHILD_ENV) else { return };
    let clock = HostClock::new();
    let cfg =
        RecorderConfig { flush_interval: Duration::from_millis(5), ..RecorderConfig::default() };
    let (_recorder, handle) =
        Recorder::start(std::path::Path::new(&dir), manifest("crash", &clock), cfg, clock.clone())
            .unwrap();
    let mut out = std::io::stdout().lock();
    for n in 0..120_000u32 {
        handle.record_vicon(frame(n, 20, clock.now_ns())).unwrap();
        if n % 20 == 0 {
            writeln!(out, "durable {}", handle.stats().frames_written).unwrap();
            out.flush().unwrap();
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

#[test]
fn sigkill_loses_nothing_that_was_durable() {
    if std::env::var(CHILD_ENV).is_ok() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("crash");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["child_records_until_killed", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut durable = 0u64;
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap();
        if let Some(n) = line.strip_prefix("durable ") {
            durable = n.trim().parse().unwrap();
            if durable >= 300 {
                break;
            }
        }
    }
    assert!(durable >= 300, "child stopped before recording (durable {durable})");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    // The crashed take may or may not end inside a batch; either way repair makes it open.
    match TakeReader::open(&dir) {
        Ok(_) | Err(TakeError::NeedsRepair { .. }) => {}
        Err(other) => panic!("crashed take: unexpected error {other}"),
    }
    let report = repair_take(&dir).unwrap();
    let reader = TakeReader::open(&dir).unwrap();
    let frames = reader.vicon_frames().unwrap();
    let numbers: Vec<u32> = frames.iter().map(|f| f.frame_number).collect();
    let expected: Vec<u32> = (0..numbers.len() as u32).collect();
    assert_eq!(numbers, expected, "frames must be 0..R in order (repair: {report:?})");
    assert!(frames.len() as u64 >= durable, "{} recorded < {durable} durable", frames.len());
    assert_eq!(reader.manifest().stop_unix_ns, None);
    let v = validate_take(&dir).unwrap();
    assert!(v.frame_gaps.is_empty() && !v.stopped_cleanly, "{v:?}");
}
