//! The SMPL-X body for lingo: loading official SMPL-X `.npz` model files, forward kinematics,
//! linear blend skinning with pose correctives, the 28-joint set of the motion model,
//! left/right mirroring, marker layouts, and a built-in procedural default body in the same
//! layout (so that everything runs without licensed model files).
//!
//! Conventions (see DESIGN.md): Y up, metres, AMASS pose layout (55 x 3 axis-angle = 165).

pub mod default_body;
pub mod error;
mod isosurface;
pub mod joints;
pub mod kinematics;
pub mod markers;
pub mod mesh;
pub mod mirror;
pub mod model;
mod npz;
pub mod skinning;

pub use default_body::BUILTIN_BETAS;
pub use error::{BodyError, Result};
pub use joints::{MOTION_JOINTS, NUM_JOINTS, POSE_LEN, select_motion_joints};
pub use kinematics::RigidTransform;
pub use markers::{BoundMarkers, MarkerLayout, MarkerSpec};
pub use mirror::{mirror_joints, mirror_motion_joints, mirror_pose, mirror_trans};
pub use model::{BodyInfo, BodyModel, ModelSource};
pub use skinning::{BodyParams, PosedBody, SkinWorkspace};
