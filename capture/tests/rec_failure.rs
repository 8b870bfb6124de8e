//! A recorder that fails (a full disk, a file-size limit) is reported, not silent (issue 15
//! item 2), and host times map to UTC through the manifest (item 7).
//!
//! The real-write-failure case runs the recording in a child process (this test binary run
//! again) under `ulimit -f`, with SIGXFSZ ignored, so the kernel itself refuses the writes
//! past the limit (EFBIG), as a full disk refuses them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod rec_common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use lingo_capture::clock::HostClock;
use lingo_capture::hub::Hub;
use lingo_capture::recorder::{Backpressure, Recorder, RecorderConfig, WriteFault};
use lingo_capture::repair::repair_take;
use lingo_capture::session::{Session, SessionConfig, TakeRoute};
use lingo_capture::take::{TakeError, TakeReader};
use lingo_capture::validate::validate_take;
use lingo_planner::scripted::ScriptedPlanner;
use lingo_schemas::{
    ClientBody, ClientMessage, ErrorCode, EventKind, Hand, Instruction, Role, ServerMessage,
    TakeManifest,
};
use rec_common::*;
use tokio::sync::broadcast;

fn unix_now_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64
}

fn session(
    takes: &Path,
    clock: &HostClock,
    fault: &WriteFault,
) -> (Session, broadcast::Receiver<ServerMessage>) {
    session_with_plan(takes, clock, fault, Vec::new())
}

fn session_with_plan(
    takes: &Path,
    clock: &HostClock,
    fault: &WriteFault,
    plan: Vec<Instruction>,
) -> (Session, broadcast::Receiver<ServerMessage>) {
    let (tx, rx) = broadcast::channel(1024);
    let route = TakeRoute::new(clock.clone(), Hub::new(64), tx.clone());
    let cfg = SessionConfig {
        takes_dir: takes.to_path_buf(),
        scene_id: "living_room".into(),
        actor_id: "A01".into(),
        marker_layout: "synthetic".into(),
        sources: Vec::new(),
        planner_seed: 0,
        recorder: RecorderConfig { fault: fault.clone(), ..fast_config() },
        take_id_unix_ns: None,
    };
    let planner = Box::new(ScriptedPlanner::new(plan));
    (Session::new(cfg, clock.clone(), planner, route, tx), rx)
}

fn grasp(id: u64) -> ClientMessage {
    ClientMessage::new(
        id,
        "assistant-1",
        ClientBody::Grasp { hand: Hand::Left, object_id: "cup".into() },
    )
}

#[test]
fn a_failed_recorder_refuses_events_tells_the_consoles_and_marks_the_take() {
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    let fault = WriteFault::default();
    let (mut s, mut rx) = session(tmp.path(), &clock, &fault);
    let take_id = s.start_take("fail", "controller").unwrap();
    let dir = tmp.path().join(&take_id);
    // Before the failure an event is acknowledged and recorded.
    let ok = s.handle(Role::Assistant, grasp(1), clock.now_ns());
    assert!(matches!(ok, ServerMessage::Ack { .. }), "{ok:?}");
    let handle = s.route().clone();
    for n in 0..50u32 {
        handle.publish(lingo_capture::source::runner::SourceOutput::Vicon(frame(
            n,
            3,
            clock.now_ns(),
        )));
    }
    std::thread::sleep(Duration::from_millis(50));
    fault.fail_writes();
    for n in 50..200u32 {
        handle.publish(lingo_capture::source::runner::SourceOutput::Vicon(frame(
            n,
            3,
            clock.now_ns(),
        )));
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        wait_until(|| s.status().1.is_some_and(|r| r.failure.is_some())),
        "status shows the failure"
    );
    let (_, rec) = s.status();
    let rec = rec.unwrap();
    assert!(rec.failure.as_deref().unwrap().contains("no space left"), "{rec:?}");
    // An event sent now is answered with an error, not an ack, and is not broadcast.
    match s.handle(Role::Assistant, grasp(2), clock.now_ns()) {
        ServerMessage::Error { code: ErrorCode::NotRecorded, message, .. } => {
            assert!(message.contains("not recorded"), "{message}");
        }
        other => panic!("expected a not_recorded error, got {other:?}"),
    }
    // The consoles were told: a recorder_failed event on the broadcast, and no grasp after it.
    let mut failed = None;
    let mut grasps = 0;
    while let Ok(m) = rx.try_recv() {
        if let ServerMessage::Event { event } = m {
            match event.kind {
                EventKind::RecorderFailed { reason, since_durable_ns } => {
                    failed = Some((reason, since_durable_ns));
                }
                EventKind::Grasp { .. } => grasps += 1,
                _ => {}
            }
        }
    }
    let (reason, since) = failed.expect("a recorder_failed event was broadcast");
    assert!(reason.contains("no space left"), "{reason}");
    assert!(since >= 0);
    assert_eq!(grasps, 1, "only the recorded grasp is shown");
    // Stopping reports the failure; the manifest records it with the last durable time.
    assert!(s.stop_take("controller").is_err());
    let m = TakeManifest::load(&dir.join("take.json")).unwrap();
    let f = m.recorder_failure.expect("the manifest records the failure");
    assert!(f.last_durable_host_ns > 0 && f.last_durable_host_ns <= f.failed_host_ns, "{f:?}");
    let report = validate_take(&dir).unwrap();
    assert!(!report.ok && report.recorder_failure.is_some(), "{report:?}");
}

