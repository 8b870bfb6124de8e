//! The recorder on its own, without the daemon or the control server: the simulated actor
//! performs 10 s of a planned session in the built-in living room, its VICON-style marker
//! frames (Z up, mm, 100 Hz, with noise and occlusion) are recorded as a crash-safe take, and
//! the take is read back and validated as `lingo capture validate` does.
//! Run with `cargo run --release -p lingo-capture --example record_a_simulated_take`.

use std::sync::Arc;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::bench::bench_manifest;
use lingo_capture::recorder::{Recorder, RecorderConfig};
use lingo_capture::sim::{SimActor, SimConfig, SimMarkerSource};
use lingo_capture::source::MarkerSource;
use lingo_capture::take::TakeReader;
use lingo_capture::validate::validate_take;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = lingo_scene::builtin::load("living_room")?;
    let cfg = SimConfig {
        duration_s: 10.0,
        marker_rate_hz: 100.0,
        pace: false,
        dropout_prob: 0.0, // no dropped frames, so the take validates without gaps
        ..SimConfig::default()
    };
    let actor = Arc::new(SimActor::new(&scene, cfg)?);
    println!("the actor's first instructions:");
    for i in actor.instructions().iter().take(4) {
        println!("  {}. {}", i.index, i.text);
    }

    let takes = tempfile_dir()?;
    let dir = takes.join("example-take");
    let clock = HostClock::new();
    let mut manifest = bench_manifest("example-take", 100.0, 90.0, &clock);
    manifest.scene_id = scene.id.clone();
    manifest.marker_layout = "builtin".into();
    let (recorder, handle) =
        Recorder::start(&dir, manifest, RecorderConfig::default(), clock.clone())?;

    let mut source = SimMarkerSource::new(actor);
    source.connect(&clock)?;
    let mut frames = 0;
    while let Some(frame) = source.next_frame(&clock)? {
        // the recorder's queue is bounded: a full queue drops and counts, it never blocks
        if handle.record_vicon(frame).is_ok() {
            frames += 1;
        }
    }
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns())?;
    println!(
        "offered {frames} frames, wrote {}, dropped {}",
        summary.stats.frames_written, summary.stats.frames_dropped
    );

    let report = validate_take(&dir)?;
    let back = TakeReader::open(&dir)?.vicon_frames()?;
    let markers = back.first().map_or(0, |f| f.subjects.iter().map(|s| s.markers.len()).sum());
    println!(
        "take {}: ok = {}, {} frames of {markers} markers, {} visible observations, checksums: {}",
        dir.display(),
        report.ok,
        back.len(),
        report.visible_markers,
        report.checksums
    );
    Ok(())
}

/// A fresh directory under the system's temp dir for the example's take.
fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("lingo-capture-example-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
