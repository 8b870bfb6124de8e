//! `lingo bench corpus`: minutes of simulated motion that `lingo corpus` makes per minute of
//! wall time, measured on a small corpus (the built-in room and one composed room), split
//! into composing rooms, recording and post-processing, and what that gives for the issue's
//! hour of motion over 9 rooms (target: at most 15 minutes, 4x real time).

use anyhow::Result;
use lingo_scene::furniture::DEFAULT_LIBRARY;

use crate::corpus_cmd::{CorpusArgs, build};
use crate::machine::Machine;

/// Composed rooms of the corpus (`--rooms 8`).
const HOUR_ROOMS: f64 = 8.0;
/// Motion of the corpus, minutes.
const HOUR_MINUTES: f64 = 60.0;
/// The target: one hour of motion in at most 15 minutes.
const TARGET_X: f64 = 4.0;

/// Prints `corpus.minutes_per_wall_minute` for a corpus of `minutes` of motion.
pub fn run(machine: &Machine, minutes: f64) -> Result<()> {
    let dir = tempfile::tempdir()?;
    let rooms = usize::from(std::path::Path::new(DEFAULT_LIBRARY).exists());
    if rooms == 0 {
        eprintln!(
            "bench corpus: {DEFAULT_LIBRARY} is missing (sweethome3d-furniture): built-in rooms only"
        );
    }
    let args = CorpusArgs {
        out: dir.path().join("corpus"),
        rooms,
        minutes,
        seed: 0,
        jobs: None,
        take_minutes: 2.0,
        catalog: DEFAULT_LIBRARY.into(),
    };
    let r = build(&args, false)?;
    let motion_min = r.motion_s / 60.0;
    let record_x = motion_min / (r.record_s / 60.0).max(1e-9);
    let postprocess_x = motion_min / (r.postprocess_s / 60.0).max(1e-9);
    let room_s = if rooms > 0 { r.rooms_s / rooms as f64 } else { 0.0 };
    // The hour over 9 rooms at the measured rates: rooms composed, then recorded, then fitted.
    let hour_wall_min = HOUR_ROOMS * room_s / 60.0
        + HOUR_MINUTES / record_x.max(1e-9)
        + HOUR_MINUTES / postprocess_x.max(1e-9);
    let value = HOUR_MINUTES / hour_wall_min;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let fig = serde_json::json!({
        "bench": "corpus.minutes_per_wall_minute", "value": value, "unit": "x real time",
        "stat": "minutes of motion per minute of wall time, for 60 min over 9 rooms at the measured rates",
        "target": TARGET_X, "met": value >= TARGET_X,
        "detail": {
            "measured_motion_min": motion_min, "measured_rooms": r.rooms.len(),
            "rooms_s": r.rooms_s, "room_s_each": room_s,
            "record_s": r.record_s, "record_x_real_time": record_x,
            "postprocess_s": r.postprocess_s, "postprocess_x_real_time": postprocess_x,
            "hour_9_rooms_wall_min": hour_wall_min,
            "jobs": std::thread::available_parallelism().map_or(1, |n| n.get()),
            "load_average": load.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
            "note": "recording: the daemon on the simulated actor, unpaced, one take at a time; post-processing: the SMPL-X fit and the store writer with --jobs = cores",
        },
        "machine": machine,
    });
    println!("{fig}");
    Ok(())
}
