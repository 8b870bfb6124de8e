//! Per-marker residual summary of a fitted take and the rule that flags a marker fitted far
//! worse than the others (a misplaced marker or a wrong layout), so that a bad fit shows in
//! the take's report without ground truth.

use serde::Serialize;

/// One marker's residuals over the frames where it was seen and fitted, millimetres.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerResidual {
    /// Layout marker name.
    pub marker: String,
    /// Frames in which the marker was seen and the frame was fitted.
    pub frames: usize,
    /// Median residual, mm (`None` when never seen).
    pub median_mm: Option<f64>,
    /// 95th percentile residual, mm.
    pub p95_mm: Option<f64>,
    /// Root mean square residual, mm.
    pub rms_mm: Option<f64>,
}

/// A marker whose median residual is far above the take's typical marker.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualOutlier {
    /// Layout marker name.
    pub marker: String,
    /// Its median residual, mm.
    pub median_mm: f64,
    /// The median of all markers' medians, mm.
    pub typical_mm: f64,
    /// The threshold it exceeded, mm ([`OutlierRule::threshold_mm`]).
    pub threshold_mm: f64,
}

impl ResidualOutlier {
    /// The report's warning line for this marker, with the likely causes.
    pub fn message(&self) -> String {
        format!(
            "marker {} fits at a median {:.1} mm, far above the take's typical {:.1} mm \
             (threshold {:.1} mm): a misplaced marker, or a layout that does not match the suit",
            self.marker, self.median_mm, self.typical_mm, self.threshold_mm
        )
    }
}

/// When a marker counts as far worse than the others: its median residual is above
/// `max(factor x typical, typical + mads x MAD, floor_mm)`, where typical is the median of
/// the markers' medians and MAD their median absolute deviation from it. Medians keep a few
/// lost frames (a brief occlusion, a flip) from flagging a marker that fits well otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OutlierRule {
    /// Multiple of the typical median.
    pub factor: f64,
    /// Number of MADs above the typical median.
    pub mads: f64,
    /// Least threshold, mm: a fit this close is good whatever the others do.
    pub floor_mm: f64,
}

impl Default for OutlierRule {
    fn default() -> Self {
        OutlierRule { factor: 3.0, mads: 5.0, floor_mm: 15.0 }
    }
}

impl OutlierRule {
    /// The threshold (mm) for markers with these medians, with the typical median; `None`
    /// when no marker was seen.
    pub fn threshold_mm(&self, medians: &[f64]) -> Option<(f64, f64)> {
        let typical = median(&mut medians.to_vec())?;
        let mad = median(&mut medians.iter().map(|m| (m - typical).abs()).collect::<Vec<f64>>())?;
        let t = (self.factor * typical).max(typical + self.mads * mad).max(self.floor_mm);
        Some((t, typical))
    }

    /// The markers of `summary` whose median is above the threshold, in layout order.
    pub fn outliers(&self, summary: &[MarkerResidual]) -> Vec<ResidualOutlier> {
        let medians: Vec<f64> = summary.iter().filter_map(|m| m.median_mm).collect();
        let Some((threshold_mm, typical_mm)) = self.threshold_mm(&medians) else {
            return Vec::new();
        };
        summary
            .iter()
            .filter_map(|m| Some((m, m.median_mm?)))
            .filter(|(_, med)| *med > threshold_mm)
            .map(|(m, median_mm)| ResidualOutlier {
                marker: m.marker.clone(),
                median_mm,
                typical_mm,
                threshold_mm,
            })
            .collect()
    }
}

/// Per marker of `names`, the summary of its residuals (metres) over `frames`: one slice
/// per frame, one entry per marker, `None` where not seen. Frames whose slice is not one per
/// marker (a solver that reports none) are skipped.
pub fn marker_residuals<'a>(
    names: &[String],
    frames: impl IntoIterator<Item = &'a [Option<f64>]>,
) -> Vec<MarkerResidual> {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for row in frames.into_iter().filter(|r| r.len() == names.len()) {
        for (acc, r) in per.iter_mut().zip(row) {
            if let Some(r) = r.filter(|r| r.is_finite()) {
                acc.push(r * 1000.0);
            }
        }
    }
    names.iter().zip(per).map(|(name, mut mm)| summarize(name, &mut mm)).collect()
}

/// One marker's summary from its residuals in mm (sorted in place).
fn summarize(name: &str, mm: &mut [f64]) -> MarkerResidual {
    let rms =
        (!mm.is_empty()).then(|| (mm.iter().map(|r| r * r).sum::<f64>() / mm.len() as f64).sqrt());
    mm.sort_by(f64::total_cmp);
    MarkerResidual {
        marker: name.to_string(),
        frames: mm.len(),
        median_mm: quantile(mm, 0.5),
        p95_mm: quantile(mm, 0.95),
        rms_mm: rms,
    }
}

/// The `q` quantile of sorted values, linearly interpolated.
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let at = q * last as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64))
}

/// Median of unsorted values (sorts them).
fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    quantile(v, 0.5)
}
