//! Marker clean-up on the source-rate grid: label swaps are undone where rigid evidence shows
//! them ([`swaps`]), spikes removed, short gaps filled with a cubic spline and long gaps by a
//! rigid fill from neighbouring markers. Every sample touched gets a flag (bits below), so
//! that the store says what was made up.

pub mod swaps;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

pub use swaps::{LabelTrust, SwapConfig, SwapRepair, SwapRule};

use crate::fit::MarkerObs;

/// Flag: filled by the cubic spline (short gap).
pub const FLAG_SPLINE: u8 = 1;
/// Flag: filled rigidly from neighbouring markers (long gap).
pub const FLAG_RIGID: u8 = 2;
/// Flag: the recorded sample was a spike and was removed (then filled if possible).
pub const FLAG_SPIKE: u8 = 4;
/// Flag: the recorded sample carried another marker's label and was swapped back.
pub const FLAG_SWAP: u8 = 8;
/// Flag: still missing after clean-up.
pub const FLAG_MISSING: u8 = 16;

/// Clean-up settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CleanupConfig {
    /// Longest gap filled by the spline, seconds (longer gaps get the rigid fill).
    pub spline_max_s: f64,
    /// Longest gap filled at all, seconds.
    pub fill_max_s: f64,
    /// A sample further than this from the mean of its two neighbours is a spike, metres
    /// (scaled by the frame interval relative to 120 Hz).
    pub spike_m: f64,
    /// Label-swap repair: the rigid neighbours and the evidence needed per label trust.
    pub swaps: SwapConfig,
    /// Number of neighbouring markers used for a rigid fill.
    pub rigid_donors: usize,
}

impl Default for CleanupConfig {
    fn default() -> Self {
        CleanupConfig {
            spline_max_s: 0.1,
            fill_max_s: 2.0,
            spike_m: 0.03,
            swaps: SwapConfig::default(),
            rigid_donors: 3,
        }
    }
}

/// What clean-up did, in counts of marker samples, and each swap repair with its reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CleanupStats {
    /// Gaps found (runs of missing samples inside a marker's trajectory).
    pub gaps: usize,
    /// Gaps filled (fully).
    pub gaps_filled: usize,
    /// Samples filled by spline.
    pub spline_samples: usize,
    /// Samples filled rigidly.
    pub rigid_samples: usize,
    /// Spike samples removed.
    pub spikes: usize,
    /// Samples whose label was swapped back.
    pub swaps: usize,
    /// The label trust the swap repair judged by (`None` before clean-up ran).
    pub label_trust: Option<LabelTrust>,
    /// Each swap repaired: the markers, the frames and the evidence.
    pub swap_repairs: Vec<SwapRepair>,
    /// Runs of frames that looked like a swap but lacked the evidence the rule asks for (in
    /// the last pass of the repair).
    pub swap_runs_declined: usize,
    /// Markers with too few rigid neighbours to judge their labels (never repaired).
    pub swap_unjudged_markers: usize,
    /// Samples still missing.
    pub missing: usize,
}

