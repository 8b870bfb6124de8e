//! DeepMimic clips: forward kinematics against offsets composed by hand, parse errors that
//! name the frame, and retargeting (a knee bend keeps its angle; on the real clips every mapped
//! body bone points where the DeepMimic bone points).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lingo_body::deepmimic::{CLIPS, DeepMimicClip, FRAME_LEN, NAMES};
use lingo_body::retarget::retarget_named;
use lingo_body::{BodyModel, BodyParams};
use nalgebra::{UnitQuaternion, Vector3};

/// A frame with the root at `root`, every quaternion identity and the given knee angles.
fn frame(root: [f64; 3], right_knee: f64, left_knee: f64) -> [f64; FRAME_LEN] {
    let mut f = [0.0; FRAME_LEN];
    f[0] = 1.0 / 30.0;
    f[1..4].copy_from_slice(&root);
    for q in [4, 8, 12, 16, 21, 25, 30, 35, 39] {
        f[q] = 1.0;
    }
    f[20] = right_knee;
    f[34] = left_knee;
    f
}

fn clip_json(frames: &[[f64; FRAME_LEN]]) -> String {
    let rows: Vec<String> = frames
        .iter()
        .map(|f| format!("[{}]", f.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")))
        .collect();
    format!("{{\"Loop\": \"wrap\", \"Frames\": [{}]}}", rows.join(","))
}

fn at(names: &[&str], pos: &[[f64; 3]], name: &str) -> Vector3<f64> {
    Vector3::from(pos[names.iter().position(|n| *n == name).unwrap()])
}

#[test]
fn rest_frame_positions_are_the_urdf_offsets_over_four() {
    let clip = DeepMimicClip::parse(&clip_json(&[frame([0.0, 0.9, 0.0], 0.0, 0.0)]), "t").unwrap();
    assert!(clip.looping);
    let p = clip.positions(0).unwrap();
    let close = |a: Vector3<f64>, b: [f64; 3]| (a - Vector3::from(b)).norm() < 1e-9;
    // humanoid.urdf: right_hip (0, 0, 0.339548), right_knee (0, -1.686184, 0),
    // right_ankle (0, -1.639480, 0), chest (0, 0.944604, 0), right_shoulder
    // (-0.0962, 0.974, 0.73244), right_elbow (0, -1.099152, 0), right_wrist (0, -1.035788, 0).
    assert!(close(at(&NAMES, &p, "RightUpLeg"), [0.0, 0.9, 0.339548 / 4.0]));
    assert!(close(at(&NAMES, &p, "LeftUpLeg"), [0.0, 0.9, -0.339548 / 4.0]));
    assert!(close(at(&NAMES, &p, "RightLeg"), [0.0, 0.9 - 1.686184 / 4.0, 0.339548 / 4.0]));
    assert!(close(
        at(&NAMES, &p, "RightFoot"),
        [0.0, 0.9 - (1.686184 + 1.639480) / 4.0, 0.339548 / 4.0]
    ));
    let chest_y = 0.9 + 0.944604 / 4.0;
    assert!(close(at(&NAMES, &p, "Spine1"), [0.0, chest_y, 0.0]));
    let sh = [-0.0962 / 4.0, chest_y + 0.974 / 4.0, -0.73244 / 4.0];
    assert!(close(at(&NAMES, &p, "LeftArm"), sh));
    assert!(close(at(&NAMES, &p, "LeftHand"), [sh[0], sh[1] - (1.099152 + 1.035788) / 4.0, sh[2]]));
}

#[test]
fn a_knee_bend_keeps_its_angle_and_the_body_faces_plus_x() {
    let model = BodyModel::builtin();
    let bend = 0.8;
    let clip = DeepMimicClip::parse(
        &clip_json(&[frame([0.0, 0.9, 0.0], -bend, 0.0), frame([0.1, 0.9, 0.0], 0.0, -bend)]),
        "bend",
    )
    .unwrap();
    let out = retarget_named(&clip.named_motion(), model, &[]).unwrap();
    assert_eq!(out.poses.len(), 2);
    // The knee flexion of the posed body (angle between thigh and shin) is the bend.
    let mut ws = model.workspace();
    let flexion =
        |f: usize, hip: usize, knee: usize, ankle: usize, ws: &mut lingo_body::SkinWorkspace| {
            let params = BodyParams { betas: &[], pose: &out.poses[f], trans: out.trans[f] };
            model.pose_joints_into(&params, ws).unwrap();
            let j = ws.joints();
            let thigh = Vector3::from(j[knee]) - Vector3::from(j[hip]);
            let shin = Vector3::from(j[ankle]) - Vector3::from(j[knee]);
            thigh.angle(&shin)
        };
    // SMPL-X: hips 1/2, knees 4/5, ankles 7/8 (left/right).
    let (r0, l0) = (flexion(0, 2, 5, 8, &mut ws), flexion(0, 1, 4, 7, &mut ws));
    let (r1, l1) = (flexion(1, 2, 5, 8, &mut ws), flexion(1, 1, 4, 7, &mut ws));
    assert!((r0 - bend).abs() < 1e-6 && l0 < 1e-6, "frame 0: right {r0}, left {l0}");
    assert!((l1 - bend).abs() < 1e-6 && r1 < 1e-6, "frame 1: right {r1}, left {l1}");
    // The body's forward (+Z in its rest frame) goes to DeepMimic's forward, +X.
    let r = &out.poses[0][0..3];
    let root = UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2]));
    let fwd = root * Vector3::z();
    let heading_err = fwd.z.atan2(fwd.x).to_degrees();
    assert!(heading_err.abs() < 1.0, "forward {fwd:?}");
}

