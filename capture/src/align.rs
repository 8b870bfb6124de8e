//! Time alignment of source stamps to the host clock, and headset poses resampled at VICON
//! frame times for live consumers.
//!
//! [`ClockFit`] models `host_receive_ns = offset + (1 + drift) * source_ns + delay`, with
//! `delay >= 0` (transport and scheduling). It keeps a sliding window of pairs and fits the
//! *lower envelope*: a least-squares line, then points more than `k * MAD` from it are dropped
//! (outliers either side), and the line is refitted on the lowest quarter of residuals (the
//! least delayed samples), repeated a few times. That line is then replaced by the edge of
//! the inliers' lower convex hull under the window's centre, the line below every inlier that
//! is closest to them on average (the linear-programming skew estimate of Moon, Skelly and
//! Towsley, 1999), which a quarter fit's slope can be far from with few samples and wide
//! jitter. The intercept sits on the lowest inlier, so [`ClockFit::estimate`] gives the host
//! time of the source stamp with the minimum delay removed, which is the best estimate of
//! capture time the data allows.

use std::collections::VecDeque;

use lingo_schemas::HeadsetSample;

/// Settings of a [`ClockFit`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClockFitConfig {
    /// Length of the sliding window in source time, ns.
    pub window_ns: i64,
    /// Fewest samples before a fit is made.
    pub min_samples: usize,
    /// Outlier threshold in robust standard deviations (1.4826 MAD).
    pub mad_k: f64,
    /// Refit after this many new samples (the fit is O(n) in the window); sooner while the
    /// window holds fewer than four times as many, later once it holds over 64 times as many.
    pub refit_every: usize,
    /// Fraction of the lowest residuals that defines the lower envelope.
    pub envelope_fraction: f64,
    /// A sample more than this far under the window's 1% quantile (about the lower envelope)
    /// is taken as stamped early, not as the floor, ns: a source that now and then overstates
    /// its latency would otherwise pull the whole line down. Infinite keeps every sample.
    pub floor_gap_ns: f64,
    /// The largest drift the fit may report, ppm (a prior: two crystal clocks differ by tens
    /// of ppm, while a line through few samples can tilt far more); infinite for none.
    pub max_drift_ppm: f64,
    /// Source time span over which the fitted drift is trusted, ns: a window spanning `T`
    /// keeps `T^2 / (T^2 + settle^2)` of it (the rest shrinks to zero drift), since a line
    /// through a short window tilts with the delays; 0 trusts every fit fully.
    pub drift_settle_ns: f64,
}

impl Default for ClockFitConfig {
    fn default() -> Self {
        ClockFitConfig {
            window_ns: 10_000_000_000,
            min_samples: 16,
            mad_k: 4.0,
            refit_every: 32,
            envelope_fraction: 0.25,
            floor_gap_ns: 100_000.0,
            max_drift_ppm: f64::INFINITY,
            drift_settle_ns: 0.0,
        }
    }
}

/// The current line `host = host_ref + slope * (source - source_ref)`, with its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockFitResult {
    /// Source stamp of the reference point, ns.
    pub source_ref_ns: i64,
    /// Host time at the reference point (lower envelope), ns.
    pub host_ref_ns: f64,
    /// `1 + drift`: host ns per source ns.
    pub slope: f64,
    /// Median delay of the inliers above the envelope, ns (how spread receive times are).
    pub residual_ns: f64,
    /// Samples in the window.
    pub samples: usize,
    /// Samples kept after outlier rejection.
    pub inliers: usize,
}

impl ClockFitResult {
    /// Host minus source at source time 0 on the fitted line, ns (`offset` of the model).
    pub fn offset_ns(&self) -> f64 {
        self.host_ref_ns - self.slope * self.source_ref_ns as f64
    }

    /// Drift of the host clock against the source clock, parts per million.
    pub fn drift_ppm(&self) -> f64 {
        (self.slope - 1.0) * 1e6
    }

    /// The host time of a source stamp on the fitted lower envelope, ns.
    pub fn estimate(&self, source_ns: i64) -> i64 {
        let ds = (source_ns - self.source_ref_ns) as f64;
        (self.host_ref_ns + self.slope * ds).round() as i64
    }
}

