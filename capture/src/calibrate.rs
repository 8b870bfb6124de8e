//! VR-to-VICON calibration: from time-aligned pairs of the OpenXR head pose `A` (stage space,
//! Y up, metres) and the pose `B` of the VICON rigid body on the headset (VICON world, Z up,
//! millimetres, converted to metres), estimate
//! - `X`, the rigid transform stage → VICON world (`p_vicon = R_x p_stage + t_x`), and
//! - `Y`, the fixed pose of the rigid body in the headset's VIEW frame,
//!
//! such that `B_i = X · A_i · Y` for every pair (the `AX = YB` hand-eye problem).
//!
//! Method:
//! 1. **Closed form.** Relative motions cancel `Y`: `B_i B_j⁻¹ = X (A_i A_j⁻¹) X⁻¹`, so the
//!    rotation axes satisfy `axis(B_ij) = R_x axis(A_ij)`; `R_x` is the Wahba/Kabsch solution
//!    over those axes. Then `R_y` is the chordal mean of `R_aᵢᵀ R_xᵀ R_bᵢ`, and `t_x`, `t_y`
//!    solve the linear least squares `t_x + R_x R_aᵢ t_y = t_bᵢ − R_x t_aᵢ`.
//! 2. **RANSAC** over minimal sets of four pairs with that closed form, scoring each hypothesis
//!    by the pairs within a position and angle threshold, keeps the largest consensus.
//! 3. **Gauss–Newton** on all 12 parameters (rotation increments on the manifold), position
//!    residuals in metres and rotation residuals (axis-angle) scaled by a lever arm in
//!    m/rad, with Cauchy weights from a robust (MAD) scale; pairs beyond a few robust sigmas
//!    are outliers and a final unweighted refinement uses the inliers only.
//!
//! [`Calibrator`] re-estimates continuously over a sliding window of pairs during a take;
//! [`estimate_event`] turns each estimate into a `calibration_estimated` session event
//! ([`estimate_of`] also reads the `calibration {json}` notes of 1.0 takes),
//! [`pairs_from_take`] builds pairs from a recorded take for `lingo capture calibrate`, and
//! [`write_calibration`] stores an offline estimate in the take's manifest.

use std::collections::VecDeque;
use std::path::Path;

use lingo_schemas::{Calibration, EventKind, HeadsetSample, SourceKind, TakeManifest, ViconFrame};
use nalgebra::{
    Isometry3, Matrix3, Quaternion, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};

use crate::take::{TakeError, TakeReader};

/// A rigid pose (metres).
pub type Pose = Isometry3<f64>;

/// One time-aligned observation.
#[derive(Debug, Clone, PartialEq)]
pub struct PosePair {
    /// Host time of the pair (the VICON frame's estimated capture time), ns.
    pub host_ns: i64,
    /// The headset VIEW pose in stage space, metres.
    pub headset: Pose,
    /// The VICON rigid-body segment pose in VICON world, metres.
    pub body: Pose,
}

/// Tuning of the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    /// RANSAC hypotheses tried.
    pub ransac_iterations: usize,
    /// A pair supports a hypothesis within this position error, metres (default 15 mm).
    pub ransac_position_m: f64,
    /// ... and this rotation error, degrees (default 2°).
    pub ransac_angle_deg: f64,
    /// Lever arm that turns rotation residuals (rad) into metres for the refinement
    /// (default 0.5 m/rad: 1 mm of noise weighs like 0.11° of noise).
    pub rotation_weight_m_per_rad: f64,
    /// After refinement a pair is an outlier beyond this many robust sigmas (default 4).
    pub outlier_sigmas: f64,
    /// Fewest pairs an estimate needs (default 20).
    pub min_pairs: usize,
    /// Seed of RANSAC's sampling (estimates are reproducible).
    pub seed: u64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            ransac_iterations: 300,
            ransac_position_m: 0.015,
            ransac_angle_deg: 2.0,
            rotation_weight_m_per_rad: 0.5,
            outlier_sigmas: 4.0,
            min_pairs: 20,
            seed: 0x5EED_CA1B,
        }
    }
}