#[test]
fn bad_clips_name_the_frame_and_field() {
    let good = frame([0.0, 0.9, 0.0], 0.0, 0.0);
    let err = |text: &str| DeepMimicClip::parse(text, "bad.txt").unwrap_err().to_string();
    let e = err("{\"Frames\": [[1, 2, 3]]}");
    assert!(e.contains("bad.txt") && e.contains("frame 0") && e.contains("44"), "{e}");
    let mut q = good;
    q[8] = 0.1; // chest quaternion near zero
    let e = err(&clip_json(&[good, q]));
    assert!(e.contains("frame 1") && e.contains("quaternion"), "{e}");
    let e = err("{\"Frames\": []}");
    assert!(e.contains("empty"), "{e}");
    let e = err("not json");
    assert!(e.contains("bad.txt"), "{e}");
}

/// The DeepMimic clips `scripts/fetch-test-data` unpacked, or `None` after the missing-data
/// note (a failure under CI).
fn clips_dir() -> Option<std::path::PathBuf> {
    lingo_testdata::from_env("LINGO_DEEPMIMIC_DIR", None, lingo_testdata::FETCH_TEST_DATA)
}

#[test]
fn every_real_clip_retargets_with_the_body_bones_along_the_deepmimic_bones() {
    let Some(dir) = clips_dir() else { return };
    let model = BodyModel::builtin();
    let mut ws = model.workspace();
    // (SMPL-X joint from, to; DeepMimic name from, to): thighs, shins, upper and lower arms.
    let bones = [
        (1, 4, "LeftUpLeg", "LeftLeg"),
        (2, 5, "RightUpLeg", "RightLeg"),
        (4, 7, "LeftLeg", "LeftFoot"),
        (5, 8, "RightLeg", "RightFoot"),
        (16, 18, "LeftArm", "LeftForeArm"),
        (17, 19, "RightArm", "RightForeArm"),
        (18, 20, "LeftForeArm", "LeftHand"),
        (19, 21, "RightForeArm", "RightHand"),
    ];
    for stem in CLIPS {
        let clip = DeepMimicClip::load(dir.join(format!("{stem}.txt"))).unwrap();
        assert!(clip.frames.len() > 10, "{stem}");
        let fps = clip.fps();
        assert!((10.0..=120.0).contains(&fps), "{stem}: {fps} fps");
        let out = retarget_named(&clip.named_motion(), model, &[]).unwrap();
        assert_eq!(out.poses.len(), clip.frames.len());
        for f in (0..clip.frames.len()).step_by(7) {
            let src = clip.positions(f).unwrap();
            let params = BodyParams { betas: &[], pose: &out.poses[f], trans: out.trans[f] };
            model.pose_joints_into(&params, &mut ws).unwrap();
            let j = ws.joints();
            for (a, b, na, nb) in bones {
                let body = (Vector3::from(j[b]) - Vector3::from(j[a])).normalize();
                let dm = (at(&NAMES, &src, nb) - at(&NAMES, &src, na)).normalize();
                let deg = body.dot(&dm).clamp(-1.0, 1.0).acos().to_degrees();
                assert!(deg < 1.0, "{stem} frame {f}: bone {na}->{nb} off by {deg:.2} deg");
            }
        }
    }
}

