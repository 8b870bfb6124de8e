//! The C3D reader against ezc3d, an independent reader: every fixture of
//! scripts/c3d-fixtures.py (Intel, DEC and MIPS; float and integer storage; zero-dimension,
//! empty and odd-typed parameters; residual bytes >= 128; 300 points through LABELS2; mm, cm
//! and m; Y-up and negative axes; events and analog data) and the real Vicon Nexus file read
//! the same: labels, rate, first frame and occlusion identical, positions within 0.001 mm.
//! One case is checked against what the script wrote rather than ezc3d's reading: 70,000
//! frames (the header full, the count in POINT:FRAMES and TRIAL), of which ezc3d 1.7.2 reads
//! only the header's 65,535.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod c3d_common;

use lingo_capture::c3d::{C3dFile, parse};

use c3d_common::{Reference, c3d, reference, with_reference};

/// Millimetres per unit of a POINT:UNITS value.
fn mm_per_unit(units: &str) -> f64 {
    match units {
        "m" => 1000.0,
        "cm" => 10.0,
        _ => 1.0,
    }
}

fn compare(case: &str, ours: &C3dFile, r: &Reference) {
    assert_eq!(ours.labels, r.labels, "{case}: labels");
    assert_eq!(ours.rate_hz, r.rate, "{case}: rate");
    assert_eq!(ours.first_frame, r.first_frame, "{case}: first frame");
    assert_eq!(ours.units, r.units, "{case}: units");
    assert_eq!(ours.frames(), r.points.len(), "{case}: frames");
    let screen = |n| ours.strings("POINT", n).first().cloned().unwrap_or_default();
    assert_eq!((screen("X_SCREEN"), screen("Y_SCREEN")), (r.x_screen.clone(), r.y_screen.clone()));
    let tolerance = 1e-3 / mm_per_unit(&r.units);
    let n = ours.labels.len();
    for (f, row) in r.points.iter().enumerate() {
        for (p, want) in row.iter().enumerate() {
            let got = ours.positions[f * n + p];
            match (got, want) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    let d = (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max);
                    assert!(d <= tolerance, "{case}: frame {f} point {p}: {a:?} vs ezc3d {b:?}");
                }
                _ => panic!("{case}: frame {f} point {p}: occlusion differs: {got:?} vs {want:?}"),
            }
        }
    }
    let contexts: Vec<_> = ours.events.iter().map(|e| e.context.clone()).collect();
    let labels: Vec<_> = ours.events.iter().map(|e| e.label.clone()).collect();
    assert_eq!(contexts, r.event_contexts, "{case}: event contexts");
    assert_eq!(labels, r.event_labels, "{case}: event labels");
    assert_eq!(ours.events.len(), r.event_times.len(), "{case}: events");
    for (e, t) in ours.events.iter().zip(&r.event_times) {
        assert!((e.time_s - t).abs() < 1e-9, "{case}: event time {} vs {t}", e.time_s);
    }
}

#[test]
fn every_fixture_reads_as_ezc3d_reads_it() {
    let real = c3d_common::real_file();
    let Some((dir, cases)) = with_reference(real.as_deref()) else { return };
    // Every case the issue lists is there (a script that silently skipped one would pass).
    for need in [
        "intel_float",
        "dec_float",
        "mips_float",
        "intel_int",
        "dec_int",
        "mips_int",
        "residual_247_float",
        "residual_247_int",
        "nexus_empty_params",
        "byte_force_platform_used",
        "odd_types",
        "points_300",
        "metres_y_up",
        "cm_negative_z",
        "analog_events",
        "analog_events_dec",
        "frames_70000",
        "ezc3d_basic",
        "ezc3d_points_300",
    ] {
        assert!(cases.iter().any(|c| c == need), "case {need} missing from {cases:?}");
    }
    for case in &cases {
        let r = reference(dir.path(), case);
        let bytes = std::fs::read(&r.file).unwrap();
        let ours = parse(&bytes, &r.file).unwrap_or_else(|e| panic!("{case}: {e}"));
        compare(case, &ours, &r);
    }
    if real.is_some() {
        let r = reference(dir.path(), "real_0");
        assert_eq!(r.labels.len(), 42, "the real Vicon file's 42 points");
        let occluded = r.points.iter().flatten().filter(|p| p.is_none()).count();
        assert!(occluded > 0 && occluded < r.points.len() * 42, "{occluded} occluded");
    }
}

#[test]
fn residuals_follow_the_standard() {
    let Some((dir, _)) = with_reference(None) else { return };
    // Fourth word 0x03F7: camera mask 3, residual byte 247, times |scale|.
    for (case, scale) in [("residual_247_float", 1.0), ("residual_247_int", 0.1)] {
        let path = c3d(dir.path(), case);
        let ours = parse(&std::fs::read(&path).unwrap(), case).unwrap();
        assert!(ours.positions.iter().all(Option::is_some), "{case}: every point is valid");
        for r in &ours.residuals {
            assert!((r - 247.0 * scale).abs() < 1e-4, "{case}: residual {r}");
        }
    }
}
