//! One synthesis from text: the instruction decomposed into stages by the planner, each stage
//! given its goal from the scene spec (or `--goal`, `--object`), the stages rolled out one
//! after another from a standing start, the joints fitted to SMPL-X at 30 fps, and the carried
//! objects moved with the acting wrist.

use lingo_body::BodyModel;
use lingo_planner::chat::{ChatConfig, Decomposition, Source, decompose_with};
use lingo_planner::decompose::{Stage, StageCategory};
use lingo_planner::rng::SplitMix64;
use lingo_scene::Scene;
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::spec::{AnchorKind, Mobility};
use lingo_scene::walkable::WalkableMap;
use serde::Serialize;

use crate::error::SynthError;
use crate::motion::{ObjectTrack, SmplxMotion};
use crate::objects::{Contact, object_tracks};
use crate::rollout::{SceneView, StageGoal, StageReport, Synthesizer};
use crate::smplx::{EXPORT_FPS, MODEL_FPS, fit_joints, upsample};
use crate::start::{Frame, standing};

/// What to synthesize.
#[derive(Debug, Clone)]
pub struct Request {
    /// The instruction, e.g. "walk to the sofa and sit down".
    pub text: String,
    /// Start position on the floor (x, z); default: the walkable spot nearest the middle of
    /// the room.
    pub start: Option<[f32; 2]>,
    /// Start heading, degrees about +Y (0 faces +Z).
    pub heading_deg: f32,
    /// Overrides the hand goal of grasp and release stages (world, metres).
    pub goal: Option<[f32; 3]>,
    /// Uses this object instance for the stages whose object has its category.
    pub object: Option<String>,
    /// Seed of the sampling noise.
    pub seed: u64,
    /// Body shape of the fitted SMPL-X motion.
    pub betas: Vec<f64>,
}

/// Everything one synthesis produced.
#[derive(Debug, Clone, Serialize)]
pub struct Synthesis {
    /// The stages as decomposed (with their goals).
    pub stages: Vec<Stage>,
    /// Who decomposed the instruction (rules or the chat endpoint).
    pub decomposed_by: Source,
    /// Why a configured chat endpoint's answer was not used.
    pub chat_fallback: Option<String>,
    /// How each stage went.
    pub reports: Vec<StageReport>,
    /// The start frame's pelvis (x, z) and heading.
    pub start: ([f32; 2], f32),
    /// The 28 joints at 10 fps, world frame.
    #[serde(skip)]
    pub joints: Vec<Frame>,
    /// The SMPL-X motion at 30 fps.
    #[serde(skip)]
    pub motion: SmplxMotion,
    /// The hand-held objects, placed per 30 fps frame.
    #[serde(skip)]
    pub objects: Vec<ObjectTrack>,
    /// Grasps and releases of those objects.
    pub contacts: Vec<Contact>,
    /// Mean joint error of the SMPL-X fit, metres.
    pub fit_error_m: f64,
    /// Warnings (stages that hit their time limit, ...).
    pub warnings: Vec<String>,
}

/// The stages of `req.text` in `scene` (by the chat endpoint when `LINGO_CHAT_*` configures
/// one and its answer validates, else by the rules), with `req.object` and `req.goal` applied.
pub fn plan(scene: &Scene, req: &Request) -> Result<Decomposition, SynthError> {
    let text = req.text.trim();
    let chat = ChatConfig::from_env();
    let mut d = decompose_with(text, scene, chat.as_ref())
        .map_err(|e| SynthError::Decompose(e.to_string()))?;
    let stages = &mut d.stages;
    if let Some(id) = &req.object {
        use_instance(scene, stages, id)?;
    }
    if let Some(g) = req.goal {
        let g = g.map(f64::from);
        for s in stages.iter_mut() {
            if matches!(s.category, StageCategory::Grasp | StageCategory::Release) {
                s.goal = Some(g);
            }
        }
    }
    Ok(d)
}

/// Points the stages whose object shares `id`'s category at `id`, with `id`'s anchors.
fn use_instance(scene: &Scene, stages: &mut [Stage], id: &str) -> Result<(), SynthError> {
    let Some(obj) = scene.spec.object(id) else {
        let known: Vec<&str> = scene.spec.objects.iter().map(|o| o.id.as_str()).collect();
        return Err(SynthError::Object {
            scene: scene.id.clone(),
            id: id.into(),
            known: known.join(", "),
        });
    };
    let category = |oid: &str| scene.spec.object(oid).map(|o| o.category.clone());
    let mut used = false;
    for stage in stages.iter_mut() {
        let Some(cur) = stage.object.clone() else { continue };
        if category(&cur).as_deref() != Some(obj.category.as_str()) {
            continue;
        }
        used = true;
        stage.object = Some(id.into());
        let kind = match stage.category {
            StageCategory::Locomotion => AnchorKind::Stand,
            StageCategory::Grasp | StageCategory::Release => AnchorKind::Hand,
            StageCategory::Interaction => AnchorKind::Pelvis,
        };
        let anchor = obj
            .interactions
            .iter()
            .filter(|it| stage.affordance.is_none_or(|a| a == it.affordance))
            .flat_map(|it| it.anchors.iter())
            .find(|a| a.kind == kind)
            .map(|a| a.position);
        if stage.goal.is_some() {
            stage.goal = Some(anchor.unwrap_or(obj.aabb.center()).map(f64::from));
        }
    }
    if !used {
        return Err(SynthError::Decompose(format!(
            "the instruction names no {} for --object {id}",
            obj.category
        )));
    }
    Ok(())
}

