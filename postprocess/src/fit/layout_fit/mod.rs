//! Placing an unknown marker set on the body (`lingo layout fit`): the take's markers whose
//! names a known layout recognises (the anchors) fix a coarse fit of shape and pose; every
//! other marker is put on the body surface point that best follows it over frames spread
//! through the take, then refined over rounds of the fitter's own calibration (betas and
//! marker offsets) with every marker and a new search on the refitted body, until no marker
//! moves by a millimetre. The
//! result is a layout JSON (body/README.md) of joint points, which any body model can use.
//!
//! The fitter itself is not changed: this module only chooses frames, calls
//! [`super::Fitter`] and searches the posed mesh ([`place`]).

mod place;
mod take;

use lingo_body::{BodyModel, MarkerLayout, MarkerSpec};

use super::{FitConfig, FitError, Fitter, FrameFit, MarkerObs};
use crate::frames::label_key;

pub use take::{TakeMarkers, take_markers};

/// Settings of a layout fit.
#[derive(Debug, Clone)]
pub struct LayoutFitConfig {
    /// The layout whose names anchor the coarse fit; `None`: the shipped layout that names
    /// the most of the take's markers.
    pub start: Option<MarkerLayout>,
    /// Frames of the take used (spread over it, among those that see most markers).
    pub frames: usize,
    /// Fewest anchors for a coarse fit.
    pub min_anchors: usize,
    /// Skin-to-marker distance given to placed markers, metres; `None`: the median of the
    /// start layout's anchors.
    pub offset_m: Option<f64>,
    /// Most refinement rounds (calibration and fits with every marker, then each placed
    /// marker searched for again on those bodies); they stop once no marker moves by 1 mm.
    pub refine_rounds: usize,
    /// Pose prior σ (radians) of the fits that place markers: tighter than tracking's, so
    /// that a limb whose twist few anchors fix is taken at its least-twisted pose rather
    /// than wherever the twist happens to land (the places then follow that twist).
    pub placing_pose_prior_rad: f64,
    /// Offset-calibration σ along the skin (metres) of the fits that place markers: tight,
    /// so that the anchors' known places fix the body's proportions (the betas) instead of
    /// sliding over the skin to absorb them.
    pub placing_tangent_m: f64,
    /// Fitter settings for every fit made on the way.
    pub fit: FitConfig,
    /// Name of the layout written.
    pub name: String,
}

impl Default for LayoutFitConfig {
    fn default() -> Self {
        LayoutFitConfig {
            start: None,
            frames: 40,
            min_anchors: 8,
            offset_m: None,
            refine_rounds: 4,
            placing_pose_prior_rad: 0.3,
            placing_tangent_m: 0.005,
            fit: FitConfig { calibration_frames: 20, ..FitConfig::default() },
            name: "fitted".into(),
        }
    }
}

/// How a marker of the fitted layout got its place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerRole {
    /// Named by the start layout: its place is the start layout's.
    Anchor,
    /// Placed on the body by the fit.
    Placed,
}

impl MarkerRole {
    /// `anchor` or `placed`.
    pub fn as_str(self) -> &'static str {
        match self {
            MarkerRole::Anchor => "anchor",
            MarkerRole::Placed => "placed",
        }
    }
}

/// One marker's outcome.
#[derive(Debug, Clone)]
pub struct MarkerOutcome {
    /// Marker name as the take labels it (without a `Subject:` prefix).
    pub name: String,
    /// Anchor or placed.
    pub role: MarkerRole,
    /// RMS distance between the marker and the fitted body's marker over the frames used
    /// that see it, metres (`None` when none did).
    pub residual_m: Option<f64>,
    /// Frames used that see the marker.
    pub frames_seen: usize,
}

/// What a layout fit produced.
#[derive(Debug, Clone)]
pub struct FittedLayout {
    /// The layout (anchors as the start layout places them, the others as joint points).
    pub layout: MarkerLayout,
    /// Name of the start layout.
    pub start: String,
    /// Per marker of `layout`, in its order.
    pub markers: Vec<MarkerOutcome>,
    /// Marker RMS over all markers and frames used, metres.
    pub rms_m: f64,
    /// Refinement rounds run.
    pub rounds: usize,
    /// Frames of the take used.
    pub frames_used: usize,
    /// Shape coefficients of the final fit.
    pub betas: Vec<f64>,
    /// Notes (markers left out, ...).
    pub warnings: Vec<String>,
}

/// A step of the fit, for progress reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// A named stage starts (`coarse fit`, `placing`, `refining 2/4`, `residuals`), with the
    /// units of work it has.
    Stage {
        /// What it is.
        name: String,
        /// Units of work (frames fitted or markers placed).
        total: usize,
    },
    /// One more unit of the current stage is done.
    Step,
}

