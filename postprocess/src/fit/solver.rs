//! Per-frame Levenberg–Marquardt on translation and the 22 body-joint axis-angles, with the
//! analytic Jacobians of [`MarkerModel`], a Geman–McClure robust loss (IRLS), a pose prior,
//! soft joint limits and a temporal smoothness term towards a constant-velocity prediction.

use nalgebra::{Matrix3, Vector3};

use super::FitConfig;
use super::marker_model::{
    FIT_JOINTS, FRAME_PARAMS, MarkerModel, Posed, RestShape, right_jacobian,
};

/// Frame parameters: translation then 22 axis-angles.
pub type FrameX = [f64; FRAME_PARAMS];

/// Soft joint limits on axis-angle components: (joint, component, low, high), radians.
/// Knees (4, 5) bend one way about x and barely turn about y and z.
pub const JOINT_LIMITS: [(usize, usize, f64, f64); 6] = [
    (4, 0, -0.15, 2.8),
    (5, 0, -0.15, 2.8),
    (4, 1, -0.5, 0.5),
    (5, 1, -0.5, 0.5),
    (4, 2, -0.4, 0.4),
    (5, 2, -0.4, 0.4),
];

/// Width of the soft joint-limit wall, radians.
const LIMIT_SIGMA: f64 = 0.02;

/// Weighting of the terms of one frame's cost.
#[derive(Debug, Clone, Copy)]
pub struct Weights {
    /// Marker residual scale, metres (a residual of this size costs 1).
    pub marker_sigma: f64,
    /// Geman–McClure scale, metres.
    pub robust: f64,
    /// Pose prior σ of body joints, radians.
    pub pose_prior: f64,
    /// Smoothness σ of body joints, radians (None: no smoothness term).
    pub smooth_rad: Option<f64>,
    /// Smoothness σ of translation, metres.
    pub smooth_trans: f64,
}

impl Weights {
    /// The tracking weights of `cfg`.
    pub fn tracking(cfg: &FitConfig) -> Self {
        Weights {
            marker_sigma: cfg.marker_sigma_m,
            robust: cfg.robust_scale_m,
            pose_prior: cfg.pose_prior_rad,
            smooth_rad: Some(cfg.smooth_rad),
            smooth_trans: cfg.smooth_trans_m,
        }
    }
    /// Weights for a frame fitted on its own (no smoothness).
    pub fn single(cfg: &FitConfig) -> Self {
        Weights { smooth_rad: None, ..Self::tracking(cfg) }
    }
}

/// Scratch space of the solver, reused across frames.
#[derive(Debug, Clone)]
pub struct Scratch {
    posed: Posed,
    jr_rot: Vec<Matrix3<f64>>,
    blocks: Vec<Matrix3<f64>>,
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    d: Vec<f64>,
}

impl Scratch {
    /// Fresh scratch space.
    pub fn new() -> Self {
        Scratch {
            posed: Posed::new(),
            jr_rot: vec![Matrix3::identity(); FIT_JOINTS],
            blocks: Vec::with_capacity(FIT_JOINTS),
            h: vec![0.0; FRAME_PARAMS * FRAME_PARAMS],
            g: vec![0.0; FRAME_PARAMS],
            a: vec![0.0; FRAME_PARAMS * FRAME_PARAMS],
            d: vec![0.0; FRAME_PARAMS],
        }
    }
    /// The posed state of the last evaluation.
    pub fn posed(&self) -> &Posed {
        &self.posed
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Self::new()
    }
}

/// One frame's fitting problem.
pub struct FrameProblem<'a> {
    /// The model.
    pub model: &'a MarkerModel,
    /// Shape and offsets.
    pub shape: &'a RestShape,
    /// Observed markers (None: not seen).
    pub obs: &'a [Option<Vector3<f64>>],
    /// Term weights.
    pub weights: Weights,
    /// Smoothness target (the prediction), used when `weights.smooth_rad` is set.
    pub target: Option<&'a FrameX>,
}

/// Geman–McClure: cost of a squared residual and its IRLS weight.
#[inline]
fn geman_mcclure(r2: f64, c: f64) -> (f64, f64) {
    let c2 = c * c;
    let d = c2 + r2;
    (r2 * c2 / d, (c2 / d) * (c2 / d))
}

