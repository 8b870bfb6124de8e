//! The source runner and the synthetic sources: reconnect with SourceDown then SourceUp, gaps
//! from skipped frame numbers, late frames, no retry on bad input, prompt stop, paced
//! synthetic streams with consecutive frame numbers.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::source::runner::{
    RunnerConfig, SourceOutput, spawn_headset_source, spawn_marker_source,
};
use lingo_capture::source::synthetic::{
    SyntheticConfig, SyntheticHeadsetConfig, SyntheticHeadsetSource, SyntheticMarkerSource,
};
use lingo_capture::source::{HeadsetSource, MarkerSource, SourceError};
use lingo_schemas::{EventKind, SourceInfo, SourceKind, ViconFrame};

/// One scripted step of a test source.
enum Step {
    Frame(u32, i64),
    Disconnect,
    Bad,
}

/// A frame with no subjects, received (and captured) at `host` ns.
fn empty_frame(n: u32, rate_hz: f64, host: i64) -> ViconFrame {
    ViconFrame {
        frame_number: n,
        hardware_frame_number: None,
        frame_rate_hz: rate_hz,
        timecode: None,
        host_receive_ns: host,
        est_capture_ns: host,
        latency_s: 0.0,
        subjects: vec![],
        unlabeled_markers: vec![],
    }
}

/// A marker source that follows a script; connects fail `fail_connects` times first.
struct Scripted {
    steps: VecDeque<Step>,
    fail_connects: usize,
    connects: Arc<AtomicUsize>,
    rate: Option<f64>,
}

impl MarkerSource for Scripted {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: "scripted".into(),
            kind: SourceKind::Vicon,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: self.rate,
        }
    }
    fn connect(&mut self, _clock: &HostClock) -> Result<(), SourceError> {
        self.connects.fetch_add(1, Ordering::SeqCst);
        if self.fail_connects > 0 {
            self.fail_connects -= 1;
            return Err(SourceError::Disconnected {
                source_name: "scripted".into(),
                reason: "refused".into(),
            });
        }
        Ok(())
    }
    fn next_frame(&mut self, _clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        match self.steps.pop_front() {
            None => Ok(None),
            Some(Step::Disconnect) => Err(SourceError::Disconnected {
                source_name: "scripted".into(),
                reason: "cable pulled".into(),
            }),
            Some(Step::Bad) => Err(SourceError::BadInput {
                source_name: "scripted".into(),
                message: "row 3: bad".into(),
            }),
            Some(Step::Frame(n, host)) => Ok(Some(empty_frame(n, 100.0, host))),
        }
    }
}

fn fast_cfg() -> RunnerConfig {
    RunnerConfig {
        backoff_initial: Duration::from_millis(1),
        backoff_max: Duration::from_millis(4),
        stop_poll: Duration::from_millis(1),
        ..RunnerConfig::default()
    }
}

/// Runs a scripted source to its end and returns everything the sink got.
fn run_script(source: Scripted, cfg: RunnerConfig) -> Vec<SourceOutput> {
    let out = Arc::new(Mutex::new(Vec::new()));
    let sink_out = out.clone();
    let handle = spawn_marker_source(
        Box::new(source),
        HostClock::new(),
        move |o| sink_out.lock().unwrap().push(o),
        cfg,
        Arc::new(AtomicBool::new(false)),
    );
    handle.join().unwrap();
    Arc::try_unwrap(out).unwrap().into_inner().unwrap()
}

/// A compact trace: `up`, `down:<reason>`, `gap:a-b/n`, `late:<frame>`, or the frame number.
fn trace(out: &[SourceOutput]) -> Vec<String> {
    out.iter()
        .map(|o| match o {
            SourceOutput::Vicon(f) => f.frame_number.to_string(),
            SourceOutput::Headset(_) => "sample".into(),
            SourceOutput::Status(EventKind::SourceUp { .. }) => "up".into(),
            SourceOutput::Status(EventKind::SourceDown { reason, .. }) => {
                format!("down:{}", reason.clone().unwrap_or_default())
            }
            SourceOutput::Status(EventKind::SourceGap {
                first_missing,
                last_missing,
                count,
                ..
            }) => {
                format!("gap:{first_missing}-{last_missing}/{count}")
            }
            SourceOutput::Status(EventKind::LateFrame { frame, late_ns, .. }) => {
                format!("late:{frame}:{late_ns}")
            }
            SourceOutput::Status(other) => format!("{other:?}"),
        })
        .collect()
}

