//! SMPL-X fitting to optical markers: per-actor calibration of shape and marker offsets, then
//! per-frame Levenberg–Marquardt on pose and translation.
//!
//! Interface contract (the store pipeline calls only this): markers are given in the
//! canonical world frame (Y up, metres), one `Option<[f64; 3]>` per marker of the layout, in
//! layout order; `None` is an occluded marker (a non-finite coordinate counts as occluded).
//!
//! Method:
//! - Each marker is a point fixed to its layout vertex in the rest pose (vertex + a 3D
//!   offset) and skinned with that vertex's weights ([`marker_model`]). Pose correctives are
//!   skipped in fitting (the built-in body has none).
//! - [`Fitter::calibrate`] picks frames spread over the take and alternates pose fits with a
//!   joint solve of betas and all marker offsets, as MoSh++ does ([`calibrate`]).
//! - [`Fitter::fit_frame`] / [`Fitter::fit_sequence`] fit translation and the root and 21
//!   body joints (axis-angle; jaw, eyes and hands stay at rest) by Levenberg–Marquardt with
//!   analytic Jacobians through the kinematic chain and skinning, warm-started from a
//!   constant-velocity prediction, with a smoothness term towards that prediction, a pose
//!   prior, soft knee limits and a Geman–McClure robust loss ([`solver`]).

pub mod calibrate;
pub mod joints;
pub mod layout_fit;
pub mod marker_model;
pub mod residuals;
pub mod sheet;
pub mod solver;

use lingo_body::{BodyModel, MarkerLayout, POSE_LEN};
use nalgebra::Vector3;

use marker_model::{FIT_JOINTS, FRAME_PARAMS, MarkerModel, RestShape};
use solver::{FrameProblem, FrameX, Scratch, Weights};

/// One frame of observed markers, in layout order, world frame (Y up, metres).
pub type MarkerObs = Vec<Option<[f64; 3]>>;

/// Fitting settings. Distances in metres, angles in radians; the defaults suit a 40–60
/// marker set at 100–120 Hz.
#[derive(Debug, Clone)]
pub struct FitConfig {
    /// Betas to fit (at most the model's count).
    pub num_betas: usize,
    /// Calibration frames per actor.
    pub calibration_frames: usize,
    /// Calibration rounds (pose step then shape-and-offset step).
    pub calibration_rounds: usize,
    /// Marker residual scale: a residual of this size costs as much as one σ of a prior.
    pub marker_sigma_m: f64,
    /// Geman–McClure scale of the robust marker loss.
    pub robust_scale_m: f64,
    /// Pose prior σ of each body-joint axis-angle component (towards the rest pose).
    pub pose_prior_rad: f64,
    /// Smoothness σ of body-joint angles about the constant-velocity prediction (per frame
    /// at the rate being fitted: an acceleration bound of σ·rate² rad/s²; the default is
    /// loose enough for 30 fps, where ThomasFechten fits within 1 mm RMS of 120 Hz).
    pub smooth_rad: f64,
    /// Smoothness σ of the root translation about its prediction (per frame, like
    /// [`FitConfig::smooth_rad`]).
    pub smooth_trans_m: f64,
    /// Levenberg–Marquardt iterations per tracked frame.
    pub max_iterations: u32,
    /// Iterations for a frame fitted from scratch (first frame, calibration, re-starts).
    pub cold_iterations: u32,
    /// Fewest visible markers for a frame to be fitted (otherwise the pose is held).
    pub min_visible: usize,
    /// Prior σ of each beta.
    pub beta_prior: f64,
    /// Prior σ of a marker's offset change along the skin normal.
    pub offset_normal_m: f64,
    /// Prior σ of a marker's offset change along the skin.
    pub offset_tangent_m: f64,
    /// A tracked frame where at least [`FitConfig::restart_markers`] markers are further
    /// than this from the model is also fitted from scratch (the better fit is kept): one
    /// loose marker does not restart, a lost limb does.
    pub restart_distance_m: f64,
    /// How many markers beyond [`FitConfig::restart_distance_m`] make a restart.
    pub restart_markers: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            num_betas: 10,
            calibration_frames: 12,
            calibration_rounds: 4,
            marker_sigma_m: 0.01,
            robust_scale_m: 0.03,
            pose_prior_rad: 1.0,
            smooth_rad: 0.1,
            smooth_trans_m: 0.02,
            max_iterations: 8,
            cold_iterations: 60,
            min_visible: 6,
            beta_prior: 1.0,
            offset_normal_m: 0.003,
            offset_tangent_m: 0.02,
            restart_distance_m: 0.05,
            restart_markers: 3,
        }
    }
}

