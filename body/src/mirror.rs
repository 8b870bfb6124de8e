//! Left/right mirroring across the x = 0 plane for poses, translations, joints and meshes.
//! Every function here is an exact involution (mirroring twice gives the input bit for bit),
//! except [`mirror_trans`] of a body whose pelvis rest joint is off x = 0, which is one up
//! to rounding.

use crate::error::{BodyError, Result};
use crate::joints::{MIRROR_JOINTS, MIRROR_MOTION_JOINTS, NUM_JOINTS, POSE_LEN};
use crate::model::BodyModel;

/// Mirrors an AMASS pose vector (165): swaps left/right joints and maps each axis-angle
/// (x, y, z) to (x, -y, -z).
pub fn mirror_pose(pose: &[f64]) -> Result<Vec<f64>> {
    let mut out = vec![0.0; POSE_LEN];
    mirror_pose_into(pose, &mut out)?;
    Ok(out)
}

/// Like [`mirror_pose`] into a caller's buffer of length 165.
pub fn mirror_pose_into(pose: &[f64], out: &mut [f64]) -> Result<()> {
    for (what, len) in [("pose", pose.len()), ("mirrored pose buffer", out.len())] {
        if len != POSE_LEN {
            return Err(BodyError::Length { what, found: len, expected: "165".into() });
        }
    }
    for j in 0..NUM_JOINTS {
        let m = MIRROR_JOINTS[j];
        out[3 * m] = pose[3 * j];
        out[3 * m + 1] = -pose[3 * j + 1];
        out[3 * m + 2] = -pose[3 * j + 2];
    }
    Ok(())
}

/// Mirrors a root translation `t` of a body whose shaped pelvis rest joint is `rest_pelvis`
/// (`J0`, [`BodyModel::shaped_joints`]`(betas)[0]`). The posed pelvis sits at `t + J0` and
/// its mirror image at `M(t + J0)` (`M` negates x), so the mirrored parameters need
/// `M(t + J0) − J0`: x becomes `−t.x − 2·J0.x`, y and z stay. Together with [`mirror_pose`]
/// this poses the mirror image of the body, provided the body is symmetric about the plane
/// x = J0.x through its pelvis. For a pelvis on x = 0 it only negates x (an exact
/// involution); otherwise mirroring twice gives `t` back up to rounding.
pub fn mirror_trans(t: [f64; 3], rest_pelvis: [f64; 3]) -> [f64; 3] {
    let c = rest_pelvis[0];
    let x = if c == 0.0 { -t[0] } else { -t[0] - 2.0 * c };
    [x, t[1], t[2]]
}

/// Mirrors 55 joint positions: negates x and swaps left/right joints.
pub fn mirror_joints(joints: &[[f64; 3]]) -> Result<Vec<[f64; 3]>> {
    mirror_points_with(joints, &MIRROR_JOINTS, "joints")
}

/// Mirrors the 28 motion-model joints (order of [`crate::joints::MOTION_JOINTS`]).
pub fn mirror_motion_joints(joints: &[[f64; 3]]) -> Result<Vec<[f64; 3]>> {
    mirror_points_with(joints, &MIRROR_MOTION_JOINTS, "motion joints")
}

fn mirror_points_with(
    points: &[[f64; 3]],
    map: &[usize],
    what: &'static str,
) -> Result<Vec<[f64; 3]>> {
    if points.len() != map.len() {
        return Err(BodyError::Length {
            what,
            found: points.len(),
            expected: map.len().to_string(),
        });
    }
    let mut out = vec![[0.0; 3]; map.len()];
    for (i, p) in points.iter().enumerate() {
        out[map[i]] = [-p[0], p[1], p[2]];
    }
    Ok(out)
}

/// A mirrored mesh: vertices, and the faces to draw them with.
#[derive(Debug, Clone, PartialEq)]
pub struct MirroredMesh {
    /// Mirrored vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Faces: the given faces when a vertex correspondence exists, otherwise the given faces
    /// with their winding flipped (so that they face outward again).
    pub faces: Vec<[u32; 3]>,
}

