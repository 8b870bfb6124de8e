//! Per-actor calibration, after MoSh++: on a set of frames, alternate (a) fitting each
//! frame's pose with the current shape and offsets and (b) fitting the betas and every
//! marker's 3D offset jointly with those poses held. With the rotations held, the posed
//! markers are linear in betas and offsets, so step (b) is one weighted linear least-squares
//! solve (Geman–McClure IRLS, a few rounds), with priors on the betas and on how far each
//! marker moves from its layout place (tight along the normal, loose along the skin).

use nalgebra::{Matrix3, SVD, Vector3};

use super::marker_model::{MarkerModel, Posed, RestShape};
use super::solver::{FrameProblem, FrameX, Scratch, Weights, cholesky_solve, wrap_root};
use super::{FitConfig, FitError};

/// Joints whose markers define the torso for the rigid initial guess.
const TORSO_JOINTS: [usize; 4] = [0, 3, 6, 9];

/// Picks up to `count` calibration frames spread over the sequence, among frames where at
/// least `min_fraction` of the markers are visible (or, failing that, the best-seen frames).
pub fn pick_frames(
    frames: &[Vec<Option<Vector3<f64>>>],
    count: usize,
    min_fraction: f64,
) -> Vec<usize> {
    let nm = frames.first().map_or(0, Vec::len).max(1);
    let visible = |f: &Vec<Option<Vector3<f64>>>| f.iter().filter(|o| o.is_some()).count();
    let good: Vec<usize> = (0..frames.len())
        .filter(|&i| visible(&frames[i]) as f64 >= min_fraction * nm as f64)
        .collect();
    let pool = if good.len() >= count.min(frames.len()) {
        good
    } else {
        let mut all: Vec<usize> = (0..frames.len()).collect();
        all.sort_by_key(|&i| std::cmp::Reverse(visible(&frames[i])));
        let mut best: Vec<usize> = all.into_iter().take(count.max(1) * 4).collect();
        best.sort_unstable();
        best
    };
    if pool.len() <= count {
        return pool;
    }
    (0..count).map(|k| pool[(k * (pool.len() - 1)) / (count - 1).max(1)]).collect()
}

/// A rigid initial guess of translation and root rotation: Kabsch on the torso markers (all
/// markers when fewer than four torso markers are seen). Other joints at rest.
pub fn rigid_guess(model: &MarkerModel, shape: &RestShape, obs: &[Option<Vector3<f64>>]) -> FrameX {
    let torso = |i: usize| {
        model.weights[i]
            .iter()
            .filter(|(j, _)| TORSO_JOINTS.contains(j))
            .map(|(_, w)| w)
            .sum::<f64>()
            >= 0.5
    };
    let mut pairs: Vec<(Vector3<f64>, Vector3<f64>)> = (0..model.len())
        .filter(|&i| torso(i))
        .filter_map(|i| obs[i].map(|o| (shape.markers[i], o)))
        .collect();
    if pairs.len() < 4 {
        pairs = (0..model.len()).filter_map(|i| obs[i].map(|o| (shape.markers[i], o))).collect();
    }
    let mut x = [0.0; super::marker_model::FRAME_PARAMS];
    if pairs.is_empty() {
        return x;
    }
    let n = pairs.len() as f64;
    let ma = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let oa = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let mut r = Matrix3::identity();
    if pairs.len() >= 3 {
        let mut cov = Matrix3::zeros();
        for (m, o) in &pairs {
            cov += (m - ma) * (o - oa).transpose();
        }
        let svd = SVD::new(cov, true, true);
        if let (Some(u), Some(vt)) = (svd.u, svd.v_t) {
            let v = vt.transpose();
            let d = (v * u.transpose()).determinant().signum();
            r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
        }
    }
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    let aa = rot.scaled_axis();
    let j0 = shape.joints[0];
    let t = oa - r * ma + r * j0 - j0;
    x[0] = t.x;
    x[1] = t.y;
    x[2] = t.z;
    x[3] = aa.x;
    x[4] = aa.y;
    x[5] = aa.z;
    wrap_root(&mut x);
    x
}

