//! The precomputed occupancy of a whole scene on a regular grid (2 cm by default).
//!
//! # Layout
//!
//! The grid starts at the scene bounds' minimum corner (`origin`), has cubic cells of edge
//! `cell`, and `dims = ceil(extent / cell)` cells per axis. Cell `(ix, iy, iz)` covers
//! `origin + [ix, iy, iz]·cell .. origin + [ix+1, iy+1, iz+1]·cell`; its bit is at
//! `(iy·nz + iz)·nx + ix` in a packed `u64` array (bit `k % 64` of word `k / 64`).
//! Every lookup outside the scene bounds (or outside the grid) reads as occupied.
//!
//! # How it is computed
//!
//! Each mesh is handled on its own, inside the cells of its bounding box only:
//!
//! 1. **Surface**: every cell whose box overlaps a triangle (separating-axis test of
//!    Akenine-Möller, with the cell shrunk by 1 % of its edge so that a face lying exactly on a
//!    grid plane marks neither neighbour) is occupied. This keeps thin parts (a table top, a
//!    TV panel) that no cell centre falls into.
//! 2. **Interior by parity along rays in three axes** (as binvox does): for each axis, a ray
//!    through every cell centre of the box collects its crossings with the triangles (a
//!    point-in-triangle test in the projection with an exact, shared tie rule, so that a ray
//!    through an edge counts it once); cells between the 1st and 2nd crossing, 3rd and 4th, …
//!    vote "inside", others "outside". A ray with an odd number of crossings (it went through a
//!    hole, or a duplicated face) abstains.
//! 3. **Decision**: a cell centre is inside when at least two axes voted and all voters agree.
//!    Otherwise (votes disagree, or only one axis could vote) the **generalized winding number**
//!    of the mesh at the cell centre decides (`|w| >= 0.5`, see [`crate::query`]; evaluated
//!    with a one-level far-field approximation as in Barill et al. 2018, so that the cost per
//!    cell is about the number of triangle clusters plus the triangles near the cell). Cells
//!    that are already occupied (surface, or an earlier mesh) are not decided again. So an open
//!    box still reads as solid: the rays through the missing face abstain and the two other
//!    axes agree.
//!
//! A cell is occupied when it is a surface cell or its centre is inside some mesh. For meshes
//! whose faces lie on grid planes this is exactly "the cell centre is inside the solid".
//!
//! **Room shells**: a mesh whose bounding box spans the scene bounds horizontally (within one
//! cell on each side in x and z) is taken for the room itself (floor, walls and ceiling in one
//! mesh); what it encloses is the free room, so it gets the surface pass only.

use std::path::Path;

use crate::error::SceneError;
use crate::mesh::{Aabb, TriMesh};
use crate::query::FastWinding;

/// Default cell edge, metres.
pub const DEFAULT_CELL: f32 = 0.02;

/// Magic bytes at the start of a saved grid.
pub const GRID_MAGIC: &[u8; 8] = b"LINGOOCC";
/// Version of the saved grid format.
pub const GRID_FORMAT_VERSION: u32 = 1;

/// Scene occupancy on a regular grid; see the module docs for layout and method.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    origin: [f32; 3],
    cell: f32,
    dims: [usize; 3],
    bounds: Aabb,
    floor_y: f32,
    bits: Vec<u64>,
}

/// Counts from a grid build, for benchmarks and diagnostics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BuildStats {
    /// Meshes voxelised.
    pub meshes: usize,
    /// Triangles voxelised.
    pub triangles: usize,
    /// Cells marked by the surface pass (counted per mesh).
    pub surface_cells: usize,
    /// Cells whose parity votes disagreed, decided by the winding number.
    pub winding_evaluations: usize,
    /// Occupied cells in the finished grid.
    pub occupied_cells: usize,
    /// Meshes taken for room shells (surface only, see the module docs).
    pub shells: usize,
}

impl OccupancyGrid {
    /// Builds the occupancy of `meshes` over `bounds` with cells of edge `cell` metres.
    /// `floor_y` is kept for floor-relative lookups (voxels, walkable map).
    pub fn build(
        meshes: &[TriMesh],
        bounds: Aabb,
        floor_y: f32,
        cell: f32,
    ) -> Result<Self, SceneError> {
        Self::build_with_stats(meshes, bounds, floor_y, cell).map(|(g, _)| g)
    }

