//! Fitting SMPL-X pose and translation to joint positions (the motion model's 28 joints, or
//! any subset of the 55), with the same Levenberg–Marquardt solver as the marker fit: each
//! joint is a "marker" carried rigidly by its parent joint, so the solver, its Jacobians,
//! pose prior, knee limits and smoothness term are reused unchanged.

use lingo_body::joints::JOINT_NAMES;
use lingo_body::{BodyModel, NUM_JOINTS};
use nalgebra::Vector3;

use super::marker_model::{
    FIT_JOINTS, FRAME_PARAMS, MarkerModel, Posed, RestShape, joint_shape_dirs,
};
use super::solver::{FrameProblem, FrameX, Scratch, Weights};
use super::{FitError, predict};

impl MarkerModel {
    /// A fitting model whose "markers" are the rest joints `joints` (SMPL-X indices) of
    /// `body`, each carried by its parent (the pelvis by itself), so that a posed marker is
    /// exactly the posed joint.
    pub fn for_joints(
        body: &BodyModel,
        joints: &[usize],
        num_betas: usize,
    ) -> Result<Self, FitError> {
        if joints.is_empty() || joints.iter().any(|&j| j >= NUM_JOINTS) {
            return Err(FitError::Layout {
                reason: format!("joint set {joints:?} is empty or names a joint past {NUM_JOINTS}"),
            });
        }
        let nb = num_betas.min(body.num_betas());
        let (j_template, j_shape) = joint_shape_dirs(body, nb)?;
        let parents = *body.parents();
        let carrier = |j: usize| parents[j].unwrap_or(j);
        let chains = joints
            .iter()
            .map(|&j| {
                let mut chain = Vec::new();
                let mut k = Some(carrier(j));
                while let Some(kk) = k {
                    if kk < FIT_JOINTS {
                        chain.push(kk);
                    }
                    k = parents[kk];
                }
                chain.sort_unstable();
                chain
            })
            .collect();
        Ok(MarkerModel {
            parents,
            vertex_rest: joints.iter().map(|&j| j_template[j]).collect(),
            vertex_shape: joints.iter().map(|&j| j_shape[j].clone()).collect(),
            normals: vec![Vector3::y(); joints.len()],
            layout_offset: vec![0.0; joints.len()],
            weights: joints.iter().map(|&j| vec![(carrier(j), 1.0)]).collect(),
            weight_sum: vec![1.0; joints.len()],
            chains,
            j_template,
            j_shape,
            num_betas: nb,
            names: joints.iter().map(|&j| JOINT_NAMES[j].to_string()).collect(),
        })
    }
}

/// Settings of the joint fit; distances in metres, angles in radians.
#[derive(Debug, Clone)]
pub struct JointFitConfig {
    /// Joint residual scale (a residual of this size costs one σ of a prior).
    pub joint_sigma_m: f64,
    /// Pose prior σ towards the rest pose (it settles the twists joints cannot show).
    pub pose_prior_rad: f64,
    /// Smoothness σ of joint angles about the constant-velocity prediction, per frame.
    pub smooth_rad: f64,
    /// Smoothness σ of the root translation, per frame.
    pub smooth_trans_m: f64,
    /// Iterations of a warm-started frame.
    pub max_iterations: u32,
    /// Iterations of the first frame.
    pub cold_iterations: u32,
}

impl Default for JointFitConfig {
    fn default() -> Self {
        JointFitConfig {
            joint_sigma_m: 0.005,
            pose_prior_rad: 1.5,
            smooth_rad: 0.5,
            smooth_trans_m: 0.2,
            max_iterations: 20,
            cold_iterations: 80,
        }
    }
}

/// Fits frame after frame of joint positions, each warm-started from the previous ones.
pub struct JointFitter {
    model: MarkerModel,
    shape: RestShape,
    cfg: JointFitConfig,
    scratch: Scratch,
    history: Vec<FrameX>,
}