impl BodyModel {
    /// Mirrors a mesh of this model (e.g. a posed mesh): negates x and, when the model has a
    /// left/right vertex correspondence, permutes vertices by it so that vertex `i` stays the
    /// same anatomical point; without one, it keeps the order and flips the winding.
    /// `faces` are the faces the vertices are drawn with (normally [`BodyModel::faces`], or
    /// the faces of an earlier mirrored mesh), so that mirroring twice is exact.
    pub fn mirror_mesh(&self, vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Result<MirroredMesh> {
        let nv = self.v_template.len();
        if vertices.len() != nv {
            return Err(BodyError::Length {
                what: "mesh vertices",
                found: vertices.len(),
                expected: nv.to_string(),
            });
        }
        match &self.mirror_perm {
            Some(perm) => {
                let v = perm
                    .iter()
                    .map(|&p| {
                        let q = vertices[p as usize];
                        [-q[0], q[1], q[2]]
                    })
                    .collect();
                Ok(MirroredMesh { vertices: v, faces: faces.to_vec() })
            }
            None => {
                let v = vertices.iter().map(|q| [-q[0], q[1], q[2]]).collect();
                let f = faces.iter().map(|&[a, b, c]| [a, c, b]).collect();
                Ok(MirroredMesh { vertices: v, faces: f })
            }
        }
    }
}

/// Finds, for each vertex, the vertex nearest to its mirror image (-x, y, z). Returns the
/// map only if it is an involution and every match is within 1 mm; otherwise `None`.
pub fn vertex_correspondence(vertices: &[[f64; 3]]) -> Option<Vec<u32>> {
    const TOL: f64 = 1e-3;
    let n = vertices.len();
    if n == 0 || n > u32::MAX as usize {
        return None;
    }
    let grid = PointGrid::new(vertices, 0.01);
    let mut perm = Vec::with_capacity(n);
    for v in vertices {
        let (i, d2) = grid.nearest([-v[0], v[1], v[2]], vertices)?;
        if d2 > TOL * TOL {
            return None;
        }
        perm.push(i as u32);
    }
    if perm.iter().enumerate().all(|(i, &p)| perm[p as usize] as usize == i) {
        Some(perm)
    } else {
        None
    }
}

/// A uniform hash grid of points for nearest-neighbour queries.
struct PointGrid {
    cell: f64,
    map: std::collections::HashMap<(i64, i64, i64), Vec<u32>>,
}

impl PointGrid {
    fn key(&self, p: [f64; 3]) -> (i64, i64, i64) {
        let f = |x: f64| (x / self.cell).floor() as i64;
        (f(p[0]), f(p[1]), f(p[2]))
    }

    fn new(points: &[[f64; 3]], cell: f64) -> Self {
        let mut g = PointGrid { cell, map: Default::default() };
        for (i, p) in points.iter().enumerate() {
            let k = g.key(*p);
            g.map.entry(k).or_default().push(i as u32);
        }
        g
    }

    /// Nearest point: search the 27 cells around `q`; if the best found is farther than one
    /// cell (or none), fall back to a full scan. Returns (index, squared distance).
    fn nearest(&self, q: [f64; 3], points: &[[f64; 3]]) -> Option<(usize, f64)> {
        let d2 =
            |p: &[f64; 3]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
        let k = self.key(q);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = self.map.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                        for &i in list {
                            let d = d2(&points[i as usize]);
                            if best.is_none_or(|(bi, bd)| d < bd || (d == bd && (i as usize) < bi))
                            {
                                best = Some((i as usize, d));
                            }
                        }
                    }
                }
            }
        }
        if best.is_some_and(|(_, d)| d <= self.cell * self.cell) {
            return best;
        }
        points.iter().enumerate().map(|(i, p)| (i, d2(p))).min_by(|a, b| a.1.total_cmp(&b.1))
    }
}
