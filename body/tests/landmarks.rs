//! Landmark-based layouts: the shipped layouts parse and land on the expected body parts, a
//! landmark layout follows the body to another model (a re-ordered, rescaled copy of the
//! built-in body written as an SMPL-X npz), and a vertex layout is refused there.
#![allow(clippy::unwrap_used)] // tests may unwrap

use std::path::Path;

use lingo_body::landmarks::{landmark, landmarks, model_key};
use lingo_body::npz::NpzOut;
use lingo_body::{BodyModel, MarkerLayout, NUM_JOINTS};

/// Writes the built-in body with its vertices re-ordered by `order` (new vertex k is old
/// vertex `order[k]`) and every length scaled by `scale`, as an SMPL-X npz.
fn write_other_body(path: &Path, order: &[usize], scale: f64) {
    let m = BodyModel::builtin();
    let nv = m.num_vertices();
    let nb = m.num_betas();
    let mut new_of = vec![0u32; nv];
    for (k, &old) in order.iter().enumerate() {
        new_of[old] = k as u32;
    }
    let mut out = NpzOut::create(path).unwrap();
    let v: Vec<f64> = order.iter().flat_map(|&o| m.v_template()[o].map(|x| x * scale)).collect();
    out.array("v_template", &[nv as u64, 3], v.iter().copied()).unwrap();
    let f: Vec<u32> = m.faces().iter().flat_map(|f| f.map(|i| new_of[i as usize])).collect();
    out.array("f", &[m.faces().len() as u64, 3], f.iter().copied()).unwrap();
    let sd = m.shapedirs();
    let shapedirs: Vec<f32> =
        order.iter().flat_map(|&o| sd[o * 3 * nb..(o + 1) * 3 * nb].iter().copied()).collect();
    let shapedirs: Vec<f32> = shapedirs.iter().map(|x| x * scale as f32).collect();
    out.array("shapedirs", &[nv as u64, 3, nb as u64], shapedirs.iter().copied()).unwrap();
    let pf = lingo_body::model::POSE_FEATURES;
    out.array("posedirs", &[nv as u64, 3, pf as u64], std::iter::repeat_n(0.0f32, nv * 3 * pf))
        .unwrap();
    let jr = m.j_regressor();
    let regressor: Vec<f64> =
        (0..NUM_JOINTS).flat_map(|j| order.iter().map(move |&o| jr[j * nv + o])).collect();
    out.array("J_regressor", &[NUM_JOINTS as u64, nv as u64], regressor.iter().copied()).unwrap();
    let mut kin = vec![0i64; 2 * NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        kin[j] = m.parents()[j].map_or(-1, |p| p as i64);
        kin[NUM_JOINTS + j] = j as i64;
    }
    out.array("kintree_table", &[2, NUM_JOINTS as u64], kin.iter().copied()).unwrap();
    let dense = m.weights().to_dense();
    let w: Vec<f64> = order
        .iter()
        .flat_map(|&o| dense[o * NUM_JOINTS..(o + 1) * NUM_JOINTS].iter().copied())
        .collect();
    out.array("weights", &[nv as u64, NUM_JOINTS as u64], w.iter().copied()).unwrap();
    out.finish().unwrap();
}

fn reversed_order() -> Vec<usize> {
    (0..BodyModel::builtin().num_vertices()).rev().collect()
}

#[test]
fn shipped_layouts_parse_with_their_standard_names() {
    assert!(!landmarks().is_empty(), "assets/landmarks.json does not parse");
    assert!(landmark("right_asis").is_some_and(|l| l.joint == "pelvis" && l.at[0] < 0.0));
    let names = |n: &str| MarkerLayout::named(n).unwrap().names().join(" ");
    let pig = MarkerLayout::named("plug-in-gait").unwrap();
    assert!(pig.is_landmark_based());
    for m in "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAK LSHO LUPA LELB LFRM LWRA LWRB LFIN RSHO \
              RUPA RELB RFRM RWRA RWRB RFIN LASI RASI LPSI RPSI LTHI LKNE LTIB LANK LHEE LTOE \
              RTHI RKNE RTIB RANK RHEE RTOE"
        .split_whitespace()
    {
        assert!(pig.names().contains(&m), "plug-in-gait lacks {m}");
    }
    assert_eq!(MarkerLayout::named("mosh-53").unwrap().markers.len(), 53);
    let q = names("qualisys-sports");
    assert_eq!(MarkerLayout::named("qualisys-sports").unwrap().markers.len(), 41);
    for m in ["HeadL", "WaistLFront", "WaistR", "RElbowOut", "SpineThoracic12", "RForefoot2"] {
        assert!(q.split(' ').any(|n| n == m), "qualisys-sports lacks {m}");
    }
    // every shipped layout resolves on the built-in body, each marker on its own vertex
    for n in MarkerLayout::shipped_names() {
        let l = MarkerLayout::named(n).unwrap().for_model(BodyModel::builtin()).unwrap();
        let mut v: Vec<u32> = l.markers.iter().map(|m| m.vertex().unwrap()).collect();
        v.sort_unstable();
        v.dedup();
        assert_eq!(v.len(), l.markers.len(), "{n}: two markers share a vertex");
    }
    assert!(MarkerLayout::named("no-such-layout").is_none());
}

