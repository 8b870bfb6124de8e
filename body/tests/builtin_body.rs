//! Properties of the built-in procedural body: a closed outward mesh, symmetric, with
//! joints that are the designed ones and shape directions that do what their docs say.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::HashMap;

use lingo_body::default_body::designed_joints;
use lingo_body::{BodyModel, BodyParams, NUM_JOINTS};

fn signed_volume(v: &[[f64; 3]], f: &[[u32; 3]]) -> f64 {
    f.iter()
        .map(|t| {
            let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
            (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0
        })
        .sum()
}

#[test]
fn builtin_mesh_is_closed_manifold_and_outward() {
    let m = BodyModel::builtin();
    let (v, f) = (m.v_template(), m.faces());
    println!("vertices {} faces {}", v.len(), f.len());
    assert!((6000..=12500).contains(&v.len()), "vertex count {}", v.len());
    // every directed edge exactly once, and its reverse exactly once
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for t in f {
        assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "degenerate face {t:?}");
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        assert_eq!(n, 1, "directed edge {a}->{b} used {n} times");
        assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} has no opposite");
    }
    // Euler characteristic of one sphere-like closed surface
    let chi = v.len() as i64 - (edges.len() / 2) as i64 + f.len() as i64;
    assert_eq!(chi, 2, "Euler characteristic {chi}");
    let vol = signed_volume(v, f);
    println!("volume {vol}");
    // an adult body is roughly 0.05..0.1 m^3; positive means outward faces
    assert!(vol > 0.04 && vol < 0.12, "volume {vol}");
}

#[test]
fn builtin_has_exact_mirror_correspondence_and_symmetric_arrays() {
    let m = BodyModel::builtin();
    let perm = m.mirror_correspondence().expect("symmetric body must have a correspondence");
    let v = m.v_template();
    for (i, &p) in perm.iter().enumerate() {
        let q = v[p as usize];
        assert_eq!([-q[0], q[1], q[2]], v[i], "vertex {i}");
    }
}

#[test]
fn builtin_regressor_reproduces_designed_joints() {
    let m = BodyModel::builtin();
    let designed = designed_joints();
    let nv = m.num_vertices();
    let jr = m.j_regressor();
    for j in 0..NUM_JOINTS {
        let mut p = [0.0; 3];
        for (i, vert) in m.v_template().iter().enumerate() {
            for c in 0..3 {
                p[c] += jr[j * nv + i] * vert[c];
            }
        }
        for c in 0..3 {
            assert!(
                (p[c] - designed[j][c]).abs() < 1e-9,
                "joint {j} axis {c}: {} vs {}",
                p[c],
                designed[j][c]
            );
        }
    }
}

fn height(v: &[[f64; 3]]) -> f64 {
    let lo = v.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let hi = v.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    hi - lo
}

/// Perimeter of the mesh's cross-section with the plane y = y0 (sum of segment lengths).
fn circumference(v: &[[f64; 3]], f: &[[u32; 3]], y0: f64) -> f64 {
    let mut total = 0.0;
    for t in f {
        let mut pts = Vec::new();
        for k in 0..3 {
            let (a, b) = (v[t[k] as usize], v[t[(k + 1) % 3] as usize]);
            if (a[1] - y0) * (b[1] - y0) < 0.0 {
                let s = (y0 - a[1]) / (b[1] - a[1]);
                pts.push([a[0] + s * (b[0] - a[0]), a[2] + s * (b[2] - a[2])]);
            }
        }
        if pts.len() == 2 {
            total += ((pts[0][0] - pts[1][0]).powi(2) + (pts[0][1] - pts[1][1]).powi(2)).sqrt();
        }
    }
    total
}

#[test]
fn height_beta_raises_standing_height_monotonically() {
    let m = BodyModel::builtin();
    let pose = vec![0.0; 165];
    let mut last = 0.0;
    for b in [-2.0, -1.0, 0.0, 1.0, 2.0] {
        let out = m.skin(&BodyParams { betas: &[b], pose: &pose, trans: [0.0; 3] }).unwrap();
        let h = height(&out.vertices);
        println!("beta0 {b}: height {h}");
        assert!(h > last + 0.02, "height {h} after {last}");
        last = h;
    }
    let h0 = m.info().standing_height_m;
    assert!((1.55..1.95).contains(&h0), "standing height {h0}");
}

#[test]
fn girth_beta_grows_waist_circumference_monotonically() {
    let m = BodyModel::builtin();
    let pose = vec![0.0; 165];
    let waist_y = m.rest_joints()[3][1];
    let mut last = 0.0;
    for b in [-2.0, -1.0, 0.0, 1.0, 2.0] {
        let out = m.skin(&BodyParams { betas: &[0.0, b], pose: &pose, trans: [0.0; 3] }).unwrap();
        let c = circumference(&out.vertices, m.faces(), waist_y);
        println!("beta1 {b}: waist {c}");
        assert!(c > last + 0.01, "waist {c} after {last}");
        last = c;
    }
}

fn max_displacement(pose_joint: usize, aa: [f64; 3], region: impl Fn([f64; 3]) -> bool) -> f64 {
    let m = BodyModel::builtin();
    let mut pose = vec![0.0; 165];
    pose[3 * pose_joint..3 * pose_joint + 3].copy_from_slice(&aa);
    let out = m.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] }).unwrap();
    m.v_template()
        .iter()
        .zip(&out.vertices)
        .filter(|(v, _)| region(**v))
        .map(|(a, b)| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn skin_weights_are_local_to_each_limb() {
    // lowering the left arm leaves the waist, legs and the other side in place
    let d = max_displacement(16, [0.0, 0.0, -1.2], |v| v[1] < -0.15 || v[0] < -0.05);
    assert!(d < 1e-9, "lowering the left arm moved the body by {d}");
    // lifting the left thigh barely moves the right leg below the crotch
    let d = max_displacement(1, [-1.0, 0.0, 0.0], |v| v[0] < -0.03 && v[1] < -0.55);
    assert!(d < 1e-9, "left hip moved the right leg by {d}");
    // bending the left knee leaves the thigh's upper half in place
    let d = max_displacement(4, [1.2, 0.0, 0.0], |v| v[1] > -0.65);
    assert!(d < 1e-9, "left knee moved the upper thigh by {d}");
    // the head turning leaves the chest in place
    let d = max_displacement(15, [0.0, 1.0, 0.0], |v| v[1] < 0.05);
    assert!(d < 1e-9, "head moved the chest by {d}");
}

#[test]
fn every_designed_joint_is_inside_the_body() {
    let m = BodyModel::builtin();
    for (j, p) in m.rest_joints().iter().enumerate() {
        let w = common::winding_number(m.v_template(), m.faces(), *p);
        assert!(
            (w - 1.0).abs() < 0.05,
            "joint {j} ({}) has winding number {w}",
            lingo_body::joints::JOINT_NAMES[j]
        );
    }
}