/// Why no estimate could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few pairs.
    #[error("calibration needs at least {needed} pose pairs, got {got}")]
    TooFewPairs {
        /// Pairs needed.
        needed: usize,
        /// Pairs given.
        got: usize,
    },
    /// The head did not rotate about enough distinct axes for `R_x` to be determined.
    #[error(
        "calibration: the head motion is degenerate ({0}); turn and tilt the head about at \
         least two different axes (yaw and pitch) while both systems track it"
    )]
    Degenerate(String),
    /// No hypothesis found a consensus.
    #[error("calibration: no consistent transform found ({0})")]
    NoConsensus(String),
}

/// One calibration estimate with its residuals (the data contract's type, so that a take's
/// events and manifest carry it).
pub use lingo_schemas::CalibrationEstimate;

/// The estimate's two transforms as poses.
pub trait EstimatePoses {
    /// `X`, stage → VICON world.
    fn stage_to_vicon(&self) -> Pose;
    /// `Y`, the rigid body in the headset VIEW frame.
    fn body_in_headset(&self) -> Pose;
}

impl EstimatePoses for CalibrationEstimate {
    fn stage_to_vicon(&self) -> Pose {
        pose_of(self.stage_to_vicon_rotation_xyzw, self.stage_to_vicon_translation_m)
    }
    fn body_in_headset(&self) -> Pose {
        pose_of(self.body_in_headset_rotation_xyzw, self.body_in_headset_translation_m)
    }
}