fn instruction(index: u32) -> Instruction {
    Instruction {
        index,
        text: format!("instruction {index}"),
        motion_type: "walk_forward".into(),
        target_object: None,
        goal: None,
    }
}

#[test]
fn advances_and_source_status_the_failed_recorder_refuses_are_not_acknowledged_or_shown() {
    // Before: an `advance` the recorder refused was acknowledged as ok, and a source's status
    // event was broadcast to the consoles although the take does not hold it.
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    let fault = WriteFault::default();
    let plan = (0..3).map(instruction).collect();
    let (mut s, mut rx) = session_with_plan(tmp.path(), &clock, &fault, plan);
    s.start_take("refused", "controller").unwrap();
    let advance = |id| ClientMessage::new(id, "controller-1", ClientBody::Advance);
    let down = |why: &str| {
        lingo_capture::source::runner::SourceOutput::Status(EventKind::SourceDown {
            source: "vicon".into(),
            reason: Some(why.into()),
        })
    };
    // While the recorder works, both are recorded and shown.
    let ok = s.handle(Role::Controller, advance(1), clock.now_ns());
    assert!(matches!(ok, ServerMessage::Ack { .. }), "{ok:?}");
    s.route().publish(down("before"));
    fault.fail_writes();
    s.route().publish(lingo_capture::source::runner::SourceOutput::Vicon(frame(
        0,
        3,
        clock.now_ns(),
    )));
    assert!(wait_until(|| s.status().1.is_some_and(|r| r.failure.is_some())), "the recorder fails");
    match s.handle(Role::Controller, advance(2), clock.now_ns()) {
        ServerMessage::Error { code: ErrorCode::NotRecorded, message, .. } => {
            assert!(message.contains("not recorded") && message.contains("failed"), "{message}");
        }
        other => panic!("expected a not_recorded error for the advance, got {other:?}"),
    }
    s.route().publish(down("after"));
    // A later message is answered on its own (no stale refusal).
    let ping =
        s.handle(Role::Controller, ClientMessage::new(3, "controller-1", ClientBody::Ping), 0);
    assert!(matches!(ping, ServerMessage::Ack { .. }), "{ping:?}");
    let mut shown = Vec::new();
    while let Ok(m) = rx.try_recv() {
        if let ServerMessage::Event { event } = m {
            match event.kind {
                EventKind::InstructionAdvanced(i) => shown.push(format!("advanced {}", i.index)),
                EventKind::SourceDown { reason, .. } => {
                    shown.push(format!("down {}", reason.unwrap_or_default()));
                }
                _ => {}
            }
        }
    }
    assert_eq!(shown, vec!["advanced 0", "down before"], "only recorded events are shown");
}

