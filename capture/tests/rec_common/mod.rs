//! Helpers shared by the recorder tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::RecorderConfig;
use lingo_capture::recorder::bench::{bench_manifest, synthetic_frame};
use lingo_schemas::{
    EventKind, HeadsetSample, LocationFlags, SessionEvent, TakeManifest, ViconFrame,
};

pub fn manifest(take_id: &str, clock: &HostClock) -> TakeManifest {
    bench_manifest(take_id, 240.0, 90.0, clock)
}

pub fn fast_config() -> RecorderConfig {
    RecorderConfig { flush_interval: Duration::from_millis(2), ..RecorderConfig::default() }
}

pub fn frame(n: u32, markers: usize, host_ns: i64) -> ViconFrame {
    synthetic_frame(n, 240.0, markers, host_ns)
}

pub fn sample(k: i64, host_ns: i64) -> HeadsetSample {
    HeadsetSample {
        xr_time_ns: 1_000 + k * 11_111_111,
        host_receive_ns: host_ns,
        est_capture_ns: host_ns,
        position: [k as f32 * 0.01, 1.6, -0.5],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        flags: LocationFlags::from_bits(0xF),
        space: "view".into(),
        left_grip: None,
        right_grip: None,
    }
}

pub fn note(id: u64, host_ns: i64, text: &str) -> SessionEvent {
    SessionEvent {
        id,
        host_ns,
        origin: "controller".into(),
        kind: EventKind::Note { text: text.into() },
    }
}

/// Waits (bounded, 10 s) until `cond` holds.
pub fn wait_until(mut cond: impl FnMut() -> bool) -> bool {
    for _ in 0..10_000 {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    false
}

/// Copies a take directory's plain files into a new directory.
pub fn copy_dir(from: &Path, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
    to.to_path_buf()
}