#[test]
fn reconnects_after_a_disconnect_and_reports_gaps() {
    let connects = Arc::new(AtomicUsize::new(0));
    let steps = vec![
        Step::Frame(1, 10),
        Step::Frame(2, 20),
        Step::Disconnect,
        Step::Frame(3, 30),
        Step::Frame(4, 40),
        Step::Frame(8, 80),
        Step::Frame(9, 90),
    ];
    let source =
        Scripted { steps: steps.into(), fail_connects: 2, connects: connects.clone(), rate: None };
    let out = run_script(source, fast_cfg());
    assert_eq!(
        trace(&out),
        [
            "up",
            "1",
            "2",
            "down:cable pulled",
            "up",
            "3",
            "4",
            "gap:5-7/3",
            "8",
            "9",
            "down:end of stream"
        ]
    );
    // Two refused connects, the first good one, and the reconnect.
    assert_eq!(connects.load(Ordering::SeqCst), 4);
}

#[test]
fn late_frames_are_reported() {
    // 100 Hz nominal (10 ms); frame 4 arrives 40 ms after frame 3, past 3 x 10 ms.
    let ms = 1_000_000;
    let steps = vec![
        Step::Frame(1, 0),
        Step::Frame(2, 10 * ms),
        Step::Frame(3, 20 * ms),
        Step::Frame(4, 60 * ms),
    ];
    let source = Scripted {
        steps: steps.into(),
        fail_connects: 0,
        connects: Arc::new(AtomicUsize::new(0)),
        rate: Some(100.0),
    };
    let out = run_script(source, fast_cfg());
    assert_eq!(trace(&out), ["up", "1", "2", "3", "late:4:30000000", "4", "down:end of stream"]);

    // A gap is not lateness: 3 missing frames at 10 ms each explain a 40 ms interval.
    let steps = vec![Step::Frame(1, 0), Step::Frame(5, 40 * ms)];
    let source = Scripted {
        steps: steps.into(),
        fail_connects: 0,
        connects: Arc::new(AtomicUsize::new(0)),
        rate: Some(100.0),
    };
    assert_eq!(
        trace(&run_script(source, fast_cfg())),
        ["up", "1", "gap:2-4/3", "5", "down:end of stream"]
    );
}

#[test]
fn bad_input_is_reported_and_not_retried() {
    let connects = Arc::new(AtomicUsize::new(0));
    let steps = vec![Step::Frame(1, 1), Step::Bad, Step::Frame(2, 2)];
    let source =
        Scripted { steps: steps.into(), fail_connects: 0, connects: connects.clone(), rate: None };
    let out = run_script(source, fast_cfg());
    assert_eq!(trace(&out), ["up", "1", "down:source 'scripted': row 3: bad"]);
    assert_eq!(connects.load(Ordering::SeqCst), 1);
}

#[test]
fn gives_up_after_max_attempts() {
    let connects = Arc::new(AtomicUsize::new(0));
    let source = Scripted {
        steps: VecDeque::new(),
        fail_connects: 100,
        connects: connects.clone(),
        rate: None,
    };
    let out = run_script(source, RunnerConfig { max_attempts: Some(3), ..fast_cfg() });
    assert_eq!(trace(&out), ["down:gave up after 3 attempts: refused"]);
    assert_eq!(connects.load(Ordering::SeqCst), 3);
}

#[test]
fn backoff_grows_and_is_capped() {
    let cfg = RunnerConfig {
        backoff_initial: Duration::from_millis(100),
        backoff_max: Duration::from_millis(1000),
        backoff_factor: 2.0,
        ..RunnerConfig::default()
    };
    let ms: Vec<u128> = (0..7).map(|a| cfg.backoff_delay(a).as_millis()).collect();
    assert_eq!(ms, [100, 200, 400, 800, 1000, 1000, 1000]);
    assert_eq!(cfg.backoff_delay(10_000), Duration::from_millis(1000));
}

