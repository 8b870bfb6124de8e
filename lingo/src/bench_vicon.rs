//! `lingo bench vicon` (cargo feature `vicon`): the real DataStream SDK reading our emulator.
//!
//! - `vicon.sdk_to_recorder_throughput`: frames/s from the emulator (synthetic, 100 markers,
//!   paced far above what the path can take) through the SDK, the SDK thread, the source's
//!   queue and into the real recorder; target 2,000 frames/s (DESIGN.md §6).
//! - `vicon.added_latency_2000hz_p50/p99`: at 2,000 Hz, from the emulator publishing a frame
//!   to the source handing it to the recorder (the SDK's socket read, `GetFrame`, the per-
//!   marker lookups and the queue), on one host clock.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use lingo_capture::clock::HostClock;
use lingo_capture::emulator::{Emulator, EmulatorConfig};
use lingo_capture::recorder::bench::bench_manifest;
use lingo_capture::recorder::{Recorder, RecorderConfig};
use lingo_capture::source::MarkerSource;
use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};
use lingo_capture::vicon::{ViconConfig, ViconMarkerSource};

use crate::bench::BenchArgs;
use crate::machine::Machine;

#[allow(clippy::too_many_arguments)]
fn line(
    machine: &Machine,
    bench: &str,
    value: f64,
    unit: &str,
    stat: &str,
    target: Option<f64>,
    met: Option<bool>,
    samples: usize,
    detail: serde_json::Value,
) {
    let mut v = serde_json::json!({
        "bench": bench, "value": value, "unit": unit, "stat": stat, "samples": samples,
        "detail": detail, "machine": machine,
    });
    if let (Some(t), Some(o)) = (target, v.as_object_mut()) {
        o.insert("target".into(), t.into());
        o.insert("met".into(), met.unwrap_or(false).into());
    }
    println!("{v}");
}

fn synthetic(markers: usize, rate_hz: f64) -> Box<SyntheticMarkerSource> {
    Box::new(SyntheticMarkerSource::new(SyntheticConfig {
        rate_hz,
        markers,
        subjects: 1,
        unlabeled: 3,
        pace: false,
        latency_s: 0.0,
        ..SyntheticConfig::default()
    }))
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs the `vicon` group.
pub fn run(machine: &Machine, args: &BenchArgs) -> Result<()> {
    let seconds = args.seconds.max(2.0);
    let scratch = tempfile::tempdir()?;
    let clock = HostClock::new();
    bench_throughput(machine, seconds, scratch.path(), &clock)?;
    bench_latency(machine, seconds, &clock)
}

/// `vicon.sdk_to_recorder_throughput`: the emulator offers 20 kHz for `seconds`; whatever
/// the real SDK hands over is recorded into a scratch take under `scratch`.
fn bench_throughput(
    machine: &Machine,
    seconds: f64,
    scratch: &std::path::Path,
    clock: &HostClock,
) -> Result<()> {
    let offered_hz = 20_000.0;
    let cfg = EmulatorConfig { rate_hz: Some(offered_hz), ..EmulatorConfig::default() };
    let emu = Emulator::start("127.0.0.1:0", synthetic(100, offered_hz), cfg, clock.clone())?;
    let take = scratch.join("throughput");
    let (recorder, handle) = Recorder::start(
        &take,
        bench_manifest("vicon-bench", offered_hz, 90.0, clock),
        RecorderConfig::default(),
        clock.clone(),
    )?;
    let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
    src.connect(clock).context("SDK connecting to the emulator")?;
    let first = src.next_frame(clock)?.context("emulator gave no frame")?;
    let (mut frames, mut refused, mut last) = (0u64, 0u64, first.frame_number);
    let mut gaps = 0u64;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        let f = src.next_frame(clock)?.context("stream ended")?;
        gaps += u64::from(f.frame_number.saturating_sub(last + 1));
        last = f.frame_number;
        frames += 1;
        if handle.record_vicon(f).is_err() {
            refused += 1;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    drop(src);
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns())?;
    let rate = frames as f64 / elapsed;
    line(
        machine,
        "vicon.sdk_to_recorder_throughput",
        rate,
        "frames/s",
        "run",
        Some(2000.0),
        Some(rate >= 2000.0),
        frames as usize,
        serde_json::json!({
            "markers": 100, "offered_hz": offered_hz, "seconds": elapsed,
            "frames_skipped_upstream": gaps, "recorder_refused": refused,
            "recorder_written": summary.stats.frames_written,
            "path": "emulator -> TCP -> real SDK (ServerPush) -> SDK thread -> queue -> recorder",
        }),
    );
    emu.stop();
    Ok(())
}

/// `vicon.added_latency_2000hz_*`: how long after the emulator publishes a 2,000 Hz frame
/// the marker source returns it, over `seconds`.
fn bench_latency(machine: &Machine, seconds: f64, clock: &HostClock) -> Result<()> {
    let rate_hz = 2000.0;
    let cfg = EmulatorConfig { rate_hz: Some(rate_hz), ..EmulatorConfig::default() };
    let emu = Emulator::start("127.0.0.1:0", synthetic(100, rate_hz), cfg, clock.clone())?;
    let mut src = ViconMarkerSource::new(ViconConfig::new(&emu.local_addr().to_string()));
    src.connect(clock).context("SDK connecting to the emulator")?;
    let mut sdk_ms = Vec::new();
    let mut source_ms = Vec::new();
    let mut gaps = 0u64;
    let mut last: Option<u32> = None;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        let f = src.next_frame(clock)?.context("stream ended")?;
        let handed = clock.now_ns();
        if let Some(l) = last {
            gaps += u64::from(f.frame_number.saturating_sub(l + 1));
        }
        last = Some(f.frame_number);
        if let Some(p) = emu.publish_ns(f.frame_number) {
            sdk_ms.push((f.host_receive_ns - p) as f64 / 1e6);
            source_ms.push((handed - p) as f64 / 1e6);
        }
    }
    drop(src);
    emu.stop();
    sdk_ms.sort_by(f64::total_cmp);
    source_ms.sort_by(f64::total_cmp);
    let detail = serde_json::json!({
        "rate_hz": rate_hz, "markers": 100, "frames_lost": gaps,
        "sdk_receive_p50_ms": quantile(&sdk_ms, 0.5), "sdk_receive_p99_ms": quantile(&sdk_ms, 0.99),
        "from": "emulator publish", "to": "ViconMarkerSource::next_frame returns (recorder enqueue)",
    });
    for (q, name) in [(0.5, "p50"), (0.99, "p99")] {
        line(
            machine,
            &format!("vicon.added_latency_2000hz_{name}"),
            quantile(&source_ms, q),
            "ms",
            name,
            None,
            None,
            source_ms.len(),
            detail.clone(),
        );
    }
    Ok(())
}