/// Sliding-window robust fit of source stamps to host receive times.
#[derive(Debug, Clone)]
pub struct ClockFit {
    cfg: ClockFitConfig,
    samples: VecDeque<(i64, i64)>,
    since_fit: usize,
    fit: Option<ClockFitResult>,
}

impl ClockFit {
    /// An empty fit.
    pub fn new(cfg: ClockFitConfig) -> ClockFit {
        ClockFit { cfg, samples: VecDeque::new(), since_fit: 0, fit: None }
    }

    /// Adds one (source stamp, host receive time) pair and refits when due. Pairs whose source
    /// stamp goes back restart the window (the source was reset).
    pub fn push(&mut self, source_ns: i64, host_ns: i64) {
        if self.samples.back().is_some_and(|&(s, _)| source_ns < s) {
            self.samples.clear();
            self.fit = None;
        }
        self.samples.push_back((source_ns, host_ns));
        while self.samples.front().is_some_and(|&(s, _)| source_ns - s > self.cfg.window_ns) {
            self.samples.pop_front();
        }
        self.since_fit += 1;
        // While the window fills, refit every quarter of it at least: early fits on few
        // samples are the least accurate and are replaced soonest. A large window (a fast
        // source) refits every 1/64 of it at most, so a refit costs O(1) per sample.
        let n = self.samples.len();
        let every = self.cfg.refit_every.min(n / 4).max(n / 64).max(1);
        if self.samples.len() >= self.cfg.min_samples.max(2)
            && (self.fit.is_none() || self.since_fit >= every)
        {
            self.refit();
        }
    }

    /// Fits the window now (normally done by [`ClockFit::push`]).
    pub fn refit(&mut self) {
        self.since_fit = 0;
        self.fit = fit_lower_envelope(&self.samples, &self.cfg).or(self.fit);
    }

    /// The current fit, once there are enough samples.
    pub fn result(&self) -> Option<&ClockFitResult> {
        self.fit.as_ref()
    }

    /// The host time of a source stamp, if a fit exists.
    pub fn estimate(&self, source_ns: i64) -> Option<i64> {
        self.fit.map(|f| f.estimate(source_ns))
    }