#[test]
fn stop_flag_ends_an_endless_source() {
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let src = SyntheticMarkerSource::new(SyntheticConfig {
        rate_hz: 500.0,
        ..SyntheticConfig::default()
    });
    let handle = spawn_marker_source(
        Box::new(src),
        HostClock::new(),
        move |o| drop(tx.send(o)),
        fast_cfg(),
        stop.clone(),
    );
    let mut frames = 0;
    while frames < 20 {
        if let SourceOutput::Vicon(_) = rx.recv_timeout(Duration::from_secs(10)).unwrap() {
            frames += 1;
        }
    }
    stop.store(true, Ordering::SeqCst);
    handle.join().unwrap();
    let rest: Vec<SourceOutput> = rx.try_iter().collect();
    assert_eq!(trace(rest.last().map(std::slice::from_ref).unwrap_or(&[])), ["down:stopped"]);
}

#[test]
fn synthetic_markers_are_paced_consecutive_and_valid() {
    let cfg = SyntheticConfig {
        rate_hz: 240.0,
        markers: 12,
        subjects: 2,
        frames: Some(240),
        ..SyntheticConfig::default()
    };
    let mut src = SyntheticMarkerSource::new(cfg);
    let clock = HostClock::new();
    let before = clock.now_ns();
    src.connect(&clock).unwrap();
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame(&clock).unwrap() {
        frames.push(f);
    }
    assert_eq!(frames.len(), 240);
    let period = 1e9 / 240.0;
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.frame_number, 1 + k as u32);
        // Paced: never received before its due time.
        assert!(
            f.host_receive_ns >= before + (k as f64 * period).round() as i64,
            "frame {k} early"
        );
        assert_eq!(f.est_capture_ns, f.host_receive_ns - 2_000_000);
        assert_eq!(f.subjects.len(), 2);
        assert_eq!(f.subjects[1].markers.len(), 12);
        assert_eq!(f.unlabeled_markers.len(), 3);
    }
    lingo_schemas::vicon::validate(&frames).unwrap();

    // Deterministic per seed, and smooth: a marker moves far less than 10 mm per frame.
    let again = SyntheticMarkerSource::new(SyntheticConfig {
        rate_hz: 240.0,
        markers: 12,
        subjects: 2,
        ..SyntheticConfig::default()
    });
    for k in [0usize, 100, 239] {
        let f = again.frame_at(k as u64, frames[k].host_receive_ns);
        assert_eq!(f, frames[k]);
    }
    for w in frames.windows(2) {
        for (a, b) in w[0].subjects[0].markers.iter().zip(&w[1].subjects[0].markers) {
            let d: f64 = (0..3).map(|i| (a.xyz[i] - b.xyz[i]).powi(2)).sum::<f64>().sqrt();
            assert!(d < 10.0, "marker {} jumped {d} mm", a.name);
        }
    }
    let other = SyntheticMarkerSource::new(SyntheticConfig {
        seed: 2,
        rate_hz: 240.0,
        markers: 12,
        subjects: 2,
        ..SyntheticConfig::default()
    });
    assert_ne!(
        other.frame_at(0, 0).subjects[0].markers[0].xyz,
        frames[0].subjects[0].markers[0].xyz
    );
}

#[test]
fn synthetic_through_the_runner_at_240_hz_has_no_gaps() {
    let out = Arc::new(Mutex::new(Vec::new()));
    let sink_out = out.clone();
    let src = SyntheticMarkerSource::new(SyntheticConfig {
        rate_hz: 240.0,
        frames: Some(240),
        ..SyntheticConfig::default()
    });
    let cfg = RunnerConfig { late_factor: 1e9, ..fast_cfg() };
    spawn_marker_source(
        Box::new(src),
        HostClock::new(),
        move |o| sink_out.lock().unwrap().push(o),
        cfg,
        Arc::new(AtomicBool::new(false)),
    )
    .join()
    .unwrap();
    let out = out.lock().unwrap();
    let t = trace(&out);
    assert_eq!(t.first().map(String::as_str), Some("up"));
    assert_eq!(t.last().map(String::as_str), Some("down:end of stream"));
    let numbers: Vec<String> = (1..=240).map(|n: u32| n.to_string()).collect();
    assert_eq!(&t[1..t.len() - 1], &numbers[..]);
}

