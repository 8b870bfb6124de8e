//! SMPL-X joint names, the kinematic tree, and the 28-joint set of the motion model.

/// Number of SMPL-X joints.
pub const NUM_JOINTS: usize = 55;
/// Length of an AMASS SMPL-X pose vector (55 joints x axis-angle).
pub const POSE_LEN: usize = NUM_JOINTS * 3;

/// SMPL-X joint names in model order (AMASS pose order).
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "jaw",
    "left_eye_smplhf",
    "right_eye_smplhf",
    "left_index1",
    "left_index2",
    "left_index3",
    "left_middle1",
    "left_middle2",
    "left_middle3",
    "left_pinky1",
    "left_pinky2",
    "left_pinky3",
    "left_ring1",
    "left_ring2",
    "left_ring3",
    "left_thumb1",
    "left_thumb2",
    "left_thumb3",
    "right_index1",
    "right_index2",
    "right_index3",
    "right_middle1",
    "right_middle2",
    "right_middle3",
    "right_pinky1",
    "right_pinky2",
    "right_pinky3",
    "right_ring1",
    "right_ring2",
    "right_ring3",
    "right_thumb1",
    "right_thumb2",
    "right_thumb3",
];

/// Parent of each SMPL-X joint (`-1` for the pelvis), as in the official `kintree_table`.
pub const SMPLX_PARENTS: [i32; NUM_JOINTS] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15, 20, 25,
    26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49,
    50, 21, 52, 53,
];

/// The 28 joints of the motion model's features: SMPL-X joints 0-21, the eyes (23, 24) and
/// the first index and ring joints of the left (25, 34) and right (40, 49) hands.
pub const MOTION_JOINTS: [usize; 28] = [
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 23, 24, 25, 34,
    40, 49,
];

/// Names of the 28 motion-model joints, in [`MOTION_JOINTS`] order.
pub fn motion_joint_names() -> [&'static str; 28] {
    MOTION_JOINTS.map(|j| JOINT_NAMES[j])
}

/// Picks the 28 motion-model joints out of 55 posed SMPL-X joints; `None` if fewer than 55.
pub fn select_motion_joints(joints: &[[f64; 3]]) -> Option<[[f64; 3]; 28]> {
    if joints.len() < NUM_JOINTS {
        return None;
    }
    Some(MOTION_JOINTS.map(|j| joints[j]))
}

/// For each joint, its left/right counterpart (itself for joints on the midline).
pub const MIRROR_JOINTS: [usize; NUM_JOINTS] = mirror_table();

/// For each of the 28 motion joints (by position in [`MOTION_JOINTS`]), the position of its
/// left/right counterpart.
pub const MIRROR_MOTION_JOINTS: [usize; 28] = [
    0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22, 26, 27,
    24, 25,
];

const fn mirror_table() -> [usize; NUM_JOINTS] {
    let mut t = [0usize; NUM_JOINTS];
    let mut i = 0;
    while i < NUM_JOINTS {
        t[i] = i;
        i += 1;
    }
    let pairs =
        [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (23, 24)];
    let mut p = 0;
    while p < pairs.len() {
        t[pairs[p].0] = pairs[p].1;
        t[pairs[p].1] = pairs[p].0;
        p += 1;
    }
    let mut h = 0;
    while h < 15 {
        t[25 + h] = 40 + h;
        t[40 + h] = 25 + h;
        h += 1;
    }
    t
}

/// Whether a joint belongs to the left chain (name starts with `left_`).
pub fn is_left(joint: usize) -> bool {
    JOINT_NAMES.get(joint).is_some_and(|n| n.starts_with("left_"))
}

/// Whether a joint belongs to the right chain (name starts with `right_`).
pub fn is_right(joint: usize) -> bool {
    JOINT_NAMES.get(joint).is_some_and(|n| n.starts_with("right_"))
}
