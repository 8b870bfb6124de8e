//! The C3D reports of issue 18, each read through the importer's table (what a take gets):
//! Nexus-style zero-dimension parameters and a byte-typed FORCE_PLATFORM:USED were refused,
//! residual 247 was read as -9 (every point occluded) and validate said ok for such a take,
//! Y-up / metre / negative-axis files came in lying down or 1000 times too small, and
//! `Subject:Marker` labels kept their prefix.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod c3d_common;

use lingo_capture::clock::HostClock;
use lingo_capture::recorder::Recorder;
use lingo_capture::recorder::bench::{bench_manifest, synthetic_frame};
use lingo_capture::source::c3d::load_c3d;
use lingo_capture::validate::validate_take;

use c3d_common::{c3d, motion_mm, without_reference};

#[test]
fn nexus_zero_dimension_parameters_are_read() {
    let Some((dir, _)) = without_reference() else { return };
    let t = load_c3d(&c3d(dir.path(), "nexus_empty_params")).unwrap();
    assert_eq!(t.marker_names, ["M000", "M001"]);
    assert_eq!(t.frames(), 4);
}

#[test]
fn a_byte_typed_force_platform_used_is_read() {
    let Some((dir, _)) = without_reference() else { return };
    let t = load_c3d(&c3d(dir.path(), "byte_force_platform_used")).unwrap();
    assert_eq!(t.frames(), 4);
}

#[test]
fn residual_247_is_a_visible_point() {
    let Some((dir, _)) = without_reference() else { return };
    for case in ["residual_247_float", "residual_247_int"] {
        let t = load_c3d(&c3d(dir.path(), case)).unwrap();
        let visible = t.positions.iter().filter(|p| p.is_some()).count();
        assert_eq!(visible, t.positions.len(), "{case}: every point has residual 247");
    }
}

/// `got` (VICON mm) against the script's motion mapped by `map` from file millimetres.
fn assert_mapped(
    case: &str,
    got: &[Option<[f64; 3]>],
    n: usize,
    map: impl Fn([f64; 3]) -> [f64; 3],
) {
    for (k, p) in got.iter().enumerate() {
        let want = map(motion_mm(k / n, k % n));
        let p = p.unwrap_or_else(|| panic!("{case}: cell {k} occluded"));
        for a in 0..3 {
            assert!((p[a] - want[a]).abs() < 1e-3, "{case}: cell {k}: {p:?} vs {want:?}");
        }
    }
}

#[test]
fn y_up_metres_and_negative_axes_come_in_upright_in_millimetres() {
    let Some((dir, _)) = without_reference() else { return };
    // Y up (X_SCREEN +X, Y_SCREEN +Y), metres: VICON (x, -z, y), a proper rotation.
    let t = load_c3d(&c3d(dir.path(), "metres_y_up")).unwrap();
    assert_eq!(t.units, "mm");
    assert_mapped("metres_y_up", &t.positions, 2, |[x, y, z]| [x, -z, y]);
    // -Z up, -X right, centimetres: VICON (-x, y, -z).
    let t = load_c3d(&c3d(dir.path(), "cm_negative_z")).unwrap();
    assert_mapped("cm_negative_z", &t.positions, 2, |[x, y, z]| [-x, y, -z]);
}

#[test]
fn subject_prefixes_name_the_subject() {
    let Some((dir, _)) = without_reference() else { return };
    let t = load_c3d(&c3d(dir.path(), "subject_prefix")).unwrap();
    // Ann holds three labels, Bob one: Ann is the subject, Bob's label stays whole.
    assert_eq!(t.subject, "Ann");
    assert_eq!(t.marker_names, ["LASI", "RASI", "C7", "Bob:LASI"]);
}

#[test]
fn validate_refuses_a_take_with_no_visible_marker() {
    let dir = tempfile::tempdir().unwrap();
    let take = dir.path().join("blind");
    let clock = HostClock::new();
    let manifest = bench_manifest("blind", 100.0, 90.0, &clock);
    let (recorder, handle) = Recorder::start(&take, manifest, Default::default(), clock).unwrap();
    for n in 1..=20u32 {
        let mut f = synthetic_frame(n, 100.0, 5, i64::from(n) * 10_000_000);
        for m in f.subjects.iter_mut().flat_map(|s| &mut s.markers) {
            m.occluded = true;
            m.xyz = [0.0; 3];
        }
        f.unlabeled_markers.clear();
        handle.record_vicon(f).unwrap();
    }
    drop(handle);
    recorder.stop(1).unwrap();
    let report = validate_take(&take).unwrap();
    assert_eq!(report.streams[0].rows, 20);
    assert!(!report.ok, "a take where every marker is occluded must not validate: {report:?}");
}