    /// As [`OccupancyGrid::build`], also returning what the build did (the benchmark entry).
    pub fn build_with_stats(
        meshes: &[TriMesh],
        bounds: Aabb,
        floor_y: f32,
        cell: f32,
    ) -> Result<(Self, BuildStats), SceneError> {
        let mut grid = Self::empty(bounds, floor_y, cell)?;
        let mut stats = BuildStats::default();
        for m in meshes {
            m.check()?;
            if m.triangles.is_empty() {
                continue;
            }
            stats.meshes += 1;
            stats.triangles += m.triangles.len();
            grid.add_mesh(m, &mut stats);
        }
        stats.occupied_cells = grid.count_occupied();
        Ok((grid, stats))
    }

    /// A grid over `bounds` with no occupied cell (lookups outside the bounds still read
    /// occupied).
    pub fn empty(bounds: Aabb, floor_y: f32, cell: f32) -> Result<Self, SceneError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(SceneError::InvalidParameter {
                name: "cell",
                what: format!("{cell}, expected > 0"),
            });
        }
        if bounds.is_empty()
            || (0..3).any(|i| !bounds.min[i].is_finite() || !bounds.max[i].is_finite())
        {
            return Err(SceneError::InvalidParameter {
                name: "bounds",
                what: format!(
                    "{:?}..{:?}, expected a finite non-empty box",
                    bounds.min, bounds.max
                ),
            });
        }
        let dims: [usize; 3] = std::array::from_fn(|i| {
            ((bounds.max[i] - bounds.min[i]) / cell - 1e-4).ceil().max(1.0) as usize
        });
        let total = dims[0].checked_mul(dims[1]).and_then(|v| v.checked_mul(dims[2]));
        let total = match total {
            Some(t) if t <= (1usize << 34) => t,
            _ => {
                return Err(SceneError::InvalidParameter {
                    name: "cell",
                    what: format!(
                        "{cell} m over {:?}..{:?} gives too many cells",
                        bounds.min, bounds.max
                    ),
                });
            }
        };
        Ok(OccupancyGrid {
            origin: bounds.min,
            cell,
            dims,
            bounds,
            floor_y,
            bits: vec![0; total.div_ceil(64)],
        })
    }

    /// Minimum corner of cell (0, 0, 0), world frame.
    pub fn origin(&self) -> [f32; 3] {
        self.origin
    }
    /// Cell edge, metres.
    pub fn cell(&self) -> f32 {
        self.cell
    }
    /// Cells per axis (x, y, z).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    /// The scene bounds; everything outside reads as occupied.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }
    /// Floor height, metres.
    pub fn floor_y(&self) -> f32 {
        self.floor_y
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[1] * self.dims[2] + c[2]) * self.dims[0] + c[0]
    }

    /// Occupancy of cell `(ix, iy, iz)`; cells outside the grid read as occupied.
    pub fn cell_occupied(&self, ix: isize, iy: isize, iz: isize) -> bool {
        let c = [ix, iy, iz];
        if (0..3).any(|i| c[i] < 0 || c[i] as usize >= self.dims[i]) {
            return true;
        }
        let k = self.index([ix as usize, iy as usize, iz as usize]);
        (self.bits[k / 64] >> (k % 64)) & 1 == 1
    }

    fn is_set(&self, c: [usize; 3]) -> bool {
        let k = self.index(c);
        (self.bits[k / 64] >> (k % 64)) & 1 == 1
    }

    fn set(&mut self, c: [usize; 3]) {
        let k = self.index(c);
        self.bits[k / 64] |= 1u64 << (k % 64);
    }

    /// Sets one cell occupied (or free); out-of-grid cells are ignored. For editing and tests.
    pub fn set_cell(&mut self, c: [usize; 3], occupied: bool) {
        if (0..3).any(|i| c[i] >= self.dims[i]) {
            return;
        }
        let k = self.index(c);
        if occupied {
            self.bits[k / 64] |= 1u64 << (k % 64);
        } else {
            self.bits[k / 64] &= !(1u64 << (k % 64));
        }
    }

    /// The cell holding world point `p`, or `None` outside the grid.
    pub fn cell_of(&self, p: [f32; 3]) -> Option<[usize; 3]> {
        let mut c = [0usize; 3];
        for i in 0..3 {
            let f = ((p[i] - self.origin[i]) / self.cell).floor();
            if !(f >= 0.0 && (f as usize) < self.dims[i]) {
                return None;
            }
            c[i] = f as usize;
        }
        Some(c)
    }

    /// Centre of cell `c`, world frame.
    pub fn cell_center(&self, c: [usize; 3]) -> [f32; 3] {
        [0, 1, 2].map(|i| self.origin[i] + (c[i] as f32 + 0.5) * self.cell)
    }

    /// Occupancy at world point `p`: true outside the bounds, else the bit of its cell.
    #[inline]
    pub fn occupied_at(&self, p: [f32; 3]) -> bool {
        match (self.axis_cell(0, p[0]), self.axis_cell(1, p[1]), self.axis_cell(2, p[2])) {
            (Some(ix), Some(iy), Some(iz)) => {
                self.bit((iy * self.dims[2] + iz) * self.dims[0] + ix)
            }
            _ => true,
        }
    }

    /// The cell index along `axis` of coordinate `v`, or `None` when `v` lies outside the
    /// bounds or the grid on that axis. A point is inside the bounds and grid exactly when all
    /// three axes give `Some`, so lookups can be split by axis (as the voxel sampler does).
    #[inline]
    pub(crate) fn axis_cell(&self, axis: usize, v: f32) -> Option<usize> {
        if !(v >= self.bounds.min[axis] && v <= self.bounds.max[axis]) {
            return None;
        }
        let f = ((v - self.origin[axis]) / self.cell).floor();
        if f >= 0.0 && (f as usize) < self.dims[axis] { Some(f as usize) } else { None }
    }

    /// The bit at packed index `k` (see the module docs for the order).
    #[inline]
    pub(crate) fn bit(&self, k: usize) -> bool {
        (self.bits[k / 64] >> (k % 64)) & 1 == 1
    }

    /// The grid of the scene mirrored left/right (x negated), as the store mirrors motion:
    /// cell `ix` of the result is cell `nx - 1 - ix` of `self`, and the cell boundaries are
    /// mirrored too, so a point and its mirror read the same occupancy.
    pub fn mirrored_x(&self) -> OccupancyGrid {
        let nx = self.dims[0];
        let mut origin = self.origin;
        origin[0] = -(self.origin[0] + nx as f32 * self.cell);
        let mut bounds = self.bounds;
        bounds.min[0] = -self.bounds.max[0];
        bounds.max[0] = -self.bounds.min[0];
        let mut out = OccupancyGrid { origin, bounds, bits: vec![0; self.bits.len()], ..*self };
        for iy in 0..self.dims[1] {
            for iz in 0..self.dims[2] {
                for ix in 0..nx {
                    if self.is_set([ix, iy, iz]) {
                        out.set([nx - 1 - ix, iy, iz]);
                    }
                }
            }
        }
        out
    }

    /// Number of occupied cells.
    pub fn count_occupied(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Voxelises one mesh into the grid (surface cells, then interior by parity votes with a
    /// winding-number fallback).
    fn add_mesh(&mut self, m: &TriMesh, stats: &mut BuildStats) {
        let ab = m.aabb();
        let Some(win) = self.mesh_window(m, &ab) else {
            return;
        };
        // 1. Surface cells.
        self.mark_surface(m, &win, stats);
        if crate::query::is_room_shell(&ab, &self.bounds, self.cell) {
            stats.shells += 1;
            return;
        }
        // 2. Parity votes along x, y and z.
        let votes = parity_votes(m, &win);
        // 3. Decide each remaining cell.
        self.decide_interior(m, &win, &votes, stats);
    }

    /// The mesh's vertices in f64 and its cell range (its box, one cell of margin, clamped
    /// to the grid); `None` where the range is empty.
    fn mesh_window(&self, m: &TriMesh, ab: &Aabb) -> Option<MeshWindow> {
        let h = self.cell as f64;
        let o = self.origin.map(|v| v as f64);
        let verts: Vec<[f64; 3]> = m.vertices.iter().map(|v| v.map(|c| c as f64)).collect();
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for i in 0..3 {
            let a = ((ab.min[i] as f64 - o[i]) / h).floor() - 1.0;
            let b = ((ab.max[i] as f64 - o[i]) / h).floor() + 2.0;
            lo[i] = a.clamp(0.0, self.dims[i] as f64) as usize;
            hi[i] = b.clamp(0.0, self.dims[i] as f64) as usize;
            if lo[i] >= hi[i] {
                return None;
            }
        }
        let s = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        Some(MeshWindow { verts, o, h, lo, hi, s })
    }

    /// Sets every cell of the window that a triangle of `m` overlaps.
    fn mark_surface(&mut self, m: &TriMesh, win: &MeshWindow, stats: &mut BuildStats) {
        let (o, h) = (win.o, win.h);
        let half = 0.5 * h - 0.01 * h;
        for t in &m.triangles {
            let tri = win.triangle(t);
            let Some((clo, chi)) = win.triangle_cells(&tri) else {
                continue;
            };
            for iy in clo[1]..=chi[1] {
                for iz in clo[2]..=chi[2] {
                    for ix in clo[0]..=chi[0] {
                        let c = [
                            o[0] + (ix as f64 + 0.5) * h,
                            o[1] + (iy as f64 + 0.5) * h,
                            o[2] + (iz as f64 + 0.5) * h,
                        ];
                        if tri_box_overlap(c, half, &tri) {
                            self.set([ix, iy, iz]);
                            stats.surface_cells += 1;
                        }
                    }
                }
            }
        }
    }

    /// Decides each window cell not yet occupied (by the surface pass or an earlier mesh):
    /// by agreeing parity votes, else by the winding number (its evaluator built on first need).
    fn decide_interior(
        &mut self,
        m: &TriMesh,
        win: &MeshWindow,
        votes: &[u8],
        stats: &mut BuildStats,
    ) {
        let (o, h, lo, s) = (win.o, win.h, win.lo, win.s);
        let mut winding: Option<FastWinding> = None;
        for iy in 0..s[1] {
            for iz in 0..s[2] {
                for ix in 0..s[0] {
                    if self.is_set([lo[0] + ix, lo[1] + iy, lo[2] + iz]) {
                        continue;
                    }
                    let vote = votes[win.sub_index([ix, iy, iz])];
                    let voted = (0..3).filter(|a| vote & (1 << (2 * a)) != 0).count();
                    let inside = (0..3).filter(|a| vote & (1 << (2 * a + 1)) != 0).count();
                    let is_in = if voted >= 2 && (inside == 0 || inside == voted) {
                        inside > 0
                    } else {
                        let c = [
                            o[0] + ((lo[0] + ix) as f64 + 0.5) * h,
                            o[1] + ((lo[1] + iy) as f64 + 0.5) * h,
                            o[2] + ((lo[2] + iz) as f64 + 0.5) * h,
                        ];
                        stats.winding_evaluations += 1;
                        winding
                            .get_or_insert_with(|| {
                                FastWinding::new(win.verts.clone(), &m.triangles)
                            })
                            .eval(c)
                            .abs()
                            >= crate::query::WINDING_INSIDE
                    };
                    if is_in {
                        self.set([lo[0] + ix, lo[1] + iy, lo[2] + iz]);
                    }
                }
            }
        }
    }

    /// Serialises the grid: `GRID_MAGIC`, then little-endian `u32` version, `u32` nx, ny, nz,
    /// `f32` origin x, y, z, cell, floor_y, bounds min x, y, z, max x, y, z, then the packed
    /// bits as `u64` words (see the module docs for the bit order).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 + 16 + 44 + self.bits.len() * 8);
        out.extend_from_slice(GRID_MAGIC);
        out.extend_from_slice(&GRID_FORMAT_VERSION.to_le_bytes());
        for d in self.dims {
            out.extend_from_slice(&(d as u32).to_le_bytes());
        }
        let floats = [
            self.origin[0],
            self.origin[1],
            self.origin[2],
            self.cell,
            self.floor_y,
            self.bounds.min[0],
            self.bounds.min[1],
            self.bounds.min[2],
            self.bounds.max[0],
            self.bounds.max[1],
            self.bounds.max[2],
        ];
        for f in floats {
            out.extend_from_slice(&f.to_le_bytes());
        }
        for w in &self.bits {
            out.extend_from_slice(&w.to_le_bytes());
        }
        out
    }

    /// Parses bytes written by [`OccupancyGrid::to_bytes`]; `label` names the source in errors.
    pub fn from_bytes(bytes: &[u8], label: &str) -> Result<Self, SceneError> {
        let ferr = |what: String| SceneError::GridFormat { file: label.to_string(), what };
        const HEADER: usize = 8 + 4 + 12 + 44;
        if bytes.len() < HEADER {
            return Err(ferr(format!(
                "{} bytes, expected at least a {HEADER}-byte header",
                bytes.len()
            )));
        }
        if &bytes[..8] != GRID_MAGIC {
            return Err(ferr("missing magic 'LINGOOCC' at offset 0".into()));
        }
        let word = |off: usize| {
            u32::from_le_bytes([bytes[off], bytes[off + 1], bytes[off + 2], bytes[off + 3]])
        };
        let version = word(8);
        if version != GRID_FORMAT_VERSION {
            return Err(ferr(format!("format version {version}, expected {GRID_FORMAT_VERSION}")));
        }
        let dims = [word(12) as usize, word(16) as usize, word(20) as usize];
        let f: Vec<f32> = (0..11).map(|i| f32::from_bits(word(24 + 4 * i))).collect();
        let bounds = Aabb { min: [f[5], f[6], f[7]], max: [f[8], f[9], f[10]] };
        // Check the payload length against the header's dims before allocating anything.
        let body = &bytes[HEADER..];
        let n_words = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]))
            .map(|n| n.div_ceil(64))
            .filter(|&w| w.checked_mul(8) == Some(body.len()))
            .ok_or_else(|| {
                ferr(format!("{} payload bytes do not match the header dims {dims:?}", body.len()))
            })?;
        let grid = Self::empty(bounds, f[4], f[3]).map_err(|e| ferr(format!("header: {e}")))?;
        if grid.dims != dims || grid.origin != [f[0], f[1], f[2]] {
            return Err(ferr(format!(
                "header dims {dims:?} / origin {:?} disagree with bounds and cell (expected {:?} / {:?})",
                [f[0], f[1], f[2]],
                grid.dims,
                grid.origin
            )));
        }
        if grid.bits.len() != n_words {
            return Err(ferr(format!(
                "{} payload bytes, expected {} ({} u64 words)",
                body.len(),
                n_words * 8,
                n_words
            )));
        }
        let bits = body
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        Ok(OccupancyGrid { bits, ..grid })
    }

    /// Writes the grid to `path` in the [`OccupancyGrid::to_bytes`] format.
    pub fn save(&self, path: &Path) -> Result<(), SceneError> {
        std::fs::write(path, self.to_bytes()).map_err(|source| SceneError::Io {
            file: path.to_path_buf(),
            what: "writing occupancy grid",
            source,
        })
    }

    /// Reads a grid written by [`OccupancyGrid::save`].
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
            file: path.to_path_buf(),
            what: "reading occupancy grid",
            source,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }
}

