//! The OpenXR headset source through the real Khronos loader against our scripted test
//! runtime (`XR_RUNTIME_JSON`): every located pose equals the script row that holds at its
//! `XrTime`, a scripted tracking loss shows in the flags and as events, session states are
//! recorded, and a scripted runtime loss gives source-down, a reconnect and source-up. The
//! controllers' grips, synced and located through the runtime's action system, equal the
//! script at the same `XrTime`, absent while untracked or switched off, with a note at each
//! change.

#![cfg(feature = "openxr")]

mod openxr_common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset};
use lingo_capture::source::runner::{RunnerConfig, SourceOutput, spawn_headset_source};
use lingo_schemas::EventKind;

const BASE_NS: i64 = 2_000_000_000;
const STEP_S: f64 = 0.02;
const ROWS: usize = 200; // 4 s of script
const LOST_FROM: usize = 40; // 0.8 s ..
const LOST_TO: usize = 70; // .. 1.4 s: valid but not tracked
const LOSE_RUNTIME_AT_S: f64 = 2.0;

struct Row {
    t_ns: i64,
    position: [f32; 3],
    q: [f32; 4],
    flags: u64,
}

/// The script, built here and serialized to the runtime's JSON format.
fn rows() -> Vec<Row> {
    (0..ROWS)
        .map(|i| {
            let t = i as f64 * STEP_S;
            let a = (0.7 * t) as f32;
            Row {
                t_ns: (t * 1e9).round() as i64,
                position: [0.3 * (1.3 * t).sin() as f32, 1.6 + 0.001 * i as f32, -0.25 * t as f32],
                q: [0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()],
                flags: if (LOST_FROM..LOST_TO).contains(&i) { 0x3 } else { 0xF },
            }
        })
        .collect()
}

