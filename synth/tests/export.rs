//! The exporters against independent readers: the BVH read back by `lingo_body::bvh` matches
//! the body's forward kinematics; the AMASS npz reads back through the project's npz reader
//! and numpy; the motion GLB loads with the `gltf` crate, its skin evaluated from the glTF data
//! alone matches `BodyModel::skin`, and the Khronos validator reports no error.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::HashMap;
use std::path::Path;

use lingo_body::bvh::Bvh;
use lingo_body::joints::{JOINT_NAMES, NUM_JOINTS, POSE_LEN};
use lingo_body::npz::NpzIn;
use lingo_body::{BodyModel, BodyParams};
use lingo_scene::Scene;
use lingo_synth::export::AMASS_NUM_BETAS;
use lingo_synth::{
    BvhUnit, ExportError, ObjectTrack, SmplxMotion, write_amass_npz, write_bvh, write_motion_glb,
};
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

const FPS: f64 = 30.0;

/// A deterministic value in [-1, 1) (SplitMix64 of `seed`).
fn noise(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Frames of varied poses: random axis-angles up to 1.2 rad per component on every joint,
/// plus frames at the Z-X-Y poles (x = ±90°) and near half turns, a moving root, 10 betas.
fn varied_motion(frames: usize) -> SmplxMotion {
    let mut poses = Vec::with_capacity(frames);
    let mut trans = Vec::with_capacity(frames);
    for f in 0..frames {
        let mut pose = [0.0; POSE_LEN];
        for (k, p) in pose.iter_mut().enumerate() {
            *p = 1.2 * noise((f * POSE_LEN + k) as u64);
        }
        match f % 4 {
            1 => {
                // poles of Z-X-Y: pure ±90° about X on some joints
                for j in [0, 4, 18, 26] {
                    pose[3 * j..3 * j + 3].copy_from_slice(&[
                        std::f64::consts::FRAC_PI_2,
                        0.0,
                        0.0,
                    ]);
                }
                pose[3 * 19..3 * 19 + 3].copy_from_slice(&[-std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
            }
            2 => {
                // near half turns
                pose[3 * 16..3 * 16 + 3].copy_from_slice(&[0.0, 3.1, 0.0]);
                pose[3 * 2..3 * 2 + 3].copy_from_slice(&[1.8, -2.2, 0.9]);
            }
            _ => {}
        }
        poses.push(pose);
        trans.push([0.3 * noise(10_000 + f as u64), 0.05 * f as f64, -0.02 * f as f64]);
    }
    let betas = (0..10).map(|b| 1.5 * noise(20_000 + b)).collect();
    SmplxMotion { fps: FPS, betas, gender: "neutral".into(), poses, trans }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A missing independent checker: a failure under CI, elsewhere a printed skip.
#[track_caller]
fn skip(what: &str) {
    lingo_testdata::missing(what, ".ci/run installs numpy and the Khronos gltf-validator");
}

// ---------------------------------------------------------------------------------------
// BVH

#[test]
fn bvh_round_trip_matches_body_forward_kinematics() {
    let body = BodyModel::builtin();
    let motion = varied_motion(16);
    let dir = tempfile::tempdir().unwrap();
    for unit in [BvhUnit::Metres, BvhUnit::Centimetres] {
        let path = dir.path().join(format!("motion_{unit:?}.bvh"));
        write_bvh(&path, &motion, body, unit).unwrap();
        let bvh = Bvh::load(&path).unwrap();
        assert_eq!(bvh.joints.len(), NUM_JOINTS);
        assert_eq!(bvh.frames.len(), motion.len());
        assert!((bvh.fps() - FPS).abs() < 1e-9, "fps {}", bvh.fps());
        assert_eq!(bvh.num_channels(), 6 + 3 * (NUM_JOINTS - 1));
        let idx: Vec<usize> = JOINT_NAMES.iter().map(|n| bvh.joint_index(n).unwrap()).collect();
        for (j, p) in body.parents().iter().enumerate() {
            assert_eq!(
                bvh.joints[idx[j]].parent,
                p.map(|p| idx[p]),
                "parent of {}",
                JOINT_NAMES[j]
            );
        }
        let (pos_err, rot_err) = bvh_errors(&bvh, &idx, &motion, body, unit.per_metre());
        println!(
            "bvh {unit:?}: {} frames x 55 joints, max joint position error {pos_err:.2e} m, \
             max world rotation error {rot_err:.2e}",
            motion.len()
        );
        assert!(pos_err < 1e-4, "{unit:?}: joint position error {pos_err} m");
        assert!(rot_err < 1e-5, "{unit:?}: joint rotation error {rot_err}");
    }
}

/// Largest joint position error (metres) and world rotation error (max abs matrix entry)
/// of the BVH's forward kinematics against the body's.
fn bvh_errors(
    bvh: &Bvh,
    idx: &[usize],
    motion: &SmplxMotion,
    body: &BodyModel,
    per_metre: f64,
) -> (f64, f64) {
    let mut ws = body.workspace();
    let (mut pos_err, mut rot_err) = (0.0f64, 0.0f64);
    for f in 0..motion.len() {
        let params =
            BodyParams { betas: &motion.betas, pose: &motion.poses[f], trans: motion.trans[f] };
        body.pose_joints_into(&params, &mut ws).unwrap();
        let got = bvh.pose(f).unwrap();
        for (j, &b) in idx.iter().enumerate() {
            let p = got.positions[b].map(|x| x / per_metre);
            pos_err = pos_err.max(dist(p, ws.joints()[j]));
            let d = got.rotations[b] - ws.joint_transforms()[j].rot;
            rot_err = rot_err.max(d.abs().max());
        }
    }
    (pos_err, rot_err)
}

#[test]
fn bvh_text_follows_the_documented_layout() {
    let body = BodyModel::builtin();
    let motion = varied_motion(2);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.bvh");
    write_bvh(&path, &motion, body, BvhUnit::Centimetres).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let head: Vec<&str> = text.lines().take(5).map(str::trim).collect();
    assert_eq!(
        head,
        [
            "HIERARCHY",
            "ROOT pelvis",
            "{",
            "OFFSET 0.000000 0.000000 0.000000",
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        ]
    );
    assert!(text.contains("\nFrames: 2\nFrame Time: 0.0333333"));
    // feet, jaw, two eyes and ten finger tips are the leaves
    assert_eq!(text.matches("End Site").count(), 15);
    // the first value is the pelvis x in centimetres
    let rest = body.shaped_joints(&motion.betas).unwrap();
    let first_frame =
        text.lines().find(|l| l.starts_with(|c: char| c == '-' || c.is_ascii_digit()));
    let x0: f64 = first_frame.unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!((x0 - 100.0 * (rest[0][0] + motion.trans[0][0])).abs() < 1e-5);
}

#[test]
fn bad_motions_are_refused_naming_frame_and_field() {
    let body = BodyModel::builtin();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.bvh");
    let mut empty = varied_motion(1);
    empty.poses.clear();
    empty.trans.clear();
    let e = write_bvh(&path, &empty, body, BvhUnit::Metres).unwrap_err();
    assert!(matches!(e, ExportError::Empty { .. }), "{e}");
    assert!(e.to_string().contains("bad.bvh"), "{e}");

    let mut nan = varied_motion(5);
    nan.poses[3][3 * 18 + 1] = f64::NAN;
    let e = write_bvh(&path, &nan, body, BvhUnit::Metres).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("frame 3") && msg.contains("left_elbow y"), "{msg}");

    let mut inf = varied_motion(5);
    inf.trans[4][1] = f64::INFINITY;
    let msg = write_amass_npz(dir.path().join("bad.npz"), &inf).unwrap_err().to_string();
    assert!(msg.contains("frame 4") && msg.contains("trans[1]"), "{msg}");

    let mut short = varied_motion(5);
    short.trans.pop();
    let msg = write_bvh(&path, &short, body, BvhUnit::Metres).unwrap_err().to_string();
    assert!(msg.contains("`trans`") && msg.contains("4 frames"), "{msg}");

    let mut fps = varied_motion(2);
    fps.fps = 0.0;
    let msg = write_bvh(&path, &fps, body, BvhUnit::Metres).unwrap_err().to_string();
    assert!(msg.contains("`fps`"), "{msg}");

    let mut betas = varied_motion(2);
    betas.betas = vec![0.1; body.num_betas() + 1];
    let e = write_bvh(&path, &betas, body, BvhUnit::Metres).unwrap_err();
    assert!(matches!(e, ExportError::Body { .. }), "{e}");

    let mut gender = varied_motion(2);
    gender.gender = "robot".into();
    let msg = write_amass_npz(dir.path().join("g.npz"), &gender).unwrap_err().to_string();
    assert!(msg.contains("`gender`") && msg.contains("robot"), "{msg}");
    assert!(!path.exists(), "nothing is written for a refused motion");
}

// ---------------------------------------------------------------------------------------
// AMASS npz

#[test]
fn amass_npz_reads_back_with_the_project_reader() {
    let motion = varied_motion(7);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.npz");
    write_amass_npz(&path, &motion).unwrap();
    let mut npz = NpzIn::open(&path).unwrap();
    let n = motion.len() as u64;
    let poses = npz.read_f64("poses").unwrap().unwrap();
    assert_eq!(poses.shape, [n, POSE_LEN as u64]);
    assert_eq!(poses.data, motion.poses.iter().flatten().copied().collect::<Vec<_>>());
    let trans = npz.read_f64("trans").unwrap().unwrap();
    assert_eq!(trans.shape, [n, 3]);
    assert_eq!(trans.data, motion.trans.iter().flatten().copied().collect::<Vec<_>>());
    let betas = npz.read_f64("betas").unwrap().unwrap();
    assert_eq!(betas.shape, [AMASS_NUM_BETAS as u64]);
    assert_eq!(&betas.data[..10], &motion.betas[..]);
    assert!(betas.data[10..].iter().all(|&b| b == 0.0));
    for (key, descr) in [("poses", "<f8"), ("trans", "<f8"), ("betas", "<f8")] {
        assert_eq!(npz.descr(key).unwrap().unwrap(), descr, "{key}");
    }
    assert_eq!(npz.descr("mocap_frame_rate").unwrap().unwrap(), "<f8");
    assert_eq!(npz.descr("gender").unwrap().unwrap(), "<U7");
    assert_eq!(npz.descr("surface_model_type").unwrap().unwrap(), "<U5");
    let gender = npz.read_strings("gender").unwrap().unwrap();
    assert_eq!(
        (gender.shape.as_slice(), gender.data.as_slice()),
        (&[][..], &["neutral".to_string()][..])
    );
    let model = npz.read_strings("surface_model_type").unwrap().unwrap();
    assert_eq!(model.data, ["smplx"]);
    let rate = npz.read_f64("mocap_frame_rate").unwrap().unwrap();
    assert_eq!((rate.shape.len(), rate.data.as_slice()), (0, &[FPS][..]));
    assert_eq!(npz.read_i64("num_betas").unwrap().unwrap().data, [16]);
    let hands = npz.read_f64("pose_hand").unwrap().unwrap();
    assert_eq!(hands.shape, [n, 90]);
    assert_eq!(hands.data[..90], motion.poses[0][75..]);
}

#[test]
fn amass_npz_betas_are_cut_to_sixteen() {
    let mut motion = varied_motion(1);
    motion.betas = (0..20).map(f64::from).collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.npz");
    write_amass_npz(&path, &motion).unwrap();
    let betas = NpzIn::open(&path).unwrap().read_f64("betas").unwrap().unwrap();
    assert_eq!(betas.data, (0..16).map(f64::from).collect::<Vec<_>>());
}

const NUMPY_CHECK: &str = r#"
import json, sys
import numpy as np
d = np.load(sys.argv[1])  # allow_pickle=False: no object arrays
out = {k: [str(d[k].dtype), list(d[k].shape)] for k in d.files}
out["gender="] = str(d["gender"])
out["surface_model_type="] = str(d["surface_model_type"])
out["mocap_frame_rate="] = float(d["mocap_frame_rate"])
out["poses[2,47]="] = float(d["poses"][2, 47])
out["trans[6,2]="] = float(d["trans"][6, 2])
print(json.dumps(out))
"#;

#[test]
fn amass_npz_loads_in_numpy() {
    if std::process::Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .map_or(true, |o| !o.status.success())
    {
        return skip("numpy is not importable by python3 (pip install numpy)");
    }
    let motion = varied_motion(7);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.npz");
    write_amass_npz(&path, &motion).unwrap();
    let out = std::process::Command::new("python3")
        .args(["-c", NUMPY_CHECK])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success(), "numpy: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("numpy sees: {v}");
    let expect = |key: &str, dtype: &str, shape: &[u64]| {
        assert_eq!(v[key][0], dtype, "{key}");
        assert_eq!(v[key][1], serde_json::json!(shape), "{key}");
    };
    expect("poses", "float64", &[7, 165]);
    expect("trans", "float64", &[7, 3]);
    expect("betas", "float64", &[16]);
    expect("gender", "<U7", &[]);
    expect("surface_model_type", "<U5", &[]);
    expect("mocap_frame_rate", "float64", &[]);
    expect("num_betas", "int64", &[]);
    expect("root_orient", "float64", &[7, 3]);
    expect("pose_body", "float64", &[7, 63]);
    expect("pose_eye", "float64", &[7, 6]);
    assert_eq!(v["gender="], "neutral");
    assert_eq!(v["surface_model_type="], "smplx");
    assert_eq!(v["mocap_frame_rate="], FPS);
    assert_eq!(v["poses[2,47]="], motion.poses[2][47]);
    assert_eq!(v["trans[6,2]="], motion.trans[6][2]);
}

// ---------------------------------------------------------------------------------------
// glTF

/// The living room with the cup carried up and turned about Y, the phone spun about a
/// slanted axis.
fn scene_and_tracks(frames: usize) -> (Scene, Vec<ObjectTrack>) {
    let scene = lingo_scene::builtin::load("living_room").unwrap();
    let spin = |axis: Vector3<f64>, f: usize| {
        let q =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 0.3 * f as f64);
        [q.i, q.j, q.k, q.w]
    };
    let cup = (0..frames).map(|f| (spin(Vector3::y(), f), [0.01 * f as f64, 0.02 * f as f64, 0.0]));
    let phone =
        (0..frames).map(|f| (spin(Vector3::new(1.0, 2.0, -0.5), f), [0.0, 0.0, -0.03 * f as f64]));
    let tracks = vec![
        ObjectTrack { id: "cup_0".into(), placement: cup.collect() },
        ObjectTrack { id: "phone_0".into(), placement: phone.collect() },
    ];
    (scene, tracks)
}

#[test]
fn motion_glb_loads_with_the_gltf_crate_and_is_deterministic() {
    let body = BodyModel::builtin();
    let motion = varied_motion(9);
    let (scene, tracks) = scene_and_tracks(motion.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.glb");
    write_motion_glb(&path, &scene, body, &motion, &tracks).unwrap();
    let again = dir.path().join("again.glb");
    write_motion_glb(&again, &scene, body, &motion, &tracks).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap(),
        "same input, same bytes"
    );

    let (doc, _, _) = gltf::import(&path).unwrap();
    let moved_meshes: usize =
        tracks.iter().map(|t| scene.object_meshes(&t.id).unwrap().len()).sum();
    let static_meshes = scene.meshes.len() - moved_meshes;
    assert_eq!(doc.skins().count(), 1);
    let skin = doc.skins().next().unwrap();
    assert_eq!(skin.joints().count(), NUM_JOINTS);
    let names: Vec<_> = skin.joints().map(|n| n.name().unwrap().to_string()).collect();
    assert_eq!(names, JOINT_NAMES);
    assert_eq!(doc.animations().count(), 1);
    let anim = doc.animations().next().unwrap();
    assert_eq!(anim.channels().count(), NUM_JOINTS + 1 + 2 * tracks.len());
    assert_eq!(doc.nodes().count(), static_meshes + tracks.len() + moved_meshes + 1 + NUM_JOINTS);
    assert_eq!(doc.meshes().count(), static_meshes + moved_meshes + 1);
    let scene_roots = doc.default_scene().unwrap().nodes().count();
    assert_eq!(scene_roots, static_meshes + tracks.len() + 2);
    println!(
        "glb: {} bytes, {} nodes, {} meshes, 1 skin of 55 joints, 1 animation of {} channels",
        std::fs::metadata(&path).unwrap().len(),
        doc.nodes().count(),
        doc.meshes().count(),
        anim.channels().count()
    );
}

/// Every node's local matrix at key frame `frame`: the node's TRS, overridden by the
/// animation's outputs at that key.
fn local_matrices(
    doc: &gltf::Document,
    buffers: &[gltf::buffer::Data],
    frame: usize,
) -> Vec<Matrix4<f64>> {
    let mut trs: Vec<([f32; 3], [f32; 4], [f32; 3])> =
        doc.nodes().map(|n| n.transform().decomposed()).collect();
    for anim in doc.animations() {
        for ch in anim.channels() {
            let node = ch.target().node().index();
            let reader = ch.reader(|b| Some(&buffers[b.index()]));
            let times: Vec<f32> = reader.read_inputs().unwrap().collect();
            assert!((f64::from(times[frame]) - frame as f64 / FPS).abs() < 1e-6);
            match reader.read_outputs().unwrap() {
                gltf::animation::util::ReadOutputs::Translations(mut t) => {
                    trs[node].0 = t.nth(frame).unwrap()
                }
                gltf::animation::util::ReadOutputs::Rotations(r) => {
                    trs[node].1 = r.into_f32().nth(frame).unwrap()
                }
                _ => panic!("only translation and rotation channels are written"),
            }
        }
    }
    trs.iter()
        .map(|(t, r, s)| {
            let q = UnitQuaternion::from_quaternion(Quaternion::new(
                f64::from(r[3]),
                f64::from(r[0]),
                f64::from(r[1]),
                f64::from(r[2]),
            ));
            let t = Vector3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
            let s = Vector3::new(f64::from(s[0]), f64::from(s[1]), f64::from(s[2]));
            Matrix4::new_translation(&t) * q.to_homogeneous() * Matrix4::new_nonuniform_scaling(&s)
        })
        .collect()
}

/// World matrices from local ones, walking down from the scene's roots.
fn world_matrices(doc: &gltf::Document, local: &[Matrix4<f64>]) -> Vec<Matrix4<f64>> {
    let mut world = vec![Matrix4::identity(); local.len()];
    let mut stack: Vec<(gltf::Node, Matrix4<f64>)> =
        doc.default_scene().unwrap().nodes().map(|n| (n, Matrix4::identity())).collect();
    while let Some((node, parent)) = stack.pop() {
        let m = parent * local[node.index()];
        world[node.index()] = m;
        stack.extend(node.children().map(|c| (c, m)));
    }
    world
}

fn apply(m: &Matrix4<f64>, p: [f32; 3]) -> [f64; 3] {
    let v = m * Vector4::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]), 1.0);
    [v.x, v.y, v.z]
}