/// Canonical 2D edge function: computed from the lexicographically smaller endpoint so that two
/// triangles sharing an edge get bitwise the same value; returns (value for the canonical
/// direction, +1/−1 if `p→q` is / is not the canonical direction).
#[inline]
fn edge_canon(p: [f64; 2], q: [f64; 2], x: [f64; 2]) -> (f64, f64) {
    let (s, t, sign) = if (p[0], p[1]) <= (q[0], q[1]) { (p, q, 1.0) } else { (q, p, -1.0) };
    ((t[0] - s[0]) * (x[1] - s[1]) - (t[1] - s[1]) * (x[0] - s[0]), sign)
}

/// One mesh's part of the grid while it is voxelised: its vertices in f64 and the cell
/// range `lo..hi` (size `s`) of its box, with the grid origin `o` and cell size `h`.
struct MeshWindow {
    verts: Vec<[f64; 3]>,
    o: [f64; 3],
    h: f64,
    lo: [usize; 3],
    hi: [usize; 3],
    s: [usize; 3],
}

impl MeshWindow {
    /// The corners of triangle `t`.
    fn triangle(&self, t: &[u32; 3]) -> [[f64; 3]; 3] {
        [self.verts[t[0] as usize], self.verts[t[1] as usize], self.verts[t[2] as usize]]
    }

