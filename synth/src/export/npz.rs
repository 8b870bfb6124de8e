//! AMASS SMPL-X `.npz` export, so that SMPL-X tooling (AMASS loaders, `smplx`, viewers) can
//! read a synthesized motion as it reads an AMASS take.
//!
//! Coordinate frame: AMASS files are Z up; ours stay in the scene's world frame, **Y up**,
//! metres (root orientation and `trans` are not rotated). A loader that assumes AMASS's Z-up
//! floor must first rotate by -90° about X (`root_orient` and `trans`). No extra key says so,
//! since unknown keys can break strict AMASS loaders.

use std::path::Path;

use lingo_body::joints::POSE_LEN;
use lingo_body::npz::NpzOut;

use super::{ExportError, check_motion};
use crate::motion::SmplxMotion;

/// Number of shape coefficients AMASS SMPL-X files store (`betas` is padded or cut to it).
pub const AMASS_NUM_BETAS: usize = 16;

/// The genders AMASS files name (the SMPL-X model file a loader picks).
const GENDERS: [&str; 3] = ["neutral", "male", "female"];

/// Writes `motion` in the AMASS SMPL-X layout: `poses` (N, 165) and `trans` (N, 3) f64,
/// `betas` (16,) f64 (zero-padded, or cut after the 16th), 0-d `gender` and
/// `surface_model_type` (`"smplx"`) numpy unicode strings, 0-d `mocap_frame_rate` and
/// `mocap_time_length` (seconds) f64, 0-d `num_betas` i64, and the per-part slices AMASS also
/// stores: `root_orient` (N, 3), `pose_body` (N, 63), `pose_jaw` (N, 3), `pose_eye` (N, 6),
/// `pose_hand` (N, 90). Y up, not AMASS's Z up (see the module doc).
pub fn write_amass_npz(path: impl AsRef<Path>, motion: &SmplxMotion) -> Result<(), ExportError> {
    let path = path.as_ref();
    check_motion(motion, path)?;
    if !GENDERS.contains(&motion.gender.as_str()) {
        return Err(ExportError::Motion {
            file: path.into(),
            field: "gender".into(),
            reason: format!("is '{}', expected one of {}", motion.gender, GENDERS.join(", ")),
        });
    }
    let npz_err = |e| ExportError::Npz { file: path.into(), source: Box::new(e) };
    let mut out = NpzOut::create(path).map_err(npz_err)?;
    write_arrays(&mut out, motion).map_err(npz_err)?;
    out.finish().map_err(npz_err)
}

/// The AMASS arrays of a checked motion, in AMASS's key order.
fn write_arrays<W: std::io::Write + std::io::Seek>(
    out: &mut NpzOut<W>,
    motion: &SmplxMotion,
) -> lingo_body::Result<()> {
    let n = motion.len() as u64;
    out.unicode("gender", &motion.gender)?;
    out.unicode("surface_model_type", "smplx")?;
    out.scalar("mocap_frame_rate", motion.fps)?;
    out.scalar("mocap_time_length", motion.len() as f64 / motion.fps)?;
    out.array("trans", &[n, 3], motion.trans.iter().flatten().copied())?;
    out.array("poses", &[n, POSE_LEN as u64], motion.poses.iter().flatten().copied())?;
    let betas = (0..AMASS_NUM_BETAS).map(|i| motion.betas.get(i).copied().unwrap_or(0.0));
    out.array("betas", &[AMASS_NUM_BETAS as u64], betas)?;
    out.scalar("num_betas", AMASS_NUM_BETAS as i64)?;
    // the same poses cut into parts: root 0:3, body 3:66, jaw 66:69, eyes 69:75, hands 75:165
    for (key, a, b) in [
        ("root_orient", 0, 3),
        ("pose_body", 3, 66),
        ("pose_jaw", 66, 69),
        ("pose_eye", 69, 75),
        ("pose_hand", 75, 165),
    ] {
        let part = motion.poses.iter().flat_map(|p| p[a..b].iter().copied());
        out.array(key, &[n, (b - a) as u64], part)?;
    }
    Ok(())
}
