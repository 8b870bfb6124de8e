//! Retargeting the CMU BVH clip 01_01 to the built-in body: on every frame, every mapped body
//! bone points where the BVH bone points, the hip axis matches, and the hip midpoint sits at
//! the BVH's scaled by the leg-length ratio. BVH world positions come from a forward
//! kinematics written here, independent of the crate's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lingo_body::bvh::{Bvh, CMU_BVH_DIR, CMU_UNIT_M, Channel};
use lingo_body::retarget::retarget_bvh;
use lingo_body::{BodyModel, BodyParams};
use nalgebra::{Rotation3, Vector3};

/// The CMU clip, or `None` after the missing-data note (a failure under CI).
fn load(file: &str) -> Option<Bvh> {
    let path = format!("{CMU_BVH_DIR}/{file}");
    lingo_testdata::existing(&path, lingo_testdata::ASSIMP_TESTMODELS)?;
    Some(Bvh::parse(&std::fs::read_to_string(&path).unwrap(), &path).unwrap())
}

/// World positions of every joint plus a trailing entry per End Site, keyed by name
/// (`<joint>/end` for End Sites).
fn world(b: &Bvh, frame: usize) -> std::collections::HashMap<String, Vector3<f64>> {
    let mut pos: Vec<Vector3<f64>> = Vec::new();
    let mut rot: Vec<Rotation3<f64>> = Vec::new();
    let mut out = std::collections::HashMap::new();
    let v = &b.frames[frame];
    for j in &b.joints {
        let mut t = Vector3::new(j.offset[0], j.offset[1], j.offset[2]);
        let mut r = Rotation3::identity();
        for (k, c) in j.channels.iter().enumerate() {
            let x = v[j.first_channel + k];
            let a = x.to_radians();
            match c {
                Channel::Xposition => t.x += x,
                Channel::Yposition => t.y += x,
                Channel::Zposition => t.z += x,
                Channel::Xrotation => r *= Rotation3::from_euler_angles(a, 0.0, 0.0),
                Channel::Yrotation => r *= Rotation3::from_euler_angles(0.0, a, 0.0),
                Channel::Zrotation => r *= Rotation3::from_euler_angles(0.0, 0.0, a),
            }
        }
        let (p, r) = match j.parent {
            Some(pi) => (pos[pi] + rot[pi] * t, rot[pi] * r),
            None => (t, r),
        };
        if let Some(e) = j.end_site {
            out.insert(format!("{}/end", j.name), p + r * Vector3::new(e[0], e[1], e[2]));
        }
        out.insert(j.name.clone(), p);
        pos.push(p);
        rot.push(r);
    }
    out
}