#[test]
fn synthetic_headset_drifts_against_the_host_clock() {
    let cfg = SyntheticHeadsetConfig {
        samples: Some(90),
        pace: false,
        xr_drift_ppm: 100.0,
        ..SyntheticHeadsetConfig::default()
    };
    let mut src = SyntheticHeadsetSource::new(cfg.clone());
    let clock = HostClock::new();
    src.connect(&clock).unwrap();
    let mut samples = Vec::new();
    while let Some(s) = src.next_sample(&clock).unwrap() {
        samples.push(s);
    }
    assert_eq!(samples.len(), 90);
    lingo_schemas::headset::validate(&samples).unwrap();
    for s in &samples {
        assert!(s.est_capture_ns <= s.host_receive_ns);
        let q = s.orientation_xyzw.map(f64::from);
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-5);
        assert!(s.position[1] > 1.5 && s.position[1] < 1.8, "head height {}", s.position[1]);
    }
    // XrTime = offset + host * (1 + drift): checked on the source's own mapping.
    let host = 3_000_000_000i64;
    assert_eq!(src.xr_time_of(host), cfg.xr_offset_ns + host + 300_000);
}

#[test]
fn headset_runner_emits_samples() {
    let out = Arc::new(Mutex::new(Vec::new()));
    let sink_out = out.clone();
    let src = SyntheticHeadsetSource::new(SyntheticHeadsetConfig {
        samples: Some(30),
        ..SyntheticHeadsetConfig::default()
    });
    spawn_headset_source(
        Box::new(src),
        HostClock::new(),
        move |o| sink_out.lock().unwrap().push(o),
        RunnerConfig { late_factor: 1e9, ..fast_cfg() },
        Arc::new(AtomicBool::new(false)),
    )
    .join()
    .unwrap();
    let t = trace(&out.lock().unwrap());
    assert_eq!(t.iter().filter(|s| *s == "sample").count(), 30);
    assert_eq!(t.first().map(String::as_str), Some("up"));
    assert!(!t.iter().any(|s| s.starts_with("gap")));
}

/// A source that learns its rate only once it runs (as the OpenXR source learns the runtime's
/// display period): 100 Hz asked for, 20 Hz delivered.
struct LearnsItsRate {
    frames: u32,
    started: bool,
}

impl MarkerSource for LearnsItsRate {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: "learns".into(),
            kind: SourceKind::Vicon,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: Some(if self.started { 20.0 } else { 100.0 }),
        }
    }
    fn connect(&mut self, _clock: &HostClock) -> Result<(), SourceError> {
        Ok(())
    }
    fn next_frame(&mut self, _clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        if self.frames == 0 {
            return Ok(None);
        }
        self.frames -= 1;
        self.started = true;
        let n = 10 - self.frames;
        let host = i64::from(n) * 50_000_000;
        Ok(Some(empty_frame(n, 20.0, host)))
    }
}

/// The period lateness is judged by is the one the source reports once it runs: frames 50 ms
/// apart from a source that asked for 100 Hz but runs at 20 Hz are not late (before, each one
/// was reported late against 3 x 10 ms).
#[test]
fn lateness_follows_the_rate_a_source_learns_once_connected() {
    let out = Arc::new(Mutex::new(Vec::new()));
    let sink_out = out.clone();
    let handle = spawn_marker_source(
        Box::new(LearnsItsRate { frames: 10, started: false }),
        HostClock::new(),
        move |o| sink_out.lock().unwrap().push(o),
        fast_cfg(),
        Arc::new(AtomicBool::new(false)),
    );
    handle.join().unwrap();
    let t = trace(&out.lock().unwrap());
    assert!(!t.iter().any(|s| s.starts_with("late")), "{t:?}");
    assert_eq!(t.len(), 12, "{t:?}");
}