    /// The inclusive cell range of the triangle's box within the window, if any.
    fn triangle_cells(&self, tri: &[[f64; 3]; 3]) -> Option<([usize; 3], [usize; 3])> {
        let (o, h) = (self.o, self.h);
        let mut clo = [0usize; 3];
        let mut chi = [0usize; 3];
        for i in 0..3 {
            let mn = tri[0][i].min(tri[1][i]).min(tri[2][i]);
            let mx = tri[0][i].max(tri[1][i]).max(tri[2][i]);
            let a = ((mn - o[i]) / h).floor().max(self.lo[i] as f64);
            let b = ((mx - o[i]) / h).floor().min(self.hi[i] as f64 - 1.0);
            if a > b {
                return None;
            }
            clo[i] = a as usize;
            chi[i] = b as usize;
        }
        Some((clo, chi))
    }

    /// Index of window cell `c` (window coordinates) in the vote array.
    fn sub_index(&self, c: [usize; 3]) -> usize {
        let s = self.s;
        (c[1] * s[2] + c[2]) * s[0] + c[0]
    }
}

/// Parity votes of every window cell along x, y and z: per cell, bit 2a = axis a voted,
/// bit 2a+1 = it voted inside.
fn parity_votes(m: &TriMesh, win: &MeshWindow) -> Vec<u8> {
    let s = win.s;
    let mut votes = vec![0u8; s[0] * s[1] * s[2]];
    let mut crossings: Vec<(u32, f64)> = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        crossings.clear();
        for t in &m.triangles {
            let tri = win.triangle(t);
            ray_crossings(&tri, axis, u, v, win.o, win.h, win.lo, s, &mut crossings);
        }
        crossings.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        vote_axis(win, axis, &crossings, &mut votes);
    }
    votes
}

