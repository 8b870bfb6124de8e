//! Preview images for people: the dual voxel grids as tiled height slices, and a top-down map
//! of a whole scene. Images are plain RGB8 buffers; the caller encodes them (PNG).
//!
//! # Voxel tiles ([`voxel_tiles`])
//!
//! Two panels, current above predictive, each starting with a letter (`C` / `P`). A panel
//! holds the 32 height slices in 8 columns × 4 rows, from the lowest (slice 0, top left) to
//! the highest (slice 31, bottom right), each upscaled ×6 with a 2 px gap and an 8 px strip
//! above it in the slice's height colour with its index. In every slice the body's forward
//! points **up** the image and its **left is on the left** (as seen from above): image column
//! `31 − l`, image row `31 − f`. Occupied voxels take the height colour (blue low, red high);
//! free ones are dark grey; a grey dot marks the grid's centre.
//!
//! # Top-down map ([`top_down`])
//!
//! Seen from above with +X to the right and +Z down the image (a right-handed view from +Y).
//! Each column of the occupancy grid is coloured by the height of its highest occupied cell
//! above the floor (blue low to red at 1.6 m and above; hill-shaded so that edges read), the bare floor is
//! light grey, and where a walkable map is given its blocked but unoccupied cells are tinted
//! red. Overlays: the two voxel boxes as rotated rectangles (current white, predictive
//! orange), a path (blue), the pelvis (red disc with a heading tick) and the goal (green cross).

use crate::grid::OccupancyGrid;
use crate::voxel::{DualVoxels, VOXEL_RES, VoxelGrid, heading_axes};
use crate::walkable::WalkableMap;

/// An RGB8 image, rows top to bottom, `rgb.len() == width * height * 3`.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixels, 3 bytes each, row-major from the top-left.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A `width × height` image filled with `color`.
    pub fn new(width: usize, height: usize, color: [u8; 3]) -> Image {
        let mut rgb = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            rgb.extend_from_slice(&color);
        }
        Image { width, height, rgb }
    }

    /// The pixel at `(x, y)`, or `None` outside.
    pub fn pixel(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x < self.width && y < self.height {
            let k = (y * self.width + x) * 3;
            Some([self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]])
        } else {
            None
        }
    }

    /// Sets a pixel; coordinates outside the image are ignored (drawing clips).
    pub fn put(&mut self, x: isize, y: isize, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let k = (y as usize * self.width + x as usize) * 3;
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }

    fn fill_rect(&mut self, x: isize, y: isize, w: isize, h: isize, c: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.put(xx, yy, c);
            }
        }
    }

    /// A line of width `thick` pixels (Bresenham, square pen).
    /// Draws a line `thick` pixels wide from `a` to `b` (pixel coordinates).
    pub fn line(&mut self, a: [f32; 2], b: [f32; 2], thick: isize, c: [u8; 3]) {
        let (mut x0, mut y0) = (a[0].round() as isize, a[1].round() as isize);
        let (x1, y1) = (b[0].round() as isize, b[1].round() as isize);
        let dx = (x1 - x0).abs();
        let dy = -(y1 - y0).abs();
        let sx = if x0 < x1 { 1 } else { -1 };
        let sy = if y0 < y1 { 1 } else { -1 };
        let mut err = dx + dy;
        let r = thick / 2;
        for _ in 0..=(dx - dy + 1) {
            self.fill_rect(x0 - r, y0 - r, thick, thick, c);
            if x0 == x1 && y0 == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x0 += sx;
            }
            if e2 <= dx {
                err += dx;
                y0 += sy;
            }
        }
    }

    /// Fills a disc of radius `r` pixels at `c`.
    pub fn disc(&mut self, c: [f32; 2], r: f32, col: [u8; 3]) {
        let ri = r.ceil() as isize;
        let (cx, cy) = (c[0].round() as isize, c[1].round() as isize);
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f32) <= r * r {
                    self.put(cx + dx, cy + dy, col);
                }
            }
        }
    }

    /// Draws a 3×5-pixel glyph (digits, `C`, `P`) scaled by `s`.
    fn glyph(&mut self, ch: char, x: isize, y: isize, s: isize, c: [u8; 3]) {
        let rows: [u8; 5] = match ch {
            '0' => [7, 5, 5, 5, 7],
            '1' => [2, 6, 2, 2, 7],
            '2' => [7, 1, 7, 4, 7],
            '3' => [7, 1, 7, 1, 7],
            '4' => [5, 5, 7, 1, 1],
            '5' => [7, 4, 7, 1, 7],
            '6' => [7, 4, 7, 5, 7],
            '7' => [7, 1, 1, 1, 1],
            '8' => [7, 5, 7, 5, 7],
            '9' => [7, 5, 7, 1, 7],
            'C' => [7, 4, 4, 4, 7],
            'P' => [7, 5, 7, 4, 4],
            _ => [0; 5],
        };
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    self.fill_rect(x + col * s, y + r as isize * s, s, s, c);
                }
            }
        }
    }

    fn text(&mut self, t: &str, x: isize, y: isize, s: isize, c: [u8; 3]) {
        for (i, ch) in t.chars().enumerate() {
            self.glyph(ch, x + i as isize * 4 * s, y, s, c);
        }
    }
}

