//! The manifest is replaced atomically and is present from the start of a take.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::take::{MANIFEST_FILE, write_manifest_atomic};
use lingo_schemas::TakeManifest;
use rec_common::*;

fn leftovers(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

#[test]
fn atomic_write_replaces_the_manifest_and_leaves_no_temp_file() {
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    let mut m = manifest("m1", &clock);
    write_manifest_atomic(tmp.path(), &m).unwrap();
    assert_eq!(TakeManifest::load(&tmp.path().join(MANIFEST_FILE)).unwrap(), m);
    m.scene_id = "second".into();
    m.stop_unix_ns = Some(m.start_unix_ns + 5);
    write_manifest_atomic(tmp.path(), &m).unwrap();
    assert_eq!(TakeManifest::load(&tmp.path().join(MANIFEST_FILE)).unwrap(), m);
    assert!(leftovers(tmp.path()).is_empty());
}

#[test]
fn a_stale_temp_file_from_a_crash_neither_hides_nor_breaks_the_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    let m = manifest("m2", &clock);
    write_manifest_atomic(tmp.path(), &m).unwrap();
    // A crash mid-write leaves a half temp file beside the real manifest.
    std::fs::write(tmp.path().join(format!("{MANIFEST_FILE}.tmp")), b"{\"schema_ver").unwrap();
    assert_eq!(TakeManifest::load(&tmp.path().join(MANIFEST_FILE)).unwrap(), m);
    let mut m2 = m.clone();
    m2.planner_seed = 7;
    write_manifest_atomic(tmp.path(), &m2).unwrap();
    assert_eq!(TakeManifest::load(&tmp.path().join(MANIFEST_FILE)).unwrap(), m2);
    assert!(leftovers(tmp.path()).is_empty());
}

#[test]
fn the_manifest_exists_while_recording_and_gets_the_stop_time_at_stop() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("live");
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(&dir, manifest("live", &clock), fast_config(), clock.clone()).unwrap();
    let during = TakeManifest::load(&dir.join(MANIFEST_FILE)).unwrap();
    assert_eq!(during.take_id, "live");
    assert_eq!(during.stop_unix_ns, None);
    assert!(leftovers(&dir).is_empty(), "{:?}", leftovers(&dir));
    for n in 0..10 {
        handle.record_vicon(frame(n, 2, clock.now_ns())).unwrap();
    }
    let stop = clock.origin_unix_ns() + clock.now_ns();
    recorder.stop(stop).unwrap();
    let after = TakeManifest::load(&dir.join(MANIFEST_FILE)).unwrap();
    assert_eq!(after.stop_unix_ns, Some(stop));
    let markers = after.segments.iter().find(|s| s.stream == "markers").unwrap();
    assert_eq!(markers.files.iter().map(|f| f.rows).sum::<u64>(), 10);
    assert!(leftovers(&dir).is_empty());
}