/// Records the votes along `axis` from the sorted ray `crossings`: a ray with an even count
/// votes inside where an odd number lie before the cell centre; a ray with none votes outside.
fn vote_axis(win: &MeshWindow, axis: usize, crossings: &[(u32, f64)], votes: &mut [u8]) {
    let (o, h, lo, s) = (win.o, win.h, win.lo, win.s);
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let cell = |ia: usize, iu: usize, iv: usize| {
        let mut c = [0usize; 3];
        c[axis] = ia;
        c[u] = iu;
        c[v] = iv;
        win.sub_index(c)
    };
    // Rays without crossings vote "outside" for all their cells.
    let mut has_crossing = vec![false; s[u] * s[v]];
    let mut k = 0;
    while k < crossings.len() {
        let ray = crossings[k].0;
        let mut e = k;
        while e < crossings.len() && crossings[e].0 == ray {
            e += 1;
        }
        has_crossing[ray as usize] = true;
        let (iu, iv) = (ray as usize % s[u], ray as usize / s[u]);
        if (e - k) % 2 == 0 {
            let ts = &crossings[k..e];
            for ia in 0..s[axis] {
                let ca = o[axis] + ((lo[axis] + ia) as f64 + 0.5) * h;
                // Inside when an odd number of crossings lie before the centre.
                let before = ts.partition_point(|c| c.1 < ca);
                let idx = cell(ia, iu, iv);
                votes[idx] |= 1 << (2 * axis);
                if before % 2 == 1 {
                    votes[idx] |= 1 << (2 * axis + 1);
                }
            }
        }
        k = e;
    }
    for (ray, _) in has_crossing.iter().enumerate().filter(|(_, h)| !**h) {
        let (iu, iv) = (ray % s[u], ray / s[u]);
        for ia in 0..s[axis] {
            votes[cell(ia, iu, iv)] |= 1 << (2 * axis);
        }
    }
}

