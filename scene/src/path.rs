//! Path search on the walkable map: A* over its cells, 8-connected, octile heuristic, no
//! corner cutting (a diagonal step needs both side neighbours walkable), with an optional
//! line-of-sight simplification of the resulting polyline.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::walkable::WalkableMap;

/// Options of a path search.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathOptions {
    /// Drop waypoints that a straight, walkable segment can skip (greedy string pulling).
    pub simplify: bool,
}

/// A path found by [`find_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct WalkPath {
    /// World-frame waypoints at floor height, from the start to the goal (both included, as
    /// given).
    pub waypoints: Vec<[f32; 3]>,
    /// Length of the polyline, metres (horizontal).
    pub length: f32,
}

#[derive(Copy, Clone, PartialEq)]
struct Open {
    f: f32,
    g: f32,
    cell: usize,
}
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties broken towards larger g (deeper nodes), then cell index.
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g)).then(other.cell.cmp(&self.cell))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

fn octile(dx: f32, dz: f32) -> f32 {
    let (a, b) = (dx.abs(), dz.abs());
    let (mx, mn) = if a > b { (a, b) } else { (b, a) };
    mx + (std::f32::consts::SQRT_2 - 1.0) * mn
}

fn horizontal_length(w: &[[f32; 3]]) -> f32 {
    w.windows(2).map(|p| ((p[1][0] - p[0][0]).powi(2) + (p[1][2] - p[0][2]).powi(2)).sqrt()).sum()
}

