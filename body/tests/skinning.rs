//! Forward kinematics and skinning against independent computations.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Lcg, reference_pose, synthetic, write_npz};
use lingo_body::joints::SMPLX_PARENTS;
use lingo_body::{BodyModel, BodyParams, select_motion_joints};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

#[test]
fn rest_pose_zero_betas_gives_exactly_the_template() {
    let m = BodyModel::builtin();
    let pose = vec![0.0; 165];
    for betas in [vec![], vec![0.0; 10]] {
        let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans: [0.0; 3] }).unwrap();
        assert_eq!(out.vertices, m.v_template());
        // J = J_regressor . v_template, computed here densely
        let nv = m.num_vertices();
        for j in 0..55 {
            for c in 0..3 {
                let want: f64 =
                    (0..nv).map(|v| m.j_regressor()[j * nv + v] * m.v_template()[v][c]).sum();
                assert!((out.joints[j][c] - want).abs() < 1e-12, "joint {j}");
            }
        }
    }
}

fn descendants(root: usize) -> Vec<bool> {
    let mut d = vec![false; 55];
    d[root] = true;
    for j in 0..55 {
        let p = SMPLX_PARENTS[j];
        if p >= 0 && d[p as usize] {
            d[j] = true;
        }
    }
    d
}

#[test]
fn rotating_one_joint_moves_only_vertices_weighted_to_its_subtree() {
    let m = BodyModel::builtin();
    let rest = m.v_template();
    for (joint, aa) in [
        (4usize, [0.7, 0.1, -0.2]),
        (16, [0.1, -0.3, -1.0]),
        (12, [0.3, 0.2, 0.1]),
        (26, [0.0, 0.0, 0.9]),
    ] {
        let mut pose = vec![0.0; 165];
        pose[3 * joint..3 * joint + 3].copy_from_slice(&aa);
        let out = m.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] }).unwrap();
        let sub = descendants(joint);
        let mut moved = 0;
        for (v, (a, b)) in out.vertices.iter().zip(rest).enumerate() {
            let influenced = m.weights().of(v).any(|(j, w)| w != 0.0 && sub[j]);
            if influenced {
                moved += usize::from(a != b);
            } else {
                assert_eq!(a, b, "vertex {v} moved but has no weight on joint {joint}'s subtree");
            }
        }
        assert!(moved > 10, "rotating joint {joint} moved only {moved} vertices");
    }
}

#[test]
fn chain_fk_matches_transforms_composed_by_hand() {
    let m = BodyModel::builtin();
    let j = m.rest_joints();
    let trans = [0.1, 0.9, -0.3];
    let aas: [(usize, [f64; 3]); 4] = [
        (0, [0.1, 0.4, -0.05]),
        (1, [-0.6, 0.1, 0.2]),
        (4, [1.1, 0.0, 0.05]),
        (7, [-0.3, 0.2, 0.1]),
    ];
    let mut pose = vec![0.0; 165];
    for (k, aa) in aas {
        pose[3 * k..3 * k + 3].copy_from_slice(&aa);
    }
    let out = m.skin(&BodyParams { betas: &[], pose: &pose, trans }).unwrap();
    let iso = |t: Vector3<f64>, aa: [f64; 3]| {
        Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_rotation_matrix(&Rotation3::new(Vector3::from(aa))),
        )
    };
    let jv = |k: usize| Vector3::from(j[k]);
    let g0 = iso(jv(0) + Vector3::from(trans), aas[0].1);
    let g1 = g0 * iso(jv(1) - jv(0), aas[1].1);
    let g4 = g1 * iso(jv(4) - jv(1), aas[2].1);
    let g7 = g4 * iso(jv(7) - jv(4), aas[3].1);
    let g10 = g7 * iso(jv(10) - jv(7), [0.0; 3]);
    for (k, g) in [(0, g0), (1, g1), (4, g4), (7, g7), (10, g10)] {
        let t = g.translation.vector;
        for c in 0..3 {
            assert!(
                (out.joints[k][c] - t[c]).abs() < 1e-12,
                "joint {k} axis {c}: {} vs {}",
                out.joints[k][c],
                t[c]
            );
        }
    }
    // a vertex skinned to the shin alone follows G_4 (v - J_4) exactly
    let v = (0..m.num_vertices())
        .find(|&v| {
            let w: Vec<_> = m.weights().of(v).collect();
            w.len() == 1 && w[0].0 == 4
        })
        .expect("some vertex is fully on the left knee");
    let want = g4 * nalgebra::Point3::from(Vector3::from(m.v_template()[v]) - jv(4));
    for c in 0..3 {
        assert!((out.vertices[v][c] - want[c]).abs() < 1e-12);
    }
}