/// Why a layout could not be fitted; each names the take.
#[derive(Debug, thiserror::Error)]
pub enum LayoutFitError {
    /// The take carries no labelled marker.
    #[error("take {take}: no labelled markers (no subject's markers are ever seen)")]
    NoMarkers {
        /// The take.
        take: String,
    },
    /// No marker name is known to any layout.
    #[error(
        "take {take}: none of its {count} marker names ({names}) is in a known layout ({tried}); \
         give --start a layout JSON that names at least {needed} of them"
    )]
    NoAnchors {
        /// The take.
        take: String,
        /// Markers in the take.
        count: usize,
        /// Some of their names.
        names: String,
        /// Layouts tried.
        tried: String,
        /// Anchors needed.
        needed: usize,
    },
    /// Too few names are known for a coarse fit.
    #[error(
        "take {take}: only {found} of its markers ({names}) are named in layout '{layout}'; a \
         coarse fit needs at least {needed} (rename some markers to the layout's names, or give \
         --start a layout that knows more of them)"
    )]
    TooFewAnchors {
        /// The take.
        take: String,
        /// The start layout.
        layout: String,
        /// Anchors found.
        found: usize,
        /// Anchors needed.
        needed: usize,
        /// The anchors' names.
        names: String,
    },
    /// Too few frames see enough anchors.
    #[error("take {take}: no frame sees {needed} or more of the anchor markers ({names})")]
    NoFrames {
        /// The take.
        take: String,
        /// Anchors a frame must see.
        needed: usize,
        /// The anchors.
        names: String,
    },
    /// A fit on the way failed.
    #[error("take {take}: {stage}: {source}")]
    Fit {
        /// The take.
        take: String,
        /// Which fit.
        stage: String,
        /// The fitter's error (boxed: it is large).
        source: Box<FitError>,
    },
    /// The body model refused a layout or could not be posed.
    #[error("take {take}: {source}")]
    Body {
        /// The take.
        take: String,
        /// The body crate's error (boxed: it is large).
        source: Box<lingo_body::BodyError>,
    },
    /// The take could not be read.
    #[error(transparent)]
    Take(#[from] Box<crate::takes::TakeReadError>),
    /// The take's markers could not be put on a grid.
    #[error("take {take}: {source}")]
    Frames {
        /// The take.
        take: String,
        /// Why (boxed: it is large).
        source: Box<crate::frames::FramesError>,
    },
}

/// The anchors: take marker index and the start layout's spec for it.
type Anchors = Vec<(usize, MarkerSpec)>;

