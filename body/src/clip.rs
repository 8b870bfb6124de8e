//! Motion clips in the body's own pose layout (AMASS SMPL-X axis-angle, 165 values a frame)
//! with root translation, sampled at any time by per-joint slerp. The simulated actor plays
//! these (retargeted from CMU BVH by [`crate::retarget`]).

use nalgebra::{UnitQuaternion, Vector3};

use crate::joints::{NUM_JOINTS, POSE_LEN};

/// A clip of SMPL-X poses at a fixed frame rate.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    /// Where the clip came from (file stem or a description).
    pub name: String,
    /// Frames per second.
    pub fps: f64,
    /// One AMASS pose (55 x 3 axis-angle, [`POSE_LEN`] values) per frame.
    pub poses: Vec<Vec<f64>>,
    /// SMPL-X `trans` per frame: metres, Y up (the pelvis sits at `trans + J_pelvis`).
    pub trans: Vec<[f64; 3]>,
}

impl MotionClip {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len().min(self.trans.len())
    }

    /// Whether the clip has no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Seconds from the first to the last frame (0 for one frame or none).
    pub fn duration_s(&self) -> f64 {
        if self.len() < 2 || self.fps <= 0.0 {
            return 0.0;
        }
        (self.len() - 1) as f64 / self.fps
    }

    /// The pose and translation at time `t` seconds, clamped to the clip: joint rotations are
    /// slerped between the two neighbouring frames, translation interpolated linearly.
    /// An empty clip gives the zero pose at the origin; short pose rows are zero-filled.
    pub fn sample(&self, t: f64) -> (Vec<f64>, [f64; 3]) {
        let n = self.len();
        if n == 0 {
            return (vec![0.0; POSE_LEN], [0.0; 3]);
        }
        let x = if self.fps > 0.0 && t.is_finite() { (t * self.fps).max(0.0) } else { 0.0 };
        let i0 = (x.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        let w = if i1 == i0 { 0.0 } else { (x - i0 as f64).clamp(0.0, 1.0) };
        let pose = slerp_pose(&self.poses[i0], &self.poses[i1], w);
        let (a, b) = (self.trans[i0], self.trans[i1]);
        let trans = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * w);
        (pose, trans)
    }

    /// The frames between `start_s` and `end_s` (clamped) as a new clip named
    /// `name[start-end]`; e.g. one walk cycle cut out of a longer take.
    pub fn subclip(&self, start_s: f64, end_s: f64) -> MotionClip {
        let n = self.len();
        let to_frame = |t: f64| ((t * self.fps).round().max(0.0) as usize).min(n.saturating_sub(1));
        let (a, b) = (to_frame(start_s), to_frame(end_s.max(start_s)));
        let range = if n == 0 { 0..0 } else { a..b + 1 };
        MotionClip {
            name: format!("{}[{start_s:.2}-{end_s:.2}]", self.name),
            fps: self.fps,
            poses: self.poses[range.clone()].to_vec(),
            trans: self.trans[range].to_vec(),
        }
    }
}

/// Per-joint slerp between two AMASS poses (`w` = 0 gives `a`, 1 gives `b`); the shorter
/// path is taken. Missing values count as zero rotation.
pub fn slerp_pose(a: &[f64], b: &[f64], w: f64) -> Vec<f64> {
    let mut out = vec![0.0; POSE_LEN];
    for j in 0..NUM_JOINTS {
        let get = |p: &[f64], k: usize| p.get(3 * j + k).copied().unwrap_or(0.0);
        let qa = UnitQuaternion::from_scaled_axis(Vector3::new(get(a, 0), get(a, 1), get(a, 2)));
        let qb = UnitQuaternion::from_scaled_axis(Vector3::new(get(b, 0), get(b, 1), get(b, 2)));
        // `try_slerp` fails only for antipodal quaternions; flipping `qb` (same rotation)
        // makes the pair take the short way.
        let qb = if qa.coords.dot(&qb.coords) < 0.0 {
            UnitQuaternion::new_unchecked(-qb.into_inner())
        } else {
            qb
        };
        let q = qa.try_slerp(&qb, w, 1e-12).unwrap_or(if w < 0.5 { qa } else { qb });
        let v = q.scaled_axis();
        out[3 * j..3 * j + 3].copy_from_slice(&[v.x, v.y, v.z]);
    }
    out
}