    /// Samples in the window.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// Estimated capture time of a sample on the host clock: the fit's estimate of its source
/// stamp when there is a fit, else receive time minus `fallback_latency_ns`; never later than
/// the receive time.
pub fn estimate_capture_ns(
    fit: Option<&ClockFit>,
    source_ns: i64,
    host_receive_ns: i64,
    fallback_latency_ns: i64,
) -> i64 {
    let est = fit
        .and_then(|f| f.estimate(source_ns))
        .unwrap_or_else(|| host_receive_ns.saturating_sub(fallback_latency_ns.max(0)));
    est.min(host_receive_ns)
}

/// Least squares `y = a + b x` over `(x, y)` pairs; `None` if x does not vary.
fn least_squares(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for &(x, y) in points {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
    }
    if sxx <= 0.0 || !sxx.is_finite() {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    // Selection, not a full sort: the window may hold tens of thousands of samples.
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f64::total_cmp).1
}

fn fit_lower_envelope(
    samples: &VecDeque<(i64, i64)>,
    cfg: &ClockFitConfig,
) -> Option<ClockFitResult> {
    let &(s0, h0) = samples.front()?;
    // Centred coordinates keep f64 exact to well below a nanosecond.
    let mut pts: Vec<(f64, f64)> =
        samples.iter().map(|&(s, h)| ((s - s0) as f64, (h - h0) as f64)).collect();
    let total = pts.len();
    let (mut a, mut b) = least_squares(&pts)?;
    // 1. Reject outliers on either side of a robust line (repeat: the first line is pulled).
    for _ in 0..3 {
        let mut res: Vec<f64> = pts.iter().map(|&(x, y)| y - a - b * x).collect();
        let med = median(&mut res.clone());
        let mut dev: Vec<f64> = res.iter().map(|r| (r - med).abs()).collect();
        let mad = median(&mut dev) * 1.4826;
        let limit = cfg.mad_k * mad.max(1.0);
        let kept: Vec<(f64, f64)> = pts
            .iter()
            .zip(res.iter_mut())
            .filter(|(_, r)| (**r - med).abs() <= limit)
            .map(|(p, _)| *p)
            .collect();
        if kept.len() < 2 || kept.len() == pts.len() {
            if kept.len() >= 2 {
                pts = kept;
            }
            break;
        }
        pts = kept;
        if let Some(l) = least_squares(&pts) {
            (a, b) = l;
        }
    }
    // 2. Lower envelope: refit on the least delayed fraction.
    let keep = ((pts.len() as f64 * cfg.envelope_fraction.clamp(0.01, 1.0)).ceil() as usize).max(2);
    for _ in 0..4 {
        let mut order: Vec<(f64, (f64, f64))> =
            pts.iter().map(|&(x, y)| (y - a - b * x, (x, y))).collect();
        if keep < order.len() {
            order.select_nth_unstable_by(keep - 1, |p, q| p.0.total_cmp(&q.0));
        }
        let low: Vec<(f64, f64)> = order.iter().take(keep).map(|o| o.1).collect();
        match least_squares(&low) {
            Some(l) => (a, b) = l,
            None => break,
        }
    }
    // 3. The lower hull's edge under the centre of the inliers, without the few far under it.
    trim_floor(&mut pts, a, b, cfg.floor_gap_ns);
    if let Some(l) = lower_hull_line(&pts) {
        (a, b) = l;
    }
    // Within the drift prior; the intercept is set below for the clamped slope.
    let max_drift = cfg.max_drift_ppm.abs() * 1e-6;
    if max_drift.is_finite() {
        b = b.clamp(1.0 - max_drift, 1.0 + max_drift);
    }
    let span = pts.last().map_or(0.0, |p| p.0) - pts.first().map_or(0.0, |p| p.0);
    let settle = cfg.drift_settle_ns.max(0.0);
    if settle > 0.0 {
        b = 1.0 + (b - 1.0) * span * span / (span * span + settle * settle);
    }
    // 4. Put the intercept on the lowest inlier, and measure the spread above it.
    let mut res: Vec<f64> = pts.iter().map(|&(x, y)| y - a - b * x).collect();
    let min = res.iter().copied().fold(f64::INFINITY, f64::min);
    if !min.is_finite() || !b.is_finite() {
        return None;
    }
    a += min;
    for r in &mut res {
        *r -= min;
    }
    let residual_ns = median(&mut res);
    Some(ClockFitResult {
        source_ref_ns: s0,
        host_ref_ns: h0 as f64 + a,
        slope: b,
        residual_ns,
        samples: total,
        inliers: pts.len(),
    })
}

/// Drops the points more than `gap` under the 1% quantile of their residuals from the line
/// `a + b x` (the order is kept): on a clean stream the least delayed samples crowd together at
/// the floor, so one far under them was stamped early and must not become the floor.
fn trim_floor(points: &mut Vec<(f64, f64)>, a: f64, b: f64, gap: f64) {
    if !gap.is_finite() || points.len() < 4 {
        return;
    }
    let mut res: Vec<f64> = points.iter().map(|&(x, y)| y - a - b * x).collect();
    let k = (points.len() / 100).max(1);
    let floor = *res.select_nth_unstable_by(k, f64::total_cmp).1;
    points.retain(|&(x, y)| y - a - b * x >= floor - gap.max(0.0));
}

/// The line through the edge of the lower convex hull of `points` (sorted by x) that spans
/// their mean x: of the lines below every point, the one with the least mean distance to
/// them. `None` when x does not vary.
fn lower_hull_line(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let cross = |o: (f64, f64), p: (f64, f64), q: (f64, f64)| {
        (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for &p in points {
        if hull.last().is_some_and(|h| p.0 <= h.0) {
            // Same (or, after a reset, earlier) x: keep the lower point only.
            if hull.last().is_some_and(|h| p.0 == h.0 && p.1 < h.1) {
                hull.pop();
            } else {
                continue;
            }
        }
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    let mean_x = points.iter().map(|p| p.0).sum::<f64>() / points.len().max(1) as f64;
    let edge = hull.windows(2).find(|w| w[1].0 >= mean_x).or_else(|| hull.windows(2).last())?;
    let (p, q) = (edge[0], edge[1]);
    let b = (q.1 - p.1) / (q.0 - p.0);
    (b.is_finite()).then_some((p.1 - b * p.0, b))
}

/// Hamilton product `a * b` of quaternions stored x y z w.
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// The unit quaternion (x y z w) of a rotation by `angle` radians about the unit `axis`.
pub fn quat_axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [axis[0] * s, axis[1] * s, axis[2] * s, c]
}

/// Spherical linear interpolation between unit quaternions (x y z w) along the shorter arc;
/// `t` in [0, 1]. The result is normalised.
pub fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut dot: f64 = a.iter().zip(&b).map(|(p, q)| p * q).sum();
    let mut b = b;
    if dot < 0.0 {
        b = b.map(|v| -v);
        dot = -dot;
    }
    let (wa, wb) = if dot > 0.9995 {
        (1.0 - t, t)
    } else {
        let theta = dot.clamp(-1.0, 1.0).acos();
        let s = theta.sin();
        (((1.0 - t) * theta).sin() / s, (t * theta).sin() / s)
    };
    let q = [0, 1, 2, 3].map(|i| wa * a[i] + wb * b[i]);
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 { q.map(|v| v / n) } else { a }
}

/// A headset pose interpolated at a host time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResampledPose {
    /// The host time asked for (a VICON frame's `est_capture_ns`), ns.
    pub host_ns: i64,
    /// Position in stage space, metres.
    pub position: [f64; 3],
    /// Orientation x y z w.
    pub orientation_xyzw: [f64; 4],
}

/// Keeps recent headset samples of one space and gives poses at other times (VICON frames):
/// position by linear interpolation, orientation by slerp, on `est_capture_ns`.
#[derive(Debug, Clone)]
pub struct HeadsetResampler {
    samples: VecDeque<HeadsetSample>,
    capacity: usize,
    max_extrapolate_ns: i64,
}

impl HeadsetResampler {
    /// A resampler keeping the last `capacity` samples; a time past the newest sample by at
    /// most `max_extrapolate_ns` gets the newest pose (held), farther gets none.
    pub fn new(capacity: usize, max_extrapolate_ns: i64) -> HeadsetResampler {
        HeadsetResampler { samples: VecDeque::new(), capacity: capacity.max(2), max_extrapolate_ns }
    }

