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

fn yrot(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a)
}

fn straight_walk(heading: f64, speed: f64) -> MotionClip {
    let fps = 30.0;
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
    let root = (yrot(heading) * tilt).scaled_axis();
    let n = 60;
    MotionClip {
        name: "line".into(),
        fps,
        poses: (0..n).map(|_| pose_with(0, [root.x, root.y, root.z])).collect(),
        trans: (0..n)
            .map(|f| {
                let s = speed * f as f64 / fps;
                [2.0 + s * heading.sin(), 0.9, -1.0 + s * heading.cos()]
            })
            .collect(),
    }
}

#[test]
fn in_place_removes_travel_and_heading() {
    let c = straight_walk(0.7, 1.2);
    let ip = c.in_place(0.2);
    assert_eq!(ip.clip.len(), c.len());
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
    for f in 0..c.len() {
        assert!((ip.headings[f] - 0.7).abs() < 1e-9, "frame {f}: {}", ip.headings[f]);
        assert!((ip.speeds[f] - 1.2).abs() < 1e-9, "frame {f}: {}", ip.speeds[f]);
        let r = &ip.clip.poses[f][0..3];
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2]));
        assert!(q.angle_to(&tilt) < 1e-9, "frame {f}");
        assert_eq!(ip.clip.trans[f][1], 0.9);
    }
    // away from the ends the smoothing window is symmetric, so the pelvis is on the path
    for f in 6..c.len() - 6 {
        let t = ip.clip.trans[f];
        assert!(t[0].abs() < 1e-9 && t[2].abs() < 1e-9, "frame {f}: {t:?}");
    }
    assert!((ip.mean_speed() - 1.2).abs() < 1e-9);

    // standing still: the heading comes from the pelvis's forward axis
    let still = straight_walk(-1.0, 0.0).in_place(0.2);
    assert!(still.headings.iter().all(|h| (h + 1.0).abs() < 1e-9), "{:?}", still.headings[0]);
    assert_eq!(still.mean_speed(), 0.0);
}

#[test]
fn best_loop_finds_the_period() {
    let fps = 30.0;
    let poses = (0..90)
        .map(|f| {
            let ph = 2.0 * std::f64::consts::PI * f as f64 / fps; // period 1 s
            let mut p = pose_with(4, [0.5 + 0.5 * ph.sin(), 0.0, 0.0]);
            p[3] = 0.3 * ph.cos(); // the left hip, x
            p
        })
        .collect();
    let c = MotionClip { name: "osc".into(), fps, poses, trans: vec![[0.0; 3]; 90] };
    let (a, b, cost) = c.best_loop(0.0, 3.0, 0.7, 1.4).unwrap();
    assert!((b - a - 1.0).abs() < 1e-9, "{a}..{b}");
    assert!(cost < 1e-9, "{cost}");
    assert!(c.best_loop(0.0, 0.5, 0.7, 1.4).is_none());
}

fn unwrap_diff(a: f64, b: f64) -> f64 {
    let mut d = b - a;
    while d > std::f64::consts::PI {
        d -= 2.0 * std::f64::consts::PI;
    }
    while d < -std::f64::consts::PI {
        d += 2.0 * std::f64::consts::PI;
    }
    d
}