fn pose_of(q: [f64; 4], t: [f64; 3]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

fn xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// The session event recording an estimate.
pub fn estimate_event(estimate: &CalibrationEstimate) -> EventKind {
    EventKind::CalibrationEstimated { estimate: estimate.clone() }
}

/// Parses an estimate from the `calibration {json}` note that schema 1.0 takes recorded;
/// `None` for other notes.
pub fn parse_estimate_note(text: &str) -> Option<CalibrationEstimate> {
    serde_json::from_str(text.strip_prefix("calibration ")?).ok()
}

/// The estimate an event records: the typed event, or a 1.0 take's note.
pub fn estimate_of(kind: &EventKind) -> Option<CalibrationEstimate> {
    match kind {
        EventKind::CalibrationEstimated { estimate } => Some(estimate.clone()),
        EventKind::Note { text } => parse_estimate_note(text),
        _ => None,
    }
}

/// Stores `estimate` as the take's calibration in its `take.json` (atomically; everything
/// else in the manifest is kept), for `lingo capture calibrate --write`: post-processing then
/// uses it in place of the fixed axis turn. Returns what was written.
pub fn write_calibration(
    dir: &Path,
    estimate: &CalibrationEstimate,
    calibrated_unix_ns: i64,
) -> Result<Calibration, TakeError> {
    let path = dir.join(crate::take::MANIFEST_FILE);
    let mut manifest = TakeManifest::load(&path)?;
    let calibration = estimate.to_manifest(calibrated_unix_ns);
    manifest.calibration = Some(calibration.clone());
    crate::take::write_manifest_atomic(dir, &manifest)?;
    Ok(calibration)
}

/// The per-pair residual: position (m) and rotation (rad), of `X A Y` against `B`.
fn residual(x: &Pose, y: &Pose, p: &PosePair) -> (Vector3<f64>, Vector3<f64>) {
    let pred = x * p.headset * y;
    let dp = pred.translation.vector - p.body.translation.vector;
    let dr = (p.body.rotation.inverse() * pred.rotation).scaled_axis();
    (dp, dr)
}

/// The closed-form estimate from the pairs `idx` (see the module docs).
fn closed_form(pairs: &[PosePair], idx: &[usize]) -> Result<(Pose, Pose), CalibrationError> {
    let n = idx.len();
    if n < 3 {
        return Err(CalibrationError::TooFewPairs { needed: 3, got: n });
    }
    // Relative motions: every combination for small sets, else each pair with the one half a
    // set later (well spread in time and in attitude).
    let mut rel: Vec<(usize, usize)> = Vec::new();
    if n <= 12 {
        for a in 0..n {
            for b in a + 1..n {
                rel.push((idx[a], idx[b]));
            }
        }
    } else {
        for a in 0..n {
            rel.push((idx[a], idx[(a + n / 2) % n]));
            rel.push((idx[a], idx[(a + n / 3) % n]));
        }
    }
    let mut h = Matrix3::<f64>::zeros();
    let mut used = 0usize;
    for &(i, j) in &rel {
        let ra = pairs[i].headset.rotation * pairs[j].headset.rotation.inverse();
        let rb = pairs[i].body.rotation * pairs[j].body.rotation.inverse();
        let (aa, ab) = (ra.angle(), rb.angle());
        // Small angles have noisy axes; angles near π have an ambiguous axis sign.
        if !(0.1..=2.8).contains(&aa) || !(0.1..=2.8).contains(&ab) {
            continue;
        }
        let a = ra.scaled_axis() / aa;
        let b = rb.scaled_axis() / ab;
        let w = aa.min(ab);
        h += w * b * a.transpose();
        used += 1;
    }
    if used < 2 {
        return Err(CalibrationError::Degenerate(format!(
            "{used} relative rotations between 6° and 160°"
        )));
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(CalibrationError::Degenerate("SVD failed".into()));
    };
    let mut s = svd.singular_values;
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    if s[0].is_nan() || s[0] <= 0.0 || s[1] / s[0] < 1e-3 {
        return Err(CalibrationError::Degenerate(format!(
            "rotation axes span one direction only (singular values {:.3e}, {:.3e}, {:.3e})",
            s[0], s[1], s[2]
        )));
    }
    let d = (u * vt).determinant().signum();
    let rx = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let rx = UnitQuaternion::from_matrix(&rx);
    // R_y: chordal mean of R_aᵀ R_xᵀ R_b, signs aligned with the first.
    let mut acc = nalgebra::Vector4::<f64>::zeros();
    let mut first: Option<nalgebra::Vector4<f64>> = None;
    for &i in idx {
        let q = pairs[i].headset.rotation.inverse() * rx.inverse() * pairs[i].body.rotation;
        let v = q.into_inner().coords;
        let f = *first.get_or_insert(v);
        acc += if f.dot(&v) < 0.0 { -v } else { v };
    }
    let ry = UnitQuaternion::from_quaternion(Quaternion::from(acc));
    // Translations: [I | R_x R_a] [t_x; t_y] = t_b − R_x t_a, by normal equations.
    let mut ata = SMatrix::<f64, 6, 6>::zeros();
    let mut atb = SVector::<f64, 6>::zeros();
    let rxm = rx.to_rotation_matrix().into_inner();
    for &i in idx {
        let m = rxm * pairs[i].headset.rotation.to_rotation_matrix().into_inner();
        let mut a = SMatrix::<f64, 3, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&m);
        let rhs = pairs[i].body.translation.vector - rxm * pairs[i].headset.translation.vector;
        ata += a.transpose() * a;
        atb += a.transpose() * rhs;
    }
    let sol = ata.lu().solve(&atb).ok_or_else(|| {
        CalibrationError::Degenerate("translations undetermined (no rotation between pairs)".into())
    })?;
    let x = Isometry3::from_parts(Translation3::new(sol[0], sol[1], sol[2]), rx);
    let y = Isometry3::from_parts(Translation3::new(sol[3], sol[4], sol[5]), ry);
    Ok((x, y))
}

/// Applies a 12-vector increment `[ω_x, δt_x, ω_y, δt_y]` to `(X, Y)`.
fn step(x: &Pose, y: &Pose, d: &SVector<f64, 12>) -> (Pose, Pose) {
    let wx = Vector3::new(d[0], d[1], d[2]);
    let tx = Vector3::new(d[3], d[4], d[5]);
    let wy = Vector3::new(d[6], d[7], d[8]);
    let ty = Vector3::new(d[9], d[10], d[11]);
    let x2 = Isometry3::from_parts(
        Translation3::from(x.translation.vector + tx),
        UnitQuaternion::from_scaled_axis(wx) * x.rotation,
    );
    let y2 = Isometry3::from_parts(
        Translation3::from(y.translation.vector + ty),
        y.rotation * UnitQuaternion::from_scaled_axis(wy),
    );
    (x2, y2)
}