/// What per-actor calibration found: shape and per-marker offsets.
#[derive(Debug, Clone)]
pub struct ActorFit {
    /// SMPL-X shape coefficients.
    pub betas: Vec<f64>,
    /// Marker offsets from the skin, metres, in layout order (the component of each
    /// marker's displacement along its vertex normal).
    pub marker_offsets: Vec<f64>,
    /// Marker RMS residual over the calibration frames, metres.
    pub marker_rms_m: f64,
    /// Each marker's full rest-pose displacement from its vertex, metres.
    pub marker_displacements_m: Vec<[f64; 3]>,
    /// Indices of the frames calibration used.
    pub calibration_frames: Vec<usize>,
}

/// One fitted frame.
#[derive(Debug, Clone)]
pub struct FrameFit {
    /// Pose in the AMASS layout (165 values, axis-angle).
    pub pose: Vec<f64>,
    /// Root translation, metres.
    pub trans: [f64; 3],
    /// RMS over the visible markers, metres.
    pub marker_rms_m: f64,
    /// Per-marker residual (metres), `None` where the marker was not seen.
    pub marker_residual_m: Vec<Option<f64>>,
    /// Solver iterations used.
    pub iterations: u32,
    /// Whether the frame was fitted; false when too few markers were seen and the previous
    /// pose was held.
    pub fitted: bool,
    /// The 55 posed joints (world, metres), hands and face at rest.
    pub joints: Vec<[f64; 3]>,
    /// The fitted model's marker positions (world, metres), in layout order.
    pub model_markers: Vec<[f64; 3]>,
}

/// Why fitting failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The body model or marker layout was rejected by the body crate.
    #[error("body model or marker layout: {0}")]
    Body(#[from] lingo_body::BodyError),
    /// The layout cannot be fitted.
    #[error("marker layout: {reason}")]
    Layout {
        /// What is wrong.
        reason: String,
    },
    /// A frame has the wrong number of markers.
    #[error("frame {frame}: {found} markers, expected {expected} (one per layout marker)")]
    MarkerCount {
        /// Frame index in the input.
        frame: usize,
        /// Markers given.
        found: usize,
        /// Markers in the layout.
        expected: usize,
    },
    /// No frame sees enough markers to calibrate on.
    #[error("none of {frames} frames sees at least {min_visible} markers to calibrate on")]
    NoCalibrationFrames {
        /// Frames given.
        frames: usize,
        /// Markers a frame must see.
        min_visible: usize,
    },
}

/// A fitter for one body model and marker layout.
#[derive(Debug)]
pub struct Fitter {
    config: FitConfig,
    model: MarkerModel,
    shape: RestShape,
    actor: Option<ActorFit>,
    prev: Option<FrameX>,
    prev2: Option<FrameX>,
    scratch: Scratch,
}

/// Converts one frame to vectors, checking the marker count; non-finite means unseen.
fn to_vectors(
    obs: &[Option<[f64; 3]>],
    frame: usize,
    expected: usize,
) -> Result<Vec<Option<Vector3<f64>>>, FitError> {
    if obs.len() != expected {
        return Err(FitError::MarkerCount { frame, found: obs.len(), expected });
    }
    Ok(obs
        .iter()
        .map(|o| o.filter(|p| p.iter().all(|c| c.is_finite())).map(Vector3::from))
        .collect())
}

