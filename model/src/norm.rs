//! Per-feature normalisation of the motion features, computed on the training windows and
//! saved with the run as `normalisation.json`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::NormKind;
use crate::error::ModelError;

/// Smallest range (or standard deviation) a feature is divided by, metres; keeps features
/// that hardly move (a joint's height while walking) from blowing up.
pub const MIN_RANGE: f32 = 0.01;

/// Offsets and scales per feature: `n = (x - shift) / scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// How the values were computed.
    pub kind: NormKind,
    /// Per feature minimum (minmax) or mean (meanstd).
    pub a: Vec<f32>,
    /// Per feature maximum (minmax) or standard deviation (meanstd).
    pub b: Vec<f32>,
    /// Windows the statistics were computed on.
    pub windows: usize,
}

impl Normalisation {
    /// Statistics of `frames` (each `f` values).
    pub fn fit(kind: NormKind, frames: &[&[f32]], f: usize, windows: usize) -> Normalisation {
        let n = frames.len().max(1) as f64;
        let (mut a, mut b) = match kind {
            NormKind::Minmax => (vec![f32::INFINITY; f], vec![f32::NEG_INFINITY; f]),
            NormKind::Meanstd => (vec![0f32; f], vec![0f32; f]),
        };
        match kind {
            NormKind::Minmax => {
                for fr in frames {
                    for i in 0..f {
                        a[i] = a[i].min(fr[i]);
                        b[i] = b[i].max(fr[i]);
                    }
                }
                if frames.is_empty() {
                    a.fill(-1.0);
                    b.fill(1.0);
                }
            }
            NormKind::Meanstd => {
                let mut s = vec![0f64; f];
                let mut s2 = vec![0f64; f];
                for fr in frames {
                    for i in 0..f {
                        s[i] += fr[i] as f64;
                        s2[i] += (fr[i] as f64).powi(2);
                    }
                }
                for i in 0..f {
                    let m = s[i] / n;
                    a[i] = m as f32;
                    b[i] = (s2[i] / n - m * m).max(0.0).sqrt() as f32;
                }
            }
        }
        Normalisation { kind, a, b, windows }
    }

    fn shift_scale(&self, i: usize) -> (f32, f32) {
        match self.kind {
            NormKind::Minmax => {
                let mid = 0.5 * (self.a[i] + self.b[i]);
                (mid, (0.5 * (self.b[i] - self.a[i])).max(MIN_RANGE / 2.0))
            }
            NormKind::Meanstd => (self.a[i], self.b[i].max(MIN_RANGE)),
        }
    }

    /// Normalises frames in place (`values.len()` a multiple of the feature count).
    pub fn normalise(&self, values: &mut [f32]) {
        let f = self.a.len();
        for (k, v) in values.iter_mut().enumerate() {
            let (s, c) = self.shift_scale(k % f);
            *v = (*v - s) / c;
        }
    }

    /// Inverse of [`Normalisation::normalise`].
    pub fn denormalise(&self, values: &mut [f32]) {
        let f = self.a.len();
        for (k, v) in values.iter_mut().enumerate() {
            let (s, c) = self.shift_scale(k % f);
            *v = *v * c + s;
        }
    }

    /// Scale of feature `i` (metres per normalised unit).
    pub fn scale(&self, i: usize) -> f32 {
        self.shift_scale(i).1
    }

    /// Reads `normalisation.json`.
    pub fn load(path: &Path) -> Result<Normalisation, ModelError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ModelError::Io { file: file.clone(), source })?;
        let n: Normalisation = serde_json::from_str(&text)
            .map_err(|e| ModelError::Checkpoint { file: file.clone(), message: e.to_string() })?;
        if n.a.len() != n.b.len() || n.a.iter().chain(&n.b).any(|v| !v.is_finite()) {
            return Err(ModelError::Checkpoint {
                file,
                message: "normalisation needs equal-length finite a and b".into(),
            });
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minmax_maps_to_unit_interval_and_round_trips() {
        let frames: Vec<Vec<f32>> = vec![vec![0.0, 5.0], vec![2.0, 5.0], vec![1.0, 5.001]];
        let refs: Vec<&[f32]> = frames.iter().map(|f| f.as_slice()).collect();
        let n = Normalisation::fit(NormKind::Minmax, &refs, 2, 1);
        let mut v = vec![0.0, 5.0, 2.0, 5.001];
        n.normalise(&mut v);
        assert!((v[0] + 1.0).abs() < 1e-6 && (v[2] - 1.0).abs() < 1e-6);
        // a 1 mm range is divided by the 1 cm floor, not blown up
        assert!(v[1].abs() < 0.2 && v[3].abs() < 0.2, "{v:?}");
        n.denormalise(&mut v);
        assert!((v[0] - 0.0).abs() < 1e-6 && (v[3] - 5.001).abs() < 1e-5);
    }
}
