//! Shape blend shapes, pose correctives and linear blend skinning, with a reusable workspace
//! so that posing one frame after another does not allocate.

use nalgebra::Matrix3;

use crate::error::Result;
use crate::joints::NUM_JOINTS;
use crate::kinematics::{RigidTransform, axis_angle_to_matrix, compose};
use crate::model::{BodyModel, POSE_FEATURES};

/// Parameters of one frame: shape, AMASS pose (165) and root translation.
#[derive(Debug, Clone, Copy)]
pub struct BodyParams<'a> {
    /// Shape coefficients; may be shorter than the model's count (missing ones are zero).
    pub betas: &'a [f64],
    /// 55 x 3 axis-angle in AMASS order (root 0:3, body 3:66, jaw 66:69, eyes 69:75, hands 75:165).
    pub pose: &'a [f64],
    /// Root translation, metres.
    pub trans: [f64; 3],
}

/// Posed output of [`BodyModel::skin`].
#[derive(Debug, Clone, PartialEq)]
pub struct PosedBody {
    /// 55 posed joints.
    pub joints: Vec<[f64; 3]>,
    /// Posed vertices.
    pub vertices: Vec<[f64; 3]>,
}

/// Scratch space and outputs of posing; make one per model with [`BodyModel::workspace`].
#[derive(Debug, Clone)]
pub struct SkinWorkspace {
    model_id: u64,
    betas: Vec<f64>,
    shaped_valid: bool,
    v_shaped: Vec<[f64; 3]>,
    rest_joints: Vec<[f64; 3]>,
    feature: Vec<f64>,
    rots: Vec<Matrix3<f64>>,
    skinning: Vec<RigidTransform>,
    world: Vec<RigidTransform>,
    delta: Vec<[f64; 12]>,
    joints: Vec<[f64; 3]>,
    vertices: Vec<[f64; 3]>,
    /// Scratch for partial skinning (marker placement).
    pub(crate) subset: Vec<[f64; 3]>,
}

impl SkinWorkspace {
    /// Posed joints (55) of the last call.
    pub fn joints(&self) -> &[[f64; 3]] {
        &self.joints
    }
    /// Posed vertices of the last [`BodyModel::skin_into`] call.
    pub fn vertices(&self) -> &[[f64; 3]] {
        &self.vertices
    }
    /// World transforms `G_j` of the last call (translation not including `trans`).
    pub fn joint_transforms(&self) -> &[RigidTransform] {
        &self.world
    }
    /// Rest joints for the last betas.
    pub fn rest_joints(&self) -> &[[f64; 3]] {
        &self.rest_joints
    }
}

impl BodyModel {
    /// A workspace sized for this model.
    pub fn workspace(&self) -> SkinWorkspace {
        let nv = self.v_template.len();
        SkinWorkspace {
            model_id: self.id,
            betas: Vec::with_capacity(self.num_betas),
            shaped_valid: false,
            v_shaped: vec![[0.0; 3]; nv],
            rest_joints: vec![[0.0; 3]; NUM_JOINTS],
            feature: vec![0.0; POSE_FEATURES],
            rots: vec![Matrix3::identity(); NUM_JOINTS],
            skinning: vec![RigidTransform::identity(); NUM_JOINTS],
            world: vec![RigidTransform::identity(); NUM_JOINTS],
            delta: vec![[0.0; 12]; NUM_JOINTS],
            joints: vec![[0.0; 3]; NUM_JOINTS],
            vertices: vec![[0.0; 3]; nv],
            subset: Vec::new(),
        }
    }

    /// Brings the shaped template and rest joints of `ws` up to date with `betas`
    /// (skipped when the betas and model are the same as last time).
    fn update_shape(&self, betas: &[f64], ws: &mut SkinWorkspace) -> Result<()> {
        self.check_betas(betas)?;
        if ws.model_id != self.id || ws.v_shaped.len() != self.v_template.len() {
            *ws = self.workspace();
        }
        if ws.shaped_valid && ws.betas == betas {
            return Ok(());
        }
        let nb = self.num_betas;
        let active: usize = betas.len();
        for (v, out) in ws.v_shaped.iter_mut().enumerate() {
            let t = self.v_template[v];
            for c in 0..3 {
                let sd = &self.shapedirs[(v * 3 + c) * nb..(v * 3 + c) * nb + active];
                let mut acc = 0.0;
                for (s, b) in sd.iter().zip(betas) {
                    acc += f64::from(*s) * b;
                }
                out[c] = t[c] + acc;
            }
        }
        for j in 0..NUM_JOINTS {
            for c in 0..3 {
                let js = &self.j_shapedirs[(j * 3 + c) * nb..(j * 3 + c) * nb + active];
                ws.rest_joints[j][c] =
                    self.j_template[j][c] + js.iter().zip(betas).map(|(a, b)| a * b).sum::<f64>();
            }
        }
        ws.betas.clear();
        ws.betas.extend_from_slice(betas);
        ws.shaped_valid = true;
        Ok(())
    }

