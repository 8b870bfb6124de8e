//! A synthesized motion as SMPL-X parameters at 30 fps, with the objects it moved: what every
//! exporter (glTF, BVH, AMASS npz, Parquet) reads.

use lingo_body::joints::POSE_LEN;

/// An SMPL-X motion: per frame a 55 x 3 axis-angle pose (AMASS order) and a root translation,
/// in the world frame of the scene (Y up, metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SmplxMotion {
    /// Frames per second (30 after interpolation).
    pub fps: f64,
    /// Shape coefficients (fixed over the motion).
    pub betas: Vec<f64>,
    /// "neutral", "male" or "female".
    pub gender: String,
    /// Per frame, 165 axis-angle values: root 0:3, body 3:66, jaw, eyes, hands.
    pub poses: Vec<[f64; POSE_LEN]>,
    /// Per frame, the root translation (metres).
    pub trans: Vec<[f64; 3]>,
}

impl SmplxMotion {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether it has no frames.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
}

/// A scene object the character carried: its rigid placement relative to where the scene
/// has it, per frame of the motion (identity when untouched).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTrack {
    /// The object's id in the scene spec.
    pub id: String,
    /// Per frame: the rotation (unit quaternion x, y, z, w) and translation applied to the
    /// object's scene geometry (world frame), so that `p' = R p + t`.
    pub placement: Vec<([f64; 4], [f64; 3])>,
}
