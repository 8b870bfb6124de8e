//! The OpenXR source's Vulkan path through the real Khronos loader, on Mesa's lavapipe: our
//! test runtime hides `XR_MND_headless`, so the source must create a Vulkan instance and
//! device through `XR_KHR_vulkan_enable2`, bind the session to them and run the frame loop.
//! The runtime only focuses a bound session once frames are ended, displays at 72 Hz (not the
//! source's 90 Hz headless rate) and returns the script's pose at each predicted display time,
//! so the checks below fail unless all of that happened. The controllers are synced and
//! located on the frame loop at the same predicted display time as the head.

#![cfg(feature = "openxr")]

mod openxr_common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset, XrPath};
use lingo_capture::source::runner::{RunnerConfig, SourceOutput, spawn_headset_source};
use lingo_schemas::{EventKind, HeadsetSample};

const BASE_NS: i64 = 3_000_000_000;
const STEP_S: f64 = 0.02;
const ROWS: usize = 250; // 5 s of script
const LOST: std::ops::Range<usize> = 30..50; // 0.6 .. 1.0 s: valid but not tracked
const LOSE_RUNTIME_AT_S: f64 = 1.6;
const DISPLAY_HZ: f64 = 72.0;

/// (position, orientation, flags) of script row `i`.
fn row(i: usize) -> ([f32; 3], [f32; 4], u64) {
    let t = i as f64 * STEP_S;
    let a = (0.9 * t) as f32;
    let flags = if LOST.contains(&i) { 0x3 } else { 0xF };
    (
        [0.2 * (2.1 * t).cos() as f32, 1.55 + 0.002 * i as f32, 0.1 * t as f32],
        [(a / 2.0).sin(), 0.0, 0.0, (a / 2.0).cos()],
        flags,
    )
}

fn script_json() -> String {
    let samples: Vec<serde_json::Value> = (0..ROWS)
        .map(|i| {
            let (p, q, flags) = row(i);
            serde_json::json!({ "t_s": i as f64 * STEP_S, "position": p, "orientation_xyzw": q, "flags": flags })
        })
        .collect();
    serde_json::json!({
        "xr_time_base_ns": BASE_NS,
        "lose_runtime_at_s": LOSE_RUNTIME_AT_S,
        "samples": samples,
        "controllers": openxr_common::controllers_json(ROWS),
    })
    .to_string()
}

/// The script row holding at `xr_time_ns` (sample-and-hold), computed independently here.
fn expected(xr_time_ns: i64) -> ([f32; 3], [f32; 4], u64) {
    let t = xr_time_ns - BASE_NS;
    let i = (0..ROWS).rev().find(|i| (*i as f64 * STEP_S * 1e9).round() as i64 <= t).unwrap_or(0);
    row(i)
}

/// Runs the source until the reconnected session has given 40 samples (or 60 s pass).
fn run_source() -> Vec<SourceOutput> {
    let out: Arc<Mutex<Vec<SourceOutput>>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let cfg = OpenXrConfig { name: "hmd".into(), path: XrPath::Auto, ..OpenXrConfig::default() };
    let sink = {
        let out = out.clone();
        move |item| out.lock().expect("sink lock").push(item)
    };
    let runner = RunnerConfig { max_attempts: Some(5), ..RunnerConfig::default() };
    let handle = spawn_headset_source(
        Box::new(OpenXrHeadset::new(cfg)),
        HostClock::new(),
        sink,
        runner,
        stop.clone(),
    );
    let give_up = Instant::now() + Duration::from_secs(60);
    loop {
        let done = {
            let items = out.lock().expect("lock");
            let ups: Vec<usize> = positions(&items, |i| {
                matches!(i, SourceOutput::Status(EventKind::SourceUp { .. }))
            });
            ups.len() >= 2
                && items[ups[1]..].iter().filter(|i| matches!(i, SourceOutput::Headset(_))).count()
                    >= 40
        };
        if done || Instant::now() > give_up || handle.is_finished() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::Relaxed);
    handle.join().expect("source thread");
    out.lock().expect("lock").clone()
}

fn positions(items: &[SourceOutput], pred: impl Fn(&SourceOutput) -> bool) -> Vec<usize> {
    items.iter().enumerate().filter(|(_, i)| pred(i)).map(|(k, _)| k).collect()
}

/// The notes' texts with their positions.
fn notes(items: &[SourceOutput]) -> Vec<(usize, String)> {
    items
        .iter()
        .enumerate()
        .filter_map(|(k, i)| match i {
            SourceOutput::Status(EventKind::Note { text }) => Some((k, text.clone())),
            _ => None,
        })
        .collect()
}

