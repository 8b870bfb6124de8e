//! A new take is durable as a directory entry: the recorder fsyncs the directory that holds
//! the take (and any directory it had to create above it), not only the take's own files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::take::dir_sync_probe::DirSyncProbe;
use rec_common::*;

#[test]
fn starting_a_take_fsyncs_the_takes_directory_and_the_ones_it_created() {
    let probe = DirSyncProbe::start();
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    // `takes/` does not exist yet: the recorder creates it and the take inside it.
    let takes = tmp.path().join("takes");
    let take_dir = takes.join("t1");
    let (rec, _h) =
        Recorder::start(&take_dir, manifest("t1", &clock), fast_config(), clock.clone()).unwrap();
    rec.stop(1).unwrap();
    assert!(probe.synced(&take_dir), "the take directory itself is synced");
    assert!(probe.synced(&takes), "the new take's entry in takes/ must be fsynced");
    assert!(probe.synced(tmp.path()), "the new takes/ entry in its parent must be fsynced");
}

#[test]
fn a_take_directory_made_by_the_caller_still_gets_its_parent_synced() {
    let probe = DirSyncProbe::start();
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    let takes = tmp.path().join("takes");
    std::fs::create_dir(&takes).unwrap();
    let take_dir = takes.join("t2");
    // The session used to create the directory itself (plain mkdir, no fsync) first.
    std::fs::create_dir(&take_dir).unwrap();
    let (rec, _h) =
        Recorder::start(&take_dir, manifest("t2", &clock), fast_config(), clock.clone()).unwrap();
    rec.stop(1).unwrap();
    assert!(probe.synced(&takes), "takes/ must be fsynced once the take is in it");
}
