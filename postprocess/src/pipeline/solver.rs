//! The body solver the pipeline calls for each take ([`BodySolver`]) and the real one,
//! [`MarkerFitter`]: per-actor calibration, then per-frame fitting ([`crate::fit`]).

use std::borrow::Cow;
use std::path::Path;

use lingo_body::{BodyModel, MarkerLayout};
use sha2::{Digest, Sha256};

use super::PipelineError;
use crate::fit::{FitConfig, Fitter, FrameFit, MarkerObs};

/// One fitted store frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedFrame {
    /// AMASS pose (165).
    pub pose: Vec<f64>,
    /// Root translation, metres.
    pub trans: [f64; 3],
    /// Marker RMS residual, metres.
    pub marker_rms_m: f64,
    /// Per layout marker, its distance from the fitted body's marker (metres); `None` where
    /// it was not seen (empty when the solver does not report it).
    pub marker_residual_m: Vec<Option<f64>>,
}

/// A take's fitted body: shape and one frame per store frame.
#[derive(Debug, Clone)]
pub struct BodyTrack {
    /// Shape coefficients.
    pub betas: Vec<f64>,
    /// Frames, same count as the markers given.
    pub frames: Vec<FittedFrame>,
    /// A few full fits (frame index, fit) spread over the take, for the fit sheet; may be
    /// empty.
    pub sheet: Vec<(usize, FrameFit)>,
}

/// Frames shown on a take's fit sheet.
pub const SHEET_FRAMES: usize = 6;

/// Turns a take's cleaned markers (store rate, canonical world) into body parameters. The
/// pipeline uses [`MarkerFitter`]; tests may substitute a solver with known answers.
pub trait BodySolver: Send + Sync {
    /// A string that changes whenever the solver's results would (part of the settings hash).
    fn id(&self) -> String;
    /// The body model the parameters are for (joints are derived with it).
    fn model(&self) -> &BodyModel;
    /// Fits one take whose markers are in `layout`'s order.
    fn solve(
        &self,
        take_id: &str,
        layout: &MarkerLayout,
        markers: &[MarkerObs],
    ) -> Result<BodyTrack, PipelineError>;
}

/// The real solver: per-actor calibration, then per-frame fitting ([`crate::fit`]).
#[derive(Debug)]
pub struct MarkerFitter {
    model: Cow<'static, BodyModel>,
    config: FitConfig,
    calibration_frames: usize,
    id: String,
}

impl MarkerFitter {
    /// A fitter for the built-in body or the model file at `body_model`; `layout` names the
    /// fitter in the settings hash (each take is fitted with the layout the pipeline picks
    /// for it, and a vertex layout made for another model fails that take).
    pub fn new(
        body_model: Option<&Path>,
        layout: MarkerLayout,
        config: FitConfig,
    ) -> Result<MarkerFitter, PipelineError> {
        let model = BodyModel::load_or_builtin(body_model)?;
        let model_id = match body_model {
            Some(p) => {
                let bytes = std::fs::read(p).map_err(|source| PipelineError::Io {
                    file: p.display().to_string(),
                    source,
                })?;
                hex::encode(Sha256::digest(bytes))
            }
            None => "builtin".into(),
        };
        let id = format!("marker-fitter model={model_id} layout={} config={config:?}", layout.name);
        Ok(MarkerFitter { model, config, calibration_frames: 24, id })
    }
}

impl MarkerFitter {
    /// The body model fitted.
    pub fn body(&self) -> &BodyModel {
        &self.model
    }
}

impl BodySolver for MarkerFitter {
    fn id(&self) -> String {
        self.id.clone()
    }
    fn model(&self) -> &BodyModel {
        &self.model
    }
    fn solve(
        &self,
        _take_id: &str,
        layout: &MarkerLayout,
        markers: &[MarkerObs],
    ) -> Result<BodyTrack, PipelineError> {
        let mut fitter =
            Fitter::new(&self.model, layout, self.config.clone()).map_err(|e| match e {
                // a layout refused for this body says so, naming both models
                crate::fit::FitError::Body(b) => PipelineError::Body(b),
                other => PipelineError::Fit(other),
            })?;
        // calibration frames: evenly spread over the frames that see most markers
        let visible = |f: &MarkerObs| f.iter().filter(|m| m.is_some()).count();
        let best = markers.iter().map(visible).max().unwrap_or(0);
        let good: Vec<&MarkerObs> =
            markers.iter().filter(|f| visible(f) * 10 >= best * 9).collect();
        let step = (good.len() / self.calibration_frames.max(1)).max(1);
        let calib: Vec<MarkerObs> =
            good.iter().step_by(step).take(self.calibration_frames).map(|f| (*f).clone()).collect();
        let actor = fitter.calibrate(&calib).map_err(PipelineError::Calibration)?;
        let fits = fitter.fit_sequence(markers).map_err(PipelineError::Fit)?;
        let step = fits.len().div_ceil(SHEET_FRAMES).max(1);
        let sheet = (step / 2..fits.len()).step_by(step).map(|k| (k, fits[k].clone())).collect();
        Ok(BodyTrack {
            betas: actor.betas,
            frames: fits
                .into_iter()
                .map(|f| FittedFrame {
                    pose: f.pose,
                    trans: f.trans,
                    marker_rms_m: f.marker_rms_m,
                    marker_residual_m: f.marker_residual_m,
                })
                .collect(),
            sheet,
        })
    }
}