/// Finds a walkable path from `start` to `goal` (world frame; y is ignored). `None` when either
/// end is blocked or outside the map, or no path connects them.
pub fn find_path(
    map: &WalkableMap,
    start: [f32; 3],
    goal: [f32; 3],
    opts: PathOptions,
) -> Option<WalkPath> {
    let (sx, sz) = map.cell_of(start[0], start[2])?;
    let (gx, gz) = map.cell_of(goal[0], goal[2])?;
    if !map.is_walkable_cell(sx as isize, sz as isize)
        || !map.is_walkable_cell(gx as isize, gz as isize)
    {
        return None;
    }
    let nx = map.nx;
    let n = map.nx * map.nz;
    let s = sz * nx + sx;
    let g = gz * nx + gx;
    let mut best = vec![f32::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut heap = BinaryHeap::new();
    best[s] = 0.0;
    heap.push(Open { f: octile(gx as f32 - sx as f32, gz as f32 - sz as f32), g: 0.0, cell: s });
    const STEPS: [(isize, isize, f32); 8] = [
        (1, 0, 1.0),
        (-1, 0, 1.0),
        (0, 1, 1.0),
        (0, -1, 1.0),
        (1, 1, std::f32::consts::SQRT_2),
        (1, -1, std::f32::consts::SQRT_2),
        (-1, 1, std::f32::consts::SQRT_2),
        (-1, -1, std::f32::consts::SQRT_2),
    ];
    let mut found = false;
    while let Some(Open { g: gc, cell, .. }) = heap.pop() {
        if closed[cell] {
            continue;
        }
        if cell == g {
            found = true;
            break;
        }
        closed[cell] = true;
        let (cx, cz) = ((cell % nx) as isize, (cell / nx) as isize);
        for &(dx, dz, cost) in &STEPS {
            let (x, z) = (cx + dx, cz + dz);
            if !map.is_walkable_cell(x, z) {
                continue;
            }
            if dx != 0
                && dz != 0
                && !(map.is_walkable_cell(cx + dx, cz) && map.is_walkable_cell(cx, cz + dz))
            {
                continue;
            }
            let k = z as usize * nx + x as usize;
            let ng = gc + cost;
            if ng < best[k] {
                best[k] = ng;
                parent[k] = cell;
                let hh = octile(gx as f32 - x as f32, gz as f32 - z as f32);
                heap.push(Open { f: ng + hh, g: ng, cell: k });
            }
        }
    }
    if !found {
        return None;
    }
    let mut cells = vec![g];
    let mut c = g;
    while c != s {
        c = parent[c];
        cells.push(c);
    }
    cells.reverse();
    let y = map.floor_y;
    let mut pts: Vec<[f32; 3]> = cells
        .iter()
        .map(|&k| {
            let c = map.cell_center(k % nx, k / nx);
            [c[0], y, c[1]]
        })
        .collect();
    // The exact start and goal replace their cell centres.
    if let Some(first) = pts.first_mut() {
        *first = [start[0], y, start[2]];
    }
    if let Some(last) = pts.last_mut() {
        *last = [goal[0], y, goal[2]];
    }
    if opts.simplify {
        pts = simplify(map, &pts);
    }
    let length = horizontal_length(&pts);
    Some(WalkPath { waypoints: pts, length })
}

/// True when the straight segment between two world points stays on walkable cells: every
/// cell the segment passes through is walkable (a grid traversal that also checks both side
/// cells where the segment passes exactly through a cell corner).
pub fn line_of_sight(map: &WalkableMap, a: [f32; 3], b: [f32; 3]) -> bool {
    let h = map.cell;
    let (ax, az) = ((a[0] - map.origin_xz[0]) / h, (a[2] - map.origin_xz[1]) / h);
    let (bx, bz) = ((b[0] - map.origin_xz[0]) / h, (b[2] - map.origin_xz[1]) / h);
    let (mut ix, mut iz) = (ax.floor() as isize, az.floor() as isize);
    let (ex, ez) = (bx.floor() as isize, bz.floor() as isize);
    let (dx, dz) = (bx - ax, bz - az);
    let step_x: isize = if dx > 0.0 { 1 } else { -1 };
    let step_z: isize = if dz > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 { (1.0 / dx).abs() } else { f32::INFINITY };
    let t_delta_z = if dz != 0.0 { (1.0 / dz).abs() } else { f32::INFINITY };
    let mut t_max_x = if dx > 0.0 {
        (ax.floor() + 1.0 - ax) / dx
    } else if dx < 0.0 {
        (ax - ax.floor()) / -dx
    } else {
        f32::INFINITY
    };
    let mut t_max_z = if dz > 0.0 {
        (az.floor() + 1.0 - az) / dz
    } else if dz < 0.0 {
        (az - az.floor()) / -dz
    } else {
        f32::INFINITY
    };
    let limit = (ex - ix).unsigned_abs() + (ez - iz).unsigned_abs() + 2;
    for _ in 0..limit {
        if !map.is_walkable_cell(ix, iz) {
            return false;
        }
        // The segment ends inside this cell (or on its boundary).
        if t_max_x.min(t_max_z) >= 1.0 || (ix == ex && iz == ez) {
            break;
        }
        if (t_max_x - t_max_z).abs() < 1e-6 {
            // Through a corner: both side cells must be free too (no corner cutting).
            if !map.is_walkable_cell(ix + step_x, iz) || !map.is_walkable_cell(ix, iz + step_z) {
                return false;
            }
            ix += step_x;
            iz += step_z;
            t_max_x += t_delta_x;
            t_max_z += t_delta_z;
        } else if t_max_x < t_max_z {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iz += step_z;
            t_max_z += t_delta_z;
        }
    }
    // The cell holding the end point is walkable too.
    map.is_walkable_cell(ex, ez)
}

/// Greedy string pulling: from each kept waypoint, jump to the farthest later waypoint in line
/// of sight.
fn simplify(map: &WalkableMap, pts: &[[f32; 3]]) -> Vec<[f32; 3]> {
    if pts.len() <= 2 {
        return pts.to_vec();
    }
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i + 1 < pts.len() {
        let mut j = pts.len() - 1;
        while j > i + 1 && !line_of_sight(map, pts[i], pts[j]) {
            j -= 1;
        }
        out.push(pts[j]);
        i = j;
    }
    out
}
