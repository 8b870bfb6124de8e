//! The paper's locomotion and reaching protocols on a trained run: start-goal pairs drawn in
//! a scene (for locomotion, pairs whose straight line crosses furniture, so the walk must go
//! round it; for reaching, hand goals on the scene's objects), each synthesized from a
//! standing start and scored by the metrics of [`crate::metrics`].

use lingo_body::BodyModel;
use lingo_body::joints::NUM_JOINTS;
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_scene::Scene;
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::spec::{Affordance, AnchorKind};
use lingo_scene::walkable::WalkableMap;
use lingo_synth::smplx::{EXPORT_FPS, MODEL_FPS, fit_joints, upsample};
use lingo_synth::{SceneView, StageGoal, Synthesizer, standing};
use serde::Serialize;

use crate::error::EvalError;
use crate::metrics::{SceneSdf, foot_sliding, locomotion, penetration_smplx_by_frame, reaching};

/// Which protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// Walk from a start to a goal whose straight line crosses furniture.
    Locomotion,
    /// Walk up to an object and put the index finger on its hand anchor.
    Reaching,
}

/// One trial: where it starts and what it must reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trial {
    /// Start on the floor (x, z) and heading, degrees.
    pub start: ([f32; 2], f32),
    /// Walk target (locomotion) or index-finger goal (reaching), world.
    pub goal: [f32; 3],
}

/// The scores of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrialScore {
    /// The trial.
    pub trial: Trial,
    /// Percent of frames with the body inside the scene.
    pub pene_frames_pct: f64,
    /// Percent of body vertex-frames inside the scene (the paper's Pene%scene).
    pub pene_vertex_pct: f64,
    /// Mean per-frame summed penetration depth, m.
    pub pene_mean: f64,
    /// Largest per-frame summed penetration depth, m.
    pub pene_max: f64,
    /// Foot sliding, m/s.
    pub fs: f64,
    /// Final distance to the goal, m.
    pub error_m: f64,
    /// Within the success radius at the end.
    pub success: bool,
    /// Seconds until first within the radius.
    pub time_s: Option<f64>,
}

/// Horizontal distance.
fn flat(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A random walkable point.
fn walkable_point(w: &WalkableMap, rng: &mut SplitMix64) -> Option<[f32; 2]> {
    for _ in 0..200 {
        let (ix, iz) = (rng.below(w.nx), rng.below(w.nz));
        if !w.blocked[iz * w.nx + ix] {
            return Some([
                w.origin_xz[0] + (ix as f32 + 0.5) * w.cell,
                w.origin_xz[1] + (iz as f32 + 0.5) * w.cell,
            ]);
        }
    }
    None
}

/// Whether the straight line from `a` to `b` passes over blocked floor (furniture).
fn crosses_furniture(w: &WalkableMap, a: [f32; 2], b: [f32; 2]) -> bool {
    let n = (flat(a, b) / (0.5 * w.cell)).ceil().max(1.0) as usize;
    (0..=n).any(|k| {
        let t = k as f32 / n as f32;
        !w.is_walkable(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
    })
}

/// `n` locomotion trials: walkable start and goal at least 2 m apart, joined by a path, whose
/// straight line crosses furniture.
pub fn locomotion_trials(
    w: &WalkableMap,
    floor_y: f32,
    n: usize,
    rng: &mut SplitMix64,
) -> Result<Vec<Trial>, EvalError> {
    let mut out = Vec::new();
    for _ in 0..n * 200 {
        if out.len() == n {
            break;
        }
        let (Some(a), Some(b)) = (walkable_point(w, rng), walkable_point(w, rng)) else { continue };
        if flat(a, b) < 2.0 || !crosses_furniture(w, a, b) {
            continue;
        }
        let p = find_path(
            w,
            [a[0], floor_y, a[1]],
            [b[0], floor_y, b[1]],
            PathOptions { simplify: true },
        );
        if p.is_some() {
            let heading = rng.uniform(-180.0, 180.0) as f32;
            out.push(Trial { start: (a, heading), goal: [b[0], floor_y, b[1]] });
        }
    }
    if out.len() < n {
        return Err(EvalError::Protocol(format!(
            "only {} of {n} start-goal pairs whose straight line crosses furniture were found on this floor",
            out.len()
        )));
    }
    Ok(out)
}

/// `n` reaching trials: the hand anchors of the scene's pick-up and put-down affordances, from
/// walkable starts 1.5 to 4 m away.
pub fn reaching_trials(
    scene: &Scene,
    w: &WalkableMap,
    n: usize,
    rng: &mut SplitMix64,
) -> Result<Vec<Trial>, EvalError> {
    let goals: Vec<[f32; 3]> = scene
        .spec
        .objects
        .iter()
        .flat_map(|o| {
            o.anchors(Affordance::PickUp, AnchorKind::Hand)
                .chain(o.anchors(Affordance::PutDown, AnchorKind::Hand))
        })
        .map(|a| a.position)
        .collect();
    if goals.is_empty() {
        return Err(EvalError::Protocol(format!(
            "scene '{}' has no pick-up or put-down hand anchors",
            scene.id
        )));
    }
    let mut out = Vec::new();
    for _ in 0..n * 200 {
        if out.len() == n {
            break;
        }
        let g = goals[rng.below(goals.len())];
        let Some(a) = walkable_point(w, rng) else { continue };
        let d = flat(a, [g[0], g[2]]);
        if (1.5..=4.0).contains(&d) {
            out.push(Trial { start: (a, rng.uniform(-180.0, 180.0) as f32), goal: g });
        }
    }
    if out.len() < n {
        return Err(EvalError::Protocol(format!(
            "only {} of {n} reaching trials found in scene '{}'",
            out.len(),
            scene.id
        )));
    }
    Ok(out)
}

/// What a protocol run needs of the scene.
pub struct ProtocolScene<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The rollout's view of it.
    pub view: SceneView<'a>,
    /// Its signed distance for penetration.
    pub sdf: &'a SceneSdf,
}

/// Where a trial's body went: the pelvis at 10 fps and whether that frame penetrates the scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialTrack {
    /// Pelvis per 10 fps frame, world.
    pub pelvis: Vec<[f32; 3]>,
    /// Whether any body vertex is inside the scene in that frame.
    pub penetrating: Vec<bool>,
}

