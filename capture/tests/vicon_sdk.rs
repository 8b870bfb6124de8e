//! The real Vicon DataStream SDK (built by scripts/build-vicon-sdk, feature `vicon`) against
//! our emulator: the 43 markers of assimp's ThomasFechten.csm arrive equal to the file,
//! injected occlusions are occluded, a disconnect gives source down then up with frame
//! numbers continuing, ServerPush and ClientPull both work, and a closed port is a clear
//! connection error. Without the feature every test here prints why it is skipped.

#![allow(clippy::needless_range_loop, clippy::unwrap_used, clippy::expect_used)]

#[cfg(not(feature = "vicon"))]
#[test]
fn vicon_sdk_tests_skipped() {
    println!(
        "skipped: the real-SDK tests need `--features vicon` and VICON_DATASTREAM_SDK_DIR \
         (run scripts/build-vicon-sdk)"
    );
}

#[cfg(feature = "vicon")]
mod real_sdk {
    use std::path::Path;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::Duration;

    use lingo_capture::clock::HostClock;
    use lingo_capture::emulator::{Emulator, EmulatorConfig, Faults, Occlusion};
    use lingo_capture::source::csm::{CsmFile, CsmMarkerSource};
    use lingo_capture::source::runner::{RunnerConfig, SourceOutput, spawn_marker_source};
    use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};
    use lingo_capture::source::{MarkerSource, SourceError};
    use lingo_capture::vicon::{StreamMode, ViconConfig, ViconMarkerSource};
    use lingo_schemas::{EventKind, ViconFrame};

    const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

    fn csm() -> Option<CsmFile> {
        lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS)?;
        Some(CsmFile::load(Path::new(CSM)).expect("ThomasFechten.csm parses"))
    }

    fn emulator(file: &CsmFile, rate_hz: f64, faults: Faults, clock: &HostClock) -> Emulator {
        let provider = Box::new(CsmMarkerSource::from_file(file.clone(), false));
        let cfg = EmulatorConfig { rate_hz: Some(rate_hz), faults, ..EmulatorConfig::default() };
        Emulator::start("127.0.0.1:0", provider, cfg, clock.clone()).expect("emulator starts")
    }

    /// Checks one received frame against the file row its frame number names (the emulator
    /// numbers frames from 1 and loops the file), with `occluded(name, frame)` injected.
    fn check_frame(file: &CsmFile, f: &ViconFrame, injected: &Faults) {
        let table = &file.table;
        let row = (f.frame_number as usize - 1) % table.frames();
        let expected = table.row(row).expect("row in range");
        assert_eq!(f.subjects.len(), 1, "frame {}: one subject", f.frame_number);
        let s = &f.subjects[0];
        assert_eq!(s.name, table.subject);
        let names: Vec<&str> = s.markers.iter().map(|m| m.name.as_str()).collect();
        let want: Vec<&str> = table.marker_names.iter().map(String::as_str).collect();
        assert_eq!(names, want, "frame {}: marker names in file order", f.frame_number);
        for (m, e) in s.markers.iter().zip(expected) {
            let hidden = injected.occluded(&m.name, f.frame_number) || e.is_none();
            assert_eq!(
                m.occluded, hidden,
                "frame {} marker {}: occluded flag",
                f.frame_number, m.name
            );
            if let (false, Some(e)) = (hidden, e) {
                for k in 0..3 {
                    assert!(
                        (m.xyz[k] - e[k]).abs() <= 1e-6,
                        "frame {} marker {} axis {k}: {} vs file {}",
                        f.frame_number,
                        m.name,
                        m.xyz[k],
                        e[k]
                    );
                }
            }
        }
        assert!(f.est_capture_ns <= f.host_receive_ns);
        assert_eq!(
            f.est_capture_ns,
            ViconFrame::estimate_capture_ns(f.host_receive_ns, f.latency_s)
        );
    }

    fn thousand_frames(mode: StreamMode) {
        let Some(file) = csm() else { return };
        assert_eq!(file.table.marker_names.len(), 43, "ThomasFechten has 43 markers");
        let clock = HostClock::new();
        let faults = Faults {
            occlude: vec!["LFHD:100-119".parse().unwrap(), "*:500-502".parse().unwrap()],
            latency_s: 0.004,
            ..Faults::default()
        };
        let emu = emulator(&file, 1000.0, faults.clone(), &clock);
        let mut cfg = ViconConfig::new(&emu.local_addr().to_string());
        cfg.mode = mode;
        let mut src = ViconMarkerSource::new(cfg);
        src.connect(&clock).expect("SDK connects to the emulator");
        let mut frames = Vec::new();
        while frames.len() < 1000 {
            let f = src.next_frame(&clock).expect("frame").expect("stream goes on");
            frames.push(f);
        }
        let numbers: Vec<u32> = frames.iter().map(|f| f.frame_number).collect();
        assert_eq!(
            numbers,
            (1..=1000).collect::<Vec<u32>>(),
            "{mode:?}: frames 1..=1000, none lost"
        );
        for f in &frames {
            check_frame(&file, f, &faults);
            assert!(
                f.latency_s >= 0.004 - 1e-12,
                "latency {} includes the injected 4 ms",
                f.latency_s
            );
            assert!((f.frame_rate_hz - 1000.0).abs() < 1e-9);
        }
        let occluded =
            frames.iter().filter(|f| f.subjects[0].markers.iter().any(|m| m.occluded)).count();
        assert_eq!(occluded, 20 + 3, "injected occlusions are the only occluded frames");
        emu.stop();
    }

    #[test]
    fn server_push_1000_csm_frames_equal_the_file() {
        thousand_frames(StreamMode::ServerPush);
    }

    #[test]
    fn client_pull_1000_csm_frames_equal_the_file() {
        thousand_frames(StreamMode::ClientPull);
    }

    #[test]
    fn segments_and_unlabeled_markers_pass_through() {
        let clock = HostClock::new();
        let synth = SyntheticMarkerSource::new(SyntheticConfig {
            pace: false,
            markers: 12,
            subjects: 2,
            ..SyntheticConfig::default()
        });
        let reference = synth.clone();
        let cfg = EmulatorConfig { rate_hz: Some(500.0), ..EmulatorConfig::default() };
        let emu = Emulator::start("127.0.0.1:0", Box::new(synth), cfg, clock.clone()).unwrap();
        let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        src.connect(&clock).unwrap();
        for _ in 0..50 {
            let f = src.next_frame(&clock).unwrap().unwrap();
            let want = reference.frame_at(u64::from(f.frame_number - 1), 0);
            assert_eq!(f.subjects.len(), 2);
            for (s, w) in f.subjects.iter().zip(&want.subjects) {
                assert_eq!(s.name, w.name);
                assert_eq!(s.segments.len(), w.segments.len());
                for (g, wg) in s.segments.iter().zip(&w.segments) {
                    assert_eq!(g.name, wg.name);
                    assert!(!g.occluded);
                    for k in 0..3 {
                        assert!((g.translation[k] - wg.translation[k]).abs() <= 1e-9);
                    }
                    // q and -q are the same rotation; the SDK goes through a matrix.
                    let dot: f64 = (0..4).map(|k| g.rotation_xyzw[k] * wg.rotation_xyzw[k]).sum();
                    assert!(
                        (dot.abs() - 1.0).abs() <= 1e-9,
                        "segment {}: |q.q'| = {}",
                        g.name,
                        dot.abs()
                    );
                }
            }
            assert_eq!(f.unlabeled_markers.len(), want.unlabeled_markers.len());
            for (u, w) in f.unlabeled_markers.iter().zip(&want.unlabeled_markers) {
                for k in 0..3 {
                    assert!((u[k] - w[k]).abs() <= 1e-9);
                }
            }
        }
        emu.stop();
    }

    #[test]
    fn disconnect_gives_source_down_then_up_and_frames_continue() {
        let Some(file) = csm() else { return };
        let clock = HostClock::new();
        let faults = Faults { disconnect_after: Some(300), ..Faults::default() };
        let emu = emulator(&file, 500.0, faults.clone(), &clock);
        let src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        let (tx, rx) = crossbeam_channel::unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let cfg =
            RunnerConfig { backoff_initial: Duration::from_millis(50), ..RunnerConfig::default() };
        let handle = spawn_marker_source(
            Box::new(src),
            clock.clone(),
            move |o| {
                let _ = tx.send(o);
            },
            cfg,
            stop.clone(),
        );
        let mut log = Vec::new();
        let mut after_up = 0;
        let mut ups = 0;
        while after_up < 200 {
            let o = rx.recv_timeout(Duration::from_secs(20)).expect("the runner keeps reporting");
            match &o {
                SourceOutput::Status(EventKind::SourceUp { .. }) => ups += 1,
                SourceOutput::Vicon(_) if ups >= 2 => after_up += 1,
                _ => {}
            }
            log.push(o);
        }
        stop.store(true, Ordering::Relaxed);
        let kinds: Vec<&str> = log
            .iter()
            .filter_map(|o| match o {
                SourceOutput::Status(EventKind::SourceUp { .. }) => Some("up"),
                SourceOutput::Status(EventKind::SourceDown { .. }) => Some("down"),
                _ => None,
            })
            .collect();
        assert_eq!(kinds, ["up", "down", "up"], "one disconnect: up, down, up");
        let down_at = log
            .iter()
            .position(|o| matches!(o, SourceOutput::Status(EventKind::SourceDown { .. })))
            .unwrap();
        let numbers = |part: &[SourceOutput]| -> Vec<u32> {
            part.iter()
                .filter_map(|o| match o {
                    SourceOutput::Vicon(f) => Some(f.frame_number),
                    _ => None,
                })
                .collect()
        };
        let before = numbers(&log[..down_at]);
        let after = numbers(&log[down_at..]);
        assert!(before.len() >= 250, "frames before the disconnect: {}", before.len());
        assert_eq!(before.first(), Some(&1));
        assert!(before.windows(2).all(|w| w[1] == w[0] + 1), "no gap before the disconnect");
        assert!(after.windows(2).all(|w| w[1] == w[0] + 1), "no gap after the reconnect");
        assert!(
            after[0] > *before.last().unwrap(),
            "frame numbers continue: {} after {}",
            after[0],
            before.last().unwrap()
        );
        for o in &log {
            if let SourceOutput::Vicon(f) = o {
                check_frame(&file, f, &faults);
            }
        }
        let _ = handle.join();
        emu.stop();
    }

    /// A provider whose subject renames its markers from frame 101 on (same count) and loses
    /// one from frame 151 on.
    struct Relabel {
        inner: CsmMarkerSource,
        served: u64,
    }

    impl MarkerSource for Relabel {
        fn info(&self) -> lingo_schemas::SourceInfo {
            self.inner.info()
        }
        fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
            self.inner.connect(clock)
        }
        fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
            let mut f = self.inner.next_frame(clock)?;
            self.served += 1;
            if self.served > 100
                && let Some(f) = f.as_mut()
            {
                let s = &mut f.subjects[0];
                if self.served > 150 {
                    s.markers.pop();
                }
                for m in &mut s.markers {
                    m.name = format!("{}_v2", m.name);
                }
            }
            Ok(f)
        }
    }

    #[test]
    fn renamed_markers_refresh_the_name_cache() {
        let Some(file) = csm() else { return };
        let clock = HostClock::new();
        let provider =
            Relabel { inner: CsmMarkerSource::from_file(file.clone(), false), served: 0 };
        let cfg = EmulatorConfig {
            rate_hz: Some(1000.0),
            loop_playback: false,
            ..EmulatorConfig::default()
        };
        let emu = Emulator::start("127.0.0.1:0", Box::new(provider), cfg, clock.clone()).unwrap();
        let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        src.connect(&clock).unwrap();
        let mut numbers = Vec::new();
        for _ in 0..200 {
            let f = src.next_frame(&clock).unwrap().unwrap();
            numbers.push(f.frame_number);
            let s = &f.subjects[0];
            let row = file.table.row(f.frame_number as usize - 1).unwrap();
            if f.frame_number <= 100 {
                assert_eq!(s.markers.len(), 43, "frame {}", f.frame_number);
                assert_eq!(s.markers[0].name, file.table.marker_names[0]);
            } else {
                let n = if f.frame_number > 150 { 42 } else { 43 };
                assert_eq!(s.markers.len(), n, "frame {}: the new layout", f.frame_number);
                assert_eq!(s.markers[0].name, format!("{}_v2", file.table.marker_names[0]));
            }
            for (m, e) in s.markers.iter().zip(row) {
                if let Some(e) = e {
                    assert!(!m.occluded && (0..3).all(|k| (m.xyz[k] - e[k]).abs() <= 1e-6));
                }
            }
        }
        assert_eq!(numbers, (1..=200).collect::<Vec<u32>>(), "no frame lost to a layout change");
        emu.stop();
    }

    #[test]
    fn closed_port_is_a_clear_connection_error() {
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let clock = HostClock::new();
        let mut src = ViconMarkerSource::new(ViconConfig::new(&format!("127.0.0.1:{port}")));
        match src.connect(&clock) {
            Err(SourceError::Disconnected { reason, .. }) => {
                assert!(
                    reason.contains(&format!("cannot connect to 127.0.0.1:{port}")),
                    "{reason}"
                );
                assert!(reason.contains("ClientConnectionFailed"), "{reason}");
            }
            other => panic!("expected a connection error, got {other:?}"),
        }
    }

    #[test]
    fn injected_drops_are_gaps_in_frame_numbers() {
        let Some(file) = csm() else { return };
        let clock = HostClock::new();
        let faults = Faults { drop: vec!["50-59".parse().unwrap()], ..Faults::default() };
        let emu = emulator(&file, 1000.0, faults.clone(), &clock);
        let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        src.connect(&clock).unwrap();
        let numbers: Vec<u32> =
            (0..100).map(|_| src.next_frame(&clock).unwrap().unwrap().frame_number).collect();
        let want: Vec<u32> = (1..=49).chain(60..=110).collect();
        assert_eq!(numbers, want);
        let _ = Occlusion { marker: "*".into(), frames: "1".parse().unwrap() };
        emu.stop();
    }
}
