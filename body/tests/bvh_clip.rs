//! Motion clips: sampling hits the frames exactly, slerps between them along the geodesic,
//! interpolates translation linearly, clamps outside the clip; sub-clips keep their frames.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lingo_body::POSE_LEN;
use lingo_body::clip::{MotionClip, slerp_pose};
use nalgebra::{UnitQuaternion, Vector3};

fn pose_with(joint: usize, aa: [f64; 3]) -> Vec<f64> {
    let mut p = vec![0.0; POSE_LEN];
    p[3 * joint..3 * joint + 3].copy_from_slice(&aa);
    p
}

fn clip() -> MotionClip {
    MotionClip {
        name: "test".into(),
        fps: 10.0,
        poses: vec![
            pose_with(18, [0.0, 0.2, 0.0]),
            pose_with(18, [0.0, 0.6, 0.0]),
            pose_with(18, [0.0, 1.0, 0.0]),
        ],
        trans: vec![[0.0, 1.0, 0.0], [1.0, 1.0, 2.0], [2.0, 1.0, 4.0]],
    }
}

#[test]
fn samples_hit_frames_and_interpolate_between() {
    let c = clip();
    assert_eq!(c.len(), 3);
    assert!((c.duration_s() - 0.2).abs() < 1e-12);
    let (p, t) = c.sample(0.1);
    assert!((p[3 * 18 + 1] - 0.6).abs() < 1e-12);
    assert_eq!(t, [1.0, 1.0, 2.0]);
    // a quarter of the way from frame 1 to 2: same axis, so the angle interpolates linearly
    let (p, t) = c.sample(0.125);
    assert!((p[3 * 18 + 1] - 0.7).abs() < 1e-9, "{}", p[3 * 18 + 1]);
    assert!((t[0] - 1.25).abs() < 1e-12 && (t[2] - 2.5).abs() < 1e-12);
    // untouched joints stay at zero
    assert!(p.iter().enumerate().all(|(i, v)| i / 3 == 18 || *v == 0.0));
    // clamped outside
    assert_eq!(c.sample(-3.0), (c.poses[0].clone(), c.trans[0]));
    assert_eq!(c.sample(9.0), (c.poses[2].clone(), c.trans[2]));
    assert_eq!(c.sample(f64::NAN).1, c.trans[0]);
}

#[test]
fn slerp_follows_the_geodesic_between_different_axes() {
    let a = [0.9, 0.0, 0.0];
    let b = [0.0, 0.0, -1.3];
    let mid = slerp_pose(&pose_with(16, a), &pose_with(16, b), 0.5);
    let q = |v: &[f64]| UnitQuaternion::from_scaled_axis(Vector3::new(v[0], v[1], v[2]));
    let (qa, qb, qm) = (q(&a), q(&b), q(&mid[48..51]));
    let total = qa.angle_to(&qb);
    assert!((qa.angle_to(&qm) - total / 2.0).abs() < 1e-9);
    assert!((qm.angle_to(&qb) - total / 2.0).abs() < 1e-9);
    // short way round: rotations near +-pi about the same axis meet near pi, not through 0
    let near = slerp_pose(&pose_with(0, [0.0, 3.1, 0.0]), &pose_with(0, [0.0, -3.1, 0.0]), 0.5);
    let qn = q(&near[0..3]);
    assert!((qn.angle() - std::f64::consts::PI).abs() < 1e-6, "{}", qn.angle());
}

#[test]
fn subclip_keeps_the_frames_in_range_and_empty_clips_are_safe() {
    let c = clip();
    let s = c.subclip(0.1, 0.2);
    assert_eq!(s.len(), 2);
    assert_eq!(s.poses[0], c.poses[1]);
    assert_eq!(s.trans[1], c.trans[2]);
    assert!((s.duration_s() - 0.1).abs() < 1e-12);
    let e = MotionClip { name: "e".into(), fps: 30.0, poses: vec![], trans: vec![] };
    assert!(e.is_empty());
    assert_eq!(e.duration_s(), 0.0);
    assert_eq!(e.sample(1.0), (vec![0.0; POSE_LEN], [0.0; 3]));
    assert!(e.subclip(0.0, 1.0).is_empty());
}