/// Colour ramp for `t` in [0, 1]: blue, cyan, green, yellow, red.
pub fn height_color(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) * 4.0;
    let (a, b, f) = match t {
        x if x < 1.0 => ([40.0, 60.0, 220.0], [40.0, 200.0, 230.0], x),
        x if x < 2.0 => ([40.0, 200.0, 230.0], [60.0, 200.0, 70.0], x - 1.0),
        x if x < 3.0 => ([60.0, 200.0, 70.0], [240.0, 220.0, 50.0], x - 2.0),
        x => ([240.0, 220.0, 50.0], [220.0, 50.0, 40.0], (x - 3.0).min(1.0)),
    };
    [0, 1, 2].map(|i| (a[i] + (b[i] - a[i]) * f) as u8)
}

/// Height (above the floor) that takes the top of the colour ramp in [`top_down`], metres.
pub const TOP_DOWN_MAX_HEIGHT: f32 = 1.6;

const SCALE: usize = 6;
const GAP: usize = 2;
const STRIP: usize = 8;
const HEADER: usize = 14;
const COLS: usize = 8;
const ROWS: usize = 4;

fn panel_size() -> (usize, usize) {
    let tile = VOXEL_RES * SCALE;
    (COLS * tile + (COLS + 1) * GAP, HEADER + ROWS * (STRIP + tile) + (ROWS + 1) * GAP)
}

/// The dual voxel grids as tiled height slices (see the module docs for the layout).
pub fn voxel_tiles(dual: &DualVoxels) -> Image {
    let (pw, ph) = panel_size();
    let mut img = Image::new(pw, 2 * ph + 6, [12, 12, 12]);
    draw_panel(&mut img, &dual.current, 0, 'C');
    draw_panel(&mut img, &dual.predictive, ph + 6, 'P');
    img
}

fn draw_panel(img: &mut Image, g: &VoxelGrid, y0: usize, letter: char) {
    let tile = VOXEL_RES * SCALE;
    img.glyph(letter, GAP as isize, y0 as isize + 2, 2, [255, 255, 255]);
    for h in 0..VOXEL_RES {
        let (col, row) = (h % COLS, h / COLS);
        let x = GAP + col * (tile + GAP);
        let y = y0 + HEADER + GAP + row * (STRIP + tile + GAP);
        let hc = height_color(h as f32 / (VOXEL_RES - 1) as f32);
        img.fill_rect(x as isize, y as isize, tile as isize, STRIP as isize - 1, hc);
        img.text(&h.to_string(), x as isize + 2, y as isize + 1, 1, [0, 0, 0]);
        let ty = y + STRIP;
        for f in 0..VOXEL_RES {
            for l in 0..VOXEL_RES {
                let c = if g.get(h, f, l) != 0 { hc } else { [38, 38, 38] };
                let px = x + (VOXEL_RES - 1 - l) * SCALE;
                let py = ty + (VOXEL_RES - 1 - f) * SCALE;
                img.fill_rect(px as isize, py as isize, SCALE as isize, SCALE as isize, c);
            }
        }
        let mid = (tile / 2) as isize;
        img.fill_rect(x as isize + mid - 1, ty as isize + mid - 1, 2, 2, [150, 150, 150]);
    }
}

/// What to draw over the top-down map.
#[derive(Debug, Clone, Copy, Default)]
pub struct TopDownOverlay<'a> {
    /// The voxel boxes to outline.
    pub dual: Option<&'a DualVoxels>,
    /// Pelvis position and heading (degrees), drawn as a disc with a heading tick.
    pub pelvis: Option<([f32; 3], f32)>,
    /// Goal position.
    pub goal: Option<[f32; 3]>,
    /// A path to draw as a polyline.
    pub path: &'a [[f32; 3]],
}