/// Cleans marker frames in place and returns per-frame, per-marker flags and the counts;
/// `names` (layout order) name the markers in the swap repairs, `trust` picks their rule.
pub fn clean(
    frames: &mut [MarkerObs],
    names: &[String],
    rate_hz: f64,
    trust: LabelTrust,
    cfg: &CleanupConfig,
) -> (Vec<Vec<u8>>, CleanupStats) {
    let markers = frames.first().map_or(0, Vec::len);
    let mut flags = vec![vec![0u8; markers]; frames.len()];
    let mut stats = CleanupStats::default();
    if markers == 0 || frames.len() < 3 {
        return (flags, stats);
    }
    let scale = (120.0 / rate_hz).max(1.0);
    let swapped = swaps::fix_swaps(frames, &mut flags, names, trust, &cfg.swaps, scale);
    stats.swaps = swapped.samples;
    stats.label_trust = Some(trust);
    stats.swap_repairs = swapped.repairs;
    stats.swap_runs_declined = swapped.declined;
    stats.swap_unjudged_markers = swapped.unjudged;
    stats.spikes = remove_spikes(frames, &mut flags, cfg.spike_m * scale);
    let spline_max = (cfg.spline_max_s * rate_hz).round().max(1.0) as usize;
    let fill_max = (cfg.fill_max_s * rate_hz).round().max(1.0) as usize;
    for m in 0..markers {
        for (a, b) in gaps(frames, m) {
            stats.gaps += 1;
            let len = b - a;
            let bounded = a > 0 && b < frames.len();
            if len > fill_max {
                continue;
            }
            if bounded && len <= spline_max && spline_fill(frames, m, a, b) {
                for f in &mut flags[a..b] {
                    f[m] |= FLAG_SPLINE;
                }
                stats.spline_samples += len;
                stats.gaps_filled += 1;
            } else if rigid_fill(frames, m, a, b, cfg.rigid_donors) {
                for f in &mut flags[a..b] {
                    f[m] |= FLAG_RIGID;
                }
                stats.rigid_samples += len;
                stats.gaps_filled += 1;
            }
        }
    }
    for (f, fl) in frames.iter().zip(&mut flags) {
        for (o, x) in f.iter().zip(fl.iter_mut()) {
            if o.is_none() {
                *x |= FLAG_MISSING;
                stats.missing += 1;
            }
        }
    }
    (flags, stats)
}

/// Runs `[a, b)` of missing samples of marker `m` (edges included).
fn gaps(frames: &[MarkerObs], m: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, f) in frames.iter().enumerate() {
        match (f[m].is_none(), start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start
        && s > 0
    {
        out.push((s, frames.len()));
    }
    out
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Removes isolated spikes: a sample far from both neighbours' mean while the neighbours are
/// close to each other.
fn remove_spikes(frames: &mut [MarkerObs], flags: &mut [Vec<u8>], spike_m: f64) -> usize {
    let markers = frames[0].len();
    let mut removed = 0;
    for m in 0..markers {
        for k in 1..frames.len() - 1 {
            let (Some(a), Some(x), Some(b)) = (frames[k - 1][m], frames[k][m], frames[k + 1][m])
            else {
                continue;
            };
            let mid = lerp(a, b, 0.5);
            if dist(x, mid) > spike_m && dist(a, b) < spike_m {
                frames[k][m] = None;
                flags[k][m] |= FLAG_SPIKE;
                removed += 1;
            }
        }
    }
    removed
}

fn lerp(a: [f64; 3], b: [f64; 3], w: f64) -> [f64; 3] {
    [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])]
}