#[test]
fn canonical_moves_the_clip_rigidly_to_face_z_at_the_origin() {
    let rest_pelvis = [0.01, 0.95, -0.02];
    let mut c = straight_walk(1.0, 0.8);
    // add a turn: heading grows by 0.02 rad a frame
    for (f, p) in c.poses.iter_mut().enumerate() {
        let r = (yrot(1.0 + 0.02 * f as f64)).scaled_axis();
        p[0..3].copy_from_slice(&[r.x, r.y, r.z]);
    }
    let k = c.canonical(rest_pelvis);
    assert!(k.heading(0).abs() < 1e-9);
    let pelvis = |m: &MotionClip, f: usize| Vector3::from(rest_pelvis) + Vector3::from(m.trans[f]);
    let p0 = pelvis(&k, 0);
    assert!(p0.x.abs() < 1e-9 && p0.z.abs() < 1e-9 && (p0.y - pelvis(&c, 0).y).abs() < 1e-9);
    for f in 1..c.len() {
        let d_old = (pelvis(&c, f) - pelvis(&c, 0)).norm();
        let d_new = (pelvis(&k, f) - pelvis(&k, 0)).norm();
        assert!((d_old - d_new).abs() < 1e-9, "frame {f}");
        let turn = unwrap_diff(c.heading(0), c.heading(f));
        assert!((unwrap_diff(k.heading(0), k.heading(f)) - turn).abs() < 1e-9, "frame {f}");
    }
    // the walk heads along the new +Z now (it walked along its heading before)
    let last = pelvis(&k, c.len() - 1);
    assert!(last.x.abs() < 1e-9 && last.z > 1.0, "{last:?}");
}

/// The pelvis of frame `f` of a clip for a body whose rest pelvis is `rest`.
fn pelvis(c: &MotionClip, f: usize, rest: [f64; 3]) -> Vector3<f64> {
    Vector3::from(rest) + Vector3::from(c.trans[f])
}

#[test]
fn mirrored_negates_turns_and_is_an_involution() {
    let mut c = straight_walk(0.6, 0.5);
    c.poses[5][3 * 16 + 2] = 0.4; // raise something on the left
    let m = c.mirrored([0.0, 0.95, 0.0]).unwrap();
    for f in 0..c.len() {
        assert!((m.heading(f) + c.heading(f)).abs() < 1e-9);
        assert_eq!(m.trans[f][0], -c.trans[f][0]);
    }
    assert_eq!(m.poses[5][3 * 17 + 2], -0.4);
    assert_eq!(m.mirrored([0.0, 0.95, 0.0]).unwrap().poses, c.poses);
    // a pelvis off x = 0: the pelvis (rest + trans), not the translation, is mirrored
    let rest = [0.07, 0.95, -0.02];
    let m = c.mirrored(rest).unwrap();
    for f in 0..c.len() {
        let (p, q) = (pelvis(&c, f, rest), pelvis(&m, f, rest));
        assert!((q - Vector3::new(-p.x, p.y, p.z)).norm() < 1e-12, "frame {f}: {p:?} vs {q:?}");
    }
}

#[test]
fn close_loop_makes_the_last_frame_the_first_and_spreads_the_change() {
    let fps = 10.0;
    let n = 11;
    let poses: Vec<Vec<f64>> = (0..n)
        .map(|f| {
            let mut p = pose_with(18, [0.0, 0.1 * f as f64, 0.0]); // elbow 0 .. 1 rad
            p[0] = 0.05 * f as f64;
            p
        })
        .collect();
    let trans: Vec<[f64; 3]> = (0..n).map(|f| [0.0, 0.9 + 0.01 * f as f64, 0.0]).collect();
    let mut c = MotionClip { name: "open".into(), fps, poses: poses.clone(), trans };
    c.close_loop();
    let q = |p: &[f64], j: usize| {
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3 * j], p[3 * j + 1], p[3 * j + 2]))
    };
    assert_eq!(c.poses[0], poses[0]);
    for j in [0, 18] {
        assert!(q(&c.poses[n - 1], j).angle_to(&q(&c.poses[0], j)) < 1e-9, "joint {j}");
    }
    assert!((c.trans[n - 1][1] - c.trans[0][1]).abs() < 1e-12);
    // the elbow went 0 -> 1 rad in equal steps; closed, it must go 0 -> ... -> 0: each step
    // adds 0.1 and removes 1/10 of the 1 rad mismatch, so it stays at 0 throughout
    for p in &c.poses {
        assert!(q(p, 18).angle() < 1e-9, "{:?}", &p[54..57]);
    }
}