#[test]
fn full_mesh_skinning_matches_independent_reference() {
    let m = BodyModel::builtin();
    let mut rng = Lcg(7);
    let pose: Vec<f64> = (0..165).map(|_| 0.4 * rng.next()).collect();
    let betas = [0.8, -0.5, 0.3, 0.6];
    let trans = [0.2, -0.1, 0.4];
    let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans }).unwrap();
    let sd: Vec<f64> = m.shapedirs().iter().map(|&x| f64::from(x)).collect();
    let dense_w = m.weights().to_dense();
    let (jr, vr) = reference_pose(
        m.v_template(),
        &sd,
        m.num_betas(),
        None,
        m.j_regressor(),
        &dense_w,
        &betas,
        &pose,
        trans,
    );
    for (a, b) in out.joints.iter().zip(&jr).chain(out.vertices.iter().zip(&vr)) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn pose_correctives_follow_the_npz_layout() {
    let s = synthetic();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.npz");
    write_npz(&path, &s.arrays(), &[]);
    let m = BodyModel::load(&path).unwrap();
    assert!(m.posedirs().is_some());
    let mut rng = Lcg(3);
    let pose: Vec<f64> = (0..165).map(|_| 0.5 * rng.next()).collect();
    let betas = [0.7, -1.2];
    let trans = [0.0, 1.0, 2.0];
    let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans }).unwrap();
    // reference with the arrays as written (rounded to f32 where the file holds f32)
    let vt: Vec<[f64; 3]> = s
        .v_template
        .chunks(3)
        .map(|c| [c[0] as f32 as f64, c[1] as f32 as f64, c[2] as f32 as f64])
        .collect();
    let sd: Vec<f64> = s.shapedirs.iter().map(|&x| x as f32 as f64).collect();
    let pd: Vec<f64> = s.posedirs.iter().map(|&x| x as f32 as f64).collect();
    let (jr, vr) =
        reference_pose(&vt, &sd, s.nb, Some(&pd), &s.j_regressor, &s.weights, &betas, &pose, trans);
    for (a, b) in out.joints.iter().zip(&jr).chain(out.vertices.iter().zip(&vr)) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }
    // the subset path gives the same vertices
    let mut ws = m.workspace();
    let mut sub = Vec::new();
    m.skin_vertices_into(
        &BodyParams { betas: &betas, pose: &pose, trans },
        &mut ws,
        &[4, 1],
        &mut sub,
    )
    .unwrap();
    assert_eq!(sub, vec![out.vertices[4], out.vertices[1]]);
}

#[test]
fn workspace_reuse_tracks_changed_betas_and_poses() {
    let m = BodyModel::builtin();
    let mut ws = m.workspace();
    let mut rng = Lcg(11);
    for _ in 0..3 {
        let pose: Vec<f64> = (0..165).map(|_| 0.3 * rng.next()).collect();
        let betas = [rng.next(), rng.next()];
        let p = BodyParams { betas: &betas, pose: &pose, trans: [rng.next(), 0.0, 0.0] };
        m.skin_into(&p, &mut ws).unwrap();
        let fresh = m.skin(&p).unwrap();
        assert_eq!(ws.vertices(), &fresh.vertices[..]);
        assert_eq!(ws.joints(), &fresh.joints[..]);
    }
}

#[test]
fn bad_parameter_lengths_are_errors() {
    let m = BodyModel::builtin();
    let err = m
        .skin(&BodyParams { betas: &[], pose: &[0.0; 66], trans: [0.0; 3] })
        .unwrap_err()
        .to_string();
    assert!(err.contains("pose") && err.contains("165"), "{err}");
    let err = m
        .skin(&BodyParams { betas: &[0.0; 11], pose: &[0.0; 165], trans: [0.0; 3] })
        .unwrap_err()
        .to_string();
    assert!(err.contains("betas") && err.contains("10"), "{err}");
}

#[test]
fn motion_joint_selection_picks_the_designed_28() {
    let joints: Vec<[f64; 3]> = (0..55).map(|j| [j as f64, 0.0, 0.0]).collect();
    let sel = select_motion_joints(&joints).unwrap();
    let want: Vec<usize> = (0..22).chain([23, 24, 25, 34, 40, 49]).collect();
    assert_eq!(sel.iter().map(|p| p[0] as usize).collect::<Vec<_>>(), want);
    assert!(select_motion_joints(&joints[..30]).is_none());
}

/// `with_posedirs` adds exactly `posedirs · (R − I)` to the unposed shape: with the root at
/// rest and only one joint bent, a vertex with weight only on the root moves by the corrective
/// alone, which the test computes by hand from the rotation matrix.
#[test]
fn with_posedirs_adds_the_corrective_term() {
    let base = BodyModel::builtin();
    let nv = base.num_vertices();
    // Correctives only on feature 0 (joint 1, element R[0][0] - 1), pushing every vertex +y.
    let mut pd = vec![0.0f32; nv * 3 * 486];
    for v in 0..nv {
        pd[(v * 3 + 1) * 486] = 0.25;
    }
    let m = base.with_posedirs(pd).unwrap();
    assert!(m.info().has_pose_correctives);
    let angle = 0.6f64;
    let mut pose = vec![0.0; 165];
    pose[4] = angle; // joint 1 (left hip), y component: R[0][0] = cos(angle)
    let out = m.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] }).unwrap();
    let rest = base.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] }).unwrap();
    let expected_dy = 0.25 * (angle.cos() - 1.0);
    // Vertices skinned to the root alone see the shift unrotated.
    let root_only: Vec<usize> = (0..nv)
        .filter(|&v| {
            let w: Vec<(usize, f64)> = base.weights().of(v).filter(|(_, w)| *w > 0.0).collect();
            w.len() == 1 && w[0].0 == 0
        })
        .collect();
    assert!(!root_only.is_empty());
    for v in root_only {
        let dy = out.vertices[v][1] - rest.vertices[v][1];
        assert!((dy - expected_dy).abs() < 1e-6, "vertex {v}: {dy} vs {expected_dy}");
        assert!((out.vertices[v][0] - rest.vertices[v][0]).abs() < 1e-9);
    }
    // A wrong length is refused, naming the key.
    let err = base.with_posedirs(vec![0.0; 5]).unwrap_err().to_string();
    assert!(err.contains("posedirs"), "{err}");
}
