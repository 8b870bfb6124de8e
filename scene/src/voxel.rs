//! The dual voxel grids of the LINGO scene encoder (paper §"Dual Voxel Scene Encoder";
//! DESIGN.md §4).
//!
//! Each grid is 32×32×32 over a box aligned to the body's heading: lateral and forward in
//! [−0.6, 0.6] m about the grid's centre, height in [0.1, 1.2] m above the floor. A voxel is 1
//! when its centre falls in an occupied cell of the [`OccupancyGrid`] or outside the scene.
//!
//! # Layout and axes
//!
//! `data[(h * 32 + f) * 32 + l]`, i.e. `[height][forward][lateral]`; height is the channel
//! axis the paper's ViT takes. Voxel `(h, f, l)` has its centre at
//! * height `floor_y + 0.1 + (h + 0.5)·1.1/32` (h = 0 lowest),
//! * forward `−0.6 + (f + 0.5)·1.2/32` along the heading direction `(sin θ, 0, cos θ)`
//!   (f = 31 is in front of the body),
//! * lateral `−0.6 + (l + 0.5)·1.2/32` along the body's **left** `(cos θ, 0, −sin θ)`
//!   (l = 31 is to the body's left; at heading 0 the body faces +Z and its left is +X, since
//!   SMPL-X faces +Z).
//!
//! θ is the heading in degrees about +Y (0 faces +Z, 90 faces +X).
//!
//! # Where the grids sit
//!
//! The current grid is centred on the pelvis (x, z). The predictive grid is, by stage:
//! * locomotion: 0.8 m from the pelvis horizontally towards the goal; when the goal is nearer
//!   than 0.8 m it sits on the goal itself (so it never looks past the goal), and when the goal
//!   is (within 1 mm) straight above or below the pelvis it repeats the current grid;
//! * scene interaction: on the object's centre (x, z);
//! * hand-held objects: a copy of the current grid.
//!
//! Both grids use the same heading, and heights are always from the floor.

use crate::grid::OccupancyGrid;

/// Cells per grid axis.
pub const VOXEL_RES: usize = 32;
/// Half the lateral/forward extent, metres.
pub const VOXEL_HALF_EXTENT: f32 = 0.6;
/// Lowest height covered, metres above the floor.
pub const VOXEL_Y_MIN: f32 = 0.1;
/// Highest height covered, metres above the floor.
pub const VOXEL_Y_MAX: f32 = 1.2;
/// Distance from the pelvis to the predictive grid during locomotion, metres.
pub const PREDICTIVE_OFFSET: f32 = 0.8;

/// One heading-aligned 32³ occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelGrid {
    /// Centre of the box on the floor plane, world (x, z).
    pub center_xz: [f32; 2],
    /// Heading of the box, degrees about +Y (0 faces +Z).
    pub heading_deg: f32,
    /// Floor height the heights are measured from.
    pub floor_y: f32,
    /// 0/1 values, `[height][forward][lateral]`, 32768 of them.
    pub data: Vec<u8>,
}

/// The stage of the motion, which decides where the predictive grid goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VoxelStage {
    /// Walking to `goal` (world frame; only x and z are used).
    Locomotion {
        /// Goal position.
        goal: [f32; 3],
    },
    /// Interacting with a static object centred at `object_center`.
    SceneInteraction {
        /// Object centre (world; x and z are used).
        object_center: [f32; 3],
    },
    /// Interacting with a hand-held object: the predictive grid repeats the current one.
    HandHeld,
}

/// The current and predictive grids of one motion segment.
#[derive(Debug, Clone, PartialEq)]
pub struct DualVoxels {
    /// Around the pelvis.
    pub current: VoxelGrid,
    /// Around where the body is going (see the module docs).
    pub predictive: VoxelGrid,
}

/// Unit forward and left directions (x, z) for a heading in degrees.
pub fn heading_axes(heading_deg: f32) -> ([f32; 2], [f32; 2]) {
    let (s, c) = heading_deg.to_radians().sin_cos();
    ([s, c], [c, -s])
}

impl VoxelGrid {
    /// Value of voxel `(h, f, l)`; 1 = occupied.
    pub fn get(&self, h: usize, f: usize, l: usize) -> u8 {
        self.data[(h * VOXEL_RES + f) * VOXEL_RES + l]
    }

    /// World-frame centre of voxel `(h, f, l)`.
    pub fn voxel_center(&self, h: usize, f: usize, l: usize) -> [f32; 3] {
        voxel_center(self.center_xz, self.heading_deg, self.floor_y, h, f, l)
    }

    /// Number of occupied voxels.
    pub fn count(&self) -> usize {
        self.data.iter().map(|&v| v as usize).sum()
    }