/// Fits one frame from a rigid guess: first with a tight pose prior (to get the gross pose
/// without folding joints), then with the configured prior. Returns the parameters, the
/// iterations and the final cost.
pub fn cold_fit(
    model: &MarkerModel,
    shape: &RestShape,
    obs: &[Option<Vector3<f64>>],
    cfg: &FitConfig,
    s: &mut Scratch,
) -> (FrameX, u32, f64) {
    let mut x = rigid_guess(model, shape, obs);
    let mut w = Weights::single(cfg);
    // plain least squares first: the robust loss would ignore everything far from the guess
    w.robust = 1.0;
    w.pose_prior = cfg.pose_prior_rad.min(0.3);
    let p = FrameProblem { model, shape, obs, weights: w, target: None };
    let (i1, _) = p.solve(&mut x, cfg.cold_iterations / 2, s);
    let p = FrameProblem { model, shape, obs, weights: Weights::single(cfg), target: None };
    let (i2, c) = p.solve(&mut x, cfg.cold_iterations, s);
    (x, i1 + i2, c)
}

/// What calibration produced, before it becomes an [`super::ActorFit`].
pub struct Calibration {
    /// Betas and offsets.
    pub shape: RestShape,
    /// The calibration frames (indices into the input).
    pub frames: Vec<usize>,
    /// Marker RMS over the calibration frames, metres.
    pub rms: f64,
}

/// Calibrates shape and offsets on `frames` (already converted to vectors).
pub fn calibrate(
    model: &MarkerModel,
    frames: &[Vec<Option<Vector3<f64>>>],
    cfg: &FitConfig,
) -> Result<Calibration, FitError> {
    let picked = pick_frames(frames, cfg.calibration_frames.max(1), 0.9);
    let picked: Vec<usize> = picked
        .into_iter()
        .filter(|&i| frames[i].iter().filter(|o| o.is_some()).count() >= cfg.min_visible)
        .collect();
    if picked.is_empty() {
        return Err(FitError::NoCalibrationFrames {
            frames: frames.len(),
            min_visible: cfg.min_visible,
        });
    }
    let nb = model.num_betas;
    let d0 = model.layout_offsets();
    let mut shape = model.rest_shape(&vec![0.0; nb], &d0);
    let mut s = Scratch::new();
    let mut poses: Vec<FrameX> = Vec::with_capacity(picked.len());
    for &f in &picked {
        poses.push(cold_fit(model, &shape, &frames[f], cfg, &mut s).0);
    }
    for _round in 0..cfg.calibration_rounds {
        shape = shape_step(model, &shape, &d0, &picked, frames, &poses, cfg);
        for (k, &f) in picked.iter().enumerate() {
            let p = FrameProblem {
                model,
                shape: &shape,
                obs: &frames[f],
                weights: Weights::single(cfg),
                target: None,
            };
            let mut x = poses[k];
            p.solve(&mut x, cfg.cold_iterations, &mut s);
            // a frame that started badly may do better from scratch with the new shape
            let (xc, _, cc) = cold_fit(model, &shape, &frames[f], cfg, &mut s);
            if cc < p.cost(&x, &mut s) {
                x = xc;
            }
            poses[k] = x;
        }
    }
    let mut sq = 0.0;
    let mut n = 0usize;
    let mut posed = Posed::new();
    for (k, &f) in picked.iter().enumerate() {
        model.pose(&shape, &poses[k], &mut posed);
        for (i, o) in frames[f].iter().enumerate() {
            if let Some(o) = o {
                sq += (model.marker(&shape, &posed, i) - o).norm_squared();
                n += 1;
            }
        }
    }
    let rms = if n > 0 { (sq / n as f64).sqrt() } else { 0.0 };
    Ok(Calibration { shape, frames: picked, rms })
}

