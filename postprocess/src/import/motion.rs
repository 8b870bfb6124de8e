//! Motion in the body's own pose layout (a [`MotionClip`]) to store rows: the Z-up to Y-up
//! turn of AMASS, resampling to the store's 30 fps by per-joint slerp, forward kinematics
//! for the 28 feature joints, and clips over a frame range with the pelvis goal at its end.

use lingo_body::clip::MotionClip;
use lingo_body::{BodyModel, POSE_LEN};
use lingo_schemas::store::POSE_DIM;
use lingo_schemas::{ClipRow, FrameRow, GoalKind, Stage};
use nalgebra::{Matrix3, Rotation3, Vector3};

use super::ImportError;
use crate::frames::{STORE_FPS, pose_joints, store_frame_count};

/// The motion type of imported clips: the sources carry text, not the planner's labels.
pub const UNLABELLED: &str = "unlabelled";

/// The turn from a Z-up world (AMASS) to the store's Y-up one: `(x, y, z) -> (x, z, -y)`, a
/// rotation of -90 degrees about x (the same turn VICON takes without a calibration).
pub fn z_up_to_y_up() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
}

/// Turns every frame of `clip` by `turn` about the world origin: the root orientation
/// becomes `turn · R`, and `trans` moves so that the pelvis (at `trans + rest_pelvis` before
/// any rotation) lands at `turn · (trans + rest_pelvis)`.
pub fn rotate_world(clip: &mut MotionClip, turn: &Matrix3<f64>, rest_pelvis: [f64; 3]) {
    let j0 = Vector3::from(rest_pelvis);
    let t = Rotation3::from_matrix_unchecked(*turn);
    for (pose, trans) in clip.poses.iter_mut().zip(clip.trans.iter_mut()) {
        let aa = Vector3::new(pose[0], pose[1], pose[2]);
        let r = Rotation3::new(aa);
        let turned = (t * r).scaled_axis();
        pose[..3].copy_from_slice(turned.as_slice());
        let p = turn * (Vector3::from(*trans) + j0) - j0;
        *trans = [p.x, p.y, p.z];
    }
}

/// The clip at `fps`: frames at `k / fps` over the clip's duration, each slerped per joint
/// between its two neighbouring source frames (a 60 fps clip gives every other frame).
pub fn resample(clip: &MotionClip, fps: f64) -> MotionClip {
    let n = if clip.is_empty() { 0 } else { store_frame_count(clip.duration_s(), fps) };
    let (poses, trans): (Vec<_>, Vec<_>) = (0..n).map(|k| clip.sample(k as f64 / fps)).unzip();
    MotionClip { name: clip.name.clone(), fps, poses, trans }
}

/// Store frames of a clip already at the store's rate: the poses and `trans` as given,
/// the 28 joints by forward kinematics of `model` with `betas`, no objects, no markers.
pub fn frames_of(
    clip: &MotionClip,
    model: &BodyModel,
    betas: &[f64],
    scene: &str,
    take: &str,
) -> Result<Vec<FrameRow>, ImportError> {
    let mut ws = model.workspace();
    let betas32: Vec<f32> = betas.iter().map(|&b| b as f32).collect();
    let mut rows = Vec::with_capacity(clip.len());
    for (k, (pose, trans)) in clip.poses.iter().zip(&clip.trans).enumerate() {
        let mut full = vec![0.0; POSE_LEN];
        full[..pose.len().min(POSE_LEN)].copy_from_slice(&pose[..pose.len().min(POSE_LEN)]);
        let posed = pose_joints(model, &mut ws, betas, &full, *trans)?;
        let mut poses = [0.0f32; POSE_DIM];
        for (p, v) in poses.iter_mut().zip(&full) {
            *p = *v as f32;
        }
        rows.push(FrameRow {
            scene_id: scene.to_string(),
            take_id: take.to_string(),
            frame_index: k as u32,
            time_s: k as f64 / STORE_FPS,
            poses,
            trans: trans.map(|v| v as f32),
            betas: betas32.clone(),
            joints: posed.motion_joints(),
            objects: Vec::new(),
            contact_left: false,
            contact_right: false,
            mirrored: false,
            marker_rms_m: f32::NAN,
            marker_flags: Vec::new(),
            marker_residual_m: Vec::new(),
        });
    }
    Ok(rows)
}

/// A clip over frames `[start, end)` of a take with text, as a locomotion-like stretch whose
/// goal is the pelvis (joint 0) at its last frame; `index` numbers it in the take.
pub fn pelvis_clip(
    frames: &[FrameRow],
    index: usize,
    range: std::ops::Range<usize>,
    text: &str,
    variants: Vec<String>,
) -> Option<ClipRow> {
    let first = frames.first()?;
    let end = range.end.min(frames.len());
    if range.start >= end {
        return None;
    }
    Some(ClipRow {
        clip_id: format!("{}-{:03}", first.take_id, index),
        scene_id: first.scene_id.clone(),
        take_id: first.take_id.clone(),
        start_frame: range.start as u32,
        end_frame: end as u32,
        motion_type: UNLABELLED.into(),
        stage: Stage::Locomotion,
        text: text.to_string(),
        text_variants: variants,
        goal: Some(frames[end - 1].joints[0]),
        goal_kind: GoalKind::Pelvis,
        object_id: None,
        hand: None,
        hand_contact_frame: None,
        mirrored: false,
        source_clip_id: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_turn_maps_z_up_to_y_up_and_moves_the_pelvis_with_it() {
        let t = z_up_to_y_up();
        let up = t * Vector3::new(0.0, 0.0, 1.0);
        assert!((up - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((t.determinant() - 1.0).abs() < 1e-12);
        let j0 = [0.0, 0.3, -0.02];
        let mut clip = MotionClip {
            name: "c".into(),
            fps: 30.0,
            poses: vec![vec![0.0; POSE_LEN]],
            trans: vec![[1.0, 2.0, 0.9]],
        };
        rotate_world(&mut clip, &t, j0);
        // pelvis (1, 2.3, 0.88) in Z up is (1, 0.88, -2.3) in Y up
        let p = Vector3::from(clip.trans[0]) + Vector3::from(j0);
        assert!((p - Vector3::new(1.0, 0.88, -2.3)).norm() < 1e-12, "{p:?}");
        // the identity root becomes the turn itself
        let r = Rotation3::new(Vector3::new(clip.poses[0][0], clip.poses[0][1], clip.poses[0][2]));
        assert!((r.matrix() - t).norm() < 1e-12);
    }

    #[test]
    fn resampling_a_60_fps_clip_keeps_every_other_frame() {
        let n = 61;
        let clip = MotionClip {
            name: "c".into(),
            fps: 60.0,
            poses: (0..n)
                .map(|k| {
                    let mut p = vec![0.0; POSE_LEN];
                    p[4] = k as f64 * 0.01;
                    p
                })
                .collect(),
            trans: (0..n).map(|k| [k as f64 / 60.0, 0.0, 0.0]).collect(),
        };
        let r = resample(&clip, 30.0);
        assert_eq!(r.len(), 31);
        for k in 0..31 {
            assert!((r.trans[k][0] - k as f64 / 30.0).abs() < 1e-12);
            assert!((r.poses[k][4] - 2.0 * k as f64 * 0.01).abs() < 1e-9);
        }
    }
}
