//! Issue 18 item 7: the VR-to-VICON calibration reaches the data. The simulated actor is
//! recorded by `lingo capture serve` in a lab whose VICON world is tilted by 30° about its x
//! axis (as if its origin had been set on a slope): the live calibration must find the tilt,
//! the recorder must write it into take.json, and `lingo postprocess` must use it, so that the
//! fitted body stands upright in the stage. The same take without the calibration is fitted
//! with the fixed axis turn and comes out leaning by the tilt; `lingo capture calibrate
//! --write` puts an offline estimate back and makes it upright again.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::{Path, PathBuf};

use common::{lingo_ok, recorded_take};
use lingo_postprocess::reader::Store;
use lingo_schemas::TakeManifest;

/// The VICON world's tilt the actor is recorded in, degrees.
const TILT_DEG: f64 = 30.0;

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Records 12 s of the simulated actor in real time (the live pairing works on the sources'
/// own capture times) with the VICON world tilted; returns the take directory.
fn record_tilted(root: &Path) -> PathBuf {
    let takes = root.join("takes");
    let config = serde_json::json!({
        "bind": "127.0.0.1:0",
        "takes_dir": s(&takes),
        "markers": "sim:living_room",
        "headset": "sim",
        "replay_speed": "1",
        "synthetic_seconds": 12.0,
        "auto_take": "tilted",
        "exit_when_sources_end": true,
        "sim": { "look_around_deg": 20.0, "captured_gait": false, "vicon_tilt_deg": TILT_DEG },
    });
    let file = root.join("serve.json");
    std::fs::write(&file, config.to_string()).unwrap();
    recorded_take(&lingo_ok(&["capture", "serve", "--config", &s(&file)]))
}

/// The rotation angle between two x y z w quaternions, degrees.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    2.0 * dot.abs().min(1.0).acos().to_degrees()
}

/// The stage → VICON rotation the sim used: the tilt after the +90° turn about x, both about
/// x, so together a (90° + tilt) turn about x.
fn true_rotation() -> [f64; 4] {
    let h = (90.0 + TILT_DEG).to_radians() / 2.0;
    [h.sin(), 0.0, 0.0, h.cos()]
}

/// Post-processes the takes under `takes` into `store` and returns the mean angle, degrees,
/// between the fitted pelvis-to-head direction and the stage's +Y over all frames.
fn mean_lean_deg(takes: &Path, store: &Path) -> f64 {
    lingo_ok(&["postprocess", "--takes", &s(takes), "--out", &s(store)]);
    let store = Store::open(store).unwrap();
    let mut angles = Vec::new();
    for take in &store.manifest().takes {
        for f in store.take_frames(&take.take_id, false).unwrap().iter() {
            let (pelvis, head) = (f.joints[0], f.joints[15]);
            let up = [0, 1, 2].map(|c| f64::from(head[c] - pelvis[c]));
            let norm = up.iter().map(|c| c * c).sum::<f64>().sqrt();
            angles.push((up[1] / norm).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    assert!(!angles.is_empty(), "the store holds no frames");
    angles.iter().sum::<f64>() / angles.len() as f64
}

/// A copy of `take` under `root/NAME/` whose take.json has no calibration.
fn without_calibration(take: &Path, root: &Path, name: &str) -> PathBuf {
    let takes = root.join(name);
    let copy = takes.join(take.file_name().unwrap());
    std::fs::create_dir_all(&copy).unwrap();
    for entry in std::fs::read_dir(take).unwrap().flatten() {
        if entry.path().is_file() {
            std::fs::copy(entry.path(), copy.join(entry.file_name())).unwrap();
        }
    }
    let mut m = TakeManifest::load(&copy.join("take.json")).unwrap();
    m.calibration = None;
    m.save(&copy.join("take.json")).unwrap();
    copy
}

#[test]
fn a_tilted_vicon_world_is_fitted_upright_only_with_the_calibration() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let take = record_tilted(root);

    // the live estimate is in the manifest, and it is the tilted turn
    let m = TakeManifest::load(&take.join("take.json")).unwrap();
    let cal = m.calibration.clone().expect("take.json has the live calibration");
    let off = angle_between(cal.rotation_xyzw, true_rotation());
    assert!(off < 0.5, "live calibration off the true rotation by {off:.3}°: {cal:?}");

    let with = mean_lean_deg(take.parent().unwrap(), &root.join("store-with"));
    let bare = without_calibration(&take, root, "takes-bare");
    let without = mean_lean_deg(bare.parent().unwrap(), &root.join("store-without"));
    eprintln!("mean lean: {with:.1}° with the calibration, {without:.1}° with the fixed turn");
    assert!(with < 12.0, "with the calibration the body leans {with:.1}°");
    assert!(without > with + 0.6 * TILT_DEG, "without it the body leans only {without:.1}°");

    // the offline estimate, written into the bare copy, makes it upright again
    let out = lingo_ok(&["capture", "calibrate", &s(&bare), "--write"]);
    assert!(out.contains("final:"), "{out}");
    let written = TakeManifest::load(&bare.join("take.json")).unwrap();
    let offline = written.calibration.expect("--write stored the calibration");
    assert!(angle_between(offline.rotation_xyzw, true_rotation()) < 0.5, "{offline:?}");
    assert_eq!(written.segments, m.segments, "--write changed more than the calibration");
    let after = mean_lean_deg(bare.parent().unwrap(), &root.join("store-offline"));
    assert!((after - with).abs() < 2.0, "offline calibration: {after:.1}° against {with:.1}°");
}

#[test]
fn writing_a_calibration_into_a_take_without_a_stop_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    let take = common::fixture_take();
    let copy = without_calibration(&take, tmp.path(), "takes");
    let mut m = TakeManifest::load(&copy.join("take.json")).unwrap();
    m.stop_unix_ns = None;
    m.save(&copy.join("take.json")).unwrap();
    let out = common::lingo(&["capture", "calibrate", &s(&copy), "--write"]);
    assert!(!out.status.success(), "a take with no stop was written without --force");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no stop time") && err.contains("--force"), "{err}");
    assert!(TakeManifest::load(&copy.join("take.json")).unwrap().calibration.is_none());
}
