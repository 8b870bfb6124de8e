//! The top-down walkable map: where a standing body may stand, from the occupancy grid.
//!
//! A column (x, z) of the occupancy grid is an obstacle when any of its cells whose centre lies
//! between `floor + clearance` (default 0.05 m, so the floor itself and rugs do not block) and
//! `floor + body_height` (default 1.9 m) is occupied. Obstacles are then dilated by a disc of
//! the body radius (default 0.25 m): a cell is blocked when its centre is within that radius of
//! an obstacle cell's centre, or nearer than the radius to the edge of the scene bounds.
//! Everything outside the bounds is blocked. The map has the grid's x/z cells; row-major with x
//! fastest: `blocked[iz * nx + ix]`.

use crate::grid::OccupancyGrid;

/// Parameters of the walkable map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkableParams {
    /// Height above the floor below which occupancy is ignored (floor, rugs), metres.
    pub clearance: f32,
    /// Height of the body: occupancy up to here blocks, metres.
    pub body_height: f32,
    /// Radius of the body's footprint, metres.
    pub body_radius: f32,
}

impl Default for WalkableParams {
    fn default() -> Self {
        WalkableParams { clearance: 0.05, body_height: 1.9, body_radius: 0.25 }
    }
}

/// A 2D map of the floor: which grid columns a body may stand in.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkableMap {
    /// World (x, z) of the minimum corner of cell (0, 0).
    pub origin_xz: [f32; 2],
    /// Cell edge, metres.
    pub cell: f32,
    /// Cells along x.
    pub nx: usize,
    /// Cells along z.
    pub nz: usize,
    /// Floor height, metres (the y of returned waypoints).
    pub floor_y: f32,
    /// Obstacle columns before dilation, `[iz * nx + ix]`.
    pub obstacle: Vec<bool>,
    /// Blocked cells after dilation and the bounds margin, `[iz * nx + ix]`.
    pub blocked: Vec<bool>,
    /// The parameters it was built with.
    pub params: WalkableParams,
}

impl WalkableMap {
    /// Builds the map from a scene's occupancy grid.
    pub fn from_grid(grid: &OccupancyGrid, params: WalkableParams) -> WalkableMap {
        let [nx, ny, nz] = grid.dims();
        let floor = grid.floor_y();
        let o = grid.origin();
        let h = grid.cell();
        let b = grid.bounds();
        let ys: Vec<usize> = (0..ny)
            .filter(|&iy| {
                let cy = o[1] + (iy as f32 + 0.5) * h;
                cy >= floor + params.clearance && cy <= floor + params.body_height
            })
            .collect();
        let mut obstacle = vec![false; nx * nz];
        for iz in 0..nz {
            for ix in 0..nx {
                obstacle[iz * nx + ix] =
                    ys.iter().any(|&iy| grid.cell_occupied(ix as isize, iy as isize, iz as isize));
            }
        }
        let r = params.body_radius.max(0.0);
        let mut blocked = obstacle.clone();
        // Bounds margin: cell centres nearer than r to the bounds edge (or outside it).
        for iz in 0..nz {
            for ix in 0..nx {
                let cx = o[0] + (ix as f32 + 0.5) * h;
                let cz = o[2] + (iz as f32 + 0.5) * h;
                let d = (cx - b.min[0]).min(b.max[0] - cx).min(cz - b.min[2]).min(b.max[2] - cz);
                if d < r {
                    blocked[iz * nx + ix] = true;
                }
            }
        }
        // Disc dilation, stamped from obstacle cells on the obstacle boundary only (an interior
        // obstacle cell's disc is covered by its boundary's discs plus the obstacle itself).
        let rc = (r / h).floor() as isize;
        let r2 = (r / h) * (r / h);
        let offsets: Vec<(isize, isize)> = (-rc..=rc)
            .flat_map(|dz| (-rc..=rc).map(move |dx| (dx, dz)))
            .filter(|&(dx, dz)| ((dx * dx + dz * dz) as f32) <= r2)
            .collect();
        let is_obs = |ix: isize, iz: isize| {
            ix >= 0
                && iz >= 0
                && (ix as usize) < nx
                && (iz as usize) < nz
                && obstacle[iz as usize * nx + ix as usize]
        };
        for iz in 0..nz as isize {
            for ix in 0..nx as isize {
                if !is_obs(ix, iz) {
                    continue;
                }
                let boundary = !(is_obs(ix - 1, iz)
                    && is_obs(ix + 1, iz)
                    && is_obs(ix, iz - 1)
                    && is_obs(ix, iz + 1));
                if !boundary {
                    continue;
                }
                for &(dx, dz) in &offsets {
                    let (x, z) = (ix + dx, iz + dz);
                    if x >= 0 && z >= 0 && (x as usize) < nx && (z as usize) < nz {
                        blocked[z as usize * nx + x as usize] = true;
                    }
                }
            }
        }
        WalkableMap {
            origin_xz: [o[0], o[2]],
            cell: h,
            nx,
            nz,
            floor_y: floor,
            obstacle,
            blocked,
            params,
        }
    }