/// Pushes `(ray id, coordinate along axis)` for every cell-centre ray along `axis` that passes
/// through the triangle's projection. Ray id = `iv * s[u] + iu` in sub-box cells.
#[allow(clippy::too_many_arguments)]
fn ray_crossings(
    tri: &[[f64; 3]; 3],
    axis: usize,
    u: usize,
    v: usize,
    o: [f64; 3],
    h: f64,
    lo: [usize; 3],
    s: [usize; 3],
    out: &mut Vec<(u32, f64)>,
) {
    let p = tri.map(|q| [q[u], q[v]]);
    let area =
        (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let orient = area.signum();
    let range = |k: usize, ax: usize| {
        let mn = p[0][k].min(p[1][k]).min(p[2][k]);
        let mx = p[0][k].max(p[1][k]).max(p[2][k]);
        // Sub-box ray indices whose centre lies in [mn, mx].
        let a = ((mn - o[ax]) / h - 0.5).ceil() - lo[ax] as f64;
        let b = ((mx - o[ax]) / h - 0.5).floor() - lo[ax] as f64;
        let a = a.max(0.0);
        let b = b.min(s[ax] as f64 - 1.0);
        (a, b)
    };
    let (ua, ub) = range(0, u);
    let (va, vb) = range(1, v);
    if ua > ub || va > vb {
        return;
    }
    for iv in va as usize..=vb as usize {
        let cv = o[v] + ((lo[v] + iv) as f64 + 0.5) * h;
        for iu in ua as usize..=ub as usize {
            let cu = o[u] + ((lo[u] + iu) as f64 + 0.5) * h;
            let x = [cu, cv];
            let mut w = [0.0f64; 3];
            let mut inside = true;
            for e in 0..3 {
                // Edge opposite vertex e: from vertex e+1 to e+2.
                let (a, b, c) = (p[(e + 1) % 3], p[(e + 2) % 3], p[e]);
                let (val, sign) = edge_canon(a, b, x);
                let we = val * sign * orient;
                if we < 0.0 {
                    inside = false;
                    break;
                }
                if we == 0.0 {
                    // On the edge line: count the edge for the triangle lying to the left of the
                    // canonical direction only, so the neighbour across the edge does not.
                    let (side, _) = edge_canon(a, b, c);
                    if side <= 0.0 {
                        inside = false;
                        break;
                    }
                }
                w[e] = we;
            }
            if !inside {
                continue;
            }
            let sum = w[0] + w[1] + w[2];
            let t = if sum > 0.0 {
                (w[0] * tri[0][axis] + w[1] * tri[1][axis] + w[2] * tri[2][axis]) / sum
            } else {
                (tri[0][axis] + tri[1][axis] + tri[2][axis]) / 3.0
            };
            out.push(((iv * s[u] + iu) as u32, t));
        }
    }
}

/// Triangle / axis-aligned box overlap by the separating axis theorem (Akenine-Möller 2001):
/// box centre `c`, half edge `half`.
fn tri_box_overlap(c: [f64; 3], half: f64, tri: &[[f64; 3]; 3]) -> bool {
    let v = tri.map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
    let e = [sub3(v[1], v[0]), sub3(v[2], v[1]), sub3(v[0], v[2])];
    // Box face normals.
    for ((&a, &b), &c) in v[0].iter().zip(&v[1]).zip(&v[2]) {
        if a.min(b).min(c) > half || a.max(b).max(c) < -half {
            return false;
        }
    }
    // Triangle normal.
    let n = cross3(e[0], e[1]);
    let d = dot3(n, v[0]);
    let r = half * (n[0].abs() + n[1].abs() + n[2].abs());
    if d.abs() > r {
        return false;
    }
    // Edge × box-axis cross products.
    for ed in &e {
        for i in 0..3 {
            let mut axis = [0.0; 3];
            axis[i] = 1.0;
            let a = cross3(axis, *ed);
            let p = [dot3(a, v[0]), dot3(a, v[1]), dot3(a, v[2])];
            let mn = p[0].min(p[1]).min(p[2]);
            let mx = p[0].max(p[1]).max(p[2]);
            let r = half * (a[0].abs() + a[1].abs() + a[2].abs());
            if mn > r || mx < -r {
                return false;
            }
        }
    }
    true
}

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
