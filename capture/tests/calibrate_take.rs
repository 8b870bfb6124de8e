//! `pairs_from_take` + `calibrate` on a take recorded by the real recorder: a headset at 90 Hz
//! (stage, Y up, m) and a VICON rigid body "HMD" at 120 Hz (Z up, mm, 1 mm noise) related by
//! a known stage→VICON transform and headset↔body offset, with a tracking-loss stretch and
//! occluded frames that must be left out. Both transforms come back within 2 mm and 0.2°.

use std::time::Duration;

use lingo_capture::calibrate::{
    CalibrationConfig, EstimatePoses, PairsError, calibrate, pairs_from_take,
};
use lingo_capture::clock::HostClock;
use lingo_capture::recorder::bench::{bench_manifest, synthetic_frame};
use lingo_capture::recorder::{Recorder, RecorderConfig};
use lingo_capture::take::TakeReader;
use lingo_schemas::{HeadsetSample, LocationFlags, SegmentPose, SubjectFrame};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn true_x() -> Isometry3<f64> {
    let up = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -122f64.to_radians());
    Isometry3::from_parts(Translation3::new(-0.8, 2.1, 0.02), yaw * up)
}

fn true_y() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.11, 0.04),
        UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0),
    )
}

/// A smooth head motion: walking a loop while looking around (yaw, pitch and roll).
fn head(t: f64) -> Isometry3<f64> {
    let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 2.5 * (0.31 * t).sin())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.6 * (0.73 * t).sin())
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * (0.47 * t).cos());
    Isometry3::from_parts(
        Translation3::new(
            1.2 * (0.2 * t).cos(),
            1.6 + 0.1 * (0.9 * t).sin(),
            1.2 * (0.2 * t).sin(),
        ),
        q,
    )
}

/// Deterministic noise in [-1, 1] mm per axis (uniform, σ ≈ 0.58 mm; 1 mm at the extremes).
fn jitter(k: u64) -> [f64; 3] {
    let mut s = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    [next(), next(), next()]
}

#[test]
fn a_recorded_take_calibrates_within_2mm_and_0_2deg() {
    let dir = tempfile::tempdir().expect("temp dir");
    let take_dir = dir.path().join("take");
    let clock = HostClock::new();
    let cfg =
        RecorderConfig { flush_interval: Duration::from_millis(5), ..RecorderConfig::default() };
    let (recorder, handle) =
        Recorder::start(&take_dir, bench_manifest("cal", 120.0, 90.0, &clock), cfg, clock.clone())
            .expect("recorder");
    let (x, y) = (true_x(), true_y());
    let seconds = 40.0;
    // Headset at 90 Hz, tracking lost (valid, not tracked) between 10 s and 12 s.
    for k in 0..(seconds * 90.0) as i64 {
        let t = k as f64 / 90.0;
        let a = head(t);
        let (p, q) = (a.translation.vector, a.rotation);
        let tracked = !(10.0..12.0).contains(&t);
        let host = (t * 1e9) as i64;
        let s = HeadsetSample {
            xr_time_ns: 5_000_000_000 + host,
            host_receive_ns: host + 2_000_000,
            est_capture_ns: host,
            position: [p.x as f32, p.y as f32, p.z as f32],
            orientation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
            flags: LocationFlags::from_bits(if tracked { 0xF } else { 0x3 }),
            space: "view".into(),
            left_grip: None,
            right_grip: None,
        };
        while handle.record_headset(s.clone()).is_err() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    // VICON at 120 Hz: the body pose in mm, occluded every 50th frame (then a wrong pose).
    for n in 0..(seconds * 120.0) as u32 {
        let t = f64::from(n) / 120.0;
        let b = x * head(t) * y;
        let j = jitter(u64::from(n));
        let occluded = n % 50 == 3;
        let tr = if occluded {
            [0.0; 3]
        } else {
            [
                b.translation.x * 1e3 + j[0],
                b.translation.y * 1e3 + j[1],
                b.translation.z * 1e3 + j[2],
            ]
        };
        let host = (t * 1e9) as i64;
        let mut f = synthetic_frame(n, 120.0, 4, host + 3_000_000);
        f.est_capture_ns = host;
        f.subjects.push(SubjectFrame {
            name: "HMD".into(),
            markers: vec![],
            segments: vec![SegmentPose {
                name: "HMD".into(),
                translation: tr,
                rotation_xyzw: [b.rotation.i, b.rotation.j, b.rotation.k, b.rotation.w],
                occluded,
            }],
        });
        while handle.record_vicon(f.clone()).is_err() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    drop(handle);
    recorder.stop(0).expect("stop");

    let reader = TakeReader::open(&take_dir).expect("open take");
    let (pairs, segment) = pairs_from_take(&reader, None, 50_000_000).expect("pairs");
    assert_eq!(segment, "HMD/HMD");
    // 40 s at one pair per 50 ms, minus the 2 s of tracking loss and a few occluded frames.
    assert!(pairs.len() > 700 && pairs.len() < 800, "{} pairs", pairs.len());
    assert!(pairs.iter().all(|p| !(10.0e9..12.0e9).contains(&(p.host_ns as f64))), "loss bridged");
    let est = calibrate(&pairs, &CalibrationConfig::default()).expect("estimate");
    let err = |e: &Isometry3<f64>, t: &Isometry3<f64>| {
        (
            (e.translation.vector - t.translation.vector).norm(),
            (e.rotation.inverse() * t.rotation).angle().to_degrees(),
        )
    };
    let (xt, xa) = err(&est.stage_to_vicon(), &x);
    let (yt, ya) = err(&est.body_in_headset(), &y);
    eprintln!("take: X {:.3} mm {:.4}°, Y {:.3} mm {:.4}°, {est:?}", xt * 1e3, xa, yt * 1e3, ya);
    assert!(xt < 0.002 && xa < 0.2 && yt < 0.002 && ya < 0.2);

    // Naming a segment that is not there lists the ones that are.
    match pairs_from_take(&reader, Some("Helmet"), 50_000_000) {
        Err(PairsError::Segment { message, .. }) => {
            assert!(message.contains("HMD/HMD"), "{message}")
        }
        other => panic!("expected a segment error, got {:?}", other.map(|p| p.1)),
    }
}