/// The skinned body's vertices evaluated from the glTF alone: joint matrices
/// `world(joint) * inverseBind`, blended by JOINTS_0 / WEIGHTS_0.
fn skinned_vertices(
    doc: &gltf::Document,
    buffers: &[gltf::buffer::Data],
    world: &[Matrix4<f64>],
) -> Vec<[f64; 3]> {
    let node = doc.nodes().find(|n| n.skin().is_some()).unwrap();
    let skin = node.skin().unwrap();
    let ibm: Vec<Matrix4<f64>> = skin
        .reader(|b| Some(&buffers[b.index()]))
        .read_inverse_bind_matrices()
        .unwrap()
        .map(|c| Matrix4::from_fn(|r, k| f64::from(c[k][r])))
        .collect();
    let joint_mats: Vec<Matrix4<f64>> =
        skin.joints().zip(&ibm).map(|(j, b)| world[j.index()] * b).collect();
    let prim = node.mesh().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let positions = reader.read_positions().unwrap();
    let joints = reader.read_joints(0).unwrap().into_u16();
    let weights = reader.read_weights(0).unwrap().into_f32();
    positions
        .zip(joints)
        .zip(weights)
        .map(|((p, j), w)| {
            let mut m = Matrix4::zeros();
            for k in 0..4 {
                m += joint_mats[usize::from(j[k])] * f64::from(w[k]);
            }
            apply(&(world[node.index()].try_inverse().unwrap() * m), p)
        })
        .collect()
}