/// Synthesizes and scores one trial; `radius` is the success radius (0.2 m in the paper).
pub fn run_trial(
    synth: &mut Synthesizer,
    ps: &ProtocolScene,
    body: &BodyModel,
    protocol: Protocol,
    trial: Trial,
    radius: f64,
    seed: u64,
) -> Result<(TrialScore, TrialTrack), EvalError> {
    let synth_err = |e: lingo_synth::SynthError| EvalError::Protocol(e.to_string());
    let floor = ps.view.grid.floor_y();
    let ([x, z], heading) = trial.start;
    let first = standing(x, z, heading, floor);
    let mut joints = vec![first, first];
    let mut rng = SplitMix64(seed);
    let walk = StageGoal {
        step_id: 1,
        text: "walk to the goal".into(),
        category: StageCategory::Locomotion,
        goal: Some(trial.goal),
    };
    synth.stage(&ps.view, &mut joints, &walk, &mut rng).map_err(synth_err)?;
    if protocol == Protocol::Reaching {
        let reach = StageGoal {
            step_id: 2,
            text: "reach out and touch it with the right hand".into(),
            category: StageCategory::Grasp,
            goal: Some(trial.goal),
        };
        synth.stage(&ps.view, &mut joints, &reach, &mut rng).map_err(synth_err)?;
    }
    let fit = fit_joints(body, &joints, &[]).map_err(synth_err)?;
    let motion = upsample(&fit.motion, (EXPORT_FPS / MODEL_FPS) as usize);
    // penetration of the body at the model's 10 fps frames, foot sliding at 30 fps
    let poses: Vec<Vec<f64>> = fit.motion.poses.iter().map(|p| p.to_vec()).collect();
    let (pene, depths) = penetration_smplx_by_frame(ps.sdf, body, &[], &poses, &fit.motion.trans)?;
    let track = TrialTrack {
        pelvis: joints.iter().map(|f| f[0]).collect(),
        penetrating: depths.iter().map(|&d| d > 0.0).collect(),
    };
    let all: Vec<Vec<[f64; 3]>> =
        (0..motion.len()).map(|i| posed_joints(body, &motion, i)).collect::<Result<_, _>>()?;
    let score = score_tracks(protocol, trial, &pene, &all, motion.fps, f64::from(floor), radius)?;
    Ok((score, track))
}

/// Of the two index fingers, the one nearer `goal`.
fn nearer(a: [f64; 3], b: [f64; 3], goal: [f64; 3]) -> [f64; 3] {
    let d = |p: [f64; 3]| (0..3).map(|k| (p[k] - goal[k]).powi(2)).sum::<f64>();
    if d(a) <= d(b) { a } else { b }
}

