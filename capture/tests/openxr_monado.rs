//! The opt-in Monado tier's probe (run by `scripts/test-monado`, inside its Debian trixie
//! chroot against `monado-service`): the headset source connects through the real loader,
//! runs for `LINGO_MONADO_SECONDS`, and prints its rate, the pose latency and dropped frames.
//! The script drives the head over Monado's remote interface with its send time (Unix ns,
//! modulo 64 s) in the head's x coordinate, so a sample's latency is its receipt minus the
//! send time it carries. Without `LINGO_MONADO_SECONDS` the test says so and returns.

#![cfg(feature = "openxr")]

use std::time::{Duration, Instant};

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset};
use lingo_capture::source::HeadsetSource;
use lingo_schemas::{EventKind, HeadsetSample};

/// The driver's pose period in the x coordinate, s.
const WRAP_S: f64 = 64.0;

/// The `q` quantile of `v` (sorted in place).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN)
}

/// Runs the source for `secs` and returns its samples and notes.
fn record(secs: f64) -> (HostClock, Vec<HeadsetSample>, Vec<String>) {
    let clock = HostClock::new();
    let mut source =
        OpenXrHeadset::new(OpenXrConfig { name: "hmd".into(), ..OpenXrConfig::default() });
    source.connect(&clock).expect("connect to monado-service");
    let (mut samples, mut notes) = (Vec::new(), Vec::new());
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        let s = source.next_sample(&clock).expect("a sample from Monado");
        samples.extend(s);
        notes.extend(source.take_events().into_iter().filter_map(|e| match e {
            EventKind::Note { text } => Some(text),
            _ => None,
        }));
    }
    (clock, samples, notes)
}

#[test]
fn monado_rate_latency_and_dropped_frames() {
    let Some(secs) = std::env::var("LINGO_MONADO_SECONDS").ok().and_then(|s| s.parse::<f64>().ok())
    else {
        eprintln!("openxr_monado: opt-in (scripts/test-monado sets LINGO_MONADO_SECONDS); skipped");
        return;
    };
    let (clock, samples, notes) = record(secs);
    assert!(samples.len() > 10, "only {} samples; notes {notes:?}", samples.len());
    let path = notes.iter().find_map(|n| n.strip_prefix("hmd: openxr path: ")).unwrap_or("?");
    let span_s =
        (samples[samples.len() - 1].host_receive_ns - samples[0].host_receive_ns) as f64 / 1e9;
    let rate = (samples.len() - 1) as f64 / span_s;
    // Frames dropped: steps of the XrTime more than 1.5 times the median step.
    let steps: Vec<f64> =
        samples.windows(2).map(|w| (w[1].xr_time_ns - w[0].xr_time_ns) as f64).collect();
    let median_step = quantile(&mut steps.clone(), 0.5);
    let dropped: u64 = steps
        .iter()
        .filter(|d| **d > 1.5 * median_step)
        .map(|d| ((d / median_step).round() - 1.0) as u64)
        .sum();
    // Latency: receipt (as Unix time) minus the send time the pose carries, modulo the wrap.
    let mut latency_ms: Vec<f64> = samples
        .iter()
        .map(|s| {
            let receipt_s = (clock.origin_unix_ns() + s.host_receive_ns) as f64 / 1e9;
            let sent_s = f64::from(s.position[0]);
            (receipt_s - sent_s).rem_euclid(WRAP_S) * 1e3
        })
        .collect();
    let ahead_ms: Vec<f64> =
        samples.iter().map(|s| (s.est_capture_ns - s.host_receive_ns) as f64 / 1e6).collect();
    let focused = notes.iter().any(|n| n.contains("session FOCUSED"));
    println!(
        "monado: path {path}; {} samples in {span_s:.1} s = {rate:.1} Hz (median XrTime step {:.2} ms); \
         pose latency median {:.2} ms, p95 {:.2} ms; dropped frames {dropped}; capture time minus \
         receipt {:.2} ms (median); focused {focused}",
        samples.len(),
        median_step / 1e6,
        quantile(&mut latency_ms.clone(), 0.5),
        quantile(&mut latency_ms, 0.95),
        quantile(&mut ahead_ms.clone(), 0.5),
    );
    // The controllers (Monado's remote driver offers a pair; the driver sends them no pose).
    let with = |f: fn(&HeadsetSample) -> bool| samples.iter().filter(|s| f(s)).count();
    let controller_notes: Vec<&String> = notes
        .iter()
        .filter(|n| n.contains(" controller") || n.contains("interaction profiles"))
        .collect();
    println!(
        "monado: controllers present in {} (left) and {} (right) of {} samples; notes \
         {controller_notes:?}",
        with(|s| s.left_grip.is_some()),
        with(|s| s.right_grip.is_some()),
        samples.len(),
    );
    assert!(focused, "the session never reached FOCUSED: {notes:?}");
}