impl JointFitter {
    /// A fitter of `joints` (SMPL-X indices, the order of the positions given to
    /// [`JointFitter::fit_frame`]) on `body` with fixed `betas`.
    pub fn new(
        body: &BodyModel,
        joints: &[usize],
        betas: &[f64],
        cfg: JointFitConfig,
    ) -> Result<Self, FitError> {
        let model = MarkerModel::for_joints(body, joints, betas.len())?;
        let betas: Vec<f64> = betas.iter().copied().take(model.num_betas).collect();
        let shape = model.rest_shape(&betas, &vec![Vector3::zeros(); model.len()]);
        Ok(JointFitter { model, shape, cfg, scratch: Scratch::new(), history: Vec::new() })
    }

    /// Fits the next frame: `positions` in the joint order given at construction (world,
    /// metres). Returns translation then the 22 axis-angles (AMASS 0:66 after the
    /// translation), and the mean distance of the fitted joints to `positions`.
    pub fn fit_frame(
        &mut self,
        frame: usize,
        positions: &[[f64; 3]],
    ) -> Result<(FrameX, f64), FitError> {
        if positions.len() != self.model.len() {
            return Err(FitError::MarkerCount {
                frame,
                found: positions.len(),
                expected: self.model.len(),
            });
        }
        if let Some(bad) = positions.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(FitError::Layout {
                reason: format!("frame {frame}: joint {} is not finite", self.model.names[bad]),
            });
        }
        let obs: Vec<Option<Vector3<f64>>> =
            positions.iter().map(|&p| Some(Vector3::from(p))).collect();
        let (mut x, target, iters) = match self.history.as_slice() {
            [] => (self.initial(positions), None, self.cfg.cold_iterations),
            [.., p2, p1] => {
                (predict(p1, Some(p2)), Some(predict(p1, Some(p2))), self.cfg.max_iterations)
            }
            [p1] => (*p1, Some(*p1), self.cfg.max_iterations),
        };
        let weights = Weights {
            marker_sigma: self.cfg.joint_sigma_m,
            robust: 1.0,
            pose_prior: self.cfg.pose_prior_rad,
            smooth_rad: target.map(|_| self.cfg.smooth_rad),
            smooth_trans: self.cfg.smooth_trans_m,
        };
        let problem = FrameProblem {
            model: &self.model,
            shape: &self.shape,
            obs: &obs,
            weights,
            target: target.as_ref(),
        };
        problem.solve(&mut x, iters, &mut self.scratch);
        self.history.push(x);
        if self.history.len() > 2 {
            self.history.remove(0);
        }
        Ok((x, self.mean_error(&x, positions)))
    }

    /// Mean distance of the posed joints at `x` to `positions`.
    fn mean_error(&self, x: &FrameX, positions: &[[f64; 3]]) -> f64 {
        let mut posed = Posed::new();
        self.model.pose(&self.shape, x, &mut posed);
        let sum: f64 = (0..self.model.len())
            .map(|i| {
                (self.model.marker(&self.shape, &posed, i) - Vector3::from(positions[i])).norm()
            })
            .sum();
        sum / self.model.len() as f64
    }

    /// A cold start: the root turned about Y to the heading of the hips and the pelvis put
    /// on the observed one (the root rotation does not move the pelvis joint).
    fn initial(&self, positions: &[[f64; 3]]) -> FrameX {
        let mut x = [0.0; FRAME_PARAMS];
        let idx = |j: usize| self.model.names.iter().position(|n| n == JOINT_NAMES[j]);
        let (Some(p), Some(l), Some(r)) = (idx(0), idx(1), idx(2)) else { return x };
        let rest = &self.shape.joints;
        // the angle about +Y of a horizontal direction, so that R_y(a) adds `a` to it
        let angle = |dx: f64, dz: f64| (-dz).atan2(dx);
        let yaw = angle(positions[l][0] - positions[r][0], positions[l][2] - positions[r][2])
            - angle(rest[1].x - rest[2].x, rest[1].z - rest[2].z);
        x[4] = yaw;
        for k in 0..3 {
            x[k] = positions[p][k] - rest[0][k];
        }
        x
    }
}