/// Fits a layout to a take's markers: `names` and each frame's markers in that order
/// (canonical world, metres), as [`take_markers`] reads them. `take` names the take in
/// errors; `progress` hears of each stage and step.
pub fn fit_layout(
    body: &BodyModel,
    take: &str,
    names: &[String],
    frames: &[MarkerObs],
    cfg: &LayoutFitConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<FittedLayout, LayoutFitError> {
    if names.is_empty() || frames.iter().all(|f| f.iter().all(Option::is_none)) {
        return Err(LayoutFitError::NoMarkers { take: take.into() });
    }
    let (start, anchors) = choose_start(take, names, cfg)?;
    let sampled = sample_frames(take, frames, &anchors, cfg)?;
    let mut ctx = Ctx {
        body,
        take,
        names,
        frames,
        sampled: &sampled,
        cfg,
        progress,
        model: start.model.clone(),
        warnings: Vec::new(),
    };
    let offset = cfg.offset_m.unwrap_or_else(|| median_offset(&anchors));
    let coarse = ctx.coarse_fit(&anchors)?;
    let placed_idx: Vec<usize> =
        (0..names.len()).filter(|i| !anchors.iter().any(|(a, _)| a == i)).collect();
    let mut placed = ctx.place_all(&coarse, &placed_idx, offset)?;
    let mut rounds = 0;
    let rounds_wanted = if placed.is_empty() { 0 } else { cfg.refine_rounds };
    for round in 0..rounds_wanted {
        rounds = round + 1;
        let layout = ctx.layout(&anchors, &placed);
        let moved = ctx.refine(&layout, &mut placed, round)?;
        if moved < 0.001 {
            break;
        }
    }
    let layout = ctx.layout(&anchors, &placed);
    let (betas, markers, rms_m) = ctx.residuals(&layout, &anchors)?;
    let description = format!(
        "fitted by `lingo layout fit` to take {take}: {} anchors named by '{}', {} markers \
         placed on the body",
        anchors.len(),
        start.name,
        placed.len()
    );
    Ok(FittedLayout {
        layout: MarkerLayout { description, ..layout },
        start: start.name.clone(),
        markers,
        rms_m,
        rounds,
        frames_used: sampled.len(),
        betas,
        warnings: ctx.warnings,
    })
}

/// The start layout (given, or the shipped one naming most markers) and the anchors.
fn choose_start(
    take: &str,
    names: &[String],
    cfg: &LayoutFitConfig,
) -> Result<(MarkerLayout, Anchors), LayoutFitError> {
    let candidates: Vec<MarkerLayout> = match &cfg.start {
        Some(l) => vec![l.clone()],
        None => MarkerLayout::shipped_names().into_iter().filter_map(MarkerLayout::named).collect(),
    };
    let mut best: Option<(MarkerLayout, Anchors)> = None;
    let mut tried = Vec::new();
    for layout in candidates {
        let anchors = anchors_of(names, &layout);
        tried.push(format!("{}: {}", layout.name, anchors.len()));
        if best.as_ref().is_none_or(|(_, a)| anchors.len() > a.len()) {
            best = Some((layout, anchors));
        }
    }
    let needed = cfg.min_anchors.max(cfg.fit.min_visible).max(1);
    let Some((layout, anchors)) = best.filter(|(_, a)| !a.is_empty()) else {
        return Err(LayoutFitError::NoAnchors {
            take: take.into(),
            count: names.len(),
            names: list(names.iter().map(String::as_str)),
            tried: tried.join(", "),
            needed,
        });
    };
    if anchors.len() < needed {
        return Err(LayoutFitError::TooFewAnchors {
            take: take.into(),
            layout: layout.name.clone(),
            found: anchors.len(),
            needed,
            names: list(anchors.iter().map(|(i, _)| names[*i].as_str())),
        });
    }
    Ok((layout, anchors))
}

/// Take markers that `layout` names (by [`label_key`]), with the layout's spec renamed to
/// the take's label.
fn anchors_of(names: &[String], layout: &MarkerLayout) -> Anchors {
    names
        .iter()
        .enumerate()
        .filter_map(|(i, n)| {
            let key = label_key(n);
            layout
                .markers
                .iter()
                .find(|m| label_key(&m.name) == key)
                .map(|m| (i, MarkerSpec { name: n.clone(), ..m.clone() }))
        })
        .collect()
}

/// The first names of a list, for messages.
fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let all: Vec<&str> = names.collect();
    let mut s = all.iter().take(12).copied().collect::<Vec<_>>().join(", ");
    if all.len() > 12 {
        s.push_str(&format!(", … ({} in all)", all.len()));
    }
    s
}

/// The anchors' median skin-to-marker distance (9.5 mm when there is none).
fn median_offset(anchors: &Anchors) -> f64 {
    let mut o: Vec<f64> = anchors.iter().map(|(_, m)| m.offset).collect();
    if o.is_empty() {
        return 0.0095;
    }
    o.sort_by(f64::total_cmp);
    o[o.len() / 2]
}

/// Up to `cfg.frames` frames spread over the take among those that see most markers; each
/// must see enough anchors for a coarse fit.
fn sample_frames(
    take: &str,
    frames: &[MarkerObs],
    anchors: &Anchors,
    cfg: &LayoutFitConfig,
) -> Result<Vec<usize>, LayoutFitError> {
    let need = cfg.fit.min_visible.max(1);
    let seen_anchors = |f: &MarkerObs| anchors.iter().filter(|(i, _)| f[*i].is_some()).count();
    let seen = |f: &MarkerObs| f.iter().filter(|o| o.is_some()).count();
    let usable: Vec<usize> =
        (0..frames.len()).filter(|&k| seen_anchors(&frames[k]) >= need).collect();
    if usable.is_empty() {
        return Err(LayoutFitError::NoFrames {
            take: take.into(),
            needed: need,
            names: list(anchors.iter().map(|(_, m)| m.name.as_str())),
        });
    }
    let best = usable.iter().map(|&k| seen(&frames[k])).max().unwrap_or(0);
    let good: Vec<usize> =
        usable.iter().copied().filter(|&k| seen(&frames[k]) * 10 >= best * 8).collect();
    let count = cfg.frames.max(1);
    if good.len() <= count {
        return Ok(good);
    }
    Ok((0..count).map(|k| good[k * (good.len() - 1) / (count - 1).max(1)]).collect())
}

/// What every stage shares.
struct Ctx<'a> {
    body: &'a BodyModel,
    take: &'a str,
    names: &'a [String],
    frames: &'a [MarkerObs],
    sampled: &'a [usize],
    cfg: &'a LayoutFitConfig,
    progress: &'a mut dyn FnMut(Progress),
    /// The start layout's `model` (what its vertex anchors, if any, refer to).
    model: String,
    warnings: Vec<String>,
}

/// A fit of some layout on the sampled frames: the calibrated shape and each sampled
/// frame's pose (`None` where too few markers were seen).
struct SampledFit {
    betas: Vec<f64>,
    fits: Vec<Option<FrameFit>>,
}

