//! Exporters of a synthesized [`SmplxMotion`]: BVH for animation tools, the AMASS SMPL-X
//! `.npz` for SMPL-X tooling, and one GLB with the scene, the moved objects and the skinned
//! body for viewers. Each checks the motion first and names the file, frame and field at fault.

pub mod bvh;
pub mod gltf;
pub mod npz;

use std::path::{Path, PathBuf};

use lingo_body::joints::{JOINT_NAMES, POSE_LEN};

use crate::motion::SmplxMotion;

pub use bvh::{BvhUnit, write_bvh};
pub use gltf::write_motion_glb;
pub use npz::{AMASS_NUM_BETAS, write_amass_npz};

/// What can stop an export; every variant names the output file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The motion has no frames: a BVH, npz or animation needs at least one.
    #[error("{}: the motion has no frames; nothing to export", file.display())]
    Empty {
        /// The output file.
        file: PathBuf,
    },
    /// A field of the motion is malformed (length, frame rate, gender).
    #[error("{}: motion field `{field}`: {reason}", file.display())]
    Motion {
        /// The output file.
        file: PathBuf,
        /// The field, e.g. `trans` or `fps`.
        field: String,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// A value of one frame is NaN or infinite.
    #[error("{}: frame {frame}: `{field}` is {value}, expected a finite number", file.display())]
    NotFinite {
        /// The output file.
        file: PathBuf,
        /// The frame (0-based).
        frame: usize,
        /// The value, e.g. `poses[47] (left_index1 y)`.
        field: String,
        /// The value found.
        value: f64,
    },
    /// An object track does not fit the scene or the motion.
    #[error("{}: object track '{id}': {reason}", file.display())]
    Object {
        /// The output file.
        file: PathBuf,
        /// The object id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// The body model refused the motion's shape or pose, or its skinning data are unusable.
    #[error("{}: body model: {reason}", file.display())]
    Body {
        /// The output file.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Writing the npz archive failed.
    #[error("{}: {source}", file.display())]
    Npz {
        /// The output file.
        file: PathBuf,
        /// The body crate's npz error (names the array).
        #[source]
        source: Box<lingo_body::BodyError>,
    },
    /// Assembling the GLB failed (a scene mesh is unusable, or it is over 4 GiB).
    #[error("{}: {source}", file.display())]
    Glb {
        /// The output file.
        file: PathBuf,
        /// The GLB writer's error (names the mesh).
        #[source]
        source: Box<lingo_scene::glb::GlbError>,
    },
    /// The file could not be written.
    #[error("{}: cannot write: {source}", file.display())]
    Io {
        /// The output file.
        file: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Writes `bytes` to `path`, naming the file in the error.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    std::fs::write(path, bytes).map_err(|source| ExportError::Io { file: path.into(), source })
}

/// Checks what every exporter relies on: at least one frame, a positive finite frame rate,
/// one translation per pose, finite betas, poses and translations.
fn check_motion(motion: &SmplxMotion, file: &Path) -> Result<(), ExportError> {
    let field_err = |field: &str, reason: String| ExportError::Motion {
        file: file.into(),
        field: field.into(),
        reason,
    };
    if motion.is_empty() {
        return Err(ExportError::Empty { file: file.into() });
    }
    if !(motion.fps.is_finite() && motion.fps > 0.0) {
        return Err(field_err("fps", format!("is {}, expected a positive frame rate", motion.fps)));
    }
    if motion.trans.len() != motion.poses.len() {
        let reason =
            format!("has {} frames but `poses` has {}", motion.trans.len(), motion.poses.len());
        return Err(field_err("trans", reason));
    }
    if let Some((i, b)) = motion.betas.iter().enumerate().find(|(_, b)| !b.is_finite()) {
        return Err(field_err(&format!("betas[{i}]"), format!("is {b}, expected a finite number")));
    }
    for (frame, (pose, trans)) in motion.poses.iter().zip(&motion.trans).enumerate() {
        check_frame(pose, trans, frame, file)?;
    }
    Ok(())
}

/// The first non-finite value of one frame, named by joint and axis.
fn check_frame(
    pose: &[f64; POSE_LEN],
    trans: &[f64; 3],
    frame: usize,
    file: &Path,
) -> Result<(), ExportError> {
    const AXES: [&str; 3] = ["x", "y", "z"];
    let not_finite = |field: String, value: f64| ExportError::NotFinite {
        file: file.into(),
        frame,
        field,
        value,
    };
    if let Some((k, &v)) = pose.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        let field = format!("poses[{k}] ({} {})", JOINT_NAMES[k / 3], AXES[k % 3]);
        return Err(not_finite(field, v));
    }
    if let Some((k, &v)) = trans.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(not_finite(format!("trans[{k}] ({})", AXES[k]), v));
    }
    Ok(())
}

/// Rest joints of the motion's shape (55, metres), with the body's refusal as an export error.
fn shaped_joints(
    body: &lingo_body::BodyModel,
    motion: &SmplxMotion,
    file: &Path,
) -> Result<Vec<[f64; 3]>, ExportError> {
    body.shaped_joints(&motion.betas)
        .map_err(|e| ExportError::Body { file: file.into(), reason: e.to_string() })
}
