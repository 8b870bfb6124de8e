//! Joints to SMPL-X: known poses are recovered from their own 28 joints to under 1 cm mean
//! joint error, turned half-way round and moving; the 10-to-30 fps resampling slerps.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_body::BodyModel;
use lingo_body::joints::POSE_LEN;
use lingo_synth::SmplxMotion;
use lingo_synth::smplx::{fit_joints, motion_joints, upsample};

/// A 3 s walk-like sequence at 10 fps: the root turned about 170 degrees and swaying, hips,
/// knees, shoulders and elbows swinging, the spine and neck bending.
fn known_motion() -> SmplxMotion {
    let n = 30;
    let mut poses = Vec::new();
    let mut trans = Vec::new();
    for i in 0..n {
        let t = i as f64 / 10.0;
        let w = 2.0 * std::f64::consts::PI * t;
        let mut p = [0.0; POSE_LEN];
        p[3] = 0.05 * w.sin();
        p[4] = 2.97 + 0.1 * t;
        let set = |p: &mut [f64; POSE_LEN], j: usize, v: [f64; 3]| {
            p[3 * j..3 * j + 3].copy_from_slice(&v)
        };
        set(&mut p, 1, [0.5 * w.sin(), 0.05, 0.1]);
        set(&mut p, 2, [-0.5 * w.sin(), -0.05, -0.1]);
        set(&mut p, 4, [0.6 + 0.5 * w.cos(), 0.0, 0.0]);
        set(&mut p, 5, [0.6 - 0.5 * w.cos(), 0.0, 0.0]);
        set(&mut p, 3, [0.15, 0.1 * w.sin(), 0.0]);
        set(&mut p, 12, [0.2, 0.0, 0.1 * w.cos()]);
        set(&mut p, 16, [0.3 * w.sin(), 0.0, -0.9]);
        set(&mut p, 17, [-0.3 * w.sin(), 0.0, 0.9]);
        set(&mut p, 18, [0.0, -0.8 - 0.3 * w.sin(), 0.0]);
        set(&mut p, 19, [0.0, 0.8 + 0.3 * w.sin(), 0.0]);
        set(&mut p, 20, [0.2, 0.3, 0.1]);
        poses.push(p);
        trans.push([1.2 - 0.4 * t, 0.02 * w.sin(), -0.5 + 0.1 * t]);
    }
    SmplxMotion { fps: 10.0, betas: vec![0.5, -0.3], gender: "neutral".into(), poses, trans }
}

#[test]
fn known_poses_are_recovered_from_their_joints_within_1_cm() {
    let body = BodyModel::builtin();
    let truth = known_motion();
    let frames: Vec<_> =
        (0..truth.len()).map(|i| motion_joints(body, &truth, i).unwrap()).collect();
    let fit = fit_joints(body, &frames, &truth.betas).unwrap();
    let mut sum = 0.0;
    let mut worst = 0.0f64;
    for (i, want) in frames.iter().enumerate() {
        let got = motion_joints(body, &fit.motion, i).unwrap();
        let e: f64 = got
            .iter()
            .zip(want)
            .map(|(a, b)| (0..3).map(|k| f64::from(a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
            .sum::<f64>()
            / 28.0;
        sum += e;
        worst = worst.max(e);
    }
    let mean = sum / frames.len() as f64;
    println!(
        "joints to SMPL-X: mean joint error {:.2} mm, worst frame {:.2} mm",
        mean * 1e3,
        worst * 1e3
    );
    assert!(mean < 0.01, "mean joint error {mean} m");
    assert!(worst < 0.02, "worst frame {worst} m");
    // the fitter's own report agrees with the independent forward kinematics
    let reported = fit.frame_error_m.iter().sum::<f64>() / frames.len() as f64;
    assert!((reported - mean).abs() < 1e-3, "reported {reported} vs measured {mean}");
}

#[test]
fn non_finite_joints_name_the_frame() {
    let body = BodyModel::builtin();
    let truth = known_motion();
    let mut frames: Vec<_> = (0..3).map(|i| motion_joints(body, &truth, i).unwrap()).collect();
    frames[2][20][1] = f32::NAN;
    let err = fit_joints(body, &frames, &[]).unwrap_err().to_string();
    assert!(err.contains("frame 2") && err.contains("left_wrist"), "{err}");
}

#[test]
fn upsampling_slerps_rotations_and_keeps_the_ends() {
    let mut a = [0.0; POSE_LEN];
    let mut b = [0.0; POSE_LEN];
    a[3 * 18 + 1] = 0.3;
    b[3 * 18 + 1] = 1.2;
    // across the pi boundary the shorter arc is taken: 3.0 to -3.0 about Y is 0.28 rad
    a[4] = 3.0;
    b[4] = -3.0;
    let m = SmplxMotion {
        fps: 10.0,
        betas: vec![],
        gender: "neutral".into(),
        poses: vec![a, b],
        trans: vec![[0.0; 3], [0.3, 0.0, 0.0]],
    };
    let up = upsample(&m, 3);
    assert_eq!(up.len(), 4);
    assert_eq!(up.fps, 30.0);
    assert!((up.poses[1][3 * 18 + 1] - 0.6).abs() < 1e-9, "{}", up.poses[1][3 * 18 + 1]);
    assert!((up.trans[2][0] - 0.2).abs() < 1e-12);
    assert_eq!(up.poses[3], b);
    let root = up.poses[1][4];
    let step = (2.0 * std::f64::consts::PI - 6.0) / 3.0;
    let want = 3.0 + step;
    let wrapped =
        if want > std::f64::consts::PI { want - 2.0 * std::f64::consts::PI } else { want };
    assert!((root.abs() - wrapped.abs()).abs() < 1e-9, "root {root} vs {wrapped}");
}

/// A deterministic pseudo-random offset in [-1, 1].
fn jitter(i: usize) -> f32 {
    let x = (i as f32 * 12.9898).sin() * 43_758.545;
    2.0 * (x - x.floor()) - 1.0
}

#[test]
fn joints_from_another_shape_and_with_noise_are_followed() {
    let body = BodyModel::builtin();
    let mut truth = known_motion();
    // a taller, heavier body than the fit assumes (betas fixed at zero), and 5 mm of noise
    truth.betas = vec![1.5, -1.0, 0.5];
    let clean: Vec<_> = (0..truth.len()).map(|i| motion_joints(body, &truth, i).unwrap()).collect();
    let noisy: Vec<_> = clean
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut f = *f;
            for (j, p) in f.iter_mut().enumerate() {
                for (k, v) in p.iter_mut().enumerate() {
                    *v += 0.005 * jitter(i * 84 + j * 3 + k);
                }
            }
            f
        })
        .collect();
    let fit = fit_joints(body, &noisy, &[]).unwrap();
    let mut sum = 0.0f64;
    for (i, want) in clean.iter().enumerate() {
        let got = motion_joints(body, &fit.motion, i).unwrap();
        sum += got
            .iter()
            .zip(want)
            .map(|(a, b)| (0..3).map(|k| f64::from(a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
            .sum::<f64>()
            / 28.0;
    }
    let mean = sum / clean.len() as f64;
    println!("other shape + 5 mm noise: mean joint error {:.1} mm", mean * 1e3);
    assert!(mean < 0.03, "mean joint error {mean} m");
}