#[test]
fn host_times_map_to_utc_through_the_manifest_epoch() {
    // The daemon's clock starts, and the take only a while later: host times count from the
    // clock's origin, not from the take's start.
    let tmp = tempfile::tempdir().unwrap();
    let clock = HostClock::new();
    std::thread::sleep(Duration::from_millis(400));
    let fault = WriteFault::default();
    let (mut s, _rx) = session(tmp.path(), &clock, &fault);
    let take_id = s.start_take("epoch", "controller").unwrap();
    let mut stamps = Vec::new();
    for n in 0..20u32 {
        let before = unix_now_ns();
        let host = clock.now_ns();
        let after = unix_now_ns();
        stamps.push((host, before, after));
        s.route().publish(lingo_capture::source::runner::SourceOutput::Vicon(frame(n, 2, host)));
        std::thread::sleep(Duration::from_millis(5));
    }
    s.stop_take("controller").unwrap();
    let reader = TakeReader::open(tmp.path().join(&take_id)).unwrap();
    let m = reader.manifest();
    let epoch = m.host_epoch_unix_ns.expect("the manifest records the host clock's epoch");
    let frames = reader.vicon_frames().unwrap();
    assert_eq!(frames.len(), stamps.len());
    for (f, (host, before, after)) in frames.iter().zip(&stamps) {
        assert_eq!(f.host_receive_ns, *host);
        let utc = epoch + f.host_receive_ns;
        // Within the wall-clock reads around the stamp, allowing 5 ms for the clocks' origins.
        assert!(
            utc >= before - 5_000_000 && utc <= after + 5_000_000,
            "{utc} vs {before}..{after}"
        );
        // The take's start is no epoch: it is 400 ms or more after the clock's origin.
        assert!(m.start_unix_ns + f.host_receive_ns - utc >= 350_000_000);
    }
}

/// Env var naming the take directory the child run records into.
const CHILD_DIR: &str = "LINGO_REC_FAILURE_CHILD_DIR";

/// Frames of the child's 12 s take at 240 Hz, offered at 4x speed (3 s of wall time).
const CHILD_FRAMES: u32 = 12 * 240;

/// The child half of [`writes_refused_by_the_kernel_fail_the_take`]: records only when run by
/// it (with the env var set); a plain test run returns at once.
#[test]
fn child_records_a_take_under_a_file_size_limit() {
    let Some(dir) = std::env::var_os(CHILD_DIR) else { return };
    let dir = PathBuf::from(dir);
    let clock = HostClock::new();
    let cfg =
        RecorderConfig { flush_interval: Duration::from_millis(20), ..RecorderConfig::default() };
    let (recorder, handle) =
        Recorder::start(&dir, manifest("limited", &clock), cfg, clock.clone()).unwrap();
    let mut refused = 0;
    for n in 0..CHILD_FRAMES {
        if handle.record_vicon(frame(n, 10, clock.now_ns())) == Err(Backpressure::Stopped) {
            refused += 1;
        }
        std::thread::sleep(Duration::from_micros(1_000_000 / 960));
    }
    let result = recorder.stop(clock.origin_unix_ns() + clock.now_ns());
    println!(
        "child: offered {CHILD_FRAMES}, refused {refused}, stop {:?}",
        result.as_ref().map(|_| ())
    );
}

