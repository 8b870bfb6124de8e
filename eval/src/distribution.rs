//! Distribution metrics between sets of motion features (and their texts' features), as the
//! text-to-motion literature defines them (Guo et al. 2022; Kynkäänniemi et al. 2019):
//!
//! - **FID**: `|μ_a - μ_b|² + tr(Σ_a + Σ_b - 2 (Σ_a Σ_b)^½)` of the features' means and
//!   covariances (the trace of the square root taken as `tr((Σ_a^½ Σ_b Σ_a^½)^½)`, which is
//!   symmetric, by eigen-decomposition).
//! - **Diversity**: the mean Euclidean distance between `pairs` random pairs of features.
//! - **Multimodality**: for groups of features made from one text each, the mean distance
//!   between random pairs within a group, averaged over the groups.
//! - **R-precision (top k)**: for each motion, its own text among `pool - 1` other texts of
//!   the set, ranked by Euclidean distance to the motion feature; the share of motions whose
//!   own text ranks within the first k.
//! - **Precision, recall, F1 (k = 3)**: precision is the share of generated features inside
//!   the k-th-nearest-neighbour ball of some real feature; recall swaps the roles.
//!
//! Features are rows of equal length; every function refuses empty or ragged input.

use lingo_planner::rng::SplitMix64;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::error::EvalError;

fn check(what: &str, x: &[Vec<f64>], min: usize) -> Result<usize, EvalError> {
    let d = x.first().map_or(0, Vec::len);
    if x.len() < min || d == 0 {
        return Err(EvalError::Protocol(format!(
            "{what}: needs at least {min} features, got {}",
            x.len()
        )));
    }
    if let Some(bad) = x.iter().position(|r| r.len() != d || r.iter().any(|v| !v.is_finite())) {
        return Err(EvalError::Protocol(format!("{what}: feature {bad} is not {d} finite values")));
    }
    Ok(d)
}

fn mean_cov(x: &[Vec<f64>], d: usize) -> (DVector<f64>, DMatrix<f64>) {
    let n = x.len() as f64;
    let mu = x.iter().fold(DVector::zeros(d), |acc, r| acc + DVector::from_row_slice(r)) / n;
    let mut cov = DMatrix::zeros(d, d);
    for r in x {
        let c = DVector::from_row_slice(r) - &mu;
        cov += &c * c.transpose();
    }
    (mu, cov / (n - 1.0).max(1.0))
}

/// The symmetric square root of a symmetric positive semi-definite matrix (negative
/// eigenvalues from rounding clamp to zero).
fn sqrtm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let e = SymmetricEigen::new(m.clone());
    let s = DMatrix::from_diagonal(&e.eigenvalues.map(|v| v.max(0.0).sqrt()));
    &e.eigenvectors * s * e.eigenvectors.transpose()
}

/// Fréchet inception distance between feature sets `a` and `b` (see the module docs).
pub fn fid(a: &[Vec<f64>], b: &[Vec<f64>]) -> Result<f64, EvalError> {
    let d = check("FID (first set)", a, 2)?;
    if check("FID (second set)", b, 2)? != d {
        return Err(EvalError::Protocol(
            "FID: the two sets have features of different lengths".into(),
        ));
    }
    let (ma, sa) = mean_cov(a, d);
    let (mb, sb) = mean_cov(b, d);
    let ra = sqrtm(&sa);
    let cross = sqrtm(&(&ra * &sb * &ra));
    let v = (&ma - &mb).norm_squared() + sa.trace() + sb.trace() - 2.0 * cross.trace();
    Ok(v.max(0.0))
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// Mean distance between `pairs` random pairs of distinct features of `x`.
pub fn diversity(x: &[Vec<f64>], pairs: usize, rng: &mut SplitMix64) -> Result<f64, EvalError> {
    check("diversity", x, 2)?;
    let n = x.len();
    let pairs = pairs.max(1);
    let sum: f64 = (0..pairs)
        .map(|_| {
            let i = rng.below(n);
            let j = (i + 1 + rng.below(n - 1)) % n;
            dist(&x[i], &x[j])
        })
        .sum();
    Ok(sum / pairs as f64)
}

/// Mean over `groups` (features made from one text each) of their [`diversity`].
pub fn multimodality(
    groups: &[Vec<Vec<f64>>],
    pairs: usize,
    rng: &mut SplitMix64,
) -> Result<f64, EvalError> {
    if groups.is_empty() {
        return Err(EvalError::Protocol("multimodality: no groups".into()));
    }
    let v: Vec<f64> = groups.iter().map(|g| diversity(g, pairs, rng)).collect::<Result<_, _>>()?;
    Ok(v.iter().sum::<f64>() / v.len() as f64)
}

/// R-precision at ranks 1..=`top` of motions `m` against their texts `t` (row i of each
/// belongs together), each ranked among `pool - 1` other texts drawn from the set.
pub fn r_precision(
    m: &[Vec<f64>],
    t: &[Vec<f64>],
    pool: usize,
    top: usize,
    rng: &mut SplitMix64,
) -> Result<Vec<f64>, EvalError> {
    let d = check("R-precision (motions)", m, 2)?;
    if check("R-precision (texts)", t, 2)? != d || t.len() != m.len() {
        return Err(EvalError::Protocol(
            "R-precision: motions and texts must pair up, with features of one length".into(),
        ));
    }
    let n = m.len();
    let pool = pool.clamp(2, n);
    let mut hits = vec![0usize; top];
    for i in 0..n {
        let own = dist(&m[i], &t[i]);
        let mut others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
        for k in 0..(pool - 1).min(others.len()) {
            let r = k + rng.below(others.len() - k);
            others.swap(k, r);
        }
        let rank = others[..pool - 1].iter().filter(|&&j| dist(&m[i], &t[j]) < own).count();
        for (k, h) in hits.iter_mut().enumerate() {
            *h += usize::from(rank <= k);
        }
    }
    Ok(hits.iter().map(|&h| h as f64 / n as f64).collect())
}

/// Radius of each feature's ball: the distance to its k-th nearest other feature.
fn knn_radii(x: &[Vec<f64>], k: usize) -> Vec<f64> {
    x.iter()
        .enumerate()
        .map(|(i, a)| {
            let mut d: Vec<f64> =
                x.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, b)| dist(a, b)).collect();
            d.sort_by(f64::total_cmp);
            d.get(k.saturating_sub(1)).copied().unwrap_or(f64::INFINITY)
        })
        .collect()
}

/// Precision, recall and F1 of `generated` against `real` with k-nearest-neighbour balls.
pub fn precision_recall(
    real: &[Vec<f64>],
    generated: &[Vec<f64>],
    k: usize,
) -> Result<(f64, f64, f64), EvalError> {
    check("precision/recall (real)", real, k + 1)?;
    check("precision/recall (generated)", generated, k + 1)?;
    let covered = |sets: &[Vec<f64>], radii: &[f64], probe: &[Vec<f64>]| {
        probe.iter().filter(|p| sets.iter().zip(radii).any(|(s, &r)| dist(p, s) <= r)).count()
            as f64
            / probe.len() as f64
    };
    let precision = covered(real, &knn_radii(real, k), generated);
    let recall = covered(generated, &knn_radii(generated, k), real);
    let f1 = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    Ok((precision, recall, f1))
}
