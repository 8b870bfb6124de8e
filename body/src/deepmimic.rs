//! DeepMimic motion clips (`humanoid3d_*.txt` in the `pybullet` wheel's `pybullet_data`):
//! reading them, forward kinematics of their 13-joint humanoid, and retargeting to the body
//! through the same bone-direction map as the CMU clips ([`crate::retarget::retarget_named`]).
//!
//! A clip is JSON: `{"Loop": "wrap"|"none", "Frames": [[...44 numbers...], ...]}`. Each frame
//! is its duration in seconds, the root position (3, metres, Y up), then quaternions
//! (w, x, y, z) of the root, chest, neck, right hip, the right knee angle (rad, about z),
//! the right ankle and shoulder quaternions, the right elbow angle, and the same for the left
//! side. The humanoid faces +X with its right on +Z. Its joint offsets are those of
//! `pybullet_data/humanoid/humanoid.urdf` at the clips' scale of 1/4.

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::bvh::BvhError;
use crate::retarget::NamedMotion;

/// Numbers in one frame of a DeepMimic clip.
pub const FRAME_LEN: usize = 44;

/// The 15 humanoid clips of pybullet 3.2.7, by file stem.
pub const CLIPS: [&str; 15] = [
    "humanoid3d_backflip",
    "humanoid3d_cartwheel",
    "humanoid3d_crawl",
    "humanoid3d_dance_a",
    "humanoid3d_dance_b",
    "humanoid3d_getup_facedown",
    "humanoid3d_getup_faceup",
    "humanoid3d_jump",
    "humanoid3d_kick",
    "humanoid3d_punch",
    "humanoid3d_roll",
    "humanoid3d_run",
    "humanoid3d_spin",
    "humanoid3d_spinkick",
    "humanoid3d_walk",
];

// Joint offsets from the parent joint, metres (URDF values / 4).
const CHEST: [f64; 3] = [0.0, 0.236151, 0.0];
const NECK: [f64; 3] = [0.0, 0.223894, 0.0];
const HIP: [f64; 3] = [0.0, 0.0, 0.084887];
const KNEE: [f64; 3] = [0.0, -0.421546, 0.0];
const ANKLE: [f64; 3] = [0.0, -0.409870, 0.0];
const SHOULDER: [f64; 3] = [-0.02405, 0.2435, 0.18311];
const ELBOW: [f64; 3] = [0.0, -0.274788, 0.0];
const WRIST: [f64; 3] = [0.0, -0.258947, 0.0];
// Points on the links that the CMU names need and DeepMimic has no joint for, in the link's
// frame: the mid spine, the head, the foot's ball and tip (from the foot box), the fingers.
const MID_SPINE: [f64; 3] = [0.0, 0.118, 0.0];
const HEAD: [f64; 3] = [0.0, 0.1, 0.0];
const HEAD_TOP: [f64; 3] = [0.0, 0.25, 0.0];
const TOE: [f64; 3] = [0.1, -0.04, 0.0];
const TOE_TIP: [f64; 3] = [0.1335, -0.04, 0.0];
const FINGERS: [f64; 3] = [0.0, -0.08, 0.0];

/// The CMU names [`DeepMimicClip::named_motion`] produces, in order.
pub const NAMES: [&str; 26] = [
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck1",
    "Head",
    "Head_end",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "LeftToeBase_end",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "RightToeBase_end",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LFingers",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RFingers",
];

#[derive(Deserialize)]
struct ClipFile {
    #[serde(rename = "Loop", default)]
    looping: Option<String>,
    #[serde(rename = "Frames")]
    frames: Vec<Vec<f64>>,
}

/// A DeepMimic clip as read from its file.
#[derive(Debug, Clone, PartialEq)]
pub struct DeepMimicClip {
    /// Source name (path or stem).
    pub name: String,
    /// Whether the clip is meant to loop (`"Loop": "wrap"`).
    pub looping: bool,
    /// Frames of [`FRAME_LEN`] numbers.
    pub frames: Vec<[f64; FRAME_LEN]>,
}

impl DeepMimicClip {
    /// Reads a clip file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, BvhError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| BvhError::Io { file: path.display().to_string(), source })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses a clip; `name` is used in errors. Every frame must have [`FRAME_LEN`] finite
    /// numbers, a positive duration and quaternions of length 0.5 to 1.5
    /// (the shipped backflip is up to 12% off unit; rotations are normalised).
    pub fn parse(text: &str, name: &str) -> Result<Self, BvhError> {
        let fail = |reason: String| BvhError::Retarget { file: name.into(), reason };
        let file: ClipFile =
            serde_json::from_str(text).map_err(|e| fail(format!("not a DeepMimic clip: {e}")))?;
        if file.frames.is_empty() {
            return Err(fail("\"Frames\" is empty".into()));
        }
        let mut frames = Vec::with_capacity(file.frames.len());
        for (f, row) in file.frames.iter().enumerate() {
            let row: [f64; FRAME_LEN] = row.as_slice().try_into().map_err(|_| {
                fail(format!("frame {f} has {} numbers, expected {FRAME_LEN}", row.len()))
            })?;
            if let Some(i) = row.iter().position(|v| !v.is_finite()) {
                return Err(fail(format!("frame {f}, value {i} is not finite")));
            }
            if row[0] < 0.0 || (row[0] == 0.0 && f + 1 < file.frames.len()) {
                return Err(fail(format!("frame {f} has duration {} s", row[0])));
            }
            for q in QUATS {
                let n = (row[q..q + 4].iter().map(|v| v * v).sum::<f64>()).sqrt();
                if !(0.5..=1.5).contains(&n) {
                    return Err(fail(format!("frame {f}: quaternion at {q} has norm {n}")));
                }
            }
            frames.push(row);
        }
        Ok(DeepMimicClip {
            name: name.into(),
            looping: file.looping.as_deref() == Some("wrap"),
            frames,
        })
    }

