//! The real Vicon DataStream SDK (built by scripts/build-vicon-sdk, feature `vicon`) against
//! our emulator: the 43 markers of assimp's ThomasFechten.csm arrive equal to the file,
//! injected occlusions are occluded, a disconnect gives source down then up with frame
//! numbers continuing, ServerPush and ClientPull both work (a pull gets the newest frame, so a
//! slow puller skips frames), capture times fitted to jittered receive times are within
//! 0.5 ms of the emulator's capture instants, timecode arrives as sent, and a closed port is
//! a clear connection error. Without the feature every test here prints why it is skipped.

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
    use lingo_capture::emulator::{Emulator, EmulatorConfig, Faults, Occlusion, TimecodeConfig};
    use lingo_capture::source::csm::{CsmFile, CsmMarkerSource};
    use lingo_capture::source::runner::{RunnerConfig, SourceOutput, spawn_marker_source};
    use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};
    use lingo_capture::source::{MarkerSource, SourceError};
    use lingo_capture::vicon::{Client, StreamMode, ViconConfig, ViconMarkerSource};
    use lingo_schemas::{EventKind, TimecodeStandard, ViconFrame};

    const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

    /// The timing test takes this for writing, so that it runs alone on the host; every other
    /// test takes it for reading (they may run together).
    static HOST: std::sync::RwLock<()> = std::sync::RwLock::new(());

    fn shared_host() -> std::sync::RwLockReadGuard<'static, ()> {
        HOST.read().unwrap_or_else(|p| p.into_inner())
    }

    fn csm() -> Option<CsmFile> {
        lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS)?;
        Some(CsmFile::load(Path::new(CSM)).expect("ThomasFechten.csm parses"))
    }

    fn emulator(file: &CsmFile, rate_hz: f64, faults: Faults, clock: &HostClock) -> Emulator {
        let provider = Box::new(CsmMarkerSource::from_file(file.clone(), false));
        let cfg = EmulatorConfig { rate_hz: Some(rate_hz), faults, ..EmulatorConfig::default() };
        Emulator::start("127.0.0.1:0", provider, cfg, clock.clone()).expect("emulator starts")
    }

    /// The SDK source for `addr` under the runner (50 ms first backoff), its outputs on a
    /// channel: the receiver, the stop flag and the runner's thread.
    fn run_source(
        addr: &str,
        clock: &HostClock,
    ) -> (crossbeam_channel::Receiver<SourceOutput>, Arc<AtomicBool>, std::thread::JoinHandle<()>)
    {
        let src = ViconMarkerSource::new(ViconConfig::new(addr));
        let (tx, rx) = crossbeam_channel::unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let cfg =
            RunnerConfig { backoff_initial: Duration::from_millis(50), ..RunnerConfig::default() };
        let send = move |o| {
            let _ = tx.send(o);
        };
        let handle = spawn_marker_source(Box::new(src), clock.clone(), send, cfg, stop.clone());
        (rx, stop, handle)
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
        // The fitted capture time is never later than the receive (receive minus the SDK's
        // latency is no bound: the SDK adds a client share that a loaded host overstates).
        assert!(f.est_capture_ns <= f.host_receive_ns);
        assert!(f.timecode.is_none(), "no timecode unless the emulator is given one");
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
        if mode == StreamMode::ServerPush {
            assert_eq!(numbers, (1..=1000).collect::<Vec<u32>>(), "frames 1..=1000, none lost");
        } else {
            // A pull gets the newest frame: numbers only go up, by more than one whenever the
            // SDK thread was slower than the 1 ms period.
            assert!(numbers.windows(2).all(|w| w[1] > w[0]), "{mode:?}: numbers increase");
        }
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
        let injected =
            numbers.iter().filter(|n| (100..=119).contains(*n) || (500..=502).contains(*n)).count();
        assert_eq!(occluded, injected, "injected occlusions are the only occluded frames");
        if mode == StreamMode::ServerPush {
            assert_eq!(injected, 20 + 3);
        }
        emu.stop();
    }

    #[test]
    fn server_push_1000_csm_frames_equal_the_file() {
        let _host = shared_host();
        thousand_frames(StreamMode::ServerPush);
    }

    #[test]
    fn client_pull_1000_csm_frames_equal_the_file() {
        let _host = shared_host();
        thousand_frames(StreamMode::ClientPull);
    }

    #[test]
    fn segments_and_unlabeled_markers_pass_through() {
        let _host = shared_host();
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
        let _host = shared_host();
        let Some(file) = csm() else { return };
        let clock = HostClock::new();
        let faults = Faults { disconnect_after: Some(300), ..Faults::default() };
        let emu = emulator(&file, 500.0, faults.clone(), &clock);
        let (rx, stop, handle) = run_source(&emu.local_addr().to_string(), &clock);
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

    /// A server that serves a connection's first frames before the client's data request has
    /// reached it (the SDK sends that request lazily, so this happened at random after a
    /// reconnect): those frames carry no subject and are not delivered, on the first
    /// connection and after a reconnect; every delivered frame has the file's subject.
    #[test]
    fn frames_sent_before_the_data_request_are_not_delivered() {
        let _host = shared_host();
        let Some(file) = csm() else { return };
        let clock = HostClock::new();
        let faults =
            Faults { late_request_frames: 4, disconnect_after: Some(60), ..Faults::default() };
        let emu = emulator(&file, 500.0, faults.clone(), &clock);
        let (rx, stop, handle) = run_source(&emu.local_addr().to_string(), &clock);
        let (mut ups, mut after_up) = (0, 0);
        let mut first_of_connection = Vec::new();
        let mut expect_first = false;
        while after_up < 50 {
            let o = rx.recv_timeout(Duration::from_secs(20)).expect("the runner keeps reporting");
            match &o {
                SourceOutput::Status(EventKind::SourceUp { .. }) => {
                    ups += 1;
                    expect_first = true;
                }
                SourceOutput::Vicon(f) => {
                    check_frame(&file, f, &faults);
                    if std::mem::take(&mut expect_first) {
                        first_of_connection.push(f.frame_number);
                    }
                    if ups >= 2 {
                        after_up += 1;
                    }
                }
                _ => {}
            }
        }
        stop.store(true, Ordering::Relaxed);
        // The first connection's frames 1 to 4 went out without their subject.
        assert_eq!(first_of_connection.len(), 2, "{first_of_connection:?}");
        assert!(first_of_connection[0] >= 5, "{first_of_connection:?}");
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
        let _host = shared_host();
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
        let _host = shared_host();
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
        let _host = shared_host();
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

    fn synthetic_emulator(clock: &HostClock, cfg: EmulatorConfig) -> Emulator {
        let synth = SyntheticMarkerSource::new(SyntheticConfig {
            pace: false,
            markers: 12,
            ..SyntheticConfig::default()
        });
        Emulator::start("127.0.0.1:0", Box::new(synth), cfg, clock.clone()).unwrap()
    }

    /// Receive jitter of up to 6 ms (seeded, not reported as latency) on a 200 Hz stream with
    /// 2 ms of reported latency: after the first second, the fitted capture times are within
    /// 0.5 ms of the emulator's capture instants, while receive minus latency is not.
    #[test]
    fn capture_times_fitted_to_jittered_receive_times_are_within_half_a_millisecond() {
        // Receive times are what this measures: no other test of this binary runs beside it.
        let _alone = HOST.write().unwrap_or_else(|p| p.into_inner());
        const FRAMES: usize = 1400;
        const WARMUP: usize = 200;
        const BOUND_NS: i64 = 500_000;
        let clock = HostClock::new();
        let faults =
            Faults { latency_s: 0.002, jitter_s: 0.006, jitter_seed: 7, ..Faults::default() };
        let emu = synthetic_emulator(
            &clock,
            EmulatorConfig { rate_hz: Some(200.0), faults, ..EmulatorConfig::default() },
        );
        let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        src.connect(&clock).unwrap();
        let mut rows = Vec::with_capacity(FRAMES);
        while rows.len() < FRAMES {
            let f = src.next_frame(&clock).unwrap().unwrap();
            let truth = emu.capture_ns(f.frame_number).expect("the emulator logged the frame");
            rows.push((f, truth));
        }
        assert!(src.take_events().is_empty(), "no reset on a steady stream");
        let settled = &rows[WARMUP..];
        let off = |pick: &dyn Fn(&ViconFrame) -> i64| -> Vec<i64> {
            settled.iter().map(|(f, truth)| pick(f) - truth).collect()
        };
        let fitted = off(&|f| f.est_capture_ns);
        let old = off(&|f| ViconFrame::estimate_capture_ns(f.host_receive_ns, f.latency_s));
        let raw = off(&|f| f.host_receive_ns);
        let worst = |v: &[i64]| v.iter().map(|e| e.abs()).max().unwrap();
        let old_over = old.iter().filter(|e| e.abs() > BOUND_NS).count();
        let raw_spread = raw.iter().max().unwrap() - raw.iter().min().unwrap();
        let fit = src.clock_fit().expect("a clock fit");
        let mut sorted = fitted.clone();
        sorted.sort_unstable();
        println!(
            "fitted: median {:.3} ms, min {:.3} ms, worst {:.3} ms; receive - latency: worst {:.3} ms, {old_over} of {} past \
             0.5 ms; receive - capture spread {:.3} ms; fit drift {:.1} ppm, spread {:.3} ms",
            sorted[sorted.len() / 2] as f64 / 1e6,
            sorted[0] as f64 / 1e6,
            worst(&fitted) as f64 / 1e6,
            worst(&old) as f64 / 1e6,
            settled.len(),
            raw_spread as f64 / 1e6,
            fit.drift_ppm(),
            fit.residual_ns / 1e6
        );
        assert!(worst(&fitted) <= BOUND_NS, "fitted capture times off by {} ns", worst(&fitted));
        assert!(raw_spread > 4_000_000, "the receive times carry the injected jitter");
        assert!(worst(&old) > 3_000_000, "receive - latency carries the jitter");
        assert!(old_over > settled.len() / 2, "receive - latency fails the bound on most frames");
        emu.stop();
    }

    /// ClientPull at a third of the stream rate: each pull gets the newest frame (the one after
    /// it was published after the request), so frame numbers advance by about three.
    #[test]
    fn client_pull_at_a_third_of_the_rate_gets_the_newest_frame() {
        let _host = shared_host();
        const RATE: f64 = 300.0;
        let clock = HostClock::new();
        let emu = synthetic_emulator(
            &clock,
            EmulatorConfig { rate_hz: Some(RATE), ..EmulatorConfig::default() },
        );
        let mut c = Client::new().unwrap();
        c.connect(&emu.local_addr().to_string()).unwrap();
        c.enable_marker_data().unwrap();
        c.set_stream_mode(StreamMode::ClientPull).unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while c.get_frame().is_err() {
            assert!(std::time::Instant::now() < deadline, "no first frame");
        }
        let mut numbers = vec![c.frame_number().unwrap()];
        let mut stale = Vec::new();
        for _ in 0..60 {
            std::thread::sleep(Duration::from_secs_f64(3.0 / RATE));
            let asked = clock.now_ns();
            c.get_frame().unwrap();
            let n = c.frame_number().unwrap();
            // A frame published more than 1 ms before the request was newer than the answer.
            if emu.publish_ns(n + 1).is_some_and(|t| t < asked - 1_000_000) {
                stale.push(n);
            }
            numbers.push(n);
        }
        let steps: Vec<u32> = numbers.windows(2).map(|w| w[1] - w[0]).collect();
        let mean = f64::from(steps.iter().sum::<u32>()) / steps.len() as f64;
        println!("pull steps: {steps:?} (mean {mean:.2})");
        assert!(stale.is_empty(), "answered with older frames than the newest: {stale:?}");
        assert!(steps.iter().all(|s| *s >= 1), "no frame twice: {steps:?}");
        assert!((2.5..=4.5).contains(&mean), "frame numbers advance by about 3: mean {mean}");
        let near_three = steps.iter().filter(|s| (2..=4).contains(*s)).count();
        assert!(near_three * 5 >= steps.len() * 4, "most steps are 2 to 4: {steps:?}");
        c.disconnect();
        emu.stop();
    }

    /// The emulator's timecode (PAL from 10:59:59:20 at 100 Hz: four subframes per frame,
    /// crossing the hour) arrives through `GetTimecode` as sent, frame by frame.
    #[test]
    fn timecode_reaches_the_sdk_as_the_emulator_sent_it() {
        let _host = shared_host();
        let clock = HostClock::new();
        let mut timecode: TimecodeConfig = "pal@10:59:59:20".parse().unwrap();
        timecode.user_bits = 0xCAFE;
        let emu = synthetic_emulator(
            &clock,
            EmulatorConfig {
                rate_hz: Some(100.0),
                timecode: Some(timecode),
                ..EmulatorConfig::default()
            },
        );
        let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
        src.connect(&clock).unwrap();
        for _ in 0..300 {
            let f = src.next_frame(&clock).unwrap().unwrap();
            let tc = f.timecode.as_ref().expect("GetTimecode succeeds");
            let k = f.frame_number - 1;
            // 25 fps timecode frames since midnight: 10:59:59:20 plus one per 4 camera frames.
            let total = ((10 * 60 + 59) * 60 + 59) * 25 + 20 + k / 4;
            let want = [(total / 25 / 3600) % 24, (total / 25 / 60) % 60, (total / 25) % 60];
            assert_eq!([tc.hours, tc.minutes, tc.seconds], want, "frame {}", f.frame_number);
            assert_eq!(tc.frames, total % 25, "frame {}", f.frame_number);
            assert_eq!(tc.sub_frame, k % 4, "frame {}", f.frame_number);
            assert_eq!(tc.sub_frames_per_frame, 4);
            assert_eq!(tc.standard, TimecodeStandard::Pal);
            assert_eq!((tc.user_bits, tc.field_flag), (0xCAFE, false));
        }
        emu.stop();
    }

    /// The server restarts (a new emulator on the same port, counting from 1 again): the
    /// runner reconnects, and the source records the frame-number reset as an event, once.
    #[test]
    fn a_server_restart_is_recorded_as_a_frame_number_reset() {
        let _host = shared_host();
        let clock = HostClock::new();
        let cfg = || EmulatorConfig { rate_hz: Some(500.0), ..EmulatorConfig::default() };
        let emu = synthetic_emulator(&clock, cfg());
        let addr = emu.local_addr().to_string();
        let (rx, stop, handle) = run_source(&addr, &clock);
        let next = || rx.recv_timeout(Duration::from_secs(20)).expect("the runner keeps reporting");
        let mut log = Vec::new();
        while log.iter().filter(|o| matches!(o, SourceOutput::Vicon(_))).count() < 300 {
            log.push(next());
        }
        emu.stop();
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        let emu2 = loop {
            let synth = SyntheticMarkerSource::new(SyntheticConfig {
                pace: false,
                markers: 12,
                ..SyntheticConfig::default()
            });
            match Emulator::start(&addr, Box::new(synth), cfg(), clock.clone()) {
                Ok(e) => break e,
                Err(e) if std::time::Instant::now() < deadline => {
                    println!("restart: {e}; retrying");
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => panic!("the emulator does not restart on {addr}: {e}"),
            }
        };
        // Frames from the restarted server, and how many came after the note.
        let (mut frames, mut after, mut noted) = (0, 0, false);
        while after < 300 && frames < 3000 {
            let o = next();
            noted |= matches!(&o, SourceOutput::Status(EventKind::Note { .. }));
            if let SourceOutput::Vicon(f) = &o
                && (frames > 0 || f.frame_number == 1)
            {
                frames += 1;
                after += usize::from(noted);
            }
            log.push(o);
        }
        stop.store(true, Ordering::Relaxed);
        let notes: Vec<(usize, &str)> = log
            .iter()
            .enumerate()
            .filter_map(|(i, o)| match o {
                SourceOutput::Status(EventKind::Note { text }) => Some((i, text.as_str())),
                _ => None,
            })
            .collect();
        assert_eq!(notes.len(), 1, "one reset note: {notes:?}");
        let (at, text) = notes[0];
        assert!(text.contains("frame number reset from") && text.contains("to 1"), "{text}");
        let before_max = log[..at]
            .iter()
            .filter_map(|o| match o {
                SourceOutput::Vicon(f) => Some(f.frame_number),
                _ => None,
            })
            .max()
            .unwrap();
        assert!(text.contains(&format!("from {before_max} ")), "{text} (last frame {before_max})");
        match &log[at + 1] {
            SourceOutput::Vicon(f) => assert_eq!(f.frame_number, 1, "the note precedes frame 1"),
            other => panic!("after the note: {other:?}"),
        }
        let _ = handle.join();
        emu2.stop();
    }
}
