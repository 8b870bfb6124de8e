//! A whole synthesis from text with a freshly initialised tiny model in the built-in living
//! room: the stages of a compound instruction, a 30 fps SMPL-X motion that follows the
//! joints, a cup that keeps its grip on the wrist once grasped, and clear errors for an
//! unknown object, a start inside furniture, an unreachable target and text with no activity.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_body::{BodyModel, BodyParams};
use lingo_model::burn::tensor::Device;
use lingo_model::config::{NormKind, TextEncoderKind};
use lingo_model::{Denoiser, ModelConfig, Normalisation, Run, Sampler};
use lingo_planner::decompose::StageCategory;
use lingo_scene::Scene;
use lingo_scene::grid::{DEFAULT_CELL, OccupancyGrid};
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::job::{Request, plan, synthesize};
use lingo_synth::{SceneView, SynthError, Synthesizer};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

fn tiny_synth() -> Synthesizer {
    let device = Device::flex();
    let mut config = ModelConfig::preset("tiny").unwrap();
    config.text.encoder = TextEncoderKind::Hashed;
    device.seed(2);
    let f = config.features();
    let frames = [vec![-1.0f32; f], vec![1.0f32; f]];
    let refs: Vec<&[f32]> = frames.iter().map(|v| v.as_slice()).collect();
    let run = Run {
        dir: "memory".into(),
        norm: Normalisation::fit(NormKind::Minmax, &refs, f, 1),
        denoiser: Denoiser::new(&config, &device),
        scheduler: None,
        config,
    };
    let mut s = Synthesizer::new(run, device, Sampler::Ddim(3)).unwrap();
    s.stage_limit_s = 1.4;
    s
}

struct Room {
    scene: Scene,
    grid: OccupancyGrid,
    walkable: WalkableMap,
}

fn room() -> Room {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    Room { scene, grid, walkable }
}

fn request(text: &str) -> Request {
    Request {
        text: text.into(),
        start: None,
        heading_deg: 0.0,
        goal: None,
        object: None,
        seed: 4,
        betas: vec![],
    }
}

#[test]
fn a_compound_instruction_gives_a_30_fps_motion_with_every_stage() {
    let r = room();
    let view = SceneView { id: &r.scene.id, grid: &r.grid, walkable: &r.walkable };
    let body = BodyModel::builtin();
    let mut synth = tiny_synth();
    let syn =
        synthesize(&mut synth, &r.scene, &view, body, &request("walk to the sofa and sit down"))
            .unwrap();
    let cats: Vec<StageCategory> = syn.stages.iter().map(|s| s.category).collect();
    assert_eq!(cats, [StageCategory::Locomotion, StageCategory::Interaction]);
    assert_eq!(syn.reports.len(), 2);
    assert_eq!(syn.reports[1].frames.1, syn.joints.len());
    assert_eq!(syn.motion.fps, 30.0);
    assert_eq!(syn.motion.len(), (syn.joints.len() - 1) * 3 + 1);
    assert!(
        syn.motion
            .poses
            .iter()
            .flatten()
            .chain(syn.motion.trans.iter().flatten())
            .all(|v| v.is_finite())
    );
    // the standing start (a real body; an untrained model's later frames are not) is fitted
    // within a centimetre, and the model's frame k is frame 3k at 30 fps
    for k in 0..2 {
        let j = lingo_synth::smplx::motion_joints(body, &syn.motion, 3 * k).unwrap();
        let e = j
            .iter()
            .zip(&syn.joints[k])
            .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt())
            .sum::<f32>()
            / 28.0;
        assert!(e < 0.01, "frame {k}: fit {e} m from the joints");
    }
    assert!(syn.warnings.iter().any(|w| w.contains("did not end")), "{:?}", syn.warnings);
}

/// The wrist's world rotation and position in frame `i`.
fn wrist(
    body: &BodyModel,
    m: &lingo_synth::SmplxMotion,
    i: usize,
    j: usize,
) -> (Matrix3<f64>, Vector3<f64>) {
    let mut ws = body.workspace();
    let p = BodyParams { betas: &m.betas, pose: &m.poses[i], trans: m.trans[i] };
    body.pose_joints_into(&p, &mut ws).unwrap();
    (ws.joint_transforms()[j].rot, Vector3::from(ws.joints()[j]))
}