    /// Frames per second from the mean frame duration (the last frame's duration is unused).
    pub fn fps(&self) -> f64 {
        let n = self.frames.len().saturating_sub(1);
        if n == 0 {
            return 30.0;
        }
        let dt = self.frames[..n].iter().map(|f| f[0]).sum::<f64>() / n as f64;
        if dt > 0.0 { 1.0 / dt } else { 30.0 }
    }

    /// World positions of [`NAMES`] in one frame (Y up, metres, facing +X).
    pub fn positions(&self, f: usize) -> Option<Vec<[f64; 3]>> {
        self.frames.get(f).map(frame_positions)
    }

    /// The whole clip as named joint positions for [`crate::retarget::retarget_named`].
    pub fn named_motion(&self) -> NamedMotion {
        NamedMotion {
            name: self.name.clone(),
            fps: self.fps(),
            names: NAMES.iter().map(|s| s.to_string()).collect(),
            frames: self.frames.iter().map(frame_positions).collect(),
            leg_length: Vector3::from(KNEE).norm() + Vector3::from(ANKLE).norm(),
        }
    }
}

/// Offsets of the (w, x, y, z) quaternions in a frame: root, chest, neck, right hip, right
/// ankle, right shoulder, left hip, left ankle, left shoulder.
const QUATS: [usize; 9] = [4, 8, 12, 16, 21, 25, 30, 35, 39];

fn quat(row: &[f64; FRAME_LEN], i: usize) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        row[i],
        row[i + 1],
        row[i + 2],
        row[i + 3],
    ))
}

fn about_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

fn side(v: [f64; 3], right: bool) -> Vector3<f64> {
    Vector3::new(v[0], v[1], if right { v[2] } else { -v[2] })
}

fn frame_positions(row: &[f64; FRAME_LEN]) -> Vec<[f64; 3]> {
    let root_p = Vector3::new(row[1], row[2], row[3]);
    let root = quat(row, 4);
    let chest = root * quat(row, 8);
    let chest_p = root_p + root * Vector3::from(CHEST);
    let neck = chest * quat(row, 12);
    let neck_p = chest_p + chest * Vector3::from(NECK);
    let at = |p: Vector3<f64>| [p.x, p.y, p.z];
    let mut out = vec![
        at(root_p),
        at(root_p + root * Vector3::from(MID_SPINE)),
        at(chest_p),
        at(neck_p),
        at(neck_p + neck * Vector3::from(HEAD)),
        at(neck_p + neck * Vector3::from(HEAD_TOP)),
    ];
    // legs: (hip quat, knee angle, ankle quat) offsets per side
    for (right, hq, k, aq) in [(false, 30, 34, 35), (true, 16, 20, 21)] {
        let hip = root * quat(row, hq);
        let hip_p = root_p + root * side(HIP, right);
        let knee = hip * about_z(row[k]);
        let knee_p = hip_p + hip * Vector3::from(KNEE);
        let ankle = knee * quat(row, aq);
        let ankle_p = knee_p + knee * Vector3::from(ANKLE);
        out.extend([
            at(hip_p),
            at(knee_p),
            at(ankle_p),
            at(ankle_p + ankle * Vector3::from(TOE)),
            at(ankle_p + ankle * Vector3::from(TOE_TIP)),
        ]);
    }
    // arms: (shoulder quat, elbow angle) per side
    for (right, sq, e) in [(false, 39, 43), (true, 25, 29)] {
        let collar_p = chest_p + chest * Vector3::new(SHOULDER[0], SHOULDER[1], 0.0);
        let shoulder = chest * quat(row, sq);
        let shoulder_p = chest_p + chest * side(SHOULDER, right);
        let elbow = shoulder * about_z(row[e]);
        let elbow_p = shoulder_p + shoulder * Vector3::from(ELBOW);
        let wrist_p = elbow_p + elbow * Vector3::from(WRIST);
        out.extend([
            at(collar_p),
            at(shoulder_p),
            at(elbow_p),
            at(wrist_p),
            at(wrist_p + elbow * Vector3::from(FINGERS)),
        ]);
    }
    out
}