fn angle_deg(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    a.normalize().dot(&b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// (body joint, body child, BVH start, BVH end): the bones that carry the motion.
const BONES: [(usize, usize, &str, &str); 22] = [
    (1, 4, "LeftUpLeg", "LeftLeg"),
    (4, 7, "LeftLeg", "LeftFoot"),
    (7, 10, "LeftFoot", "LeftToeBase"),
    (2, 5, "RightUpLeg", "RightLeg"),
    (5, 8, "RightLeg", "RightFoot"),
    (8, 11, "RightFoot", "RightToeBase"),
    (3, 6, "Hips", "Spine"),
    (6, 9, "Spine", "Spine1"),
    (9, 12, "Spine1", "Neck1"),
    (12, 15, "Neck1", "Head"),
    (13, 16, "LeftShoulder", "LeftArm"),
    (16, 18, "LeftArm", "LeftForeArm"),
    (18, 20, "LeftForeArm", "LeftHand"),
    (20, 28, "LeftHand", "LFingers"),
    (14, 17, "RightShoulder", "RightArm"),
    (17, 19, "RightArm", "RightForeArm"),
    (19, 21, "RightForeArm", "RightHand"),
    (21, 43, "RightHand", "RFingers"),
    // the pelvis: lateral hip axis
    (2, 1, "RightUpLeg", "LeftUpLeg"),
    // head and toes: their SMPL-X axis is the parent bone, rotated onto the BVH leaf bone
    (12, 15, "Head", "Head/end"),
    (7, 10, "LeftToeBase", "LeftToeBase/end"),
    (8, 11, "RightToeBase", "RightToeBase/end"),
];

#[test]
fn retargeted_bones_follow_the_bvh_on_every_frame() {
    let Some(bvh) = load("01_01.bvh") else { return };
    let model = BodyModel::builtin();
    let clip = retarget_bvh(&bvh, model).unwrap();
    assert_eq!(clip.len(), bvh.frames.len());
    assert!((clip.fps - 120.0).abs() < 0.01);
    assert_eq!(clip.name, "01_01");

    let rest = model.rest_joints();
    let len = |a: usize, b: usize| (Vector3::from(rest[a]) - Vector3::from(rest[b])).norm();
    let body_leg = 0.5 * (len(1, 4) + len(4, 7) + len(2, 5) + len(5, 8));
    let w0 = world(&bvh, 0);
    let blen = |a: &str, b: &str| (w0[a] - w0[b]).norm();
    let bvh_leg = 0.5
        * (blen("LeftUpLeg", "LeftLeg")
            + blen("LeftLeg", "LeftFoot")
            + blen("RightUpLeg", "RightLeg")
            + blen("RightLeg", "RightFoot"));
    // the CMU unit is about right: subject 01's legs are 0.7-0.95 m
    assert!((0.7..0.95).contains(&(bvh_leg * CMU_UNIT_M)), "{}", bvh_leg * CMU_UNIT_M);
    let scale = body_leg / bvh_leg;

    let mut ws = model.workspace();
    let mut worst = vec![0.0f64; BONES.len()];
    let mut worst_mid = 0.0f64;
    let mut max_knee = 0.0f64;
    for f in 0..clip.len() {
        let params = BodyParams { betas: &[], pose: &clip.poses[f], trans: clip.trans[f] };
        model.pose_joints_into(&params, &mut ws).unwrap();
        let j = |i: usize| Vector3::from(ws.joints()[i]);
        let w = world(&bvh, f);
        for (k, &(a, b, ba, bb)) in BONES.iter().enumerate() {
            let body_dir = if ba.ends_with("/end") || bb.ends_with("/end") {
                // leaf bones: the parent's rest bone as carried by the leaf joint's rotation
                let g = ws.joint_transforms()[b].rot;
                g * (Vector3::from(rest[b]) - Vector3::from(rest[a]))
            } else {
                j(b) - j(a)
            };
            worst[k] = worst[k].max(angle_deg(body_dir, w[bb] - w[ba]));
        }
        max_knee = max_knee.max(angle_deg(j(4) - j(1), j(7) - j(4)));
        let mid = 0.5 * (j(1) + j(2));
        let bmid = 0.5 * (w["LeftUpLeg"] + w["RightUpLeg"]) * scale;
        worst_mid = worst_mid.max((mid - bmid).norm());
    }
    eprintln!("worst bone angles (deg): {worst:.4?}; hip midpoint {worst_mid:.2e} m");
    for (k, b) in BONES.iter().enumerate() {
        assert!(worst[k] < 2.0, "bone {b:?}: worst angle {:.3} deg", worst[k]);
    }
    assert!(worst_mid < 1e-6, "hip midpoint off by {worst_mid} m");
    // the clip is not a still pose: the knees bend and the root travels
    assert!(max_knee > 30.0, "max knee flexion {max_knee} deg");
    let (a, b) = (clip.trans[0], clip.trans[clip.len() - 1]);
    let travel = ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!(travel > 0.5, "root travel {travel} m");
}

#[test]
fn retargeted_clip_stands_on_its_feet() {
    let Some(bvh) = load("01_01.bvh") else { return };
    let model = BodyModel::builtin();
    let clip = retarget_bvh(&bvh, model).unwrap();
    // frame 0 of 01_01 is a standing pose: the pelvis is upright over the feet, about a
    // leg length above the lowest joint
    let mut ws = model.workspace();
    let params = BodyParams { betas: &[], pose: &clip.poses[0], trans: clip.trans[0] };
    model.pose_joints_into(&params, &mut ws).unwrap();
    let j = ws.joints();
    let lowest = j.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let rest = model.rest_joints();
    let rest_height = rest[0][1] - rest.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    let height = j[0][1] - lowest;
    assert!((height - rest_height).abs() < 0.1 * rest_height, "{height} vs rest {rest_height}");
    let up = Vector3::from(j[12]) - Vector3::from(j[0]);
    assert!(angle_deg(up, Vector3::y()) < 25.0, "trunk tilt {}", angle_deg(up, Vector3::y()));
}

#[test]
fn a_missing_joint_is_named() {
    let Some(bvh) = load("01_01.bvh") else { return };
    let mut b = bvh.clone();
    let i = b.joint_index("LeftForeArm").unwrap();
    b.joints[i].name = "LeftElbowX".into();
    let e = retarget_bvh(&b, BodyModel::builtin()).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("LeftForeArm") && msg.contains("01_01"), "{msg}");
    let mut empty = bvh;
    empty.frames.clear();
    let msg = retarget_bvh(&empty, BodyModel::builtin()).unwrap_err().to_string();
    assert!(msg.contains("no frames"), "{msg}");
}

#[test]
fn walk_cycle_loops_alternates_the_feet_and_stands_on_the_floor() {
    if load("01_03.bvh").is_none() {
        return;
    }
    let model = BodyModel::builtin();
    let w = lingo_body::retarget::cmu_walk_cycle(CMU_BVH_DIR, model, &[]).unwrap();
    let c = &w.clip;
    let dur = c.duration_s();
    assert!((0.8..=1.4).contains(&dur), "cycle {dur} s");
    assert!((0.5..1.5).contains(&w.speed_m_s), "speed {}", w.speed_m_s);
    let mut ws = model.workspace();
    let mut lowest = f64::INFINITY;
    let (mut ahead, mut behind) = (0.0f64, 0.0f64);
    let mut joints = Vec::new();
    for f in 0..c.len() {
        let params = BodyParams { betas: &[], pose: &c.poses[f], trans: c.trans[f] };
        model.skin_into(&params, &mut ws).unwrap();
        lowest = ws.vertices().iter().map(|v| v[1]).fold(lowest, f64::min);
        let j = ws.joints();
        let d = j[7][2] - j[8][2]; // left ankle ahead (+Z) of the right one
        ahead = ahead.max(d);
        behind = behind.min(d);
        // facing +Z: the hip axis points along +X (left)
        let lat = Vector3::from(j[1]) - Vector3::from(j[2]);
        assert!(angle_deg(Vector3::new(lat.x, 0.0, lat.z), Vector3::x()) < 30.0, "frame {f}");
        joints.push(j.to_vec());
    }
    assert!(lowest <= 1e-9 && lowest > -0.02, "lowest vertex {lowest}");
    assert!(ahead > 0.15 && behind < -0.15, "feet {ahead} / {behind}");
    // the loop is closed: the last frame is the first, and the cycle does move
    let dist = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| (Vector3::from(*p) - Vector3::from(*q)).norm())
            .fold(0.0, f64::max)
    };
    let close = dist(&joints[0], &joints[c.len() - 1]);
    let mid = dist(&joints[0], &joints[c.len() / 2]);
    assert!(close < 1e-9 && mid > 0.1, "loop gap {close} m vs half-cycle {mid} m");
    eprintln!(
        "walk cycle {dur:.3} s at {:.2} m/s, loop cost {:.3}, gap {close:.3} m",
        w.speed_m_s, w.loop_cost
    );
}

