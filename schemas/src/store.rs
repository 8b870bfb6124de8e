//! The post-processed store: the per-frame body table ([`frames`]) and the clip table
//! ([`clips`]), both in the scene's world frame (Y up, metres), written as Parquet under
//! Hive-style partitions (`store/frames/scene=<id>/take=<id>/`, `store/clips/scene=<id>/`).

pub mod clips;
pub mod frames;

use serde::{Deserialize, Serialize};

pub use clips::ClipRow;
pub use frames::{FrameRow, ObjectPose};

/// Length of the SMPL-X `poses` vector in AMASS order (55 joints × axis-angle 3).
pub const POSE_DIM: usize = 165;
/// Number of joints in the model's motion features (see DESIGN.md §4).
pub const JOINT_COUNT: usize = 28;
/// Length of the flattened joint vector (`JOINT_COUNT` × xyz).
pub const JOINTS_DIM: usize = JOINT_COUNT * 3;

/// The stage a clip belongs to (the synthesis stages of the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Walking towards a goal.
    Locomotion,
    /// Reaching for and grasping an object with a hand.
    Grasp,
    /// Interacting with the scene or a held object (sit, lie, pour, ...).
    Interaction,
    /// Letting go of a held object.
    Release,
}

impl Stage {
    /// Every stage.
    pub const ALL: [Self; 4] = [Self::Locomotion, Self::Grasp, Self::Interaction, Self::Release];

    /// The stored string.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Locomotion => "locomotion",
            Self::Grasp => "grasp",
            Self::Interaction => "interaction",
            Self::Release => "release",
        }
    }

    /// Parses the stored string.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == text)
    }
}

/// What a clip's goal location constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalKind {
    /// The pelvis should reach the goal (locomotion, sitting).
    Pelvis,
    /// A hand should reach the goal (reaching, grasping).
    Hand,
    /// The clip has no goal.
    None,
}

impl GoalKind {
    /// Every goal kind.
    pub const ALL: [Self; 3] = [Self::Pelvis, Self::Hand, Self::None];

    /// The stored string.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pelvis => "pelvis",
            Self::Hand => "hand",
            Self::None => "none",
        }
    }

    /// Parses the stored string.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == text)
    }
}