#[test]
fn a_grasped_cup_keeps_its_grip_on_the_wrist() {
    let r = room();
    let view = SceneView { id: &r.scene.id, grid: &r.grid, walkable: &r.walkable };
    let body = BodyModel::builtin();
    let mut synth = tiny_synth();
    let syn = synthesize(
        &mut synth,
        &r.scene,
        &view,
        body,
        &request("pick up the cup with your right hand"),
    )
    .unwrap();
    let grasp = syn.stages.iter().position(|s| s.category == StageCategory::Grasp).unwrap();
    assert_eq!(syn.stages[grasp].hand, Some(lingo_schemas::Hand::Right));
    let id = syn.stages[grasp].object.clone().unwrap();
    let track = syn.objects.iter().find(|t| t.id == id).unwrap();
    let start = syn.reports[grasp].frames.0 * 3;
    let end = (syn.reports[grasp].frames.1 * 3).min(syn.motion.len());
    let contact = syn.contacts.iter().find(|c| c.object == id).unwrap();
    let attach = contact.attach_frame;
    assert!(
        (start..end).contains(&attach),
        "attach {attach} outside the grasp stage {start}..{end}"
    );
    // the attach frame is where the right index finger (joint 40) is closest to the cup
    let cup = r.scene.spec.object(&id).unwrap().aabb.center().map(f64::from);
    let finger = |i: usize| {
        let mut ws = body.workspace();
        let p = BodyParams {
            betas: &syn.motion.betas,
            pose: &syn.motion.poses[i],
            trans: syn.motion.trans[i],
        };
        body.pose_joints_into(&p, &mut ws).unwrap();
        (Vector3::from(ws.joints()[40]) - Vector3::from(cup)).norm()
    };
    let best = (start..end).min_by(|&a, &b| finger(a).total_cmp(&finger(b))).unwrap();
    assert_eq!(attach, best);
    // untouched before it
    assert!(
        track.placement[..attach].iter().all(|p| p.0 == [0.0, 0.0, 0.0, 1.0] && p.1 == [0.0; 3])
    );
    // the object's pose in the wrist frame stays the same from the attach frame on
    let rel = |i: usize| {
        let (q, t) = track.placement[i];
        let r = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
            .to_rotation_matrix();
        let (wr, wt) = wrist(body, &syn.motion, i, 21);
        (wr.transpose() * r.matrix(), wr.transpose() * (Vector3::from(t) - wt))
    };
    let (r0, t0) = rel(attach);
    for i in attach..track.placement.len() {
        let (ri, ti) = rel(i);
        assert!((ri - r0).norm() < 1e-6 && (ti - t0).norm() < 1e-6, "frame {i}");
    }
}

#[test]
fn bad_requests_are_named() {
    let r = room();
    let body = BodyModel::builtin();
    let mut synth = tiny_synth();
    let view = SceneView { id: &r.scene.id, grid: &r.grid, walkable: &r.walkable };
    let mut req = request("sit on the sofa");
    req.object = Some("sofa_9".into());
    let e = plan(&r.scene, &req).unwrap_err().to_string();
    assert!(e.contains("sofa_9") && e.contains("has no object"), "{e}");

    let e = plan(&r.scene, &request("please")).unwrap_err().to_string();
    assert!(e.contains("nothing to decompose") || e.contains("no activity"), "{e}");
    let e = plan(&r.scene, &request("fly to the moon")).unwrap_err().to_string();
    assert!(e.contains("no activity"), "{e}");

    let sofa = r.scene.spec.objects.iter().find(|o| o.category == "sofa").unwrap();
    let c = sofa.aabb.center();
    let mut req = request("walk to the sofa");
    req.start = Some([c[0], c[2]]);
    match synthesize(&mut synth, &r.scene, &view, body, &req) {
        Err(SynthError::StartBlocked { .. }) => {}
        other => {
            panic!("a start inside the sofa must be refused, got {:?}", other.map(|s| s.reports))
        }
    }

    // the start on an island of free floor 0.4 m across, as far from the sofa's stand anchor
    // as the room allows: the sofa is out of reach, said at once
    let anchor = plan(&r.scene, &request("walk to the sofa")).unwrap().stages[0].goal.unwrap();
    let mut walled = r.walkable.clone();
    let cell_xz = |ix: usize, iz: usize| {
        [
            walled.origin_xz[0] + (ix as f32 + 0.5) * walled.cell,
            walled.origin_xz[1] + (iz as f32 + 0.5) * walled.cell,
        ]
    };
    let far = |p: [f32; 2]| (p[0] - anchor[0] as f32).powi(2) + (p[1] - anchor[2] as f32).powi(2);
    let start = (0..walled.nz)
        .flat_map(|iz| (0..walled.nx).map(move |ix| (ix, iz)))
        .filter(|&(ix, iz)| !walled.blocked[iz * walled.nx + ix])
        .map(|(ix, iz)| cell_xz(ix, iz))
        .max_by(|a, b| far(*a).total_cmp(&far(*b)))
        .unwrap();
    assert!(
        far(start).sqrt() > 2.0,
        "start {start:?} only {} m from the anchor",
        far(start).sqrt()
    );
    for iz in 0..walled.nz {
        for ix in 0..walled.nx {
            let [x, z] = cell_xz(ix, iz);
            if ((x - start[0]).powi(2) + (z - start[1]).powi(2)).sqrt() > 0.2 {
                walled.blocked[iz * walled.nx + ix] = true;
            }
        }
    }
    let view = SceneView { id: &r.scene.id, grid: &r.grid, walkable: &walled };
    let mut req = request("walk to the sofa");
    req.start = Some(start);
    let e = synthesize(&mut synth, &r.scene, &view, body, &req).unwrap_err().to_string();
    // the reachability check before any window, which names the start, not a mid-rollout stop
    assert!(e.contains("no walkable path from the start"), "{e}");
}