/// The 55 posed joints of frame `i`.
fn posed_joints(
    body: &BodyModel,
    m: &lingo_synth::SmplxMotion,
    i: usize,
) -> Result<Vec<[f64; 3]>, EvalError> {
    let mut ws = body.workspace();
    let p = lingo_body::BodyParams { betas: &m.betas, pose: &m.poses[i], trans: m.trans[i] };
    body.pose_joints_into(&p, &mut ws).map_err(|source| EvalError::Body { frame: i, source })?;
    Ok(ws.joints()[..NUM_JOINTS].to_vec())
}

/// Mean and the half-width of its 95% interval, `1.96 sd / sqrt(n)` (0 for one value).
pub fn mean_ci(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, 1.96 * var.sqrt() / (n as f64).sqrt())
}

/// Scores a captured clip as if it were a trial's motion, for the report's reference row:
/// its frames (30 fps, the store's `frames` rows as SMPL-X parameters and 55-joint sets are
/// given) against its own goal. Penetration is measured at every third frame, like the
/// synthesized motions' 10 fps frames.
pub fn score_captured(
    sdf: &SceneSdf,
    body: &BodyModel,
    protocol: Protocol,
    captured: &Captured,
    radius: f64,
) -> Result<TrialScore, EvalError> {
    let n = captured.poses.len();
    if n < 2 {
        return Err(EvalError::Empty { what: format!("captured clip {}", captured.id) });
    }
    let picked: Vec<usize> = (0..n).step_by(3).collect();
    let poses: Vec<Vec<f64>> = picked.iter().map(|&i| captured.poses[i].clone()).collect();
    let trans: Vec<[f64; 3]> = picked.iter().map(|&i| captured.trans[i]).collect();
    let (pene, _) = penetration_smplx_by_frame(sdf, body, &captured.betas, &poses, &trans)?;
    let mut ws = body.workspace();
    let mut all = Vec::with_capacity(n);
    for i in 0..n {
        let p = lingo_body::BodyParams {
            betas: &captured.betas,
            pose: &captured.poses[i],
            trans: captured.trans[i],
        };
        body.pose_joints_into(&p, &mut ws)
            .map_err(|source| EvalError::Body { frame: i, source })?;
        all.push(ws.joints()[..NUM_JOINTS].to_vec());
    }
    let p0 = all[0][0];
    let trial =
        Trial { start: ([p0[0] as f32, p0[2] as f32], 0.0), goal: captured.goal.map(|v| v as f32) };
    score_tracks(protocol, trial, &pene, &all, 30.0, captured.floor_y, radius)
}

/// The scores of a motion given as its 55 posed joints per frame at `fps` (foot sliding, goal
/// error, success and time against `trial.goal`) and its measured penetration.
fn score_tracks(
    protocol: Protocol,
    trial: Trial,
    pene: &crate::metrics::Penetration,
    all: &[Vec<[f64; 3]>],
    fps: f64,
    floor_y: f64,
    radius: f64,
) -> Result<TrialScore, EvalError> {
    let fs = foot_sliding(all, fps, floor_y)?;
    let goal = trial.goal.map(f64::from);
    let reached = match protocol {
        Protocol::Locomotion => {
            locomotion(&all.iter().map(|j| j[0]).collect::<Vec<_>>(), goal, radius, fps)?
        }
        Protocol::Reaching => {
            let finger: Vec<[f64; 3]> = all.iter().map(|j| nearer(j[25], j[40], goal)).collect();
            reaching(&finger, goal, radius, fps)?
        }
    };
    Ok(TrialScore {
        trial,
        pene_frames_pct: pene.pene_frames_pct,
        pene_vertex_pct: pene.pene_vertex_pct,
        pene_mean: pene.pene_mean,
        pene_max: pene.pene_max,
        fs: fs.fs,
        error_m: reached.final_error_m,
        success: reached.success,
        time_s: reached.time_s,
    })
}

/// A captured clip as [`score_captured`] reads it.
#[derive(Debug, Clone)]
pub struct Captured {
    /// Clip id, for messages.
    pub id: String,
    /// Shape of the actor.
    pub betas: Vec<f64>,
    /// 165 pose values per 30 fps frame.
    pub poses: Vec<Vec<f64>>,
    /// Root translation per frame.
    pub trans: Vec<[f64; 3]>,
    /// The clip's goal (pelvis at its end for walks, index finger at contact for grasps).
    pub goal: [f64; 3],
    /// Floor height of its scene.
    pub floor_y: f64,
}