fn run_child(dir: &Path, limit_kib: Option<u64>) -> String {
    let exe = std::env::current_exe().unwrap();
    let limit = limit_kib.map_or("unlimited".to_string(), |k| k.to_string());
    let out = Command::new("bash")
        .arg("-c")
        .arg(format!("trap '' XFSZ; ulimit -f {limit}; exec \"$0\" \"$@\""))
        .arg(&exe)
        .args([
            "--exact",
            "child_records_a_take_under_a_file_size_limit",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_DIR, dir)
        .output()
        .expect("bash runs");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "child failed: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    text
}

#[test]
fn writes_refused_by_the_kernel_fail_the_take() {
    // The repro: a 12 s take whose writes fail after about 2 s validated as fine.
    let tmp = tempfile::tempdir().unwrap();
    // The markers segment of the whole take without a limit, to set the limit at 1/6 of it.
    let free = tmp.path().join("free");
    run_child(&free, None);
    let full = std::fs::metadata(free.join("markers-000.arrows")).unwrap().len();
    let limit_kib = (full / 6 / 1024).max(8);
    let dir = tmp.path().join("limited");
    let out = run_child(&dir, Some(limit_kib));
    assert!(out.contains("child: offered"), "{out}");
    assert!(!out.contains("refused 0,"), "writes past the limit were refused: {out}");
    // The segment's tail was cut by the refused write: repair keeps the whole batches.
    match TakeReader::open(&dir) {
        Ok(_) | Err(TakeError::NeedsRepair { .. }) => {}
        Err(e) => panic!("unexpected: {e}"),
    }
    repair_take(&dir).unwrap();
    let report = validate_take(&dir).unwrap();
    assert!(!report.ok, "a take whose recorder failed must not validate: {report:?}");
    let f = report.recorder_failure.as_ref().expect("validate reports the failure");
    assert!(f.error.contains("markers-000.arrows"), "{f:?}");
    let frames = TakeReader::open(&dir).unwrap().vicon_frames().unwrap();
    assert!(
        !frames.is_empty() && frames.len() < CHILD_FRAMES as usize / 3,
        "{} frames kept",
        frames.len()
    );
    // Every frame on disk was durable by the recorded time; the take went on long after it.
    let last = frames.last().unwrap().host_receive_ns;
    assert!(last <= f.last_durable_host_ns && f.last_durable_host_ns <= f.failed_host_ns, "{f:?}");
}

/// A recorder of `dir` rotating its segments every 40 ms, with `fault`.
fn rotating(
    dir: &Path,
    clock: &HostClock,
    fault: &WriteFault,
    tune: impl FnOnce(&mut RecorderConfig),
) -> (Recorder, lingo_capture::recorder::RecorderHandle) {
    let mut cfg = RecorderConfig {
        fault: fault.clone(),
        segment_max_age: Duration::from_millis(40),
        ..fast_config()
    };
    tune(&mut cfg);
    Recorder::start(dir, manifest("rotation", clock), cfg, clock.clone()).unwrap()
}

/// Offers frames `range` about 1 ms apart.
fn offer_frames(
    handle: &lingo_capture::recorder::RecorderHandle,
    clock: &HostClock,
    range: std::ops::Range<u32>,
) {
    for n in range {
        handle.record_vicon(frame(n, 3, clock.now_ns())).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Offers frames from `next` on, about 1 ms apart, until every injected open failure was
/// used (bounded: 10 s), then 300 more, which outlast the last backoff (at most 160 ms here):
/// returns the number after the last frame offered.
fn offer_through_failures(
    handle: &lingo_capture::recorder::RecorderHandle,
    clock: &HostClock,
    fault: &WriteFault,
    mut next: u32,
) -> u32 {
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while fault.open_failures_left() > 0 && std::time::Instant::now() < deadline {
        offer_frames(handle, clock, next..next + 1);
        next += 1;
    }
    assert_eq!(fault.open_failures_left(), 0, "a rotation tried every failing open");
    offer_frames(handle, clock, next..next + 300);
    next + 300
}

fn retried(events: &[lingo_schemas::SessionEvent]) -> Vec<(String, String, u64, i64)> {
    events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::SegmentRetried { path, reason, attempts, waited_ns } => {
                Some((path.clone(), reason.clone(), *attempts, *waited_ns))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn a_segment_that_does_not_open_at_a_rotation_is_retried_and_no_frame_is_lost() {
    // Before: the first failed open of a rotation's next segment (too many open files) ended
    // the writer, and nothing more of the take was recorded.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("retry");
    let clock = HostClock::new();
    let fault = WriteFault::default();
    let (recorder, handle) = rotating(&dir, &clock, &fault, |_| {});
    offer_frames(&handle, &clock, 0..100);
    fault.fail_segment_opens(4);
    let end = offer_through_failures(&handle, &clock, &fault, 100);
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    assert_eq!((summary.stats.frames_dropped, summary.stats.failure), (0, None));
    let reader = TakeReader::open(&dir).unwrap();
    let numbers: Vec<u32> = reader.vicon_frames().unwrap().iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, (0..end).collect::<Vec<u32>>(), "every frame, in order");
    let markers = reader.stream_segments(lingo_capture::take::Stream::Markers).count();
    assert!(markers >= 4, "segments kept rotating after the retry: {markers}");
    let r = retried(&reader.events().unwrap());
    assert_eq!(r.len(), 1, "{r:?}");
    let (path, reason, attempts, waited_ns) = &r[0];
    assert!(path.contains("markers-") && reason.contains("too many open files"), "{r:?}");
    // 4 failures, each followed by its backoff (10, 20, 40, 80 ms): at least 150 ms waited.
    assert_eq!(*attempts, 4);
    assert!(*waited_ns >= 150_000_000, "{waited_ns}");
    let report = validate_take(&dir).unwrap();
    assert!(report.ok && report.frame_gaps.is_empty(), "{report:?}");
}

#[test]
fn rows_held_past_the_bound_while_a_segment_does_not_open_are_counted_as_a_gap() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bound");
    let clock = HostClock::new();
    let fault = WriteFault::default();
    let (recorder, handle) = rotating(&dir, &clock, &fault, |c| c.held_rows_max = 20);
    // 5 failed opens: 10 + 20 + 40 + 80 + 160 ms of backoff, far more than 20 frames.
    offer_frames(&handle, &clock, 0..60);
    fault.fail_segment_opens(5);
    let end = u64::from(offer_through_failures(&handle, &clock, &fault, 60));
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns()).unwrap();
    let reader = TakeReader::open(&dir).unwrap();
    let kept: std::collections::BTreeSet<u64> =
        reader.vicon_frames().unwrap().iter().map(|f| u64::from(f.frame_number)).collect();
    let mut gap = std::collections::BTreeSet::new();
    for e in reader.events().unwrap() {
        if let EventKind::SourceGap { first_missing, last_missing, reason, .. } = e.kind {
            assert!(reason.unwrap_or_default().contains("did not open"));
            gap.extend(first_missing..=last_missing);
        }
    }
    // Every offered frame is either in the take or in a gap event, never both; the drops
    // are counted.
    assert!(!gap.is_empty() && kept.is_disjoint(&gap));
    assert_eq!(kept.union(&gap).copied().collect::<Vec<u64>>(), (0..end).collect::<Vec<u64>>());
    assert_eq!(summary.stats.frames_dropped, gap.len() as u64);
    // (the gap events make the events stream rotate too, so the failures may be shared)
    let attempts: u64 = retried(&reader.events().unwrap()).iter().map(|r| r.2).sum();
    assert_eq!(attempts, 5);
}

#[test]
fn a_segment_that_never_opens_fails_the_recorder_after_the_retry_window() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("never");
    let clock = HostClock::new();
    let fault = WriteFault::default();
    let (recorder, handle) = rotating(&dir, &clock, &fault, |c| {
        c.rotation_retry_for = Duration::from_millis(200);
    });
    offer_frames(&handle, &clock, 0..50);
    fault.fail_segment_opens(u64::MAX);
    let mut n = 50;
    let failed = wait_until(|| {
        let _ = handle.record_vicon(frame(n, 3, clock.now_ns()));
        n += 1;
        handle.stats().failure.is_some()
    });
    assert!(failed, "the recorder fails once the window has passed");
    let why = handle.stats().failure.unwrap();
    assert!(why.contains("opening the next segment failed") && why.contains("too many"), "{why}");
    assert!(recorder.stop(clock.origin_unix_ns() + clock.now_ns()).is_err());
    let m = TakeManifest::load(&dir.join("take.json")).unwrap();
    assert!(m.recorder_failure.is_some_and(|f| f.error.contains("opening the next segment")));
    let report = validate_take(&dir).unwrap();
    assert!(!report.ok, "{report:?}");
}
