//! VR-to-VICON calibration on synthetic pairs with a known stage→VICON transform `X` and a
//! known headset↔rigid-body offset `Y`: 1 mm position noise (and 0.1° rotation noise) on both
//! systems and 5% gross outliers in the VICON poses; both transforms must come back within
//! 2 mm and 0.2°. The generator here is independent of the estimator (it only composes poses).

use lingo_capture::calibrate::{
    CalibrationConfig, CalibrationError, Calibrator, CalibratorConfig, EstimatePoses, PosePair,
    calibrate, estimate_event, estimate_of,
};
use lingo_schemas::{EventKind, SessionEvent};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

struct Rng(u64);

impl Rng {
    fn u(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.u()
    }
    fn gauss(&mut self) -> f64 {
        (-2.0 * self.u().ln()).sqrt() * (std::f64::consts::TAU * self.u()).cos()
    }
    fn gauss3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(self.gauss() * s, self.gauss() * s, self.gauss() * s)
    }
}

/// Stage (Y up, m) to VICON (Z up): a Y-up→Z-up axis swap, a yaw of 37° and an offset.
fn true_x() -> Isometry3<f64> {
    let y_up_to_z_up =
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 37f64.to_radians());
    Isometry3::from_parts(Translation3::new(1.234, -0.567, 0.089), yaw * y_up_to_z_up)
}

/// The rigid body 12 cm above and 3 cm behind the headset's eye point, tilted a little.
fn true_y() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.01, 0.12, 0.03),
        UnitQuaternion::from_euler_angles(0.1, -0.25, 0.05),
    )
}

fn head_pose(rng: &mut Rng) -> Isometry3<f64> {
    let yaw = rng.range(-180.0, 180.0).to_radians();
    let pitch = rng.range(-45.0, 45.0).to_radians();
    let roll = rng.range(-20.0, 20.0).to_radians();
    let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(
        Translation3::new(rng.range(-1.5, 1.5), rng.range(1.0, 1.8), rng.range(-1.5, 1.5)),
        q,
    )
}

fn noisy(p: &Isometry3<f64>, rng: &mut Rng, pos_sigma: f64, rot_sigma_deg: f64) -> Isometry3<f64> {
    let dq = UnitQuaternion::from_scaled_axis(rng.gauss3(rot_sigma_deg.to_radians()));
    Isometry3::from_parts(
        Translation3::from(p.translation.vector + rng.gauss3(pos_sigma)),
        p.rotation * dq,
    )
}

/// `n` pairs, every 20th (5%) a gross outlier in the VICON pose; returns them and the count.
fn pairs(n: usize, seed: u64) -> (Vec<PosePair>, usize) {
    let mut rng = Rng(seed);
    let (x, y) = (true_x(), true_y());
    let mut out = Vec::new();
    let mut outliers = 0;
    for i in 0..n {
        let a = head_pose(&mut rng);
        let mut b = x * a * y;
        if i % 20 == 7 {
            // A swapped or mislabeled marker: 5-30 cm and 5-30° off.
            let dir = rng.gauss3(1.0).normalize();
            let axis = rng.gauss3(1.0).normalize();
            b = Isometry3::from_parts(
                Translation3::from(b.translation.vector + dir * rng.range(0.05, 0.3)),
                UnitQuaternion::from_scaled_axis(axis * rng.range(5.0, 30.0).to_radians())
                    * b.rotation,
            );
            outliers += 1;
        }
        out.push(PosePair {
            host_ns: i as i64 * 50_000_000,
            headset: noisy(&a, &mut rng, 0.001, 0.1),
            body: noisy(&b, &mut rng, 0.001, 0.1),
        });
    }
    (out, outliers)
}

fn errors(est: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let dt = (est.translation.vector - truth.translation.vector).norm();
    let da = (est.rotation.inverse() * truth.rotation).angle().to_degrees();
    (dt, da)
}

#[test]
fn recovers_both_transforms_within_2mm_and_0_2deg_despite_outliers() {
    for seed in [1u64, 2, 3] {
        let (pairs, outliers) = pairs(600, seed);
        let est = calibrate(&pairs, &CalibrationConfig::default()).expect("estimate");
        let (xt, xa) = errors(&est.stage_to_vicon(), &true_x());
        let (yt, ya) = errors(&est.body_in_headset(), &true_y());
        eprintln!(
            "seed {seed}: X {:.3} mm {:.4}°, Y {:.3} mm {:.4}°, inliers {}/{} ({} outliers), \
             rms {:.3} mm {:.3}°",
            xt * 1e3,
            xa,
            yt * 1e3,
            ya,
            est.inliers,
            est.pairs,
            outliers,
            est.rms_position_m * 1e3,
            est.rms_angle_deg
        );
        assert!(xt < 0.002 && xa < 0.2, "stage→VICON off by {:.3} mm, {:.4}°", xt * 1e3, xa);
        assert!(yt < 0.002 && ya < 0.2, "headset↔body off by {:.3} mm, {:.4}°", yt * 1e3, ya);
        // Every gross outlier is rejected, and most good pairs are kept.
        assert!(est.inliers <= pairs.len() - outliers, "outliers kept: {}", est.inliers);
        assert!(est.inliers * 10 >= pairs.len() * 9, "too many rejected: {}", est.inliers);
        // The residual reflects the noise (1 mm per axis on two systems), not the outliers.
        assert!(est.rms_position_m > 0.001 && est.rms_position_m < 0.004, "{est:?}");
        // The manifest record carries the world transform and its residual.
        let m = est.to_manifest(42);
        assert_eq!(m.scale, 1.0);
        assert_eq!(m.translation_m, est.stage_to_vicon_translation_m);
    }
}