/// Cubic Hermite fill of `[a, b)` from the samples at `a-1` and `b`, with tangents from the
/// samples beyond them (central differences where they exist).
fn spline_fill(frames: &mut [MarkerObs], m: usize, a: usize, b: usize) -> bool {
    let (Some(p0), Some(p1)) = (frames[a - 1][m], frames[b][m]) else { return false };
    let span = (b - (a - 1)) as f64;
    let before = a.checked_sub(2).and_then(|i| frames[i][m]);
    let after = frames.get(b + 1).and_then(|f| f[m]);
    // tangents in units per frame
    let t0 = before.map_or_else(|| scale(sub(p1, p0), 1.0 / span), |q| sub(p0, q));
    let t1 = after.map_or_else(|| scale(sub(p1, p0), 1.0 / span), |q| sub(q, p1));
    for (k, frame) in frames.iter_mut().enumerate().take(b).skip(a) {
        let s = (k - (a - 1)) as f64 / span;
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let mut p = [0.0; 3];
        for c in 0..3 {
            p[c] = h00 * p0[c] + h10 * span * t0[c] + h01 * p1[c] + h11 * span * t1[c];
        }
        frame[m] = Some(p);
    }
    true
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Rigid fill of `[a, b)`: the donors are the markers visible over the whole gap and at its
/// reference frames (`a-1` and/or `b`) whose distance to `m` varied least around the gap; the
/// gap marker is carried by the donors' rigid motion (Kabsch), its local offset blended
/// between the two reference frames so that the fill meets the recorded samples at both ends.
fn rigid_fill(frames: &mut [MarkerObs], m: usize, a: usize, b: usize, donors: usize) -> bool {
    let n = frames.len();
    let before = a.checked_sub(1).filter(|&i| frames[i][m].is_some());
    let after = (b < n && frames[b][m].is_some()).then_some(b);
    let refs: Vec<usize> = before.into_iter().chain(after).collect();
    if refs.is_empty() {
        return false;
    }
    let markers = frames[0].len();
    // Candidate donors: visible at every reference frame and throughout the gap.
    let window_lo = a.saturating_sub(120);
    let window_hi = (b + 120).min(n);
    let mut ranked: Vec<(f64, usize)> = Vec::new();
    for d in (0..markers).filter(|&d| d != m) {
        if refs.iter().any(|&r| frames[r][d].is_none())
            || frames[a..b].iter().any(|f| f[d].is_none())
        {
            continue;
        }
        let dists: Vec<f64> = (window_lo..window_hi)
            .filter_map(|k| Some(dist(frames[k][m]?, frames[k][d]?)))
            .collect();
        if dists.len() < 2 {
            continue;
        }
        let mean = dists.iter().sum::<f64>() / dists.len() as f64;
        let var = dists.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / dists.len() as f64;
        // prefer rigidly attached and near markers
        ranked.push((var.sqrt() + 0.05 * mean, d));
    }
    ranked.sort_by(|x, y| x.0.total_cmp(&y.0));
    let chosen: Vec<usize> = ranked.iter().take(donors.max(3)).map(|r| r.1).collect();
    if chosen.len() < 3 {
        return false;
    }
    let pts = |k: usize, frames: &[MarkerObs]| -> Option<Vec<Vector3<f64>>> {
        chosen.iter().map(|&d| frames[k][d].map(Vector3::from)).collect()
    };
    // Local offset of m in each reference frame's donor frame.
    let mut locals = Vec::new();
    for &r in &refs {
        let Some(p) = pts(r, frames) else { return false };
        let (c, _) = centroid(&p);
        let Some(x) = frames[r][m] else { return false };
        locals.push((r, p, c, Vector3::from(x) - c));
    }
    for k in a..b {
        let Some(q) = pts(k, frames) else { return false };
        let mut acc = Vector3::zeros();
        let mut wsum = 0.0;
        for (r, p, c, local) in &locals {
            let rot = kabsch(p, *c, &q);
            let (cq, _) = centroid(&q);
            let est = cq + rot * local;
            // weight by closeness to the reference frame (linear over the gap)
            let w = if locals.len() == 1 {
                1.0
            } else {
                let span = (b - (a - 1)) as f64;
                let s = (k - (a - 1)) as f64 / span;
                if *r < a { 1.0 - s } else { s }
            };
            acc += est * w;
            wsum += w;
        }
        if wsum <= 0.0 {
            return false;
        }
        let e = acc / wsum;
        frames[k][m] = Some([e.x, e.y, e.z]);
    }
    true
}

fn centroid(p: &[Vector3<f64>]) -> (Vector3<f64>, usize) {
    let s: Vector3<f64> = p.iter().sum();
    (s / p.len() as f64, p.len())
}

/// The rotation that best maps the points `p` (centred on `cp`) onto `q` (Kabsch, SVD).
fn kabsch(p: &[Vector3<f64>], cp: Vector3<f64>, q: &[Vector3<f64>]) -> Matrix3<f64> {
    let (cq, _) = centroid(q);
    let mut h = Matrix3::zeros();
    for (a, b) in p.iter().zip(q) {
        h += (a - cp) * (b - cq).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Matrix3::identity() };
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    vt.transpose() * d * u.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rigid body of 6 markers rotating about Y and translating, at 120 Hz.
    fn rigid_motion(n: usize) -> Vec<MarkerObs> {
        let local = [
            [0.1, 0.0, 0.0],
            [-0.1, 0.05, 0.0],
            [0.0, 0.2, 0.05],
            [0.0, -0.1, -0.1],
            [0.12, 0.1, 0.1],
            [-0.05, -0.05, 0.15],
        ];
        (0..n)
            .map(|k| {
                let t = k as f64 / 120.0;
                let (s, c) = (0.8 * t).sin_cos();
                local
                    .iter()
                    .map(|p| {
                        Some([
                            c * p[0] + s * p[2] + 0.5 * t,
                            p[1] + 1.0 + 0.05 * (3.0 * t).sin(),
                            -s * p[0] + c * p[2] + 0.2 * t,
                        ])
                    })
                    .collect()
            })
            .collect()
    }

    fn cfg() -> CleanupConfig {
        CleanupConfig::default()
    }

    fn max_err(a: &[MarkerObs], b: &[MarkerObs]) -> f64 {
        let mut e: f64 = 0.0;
        for (fa, fb) in a.iter().zip(b) {
            for (x, y) in fa.iter().zip(fb) {
                if let (Some(x), Some(y)) = (x, y) {
                    e = e.max(dist(*x, *y));
                }
            }
        }
        e
    }

    #[test]
    fn short_gap_spline_and_long_gap_rigid_fill_recover_rigid_motion() {
        let truth = rigid_motion(600);
        let mut data = truth.clone();
        for f in &mut data[100..106] {
            f[0] = None; // 6 frames: spline
        }
        for f in &mut data[200..400] {
            f[1] = None; // 200 frames: rigid
        }
        let (flags, stats) = clean(&mut data, &[], 120.0, LabelTrust::Unverified, &cfg());
        assert_eq!(stats.gaps, 2);
        assert_eq!(stats.gaps_filled, 2);
        assert_eq!(stats.spline_samples, 6);
        assert_eq!(stats.rigid_samples, 200);
        assert_eq!(stats.missing, 0);
        assert!(flags[103][0] & FLAG_SPLINE != 0 && flags[300][1] & FLAG_RIGID != 0);
        assert_eq!(flags[50][0], 0);
        let e = max_err(&data, &truth);
        assert!(e < 1e-3, "max fill error {e} m");
    }

    #[test]
    fn spikes_are_removed_and_refilled_and_swaps_undone() {
        let truth = rigid_motion(300);
        let mut data = truth.clone();
        if let Some(p) = data[50][2].as_mut() {
            p[1] += 0.2;
        }
        // markers 3 and 4 swap labels from frame 120 to 160
        for f in &mut data[120..160] {
            f.swap(3, 4);
        }
        let (flags, stats) = clean(&mut data, &[], 120.0, LabelTrust::System, &cfg());
        assert_eq!(stats.spikes, 1);
        assert!(flags[50][2] & FLAG_SPIKE != 0 && flags[50][2] & FLAG_SPLINE != 0);
        assert_eq!(stats.swaps, 80, "{stats:?}");
        assert!(flags[130][3] & FLAG_SWAP != 0);
        let e = max_err(&data, &truth);
        assert!(e < 1e-3, "max error after clean-up {e} m");
    }

    #[test]
    fn edge_gaps_without_donors_stay_missing_and_are_flagged() {
        let mut data: Vec<MarkerObs> =
            (0..50).map(|k| vec![(k >= 10).then_some([0.0, k as f64, 0.0])]).collect();
        let (flags, stats) = clean(&mut data, &[], 120.0, LabelTrust::Unverified, &cfg());
        assert_eq!(stats.missing, 10);
        assert!(flags[5][0] & FLAG_MISSING != 0);
        assert!(data[5][0].is_none());
    }
}