impl FrameProblem<'_> {
    /// Total cost at `x` (markers with the robust loss, plus priors).
    pub fn cost(&self, x: &FrameX, s: &mut Scratch) -> f64 {
        self.model.pose(self.shape, x, &mut s.posed);
        let inv = 1.0 / (self.weights.marker_sigma * self.weights.marker_sigma);
        let mut c = 0.0;
        for (i, o) in self.obs.iter().enumerate() {
            if let Some(o) = o {
                let e = self.model.marker(self.shape, &s.posed, i) - o;
                c += geman_mcclure(e.norm_squared(), self.weights.robust).0 * inv;
            }
        }
        c + self.prior_cost(x)
    }

    fn prior_cost(&self, x: &FrameX) -> f64 {
        let w = &self.weights;
        let mut c = 0.0;
        let ip = 1.0 / (w.pose_prior * w.pose_prior);
        for v in &x[6..] {
            c += v * v * ip;
        }
        if let (Some(sr), Some(t)) = (w.smooth_rad, self.target) {
            let is = 1.0 / (sr * sr);
            for k in 6..FRAME_PARAMS {
                c += (x[k] - t[k]).powi(2) * is;
            }
            let it = 1.0 / (w.smooth_trans * w.smooth_trans);
            for k in 0..3 {
                c += (x[k] - t[k]).powi(2) * it;
            }
        }
        for &(j, comp, lo, hi) in &JOINT_LIMITS {
            let v = x[3 + 3 * j + comp];
            let r = if v < lo {
                v - lo
            } else if v > hi {
                v - hi
            } else {
                0.0
            };
            c += (r / LIMIT_SIGMA).powi(2);
        }
        c
    }

    /// Fills the Gauss–Newton normal equations `h` (row-major) and gradient `g` at `x`.
    fn normal_equations(&self, x: &FrameX, s: &mut Scratch) {
        let n = FRAME_PARAMS;
        let Scratch { posed, jr_rot, blocks, h, g, .. } = s;
        self.model.pose(self.shape, x, posed);
        for k in 0..FIT_JOINTS {
            let th = Vector3::new(x[3 + 3 * k], x[4 + 3 * k], x[5 + 3 * k]);
            jr_rot[k] = posed.rot[k] * right_jacobian(th);
        }
        h.iter_mut().for_each(|v| *v = 0.0);
        g.iter_mut().for_each(|v| *v = 0.0);
        let inv = 1.0 / (self.weights.marker_sigma * self.weights.marker_sigma);
        for (i, o) in self.obs.iter().enumerate() {
            let Some(o) = o else { continue };
            let p = self.model.marker_jacobian(self.shape, posed, jr_rot, i, blocks);
            let e = p - o;
            let w = geman_mcclure(e.norm_squared(), self.weights.robust).1 * inv;
            let chain = &self.model.chains[i];
            // translation block is the identity
            let nb = chain.len();
            for a in 0..=nb {
                let (ca, ja) = if a == 0 {
                    (0, Matrix3::identity())
                } else {
                    (3 + 3 * chain[a - 1], blocks[a - 1])
                };
                let ga = ja.transpose() * e * w;
                for r in 0..3 {
                    g[ca + r] += ga[r];
                }
                for b in a..=nb {
                    let (cb, jb) = if b == 0 {
                        (0, Matrix3::identity())
                    } else {
                        (3 + 3 * chain[b - 1], blocks[b - 1])
                    };
                    let hab = ja.transpose() * jb * w;
                    for r in 0..3 {
                        for c in 0..3 {
                            h[(ca + r) * n + cb + c] += hab[(r, c)];
                        }
                    }
                }
            }
        }
        // chain is sorted and translation comes first, so blocks filled the upper triangle
        // (ca <= cb); mirror it
        for r in 0..n {
            for c in 0..r {
                h[r * n + c] = h[c * n + r];
            }
        }
        let w = &self.weights;
        let ip = 1.0 / (w.pose_prior * w.pose_prior);
        for k in 6..n {
            h[k * n + k] += ip;
            g[k] += x[k] * ip;
        }
        if let (Some(sr), Some(t)) = (w.smooth_rad, self.target) {
            let is = 1.0 / (sr * sr);
            for k in 6..n {
                h[k * n + k] += is;
                g[k] += (x[k] - t[k]) * is;
            }
            let it = 1.0 / (w.smooth_trans * w.smooth_trans);
            for k in 0..3 {
                h[k * n + k] += it;
                g[k] += (x[k] - t[k]) * it;
            }
        }
        let il = 1.0 / (LIMIT_SIGMA * LIMIT_SIGMA);
        for &(j, comp, lo, hi) in &JOINT_LIMITS {
            let k = 3 + 3 * j + comp;
            let v = x[k];
            let r = if v < lo {
                v - lo
            } else if v > hi {
                v - hi
            } else {
                0.0
            };
            if r != 0.0 {
                h[k * n + k] += il;
                g[k] += r * il;
            }
        }
    }

    /// Levenberg–Marquardt from `x` for at most `max_iter` iterations; returns the
    /// iterations used and the final cost.
    pub fn solve(&self, x: &mut FrameX, max_iter: u32, s: &mut Scratch) -> (u32, f64) {
        let n = FRAME_PARAMS;
        let mut cost = self.cost(x, s);
        let mut mu = 1e-3;
        let mut iters = 0;
        let mut trial = *x;
        while iters < max_iter {
            iters += 1;
            self.normal_equations(x, s);
            let mut accepted = false;
            let mut step_max = 0.0f64;
            let mut new_cost = cost;
            for _ in 0..8 {
                s.a.copy_from_slice(&s.h);
                for k in 0..n {
                    s.a[k * n + k] += mu * s.h[k * n + k] + 1e-9;
                }
                for k in 0..n {
                    s.d[k] = -s.g[k];
                }
                if !cholesky_solve(&mut s.a, &mut s.d, n) {
                    mu *= 10.0;
                    continue;
                }
                step_max = s.d.iter().fold(0.0, |m, v| m.max(v.abs()));
                for k in 0..n {
                    trial[k] = x[k] + s.d[k];
                }
                new_cost = self.cost(&trial, s);
                if new_cost.is_finite() && new_cost <= cost {
                    accepted = true;
                    break;
                }
                mu *= 4.0;
            }
            if !accepted {
                break;
            }
            let gain = cost - new_cost;
            *x = trial;
            cost = new_cost;
            mu = (mu / 3.0).max(1e-8);
            if step_max < 1e-6 || gain < 1e-9 * (1.0 + cost) {
                break;
            }
        }
        wrap_root(x);
        (iters, cost)
    }
}