impl Ctx<'_> {
    fn stage(&mut self, name: impl Into<String>, total: usize) {
        (self.progress)(Progress::Stage { name: name.into(), total });
    }

    fn fit_error(&self, stage: &str, source: FitError) -> LayoutFitError {
        LayoutFitError::Fit {
            take: self.take.into(),
            stage: stage.into(),
            source: Box::new(source),
        }
    }

    /// The sampled frames' markers of take indices `idx`, in that order.
    fn observations(&self, idx: &[usize]) -> Vec<MarkerObs> {
        self.sampled.iter().map(|&k| idx.iter().map(|&i| self.frames[k][i]).collect()).collect()
    }

    /// Calibrates `layout` (whose markers are the take's markers `idx`) on the sampled
    /// frames, then fits each of them on its own.
    fn fit_sampled(
        &mut self,
        stage: &str,
        layout: &MarkerLayout,
        idx: &[usize],
        placing: bool,
    ) -> Result<SampledFit, LayoutFitError> {
        let obs = self.observations(idx);
        self.stage(stage, obs.len() + 1);
        let mut cfg = self.cfg.fit.clone();
        if placing {
            cfg.pose_prior_rad = cfg.pose_prior_rad.min(self.cfg.placing_pose_prior_rad);
            cfg.offset_tangent_m = cfg.offset_tangent_m.min(self.cfg.placing_tangent_m);
        }
        let mut fitter =
            Fitter::new(self.body, layout, cfg).map_err(|e| self.fit_error(stage, e))?;
        let actor = fitter.calibrate(&obs).map_err(|e| self.fit_error(stage, e))?;
        (self.progress)(Progress::Step);
        let mut fits = Vec::with_capacity(obs.len());
        for (k, o) in obs.iter().enumerate() {
            fitter.reset_sequence();
            let fit = fitter.fit_frame(o, k).map_err(|e| self.fit_error(stage, e))?;
            fits.push(fit.fitted.then_some(fit));
            (self.progress)(Progress::Step);
        }
        Ok(SampledFit { betas: actor.betas, fits })
    }

    /// The fit of the anchors alone.
    fn coarse_fit(&mut self, anchors: &Anchors) -> Result<SampledFit, LayoutFitError> {
        let layout = MarkerLayout {
            name: "anchors".into(),
            model: self.model.clone(),
            description: String::new(),
            markers: anchors.iter().map(|(_, m)| m.clone()).collect(),
        };
        let idx: Vec<usize> = anchors.iter().map(|(i, _)| *i).collect();
        self.fit_sampled("coarse fit on the anchors", &layout, &idx, true)
    }

    /// The layout of anchors and placed markers, in the take's order.
    fn layout(&self, anchors: &Anchors, placed: &[(usize, MarkerSpec)]) -> MarkerLayout {
        let mut markers: Vec<(usize, MarkerSpec)> =
            anchors.iter().cloned().chain(placed.iter().cloned()).collect();
        markers.sort_by_key(|(i, _)| *i);
        MarkerLayout {
            name: self.cfg.name.clone(),
            model: self.model.clone(),
            description: String::new(),
            markers: markers.into_iter().map(|(_, m)| m).collect(),
        }
    }

    /// The take indices of `layout`'s markers (it holds take markers in take order).
    fn indices(&self, layout: &MarkerLayout) -> Vec<usize> {
        layout.markers.iter().filter_map(|m| self.names.iter().position(|n| *n == m.name)).collect()
    }

    /// The final fit with `layout`: per-marker residuals over the sampled frames.
    fn residuals(
        &mut self,
        layout: &MarkerLayout,
        anchors: &Anchors,
    ) -> Result<(Vec<f64>, Vec<MarkerOutcome>, f64), LayoutFitError> {
        let idx = self.indices(layout);
        let fit = self.fit_sampled("residuals", layout, &idx, false)?;
        let mut all = Vec::new();
        let outcomes = layout
            .markers
            .iter()
            .enumerate()
            .map(|(j, m)| {
                let r: Vec<f64> =
                    fit.fits.iter().flatten().filter_map(|f| f.marker_residual_m[j]).collect();
                all.extend(r.iter().copied());
                MarkerOutcome {
                    name: m.name.clone(),
                    role: if anchors.iter().any(|(i, _)| *i == idx[j]) {
                        MarkerRole::Anchor
                    } else {
                        MarkerRole::Placed
                    },
                    residual_m: (!r.is_empty()).then(|| rms(&r)),
                    frames_seen: r.len(),
                }
            })
            .collect();
        Ok((fit.betas, outcomes, rms(&all)))
    }
}

/// Root mean square (0 for none).
fn rms(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() }
}