/// The start (x, z): `req.start`, checked to be on the walkable floor, or the walkable spot
/// nearest the middle of the room.
pub fn start_position(
    scene: &Scene,
    walkable: &WalkableMap,
    req: &Request,
) -> Result<[f32; 2], SynthError> {
    if let Some([x, z]) = req.start {
        if !walkable.is_walkable(x, z) {
            return Err(SynthError::StartBlocked { scene: scene.id.clone(), x, z });
        }
        return Ok([x, z]);
    }
    let c = scene.spec.bounds.center();
    walkable.nearest_walkable(c[0], c[2], 10.0).ok_or_else(|| SynthError::Scene {
        scene: scene.id.clone(),
        message: "the walkable map has no free cell to start on".into(),
    })
}

/// Checks that every walk's target is reachable from the start before any sampling, so that
/// an unreachable goal is reported at once instead of after minutes of windows.
fn check_reachable(
    walkable: &WalkableMap,
    from: [f32; 2],
    stages: &[Stage],
) -> Result<(), SynthError> {
    let Some(start) = walkable.nearest_walkable(from[0], from[1], 0.5) else { return Ok(()) };
    for s in stages.iter().filter(|s| s.category == StageCategory::Locomotion) {
        let Some(g) = s.goal else { continue };
        let goal = walkable.nearest_walkable(g[0] as f32, g[2] as f32, 1.0);
        let path = goal.and_then(|goal| {
            find_path(
                walkable,
                [start[0], 0.0, start[1]],
                [goal[0], 0.0, goal[1]],
                PathOptions { simplify: true },
            )
        });
        if path.is_none() {
            return Err(SynthError::Stage {
                step_id: s.step_id,
                text: s.step.clone(),
                message: format!(
                    "no walkable path from the start ({:.2}, {:.2}) reaches the target ({:.2}, {:.2})",
                    from[0], from[1], g[0], g[2]
                ),
            });
        }
    }
    Ok(())
}

/// Runs the whole synthesis of `req` in `scene`.
pub fn synthesize(
    synth: &mut Synthesizer,
    scene: &Scene,
    view: &SceneView,
    body: &BodyModel,
    req: &Request,
) -> Result<Synthesis, SynthError> {
    let Decomposition { stages, source, fallback_reason } = plan(scene, req)?;
    let start = start_position(scene, view.walkable, req)?;
    check_reachable(view.walkable, start, &stages)?;
    let first = standing(start[0], start[1], req.heading_deg, view.grid.floor_y());
    let mut joints = vec![first, first];
    let mut rng = SplitMix64(req.seed);
    let mut reports = Vec::new();
    let mut warnings = Vec::new();
    for s in &stages {
        let goal = StageGoal {
            step_id: s.step_id,
            text: s.step.clone(),
            category: s.category,
            goal: s.goal.map(|g| g.map(|v| v as f32)),
        };
        let r = synth.stage(view, &mut joints, &goal, &mut rng)?;
        if r.ending == crate::rollout::Ending::Limit {
            let why = if s.category == StageCategory::Locomotion {
                "it did not come within 1 m of its target"
            } else {
                "the scheduler never passed its threshold"
            };
            warnings.push(format!(
                "stage {} '{}' did not end within {:.0} s of motion ({why})",
                s.step_id, s.step, synth.stage_limit_s
            ));
        }
        reports.push(r);
    }
    let fit = fit_joints(body, &joints, &req.betas)?;
    let fit_error_m = fit.frame_error_m.iter().sum::<f64>() / fit.frame_error_m.len().max(1) as f64;
    let motion = upsample(&fit.motion, (EXPORT_FPS / MODEL_FPS) as usize);
    let held: Vec<&str> = scene
        .spec
        .objects
        .iter()
        .filter(|o| o.mobility == Mobility::HandHeld)
        .map(|o| o.id.as_str())
        .collect();
    let (objects, contacts) = object_tracks(body, &motion, &stages, &reports, &held, scene)?;
    Ok(Synthesis {
        stages,
        decomposed_by: source,
        chat_fallback: fallback_reason,
        reports,
        start: (start, req.heading_deg),
        joints,
        motion,
        objects,
        contacts,
        fit_error_m,
        warnings,
    })
}