fn stacked(x: &Pose, y: &Pose, p: &PosePair, lever: f64) -> SVector<f64, 6> {
    let (dp, dr) = residual(x, y, p);
    SVector::<f64, 6>::new(dp.x, dp.y, dp.z, lever * dr.x, lever * dr.y, lever * dr.z)
}

/// Weighted Gauss–Newton (numeric Jacobian, light Levenberg damping) over `pairs[idx]`.
fn refine(
    pairs: &[PosePair],
    idx: &[usize],
    weights: &[f64],
    mut x: Pose,
    mut y: Pose,
    lever: f64,
) -> (Pose, Pose) {
    const H: f64 = 1e-7;
    for _ in 0..15 {
        let mut jtj = SMatrix::<f64, 12, 12>::zeros();
        let mut jtr = SVector::<f64, 12>::zeros();
        for (&i, &w) in idx.iter().zip(weights) {
            if w <= 0.0 {
                continue;
            }
            let r0 = stacked(&x, &y, &pairs[i], lever);
            let mut j = SMatrix::<f64, 6, 12>::zeros();
            for k in 0..12 {
                let mut d = SVector::<f64, 12>::zeros();
                d[k] = H;
                let (x2, y2) = step(&x, &y, &d);
                j.set_column(k, &((stacked(&x2, &y2, &pairs[i], lever) - r0) / H));
            }
            jtj += w * j.transpose() * j;
            jtr += w * j.transpose() * r0;
        }
        let damp = 1e-9 * jtj.diagonal().max().max(1e-12);
        for k in 0..12 {
            jtj[(k, k)] += damp;
        }
        let Some(delta) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else { break };
        let (x2, y2) = step(&x, &y, &delta);
        x = x2;
        y = y2;
        if delta.norm() < 1e-10 {
            break;
        }
    }
    (x, y)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

/// Estimates `X` and `Y` from `pairs` (see the module docs).
pub fn calibrate(
    pairs: &[PosePair],
    cfg: &CalibrationConfig,
) -> Result<CalibrationEstimate, CalibrationError> {
    let n = pairs.len();
    let needed = cfg.min_pairs.max(4);
    if n < needed {
        return Err(CalibrationError::TooFewPairs { needed, got: n });
    }
    let best = ransac_consensus(pairs, cfg, needed)?;
    // Closed form on the consensus, then robust (Cauchy) reweighted refinement on all pairs.
    let (x, y) = closed_form(pairs, &best)?;
    let all: Vec<usize> = (0..n).collect();
    let lever = cfg.rotation_weight_m_per_rad;
    let (x, y) = reweighted_refine(pairs, &best, x, y, lever);
    // Inliers within a few robust sigmas; a final plain least squares on them.
    let r: Vec<f64> = all.iter().map(|&i| stacked(&x, &y, &pairs[i], lever).norm()).collect();
    let mut tmp = r.clone();
    let sigma = (1.4826 * median(&mut tmp)).max(1e-6);
    let inliers: Vec<usize> = (0..n).filter(|&i| r[i] <= cfg.outlier_sigmas * sigma).collect();
    if inliers.len() < needed {
        return Err(CalibrationError::NoConsensus(format!(
            "only {} of {n} pairs within {} robust sigmas after refinement",
            inliers.len(),
            cfg.outlier_sigmas
        )));
    }
    let ones = vec![1.0; inliers.len()];
    let (x, y) = refine(pairs, &inliers, &ones, x, y, lever);
    Ok(fitted_estimate(pairs, &inliers, &x, &y))
}

/// RANSAC over minimal sets of four pairs: the largest set of pairs one closed-form
/// hypothesis explains within the thresholds (sorted), or why none reaches `needed`.
fn ransac_consensus(
    pairs: &[PosePair],
    cfg: &CalibrationConfig,
    needed: usize,
) -> Result<Vec<usize>, CalibrationError> {
    let n = pairs.len();
    let angle_thr = cfg.ransac_angle_deg.to_radians();
    let supports = |x: &Pose, y: &Pose| -> Vec<usize> {
        (0..n)
            .filter(|&i| {
                let (dp, dr) = residual(x, y, &pairs[i]);
                dp.norm() <= cfg.ransac_position_m && dr.norm() <= angle_thr
            })
            .collect()
    };
    let mut rng = lingo_planner::rng::SplitMix64(cfg.seed);
    let mut best: Vec<usize> = Vec::new();
    let mut last_err: Option<CalibrationError> = None;
    for _ in 0..cfg.ransac_iterations.max(1) {
        let set = minimal_set(&mut rng, n);
        match closed_form(pairs, &set) {
            Ok((x, y)) => {
                let s = supports(&x, &y);
                if s.len() > best.len() {
                    best = s;
                    // A consensus of nearly everything cannot be beaten by much.
                    if best.len() * 100 >= n * 99 {
                        break;
                    }
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    if best.len() < needed {
        return Err(match last_err {
            Some(e @ CalibrationError::Degenerate(_)) if best.is_empty() => e,
            _ => CalibrationError::NoConsensus(format!(
                "the best hypothesis explains {} of {n} pairs within {} mm and {}°",
                best.len(),
                cfg.ransac_position_m * 1e3,
                cfg.ransac_angle_deg
            )),
        });
    }
    Ok(best)
}

/// Four distinct pair indices below `n`, drawn from `rng`.
fn minimal_set(rng: &mut lingo_planner::rng::SplitMix64, n: usize) -> [usize; 4] {
    let mut set = [0usize; 4];
    for k in 0..4 {
        loop {
            let c = (rng.next_u64() % n.max(1) as u64) as usize;
            if !set[..k].contains(&c) {
                set[k] = c;
                break;
            }
        }
    }
    set
}

/// Three rounds of least squares on all pairs, weighted first by the consensus `best`
/// (sorted) and then by a Cauchy weight of each pair's residual over a robust sigma.
fn reweighted_refine(
    pairs: &[PosePair],
    best: &[usize],
    x: Pose,
    y: Pose,
    lever: f64,
) -> (Pose, Pose) {
    let n = pairs.len();
    let all: Vec<usize> = (0..n).collect();
    let (mut x, mut y) = (x, y);
    let norms = |x: &Pose, y: &Pose| -> Vec<f64> {
        all.iter().map(|&i| stacked(x, y, &pairs[i], lever).norm()).collect()
    };
    let mut weights: Vec<f64> =
        (0..n).map(|i| if best.binary_search(&i).is_ok() { 1.0 } else { 0.0 }).collect();
    for _ in 0..3 {
        (x, y) = refine(pairs, &all, &weights, x, y, lever);
        let r = norms(&x, &y);
        let mut inl: Vec<f64> = r.clone();
        let sigma = (1.4826 * median(&mut inl)).max(1e-6);
        let c = 2.385 * sigma;
        weights = r.iter().map(|&e| 1.0 / (1.0 + (e / c).powi(2))).collect();
    }
    (x, y)
}

/// The estimate `x`, `y` with its RMS position and angle residuals over `inliers`.
fn fitted_estimate(
    pairs: &[PosePair],
    inliers: &[usize],
    x: &Pose,
    y: &Pose,
) -> CalibrationEstimate {
    let (mut sp, mut sr) = (0.0, 0.0);
    for &i in inliers {
        let (dp, dr) = residual(x, y, &pairs[i]);
        sp += dp.norm_squared();
        sr += dr.norm_squared();
    }
    let m = inliers.len() as f64;
    CalibrationEstimate {
        stage_to_vicon_rotation_xyzw: xyzw(&x.rotation),
        stage_to_vicon_translation_m: x.translation.vector.into(),
        body_in_headset_rotation_xyzw: xyzw(&y.rotation),
        body_in_headset_translation_m: y.translation.vector.into(),
        rms_position_m: (sp / m).sqrt(),
        rms_angle_deg: (sr / m).sqrt().to_degrees(),
        inliers: inliers.len(),
        pairs: pairs.len(),
        host_ns: pairs.iter().map(|p| p.host_ns).max().unwrap_or(0),
    }
}

/// How [`Calibrator`] windows and paces its estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibratorConfig {
    /// The estimator's settings.
    pub estimator: CalibrationConfig,
    /// Keep at most this many pairs (the newest), so the estimate follows a moved stage.
    pub window_pairs: usize,
    /// Take a pair at most this often (host ns; default 50 ms, 20 pairs/s).
    pub min_interval_ns: i64,
    /// Re-estimate after this many new pairs (default 100, every 5 s at 20 pairs/s).
    pub every_pairs: usize,
}

impl Default for CalibratorConfig {
    fn default() -> Self {
        CalibratorConfig {
            estimator: CalibrationConfig::default(),
            window_pairs: 1200,
            min_interval_ns: 50_000_000,
            every_pairs: 100,
        }
    }
}

/// Continuous re-estimation during a take over a sliding window of pairs.
#[derive(Debug)]
pub struct Calibrator {
    cfg: CalibratorConfig,
    window: VecDeque<PosePair>,
    since_estimate: usize,
    last_ns: Option<i64>,
}

impl Calibrator {
    /// An empty calibrator.
    pub fn new(cfg: CalibratorConfig) -> Calibrator {
        Calibrator { cfg, window: VecDeque::new(), since_estimate: 0, last_ns: None }
    }

    /// Offers a pair; returns a new estimate (or why none could be made) when one is due.
    pub fn push(
        &mut self,
        pair: PosePair,
    ) -> Option<Result<CalibrationEstimate, CalibrationError>> {
        if self.last_ns.is_some_and(|t| pair.host_ns - t < self.cfg.min_interval_ns) {
            return None;
        }
        self.last_ns = Some(pair.host_ns);
        self.window.push_back(pair);
        while self.window.len() > self.cfg.window_pairs.max(1) {
            self.window.pop_front();
        }
        self.since_estimate += 1;
        if self.since_estimate < self.cfg.every_pairs.max(1)
            || self.window.len() < self.cfg.estimator.min_pairs
        {
            return None;
        }
        self.since_estimate = 0;
        Some(self.estimate())
    }

    /// An estimate over the current window now.
    pub fn estimate(&self) -> Result<CalibrationEstimate, CalibrationError> {
        let pairs: Vec<PosePair> = self.window.iter().cloned().collect();
        calibrate(&pairs, &self.cfg.estimator)
    }

    /// Pairs in the window.
    pub fn len(&self) -> usize {
        self.window.len()
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }
}

/// The headset pose at `host_ns` from samples sorted by `est_capture_ns`: position lerp and
/// orientation slerp between the two samples around it, `None` outside them or across a
/// gap longer than `max_gap_ns` (tracking loss, dropped samples).
pub fn headset_pose_at(samples: &[HeadsetSample], host_ns: i64, max_gap_ns: i64) -> Option<Pose> {
    let k = samples.partition_point(|s| s.est_capture_ns <= host_ns);
    if k == 0 || k >= samples.len() {
        return None;
    }
    let (a, b) = (&samples[k - 1], &samples[k]);
    let span = b.est_capture_ns - a.est_capture_ns;
    if span <= 0 || span > max_gap_ns {
        return None;
    }
    let f = (host_ns - a.est_capture_ns) as f64 / span as f64;
    let p =
        |s: &HeadsetSample| Vector3::new(s.position[0], s.position[1], s.position[2]).cast::<f64>();
    let q = |s: &HeadsetSample| {
        let o = s.orientation_xyzw.map(f64::from);
        UnitQuaternion::from_quaternion(Quaternion::new(o[3], o[0], o[1], o[2]))
    };
    let pos = p(a).lerp(&p(b), f);
    let rot = q(a).try_slerp(&q(b), f, 1e-9).unwrap_or_else(|| q(a));
    Some(Isometry3::from_parts(Translation3::from(pos), rot))
}

/// Why pairs could not be built from a take.
#[derive(Debug, thiserror::Error)]
pub enum PairsError {
    /// Reading the take failed.
    #[error(transparent)]
    Take(#[from] TakeError),
    /// The segment to use is ambiguous or missing.
    #[error("take {take}: {message}")]
    Segment {
        /// The take directory.
        take: String,
        /// What is wrong.
        message: String,
    },
}

/// `(subject, segment)` names of every segment in `frames`, in first-seen order.
fn segment_names(frames: &[ViconFrame]) -> Vec<(String, String)> {
    let mut names: Vec<(String, String)> = Vec::new();
    for f in frames.iter().take(2000) {
        for s in &f.subjects {
            for g in &s.segments {
                let key = (s.name.clone(), g.name.clone());
                if !names.contains(&key) {
                    names.push(key);
                }
            }
        }
    }
    names
}

/// Time-aligned pairs from a recorded take: each VICON frame (at most one per
/// `min_interval_ns`) where `segment` (`SEGMENT` or `SUBJECT/SEGMENT`; `None`: the only
/// segment in the take) is not occluded, with the VIEW pose interpolated at its capture time
/// from tracked headset samples. Returns the pairs and the segment used.
pub fn pairs_from_take(
    reader: &TakeReader,
    segment: Option<&str>,
    min_interval_ns: i64,
) -> Result<(Vec<PosePair>, String), PairsError> {
    let take = reader.dir().root().display().to_string();
    let bad = |message: String| PairsError::Segment { take: take.clone(), message };
    let manifest = reader.manifest();
    let scale = match manifest.sources.iter().find(|s| s.kind == SourceKind::Vicon) {
        Some(s) if s.units == "mm" => 1e-3,
        Some(s) if s.units == "m" => 1.0,
        Some(s) => {
            return Err(bad(format!(
                "VICON source '{}' has units '{}', expected mm or m",
                s.name, s.units
            )));
        }
        None => 1e-3,
    };
    let frames = reader.vicon_frames()?;
    let names = segment_names(&frames);
    let listed = || names.iter().map(|(s, g)| format!("{s}/{g}")).collect::<Vec<_>>().join(", ");
    let (subject, seg) = match segment {
        Some(want) => {
            let found = names.iter().find(|(s, g)| {
                want == g || want.split_once('/').is_some_and(|(ws, wg)| ws == s && wg == g)
            });
            found.cloned().ok_or_else(|| {
                bad(format!("no segment '{want}' in the VICON frames (segments: {})", listed()))
            })?
        }
        None if names.len() == 1 => names[0].clone(),
        None if names.is_empty() => {
            return Err(bad("the VICON frames have no segments (the headset's rigid body \
                           must be a subject with a segment)"
                .into()));
        }
        None => {
            return Err(bad(format!(
                "several segments ({}); name the headset's rigid body with --segment",
                listed()
            )));
        }
    };
    let mut samples: Vec<HeadsetSample> = reader
        .headset_samples()?
        .into_iter()
        .filter(|s| {
            s.space == "view"
                && s.flags.position_valid
                && s.flags.orientation_valid
                && s.flags.position_tracked
                && s.flags.orientation_tracked
        })
        .collect();
    samples.sort_by_key(|s| s.est_capture_ns);
    let mut pairs = Vec::new();
    let mut last: Option<i64> = None;
    for f in &frames {
        if last.is_some_and(|t| f.est_capture_ns - t < min_interval_ns) {
            continue;
        }
        let Some(g) = f
            .subjects
            .iter()
            .filter(|s| s.name == subject)
            .flat_map(|s| s.segments.iter())
            .find(|g| g.name == seg && !g.occluded)
        else {
            continue;
        };
        let finite = g.translation.iter().chain(g.rotation_xyzw.iter()).all(|c| c.is_finite());
        let qn: f64 = g.rotation_xyzw.iter().map(|c| c * c).sum();
        if !finite || (qn - 1.0).abs() > 1e-3 {
            continue;
        }
        // 50 ms: more than four 90 Hz periods, so a tracking gap is never bridged.
        let Some(headset) = headset_pose_at(&samples, f.est_capture_ns, 50_000_000) else {
            continue;
        };
        let body = pose_of(g.rotation_xyzw, g.translation.map(|c| c * scale));
        pairs.push(PosePair { host_ns: f.est_capture_ns, headset, body });
        last = Some(f.est_capture_ns);
    }
    Ok((pairs, format!("{subject}/{seg}")))
}

/// Picks the headset's rigid body in a live frame: the segment named `want` (`SEGMENT` or
/// `SUBJECT/SEGMENT`), else the only segment, else the only one whose name contains
/// `headset` or `hmd` (any case).
fn live_segment<'a>(
    frame: &'a ViconFrame,
    want: Option<&str>,
) -> Option<&'a lingo_schemas::SegmentPose> {
    let all: Vec<(&str, &lingo_schemas::SegmentPose)> = frame
        .subjects
        .iter()
        .flat_map(|s| s.segments.iter().map(move |g| (s.name.as_str(), g)))
        .collect();
    if let Some(want) = want {
        return all
            .iter()
            .find(|(s, g)| {
                want == g.name
                    || want.split_once('/').is_some_and(|(ws, wg)| ws == *s && wg == g.name)
            })
            .map(|(_, g)| *g);
    }
    if all.len() == 1 {
        return Some(all[0].1);
    }
    let named: Vec<_> = all
        .iter()
        .filter(|(_, g)| {
            let n = g.name.to_ascii_lowercase();
            n.contains("headset") || n.contains("hmd")
        })
        .collect();
    (named.len() == 1).then(|| named[0].1)
}

/// Starts a thread that calibrates continuously from live aligned frames (VICON frames with
/// the headset pose at their capture time): the rigid body is `segment` (see
/// [`pairs_from_take`]; `None`: the only segment, or the one named like `headset`/`hmd`),
/// VICON lengths are multiplied by `vicon_to_m` (0.001 for mm), and `on_estimate` gets each
/// new estimate (the daemon records it as an event in the running take). The thread ends when
/// the frame channel closes.
pub fn spawn_live_calibration(
    mut frames: tokio::sync::broadcast::Receiver<std::sync::Arc<crate::live::LiveFrame>>,
    segment: Option<String>,
    vicon_to_m: f64,
    cfg: CalibratorConfig,
    mut on_estimate: impl FnMut(&CalibrationEstimate) + Send + 'static,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new().name("live-calibration".into()).spawn(move || {
        use tokio::sync::broadcast::error::RecvError;
        let mut cal = Calibrator::new(cfg);
        let mut last_error: Option<String> = None;
        loop {
            let live = match frames.blocking_recv() {
                Ok(f) => f,
                Err(RecvError::Lagged(_)) => continue,
                Err(RecvError::Closed) => return,
            };
            let (Some(h), Some(g)) = (&live.headset, live_segment(&live.frame, segment.as_deref()))
            else {
                continue;
            };
            let qn: f64 = g.rotation_xyzw.iter().map(|c| c * c).sum();
            if g.occluded || (qn - 1.0).abs() > 1e-3 || !g.translation.iter().all(|c| c.is_finite())
            {
                continue;
            }
            let headset = pose_of(h.orientation_xyzw, h.position);
            let body = pose_of(g.rotation_xyzw, g.translation.map(|c| c * vicon_to_m));
            let pair = PosePair { host_ns: live.frame.est_capture_ns, headset, body };
            match cal.push(pair) {
                Some(Ok(est)) => {
                    last_error = None;
                    on_estimate(&est);
                }
                Some(Err(e)) => {
                    let text = e.to_string();
                    if last_error.as_deref() != Some(text.as_str()) {
                        tracing::warn!("live calibration: {text}");
                        last_error = Some(text);
                    }
                }
                None => {}
            }
        }
    })
}