/// One shape step: betas and offsets by IRLS weighted linear least squares, poses held.
fn shape_step(
    model: &MarkerModel,
    shape: &RestShape,
    d0: &[Vector3<f64>],
    picked: &[usize],
    frames: &[Vec<Option<Vector3<f64>>>],
    poses: &[FrameX],
    cfg: &FitConfig,
) -> RestShape {
    let nb = model.num_betas;
    let nm = model.len();
    let np = nb + 3 * nm;
    let mut posed: Vec<Posed> = Vec::with_capacity(picked.len());
    for x in poses {
        let mut p = Posed::new();
        model.pose(shape, x, &mut p);
        posed.push(p);
    }
    // Linear model: marker(β, d) = base + Jβ β + Jd d, exact with rotations held. Columns of
    // Jβ from unit betas (the model is affine in β), base from zero betas and zero offsets.
    let zero_d = vec![Vector3::zeros(); nm];
    let base_shape = model.rest_shape(&vec![0.0; nb], &zero_d);
    let unit_shapes: Vec<RestShape> = (0..nb)
        .map(|b| {
            let mut u = vec![0.0; nb];
            u[b] = 1.0;
            model.rest_shape(&u, &zero_d)
        })
        .collect();
    let mut cur = shape.clone();
    let inv = 1.0 / (cfg.marker_sigma_m * cfg.marker_sigma_m);
    for _irls in 0..3 {
        let mut h = vec![0.0; np * np];
        let mut g = vec![0.0; np];
        for (k, &f) in picked.iter().enumerate() {
            let pz = reposed(model, &base_shape, poses[k]);
            let pb: Vec<Posed> = unit_shapes.iter().map(|u| reposed(model, u, poses[k])).collect();
            for (i, o) in frames[f].iter().enumerate() {
                let Some(o) = o else { continue };
                let base = model.marker(&base_shape, &pz, i);
                let jb: Vec<Vector3<f64>> = unit_shapes
                    .iter()
                    .zip(&pb)
                    .map(|(u, p)| model.marker(u, p, i) - base)
                    .collect();
                let jd = model.offset_jacobian(&posed[k], i);
                // residual at the current estimate
                let mut pred = base + jd * cur.offsets[i];
                for (j, b) in jb.iter().zip(&cur.betas) {
                    pred += j * *b;
                }
                let e2 = (pred - o).norm_squared();
                let c2 = cfg.robust_scale_m * cfg.robust_scale_m;
                let w = (c2 / (c2 + e2)).powi(2) * inv;
                // normal equations of w |base + Jβ β + Jd d - o|^2 in absolute unknowns
                let r0 = base - o;
                let cols = |c: usize| -> Vector3<f64> {
                    if c < nb { jb[c] } else { jd.column(c - nb - 3 * i).into() }
                };
                let idx: Vec<usize> = (0..nb).chain(nb + 3 * i..nb + 3 * i + 3).collect();
                for (a, &ca) in idx.iter().enumerate() {
                    let va = cols(ca);
                    g[ca] += w * va.dot(&r0);
                    for &cb in &idx[a..] {
                        let v = w * va.dot(&cols(cb));
                        h[ca * np + cb] += v;
                        if ca != cb {
                            h[cb * np + ca] += v;
                        }
                    }
                }
            }
        }
        // priors: betas towards 0, offsets towards the layout (tight normal, loose tangent)
        let ib = 1.0 / (cfg.beta_prior * cfg.beta_prior);
        for b in 0..nb {
            h[b * np + b] += ib;
        }
        let inn = 1.0 / (cfg.offset_normal_m * cfg.offset_normal_m);
        let it = 1.0 / (cfg.offset_tangent_m * cfg.offset_tangent_m);
        for i in 0..nm {
            let n = model.normals[i];
            let p = n * n.transpose() * inn + (Matrix3::identity() - n * n.transpose()) * it;
            let pd0 = p * d0[i];
            for r in 0..3 {
                for c in 0..3 {
                    h[(nb + 3 * i + r) * np + nb + 3 * i + c] += p[(r, c)];
                }
                g[nb + 3 * i + r] -= pd0[r];
            }
        }
        let mut sol: Vec<f64> = g.iter().map(|v| -v).collect();
        for k in 0..np {
            h[k * np + k] += 1e-12;
        }
        if !cholesky_solve(&mut h, &mut sol, np) {
            break;
        }
        let betas = sol[..nb].to_vec();
        let offsets = (0..nm)
            .map(|i| Vector3::new(sol[nb + 3 * i], sol[nb + 3 * i + 1], sol[nb + 3 * i + 2]))
            .collect::<Vec<_>>();
        cur = model.rest_shape(&betas, &offsets);
    }
    cur
}

/// Forward kinematics of `x` on `shape`.
fn reposed(model: &MarkerModel, shape: &RestShape, x: FrameX) -> Posed {
    let mut p = Posed::new();
    model.pose(shape, &x, &mut p);
    p
}