impl Fitter {
    /// A fitter for `body` with `layout`. Until [`Fitter::calibrate`] (or
    /// [`Fitter::set_actor`]) the shape is the mean (zero betas) and the offsets are the
    /// layout's.
    pub fn new(
        body: &BodyModel,
        layout: &MarkerLayout,
        config: FitConfig,
    ) -> Result<Self, FitError> {
        let model = MarkerModel::new(body, layout, config.num_betas)?;
        let shape = model.rest_shape(&vec![0.0; model.num_betas], &model.layout_offsets());
        Ok(Self {
            config,
            model,
            shape,
            actor: None,
            prev: None,
            prev2: None,
            scratch: Scratch::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &FitConfig {
        &self.config
    }

    /// Marker names in layout order.
    pub fn marker_names(&self) -> &[String] {
        &self.model.names
    }

    /// The current calibration, if any.
    pub fn actor(&self) -> Option<&ActorFit> {
        self.actor.as_ref()
    }

    /// Uses a calibration found earlier (e.g. on another take of the same actor).
    pub fn set_actor(&mut self, actor: &ActorFit) -> Result<(), FitError> {
        let nm = self.model.len();
        if actor.marker_displacements_m.len() != nm {
            return Err(FitError::Layout {
                reason: format!(
                    "actor calibration has {} marker displacements, the layout {nm} markers",
                    actor.marker_displacements_m.len()
                ),
            });
        }
        let mut betas = actor.betas.clone();
        betas.resize(self.model.num_betas, 0.0);
        let d: Vec<Vector3<f64>> =
            actor.marker_displacements_m.iter().map(|&v| Vector3::from(v)).collect();
        self.shape = self.model.rest_shape(&betas, &d);
        self.actor = Some(actor.clone());
        Ok(())
    }

    /// Calibrates shape and marker offsets on a set of frames of one actor (it picks
    /// [`FitConfig::calibration_frames`] of them, spread over the input).
    pub fn calibrate(&mut self, frames: &[MarkerObs]) -> Result<ActorFit, FitError> {
        let nm = self.model.len();
        let vecs = frames
            .iter()
            .enumerate()
            .map(|(i, f)| to_vectors(f, i, nm))
            .collect::<Result<Vec<_>, _>>()?;
        let cal = calibrate::calibrate(&self.model, &vecs, &self.config)?;
        self.shape = cal.shape;
        let actor = ActorFit {
            betas: self.shape.betas.clone(),
            marker_offsets: self
                .shape
                .offsets
                .iter()
                .zip(&self.model.normals)
                .map(|(d, n)| d.dot(n))
                .collect(),
            marker_rms_m: cal.rms,
            marker_displacements_m: self.shape.offsets.iter().map(|&d| d.into()).collect(),
            calibration_frames: cal.frames,
        };
        self.actor = Some(actor.clone());
        self.reset_sequence();
        Ok(actor)
    }

    /// Forgets the previous frames, so the next [`Fitter::fit_frame`] starts a new sequence.
    pub fn reset_sequence(&mut self) {
        self.prev = None;
        self.prev2 = None;
    }

    /// Fits every frame of a sequence (warm start, temporal smoothness), after `calibrate`.
    pub fn fit_sequence(&mut self, frames: &[MarkerObs]) -> Result<Vec<FrameFit>, FitError> {
        self.reset_sequence();
        frames.iter().enumerate().map(|(i, f)| self.fit_frame(f, i)).collect()
    }

    /// Fits the next frame of the current sequence; `frame` is its index, for messages.
    pub fn fit_frame(
        &mut self,
        obs: &[Option<[f64; 3]>],
        frame: usize,
    ) -> Result<FrameFit, FitError> {
        let cfg = &self.config;
        let obs = to_vectors(obs, frame, self.model.len())?;
        let visible = obs.iter().filter(|o| o.is_some()).count();
        if visible < cfg.min_visible.max(1) {
            let x = self.prev.unwrap_or([0.0; FRAME_PARAMS]);
            self.prev2 = self.prev;
            return Ok(self.output(&x, &obs, 0, false));
        }
        let (x, iters) = match self.prev {
            None => {
                let (x, it, _) =
                    calibrate::cold_fit(&self.model, &self.shape, &obs, cfg, &mut self.scratch);
                (x, it)
            }
            Some(prev) => {
                let pred = predict(&prev, self.prev2.as_ref());
                let p = FrameProblem {
                    model: &self.model,
                    shape: &self.shape,
                    obs: &obs,
                    weights: Weights::tracking(cfg),
                    target: Some(&pred),
                };
                let mut x = pred;
                let (mut it, _) = p.solve(&mut x, cfg.max_iterations, &mut self.scratch);
                if far_markers(&self.model, &self.shape, &x, &obs, cfg.restart_distance_m)
                    >= cfg.restart_markers.max(1)
                {
                    // lost track (a jump in the data, or a bad local minimum): fit this frame
                    // on its own from the tracked pose and from scratch, keep the better
                    let single = FrameProblem { weights: Weights::single(cfg), target: None, ..p };
                    let (it2, c_warm) =
                        single.solve(&mut x, cfg.cold_iterations, &mut self.scratch);
                    let (xc, it3, c_cold) =
                        calibrate::cold_fit(&self.model, &self.shape, &obs, cfg, &mut self.scratch);
                    it += it2 + it3;
                    if c_cold < c_warm {
                        x = xc;
                    }
                }
                (x, it)
            }
        };
        self.prev2 = self.prev;
        self.prev = Some(x);
        Ok(self.output(&x, &obs, iters, true))
    }

    fn output(
        &self,
        x: &FrameX,
        obs: &[Option<Vector3<f64>>],
        iterations: u32,
        fitted: bool,
    ) -> FrameFit {
        let mut posed = marker_model::Posed::new();
        self.model.pose(&self.shape, x, &mut posed);
        let model_markers: Vec<[f64; 3]> = (0..self.model.len())
            .map(|i| self.model.marker(&self.shape, &posed, i).into())
            .collect();
        let marker_residual_m: Vec<Option<f64>> = obs
            .iter()
            .zip(&model_markers)
            .map(|(o, m)| o.map(|o| (Vector3::from(*m) - o).norm()))
            .collect();
        let seen: Vec<f64> = marker_residual_m.iter().flatten().copied().collect();
        let marker_rms_m = if seen.is_empty() {
            0.0
        } else {
            (seen.iter().map(|r| r * r).sum::<f64>() / seen.len() as f64).sqrt()
        };
        let mut pose = vec![0.0; POSE_LEN];
        pose[..3 * FIT_JOINTS].copy_from_slice(&x[3..]);
        FrameFit {
            pose,
            trans: [x[0], x[1], x[2]],
            marker_rms_m,
            marker_residual_m: if fitted { marker_residual_m } else { vec![None; obs.len()] },
            iterations,
            fitted,
            joints: posed.joints(),
            model_markers,
        }
    }
}

/// Constant-velocity prediction of the next frame (root rotation: velocity only while small).
pub(crate) fn predict(prev: &FrameX, prev2: Option<&FrameX>) -> FrameX {
    let Some(p2) = prev2 else { return *prev };
    let mut x = *prev;
    let root_step: f64 = (3..6).map(|k| (prev[k] - p2[k]).powi(2)).sum::<f64>().sqrt();
    for k in 0..FRAME_PARAMS {
        if (3..6).contains(&k) && root_step > 0.3 {
            continue;
        }
        x[k] = prev[k] + (prev[k] - p2[k]);
    }
    x
}

/// How many seen markers are further than `limit` from the model posed by `x`.
fn far_markers(
    model: &MarkerModel,
    shape: &RestShape,
    x: &FrameX,
    obs: &[Option<Vector3<f64>>],
    limit: f64,
) -> usize {
    let mut posed = marker_model::Posed::new();
    model.pose(shape, x, &mut posed);
    obs.iter()
        .enumerate()
        .filter(|(i, o)| o.is_some_and(|o| (model.marker(shape, &posed, *i) - o).norm() > limit))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use lingo_body::BodyParams;

    /// Markers of the built-in layout on the built-in body at `pose`/`trans`.
    fn markers(pose: &[f64], trans: [f64; 3]) -> MarkerObs {
        let body = BodyModel::builtin();
        let bound = MarkerLayout::builtin().bind(body).unwrap();
        let mut ws = body.workspace();
        let mut out = Vec::new();
        let params = BodyParams { betas: &[], pose, trans };
        bound.pose_into(body, &params, &mut ws, &mut out).unwrap();
        out.into_iter().map(Some).collect()
    }

    fn fitter() -> Fitter {
        Fitter::new(BodyModel::builtin(), MarkerLayout::builtin(), FitConfig::default()).unwrap()
    }

    #[test]
    fn wrong_marker_count_names_the_frame() {
        let mut f = fitter();
        let obs = vec![Some([0.0; 3]); 5];
        match f.fit_frame(&obs, 17) {
            Err(FitError::MarkerCount { frame: 17, found: 5, expected: 43 }) => {}
            other => panic!("expected a marker-count error, got {other:?}"),
        }
        assert!(f.calibrate(&[obs]).is_err());
    }

    #[test]
    fn too_few_markers_hold_the_previous_pose() {
        let mut pose = vec![0.0; POSE_LEN];
        pose[3 * 18 + 1] = -0.6;
        let obs = markers(&pose, [0.2, 0.95, -0.1]);
        let mut f = fitter();
        let first = f.fit_frame(&obs, 0).unwrap();
        assert!(first.fitted);
        // three markers seen, one of them non-finite: below min_visible
        let mut sparse: MarkerObs = vec![None; obs.len()];
        sparse[0] = obs[0];
        sparse[1] = obs[1];
        sparse[2] = Some([f64::NAN, 0.0, 0.0]);
        let held = f.fit_frame(&sparse, 1).unwrap();
        assert!(!held.fitted);
        assert_eq!(held.pose, first.pose);
        assert!(held.marker_residual_m.iter().all(Option::is_none));
    }

    #[test]
    fn a_posed_body_is_recovered_from_its_own_markers() {
        // the layout's own markers at a known pose (no noise): the fit finds the pose
        let mut pose = vec![0.0; POSE_LEN];
        pose[1] = 0.7; // turn
        pose[3 * 4] = 0.6; // left knee
        pose[3 * 16 + 2] = -0.5; // left shoulder
        pose[3 * 19 + 1] = 0.8; // right elbow
        let obs = markers(&pose, [0.3, 0.9, 0.5]);
        let mut f = fitter();
        let fit = f.fit_frame(&obs, 0).unwrap();
        assert!(fit.marker_rms_m < 0.004, "RMS {} m", fit.marker_rms_m);
        let body = BodyModel::builtin();
        let mut ws = body.workspace();
        body.pose_joints_into(
            &BodyParams { betas: &[], pose: &pose, trans: [0.3, 0.9, 0.5] },
            &mut ws,
        )
        .unwrap();
        for j in 0..22 {
            let e: f64 = (0..3).map(|c| (fit.joints[j][c] - ws.joints()[j][c]).powi(2)).sum();
            assert!(e.sqrt() < 0.02, "joint {j} off by {:.1} mm", e.sqrt() * 1e3);
        }
    }
}
