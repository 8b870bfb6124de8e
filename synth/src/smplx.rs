//! Joints to SMPL-X: each 10 fps frame of the 28 motion joints fitted to pose and translation
//! (betas fixed) with post-processing's Levenberg–Marquardt joint fit, warm-started from the
//! previous frame, then resampled to 30 fps by slerp of the joint rotations.

use lingo_body::joints::{MOTION_JOINTS, POSE_LEN};
use lingo_body::{BodyModel, BodyParams};
use lingo_postprocess::fit::joints::{JointFitConfig, JointFitter};
use nalgebra::{UnitQuaternion, Vector3};

use crate::error::SynthError;
use crate::motion::SmplxMotion;
use crate::start::Frame;

/// Rate of the model's frames.
pub const MODEL_FPS: f64 = 10.0;
/// Rate of the exported motion.
pub const EXPORT_FPS: f64 = 30.0;

/// The fitted 10 fps motion and how closely it follows the joints.
#[derive(Debug, Clone)]
pub struct SmplxFit {
    /// The motion at [`MODEL_FPS`].
    pub motion: SmplxMotion,
    /// Mean joint distance of each frame's fit, metres.
    pub frame_error_m: Vec<f64>,
}

/// Fits SMPL-X pose and translation to every frame of `frames` (the 28 motion joints at
/// 10 fps) on `body` with fixed `betas`.
pub fn fit_joints(
    body: &BodyModel,
    frames: &[Frame],
    betas: &[f64],
) -> Result<SmplxFit, SynthError> {
    let fit_err = |e: lingo_postprocess::fit::FitError| SynthError::Fit(e.to_string());
    let mut fitter = JointFitter::new(body, &MOTION_JOINTS, betas, JointFitConfig::default())
        .map_err(fit_err)?;
    let mut poses = Vec::with_capacity(frames.len());
    let mut trans = Vec::with_capacity(frames.len());
    let mut frame_error_m = Vec::with_capacity(frames.len());
    for (i, f) in frames.iter().enumerate() {
        let pos: Vec<[f64; 3]> = f.iter().map(|p| p.map(f64::from)).collect();
        let (x, err) = fitter.fit_frame(i, &pos).map_err(fit_err)?;
        let mut pose = [0.0; POSE_LEN];
        pose[..x.len() - 3].copy_from_slice(&x[3..]);
        poses.push(pose);
        trans.push([x[0], x[1], x[2]]);
        frame_error_m.push(err);
    }
    let motion = SmplxMotion {
        fps: MODEL_FPS,
        betas: betas.to_vec(),
        gender: "neutral".into(),
        poses,
        trans,
    };
    Ok(SmplxFit { motion, frame_error_m })
}

/// Resamples `motion` by an integer `factor` (3: 10 to 30 fps): joint rotations by slerp,
/// translation linearly; the last frame is kept, so N frames become (N - 1) * factor + 1.
pub fn upsample(motion: &SmplxMotion, factor: usize) -> SmplxMotion {
    let factor = factor.max(1);
    let n = motion.len();
    let mut poses = Vec::with_capacity(n.saturating_sub(1) * factor + 1);
    let mut trans = Vec::with_capacity(poses.capacity());
    for i in 0..n {
        let steps = if i + 1 < n { factor } else { 1 };
        for s in 0..steps {
            let t = s as f64 / factor as f64;
            let j = (i + 1).min(n - 1);
            poses.push(slerp_pose(&motion.poses[i], &motion.poses[j], t));
            let (a, b) = (motion.trans[i], motion.trans[j]);
            trans.push([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t));
        }
    }
    SmplxMotion { fps: motion.fps * factor as f64, poses, trans, ..motion.clone() }
}

/// Per joint, the rotation `t` of the way from `a` to `b` (the shorter arc).
fn slerp_pose(a: &[f64; POSE_LEN], b: &[f64; POSE_LEN], t: f64) -> [f64; POSE_LEN] {
    let mut out = [0.0; POSE_LEN];
    for j in 0..POSE_LEN / 3 {
        let q = |p: &[f64; POSE_LEN]| {
            UnitQuaternion::from_scaled_axis(Vector3::new(p[3 * j], p[3 * j + 1], p[3 * j + 2]))
        };
        let (qa, qb) = (q(a), q(b));
        let qb = if qa.coords.dot(&qb.coords) < 0.0 {
            UnitQuaternion::new_unchecked(-qb.into_inner())
        } else {
            qb
        };
        let r = qa.try_slerp(&qb, t, 1e-9).unwrap_or(qa).scaled_axis();
        out[3 * j..3 * j + 3].copy_from_slice(r.as_slice());
    }
    out
}

/// The 28 motion joints of `body` posed by frame `i` of `motion` (world, metres).
pub fn motion_joints(
    body: &BodyModel,
    motion: &SmplxMotion,
    i: usize,
) -> Result<Frame, SynthError> {
    let params =
        BodyParams { betas: &motion.betas, pose: &motion.poses[i], trans: motion.trans[i] };
    let mut ws = body.workspace();
    body.pose_joints_into(&params, &mut ws).map_err(|e| SynthError::Fit(e.to_string()))?;
    let j = ws.joints();
    Ok(MOTION_JOINTS.map(|k| j[k].map(|v| v as f32)))
}
