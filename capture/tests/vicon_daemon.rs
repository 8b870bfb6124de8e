//! The daemon records a take from `--markers vicon:HOST:PORT` (the real SDK against our
//! emulator playing ThomasFechten.csm with PAL timecode); the take validates, holds the file's
//! frames in order with the timecode the emulator sent in its timecode column, and a replay
//! of the take gives back the same rows. Needs the `vicon` feature.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[cfg(not(feature = "vicon"))]
#[test]
fn vicon_daemon_test_skipped() {
    println!(
        "skipped: needs `--features vicon` and VICON_DATASTREAM_SDK_DIR (scripts/build-vicon-sdk)"
    );
}

#[cfg(feature = "vicon")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn daemon_records_a_vicon_take_that_replays_to_the_same_rows() {
    use std::path::Path;
    use std::time::Duration;

    use lingo_capture::clock::HostClock;
    use lingo_capture::daemon::{Daemon, DaemonConfig};
    use lingo_capture::emulator::{Emulator, EmulatorConfig, TimecodeConfig};
    use lingo_capture::source::MarkerSource;
    use lingo_capture::source::csm::{CsmFile, CsmMarkerSource};
    use lingo_capture::source::replay::{ReplayMarkerSource, ReplaySpeed};
    use lingo_capture::take::TakeReader;
    use lingo_capture::validate::validate_take;

    const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";
    const FRAMES: u64 = 600;
    if lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS).is_none() {
        return;
    }
    let file = CsmFile::load(Path::new(CSM)).unwrap();
    let timecode: TimecodeConfig = "pal@09:30:00:00".parse().unwrap();
    let cfg = EmulatorConfig {
        rate_hz: Some(600.0),
        max_frames: Some(FRAMES),
        timecode: Some(timecode.clone()),
        ..EmulatorConfig::default()
    };
    let emu = Emulator::start(
        "127.0.0.1:0",
        Box::new(CsmMarkerSource::from_file(file.clone(), false)),
        cfg,
        HostClock::new(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: format!("vicon:{}", emu.local_addr()),
        headset: "none".into(),
        auto_take: Some("vicon".into()),
        ..DaemonConfig::default()
    })
    .await
    .unwrap();
    let report = daemon
        .run(async {
            for _ in 0..600 {
                if emu.stats().published >= FRAMES {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            // The last frames cross the SDK and the recorder.
            tokio::time::sleep(Duration::from_millis(500)).await;
        })
        .await
        .unwrap();
    assert_eq!(emu.stats().published, FRAMES);
    let take = &report.takes[0];
    let v = validate_take(&take.dir).unwrap();
    assert!(v.ok, "{v:?}");

    let reader = TakeReader::open(&take.dir).unwrap();
    let frames = reader.vicon_frames().unwrap();
    let numbers: Vec<u32> = frames.iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, (1..=FRAMES as u32).collect::<Vec<_>>(), "every frame, in order");
    for f in &frames {
        let row = file.table.row(f.frame_number as usize - 1).unwrap();
        let s = &f.subjects[0];
        assert_eq!(s.markers.len(), 43);
        for (m, e) in s.markers.iter().zip(row) {
            assert_eq!(m.occluded, e.is_none());
            if let Some(e) = e {
                assert!(
                    (0..3).all(|k| (m.xyz[k] - e[k]).abs() <= 1e-6),
                    "frame {}",
                    f.frame_number
                );
            }
        }
        assert!(f.est_capture_ns <= f.host_receive_ns);
        // The timecode column, frame by frame: 600 Hz against PAL is 24 subframes per
        // timecode frame, counted from 09:30:00:00 at frame 1.
        let k = f.frame_number - 1;
        let tc = f.timecode.as_ref().expect("a timecode in every recorded frame");
        let total = (9 * 60 + 30) * 60 * 25 + k / 24;
        assert_eq!(
            [tc.hours, tc.minutes, tc.seconds, tc.frames, tc.sub_frame, tc.sub_frames_per_frame],
            [total / 90_000, (total / 1500) % 60, (total / 25) % 60, total % 25, k % 24, 24],
            "frame {}",
            f.frame_number
        );
        assert_eq!(tc, &timecode.at(u64::from(k), 600.0));
    }
    let manifest = reader.manifest();
    assert!(
        manifest.sources.iter().any(|s| s.name.starts_with("vicon:") && s.frame == "vicon_z_up_mm"),
        "the manifest names the VICON source: {:?}",
        manifest.sources
    );

    // Replaying the take gives back the recorded rows, stamps included.
    let clock = HostClock::new();
    let mut replay = ReplayMarkerSource::open(&take.dir, ReplaySpeed::Max).unwrap();
    replay.connect(&clock).unwrap();
    let mut replayed = Vec::new();
    while let Some(f) = replay.next_frame(&clock).unwrap() {
        replayed.push(f);
    }
    assert_eq!(replayed.len(), frames.len());
    for (a, b) in replayed.iter().zip(&frames) {
        assert_eq!(
            (a.frame_number, &a.subjects, &a.unlabeled_markers),
            (b.frame_number, &b.subjects, &b.unlabeled_markers)
        );
        assert_eq!(a.latency_s, b.latency_s);
        assert_eq!(a.timecode, b.timecode);
    }
    emu.stop();
}
