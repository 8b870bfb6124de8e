//! The metrics and their exact definitions.
//!
//! - **Penetration** (after DIMOS, as the LINGO paper uses it). For frame `t` with posed body
//!   vertices `v`, the depth of a vertex is `d(v) = max(0, -sdf(v))`, with `sdf` the static
//!   scene's signed distance (negative inside a solid or outside the scene bounds; see
//!   `lingo_scene::query::SceneQuery::signed_distance`). Per frame, `D_t = Σ_v d(v)` (metres,
//!   summed over all vertices). Then `pene_mean = mean_t D_t`, `pene_max = max_t D_t`,
//!   `pene_frames_pct` = the share of frames with any `d(v) > 0` (the Pene%scene), and
//!   `pene_vertex_pct` = the share of all vertex-frames with `d(v) > 0` (the paper's "ratio of
//!   body vertices that penetrate"), both in percent.
//! - **Foot sliding** (NeMF's weighting). For each foot joint (SMPL-X left/right ankle and
//!   foot, 7, 8, 10, 11) and each pair of consecutive frames, `h` = the mean height of the
//!   joint above the floor over the pair and `s` = its horizontal speed (m/s). A pair is in
//!   contact when `h < H` (H = 5 cm); its weight is `w = clamp(2 - 2^(h/H), 0, 1)`. FS is the
//!   mean of `s · w` over the contact pairs of all foot joints (0 when there are none), in m/s.
//! - **Locomotion**: success when the last frame's pelvis is within `radius` (0.2 m by
//!   default) of the target, horizontally; its time is the first frame within `radius`.
//! - **Reaching**: the error is the distance from the acting hand's index finger (SMPL-X 25
//!   or 40) at the last frame to the goal; its time is the first frame within `radius`.

use lingo_body::{BodyModel, BodyParams};
use lingo_scene::grid::OccupancyGrid;
use lingo_scene::query::SceneQuery;
use serde::Serialize;

use crate::error::EvalError;

/// The static scene's signed distance, with an occupancy grid so that vertices in free
/// cells skip the exact query.
pub struct SceneSdf {
    grid: OccupancyGrid,
    query: SceneQuery,
}

impl SceneSdf {
    /// From the static scene's occupancy and its queries.
    pub fn new(grid: OccupancyGrid, query: SceneQuery) -> SceneSdf {
        SceneSdf { grid, query }
    }

    /// Depth of `p` below the scene's free space, `max(0, -sdf(p))`, metres.
    pub fn depth(&self, p: [f32; 3]) -> f32 {
        let b = self.query.bounds();
        if b.contains(p) && !self.grid.occupied_at(p) {
            return 0.0;
        }
        (-self.query.signed_distance(p)).max(0.0)
    }
}

/// Scene penetration of a motion (see the module docs for the definitions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Penetration {
    /// Percent of frames in which any vertex is inside the scene.
    pub pene_frames_pct: f64,
    /// Percent of vertex-frames inside the scene.
    pub pene_vertex_pct: f64,
    /// Mean over frames of the summed vertex depth, metres.
    pub pene_mean: f64,
    /// Largest summed vertex depth of any frame, metres.
    pub pene_max: f64,
    /// Frames measured.
    pub frames: usize,
}

/// Penetration of the body vertices `frames` (each frame's posed vertices) in `sdf`.
pub fn penetration_of_vertices(
    sdf: &SceneSdf,
    frames: &[Vec<[f64; 3]>],
) -> Result<Penetration, EvalError> {
    penetration_by_frame(sdf, frames).map(|(p, _)| p)
}

/// [`penetration_of_vertices`] and each frame's summed depth `D_t`, metres.
pub fn penetration_by_frame(
    sdf: &SceneSdf,
    frames: &[Vec<[f64; 3]>],
) -> Result<(Penetration, Vec<f64>), EvalError> {
    if frames.is_empty() {
        return Err(EvalError::Empty { what: "penetration".into() });
    }
    let (mut any, mut inside, mut total) = (0usize, 0usize, 0usize);
    let mut per_frame = Vec::with_capacity(frames.len());
    for (t, verts) in frames.iter().enumerate() {
        let mut d_t = 0.0f64;
        for v in verts {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(EvalError::Frame {
                    what: "penetration".into(),
                    frame: t,
                    reason: "a vertex is not finite".into(),
                });
            }
            let d = sdf.depth(v.map(|c| c as f32));
            if d > 0.0 {
                inside += 1;
                d_t += f64::from(d);
            }
        }
        total += verts.len();
        any += usize::from(d_t > 0.0);
        per_frame.push(d_t);
    }
    let n = frames.len() as f64;
    let p = Penetration {
        pene_frames_pct: 100.0 * any as f64 / n,
        pene_vertex_pct: 100.0 * inside as f64 / total.max(1) as f64,
        pene_mean: per_frame.iter().sum::<f64>() / n,
        pene_max: per_frame.iter().copied().fold(0.0, f64::max),
        frames: frames.len(),
    };
    Ok((p, per_frame))
}

