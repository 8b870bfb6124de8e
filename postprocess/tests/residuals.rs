//! Issue 20 item 4: the take's report carries a per-marker residual summary and flags a
//! marker fitted far worse than the others. The real Vicon capture `ThomasFechten.csm` goes
//! through the pipeline (take folder, clean-up, resampling, calibration and fit with the
//! built-in body) as it is, and with its right upper-arm marker carried by the forearm instead
//! (a marker on another segment than the layout says, as with a wrong layout). As captured
//! only markers loose in the data are flagged (STRN); with the change, exactly that marker
//! more. A marker moved rigidly on its own segment is not a bad fit: calibration takes it
//! into its offset (40 mm on LFHD left its median at 3.6 mm), so it is not tested for.
//! Then the rule and the summary on hand-made numbers.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod fit_support;

use std::path::Path;

use lingo_body::MarkerLayout;
use lingo_postprocess::fit::residuals::{MarkerResidual, OutlierRule, marker_residuals};
use lingo_postprocess::pipeline::{
    MarkerFitter, Pipeline, Settings, Shard, TakeReport, TakeStatus,
};
use lingo_schemas::{LabeledMarker, ViconFrame};

use common::{RATE, to_vicon_mm};

const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

/// The marker put on the wrong segment, and the three forearm markers that carry it.
const MOVED: &str = "RUPA";
const FOREARM: [&str; 3] = ["RWRA", "RWRB", "RFRM"];

type Frames = Vec<Vec<Option<[f64; 3]>>>;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    a.map(|c| c / n)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// The forearm's frame in one frame (origin, axes), from its three markers when all are seen.
fn forearm(f: &[Option<[f64; 3]>], idx: [usize; 3]) -> Option<([f64; 3], [[f64; 3]; 3])> {
    let [a, b, c] = [f[idx[0]]?, f[idx[1]]?, f[idx[2]]?];
    let x = unit(sub(b, a));
    let z = unit(cross(x, sub(c, a)));
    Some((a, [x, cross(z, x), z]))
}

/// `frames` with [`MOVED`] (an upper-arm marker) carried by the forearm instead: fixed in the
/// forearm's frame where it was at the first frame, as if the suit had it on the forearm and
/// the layout on the upper arm. As the elbow bends it leaves the upper arm, which no marker
/// offset of the upper arm can explain.
fn with_marker_on_forearm(names: &[String], frames: &Frames) -> Frames {
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    let (idx, moved) = (FOREARM.map(at), at(MOVED));
    let local: [f64; 3] = frames
        .iter()
        .find_map(|f| {
            let (o, r) = forearm(f, idx)?;
            let d = sub(f[moved]?, o);
            Some(r.map(|axis| dot(axis, d)))
        })
        .expect("a frame that sees the forearm and the marker");
    let mut out = frames.clone();
    for (f, o) in frames.iter().zip(&mut out) {
        // where the forearm is not seen the marker is not either
        o[moved] = f[moved].and(forearm(f, idx)).map(|(origin, r)| {
            [0, 1, 2].map(|k| origin[k] + (0..3).map(|j| r[j][k] * local[j]).sum::<f64>())
        });
    }
    out
}

/// Writes `frames` (canonical world, metres) as a VICON take at the capture's 120 Hz.
fn write_take(root: &Path, id: &str, names: &[String], frames: &Frames) {
    let vicon: Vec<ViconFrame> = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let markers = names
                .iter()
                .zip(f)
                .map(|(n, p)| LabeledMarker {
                    name: format!("Thomas:{n}"),
                    xyz: p.map_or([0.0; 3], to_vicon_mm),
                    occluded: p.is_none(),
                })
                .collect();
            common::vicon_frame(1 + k as u32, common::host_ns(k as f64 / RATE), "Thomas", markers)
        })
        .collect();
    common::write_frames_take(root, id, &MarkerLayout::builtin().name, &vicon);
}

