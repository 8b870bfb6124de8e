//! Mirroring is an exact involution, and mirroring a posed symmetric body equals posing the
//! mirrored parameters.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Lcg, write_npz};
use lingo_body::joints::{MIRROR_JOINTS, MOTION_JOINTS};
use lingo_body::{
    BodyModel, BodyParams, mirror_joints, mirror_motion_joints, mirror_pose, mirror_trans,
    select_motion_joints,
};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}
fn bits3(v: &[[f64; 3]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn mirroring_twice_gives_back_poses_joints_and_meshes_bit_for_bit() {
    let m = BodyModel::builtin();
    let mut rng = Lcg(5);
    let mut pose: Vec<f64> = (0..165).map(|_| 3.0 * rng.next()).collect();
    pose[7] = -0.0;
    pose[8] = 1e-310; // subnormal
    assert_eq!(bits(&mirror_pose(&mirror_pose(&pose).unwrap()).unwrap()), bits(&pose));
    let t = [0.123456789, -2.5, 1e-17];
    assert_eq!(mirror_trans(mirror_trans(t)).map(f64::to_bits), t.map(f64::to_bits));
    let out = m.skin(&BodyParams { betas: &[0.3], pose: &pose, trans: t }).unwrap();
    let j2 = mirror_joints(&mirror_joints(&out.joints).unwrap()).unwrap();
    assert_eq!(bits3(&j2), bits3(&out.joints));
    let once = m.mirror_mesh(&out.vertices, m.faces()).unwrap();
    let twice = m.mirror_mesh(&once.vertices, &once.faces).unwrap();
    assert_eq!(bits3(&twice.vertices), bits3(&out.vertices));
    assert_eq!(twice.faces, m.faces());
    let sel = select_motion_joints(&out.joints).unwrap();
    let s2 = mirror_motion_joints(&mirror_motion_joints(&sel).unwrap()).unwrap();
    assert_eq!(bits3(&s2), bits3(&sel));
}

#[test]
fn mirror_pose_swaps_sides_and_negates_y_and_z() {
    let mut pose = vec![0.0; 165];
    pose[3..6].copy_from_slice(&[0.1, 0.2, 0.3]); // left hip
    pose[3 * 25..3 * 25 + 3].copy_from_slice(&[0.4, 0.5, 0.6]); // left index1
    pose[3 * 12..3 * 12 + 3].copy_from_slice(&[0.7, 0.8, 0.9]); // neck (midline)
    let m = mirror_pose(&pose).unwrap();
    assert_eq!(&m[6..9], &[0.1, -0.2, -0.3]); // right hip
    assert_eq!(&m[3..6], &[0.0, -0.0, -0.0]);
    assert_eq!(&m[3 * 40..3 * 40 + 3], &[0.4, -0.5, -0.6]); // right index1
    assert_eq!(&m[3 * 12..3 * 12 + 3], &[0.7, -0.8, -0.9]);
    // the joint table is an involution that pairs the documented joints
    for (a, b) in
        [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (23, 24)]
    {
        assert_eq!((MIRROR_JOINTS[a], MIRROR_JOINTS[b]), (b, a));
    }
    for h in 0..15 {
        assert_eq!(MIRROR_JOINTS[25 + h], 40 + h);
    }
    for j in [0, 3, 6, 9, 12, 15, 22] {
        assert_eq!(MIRROR_JOINTS[j], j);
    }
    assert!(mirror_pose(&pose[..160]).is_err());
}

#[test]
fn mirroring_a_posed_body_equals_posing_the_mirrored_pose() {
    let m = BodyModel::builtin();
    let mut rng = Lcg(21);
    for _ in 0..3 {
        let pose: Vec<f64> = (0..165).map(|_| 0.6 * rng.next()).collect();
        let betas = [rng.next(), rng.next(), rng.next(), rng.next()];
        let t = [rng.next(), rng.next(), rng.next()];
        let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans: t }).unwrap();
        let mp = mirror_pose(&pose).unwrap();
        let mirrored_params =
            m.skin(&BodyParams { betas: &betas, pose: &mp, trans: mirror_trans(t) }).unwrap();
        let mesh = m.mirror_mesh(&out.vertices, m.faces()).unwrap();
        for (a, b) in mesh.vertices.iter().zip(&mirrored_params.vertices) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }
        let mj = mirror_joints(&out.joints).unwrap();
        for (a, b) in mj.iter().zip(&mirrored_params.joints) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }
        // the 28-joint mirror agrees with mirroring all 55 then selecting
        let a = mirror_motion_joints(&select_motion_joints(&out.joints).unwrap()).unwrap();
        let b = select_motion_joints(&mj).unwrap();
        assert_eq!(a, b.to_vec());
    }
    assert_eq!(MOTION_JOINTS.len(), 28);
}

#[test]
fn asymmetric_model_falls_back_to_flipping_the_winding() {
    let s = common::synthetic();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("asym.npz");
    write_npz(&path, &s.arrays(), &[]);
    let m = BodyModel::load(&path).unwrap();
    assert!(m.mirror_correspondence().is_none());
    let once = m.mirror_mesh(m.v_template(), m.faces()).unwrap();
    for (f, g) in once.faces.iter().zip(m.faces()) {
        assert_eq!(*f, [g[0], g[2], g[1]]);
    }
    for (a, b) in once.vertices.iter().zip(m.v_template()) {
        assert_eq!(*a, [-b[0], b[1], b[2]]);
    }
    let twice = m.mirror_mesh(&once.vertices, &once.faces).unwrap();
    assert_eq!(&twice.vertices, m.v_template());
    assert_eq!(twice.faces, m.faces());
}