    /// Adds a sample; samples out of time order (by `est_capture_ns`) are ignored.
    pub fn push(&mut self, sample: HeadsetSample) {
        if self.samples.back().is_some_and(|s| sample.est_capture_ns <= s.est_capture_ns) {
            return;
        }
        self.samples.push_back(sample);
        while self.samples.len() > self.capacity {
            self.samples.pop_front();
        }
    }

    /// The pose at host time `host_ns`, or `None` outside the samples kept.
    pub fn pose_at(&self, host_ns: i64) -> Option<ResampledPose> {
        let to_pose = |s: &HeadsetSample| ResampledPose {
            host_ns,
            position: s.position.map(f64::from),
            orientation_xyzw: s.orientation_xyzw.map(f64::from),
        };
        let last = self.samples.back()?;
        if host_ns >= last.est_capture_ns {
            return (host_ns - last.est_capture_ns <= self.max_extrapolate_ns)
                .then(|| to_pose(last));
        }
        // First sample later than host_ns.
        let i = self.samples.partition_point(|s| s.est_capture_ns <= host_ns);
        if i == 0 {
            return None;
        }
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        let span = (b.est_capture_ns - a.est_capture_ns) as f64;
        let t = ((host_ns - a.est_capture_ns) as f64 / span).clamp(0.0, 1.0);
        let pa = a.position.map(f64::from);
        let pb = b.position.map(f64::from);
        Some(ResampledPose {
            host_ns,
            position: [0, 1, 2].map(|k| pa[k] + t * (pb[k] - pa[k])),
            orientation_xyzw: slerp(
                a.orientation_xyzw.map(f64::from),
                b.orientation_xyzw.map(f64::from),
                t,
            ),
        })
    }
}