/// Both takes through the pipeline with the real fitter; their reports, unchanged first.
fn process(names: &[String], frames: &Frames) -> Vec<TakeReport> {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    write_take(&takes, "a-as-captured", names, frames);
    write_take(&takes, "b-moved", names, &with_marker_on_forearm(names, frames));
    let layout = MarkerLayout::builtin().clone();
    let fitter = MarkerFitter::new(None, layout.clone(), Default::default()).unwrap();
    let settings = Settings { mirror: false, ..Settings::default() };
    let p = Pipeline::new(&dir.path().join("store"), settings, &fitter, layout);
    let report = p.run(&takes, Shard::ALL, 2, false).unwrap();
    for t in &report.takes {
        assert_eq!(t.status, TakeStatus::Processed, "{}", report.table());
        let table: Vec<String> = t
            .marker_residuals
            .iter()
            .map(|m| format!("{} {:.1}/{:.1}", m.marker, m.median_mm.unwrap(), m.p95_mm.unwrap()))
            .collect();
        println!("{}: median/p95 mm: {}", t.take_id, table.join(", "));
    }
    report.takes
}

#[test]
fn a_marker_on_the_wrong_segment_is_flagged_and_as_captured_only_a_loose_one() {
    if lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS).is_none() {
        return;
    }
    let csm = fit_support::read_csm(Path::new(CSM)).expect("read CSM");
    assert_eq!(csm.names, MarkerLayout::builtin().names(), "the CSM marker order is the layout's");
    let reports = process(&csm.names, &csm.frames);
    let (plain, moved) = (&reports[0], &reports[1]);
    assert_eq!(plain.take_id, "a-as-captured");

    for t in [plain, moved] {
        assert_eq!(t.marker_residuals.len(), csm.names.len());
        for m in &t.marker_residuals {
            // every marker is seen on nearly every store frame of this capture
            assert!(m.frames * 10 >= t.frames * 9, "{}: {} of {}", m.marker, m.frames, t.frames);
            let (med, p95, rms) = (m.median_mm.unwrap(), m.p95_mm.unwrap(), m.rms_mm.unwrap());
            assert!(med <= p95 && med.is_finite() && rms.is_finite(), "{m:?}");
        }
    }
    // As captured, only markers that are loose in the data themselves may be flagged: their
    // distance to their nearest neighbour varies by over 30 mm over the take (STRN in this
    // capture fits at a median near 47 mm; rigidly attached markers vary by under 20 mm).
    let flagged_plain: Vec<&str> =
        plain.residual_outliers.iter().map(|o| o.marker.as_str()).collect();
    println!("flagged as captured: {flagged_plain:?}");
    for name in &flagged_plain {
        let i = csm.names.iter().position(|n| n == name).unwrap();
        let spread = fit_support::neighbour_spread(&csm.frames, i);
        assert!(spread > 0.03, "{name} is flagged but not loose in the data ({spread} m)");
    }
    let i = csm.names.iter().position(|n| n == MOVED).unwrap();
    assert!(fit_support::neighbour_spread(&csm.frames, i) < 0.02, "{MOVED} is loose in the data");

    // with the marker on the wrong segment: exactly that marker more
    let flagged: Vec<&str> = moved
        .residual_outliers
        .iter()
        .map(|o| o.marker.as_str())
        .filter(|m| !flagged_plain.contains(m))
        .collect();
    assert_eq!(flagged, [MOVED], "{:?}", moved.residual_outliers);
    assert!(flagged_plain.iter().all(|m| moved.residual_outliers.iter().any(|o| o.marker == *m)));
    let o = moved.residual_outliers.iter().find(|o| o.marker == MOVED).unwrap();
    let before = plain.marker_residuals.iter().find(|m| m.marker == MOVED).unwrap();
    println!(
        "{MOVED}: median {:.1} mm as captured, {:.1} mm moved (typical {:.1}, threshold {:.1})",
        before.median_mm.unwrap(),
        o.median_mm,
        o.typical_mm,
        o.threshold_mm
    );
    assert!(o.median_mm > o.threshold_mm && o.threshold_mm >= 15.0);
    // the warning is in the report's warnings too, naming the marker and the cause
    assert!(
        moved.warnings.iter().any(|w| w.contains(MOVED) && w.contains("misplaced marker")),
        "{:?}",
        moved.warnings
    );
}

