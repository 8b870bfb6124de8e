//! The built-in marker layout: the 43 CSM names, on the built-in body, each marker just
//! outside the skin; and user layouts load from JSON.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::winding_number;
use lingo_body::default_body::generate_builtin_layout;
use lingo_body::{BodyModel, BodyParams, MarkerLayout};

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Distance from p to triangle abc (Ericson, closest point on triangle).
fn point_triangle_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    let at = |s: f64, t: f64| {
        [a[0] + s * ab[0] + t * ac[0], a[1] + s * ab[1] + t * ac[1], a[2] + s * ab[2] + t * ac[2]]
    };
    let q = if d1 <= 0.0 && d2 <= 0.0 {
        a
    } else {
        let bp = sub(p, b);
        let d3 = dot(ab, bp);
        let d4 = dot(ac, bp);
        let cp = sub(p, c);
        let d5 = dot(ab, cp);
        let d6 = dot(ac, cp);
        let vc = d1 * d4 - d3 * d2;
        let vb = d5 * d2 - d1 * d6;
        let va = d3 * d6 - d5 * d4;
        if d3 >= 0.0 && d4 <= d3 {
            b
        } else if d6 >= 0.0 && d5 <= d6 {
            c
        } else if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            at(d1 / (d1 - d3), 0.0)
        } else if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            at(0.0, d2 / (d2 - d6))
        } else if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            [b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])]
        } else {
            let den = 1.0 / (va + vb + vc);
            at(vb * den, vc * den)
        }
    };
    norm(sub(p, q))
}

fn surface_distance(v: &[[f64; 3]], f: &[[u32; 3]], p: [f64; 3]) -> f64 {
    f.iter()
        .map(|t| point_triangle_distance(p, v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]))
        .fold(f64::INFINITY, f64::min)
}

fn csm_names() -> Vec<String> {
    let path = "/usr/share/assimp/models/CSM/ThomasFechten.csm";
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let mut lines = text.lines();
            while let Some(l) = lines.next() {
                if l.trim() == "$Order" {
                    return lines.next().unwrap().split_whitespace().map(String::from).collect();
                }
            }
            panic!("no $Order line in {path}");
        }
        // the Debian package is absent (a failure under CI): the list documented in DATA.md
        Err(_) => {
            lingo_testdata::missing(path, lingo_testdata::ASSIMP_TESTMODELS);
            "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC LSHO LUPA LELB LFRM LWRA LWRB LFIN \
                   RSHO RUPA RELB RFRM RWRA RWRB RFIN LFWT RFWT LPel RPel LBWT RBWT LTHI LKNE LSHN \
                   LANK LHEL LTOE LMT5 RTHI RKNE RSHN RANK RHEL RTOE RMT5"
                .split_whitespace()
                .map(String::from)
                .collect()
        }
    }
}

#[test]
fn builtin_layout_has_exactly_the_43_csm_names_in_order() {
    let names = csm_names();
    assert_eq!(names.len(), 43);
    let layout = MarkerLayout::builtin();
    assert_eq!(layout.names(), names.iter().map(String::as_str).collect::<Vec<_>>());
}

#[test]
fn builtin_layout_asset_matches_its_generator() {
    let generated = generate_builtin_layout();
    if std::env::var_os("LINGO_BODY_WRITE_ASSETS").is_some() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/builtin_markers.json");
        std::fs::write(path, generated.to_json() + "\n").unwrap();
    }
    assert_eq!(&generated, MarkerLayout::builtin());
}

#[test]
fn builtin_markers_sit_just_outside_the_skin_at_rest_and_posed() {
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let bound = layout.bind(model).unwrap();
    let mut pose = vec![0.0; 165];
    pose[3 * 16 + 2] = -1.2; // left shoulder down
    pose[3 * 17 + 2] = 1.2; // right shoulder down
    pose[3 * 4] = 0.6; // left knee bend
    for pose in [vec![0.0; 165], pose] {
        let out =
            model.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.3, 0.0, -0.2] }).unwrap();
        let positions = bound.positions(&out.vertices).unwrap();
        for (m, p) in layout.markers.iter().zip(&positions) {
            let w = winding_number(&out.vertices, model.faces(), *p);
            assert!(w.abs() < 0.5, "marker {} is inside the body (winding {w})", m.name);
            let d = surface_distance(&out.vertices, model.faces(), *p);
            assert!(d > 0.004 && d < 0.02, "marker {} is {d} m from the skin", m.name);
        }
    }
}