    /// The cell holding world (x, z), or `None` outside the map.
    pub fn cell_of(&self, x: f32, z: f32) -> Option<(usize, usize)> {
        let fx = ((x - self.origin_xz[0]) / self.cell).floor();
        let fz = ((z - self.origin_xz[1]) / self.cell).floor();
        if fx >= 0.0 && fz >= 0.0 && (fx as usize) < self.nx && (fz as usize) < self.nz {
            Some((fx as usize, fz as usize))
        } else {
            None
        }
    }

    /// World (x, z) of a cell's centre.
    pub fn cell_center(&self, ix: usize, iz: usize) -> [f32; 2] {
        [
            self.origin_xz[0] + (ix as f32 + 0.5) * self.cell,
            self.origin_xz[1] + (iz as f32 + 0.5) * self.cell,
        ]
    }

    /// True when cell `(ix, iz)` may be stood in (false outside the map).
    pub fn is_walkable_cell(&self, ix: isize, iz: isize) -> bool {
        ix >= 0
            && iz >= 0
            && (ix as usize) < self.nx
            && (iz as usize) < self.nz
            && !self.blocked[iz as usize * self.nx + ix as usize]
    }

    /// True when world `(x, z)` may be stood on (false outside the bounds).
    pub fn is_walkable(&self, x: f32, z: f32) -> bool {
        self.cell_of(x, z).is_some_and(|(ix, iz)| !self.blocked[iz * self.nx + ix])
    }

    /// The walkable cell centre nearest to world `(x, z)` within `max_radius` metres, if any
    /// (to snap a goal that lies on furniture to a reachable spot).
    pub fn nearest_walkable(&self, x: f32, z: f32, max_radius: f32) -> Option<[f32; 2]> {
        let rc = (max_radius / self.cell).ceil() as isize;
        let cx = ((x - self.origin_xz[0]) / self.cell).floor() as isize;
        let cz = ((z - self.origin_xz[1]) / self.cell).floor() as isize;
        let mut best: Option<(f32, [f32; 2])> = None;
        for iz in cz - rc..=cz + rc {
            for ix in cx - rc..=cx + rc {
                if !self.is_walkable_cell(ix, iz) {
                    continue;
                }
                let c = self.cell_center(ix as usize, iz as usize);
                let d = ((c[0] - x).powi(2) + (c[1] - z).powi(2)).sqrt();
                if d <= max_radius && best.is_none_or(|b| d < b.0) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|b| b.1)
    }

    /// Fraction of the map's cells that are walkable.
    pub fn walkable_fraction(&self) -> f32 {
        let free = self.blocked.iter().filter(|b| !**b).count();
        free as f32 / self.blocked.len().max(1) as f32
    }
}