// The rule and the summary on hand-made numbers.

fn summary(medians: &[f64]) -> Vec<MarkerResidual> {
    medians
        .iter()
        .enumerate()
        .map(|(i, &m)| MarkerResidual {
            marker: format!("M{i}"),
            frames: 10,
            median_mm: Some(m),
            p95_mm: Some(m * 2.0),
            rms_mm: Some(m),
        })
        .collect()
}

#[test]
fn the_rule_flags_only_the_marker_far_above_the_others() {
    // typical 5 (median of 4,5,5,6,40 = 5), MAD = median(1,0,0,1,35) = 1:
    // threshold max(15, 10, 15) = 15; only the 40 mm marker is above it
    let out = OutlierRule::default().outliers(&summary(&[4.0, 5.0, 40.0, 5.0, 6.0]));
    assert_eq!(out.len(), 1, "{out:?}");
    assert_eq!(out[0].marker, "M2");
    assert_eq!((out[0].median_mm, out[0].typical_mm, out[0].threshold_mm), (40.0, 5.0, 15.0));
    assert!(out[0].message().contains("M2") && out[0].message().contains("misplaced"));
}

#[test]
fn the_floor_keeps_good_fits_unflagged_and_the_spread_widens_the_threshold() {
    // all good: 14 mm is 7x the typical 2 mm but under the 15 mm floor
    assert!(OutlierRule::default().outliers(&summary(&[2.0, 2.0, 2.0, 14.0])).is_empty());
    // typical 20 = median(10,15,20,25,70), MAD = median(10,5,0,5,50) = 5:
    // threshold max(60, 20 + 25, 15) = 60, so 70 is flagged and 25 is not
    let out = OutlierRule::default().outliers(&summary(&[10.0, 15.0, 25.0, 70.0, 20.0]));
    assert_eq!(out.len(), 1, "{out:?}");
    assert_eq!((out[0].marker.as_str(), out[0].threshold_mm), ("M3", 60.0));
    // a wide spread: typical 10, MAD 8 (medians 2,2,10,18,18): 10 + 40 = 50 beats 3 x 10
    let (t, _) = OutlierRule::default().threshold_mm(&[2.0, 2.0, 10.0, 18.0, 18.0]).unwrap();
    assert_eq!(t, 50.0);
    assert!(OutlierRule::default().outliers(&[]).is_empty());
}

#[test]
fn the_summary_has_the_median_p95_and_rms_of_each_marker() {
    let names = vec!["A".to_string(), "B".to_string()];
    // A: 1..=21 mm over 21 frames; B seen only in the first frame
    let rows: Vec<Vec<Option<f64>>> =
        (1..=21).map(|k| vec![Some(k as f64 / 1000.0), (k == 1).then_some(0.002)]).collect();
    let s = marker_residuals(&names, rows.iter().map(Vec::as_slice));
    assert_eq!(s[0].frames, 21);
    assert!((s[0].median_mm.unwrap() - 11.0).abs() < 1e-9);
    assert!((s[0].p95_mm.unwrap() - 20.0).abs() < 1e-9);
    let rms = ((1..=21).map(|k| (k * k) as f64).sum::<f64>() / 21.0).sqrt();
    assert!((s[0].rms_mm.unwrap() - rms).abs() < 1e-9);
    assert_eq!((s[1].frames, s[1].median_mm), (1, Some(2.0)));
    // a frame without per-marker residuals is skipped, a never-seen marker has none
    let s = marker_residuals(&names, [&[][..], &[Some(0.001), None][..]]);
    assert_eq!((s[0].frames, s[1].frames, s[1].median_mm), (1, 0, None));
}