#[test]
fn noiseless_pairs_are_recovered_exactly() {
    let mut rng = Rng(9);
    let (x, y) = (true_x(), true_y());
    let pairs: Vec<PosePair> = (0..50)
        .map(|i| {
            let a = head_pose(&mut rng);
            PosePair { host_ns: i, headset: a, body: x * a * y }
        })
        .collect();
    let est = calibrate(&pairs, &CalibrationConfig::default()).expect("estimate");
    let (xt, xa) = errors(&est.stage_to_vicon(), &x);
    let (yt, ya) = errors(&est.body_in_headset(), &y);
    assert!(xt < 1e-9 && xa < 1e-6 && yt < 1e-9 && ya < 1e-6, "{xt} {xa} {yt} {ya}");
    assert_eq!(est.inliers, 50);
}

#[test]
fn yaw_only_motion_is_reported_as_degenerate() {
    let mut rng = Rng(5);
    let (x, y) = (true_x(), true_y());
    let pairs: Vec<PosePair> = (0..100)
        .map(|i| {
            let a = Isometry3::from_parts(
                Translation3::new(rng.range(-1.0, 1.0), 1.6, rng.range(-1.0, 1.0)),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.range(-3.0, 3.0)),
            );
            PosePair { host_ns: i, headset: a, body: x * a * y }
        })
        .collect();
    match calibrate(&pairs, &CalibrationConfig::default()) {
        Err(CalibrationError::Degenerate(why)) => assert!(why.contains("one direction"), "{why}"),
        other => panic!("expected a degenerate-motion error, got {other:?}"),
    }
}

#[test]
fn too_few_pairs_is_an_error_not_a_guess() {
    let (pairs, _) = pairs(10, 4);
    assert!(matches!(
        calibrate(&pairs, &CalibrationConfig::default()),
        Err(CalibrationError::TooFewPairs { needed: 20, got: 10 })
    ));
}

#[test]
fn calibrator_re_estimates_over_a_take_and_events_round_trip() {
    let (pairs, _) = pairs(900, 11);
    let mut cal = Calibrator::new(CalibratorConfig {
        every_pairs: 200,
        window_pairs: 500,
        ..CalibratorConfig::default()
    });
    let mut estimates = Vec::new();
    for p in pairs {
        if let Some(r) = cal.push(p) {
            estimates.push(r.expect("estimate"));
        }
    }
    // 900 pairs 50 ms apart, one estimate per 200 new pairs.
    assert_eq!(estimates.len(), 4);
    assert!(estimates.iter().all(|e| e.pairs <= 500));
    assert!(estimates.windows(2).all(|w| w[0].host_ns < w[1].host_ns));
    for e in &estimates {
        let (xt, xa) = errors(&e.stage_to_vicon(), &true_x());
        assert!(xt < 0.002 && xa < 0.2, "window estimate off: {xt} m {xa}°");
        // the typed event through the events table's Arrow encoding, and a schema 1.0 take's
        // `calibration {json}` note: both give the estimate back
        let event = SessionEvent {
            id: 1,
            host_ns: 0,
            origin: "calibration".into(),
            kind: estimate_event(e),
        };
        let batch = lingo_schemas::event::to_record_batch(std::slice::from_ref(&event)).unwrap();
        let decoded = lingo_schemas::event::from_record_batch(&batch).unwrap();
        assert_eq!(decoded[0].kind.name(), "calibration_estimated");
        let old_note =
            EventKind::Note { text: format!("calibration {}", serde_json::to_string(e).unwrap()) };
        for back in [estimate_of(&decoded[0].kind), estimate_of(&old_note)] {
            // JSON keeps the numbers to within an ulp (serde_json's float parsing).
            let back = back.expect("parses back");
            assert_eq!((back.inliers, back.pairs, back.host_ns), (e.inliers, e.pairs, e.host_ns));
            let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12);
            assert!(close(&back.stage_to_vicon_rotation_xyzw, &e.stage_to_vicon_rotation_xyzw));
            assert!(close(&back.stage_to_vicon_translation_m, &e.stage_to_vicon_translation_m));
            assert!(close(&back.body_in_headset_rotation_xyzw, &e.body_in_headset_rotation_xyzw));
            assert!(close(&back.body_in_headset_translation_m, &e.body_in_headset_translation_m));
        }
        assert_eq!(estimate_of(&EventKind::Note { text: "calibration".into() }), None);
    }
    assert_eq!(cal.len(), 500);
}
