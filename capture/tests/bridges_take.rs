//! A take recorded with both real bridges at once, the Vicon SDK against our DataStream
//! emulator (ThomasFechten.csm) and the Khronos loader against our scripted OpenXR runtime,
//! validates and replays to the same rows, marker frames and headset samples alike. Needs the
//! `vicon` and `openxr` features.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[cfg(not(all(feature = "vicon", feature = "openxr")))]
#[test]
fn bridges_take_test_skipped() {
    println!(
        "skipped: needs `--features vicon,openxr` (scripts/build-vicon-sdk, libopenxr-loader1)"
    );
}

#[cfg(all(feature = "vicon", feature = "openxr"))]
mod openxr_common;

#[cfg(all(feature = "vicon", feature = "openxr"))]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_take_from_both_real_bridges_replays_to_the_same_rows() {
    use std::path::Path;
    use std::time::Duration;

    use lingo_capture::clock::HostClock;
    use lingo_capture::daemon::{Daemon, DaemonConfig};
    use lingo_capture::emulator::{Emulator, EmulatorConfig};
    use lingo_capture::source::csm::{CsmFile, CsmMarkerSource};
    use lingo_capture::source::replay::{ReplayHeadsetSource, ReplayMarkerSource, ReplaySpeed};
    use lingo_capture::source::{HeadsetSource, MarkerSource};
    use lingo_capture::take::TakeReader;
    use lingo_capture::validate::validate_take;

    const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";
    const FRAMES: u64 = 480;
    if lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS).is_none() {
        return;
    }
    let Some((lib, dir)) = openxr_common::prerequisites("bridges_take") else { return };
    // A slow head turn over 10 s of script, tracked throughout.
    let samples: Vec<serde_json::Value> = (0..500)
        .map(|i| {
            let t = f64::from(i) * 0.02;
            let a = 0.3 * t;
            serde_json::json!({
                "t_s": t,
                "position": [0.1 * t, 1.6, -0.05 * t],
                "orientation_xyzw": [0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()],
                "flags": 15,
            })
        })
        .collect();
    let script = dir.path().join("script.json");
    // The controllers as the OpenXR source tests script them (one untracked, one off a while).
    let controllers = openxr_common::controllers_json(500);
    let script_text = serde_json::json!({ "samples": samples, "controllers": controllers });
    std::fs::write(&script, script_text.to_string()).unwrap();
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::set_env("LINGO_XR_SCRIPT", &script);

    let file = CsmFile::load(Path::new(CSM)).unwrap();
    let emu = Emulator::start(
        "127.0.0.1:0",
        Box::new(CsmMarkerSource::from_file(file, false)),
        EmulatorConfig {
            rate_hz: Some(240.0),
            max_frames: Some(FRAMES),
            ..EmulatorConfig::default()
        },
        HostClock::new(),
    )
    .unwrap();
    let takes = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(DaemonConfig {
        takes_dir: takes.path().to_path_buf(),
        markers: format!("vicon:{}", emu.local_addr()),
        headset: "openxr:90".into(),
        auto_take: Some("bridges".into()),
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
            tokio::time::sleep(Duration::from_millis(500)).await;
        })
        .await
        .unwrap();
    emu.stop();
    let take = &report.takes[0];
    let v = validate_take(&take.dir).unwrap();
    assert!(v.ok, "{v:?}");

    let reader = TakeReader::open(&take.dir).unwrap();
    let frames = reader.vicon_frames().unwrap();
    let headset = reader.headset_samples().unwrap();
    assert_eq!(frames.len() as u64, FRAMES, "every emulated frame recorded");
    // 2 s of frames at 240 Hz: the 90 Hz headset gives well over a hundred samples.
    assert!(headset.len() > 100, "{} headset samples", headset.len());
    let names: Vec<&str> = reader.manifest().sources.iter().map(|s| s.name.as_str()).collect();
    assert!(names.iter().any(|n| n.starts_with("vicon:")), "{names:?}");
    assert!(names.contains(&"headset"), "{names:?}");
    // The samples are the runtime's: its XrTime stamps, the script's constant height.
    assert!(headset.iter().all(|s| s.xr_time_ns > 0 && (s.position[1] - 1.6).abs() < 1e-6));
    // The take's headset segments carry the controller columns, with the script's grips.
    let segment = reader.segments().find(|s| s.stream.name() == "headset").unwrap();
    let stream =
        arrow_ipc::reader::StreamReader::try_new(std::fs::File::open(&segment.path).unwrap(), None)
            .unwrap();
    let schema = stream.schema();
    for column in ["left_grip_position", "right_grip_orientation_xyzw", "right_grip_flags"] {
        assert!(schema.field_with_name(column).is_ok_and(|f| f.is_nullable()), "{schema:?}");
    }
    let mut grips = 0;
    for s in &headset {
        let t = s.xr_time_ns - 1_000_000_000;
        let want = [0, 1].map(|h| openxr_common::expected_grip(h, t, 30_000_000));
        if let [Some(l), Some(r)] = want {
            assert_eq!((s.left_grip, s.right_grip), (l, r), "grips at XrTime {}", s.xr_time_ns);
            grips += 1;
        }
    }
    assert!(grips > 100, "{grips} samples with the script's controllers");

    let clock = HostClock::new();
    let mut markers = ReplayMarkerSource::open(&take.dir, ReplaySpeed::Max).unwrap();
    markers.connect(&clock).unwrap();
    let mut replayed = Vec::new();
    while let Some(f) = markers.next_frame(&clock).unwrap() {
        replayed.push(f);
    }
    assert_eq!(replayed.len(), frames.len());
    for (a, b) in replayed.iter().zip(&frames) {
        assert_eq!(
            (a.frame_number, &a.subjects, &a.unlabeled_markers, a.latency_s),
            (b.frame_number, &b.subjects, &b.unlabeled_markers, b.latency_s)
        );
    }
    let mut head = ReplayHeadsetSource::open(&take.dir, ReplaySpeed::Max).unwrap();
    head.connect(&clock).unwrap();
    let mut replayed = Vec::new();
    while let Some(s) = head.next_sample(&clock).unwrap() {
        replayed.push(s);
    }
    assert_eq!(replayed.len(), headset.len());
    for (a, b) in replayed.iter().zip(&headset) {
        assert_eq!(
            (a.xr_time_ns, a.position, a.orientation_xyzw, &a.flags),
            (b.xr_time_ns, b.position, b.orientation_xyzw, &b.flags)
        );
        assert_eq!((a.left_grip, a.right_grip), (b.left_grip, b.right_grip));
    }
}