/// Keeps the root rotation angle at most π (the same rotation, the shorter way round).
pub fn wrap_root(x: &mut FrameX) {
    let r = Vector3::new(x[3], x[4], x[5]);
    let t = r.norm();
    if t > std::f64::consts::PI {
        let r2 = r * (1.0 - 2.0 * std::f64::consts::PI / t);
        x[3] = r2.x;
        x[4] = r2.y;
        x[5] = r2.z;
    }
}

/// Solves `a x = b` in place (`a` is n x n symmetric positive definite, row-major; its lower
/// triangle is overwritten by the Cholesky factor, `b` by the solution). False if `a` is not
/// positive definite.
pub fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
    }
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= a[i * n + k] * b[k];
        }
        b[i] = v / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= a[k * n + i] * b[k];
        }
        b[i] = v / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // A = L L^T with L = [[2,0,0],[1,3,0],[-1,2,1]]; x = [1,-2,3]
        let l = [[2.0, 0.0, 0.0], [1.0, 3.0, 0.0], [-1.0, 2.0, 1.0]];
        let mut a = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                a[i * 3 + j] = (0..3).map(|k| l[i][k] * l[j][k]).sum();
            }
        }
        let x = [1.0, -2.0, 3.0];
        let mut b: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[i * 3 + j] * x[j]).sum()).collect();
        assert!(cholesky_solve(&mut a, &mut b, 3));
        for k in 0..3 {
            assert!((b[k] - x[k]).abs() < 1e-12);
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut bad, &mut [0.0, 0.0], 2));
    }

    #[test]
    fn right_jacobian_matches_finite_differences() {
        use lingo_body::kinematics::axis_angle_to_matrix;
        let th = Vector3::new(0.7, -1.1, 0.4);
        let jr = right_jacobian(th);
        let r0 = axis_angle_to_matrix(th.into());
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = 1e-6;
            let r1 = axis_angle_to_matrix((th + d).into());
            // r0^T r1 ≈ exp([jr d]) ≈ I + [jr d]×
            let m = r0.transpose() * r1;
            let w =
                Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)])
                    * 0.5
                    / 1e-6;
            let col = jr.column(c);
            assert!((w - col).norm() < 1e-5, "column {c}: {w} vs {col}");
        }
    }
}