/// Penetration of an SMPL-X motion (`poses` 165 values and `trans` per frame, `betas` fixed)
/// of `body` in `sdf`.
pub fn penetration(
    sdf: &SceneSdf,
    body: &BodyModel,
    betas: &[f64],
    poses: &[Vec<f64>],
    trans: &[[f64; 3]],
) -> Result<Penetration, EvalError> {
    penetration_smplx_by_frame(sdf, body, betas, poses, trans).map(|(p, _)| p)
}

/// [`penetration`] and each frame's summed depth.
pub fn penetration_smplx_by_frame(
    sdf: &SceneSdf,
    body: &BodyModel,
    betas: &[f64],
    poses: &[Vec<f64>],
    trans: &[[f64; 3]],
) -> Result<(Penetration, Vec<f64>), EvalError> {
    if poses.len() != trans.len() {
        return Err(EvalError::Frame {
            what: "penetration".into(),
            frame: poses.len().min(trans.len()),
            reason: format!("{} poses but {} translations", poses.len(), trans.len()),
        });
    }
    let mut ws = body.workspace();
    let mut frames = Vec::with_capacity(poses.len());
    for (t, (p, tr)) in poses.iter().zip(trans).enumerate() {
        let params = BodyParams { betas, pose: p, trans: *tr };
        body.skin_into(&params, &mut ws).map_err(|source| EvalError::Body { frame: t, source })?;
        frames.push(ws.vertices().to_vec());
    }
    penetration_by_frame(sdf, &frames)
}

/// Foot sliding of a motion (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FootSliding {
    /// Weighted horizontal speed of the feet in contact, m/s.
    pub fs: f64,
    /// Contact pairs (frame pairs times foot joints) it averages.
    pub contact_pairs: usize,
}

/// Contact height of the foot-sliding metric, metres.
pub const CONTACT_HEIGHT_M: f64 = 0.05;
/// The foot joints of the metric (SMPL-X left/right ankle and foot).
pub const FOOT_JOINTS: [usize; 4] = [7, 8, 10, 11];

/// Foot sliding of `joints` (each frame's 55 SMPL-X joints, or any set containing
/// [`FOOT_JOINTS`] at those indices) at `fps` over a floor at `floor_y`.
pub fn foot_sliding(
    joints: &[Vec<[f64; 3]>],
    fps: f64,
    floor_y: f64,
) -> Result<FootSliding, EvalError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(EvalError::Parameter { name: "fps", value: fps, expected: "a positive rate" });
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for (t, pair) in joints.windows(2).enumerate() {
        for &j in &FOOT_JOINTS {
            let (Some(a), Some(b)) = (pair[0].get(j), pair[1].get(j)) else {
                return Err(EvalError::Frame {
                    what: "foot sliding".into(),
                    frame: t,
                    reason: format!("no joint {j}"),
                });
            };
            let h = 0.5 * (a[1] + b[1]) - floor_y;
            if !h.is_finite() {
                return Err(EvalError::Frame {
                    what: "foot sliding".into(),
                    frame: t,
                    reason: "a foot is not finite".into(),
                });
            }
            if h < CONTACT_HEIGHT_M {
                let s = ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() * fps;
                let w = (2.0 - 2f64.powf(h / CONTACT_HEIGHT_M)).clamp(0.0, 1.0);
                sum += s * w;
                n += 1;
            }
        }
    }
    Ok(FootSliding { fs: if n == 0 { 0.0 } else { sum / n as f64 }, contact_pairs: n })
}

/// Whether and when a point track came within a radius of its goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GoalReach {
    /// Distance at the last frame, metres.
    pub final_error_m: f64,
    /// The last frame is within the radius.
    pub success: bool,
    /// Seconds until the track first came within the radius (none: never).
    pub time_s: Option<f64>,
}

fn reach(
    track: &[[f64; 3]],
    goal: [f64; 3],
    radius: f64,
    fps: f64,
    horizontal: bool,
) -> Result<GoalReach, EvalError> {
    if track.is_empty() {
        return Err(EvalError::Empty { what: "goal reach".into() });
    }
    if !(radius.is_finite() && radius > 0.0) {
        return Err(EvalError::Parameter {
            name: "radius",
            value: radius,
            expected: "a positive distance",
        });
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(EvalError::Parameter { name: "fps", value: fps, expected: "a positive rate" });
    }
    let dist = |p: &[f64; 3]| {
        let dy = if horizontal { 0.0 } else { p[1] - goal[1] };
        ((p[0] - goal[0]).powi(2) + dy * dy + (p[2] - goal[2]).powi(2)).sqrt()
    };
    let last = track.last().map(dist).unwrap_or(f64::INFINITY);
    let first = track.iter().position(|p| dist(p) <= radius);
    Ok(GoalReach {
        final_error_m: last,
        success: last <= radius,
        time_s: first.map(|f| f as f64 / fps),
    })
}

/// Locomotion: the pelvis track against its target, horizontally (see the module docs).
pub fn locomotion(
    pelvis: &[[f64; 3]],
    target: [f64; 3],
    radius: f64,
    fps: f64,
) -> Result<GoalReach, EvalError> {
    reach(pelvis, target, radius, fps, true)
}

/// Reaching: the index-finger track against its goal, in 3D (see the module docs).
pub fn reaching(
    finger: &[[f64; 3]],
    goal: [f64; 3],
    radius: f64,
    fps: f64,
) -> Result<GoalReach, EvalError> {
    reach(finger, goal, radius, fps, false)
}