#[test]
fn builtin_markers_are_on_the_expected_body_regions() {
    let model = BodyModel::builtin();
    let v = model.v_template();
    let j = model.rest_joints();
    let layout = MarkerLayout::builtin();
    let pos = |n: &str| {
        v[layout.markers.iter().find(|m| m.name == n).unwrap().vertex().unwrap() as usize]
    };
    // heads markers above the neck joint, front ones in front of the head joint
    for n in ["LFHD", "RFHD"] {
        assert!(pos(n)[1] > j[15][1] && pos(n)[2] > j[15][2] + 0.05, "{n}");
    }
    for n in ["LBHD", "RBHD", "C7", "T10", "RBAC", "LBWT", "RBWT"] {
        assert!(pos(n)[2] < -0.05, "{n} should be on the back");
    }
    for n in ["CLAV", "STRN", "LFWT", "RFWT"] {
        assert!(pos(n)[2] > 0.05, "{n} should be on the front");
    }
    // left markers on the left (+x), right ones on the right
    for m in &layout.markers {
        let x = v[m.vertex().unwrap() as usize][0];
        if m.name.starts_with('L') {
            assert!(x > 0.02, "{} at x={x}", m.name);
        } else if m.name.starts_with('R') {
            assert!(x < -0.02, "{} at x={x}", m.name);
        }
    }
    // heel behind the ankle, toe in front, knee marker lateral of the knee joint
    assert!(pos("LHEL")[2] < j[7][2] - 0.05);
    assert!(pos("LTOE")[2] > j[7][2] + 0.08);
    assert!(pos("LKNE")[0] > j[4][0] + 0.03);
    assert!(pos("LANK")[0] > j[7][0] + 0.02);
    // wrist markers either side of the wrist joint (thumb side forward)
    assert!(pos("LWRA")[2] > j[20][2] && pos("LWRB")[2] < j[20][2]);
}

#[test]
fn user_layout_round_trips_through_json_and_is_checked_against_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("layout.json");
    let layout = MarkerLayout {
        name: "two".into(),
        model: "builtin".into(),
        description: String::new(),
        markers: vec![
            lingo_body::MarkerSpec::on_vertex("A", 3, 0.01),
            lingo_body::MarkerSpec::on_vertex("B", 7, 0.0),
        ],
    };
    std::fs::write(&path, layout.to_json()).unwrap();
    let back = MarkerLayout::load(&path).unwrap();
    assert_eq!(back, layout);
    // a zero offset puts the marker exactly on its vertex
    let model = BodyModel::builtin();
    let b = back.bind(model).unwrap();
    let p = b.positions(model.v_template()).unwrap();
    assert_eq!(p[1], model.v_template()[7]);
    // an out-of-range vertex is an error naming the marker
    let bad = MarkerLayout {
        markers: vec![lingo_body::MarkerSpec::on_vertex("FAR", 1_000_000, 0.0)],
        ..layout.clone()
    };
    let err = bad.bind(model).unwrap_err().to_string();
    assert!(err.contains("FAR"), "{err}");
    // duplicate names are rejected
    let dup = r#"{"name":"d","markers":[{"name":"X","vertex":1,"offset":0.0},{"name":"X","vertex":2,"offset":0.0}]}"#;
    let err = MarkerLayout::from_json_str(dup, "dup.json").unwrap_err().to_string();
    assert!(err.contains("dup.json") && err.contains("`X`"), "{err}");
}

#[test]
fn partial_marker_posing_matches_full_mesh_placement() {
    let model = BodyModel::builtin();
    let bound = MarkerLayout::builtin().bind(model).unwrap();
    let mut pose = vec![0.0; 165];
    for (i, p) in pose.iter_mut().enumerate() {
        *p = ((i as f64) * 1.3).sin() * 0.3;
    }
    let params = BodyParams { betas: &[0.4, -0.2], pose: &pose, trans: [1.0, 0.0, 0.5] };
    let full = model.skin(&params).unwrap();
    let want = bound.positions(&full.vertices).unwrap();
    let mut ws = model.workspace();
    let mut got = Vec::new();
    bound.pose_into(model, &params, &mut ws, &mut got).unwrap();
    assert_eq!(got.len(), 43);
    for (a, b) in got.iter().zip(&want) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-12);
        }
    }
    assert!(bound.positions(&full.vertices[..10]).is_err());
}
