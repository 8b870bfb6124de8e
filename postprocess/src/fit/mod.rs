//! SMPL-X fitting to optical markers: per-actor calibration of shape and marker offsets, then
//! per-frame Levenberg–Marquardt on pose and translation.
//!
//! Interface contract (the store pipeline calls only this): markers are given in the
//! canonical world frame (Y up, metres), one `Option<[f64; 3]>` per marker of the layout, in
//! layout order; `None` is an occluded marker.

use lingo_body::{BodyModel, MarkerLayout};

/// One frame of observed markers, in layout order, world frame (Y up, metres).
pub type MarkerObs = Vec<Option<[f64; 3]>>;

/// Fitting settings.
#[derive(Debug, Clone, Default)]
pub struct FitConfig {}

/// What per-actor calibration found: shape and per-marker offsets.
#[derive(Debug, Clone)]
pub struct ActorFit {
    /// SMPL-X shape coefficients.
    pub betas: Vec<f64>,
    /// Marker offsets from the skin, metres, in layout order.
    pub marker_offsets: Vec<f64>,
    /// Marker RMS residual over the calibration frames, metres.
    pub marker_rms_m: f64,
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
}

/// Why fitting failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The fitter is not built yet.
    #[error("body fitting is not built yet")]
    NotBuilt,
}

/// A fitter for one body model and marker layout.
#[derive(Debug)]
pub struct Fitter {
    _config: FitConfig,
}

impl Fitter {
    /// A fitter for `body` with `layout`.
    pub fn new(
        _body: &BodyModel,
        _layout: &MarkerLayout,
        config: FitConfig,
    ) -> Result<Self, FitError> {
        Ok(Self { _config: config })
    }

    /// Calibrates shape and marker offsets on a set of frames of one actor.
    pub fn calibrate(&mut self, _frames: &[MarkerObs]) -> Result<ActorFit, FitError> {
        Err(FitError::NotBuilt)
    }

    /// Fits every frame of a sequence (warm start, temporal smoothness), after `calibrate`.
    pub fn fit_sequence(&mut self, _frames: &[MarkerObs]) -> Result<Vec<FrameFit>, FitError> {
        Err(FitError::NotBuilt)
    }
}