fn script_json(rows: &[Row]) -> String {
    let samples: Vec<serde_json::Value> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            serde_json::json!({
                "t_s": i as f64 * STEP_S,
                "position": r.position,
                "orientation_xyzw": r.q,
                "flags": r.flags,
            })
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

/// The row that holds at `xr_time_ns` (sample-and-hold), computed independently here.
fn expected(rows: &[Row], xr_time_ns: i64) -> &Row {
    let t = xr_time_ns - BASE_NS;
    rows.iter().rev().find(|r| r.t_ns <= t).unwrap_or(&rows[0])
}

#[test]
fn poses_equal_the_script_with_tracking_and_runtime_loss() {
    let Some((lib, dir)) = openxr_common::prerequisites("openxr_source") else { return };
    let rows = rows();
    let script = dir.path().join("script.json");
    std::fs::write(&script, script_json(&rows)).expect("write script");
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::set_env("LINGO_XR_SCRIPT", &script);
    openxr_common::remove_env("LINGO_XR_NO_HEADLESS");

    let out: Arc<Mutex<Vec<SourceOutput>>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let source = OpenXrHeadset::new(OpenXrConfig { name: "hmd".into(), ..OpenXrConfig::default() });
    let sink = {
        let out = out.clone();
        move |item| out.lock().expect("sink lock").push(item)
    };
    let handle = spawn_headset_source(
        Box::new(source),
        HostClock::new(),
        sink,
        RunnerConfig { max_attempts: Some(5), ..RunnerConfig::default() },
        stop.clone(),
    );

    // Run until the reconnected source has delivered 30 samples (or a generous safety stop,
    // which fails below with what was seen).
    let give_up = Instant::now() + Duration::from_secs(90);
    loop {
        let done = {
            let items = out.lock().expect("lock");
            let ups: Vec<usize> = items
                .iter()
                .enumerate()
                .filter(|(_, i)| matches!(i, SourceOutput::Status(EventKind::SourceUp { .. })))
                .map(|(k, _)| k)
                .collect();
            ups.len() >= 2
                && items[ups[1]..].iter().filter(|i| matches!(i, SourceOutput::Headset(_))).count()
                    >= 30
        };
        if done || Instant::now() > give_up || handle.is_finished() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    stop.store(true, Ordering::Relaxed);
    handle.join().expect("source thread");
    let items = out.lock().expect("lock").clone();

    let notes: Vec<(usize, &str)> = items
        .iter()
        .enumerate()
        .filter_map(|(k, i)| match i {
            SourceOutput::Status(EventKind::Note { text }) => Some((k, text.as_str())),
            _ => None,
        })
        .collect();
    let downs: Vec<(usize, String)> = items
        .iter()
        .enumerate()
        .filter_map(|(k, i)| match i {
            SourceOutput::Status(EventKind::SourceDown { reason, .. }) => {
                Some((k, reason.clone().unwrap_or_default()))
            }
            _ => None,
        })
        .collect();
    let ups: Vec<usize> = items
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i, SourceOutput::Status(EventKind::SourceUp { .. })))
        .map(|(k, _)| k)
        .collect();
    assert!(ups.len() >= 2, "expected a reconnect; ups {ups:?}, downs {downs:?}, notes {notes:?}");

    // Every pose equals the script row holding at its XrTime, bit for bit, with its flags.
    let samples: Vec<(usize, &lingo_schemas::HeadsetSample)> = items
        .iter()
        .enumerate()
        .filter_map(|(k, i)| match i {
            SourceOutput::Headset(s) => Some((k, s)),
            _ => None,
        })
        .collect();
    assert!(samples.len() > 60, "only {} samples", samples.len());
    let mut lost_samples = 0;
    for (_, s) in &samples {
        let r = expected(&rows, s.xr_time_ns);
        assert_eq!(s.position, r.position, "position at XrTime {}", s.xr_time_ns);
        assert_eq!(s.orientation_xyzw, r.q, "orientation at XrTime {}", s.xr_time_ns);
        assert_eq!(s.flags.bits(), r.flags, "flags at XrTime {}", s.xr_time_ns);
        assert_eq!(s.space, "view");
        // The capture time is the XrTime mapped back onto the host clock: it must be the
        // moment of the read, so it lies within a second of the receive stamp.
        assert!((s.est_capture_ns - s.host_receive_ns).abs() < 1_000_000_000, "{s:?}");
        if r.flags == 0x3 {
            lost_samples += 1;
        }
    }
    assert!(lost_samples > 0, "no sample fell in the scripted tracking loss");
    eprintln!(
        "openxr_source: {} samples equal to the script ({lost_samples} in the tracking loss), \
         {} notes, {} source-down, {} source-up",
        samples.len(),
        notes.len(),
        downs.len(),
        ups.len()
    );

    // The loss and the regain are events, placed before the first sample that shows them.
    let first_lost = samples.iter().find(|(_, s)| s.flags.bits() == 0x3).map(|(k, _)| *k);
    let lost_note =
        notes.iter().find(|(_, t)| t.starts_with("hmd: tracking lost")).map(|(k, _)| *k);
    assert!(
        matches!((lost_note, first_lost), (Some(n), Some(s)) if n < s),
        "tracking-lost note {lost_note:?} must precede the first lost sample {first_lost:?}"
    );
    assert!(notes.iter().any(|(_, t)| t.starts_with("hmd: tracking regained")), "{notes:?}");
    assert!(
        notes.iter().any(|(_, t)| t.starts_with("hmd: ") && t.contains("session FOCUSED")),
        "{notes:?}"
    );

    // The scripted runtime loss: a source-down naming it, then a reconnect with samples.
    let lost_down = downs
        .iter()
        .find(|(_, r)| r.contains("instance loss pending") || r.contains("runtime was lost"))
        .map(|(k, _)| *k);
    let Some(lost_down) = lost_down else { panic!("no runtime-loss source-down in {downs:?}") };
    assert!(ups.iter().any(|u| *u > lost_down), "no source-up after the loss");
    assert!(samples.iter().any(|(k, _)| *k > lost_down), "no samples after the reconnect");
    // The first connection ran past the loss time only up to the loss.
    let before: Vec<i64> = samples
        .iter()
        .filter(|(k, _)| *k < lost_down)
        .map(|(_, s)| s.xr_time_ns - BASE_NS)
        .collect();
    assert!(before.windows(2).all(|w| w[0] <= w[1]), "XrTime went back within a connection");

    // The controllers, per connection: headless, the runtime's "on" is judged at the sync
    // just after the located time (30 ms of slack at a switch, for a descheduled thread).
    // (A connection's session states are noted while it connects, before its source-up.)
    let first = openxr_common::check_grips(&items[..lost_down], "hmd", BASE_NS, 30_000_000);
    let second = openxr_common::check_grips(&items[lost_down..], "hmd", BASE_NS, 30_000_000);
    eprintln!("openxr_source: controllers {first:?} then {second:?}");
    assert!(first.checked > 60 && second.checked >= 25, "{first:?} {second:?}");
    // Left untracked 0.4-0.7 s, right off 1.0-1.3 s: both absent for a while, both back.
    assert!(first.absent[0] > 5 && first.absent[1] > 5, "{first:?}");
    assert!(first.checked > first.absent[0] + first.absent[1] + 30, "{first:?}");
    for side in ["left", "right"] {
        for what in ["tracking lost", "tracking regained"] {
            let text = format!("hmd: {side} controller: {what}");
            assert!(notes.iter().any(|(_, t)| t.starts_with(&text)), "no '{text}' in {notes:?}");
        }
    }
}