#[test]
fn plug_in_gait_lands_where_the_csm_layout_has_the_same_markers() {
    // The CSM layout was placed from the same design points: the landmark projection must
    // find the same spots (within a vertex spacing) under the current Nexus names.
    let model = BodyModel::builtin();
    let v = model.v_template();
    let csm = MarkerLayout::builtin();
    let pig = MarkerLayout::named("plug-in-gait").unwrap().for_model(model).unwrap();
    let same = [
        ("LFHD", "LFHD"),
        ("RBHD", "RBHD"),
        ("C7", "C7"),
        ("STRN", "STRN"),
        ("RBAK", "RBAC"),
        ("LASI", "LFWT"),
        ("RPSI", "RBWT"),
        ("LTIB", "LSHN"),
        ("RHEE", "RHEL"),
        ("LWRA", "LWRA"),
        ("RKNE", "RKNE"),
        ("LTOE", "LTOE"),
    ];
    let at = |l: &MarkerLayout, n: &str| {
        v[l.markers.iter().find(|m| m.name == n).unwrap().vertex().unwrap() as usize]
    };
    for (p, c) in same {
        let (a, b) = (at(&pig, p), at(csm, c));
        let d = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
        assert!(d < 0.015, "{p} is {d} m from the CSM layout's {c}");
    }
}

#[test]
fn landmark_layouts_follow_the_body_to_another_model_and_vertex_layouts_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let order = reversed_order();
    let path = dir.path().join("SMPLX_OTHER.npz");
    write_other_body(&path, &order, 1.0);
    let other = BodyModel::load(&path).unwrap();
    assert_eq!(model_key(&other), "SMPLX_OTHER.npz");
    // the same mesh, vertices re-ordered: each landmark finds the same surface point
    let builtin = BodyModel::builtin();
    for name in ["plug-in-gait", "mosh-53", "qualisys-sports"] {
        let layout = MarkerLayout::named(name).unwrap();
        let here = layout.for_model(builtin).unwrap();
        let there = layout.for_model(&other).unwrap();
        assert_eq!(there.model, "SMPLX_OTHER.npz");
        for (a, b) in here.markers.iter().zip(&there.markers) {
            let (va, vb) = (a.vertex().unwrap() as usize, b.vertex().unwrap() as usize);
            assert_eq!(builtin.v_template()[va], other.v_template()[vb], "{name} {}", a.name);
        }
    }
    // the CSM vertex layout names both models when it is refused
    let err = MarkerLayout::builtin().for_model(&other).unwrap_err().to_string();
    assert!(err.contains("'builtin'") && err.contains("SMPLX_OTHER.npz"), "{err}");
    assert!(MarkerLayout::builtin().bind(&other).is_err());
    // the built-in mesh written to a file is still the built-in body
    let copy = dir.path().join("copy.npz");
    builtin.write_npz(&copy).unwrap();
    assert!(MarkerLayout::builtin().for_model(&BodyModel::load(&copy).unwrap()).is_ok());
}

#[test]
fn landmarks_scale_with_a_larger_body() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tall.npz");
    write_other_body(&path, &(0..BodyModel::builtin().num_vertices()).collect::<Vec<_>>(), 1.15);
    let tall = BodyModel::load(&path).unwrap();
    let layout = MarkerLayout::named("plug-in-gait").unwrap();
    let here = layout.for_model(BodyModel::builtin()).unwrap();
    let there = layout.for_model(&tall).unwrap();
    // joint-relative points follow the joints; the offsets are not scaled, so a marker may
    // land up to 15 % of its offset (plus a vertex spacing) from the scaled built-in spot
    let mut worst: f64 = 0.0;
    for ((a, b), spec) in here.markers.iter().zip(&there.markers).zip(&layout.markers) {
        let lingo_body::Placement::Landmark { landmark: name } = &spec.placement else {
            panic!("{} is not a landmark", spec.name)
        };
        let at = landmark(name).unwrap().at;
        let reach = at.iter().map(|v| v * v).sum::<f64>().sqrt();
        let p = BodyModel::builtin().v_template()[a.vertex().unwrap() as usize].map(|x| x * 1.15);
        let q = tall.v_template()[b.vertex().unwrap() as usize];
        let d = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt();
        assert!(d < 0.15 * reach + 0.015, "{}: {d} m (offset {reach} m)", a.name);
        worst = worst.max(d);
    }
    assert!(worst > 0.0, "the tall body gave the very same points: the test tests nothing");
}

#[test]
fn layout_json_reads_all_three_placements_and_checks_names() {
    let json = r#"{"name":"mixed","model":"builtin","markers":[
        {"name":"A","vertex":12,"offset":0.01},
        {"name":"B","joint":"left_knee","at":[0.09,0.0,0.0],"offset":0.0095},
        {"name":"C","landmark":"c7","offset":0.0095}]}"#;
    let l = MarkerLayout::from_json_str(json, "mixed.json").unwrap();
    assert!(!l.is_landmark_based());
    assert_eq!(MarkerLayout::from_json_str(&l.to_json(), "again").unwrap(), l);
    let r = l.for_model(BodyModel::builtin()).unwrap();
    assert_eq!(r.markers[0].vertex(), Some(12));
    // the knee point lies lateral of the left knee joint
    let knee = BodyModel::builtin().rest_joints()[4];
    let b = BodyModel::builtin().v_template()[r.markers[1].vertex().unwrap() as usize];
    assert!(b[0] > knee[0] + 0.03 && (b[1] - knee[1]).abs() < 0.05, "{b:?}");
    for (bad, what) in [
        (
            r#"{"name":"x","markers":[{"name":"Q","joint":"left_kne","at":[0,0,0],"offset":0}]}"#,
            "left_kne",
        ),
        (r#"{"name":"x","markers":[{"name":"Q","landmark":"nose_tip","offset":0}]}"#, "nose_tip"),
    ] {
        let e = MarkerLayout::from_json_str(bad, "bad.json").unwrap_err().to_string();
        assert!(e.contains(what) && e.contains("Q") && e.contains("bad.json"), "{e}");
    }
}
