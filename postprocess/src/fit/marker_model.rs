//! The fitting model: each marker is a point rigidly attached, in the rest pose, to its layout
//! vertex (vertex + a 3D offset, initially the layout offset along the rest normal) and
//! carried by that vertex's skinning weights. Forward kinematics of the 55 joints and the
//! analytic Jacobian of every marker with respect to the axis-angle pose of the body joints
//! (root + 21) and the root translation live here.
//!
//! Pose correctives are not applied (the fitter's inner loop skips them; the built-in body has
//! none, and for official SMPL-X files they move skin by a few millimetres at most).

use lingo_body::kinematics::axis_angle_to_matrix;
use lingo_body::{BodyModel, MarkerLayout, NUM_JOINTS};
use nalgebra::{Matrix3, Vector3};

use super::FitError;

/// Joints whose pose is fitted: the root and the 21 body joints (AMASS 0:66).
pub const FIT_JOINTS: usize = 22;
/// Parameters of one frame: root translation (3) then 22 axis-angle rotations.
pub const FRAME_PARAMS: usize = 3 + 3 * FIT_JOINTS;

/// `[v]×`, the cross-product matrix.
pub fn skew(v: Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Right Jacobian of the rotation exponential: `exp(θ + dθ) ≈ exp(θ) exp(Jr(θ) dθ)`.
pub fn right_jacobian(theta: Vector3<f64>) -> Matrix3<f64> {
    let t2 = theta.norm_squared();
    let k = skew(theta);
    if t2 < 1e-8 {
        return Matrix3::identity() - k * 0.5 + k * k * (1.0 / 6.0);
    }
    let t = t2.sqrt();
    Matrix3::identity() - k * ((1.0 - t.cos()) / t2) + k * k * ((t - t.sin()) / (t2 * t))
}

/// Each joint's shape directions, `[joint][beta]`.
pub type JointShape = Vec<Vec<Vector3<f64>>>;

/// Rest joints at zero betas and each joint's shape directions `[joint][beta]` for the first
/// `nb` betas (the change of the joint per unit of that beta).
pub fn joint_shape_dirs(
    body: &BodyModel,
    nb: usize,
) -> Result<(Vec<Vector3<f64>>, JointShape), FitError> {
    let j0 = body.shaped_joints(&[]).map_err(FitError::Body)?;
    let j_template: Vec<Vector3<f64>> = j0.iter().map(|&j| Vector3::from(j)).collect();
    let mut j_shape: Vec<Vec<Vector3<f64>>> = vec![Vec::new(); NUM_JOINTS];
    let mut unit = vec![0.0; nb];
    for b in 0..nb {
        unit.iter_mut().for_each(|x| *x = 0.0);
        unit[b] = 1.0;
        let jb = body.shaped_joints(&unit).map_err(FitError::Body)?;
        for j in 0..NUM_JOINTS {
            j_shape[j].push(Vector3::from(jb[j]) - j_template[j]);
        }
    }
    Ok((j_template, j_shape))
}

/// Everything about the body and layout that fitting needs, extracted once.
#[derive(Debug, Clone)]
pub struct MarkerModel {
    /// Parent of each joint.
    pub parents: [Option<usize>; NUM_JOINTS],
    /// Rest (template) position of each marker's vertex.
    pub vertex_rest: Vec<Vector3<f64>>,
    /// Shape directions of each marker vertex: `[marker][beta]` as 3-vectors.
    pub vertex_shape: Vec<Vec<Vector3<f64>>>,
    /// Unit rest normal at each marker vertex.
    pub normals: Vec<Vector3<f64>>,
    /// Layout skin-to-marker distance of each marker.
    pub layout_offset: Vec<f64>,
    /// Skinning weights of each marker vertex: (joint, weight).
    pub weights: Vec<Vec<(usize, f64)>>,
    /// Sum of the weights of each marker vertex.
    pub weight_sum: Vec<f64>,
    /// For each marker, the fitted joints (sorted) whose rotation moves it.
    pub chains: Vec<Vec<usize>>,
    /// Rest joints at zero betas.
    pub j_template: Vec<Vector3<f64>>,
    /// Joint shape directions `[joint][beta]`.
    pub j_shape: Vec<Vec<Vector3<f64>>>,
    /// Number of betas used in fitting.
    pub num_betas: usize,
    /// Marker names (for messages and reports).
    pub names: Vec<String>,
}

/// Shape-dependent rest quantities: rest joints and rest marker points.
#[derive(Debug, Clone)]
pub struct RestShape {
    /// Betas (length `num_betas`).
    pub betas: Vec<f64>,
    /// 3D marker offset from its vertex in the rest pose.
    pub offsets: Vec<Vector3<f64>>,
    /// Rest joints for `betas`.
    pub joints: Vec<Vector3<f64>>,
    /// Rest marker points: shaped vertex + offset.
    pub markers: Vec<Vector3<f64>>,
}

/// Posed state of one evaluation: world rotations and joint positions (without `trans`).
#[derive(Debug, Clone)]
pub struct Posed {
    /// Local rotation of each fitted joint.
    pub local: Vec<Matrix3<f64>>,
    /// World rotation of each joint.
    pub rot: Vec<Matrix3<f64>>,
    /// World position of each joint, without the root translation.
    pub pos: Vec<Vector3<f64>>,
    /// Root translation.
    pub trans: Vector3<f64>,
}

impl Posed {
    /// An empty state.
    pub fn new() -> Self {
        Posed {
            local: vec![Matrix3::identity(); FIT_JOINTS],
            rot: vec![Matrix3::identity(); NUM_JOINTS],
            pos: vec![Vector3::zeros(); NUM_JOINTS],
            trans: Vector3::zeros(),
        }
    }

    /// Posed joints in the world (55), with translation.
    pub fn joints(&self) -> Vec<[f64; 3]> {
        self.pos.iter().map(|p| (p + self.trans).into()).collect()
    }
}

impl MarkerModel {
    /// Extracts the fitting model for `layout` on `body`, using at most `num_betas` betas.
    pub fn new(
        body: &BodyModel,
        layout: &MarkerLayout,
        num_betas: usize,
    ) -> Result<Self, FitError> {
        // landmarks projected onto this body; vertex markers checked against it
        let layout = &layout.for_model(body).map_err(FitError::Body)?;
        if layout.markers.is_empty() {
            return Err(FitError::Layout {
                reason: format!("layout `{}` has no markers", layout.name),
            });
        }
        let nb = num_betas.min(body.num_betas());
        let nb_model = body.num_betas();
        let normals_all = lingo_body::mesh::vertex_normals(body.v_template(), body.faces());
        let sd = body.shapedirs();
        let mut vertex_rest = Vec::new();
        let mut vertex_shape = Vec::new();
        let mut normals = Vec::new();
        let mut weights = Vec::new();
        let mut weight_sum = Vec::new();
        let mut chains = Vec::new();
        for m in &layout.markers {
            let v = m.vertex().unwrap_or(0) as usize;
            vertex_rest.push(Vector3::from(body.v_template()[v]));
            let dirs = (0..nb)
                .map(|b| {
                    Vector3::from([0, 1, 2].map(|c| f64::from(sd[(v * 3 + c) * nb_model + b])))
                })
                .collect();
            vertex_shape.push(dirs);
            let n = Vector3::from(normals_all[v]);
            if n.norm() <= 0.5 || !n.norm().is_finite() {
                return Err(FitError::Layout {
                    reason: format!("marker `{}` sits on vertex {v}, which has no normal", m.name),
                });
            }
            normals.push(n);
            let w: Vec<(usize, f64)> = body.weights().of(v).filter(|&(_, w)| w != 0.0).collect();
            weight_sum.push(w.iter().map(|&(_, w)| w).sum());
            let mut chain = Vec::new();
            for &(j, _) in &w {
                let mut k = Some(j);
                while let Some(kk) = k {
                    if kk < FIT_JOINTS && !chain.contains(&kk) {
                        chain.push(kk);
                    }
                    k = body.parents()[kk];
                }
            }
            chain.sort_unstable();
            chains.push(chain);
            weights.push(w);
        }
        let (j_template, j_shape) = joint_shape_dirs(body, nb)?;
        Ok(MarkerModel {
            parents: *body.parents(),
            vertex_rest,
            vertex_shape,
            normals,
            layout_offset: layout.markers.iter().map(|m| m.offset).collect(),
            weights,
            weight_sum,
            chains,
            j_template,
            j_shape,
            num_betas: nb,
            names: layout.markers.iter().map(|m| m.name.clone()).collect(),
        })
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.vertex_rest.len()
    }

    /// Whether the model has no markers (never, once built).
    pub fn is_empty(&self) -> bool {
        self.vertex_rest.is_empty()
    }

    /// The layout's offsets: each marker its layout distance out along the rest normal.
    pub fn layout_offsets(&self) -> Vec<Vector3<f64>> {
        self.normals.iter().zip(&self.layout_offset).map(|(n, &d)| n * d).collect()
    }

    /// Rest joints and marker points for `betas` and `offsets`.
    pub fn rest_shape(&self, betas: &[f64], offsets: &[Vector3<f64>]) -> RestShape {
        let mut joints = self.j_template.clone();
        for (j, js) in joints.iter_mut().zip(&self.j_shape) {
            for (d, b) in js.iter().zip(betas) {
                *j += d * *b;
            }
        }
        let markers = (0..self.len())
            .map(|i| {
                let mut p = self.vertex_rest[i] + offsets[i];
                for (d, b) in self.vertex_shape[i].iter().zip(betas) {
                    p += d * *b;
                }
                p
            })
            .collect();
        RestShape { betas: betas.to_vec(), offsets: offsets.to_vec(), joints, markers }
    }

    /// Forward kinematics for `x` (translation then 22 axis-angles; other joints at rest).
    pub fn pose(&self, shape: &RestShape, x: &[f64], out: &mut Posed) {
        out.trans = Vector3::new(x[0], x[1], x[2]);
        for k in 0..FIT_JOINTS {
            out.local[k] = axis_angle_to_matrix([x[3 + 3 * k], x[4 + 3 * k], x[5 + 3 * k]]);
        }
        for j in 0..NUM_JOINTS {
            let r = if j < FIT_JOINTS { out.local[j] } else { Matrix3::identity() };
            match self.parents[j] {
                Some(p) => {
                    out.rot[j] = out.rot[p] * r;
                    out.pos[j] = out.pos[p] + out.rot[p] * (shape.joints[j] - shape.joints[p]);
                }
                None => {
                    out.rot[j] = r;
                    out.pos[j] = shape.joints[j];
                }
            }
        }
    }

    /// The posed position of marker `i`.
    pub fn marker(&self, shape: &RestShape, posed: &Posed, i: usize) -> Vector3<f64> {
        let m = shape.markers[i];
        let mut p = m * (1.0 - self.weight_sum[i]) + posed.trans;
        for &(j, w) in &self.weights[i] {
            p += (posed.rot[j] * (m - shape.joints[j]) + posed.pos[j]) * w;
        }
        p
    }

    /// The posed marker `i` and its 3x3 Jacobian blocks with respect to each joint of
    /// `chains[i]` (axis-angle components), written to `blocks` in chain order. `jr_rot[k]`
    /// is `rot[k] * Jr(θ_k)`. The translation block is the identity.
    pub fn marker_jacobian(
        &self,
        shape: &RestShape,
        posed: &Posed,
        jr_rot: &[Matrix3<f64>],
        i: usize,
        blocks: &mut Vec<Matrix3<f64>>,
    ) -> Vector3<f64> {
        let m = shape.markers[i];
        let chain = &self.chains[i];
        let mut s = [Vector3::zeros(); FIT_JOINTS];
        let mut p = m * (1.0 - self.weight_sum[i]) + posed.trans;
        for &(j, w) in &self.weights[i] {
            let q = posed.rot[j] * (m - shape.joints[j]) + posed.pos[j];
            p += q * w;
            let mut k = Some(j);
            while let Some(kk) = k {
                if kk < FIT_JOINTS {
                    s[kk] += (q - posed.pos[kk]) * w;
                }
                k = self.parents[kk];
            }
        }
        blocks.clear();
        for &k in chain {
            blocks.push(-skew(s[k]) * jr_rot[k]);
        }
        p
    }

    /// The Jacobian of posed marker `i` with respect to its rest offset (3x3).
    pub fn offset_jacobian(&self, posed: &Posed, i: usize) -> Matrix3<f64> {
        let mut a = Matrix3::identity() * (1.0 - self.weight_sum[i]);
        for &(j, w) in &self.weights[i] {
            a += posed.rot[j] * w;
        }
        a
    }
}

impl Default for Posed {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_pose() -> Vec<f64> {
        (0..FRAME_PARAMS).map(|i| 0.4 * ((i as f64) * 1.7).sin()).collect()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let body = BodyModel::builtin();
        let layout = MarkerLayout::builtin();
        let model = MarkerModel::new(body, layout, 10).unwrap();
        let betas: Vec<f64> = (0..model.num_betas).map(|b| 0.3 * (b as f64).cos()).collect();
        let shape = model.rest_shape(&betas, &model.layout_offsets());
        let x = test_pose();
        let mut posed = Posed::new();
        model.pose(&shape, &x, &mut posed);
        let jr_rot: Vec<Matrix3<f64>> = (0..FIT_JOINTS)
            .map(|k| {
                posed.rot[k]
                    * right_jacobian(Vector3::new(x[3 + 3 * k], x[4 + 3 * k], x[5 + 3 * k]))
            })
            .collect();
        let mut blocks = Vec::new();
        let h = 1e-6;
        let mut worst = 0.0f64;
        for i in 0..model.len() {
            let p = model.marker_jacobian(&shape, &posed, &jr_rot, i, &mut blocks);
            assert!((p - model.marker(&shape, &posed, i)).norm() < 1e-12);
            for col in 0..FRAME_PARAMS {
                let mut xp = x.clone();
                xp[col] += h;
                let mut xm = x.clone();
                xm[col] -= h;
                let mut pp = Posed::new();
                model.pose(&shape, &xp, &mut pp);
                let a = model.marker(&shape, &pp, i);
                model.pose(&shape, &xm, &mut pp);
                let b = model.marker(&shape, &pp, i);
                let numeric = (a - b) / (2.0 * h);
                let analytic = if col < 3 {
                    Vector3::from([0, 1, 2].map(|r| if r == col { 1.0 } else { 0.0 }))
                } else {
                    let k = (col - 3) / 3;
                    match model.chains[i].iter().position(|&c| c == k) {
                        Some(pos) => blocks[pos].column((col - 3) % 3).into(),
                        None => Vector3::zeros(),
                    }
                };
                worst = worst.max((numeric - analytic).norm());
            }
        }
        assert!(worst < 1e-6, "largest Jacobian error {worst}");
    }
}