    /// Forward kinematics only: fills `ws.joints()` and `ws.joint_transforms()`.
    pub fn pose_joints_into(&self, params: &BodyParams<'_>, ws: &mut SkinWorkspace) -> Result<()> {
        Self::check_pose(params.pose)?;
        self.update_shape(params.betas, ws)?;
        for j in 0..NUM_JOINTS {
            let p = &params.pose[3 * j..3 * j + 3];
            ws.rots[j] = axis_angle_to_matrix([p[0], p[1], p[2]]);
        }
        compose(&self.parents, &ws.rest_joints, &ws.rots, &mut ws.skinning, &mut ws.world);
        let t = params.trans;
        for j in 0..NUM_JOINTS {
            let g = ws.world[j].trans;
            ws.joints[j] = [g.x + t[0], g.y + t[1], g.z + t[2]];
            let a = &ws.skinning[j];
            let r = a.rot;
            ws.delta[j] = [
                r[(0, 0)] - 1.0,
                r[(0, 1)],
                r[(0, 2)],
                r[(1, 0)],
                r[(1, 1)] - 1.0,
                r[(1, 2)],
                r[(2, 0)],
                r[(2, 1)],
                r[(2, 2)] - 1.0,
                a.trans.x,
                a.trans.y,
                a.trans.z,
            ];
        }
        Ok(())
    }

    /// Poses the full mesh: fills `ws.joints()` and `ws.vertices()` without allocating
    /// (after the first call with a given workspace).
    pub fn skin_into(&self, params: &BodyParams<'_>, ws: &mut SkinWorkspace) -> Result<()> {
        self.pose_joints_into(params, ws)?;
        let use_pd = self.fill_pose_feature(ws);
        let t = params.trans;
        let SkinWorkspace { v_shaped, feature, delta, vertices, .. } = ws;
        for (v, out) in vertices.iter_mut().enumerate() {
            let mut p = v_shaped[v];
            if let (true, Some(pd)) = (use_pd, &self.posedirs) {
                for (c, pc) in p.iter_mut().enumerate() {
                    let row = &pd[(v * 3 + c) * POSE_FEATURES..(v * 3 + c + 1) * POSE_FEATURES];
                    *pc += corrective_dot(row, feature);
                }
            }
            *out = blend_vertex(&self.weights, delta, v, p, t);
        }
        Ok(())
    }

    /// Poses only the listed vertices (e.g. marker vertices for fitting); `out[i]` is vertex
    /// `indices[i]`. Also fills `ws.joints()`. Indices out of range are an error.
    pub fn skin_vertices_into(
        &self,
        params: &BodyParams<'_>,
        ws: &mut SkinWorkspace,
        indices: &[u32],
        out: &mut Vec<[f64; 3]>,
    ) -> Result<()> {
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= self.v_template.len()) {
            return Err(crate::error::BodyError::Length {
                what: "vertex index",
                found: bad as usize,
                expected: format!("below {}", self.v_template.len()),
            });
        }
        self.pose_joints_into(params, ws)?;
        let use_pd = self.fill_pose_feature(ws);
        out.clear();
        for &vi in indices {
            let v = vi as usize;
            let mut p = ws.v_shaped[v];
            if let (true, Some(pd)) = (use_pd, &self.posedirs) {
                for (c, pc) in p.iter_mut().enumerate() {
                    let row = &pd[(v * 3 + c) * POSE_FEATURES..(v * 3 + c + 1) * POSE_FEATURES];
                    *pc += corrective_dot(row, &ws.feature);
                }
            }
            out.push(blend_vertex(&self.weights, &ws.delta, v, p, params.trans));
        }
        Ok(())
    }

    /// Convenience: poses the mesh into fresh vectors.
    pub fn skin(&self, params: &BodyParams<'_>) -> Result<PosedBody> {
        let mut ws = self.workspace();
        self.skin_into(params, &mut ws)?;
        Ok(PosedBody { joints: ws.joints, vertices: ws.vertices })
    }

    /// Fills the pose feature (R_j - I, joints 1..54); returns whether correctives apply.
    fn fill_pose_feature(&self, ws: &mut SkinWorkspace) -> bool {
        if self.posedirs.is_none() {
            return false;
        }
        let mut any = false;
        for j in 1..NUM_JOINTS {
            let r = ws.rots[j];
            for a in 0..3 {
                for b in 0..3 {
                    let f = r[(a, b)] - if a == b { 1.0 } else { 0.0 };
                    any |= f != 0.0;
                    ws.feature[(j - 1) * 9 + a * 3 + b] = f;
                }
            }
        }
        any
    }
}

/// v' = v + sum_j w_j ((R_j - I) v + t_j) + trans, the blend written relative to the rest
/// vertex so that joints at rest leave the vertex bit-exact.
#[inline]
fn blend_vertex(
    weights: &crate::model::SparseWeights,
    delta: &[[f64; 12]],
    v: usize,
    p: [f64; 3],
    t: [f64; 3],
) -> [f64; 3] {
    let mut m = [0.0f64; 12];
    for (j, w) in weights.of(v) {
        let d = &delta[j];
        for k in 0..12 {
            m[k] += w * d[k];
        }
    }
    [
        p[0] + (m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[9]) + t[0],
        p[1] + (m[3] * p[0] + m[4] * p[1] + m[5] * p[2] + m[10]) + t[1],
        p[2] + (m[6] * p[0] + m[7] * p[1] + m[8] * p[2] + m[11]) + t[2],
    ]
}

/// `row · feature` for one vertex coordinate's pose correctives. Eight independent partial
/// sums let the compiler vectorise the loop: one running sum is latency-bound, and this
/// product dominates skinning for models with dense correctives (official SMPL-X).
#[inline]
fn corrective_dot(row: &[f32], feature: &[f64]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0f64; LANES];
    let rows = row.chunks_exact(LANES);
    let feats = feature.chunks_exact(LANES);
    let tail: f64 =
        rows.remainder().iter().zip(feats.remainder()).map(|(a, f)| f64::from(*a) * f).sum();
    for (r, f) in rows.zip(feats) {
        for k in 0..LANES {
            acc[k] += f64::from(r[k]) * f[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}