    /// The world (x, z) corners of the box's footprint, counter-clockwise seen from above
    /// starting back-right (for drawing).
    pub fn footprint(&self) -> [[f32; 2]; 4] {
        let (fw, left) = heading_axes(self.heading_deg);
        let e = VOXEL_HALF_EXTENT;
        let corner = |a: f32, b: f32| {
            [
                self.center_xz[0] + a * fw[0] + b * left[0],
                self.center_xz[1] + a * fw[1] + b * left[1],
            ]
        };
        [corner(-e, -e), corner(e, -e), corner(e, e), corner(-e, e)]
    }
}

fn voxel_center(
    center_xz: [f32; 2],
    heading_deg: f32,
    floor_y: f32,
    h: usize,
    f: usize,
    l: usize,
) -> [f32; 3] {
    let (fw, left) = heading_axes(heading_deg);
    let step = 2.0 * VOXEL_HALF_EXTENT / VOXEL_RES as f32;
    let a = -VOXEL_HALF_EXTENT + (f as f32 + 0.5) * step;
    let b = -VOXEL_HALF_EXTENT + (l as f32 + 0.5) * step;
    let hstep = (VOXEL_Y_MAX - VOXEL_Y_MIN) / VOXEL_RES as f32;
    let y = floor_y + VOXEL_Y_MIN + (h as f32 + 0.5) * hstep;
    [center_xz[0] + a * fw[0] + b * left[0], y, center_xz[1] + a * fw[1] + b * left[1]]
}

/// Samples one heading-aligned grid centred at world `(x, z)` from the occupancy grid.
pub fn voxel_grid(grid: &OccupancyGrid, center_xz: [f32; 2], heading_deg: f32) -> VoxelGrid {
    let floor_y = grid.floor_y();
    let (fw, left) = heading_axes(heading_deg);
    let step = 2.0 * VOXEL_HALF_EXTENT / VOXEL_RES as f32;
    let hstep = (VOXEL_Y_MAX - VOXEL_Y_MIN) / VOXEL_RES as f32;
    let mut data = vec![0u8; VOXEL_RES * VOXEL_RES * VOXEL_RES];
    // Horizontal positions are shared by all heights: resolve their grid columns once
    // (`None` outside the bounds), then each height adds its layer offset. This is the same
    // per-axis test as `OccupancyGrid::occupied_at`, so the values are identical to it.
    let [nx, _, nz] = grid.dims();
    let mut columns: Vec<Option<usize>> = Vec::with_capacity(VOXEL_RES * VOXEL_RES);
    for f in 0..VOXEL_RES {
        let a = -VOXEL_HALF_EXTENT + (f as f32 + 0.5) * step;
        for l in 0..VOXEL_RES {
            let b = -VOXEL_HALF_EXTENT + (l as f32 + 0.5) * step;
            let x = center_xz[0] + a * fw[0] + b * left[0];
            let z = center_xz[1] + a * fw[1] + b * left[1];
            columns.push(match (grid.axis_cell(0, x), grid.axis_cell(2, z)) {
                (Some(ix), Some(iz)) => Some(iz * nx + ix),
                _ => None,
            });
        }
    }
    for h in 0..VOXEL_RES {
        let y = floor_y + VOXEL_Y_MIN + (h as f32 + 0.5) * hstep;
        let row = &mut data[h * VOXEL_RES * VOXEL_RES..(h + 1) * VOXEL_RES * VOXEL_RES];
        match grid.axis_cell(1, y) {
            None => row.fill(1),
            Some(iy) => {
                let layer = iy * nz * nx;
                for (out, col) in row.iter_mut().zip(&columns) {
                    *out = col.is_none_or(|c| grid.bit(layer + c)) as u8;
                }
            }
        }
    }
    VoxelGrid { center_xz, heading_deg, floor_y, data }
}

/// Where the predictive grid is centred (world x, z) for a stage; see the module docs.
pub fn predictive_center(pelvis: [f32; 3], stage: VoxelStage) -> [f32; 2] {
    let here = [pelvis[0], pelvis[2]];
    match stage {
        VoxelStage::Locomotion { goal } => {
            let d = [goal[0] - pelvis[0], goal[2] - pelvis[2]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if len.is_nan() || len <= 1e-3 {
                here
            } else if len <= PREDICTIVE_OFFSET {
                [goal[0], goal[2]]
            } else {
                let k = PREDICTIVE_OFFSET / len;
                [here[0] + k * d[0], here[1] + k * d[1]]
            }
        }
        VoxelStage::SceneInteraction { object_center } => [object_center[0], object_center[2]],
        VoxelStage::HandHeld => here,
    }
}

/// Builds the current and predictive grids for a pelvis position, a heading and a stage.
pub fn dual_voxels(
    grid: &OccupancyGrid,
    pelvis: [f32; 3],
    heading_deg: f32,
    stage: VoxelStage,
) -> DualVoxels {
    let current = voxel_grid(grid, [pelvis[0], pelvis[2]], heading_deg);
    let predictive = match stage {
        VoxelStage::HandHeld => current.clone(),
        _ => voxel_grid(grid, predictive_center(pelvis, stage), heading_deg),
    };
    DualVoxels { current, predictive }
}