/// A top-down map of the scene, `px_per_cell` pixels per grid cell (see the module docs).
pub fn top_down(
    grid: &OccupancyGrid,
    walkable: Option<&WalkableMap>,
    overlay: &TopDownOverlay<'_>,
    px_per_cell: usize,
) -> Image {
    let s = px_per_cell.max(1);
    let [nx, ny, nz] = grid.dims();
    let (o, h, floor) = (grid.origin(), grid.cell(), grid.floor_y());
    // Highest occupied height above the floor per column (None when the column is free above
    // the floor clearance), plus whether anything lies at floor level.
    let clear = floor + 0.05;
    let mut top = vec![None::<f32>; nx * nz];
    let mut low = vec![false; nx * nz];
    for iz in 0..nz {
        for ix in 0..nx {
            for iy in (0..ny).rev() {
                if grid.cell_occupied(ix as isize, iy as isize, iz as isize) {
                    let cy = o[1] + (iy as f32 + 0.5) * h;
                    if cy >= clear {
                        top[iz * nx + ix] = Some(cy - floor);
                    } else {
                        low[iz * nx + ix] = true;
                    }
                    break;
                }
            }
        }
    }
    let mut img = Image::new(nx * s, nz * s, [0, 0, 0]);
    for iz in 0..nz {
        for ix in 0..nx {
            let k = iz * nx + ix;
            let c = match top[k] {
                Some(t) => {
                    let base = height_color(t / TOP_DOWN_MAX_HEIGHT);
                    let prev = if ix > 0 && iz > 0 { top[k - nx - 1].unwrap_or(0.0) } else { t };
                    let shade = (1.0 + 8.0 * (t - prev)).clamp(0.55, 1.35);
                    base.map(|v| (v as f32 * shade).min(255.0) as u8)
                }
                None => {
                    let blocked =
                        walkable.is_some_and(|w| w.nx == nx && w.nz == nz && w.blocked[k]);
                    match (low[k], blocked) {
                        (true, true) => [190, 150, 150],
                        (true, false) => [190, 190, 180],
                        (false, true) => [225, 180, 180],
                        (false, false) => [228, 228, 220],
                    }
                }
            };
            img.fill_rect((ix * s) as isize, (iz * s) as isize, s as isize, s as isize, c);
        }
    }
    let to_px = |x: f32, z: f32| [(x - o[0]) / h * s as f32, (z - o[2]) / h * s as f32];
    let thick = (s as isize).clamp(1, 3);
    if overlay.path.len() >= 2 {
        for w in overlay.path.windows(2) {
            img.line(to_px(w[0][0], w[0][2]), to_px(w[1][0], w[1][2]), thick, [40, 80, 230]);
        }
    }
    if let Some(d) = overlay.dual {
        for (g, c) in [(&d.predictive, [255, 150, 30]), (&d.current, [255, 255, 255])] {
            let f = g.footprint();
            for i in 0..4 {
                let (a, b) = (f[i], f[(i + 1) % 4]);
                img.line(to_px(a[0], a[1]), to_px(b[0], b[1]), thick, c);
            }
            // A tick on the front edge shows the heading.
            let (fw, _) = heading_axes(g.heading_deg);
            let front = [0.5 * (f[1][0] + f[2][0]), 0.5 * (f[1][1] + f[2][1])];
            let tip = [front[0] + 0.1 * fw[0], front[1] + 0.1 * fw[1]];
            img.line(to_px(front[0], front[1]), to_px(tip[0], tip[1]), thick, c);
        }
    }
    if let Some(g) = overlay.goal {
        let p = to_px(g[0], g[2]);
        let r = 6.0 * s as f32;
        img.line([p[0] - r, p[1] - r], [p[0] + r, p[1] + r], thick + 1, [20, 160, 40]);
        img.line([p[0] - r, p[1] + r], [p[0] + r, p[1] - r], thick + 1, [20, 160, 40]);
    }
    if let Some((p, hd)) = overlay.pelvis {
        let c = to_px(p[0], p[2]);
        let (fw, _) = heading_axes(hd);
        let tip = to_px(p[0] + 0.3 * fw[0], p[2] + 0.3 * fw[1]);
        img.line(c, tip, thick + 1, [200, 20, 20]);
        img.disc(c, 5.0 * s as f32, [200, 20, 20]);
    }
    img
}
