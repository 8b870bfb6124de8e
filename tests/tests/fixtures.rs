//! The committed fixture take is a real recording in today's take format: its manifest and
//! every segment's Arrow schema match what the recorder writes now (otherwise: "re-record
//! with scripts/record-fixtures"), it decodes whole, `lingo capture validate` passes it, and
//! it stays small (under 2.5 MB) while holding instructions to learn from.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::Path;

use arrow_ipc::reader::StreamReader;
use lingo_capture::take::{Stream, TakeReader};
use lingo_schemas::{
    HeadsetSample, Record, SCHEMA_VERSION, SessionEvent, TakeManifest, ViconFrame,
};

const RERECORD: &str = "re-record with scripts/record-fixtures";

/// Why the fixture no longer matches today's take format, if it does not.
fn format_mismatch(take: &Path) -> Option<String> {
    let manifest = match TakeManifest::load(&take.join("take.json")) {
        Ok(m) => m,
        Err(e) => return Some(format!("take.json does not load: {e}")),
    };
    if manifest.schema_version != SCHEMA_VERSION {
        return Some(format!(
            "take.json has schema {} but the recorder writes {SCHEMA_VERSION}",
            manifest.schema_version
        ));
    }
    let reader = match TakeReader::open(take) {
        Ok(r) => r,
        Err(e) => return Some(format!("the take does not open: {e}")),
    };
    for segment in reader.segments() {
        let expected = match segment.stream {
            Stream::Markers => ViconFrame::schema(),
            Stream::Headset => HeadsetSample::schema(),
            Stream::Events => SessionEvent::schema(),
        };
        let file = match std::fs::File::open(&segment.path) {
            Ok(f) => f,
            Err(e) => return Some(format!("{}: {e}", segment.path.display())),
        };
        let found = match StreamReader::try_new(std::io::BufReader::new(file), None) {
            Ok(r) => r.schema(),
            Err(e) => return Some(format!("{}: {e}", segment.path.display())),
        };
        if found.fields() != expected.fields() || found.metadata() != expected.metadata() {
            return Some(format!(
                "{} was written with another {} schema:\n  found    {:?}\n  expected {:?}",
                segment.path.display(),
                segment.stream.name(),
                found,
                expected
            ));
        }
    }
    let decoded = reader.vicon_frames().err().map(|e| e.to_string()).or_else(|| {
        reader
            .headset_samples()
            .err()
            .map(|e| e.to_string())
            .or_else(|| reader.events().err().map(|e| e.to_string()))
    });
    decoded.map(|e| format!("a stream does not decode: {e}"))
}

#[test]
fn the_fixture_take_is_in_todays_take_format() {
    let take = common::fixture_take();
    assert!(take.join("take.json").is_file(), "{} is missing: {RERECORD}", take.display());
    if let Some(why) = format_mismatch(&take) {
        panic!("the fixture take {} is out of date ({why}): {RERECORD}", take.display());
    }
}

#[test]
fn a_changed_schema_is_reported_with_the_rerecord_hint() {
    // The check above must be able to fail: a copy whose manifest claims another version,
    // and a copy whose markers segment holds the headset schema.
    let dir = tempfile::tempdir().unwrap();
    let copy = |name: &str| {
        let to = dir.path().join(name);
        std::fs::create_dir_all(&to).unwrap();
        for (rel, bytes) in common::files(&common::fixture_take()) {
            std::fs::write(to.join(rel), bytes).unwrap();
        }
        to
    };
    let old = copy("old-version");
    let mut m = common::json(&old.join("take.json"));
    m["schema_version"] = "1.99".into();
    std::fs::write(old.join("take.json"), m.to_string()).unwrap();
    let why = format_mismatch(&old).expect("another schema version is a mismatch");
    assert!(why.contains("1.99"), "{why}");

    let swapped = copy("swapped");
    std::fs::copy(swapped.join("headset-000.arrows"), swapped.join("markers-000.arrows")).unwrap();
    let why = format_mismatch(&swapped).expect("another segment schema is a mismatch");
    assert!(why.contains("markers-000.arrows"), "{why}");
}

#[test]
fn the_fixture_is_small_validates_and_holds_instructions() {
    let take = common::fixture_take();
    let bytes: usize = common::files(&take).iter().map(|(_, b)| b.len()).sum();
    // 2 MB until schema 1.2's six controller columns added about 120 kB of per-batch IPC
    // metadata to the headset segment.
    assert!(bytes < 2_500_000, "the fixture is {bytes} bytes, over 2.5 MB");
    let take_s = take.display().to_string();
    let out = common::lingo_ok(&["capture", "validate", "--json", &take_s]);
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["ok"], true, "{report:#}");
    let reader = TakeReader::open(&take).unwrap();
    let manifest = reader.manifest();
    assert_eq!(manifest.scene_id, "living_room");
    assert!(manifest.stop_unix_ns.is_some(), "the take was stopped cleanly");
    let frames = reader.vicon_frames().unwrap();
    let samples = reader.headset_samples().unwrap();
    // 8 s of the simulated actor: 120 Hz markers, 90 Hz headset (tests/fixtures/take-sim.toml).
    assert_eq!(frames.len(), 960);
    assert!((700..=730).contains(&samples.len()), "{} headset samples", samples.len());
    let advances = reader
        .events()
        .unwrap()
        .iter()
        .filter(|e| matches!(e.kind, lingo_schemas::EventKind::InstructionAdvanced(_)))
        .count();
    assert!(advances >= 2, "{advances} instructions advanced");
}
