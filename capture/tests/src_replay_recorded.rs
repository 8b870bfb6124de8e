//! End to end over the real recorder: synthetic markers (240 Hz) and headset (90 Hz) run on
//! their runners into the hub, the hub feeds the recorder, and the recorded take replays
//! through the replay sources with every frame and sample as recorded (host times aside).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::hub::{Hub, RecorderSink};
use lingo_capture::recorder::{Recorder, RecorderConfig};
use lingo_capture::source::replay::{ReplayHeadsetSource, ReplayMarkerSource, ReplaySpeed};
use lingo_capture::source::runner::{
    RunnerConfig, SourceOutput, spawn_headset_source, spawn_marker_source,
};
use lingo_capture::source::synthetic::{
    SyntheticConfig, SyntheticHeadsetConfig, SyntheticHeadsetSource, SyntheticMarkerSource,
};
use lingo_capture::source::{HeadsetSource, MarkerSource};
use lingo_capture::take::TakeReader;
use lingo_schemas::{ActorInfo, SCHEMA_VERSION, TakeManifest};

#[test]
fn a_recorded_synthetic_take_replays_frame_for_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("take-src");
    let clock = HostClock::new();
    let markers = SyntheticMarkerSource::new(SyntheticConfig {
        frames: Some(240),
        markers: 20,
        ..SyntheticConfig::default()
    });
    let headset = SyntheticHeadsetSource::new(SyntheticHeadsetConfig {
        samples: Some(90),
        ..SyntheticHeadsetConfig::default()
    });
    let manifest = TakeManifest {
        schema_version: SCHEMA_VERSION.into(),
        take_id: "take-src".into(),
        scene_id: "none".into(),
        actor: ActorInfo { id: "a0".into(), height_m: None, notes: None },
        marker_layout: "synthetic".into(),
        sources: vec![markers.info(), headset.info()],
        calibration: None,
        planner_seed: 0,
        start_unix_ns: clock.origin_unix_ns() + clock.now_ns(),
        stop_unix_ns: None,
        host_epoch_unix_ns: None,
        recorder_failure: None,
        repairs: Vec::new(),
        software_version: "lingo test".into(),
        segments: vec![],
    };
    let cfg =
        RecorderConfig { flush_interval: Duration::from_millis(5), ..RecorderConfig::default() };
    let (recorder, handle) = Recorder::start(&dir, manifest, cfg, clock.clone()).unwrap();
    let hub = Hub::new(4096);
    hub.set_recorder(Arc::new(RecorderSink::new(
        handle,
        clock.clone(),
        Arc::new(AtomicU64::new(1)),
    )));
    // A live consumer keeping what it saw, to compare with the take.
    let seen = Arc::new(Mutex::new(Vec::new()));
    let mut rx = hub.subscribe();
    let seen_w = seen.clone();
    let consumer = std::thread::spawn(move || {
        while let Ok(item) = rx.blocking_recv() {
            seen_w.lock().unwrap().push(item);
        }
    });
    let stop = Arc::new(AtomicBool::new(false));
    let rcfg = RunnerConfig { late_factor: 1e9, ..RunnerConfig::default() };
    let m = spawn_marker_source(
        Box::new(markers),
        clock.clone(),
        hub.sink(),
        rcfg.clone(),
        stop.clone(),
    );
    let h = spawn_headset_source(Box::new(headset), clock.clone(), hub.sink(), rcfg, stop);
    m.join().unwrap();
    h.join().unwrap();
    let stats = hub.stats();
    drop(hub);
    consumer.join().unwrap();
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    assert_eq!(summary.stats.frames_dropped, 0);
    assert_eq!(stats.refused, 0);

    let reader = TakeReader::open(&dir).unwrap();
    let recorded = reader.vicon_frames().unwrap();
    let recorded_samples = reader.headset_samples().unwrap();
    assert_eq!(recorded.len(), 240);
    assert_eq!(recorded_samples.len(), 90);
    let numbers: Vec<u32> = recorded.iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, (1..=240).collect::<Vec<u32>>());
    // Up and down for each source, as events with distinct ids and the source as origin.
    let events = reader.events().unwrap();
    let kinds: Vec<&str> = events.iter().map(|e| e.kind.name()).collect();
    assert_eq!(kinds.iter().filter(|k| **k == "source_up").count(), 2);
    assert_eq!(kinds.iter().filter(|k| **k == "source_down").count(), 2);
    let mut ids: Vec<u64> = events.iter().map(|e| e.id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), events.len());
    assert!(
        events.iter().all(|e| e.origin == "synthetic-vicon" || e.origin == "synthetic-headset")
    );
    // The live consumer saw the same frames (it reads fast enough not to lag here).
    let live: Vec<u32> = seen
        .lock()
        .unwrap()
        .iter()
        .filter_map(|i| match &**i {
            SourceOutput::Vicon(f) => Some(f.frame_number),
            _ => None,
        })
        .collect();
    assert_eq!(live, numbers);

    let replay_clock = HostClock::new();
    let mut rm = ReplayMarkerSource::open(&dir, ReplaySpeed::Max).unwrap();
    rm.connect(&replay_clock).unwrap();
    for original in &recorded {
        let got = rm.next_frame(&replay_clock).unwrap().expect("a frame per recorded frame");
        assert_eq!(got.frame_number, original.frame_number);
        assert_eq!(got.subjects, original.subjects);
        assert_eq!(got.unlabeled_markers, original.unlabeled_markers);
        assert_eq!(
            got.host_receive_ns - got.est_capture_ns,
            original.host_receive_ns - original.est_capture_ns
        );
    }
    assert!(rm.next_frame(&replay_clock).unwrap().is_none());
    let mut rh = ReplayHeadsetSource::open(&dir, ReplaySpeed::Max).unwrap();
    rh.connect(&replay_clock).unwrap();
    for original in &recorded_samples {
        let got = rh.next_sample(&replay_clock).unwrap().expect("a sample per recorded sample");
        assert_eq!(got.xr_time_ns, original.xr_time_ns);
        assert_eq!(got.position, original.position);
        assert_eq!(got.orientation_xyzw, original.orientation_xyzw);
    }
    assert!(rh.next_sample(&replay_clock).unwrap().is_none());
}
