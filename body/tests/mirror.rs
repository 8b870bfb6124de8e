//! Mirroring is an exact involution, and mirroring a posed symmetric body equals posing the
//! mirrored parameters, also when the body's pelvis is off x = 0.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Arr, Lcg, write_npz};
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
    for rest in [[0.0, 0.9, 0.01], [-0.0, 0.9, 0.01]] {
        let twice = mirror_trans(mirror_trans(t, rest), rest);
        assert_eq!(twice.map(f64::to_bits), t.map(f64::to_bits));
    }
    let off = [0.3, 0.9, 0.01];
    let twice = mirror_trans(mirror_trans(t, off), off);
    assert!((0..3).all(|k| (twice[k] - t[k]).abs() < 1e-15), "{twice:?}");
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
        let j0 = m.shaped_joints(&betas).unwrap()[0];
        let mirrored_params =
            m.skin(&BodyParams { betas: &betas, pose: &mp, trans: mirror_trans(t, j0) }).unwrap();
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

/// The built-in body moved rigidly by `dx` along x: its template shifted (the joint
/// regressor's rows sum to one, so every rest joint, the pelvis included, moves with it),
/// written as an npz from the model's public arrays and loaded back.
fn shifted_builtin(dx: f64, dir: &std::path::Path) -> BodyModel {
    let m = BodyModel::builtin();
    let nv = m.num_vertices() as u64;
    let nb = m.num_betas() as u64;
    let v: Vec<f64> = m.v_template().iter().flat_map(|p| [p[0] + dx, p[1], p[2]]).collect();
    let f: Vec<u32> = m.faces().iter().flatten().copied().collect();
    let posedirs = match m.posedirs() {
        Some(p) => p.to_vec(),
        None => vec![0.0; m.num_vertices() * 3 * 486],
    };
    let mut kin: Vec<i64> = m.parents().iter().map(|p| p.map_or(-1, |p| p as i64)).collect();
    kin.extend(0..55);
    let arrays = [
        ("v_template", Arr::F64(vec![nv, 3], v)),
        ("f", Arr::U32(vec![m.faces().len() as u64, 3], f)),
        ("shapedirs", Arr::F32(vec![nv, 3, nb], m.shapedirs().to_vec())),
        ("posedirs", Arr::F32(vec![nv, 3, 486], posedirs)),
        ("J_regressor", Arr::F64(vec![55, nv], m.j_regressor().to_vec())),
        ("kintree_table", Arr::I64(vec![2, 55], kin)),
        ("weights", Arr::F64(vec![nv, 55], m.weights().to_dense())),
    ];
    let path = dir.join("shifted.npz");
    write_npz(&path, &arrays, &[]);
    BodyModel::load(&path).unwrap()
}

#[test]
fn mirrored_parameters_of_a_body_with_its_pelvis_off_x0_pose_the_mirrored_joints() {
    const DX: f64 = 0.25;
    let dir = tempfile::tempdir().unwrap();
    let m = shifted_builtin(DX, dir.path());
    let builtin_pelvis = BodyModel::builtin().rest_joints()[0];
    assert!((m.rest_joints()[0][0] - builtin_pelvis[0] - DX).abs() < 1e-12);
    let mut rng = Lcg(33);
    for _ in 0..3 {
        let pose: Vec<f64> = (0..165).map(|_| 0.6 * rng.next()).collect();
        let betas = [rng.next(), rng.next(), rng.next(), rng.next()];
        let t = [rng.next(), rng.next(), rng.next()];
        let j0 = m.shaped_joints(&betas).unwrap()[0];
        assert!((j0[0] - DX).abs() < 0.01, "the pelvis is off x = 0: {j0:?}");
        let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans: t }).unwrap();
        let want = mirror_joints(&out.joints).unwrap();
        let mp = mirror_pose(&pose).unwrap();
        let got =
            m.skin(&BodyParams { betas: &betas, pose: &mp, trans: mirror_trans(t, j0) }).unwrap();
        let worst = want
            .iter()
            .zip(&got.joints)
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "mirrored parameters miss the mirrored joints by {worst} m");
        // the pelvis is the root: its mirror is the mirrored translation plus its rest joint
        for c in 0..3 {
            assert!((got.joints[0][c] - (mirror_trans(t, j0)[c] + j0[c])).abs() < 1e-12);
        }
    }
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
