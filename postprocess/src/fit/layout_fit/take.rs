//! A take's markers for a layout fit: every label of the subject that carries the most
//! markers, `Subject:` prefix stripped, on the take's frame grid in the canonical world (the
//! take's calibration applied, as post-processing does).

use std::path::Path;

use lingo_body::{MarkerLayout, MarkerSpec};
use lingo_schemas::ViconFrame;

use super::LayoutFitError;
use crate::fit::MarkerObs;
use crate::frames::{MarkerTrack, WorldTransform, label_key};
use crate::takes::RawTake;

/// A take's markers, all of them.
#[derive(Debug, Clone)]
pub struct TakeMarkers {
    /// The take id (from its manifest).
    pub take_id: String,
    /// Marker labels without a `Subject:` prefix, in the order the take first lists them.
    pub names: Vec<String>,
    /// Per source frame, the markers in `names` order (canonical world, metres).
    pub frames: Vec<MarkerObs>,
    /// Source rate, Hz.
    pub rate_hz: f64,
    /// Notes (several subjects, markers never seen, ...).
    pub warnings: Vec<String>,
}

/// The labels of the subject with the most markers (over the first frames), prefix
/// stripped, one per [`label_key`], in first-seen order.
fn subject_labels(frames: &[ViconFrame]) -> Vec<String> {
    let mut best: Option<(usize, &str)> = None;
    for f in frames.iter().take(600) {
        for s in &f.subjects {
            if best.is_none_or(|(n, _)| s.markers.len() > n) {
                best = Some((s.markers.len(), &s.name));
            }
        }
    }
    let Some((_, subject)) = best else { return Vec::new() };
    let mut names: Vec<String> = Vec::new();
    let mut keys = std::collections::HashSet::new();
    for f in frames {
        for s in f.subjects.iter().filter(|s| s.name == subject) {
            for m in &s.markers {
                if keys.insert(label_key(&m.name)) {
                    let bare = m.name.rsplit_once(':').map_or(m.name.as_str(), |(_, b)| b);
                    names.push(bare.trim().to_string());
                }
            }
        }
    }
    names
}

/// Reads the take at `dir` and puts all its markers on its frame grid.
pub fn take_markers(dir: &Path) -> Result<TakeMarkers, LayoutFitError> {
    let take = RawTake::read(dir).map_err(Box::new)?;
    let take_id = take.manifest.take_id.clone();
    let names = subject_labels(&take.frames);
    if names.is_empty() {
        return Err(LayoutFitError::NoMarkers { take: dir.display().to_string() });
    }
    let labels = MarkerLayout {
        name: "take labels".into(),
        model: String::new(),
        description: String::new(),
        markers: names.iter().map(|n| MarkerSpec::on_vertex(n.clone(), 0, 0.0)).collect(),
    };
    let world = WorldTransform::new(take.manifest.calibration.as_ref());
    let track = MarkerTrack::from_frames(&take.frames, &labels, &world).map_err(|source| {
        LayoutFitError::Frames { take: dir.display().to_string(), source: Box::new(source) }
    })?;
    // markers never seen carry nothing to fit
    let seen: Vec<bool> =
        (0..names.len()).map(|i| track.frames.iter().any(|f| f[i].is_some())).collect();
    if !seen.iter().any(|s| *s) {
        return Err(LayoutFitError::NoMarkers { take: dir.display().to_string() });
    }
    let keep = |v: &MarkerObs| v.iter().zip(&seen).filter(|(_, s)| **s).map(|(o, _)| *o).collect();
    Ok(TakeMarkers {
        take_id,
        names: names.iter().zip(&seen).filter(|(_, s)| **s).map(|(n, _)| n.clone()).collect(),
        frames: track.frames.iter().map(keep).collect(),
        rate_hz: track.rate_hz,
        warnings: track.warnings,
    })
}