#[test]
fn motion_glb_skin_and_objects_evaluate_to_the_body_and_placements() {
    let body = BodyModel::builtin();
    let motion = varied_motion(9);
    let (scene, tracks) = scene_and_tracks(motion.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.glb");
    write_motion_glb(&path, &scene, body, &motion, &tracks).unwrap();
    let (doc, buffers, _) = gltf::import(&path).unwrap();
    let (mut body_err, mut object_err) = (0.0f64, 0.0f64);
    for frame in [0, 1, 2, 5, motion.len() - 1] {
        let world = world_matrices(&doc, &local_matrices(&doc, &buffers, frame));
        let got = skinned_vertices(&doc, &buffers, &world);
        let params = BodyParams {
            betas: &motion.betas,
            pose: &motion.poses[frame],
            trans: motion.trans[frame],
        };
        let want = body.skin(&params).unwrap().vertices;
        assert_eq!(got.len(), want.len());
        body_err = got.iter().zip(&want).fold(body_err, |e, (g, w)| e.max(dist(*g, *w)));
        object_err = object_err.max(object_error(&doc, &buffers, &world, &scene, &tracks, frame));
    }
    println!(
        "glb evaluated at 5 frames: body vertices max error {body_err:.2e} m ({} vertices), \
         object vertices max error {object_err:.2e} m",
        body.num_vertices()
    );
    assert!(body_err < 1e-4, "skinned body off by {body_err} m");
    assert!(object_err < 1e-4, "objects off by {object_err} m");
}

/// Largest distance between the objects' vertices from the glTF and `R p + t` of the scene's.
fn object_error(
    doc: &gltf::Document,
    buffers: &[gltf::buffer::Data],
    world: &[Matrix4<f64>],
    scene: &Scene,
    tracks: &[ObjectTrack],
    frame: usize,
) -> f64 {
    let by_name: HashMap<&str, gltf::Node> =
        doc.nodes().filter_map(|n| Some((n.name()?, n))).collect();
    let mut err = 0.0f64;
    for track in tracks {
        let (q, t) = track.placement[frame];
        let r = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        let object = &by_name[track.id.as_str()];
        for (child, mesh) in object.children().zip(scene.object_meshes(&track.id).unwrap()) {
            assert_eq!(child.name(), Some(mesh.name.as_str()));
            let prim = child.mesh().unwrap().primitives().next().unwrap();
            let local = prim.reader(|b| Some(&buffers[b.index()])).read_positions().unwrap();
            for (p, w) in local.zip(&mesh.vertices) {
                let got = apply(&world[child.index()], p);
                let want = r * Vector3::new(f64::from(w[0]), f64::from(w[1]), f64::from(w[2]))
                    + Vector3::from(t);
                err = err.max(dist(got, [want.x, want.y, want.z]));
            }
        }
    }
    err
}

#[test]
fn motion_glb_refuses_bad_tracks() {
    let body = BodyModel::builtin();
    let motion = varied_motion(3);
    let (scene, tracks) = scene_and_tracks(3);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.glb");
    let mut unknown = tracks.clone();
    unknown[0].id = "teapot_9".into();
    let msg = write_motion_glb(&path, &scene, body, &motion, &unknown).unwrap_err().to_string();
    assert!(msg.contains("teapot_9") && msg.contains("living_room"), "{msg}");
    let mut short = tracks.clone();
    short[1].placement.pop();
    let msg = write_motion_glb(&path, &scene, body, &motion, &short).unwrap_err().to_string();
    assert!(msg.contains("phone_0") && msg.contains("2 placements"), "{msg}");
    let mut skew = tracks.clone();
    skew[0].placement[2].0 = [0.0, 0.0, 0.0, 2.0];
    let msg = write_motion_glb(&path, &scene, body, &motion, &skew).unwrap_err().to_string();
    assert!(msg.contains("cup_0") && msg.contains("frame 2"), "{msg}");
    let mut twice = tracks.clone();
    twice[1].id = "cup_0".into();
    let msg = write_motion_glb(&path, &scene, body, &motion, &twice).unwrap_err().to_string();
    assert!(msg.contains("two tracks"), "{msg}");
    assert!(!path.exists());
}

#[test]
fn motion_glb_passes_the_khronos_validator() {
    let Some(script_dir) = std::env::var_os("LINGO_GLTF_VALIDATOR") else {
        return skip("LINGO_GLTF_VALIDATOR is not set (.ci/run exports it)");
    };
    let script = Path::new(&script_dir).join("validate.mjs");
    let body = BodyModel::builtin();
    let motion = varied_motion(30);
    let (scene, tracks) = scene_and_tracks(motion.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.glb");
    write_motion_glb(&path, &scene, body, &motion, &tracks).unwrap();
    let out = match std::process::Command::new("node").arg(&script).arg(&path).output() {
        Ok(out) => out,
        Err(e) => return skip(&format!("node cannot run: {e}")),
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    if out.status.code() == Some(2) {
        return skip("gltf-validator is not installed (.ci/run installs it)");
    }
    let summary = stdout.lines().find(|l| l.starts_with("gltf-validator ")).unwrap();
    assert!(summary.contains(": 0 errors,"), "{summary}");
    assert!(out.status.success(), "validator exit {:?}", out.status);
}