#[test]
fn library_stands_still_and_turns_both_ways() {
    if load("01_01.bvh").is_none() {
        return;
    }
    let model = BodyModel::builtin();
    let lib = lingo_body::retarget::MotionLibrary::load_cmu(CMU_BVH_DIR, model, &[]).unwrap();
    let rest = model.rest_joints();
    let pelvis = |c: &lingo_body::clip::MotionClip, f: usize| {
        Vector3::from(rest[0]) + Vector3::from(c.trans[f])
    };
    for c in [&lib.stand, &lib.turn_right, &lib.turn_left] {
        let p0 = pelvis(c, 0);
        assert!(p0.x.abs() < 1e-9 && p0.z.abs() < 1e-9, "{}: {p0:?}", c.name);
        assert!(c.heading(0).abs() < 1e-9, "{}", c.name);
        let far = (0..c.len()).map(|f| (pelvis(c, f) - p0).xz().norm()).fold(0.0, f64::max);
        assert!(far < 0.5, "{} wanders {far} m", c.name);
    }
    assert!(lib.stand.duration_s() > 1.0);
    // accumulated heading change, frame to frame
    let turn = |c: &lingo_body::clip::MotionClip| {
        (1..c.len())
            .map(|f| {
                let mut d = c.heading(f) - c.heading(f - 1);
                d -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
                d
            })
            .sum::<f64>()
    };
    let (r, l, s) = (turn(&lib.turn_right), turn(&lib.turn_left), turn(&lib.stand));
    eprintln!(
        "turns: right {:.1} deg, left {:.1} deg, stand {:.1} deg",
        r.to_degrees(),
        l.to_degrees(),
        s.to_degrees()
    );
    assert!((r.to_degrees() + 180.0).abs() < 40.0, "right turn {}", r.to_degrees());
    assert!((l.to_degrees() - 180.0).abs() < 40.0, "left turn {}", l.to_degrees());
    assert!(s.to_degrees().abs() < 15.0, "standing turns {}", s.to_degrees());
}
