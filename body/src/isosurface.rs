//! Surface nets: a closed triangle mesh from signed-distance samples on a regular grid
//! (inside where the value is negative). Used to mesh the built-in body.

/// A sampled scalar field on a regular grid; sample (x, y, z) sits at `origin + h * (x, y, z)`.
pub(crate) struct Field {
    /// Samples per axis.
    pub n: [usize; 3],
    /// Position of sample (0, 0, 0).
    pub origin: [f64; 3],
    /// Grid spacing.
    pub h: f64,
    /// Values, x fastest.
    pub values: Vec<f64>,
}

/// The mesh from [`surface_nets`]: one vertex per surface cell, quads split into triangles.
pub(crate) struct NetMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from outside (positive side).
    pub faces: Vec<[u32; 3]>,
}

impl Field {
    fn at(&self, x: usize, y: usize, z: usize) -> f64 {
        self.values[x + self.n[0] * (y + self.n[1] * z)]
    }
}

const NONE: u32 = u32::MAX;

/// The corners of a cell, as offsets from its lowest sample.
const CORNERS: [[usize; 3]; 8] =
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]];

/// The twelve edges of a cell, as pairs of indices into [`CORNERS`].
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// One vertex per surface cell and the index that finds it from the cell.
struct CellVertices {
    /// Vertex index of each cell (x fastest), or [`NONE`] where the surface does not cross.
    cell_vertex: Vec<u32>,
    /// Vertex positions.
    vertices: Vec<[f64; 3]>,
    /// The cell of each vertex.
    cells: Vec<[usize; 3]>,
}

/// Meshes the zero level set. `adjust` may move vertex positions (given their cells) before
/// the quads are triangulated (the body generator uses it to make the mesh exactly symmetric).
pub(crate) fn surface_nets(
    field: &Field,
    adjust: impl FnOnce(&mut [[f64; 3]], &[[usize; 3]]),
) -> NetMesh {
    let mut cv = cell_vertices(field);
    adjust(&mut cv.vertices, &cv.cells);
    let faces = quad_faces(field, &cv);
    NetMesh { vertices: cv.vertices, faces }
}

/// Places a vertex in every cell the surface crosses, at the mean of its edge crossings.
fn cell_vertices(field: &Field) -> CellVertices {
    let [nx, ny, nz] = field.n;
    let (cx, cy) = (nx - 1, ny - 1);
    let mut cv = CellVertices {
        cell_vertex: vec![NONE; (nx - 1) * (ny - 1) * (nz - 1)],
        vertices: Vec::new(),
        cells: Vec::new(),
    };
    for z in 0..nz - 1 {
        for y in 0..ny - 1 {
            for x in 0..nx - 1 {
                let vals = CORNERS.map(|c| field.at(x + c[0], y + c[1], z + c[2]));
                let inside = vals.iter().filter(|&&v| v < 0.0).count();
                if inside == 0 || inside == 8 {
                    continue;
                }
                let local = mean_crossing(&vals);
                let p = [
                    field.origin[0] + field.h * (x as f64 + local[0]),
                    field.origin[1] + field.h * (y as f64 + local[1]),
                    field.origin[2] + field.h * (z as f64 + local[2]),
                ];
                cv.cell_vertex[x + cx * (y + cy * z)] = cv.vertices.len() as u32;
                cv.vertices.push(p);
                cv.cells.push([x, y, z]);
            }
        }
    }
    cv
}

/// The mean, in cell units, of the points where the surface crosses the cell's edges
/// (linear interpolation of the corner values `vals`).
fn mean_crossing(vals: &[f64; 8]) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let mut count = 0.0;
    for &(a, b) in &EDGES {
        let (va, vb) = (vals[a], vals[b]);
        if (va < 0.0) != (vb < 0.0) {
            let t = va / (va - vb);
            for k in 0..3 {
                let ca = CORNERS[a][k] as f64;
                let cb = CORNERS[b][k] as f64;
                sum[k] += ca + t * (cb - ca);
            }
            count += 1.0;
        }
    }
    sum.map(|s| s / count)
}

/// Two triangles for every sample edge with a sign change, joining the four cells around it.
fn quad_faces(field: &Field, cv: &CellVertices) -> Vec<[u32; 3]> {
    let [nx, ny, nz] = field.n;
    let mut faces = Vec::new();
    for z in 1..nz - 1 {
        for y in 1..ny - 1 {
            for x in 1..nx - 1 {
                let p = [x, y, z];
                // edges along each axis a starting at this sample
                for a in 0..3 {
                    if let Some(quad) = edge_quad(field, cv, p, a) {
                        split_quad(&cv.vertices, quad, &mut faces);
                    }
                }
            }
        }
    }
    faces
}

/// The quad of cell vertices around the edge from sample `p` along axis `a`, wound
/// counter-clockwise seen from outside; `None` without a sign change or a missing cell.
fn edge_quad(field: &Field, cv: &CellVertices, p: [usize; 3], a: usize) -> Option<[u32; 4]> {
    let (cx, cy) = (field.n[0] - 1, field.n[1] - 1);
    let cell_id = |x: usize, y: usize, z: usize| cv.cell_vertex[x + cx * (y + cy * z)];
    let v0 = field.at(p[0], p[1], p[2]);
    let mut q = p;
    q[a] += 1;
    if q[a] >= field.n[a] {
        return None;
    }
    let v1 = field.at(q[0], q[1], q[2]);
    if (v0 < 0.0) == (v1 < 0.0) {
        return None;
    }
    // (a, b, c) cyclic
    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
    let cell = |db: usize, dc: usize| {
        let mut k = p;
        k[b] = k[b] + db - 1;
        k[c] = k[c] + dc - 1;
        cell_id(k[0], k[1], k[2])
    };
    let mut quad = [cell(0, 0), cell(1, 0), cell(1, 1), cell(0, 1)];
    if quad.contains(&NONE) {
        return None;
    }
    if v0 >= 0.0 {
        // outside at p: the normal points to -a
        quad.reverse();
    }
    Some(quad)
}

/// Splits a quad into two triangles along its shorter diagonal.
fn split_quad(vertices: &[[f64; 3]], quad: [u32; 4], faces: &mut Vec<[u32; 3]>) {
    let d = |i: u32, j: u32| {
        let (u, w) = (vertices[i as usize], vertices[j as usize]);
        (u[0] - w[0]).powi(2) + (u[1] - w[1]).powi(2) + (u[2] - w[2]).powi(2)
    };
    if d(quad[0], quad[2]) <= d(quad[1], quad[3]) {
        faces.push([quad[0], quad[1], quad[2]]);
        faces.push([quad[0], quad[2], quad[3]]);
    } else {
        faces.push([quad[0], quad[1], quad[3]]);
        faces.push([quad[1], quad[2], quad[3]]);
    }
}