/// Checks one connection's samples: the poses of the script at their display times, on the
/// 72 Hz grid, at about 72 per second, with capture times at the display times, just ahead
/// of receipt.
fn check_connection(samples: &[&HeadsetSample]) {
    let period_ns = (1e9 / DISPLAY_HZ).round() as i64;
    assert!(samples.len() >= 30, "only {} samples in a connection", samples.len());
    for s in samples {
        let (p, q, flags) = expected(s.xr_time_ns);
        assert_eq!(
            (s.position, s.orientation_xyzw, s.flags.bits()),
            (p, q, flags),
            "pose at XrTime {}",
            s.xr_time_ns
        );
        // The capture time is the display time on the host clock: it moves with the XrTime.
        assert_eq!(
            s.est_capture_ns - samples[0].est_capture_ns,
            s.xr_time_ns - samples[0].xr_time_ns,
            "capture time off the display time: {s:?}"
        );
    }
    // The display time is predicted about a frame after the pose is located (a thread that is
    // descheduled past it can be late on a loaded machine, so the median is checked).
    let mut ahead: Vec<i64> =
        samples.iter().map(|s| s.est_capture_ns - s.host_receive_ns).collect();
    ahead.sort_unstable();
    let median = ahead[ahead.len() / 2];
    assert!(median > 0 && median < 3 * period_ns, "capture {median} ns after receipt (median)");
    let steps: Vec<i64> = samples.windows(2).map(|w| w[1].xr_time_ns - w[0].xr_time_ns).collect();
    assert!(
        steps.iter().all(|d| *d > 0 && d % period_ns == 0),
        "display times off the 72 Hz grid: {steps:?}"
    );
    let missed = steps.iter().filter(|d| **d != period_ns).count();
    assert!(
        missed * 10 <= steps.len(),
        "{missed} of {} frames missed a display period",
        steps.len()
    );
    let span_s =
        (samples[samples.len() - 1].host_receive_ns - samples[0].host_receive_ns) as f64 / 1e9;
    let rate = (samples.len() - 1) as f64 / span_s;
    assert!(
        (rate - DISPLAY_HZ).abs() < 0.1 * DISPLAY_HZ,
        "{rate:.1} samples/s, the runtime displays at {DISPLAY_HZ}"
    );
    eprintln!("openxr_vulkan: {} samples at {rate:.1} Hz, {missed} missed periods", samples.len());
}

#[test]
fn vulkan_path_on_lavapipe_reaches_focus_and_samples_each_frame() {
    let Some((lib, dir)) = openxr_common::prerequisites("openxr_vulkan") else { return };
    if !openxr_common::use_lavapipe("openxr_vulkan") {
        return;
    }
    let script = dir.path().join("script.json");
    std::fs::write(&script, script_json()).expect("write script");
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::set_env("LINGO_XR_SCRIPT", &script);
    openxr_common::set_env("LINGO_XR_NO_HEADLESS", "1");
    openxr_common::set_env("LINGO_XR_DISPLAY_HZ", DISPLAY_HZ.to_string());
    openxr_common::remove_env("LINGO_XR_NO_VULKAN");

    let items = run_source();
    let notes = notes(&items);
    let ups = positions(&items, |i| matches!(i, SourceOutput::Status(EventKind::SourceUp { .. })));
    let downs =
        positions(&items, |i| matches!(i, SourceOutput::Status(EventKind::SourceDown { .. })));
    assert!(
        ups.len() >= 2,
        "expected a reconnect after the runtime loss; downs {downs:?}, notes {notes:?}"
    );
    assert!(
        notes
            .iter()
            .any(|(_, t)| t.starts_with("hmd: openxr path: vulkan (XR_KHR_vulkan_enable2 on ")),
        "{notes:?}"
    );

    // The session states in the order a compositor-backed runtime gives them, per connection.
    let states: Vec<&str> =
        notes.iter().filter_map(|(_, t)| t.strip_prefix("hmd: openxr session ")).collect();
    let cycle = ["IDLE", "READY", "SYNCHRONIZED", "VISIBLE", "FOCUSED"];
    assert!(
        states.len() >= 10
            && states[..5] == cycle
            && states.windows(5).filter(|w| *w == cycle).count() >= 2,
        "{states:?}"
    );
    let period_note = "hmd: openxr display period 13.889 ms (72.0 Hz): one sample per frame";
    assert!(notes.iter().filter(|(_, t)| t == period_note).count() >= 2, "{notes:?}");
    assert!(notes.iter().any(|(_, t)| t.starts_with("hmd: tracking lost")), "{notes:?}");
    assert!(notes.iter().any(|(_, t)| t.starts_with("hmd: tracking regained")), "{notes:?}");

    // Each connection's samples, split at the source-down of the runtime loss.
    let first_down = downs.first().copied().expect("a source-down at the runtime loss");
    let SourceOutput::Status(EventKind::SourceDown { reason, .. }) = &items[first_down] else {
        unreachable!("a source-down position")
    };
    let reason = reason.clone().unwrap_or_default();
    assert!(
        reason.contains("instance loss pending") || reason.contains("runtime was lost"),
        "{reason}"
    );
    let samples = |from: usize, to: usize| -> Vec<&HeadsetSample> {
        items[from..to]
            .iter()
            .filter_map(|i| match i {
                SourceOutput::Headset(s) => Some(s),
                _ => None,
            })
            .collect()
    };
    let before = samples(ups[0], first_down);
    let after = samples(ups[1], items.len());
    check_connection(&before);
    check_connection(&after);
    assert!(
        before.iter().any(|s| s.flags.bits() == 0x3),
        "no sample in the scripted tracking loss"
    );

    // The controllers at each frame's display time: the sync that decides "on" runs a frame
    // or two before it (at 72 Hz), so 60 ms of slack at a switch.
    let first = openxr_common::check_grips(&items[..first_down], "hmd", BASE_NS, 60_000_000);
    let second = openxr_common::check_grips(&items[first_down..], "hmd", BASE_NS, 60_000_000);
    eprintln!("openxr_vulkan: controllers {first:?} then {second:?}");
    assert!(first.checked >= 60 && second.checked >= 25, "{first:?} {second:?}");
    assert!(first.absent[0] > 5 && first.absent[1] > 5, "{first:?}");
    assert!(first.checked > first.absent[0] + first.absent[1] + 30, "{first:?}");
}