#[test]
fn the_real_walk_alternates_its_legs_and_moves_forward() {
    let Some(dir) = clips_dir() else { return };
    let clip = DeepMimicClip::load(dir.join("humanoid3d_walk.txt")).unwrap();
    let n = clip.frames.len();
    let p0 = clip.positions(0).unwrap();
    let p1 = clip.positions(n - 1).unwrap();
    let travel = at(&NAMES, &p1, "LowerBack") - at(&NAMES, &p0, "LowerBack");
    let secs = (n - 1) as f64 / clip.fps();
    let speed = Vector3::new(travel.x, 0.0, travel.z).norm() / secs;
    assert!((0.5..2.5).contains(&speed), "walk speed {speed} m/s");
    // Ankles lead in turn: the forward offset between them changes sign within the clip.
    let lead: Vec<f64> = (0..n)
        .map(|f| {
            let p = clip.positions(f).unwrap();
            (at(&NAMES, &p, "LeftFoot") - at(&NAMES, &p, "RightFoot")).dot(&travel.normalize())
        })
        .collect();
    assert!(lead.iter().any(|&d| d > 0.1) && lead.iter().any(|&d| d < -0.1), "{lead:?}");
}

#[test]
fn the_deepmimic_walk_cycle_loops_alternates_the_feet_and_stands_on_the_floor() {
    let Some(dir) = clips_dir() else { return };
    let model = BodyModel::builtin();
    let w = lingo_body::retarget::deepmimic_walk_cycle(&dir, model, &[]).unwrap();
    let c = &w.clip;
    let dur = c.duration_s();
    assert!((0.8..=1.4).contains(&dur), "cycle {dur} s");
    assert!((0.5..2.0).contains(&w.speed_m_s), "speed {}", w.speed_m_s);
    let mut ws = model.workspace();
    let mut lowest = f64::INFINITY;
    let (mut ahead, mut behind) = (0.0f64, 0.0f64);
    for f in 0..c.len() {
        let params = BodyParams { betas: &[], pose: &c.poses[f], trans: c.trans[f] };
        model.skin_into(&params, &mut ws).unwrap();
        lowest = ws.vertices().iter().map(|v| v[1]).fold(lowest, f64::min);
        let j = ws.joints();
        let d = j[7][2] - j[8][2]; // left ankle ahead (+Z) of the right one
        ahead = ahead.max(d);
        behind = behind.min(d);
    }
    assert!(lowest <= 1e-9 && lowest > -0.02, "lowest vertex {lowest}");
    assert!(ahead > 0.15 && behind < -0.15, "feet {ahead} / {behind}");
    eprintln!(
        "deepmimic walk cycle: {dur:.3} s, {:.3} m/s, loop cost {:.4}",
        w.speed_m_s, w.loop_cost
    );
}

#[test]
fn the_library_holds_every_deepmimic_clip_grounded_and_facing_plus_z() {
    let Some(dir) = clips_dir() else { return };
    if lingo_testdata::existing(lingo_body::bvh::CMU_BVH_DIR, lingo_testdata::ASSIMP_TESTMODELS)
        .is_none()
    {
        return;
    }
    let model = BodyModel::builtin();
    let mut lib =
        lingo_body::retarget::MotionLibrary::load_cmu(lingo_body::bvh::CMU_BVH_DIR, model, &[])
            .unwrap();
    lib.add_deepmimic(&dir, model, &[]).unwrap();
    assert_eq!(lib.deepmimic.len(), CLIPS.len());
    let mut ws = model.workspace();
    for name in ["walk", "run", "getup_faceup", "kick", "punch", "jump"] {
        let c = lib.deepmimic_clip(name).unwrap_or_else(|| panic!("no clip {name}"));
        let mut lowest = f64::INFINITY;
        for f in (0..c.len()).step_by(4) {
            let params = BodyParams { betas: &[], pose: &c.poses[f], trans: c.trans[f] };
            model.skin_into(&params, &mut ws).unwrap();
            lowest = ws.vertices().iter().map(|v| v[1]).fold(lowest, f64::min);
        }
        assert!(lowest.abs() < 0.02, "{name}: lowest vertex {lowest}");
        assert!(c.heading(0).abs() < 1e-6, "{name}: heading {}", c.heading(0));
    }
}
