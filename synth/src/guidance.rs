//! Penetration guidance: in the last denoising steps, a gradient step on the predicted clean
//! frames that moves the body's sample points (the 28 joints and the midpoints of the bones
//! between them) out of the static scene, along the scene's signed distance.
//!
//! The cost is `C = ½ Σ_points depth²`, with depth the distance from a point inside the
//! scene's solids (or outside its bounds) to the nearest free point. Its gradient for a point
//! is `-(free - point)`, and a bone midpoint passes half of its gradient to each end joint, so
//! one step of size `weight` moves each joint by `weight · Σ ∂point/∂joint · (free - point)`;
//! `weight = 1` moves an isolated penetrating joint exactly onto the surface.

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::mesh::Aabb;
use lingo_scene::query::SceneQuery;
use serde::{Deserialize, Serialize};

use crate::start::Frame;

/// Parent of each of the 28 motion joints within the 28 (SMPL-X tree; the eyes hang from
/// the head, the first finger joints from the wrists); `None` for the pelvis.
pub const MOTION_PARENTS: [Option<usize>; 28] = {
    let mut p = [None; 28];
    let tree = [
        0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 20, 20, 21,
        21,
    ];
    let mut j = 1;
    while j < 28 {
        p[j] = Some(tree[j - 1]);
        j += 1;
    }
    p
};

/// Settings of the guidance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuidanceConfig {
    /// Step size of the gradient step (0 turns guidance off; 1 moves a lone penetrating
    /// point onto the surface).
    pub weight: f32,
    /// How many of the last denoising steps are guided.
    pub last_steps: usize,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        GuidanceConfig { weight: 0.5, last_steps: 10 }
    }
}

/// The static scene as the guidance sees it: a fast occupancy test, then exact distances.
pub struct Guidance {
    grid: OccupancyGrid,
    query: SceneQuery,
    bounds: Aabb,
    /// Its settings.
    pub config: GuidanceConfig,
}

impl Guidance {
    /// Guidance in the scene of `grid` (occupancy) and `query` (distances), both of the
    /// static scene.
    pub fn new(grid: OccupancyGrid, query: SceneQuery, config: GuidanceConfig) -> Guidance {
        let bounds = query.bounds();
        Guidance { grid, query, bounds, config }
    }

    /// The nearest free point to `p`, or `None` when `p` is free.
    fn free_point(&self, p: [f32; 3]) -> Option<[f32; 3]> {
        if !self.grid.occupied_at(p) && self.bounds.contains(p) {
            return None;
        }
        if !self.bounds.contains(p) {
            return Some([0, 1, 2].map(|k| p[k].clamp(self.bounds.min[k], self.bounds.max[k])));
        }
        if self.query.signed_distance(p) >= 0.0 {
            return None;
        }
        self.query.closest_point(p).map(|c| c.point)
    }

    /// Total penetration depth of the sample points of `frame`, metres.
    pub fn penetration(&self, frame: &Frame) -> f32 {
        sample_points(frame)
            .iter()
            .map(|(p, ..)| self.free_point(*p).map_or(0.0, |q| dist(*p, q)))
            .sum()
    }

    /// One gradient step of the penetration cost on `frame`'s joints.
    pub fn step(&self, frame: &mut Frame) {
        let w = self.config.weight;
        let mut delta = [[0f32; 3]; 28];
        for (p, a, b) in sample_points(frame) {
            let Some(q) = self.free_point(p) else { continue };
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            let share = if a == b { 1.0 } else { 0.5 };
            for j in [a, b].into_iter().take(if a == b { 1 } else { 2 }) {
                for k in 0..3 {
                    delta[j][k] += w * share * d[k];
                }
            }
        }
        for (j, d) in delta.iter().enumerate() {
            for k in 0..3 {
                frame[j][k] += d[k];
            }
        }
    }
}

/// The points guidance looks at: each joint (`a == b`) and each bone midpoint (`a`, `b` its
/// end joints).
fn sample_points(frame: &Frame) -> Vec<([f32; 3], usize, usize)> {
    let mut out: Vec<([f32; 3], usize, usize)> = (0..28).map(|j| (frame[j], j, j)).collect();
    for (j, p) in MOTION_PARENTS.iter().enumerate() {
        if let Some(p) = *p {
            let m = [0, 1, 2].map(|k| 0.5 * (frame[j][k] + frame[p][k]));
            out.push((m, j, p));
        }
    }
    out
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use lingo_body::joints::{MOTION_JOINTS, SMPLX_PARENTS};

    #[test]
    fn motion_parents_follow_the_smplx_tree() {
        for (i, &j) in MOTION_JOINTS.iter().enumerate() {
            let want = usize::try_from(SMPLX_PARENTS[j])
                .ok()
                .and_then(|p| MOTION_JOINTS.iter().position(|&m| m == p));
            assert_eq!(MOTION_PARENTS[i], want, "joint {j}");
        }
    }
}
