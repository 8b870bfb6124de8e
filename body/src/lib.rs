//! The SMPL-X body for lingo: loading official SMPL-X `.npz` model files, forward kinematics,
//! linear blend skinning with pose correctives, the 28-joint set of the motion model,
//! left/right mirroring, marker layouts, and a built-in procedural default body in the same
//! layout (so that everything runs without licensed model files).
//!
//! Conventions (see DESIGN.md): Y up, metres, AMASS pose layout (55 x 3 axis-angle = 165).
//! Pose vectors are absolute (as AMASS stores them; no hand mean is added). `betas` are the
//! shape columns of the file's `shapedirs` only: in SMPL-X 2020 files the first 300 of 400
//! (the last 100 are expression), in older SMPL-X files the first 10 of 20. Expression
//! columns are kept for writing the file back but not skinned (the face stays neutral).
//!
//! ```
//! use lingo_body::{BodyModel, BodyParams, MarkerLayout, mirror_pose};
//!
//! let model = BodyModel::builtin();
//! let mut ws = model.workspace();
//! let mut pose = vec![0.0; 165];
//! pose[3 * 18 + 1] = 0.8; // bend the left elbow
//! let params = BodyParams { betas: &[0.5], pose: &pose, trans: [0.0, 0.9, 0.0] };
//! model.skin_into(&params, &mut ws).unwrap();
//! assert_eq!(ws.vertices().len(), model.num_vertices());
//! let markers = MarkerLayout::builtin().bind(model).unwrap();
//! let positions = markers.positions(ws.vertices()).unwrap();
//! assert_eq!(positions.len(), 43);
//! let mirrored = mirror_pose(&pose).unwrap();
//! assert_eq!(mirrored[3 * 19 + 1], -0.8); // now the right elbow
//! ```

pub mod bvh;
pub mod clip;
pub mod deepmimic;
pub mod default_body;
pub mod error;
mod isosurface;
pub mod joints;
pub mod kinematics;
pub mod landmarks;
pub mod markers;
pub mod mesh;
pub mod mirror;
pub mod model;
pub mod npz;
pub mod retarget;
pub mod skinning;

pub use default_body::BUILTIN_BETAS;
pub use error::{BodyError, Result};
pub use joints::{MOTION_JOINTS, NUM_JOINTS, POSE_LEN, select_motion_joints};
pub use kinematics::RigidTransform;
pub use markers::{BoundMarkers, MarkerLayout, MarkerSpec, Placement};
pub use mirror::{mirror_joints, mirror_motion_joints, mirror_pose, mirror_trans};
pub use model::{BodyInfo, BodyModel, ModelSource};
pub use skinning::{BodyParams, PosedBody, SkinWorkspace};
