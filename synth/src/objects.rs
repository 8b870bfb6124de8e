//! Carried objects: from the frame of a grasp stage where the acting hand's index finger
//! comes closest to the object, the object keeps its placement relative to that wrist; from
//! the frame of the release stage where the finger comes closest to the release goal, it
//! stays where it was left.

use lingo_body::{BodyModel, BodyParams};
use lingo_planner::decompose::{Stage, StageCategory};
use lingo_scene::Scene;
use lingo_schemas::Hand;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::error::SynthError;
use crate::motion::{ObjectTrack, SmplxMotion};
use crate::rollout::StageReport;

/// SMPL-X wrist and first index joint of each hand.
fn hand_joints(hand: Hand) -> (usize, usize) {
    match hand {
        Hand::Left => (20, 25),
        Hand::Right => (21, 40),
    }
}

/// Per frame, the world rotation and position of the wrists and the index-finger positions.
struct HandFrames {
    wrist: Vec<[(Matrix3<f64>, Vector3<f64>); 2]>,
    index: Vec<[Vector3<f64>; 2]>,
}

fn hand_frames(body: &BodyModel, motion: &SmplxMotion) -> Result<HandFrames, SynthError> {
    let mut ws = body.workspace();
    let mut out = HandFrames { wrist: Vec::new(), index: Vec::new() };
    for i in 0..motion.len() {
        let p = BodyParams { betas: &motion.betas, pose: &motion.poses[i], trans: motion.trans[i] };
        body.pose_joints_into(&p, &mut ws)
            .map_err(|e| SynthError::Fit(format!("frame {i}: {e}")))?;
        let world = |j: usize| {
            let a = ws.joint_transforms()[j];
            // A_j = G_j [I | -J_j]: G_j's rotation, and its origin at the posed joint
            (a.rot, Vector3::from(ws.joints()[j]))
        };
        let (lw, li) = hand_joints(Hand::Left);
        let (rw, ri) = hand_joints(Hand::Right);
        out.wrist.push([world(lw), world(rw)]);
        out.index.push([Vector3::from(ws.joints()[li]), Vector3::from(ws.joints()[ri])]);
    }
    Ok(out)
}

/// When a hand took an object and let it go, in 30 fps frames.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Contact {
    /// The object.
    pub object: String,
    /// The hand.
    pub hand: Hand,
    /// Stage number of the grasp.
    pub step_id: u32,
    /// From this frame the object follows the wrist.
    pub attach_frame: usize,
    /// From this frame it stays where it was left (none: held to the end).
    pub release_frame: Option<usize>,
}

/// The tracks of the hand-held objects `held` over `motion` (30 fps) given the stages and
/// their 10 fps frame ranges, with the contacts that moved them.
pub fn object_tracks(
    body: &BodyModel,
    motion: &SmplxMotion,
    stages: &[Stage],
    reports: &[StageReport],
    held: &[&str],
    scene: &Scene,
) -> Result<(Vec<ObjectTrack>, Vec<Contact>), SynthError> {
    let hands = hand_frames(body, motion)?;
    let n = motion.len();
    let scale = (motion.fps / crate::smplx::MODEL_FPS).round().max(1.0) as usize;
    let range = |r: &StageReport| (r.frames.0 * scale).min(n)..(r.frames.1 * scale).min(n);
    let mut tracks = Vec::new();
    let mut contacts: Vec<Contact> = Vec::new();
    for &id in held {
        let centre = scene.spec.object(id).map(|o| Vector3::from(o.aabb.center().map(f64::from)));
        let Some(centre) = centre else { continue };
        let mut place = vec![(Matrix3::identity(), Vector3::zeros()); n];
        for (s, r) in stages.iter().zip(reports) {
            if s.object.as_deref() != Some(id) {
                continue;
            }
            let Some(hand) = s.hand else { continue };
            let h = hand as usize;
            let frames = range(r);
            match s.category {
                StageCategory::Grasp => {
                    let at = |f: usize| place[f].0 * centre + place[f].1;
                    let a = closest(&hands, h, frames.clone(), at);
                    if let Some(a) = a {
                        follow(&mut place, &hands, h, a);
                        contacts.push(Contact {
                            object: id.to_string(),
                            hand,
                            step_id: s.step_id,
                            attach_frame: a,
                            release_frame: None,
                        });
                    }
                }
                StageCategory::Release => {
                    let goal = s.goal.map(Vector3::from);
                    let target = |f: usize| goal.unwrap_or(place[f].0 * centre + place[f].1);
                    if let Some(r) = closest(&hands, h, frames.clone(), target) {
                        let keep = place[r];
                        place[r..].iter_mut().for_each(|p| *p = keep);
                        if let Some(c) = contacts.iter_mut().rev().find(|c| c.object == id) {
                            c.release_frame = Some(r);
                        }
                    }
                }
                _ => {}
            }
        }
        tracks.push(ObjectTrack {
            id: id.to_string(),
            placement: place.iter().map(to_quat).collect(),
        });
    }
    Ok((tracks, contacts))
}

/// The frame of `frames` where hand `h`'s index finger is closest to `target(frame)`.
fn closest(
    hands: &HandFrames,
    h: usize,
    frames: std::ops::Range<usize>,
    target: impl Fn(usize) -> Vector3<f64>,
) -> Option<usize> {
    frames.min_by(|&a, &b| {
        let d = |f: usize| (hands.index[f][h] - target(f)).norm();
        d(a).total_cmp(&d(b))
    })
}

/// From frame `a` on, the placement keeps its pose relative to wrist `h`.
fn follow(place: &mut [(Matrix3<f64>, Vector3<f64>)], hands: &HandFrames, h: usize, a: usize) {
    let (ra, ta) = place[a];
    let (wr_a, wt_a) = hands.wrist[a][h];
    for (p, w) in place.iter_mut().zip(&hands.wrist).skip(a) {
        let (wr, wt) = w[h];
        let rel = wr * wr_a.transpose();
        *p = (rel * ra, rel * (ta - wt_a) + wt);
    }
}

fn to_quat(p: &(Matrix3<f64>, Vector3<f64>)) -> ([f64; 4], [f64; 3]) {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(p.0));
    ([q.i, q.j, q.k, q.w], [p.1.x, p.1.y, p.1.z])
}
