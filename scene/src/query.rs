//! Point queries against a scene: occupancy, closest surface point, signed distance, ray casts.
//!
//! # Method
//!
//! * **Distance** is the Euclidean distance to the closest surface point, found by parry3d's
//!   BVH-accelerated closest-point projection on each mesh (meshes whose bounding box is
//!   farther than the best distance so far are skipped). It needs no watertightness.
//! * **Inside/outside** uses the **generalized winding number** (Jacobson, Kavan and
//!   Sorkine-Hornung, "Robust Inside-Outside Segmentation using Generalized Winding Numbers",
//!   SIGGRAPH 2013): `w(p) = Σ Ω_t(p) / 4π`, the sum of the signed solid angles that the
//!   triangles subtend at `p` (each by the formula of Van Oosterom and Strackee, 1983). For a
//!   closed, consistently oriented mesh `w` is 1 inside and 0 outside; holes, open backs and
//!   duplicated faces only perturb it smoothly, so thresholding at 0.5 still separates inside
//!   from outside. Each mesh is judged on its own and `|w|` is used, so a mesh whose faces
//!   all point inwards (common in OBJ exports) still counts as solid. A point outside a
//!   mesh's bounding box is outside that mesh.
//! * **The scene's bounds** (the room interior of the spec) close the scene: every point
//!   outside them counts as occupied, and the signed distance is that of the union of the
//!   meshes' solids and the complement of the bounds.
//! * **Room shells**: a mesh that spans the bounds horizontally (see [`is_room_shell`]) is the
//!   room itself; it counts for distances but never encloses "inside" space.
//!
//! Signs: negative inside (occupied), positive in free space.

use parry3d::math::Vector;
use parry3d::query::{PointQuery, Ray, RayCast};

use crate::error::SceneError;
use crate::mesh::{Aabb, TriMesh};

/// Winding-number threshold above which a point is inside a mesh.
pub const WINDING_INSIDE: f64 = 0.5;

/// One mesh prepared for queries.
struct QueryMesh {
    name: String,
    aabb: Aabb,
    parry: parry3d::shape::TriMesh,
    winding: FastWinding,
    /// A room shell (see [`is_room_shell`]): counts for distances, not for inside tests.
    shell: bool,
}

/// A scene prepared for point and ray queries (meshes with their BVHs, and the bounds).
pub struct SceneQuery {
    bounds: Aabb,
    meshes: Vec<QueryMesh>,
}

/// The closest surface point to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// The surface point, world frame.
    pub point: [f32; 3],
    /// Distance from the query point to it, metres.
    pub distance: f32,
    /// Index of the mesh it lies on, in the order given to [`SceneQuery::new`].
    pub mesh: usize,
}

/// Generalized winding number of `p` with respect to a triangle mesh (1 inside a closed,
/// outward-oriented mesh, 0 outside, −1 inside an inward-oriented one; fractional near holes).
pub fn winding_number(mesh: &TriMesh, p: [f32; 3]) -> f64 {
    let p = [p[0] as f64, p[1] as f64, p[2] as f64];
    let mut sum = 0.0;
    for t in &mesh.triangles {
        let v = |i: u32| {
            let q = mesh.vertices.get(i as usize).copied().unwrap_or([f32::NAN; 3]);
            [q[0] as f64, q[1] as f64, q[2] as f64]
        };
        let s = solid_angle(v(t[0]), v(t[1]), v(t[2]), p);
        if s.is_finite() {
            sum += s;
        }
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// Winding number over f64 vertex data, as [`winding_number`].
#[allow(dead_code)]
pub(crate) fn winding_number_f64(
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    p: [f64; 3],
) -> f64 {
    let mut sum = 0.0;
    for t in triangles {
        let (Some(&a), Some(&b), Some(&c)) =
            (vertices.get(t[0] as usize), vertices.get(t[1] as usize), vertices.get(t[2] as usize))
        else {
            continue;
        };
        let s = solid_angle(a, b, c, p);
        if s.is_finite() {
            sum += s;
        }
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// Opening-angle factor of the far-field approximation: a cluster is approximated by its
/// dipole when the query point is farther than `FAR_FIELD_BETA ×` its radius.
const FAR_FIELD_BETA: f64 = 3.0;

/// One spatial cluster of triangles with its far-field (dipole) summary.
#[derive(Debug, Clone)]
struct Cluster {
    start: usize,
    end: usize,
    center: [f64; 3],
    area_normal: [f64; 3],
    radius: f64,
}

/// Generalized winding number of one mesh, accelerated as in Barill et al. ("Fast Winding
/// Numbers for Soups and Clouds", 2018) with a single level: triangles are bucketed into
/// spatial clusters; a cluster far from the query point (distance > β·radius) contributes its
/// first-order dipole term `N·(c − p) / (4π |c − p|³)` (N the sum of area-weighted normals),
/// near clusters are summed exactly.
#[derive(Debug, Clone)]
pub(crate) struct FastWinding {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    clusters: Vec<Cluster>,
}

impl FastWinding {
    /// Prepares a mesh (indices must be in range; out-of-range triangles are dropped).
    pub(crate) fn new(vertices: Vec<[f64; 3]>, triangles: &[[u32; 3]]) -> FastWinding {
        let nv = vertices.len() as u32;
        let tris: Vec<[u32; 3]> =
            triangles.iter().copied().filter(|t| t.iter().all(|&i| i < nv)).collect();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &vertices {
            for i in 0..3 {
                lo[i] = lo[i].min(v[i]);
                hi[i] = hi[i].max(v[i]);
            }
        }
        let target = (tris.len() / 32).clamp(1, 4096) as f64;
        let k = target.cbrt().ceil().max(1.0) as usize;
        let centroid = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            [0, 1, 2].map(|i| (a[i] + b[i] + c[i]) / 3.0)
        };
        let bucket = |t: &[u32; 3]| {
            let c = centroid(t);
            let mut idx = 0usize;
            for i in 0..3 {
                let ext = (hi[i] - lo[i]).max(1e-12);
                let b = (((c[i] - lo[i]) / ext * k as f64) as usize).min(k - 1);
                idx = idx * k + b;
            }
            idx
        };
        let mut keyed: Vec<(usize, [u32; 3])> = tris.iter().map(|t| (bucket(t), *t)).collect();
        keyed.sort_unstable_by_key(|e| e.0);
        let triangles: Vec<[u32; 3]> = keyed.iter().map(|e| e.1).collect();
        let mut clusters = Vec::new();
        let mut s = 0;
        while s < keyed.len() {
            let mut e = s;
            while e < keyed.len() && keyed[e].0 == keyed[s].0 {
                e += 1;
            }
            let mut n = [0.0; 3];
            let mut wc = [0.0; 3];
            let mut area = 0.0;
            let mut mean = [0.0; 3];
            for t in &triangles[s..e] {
                let [a, b, c] = t.map(|i| vertices[i as usize]);
                let an = cross(sub(b, a), sub(c, a));
                let ar = 0.5 * norm(an);
                let ct = centroid(t);
                for i in 0..3 {
                    n[i] += 0.5 * an[i];
                    wc[i] += ar * ct[i];
                    mean[i] += ct[i];
                }
                area += ar;
            }
            let center =
                if area > 0.0 { wc.map(|v| v / area) } else { mean.map(|v| v / (e - s) as f64) };
            let mut radius: f64 = 0.0;
            for t in &triangles[s..e] {
                for &i in t {
                    radius = radius.max(norm(sub(vertices[i as usize], center)));
                }
            }
            clusters.push(Cluster { start: s, end: e, center, area_normal: n, radius });
            s = e;
        }
        FastWinding { vertices, triangles, clusters }
    }

    /// The (approximate) generalized winding number at `p`.
    pub(crate) fn eval(&self, p: [f64; 3]) -> f64 {
        let mut sum = 0.0;
        for c in &self.clusters {
            let d = sub(c.center, p);
            let dist = norm(d);
            if dist > FAR_FIELD_BETA * c.radius && dist > 0.0 {
                sum += dot(c.area_normal, d) / (dist * dist * dist);
            } else {
                for t in &self.triangles[c.start..c.end] {
                    let [a, b, cc] = t.map(|i| self.vertices[i as usize]);
                    let s = solid_angle(a, b, cc, p);
                    if s.is_finite() {
                        sum += s;
                    }
                }
            }
        }
        sum / (4.0 * std::f64::consts::PI)
    }
}

/// Signed solid angle of triangle `abc` seen from `p` (Van Oosterom & Strackee), in
/// steradians; positive when the triangle is counter-clockwise seen from `p`'s side opposite
/// to its normal (i.e. `p` is behind the face).
fn solid_angle(a: [f64; 3], b: [f64; 3], c: [f64; 3], p: [f64; 3]) -> f64 {
    let a = sub(a, p);
    let b = sub(b, p);
    let c = sub(c, p);
    let (la, lb, lc) = (norm(a), norm(b), norm(c));
    let det = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    2.0 * det.atan2(den)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Distance from `p` to the box (0 inside).
fn aabb_distance(b: &Aabb, p: [f32; 3]) -> f32 {
    let mut d2 = 0.0f32;
    for (i, &c) in p.iter().enumerate() {
        let e = (b.min[i] - c).max(c - b.max[i]).max(0.0);
        d2 += e * e;
    }
    d2.sqrt()
}

/// True when a mesh's box spans `bounds` horizontally (within `tol` on each side in x and
/// z): the room itself (floor, walls, ceiling in one mesh), whose enclosed space is the free
/// room. Such meshes are surfaces only, for inside tests and for the occupancy grid.
pub fn is_room_shell(mesh_box: &Aabb, bounds: &Aabb, tol: f32) -> bool {
    [0, 2]
        .iter()
        .all(|&i| mesh_box.min[i] <= bounds.min[i] + tol && mesh_box.max[i] >= bounds.max[i] - tol)
}

/// Signed distance to the complement of `bounds`: positive inside the bounds (distance to the
/// nearest face), negative outside (minus the distance to the box).
pub fn bounds_signed_distance(bounds: &Aabb, p: [f32; 3]) -> f32 {
    if bounds.contains(p) {
        (0..3)
            .map(|i| (p[i] - bounds.min[i]).min(bounds.max[i] - p[i]))
            .fold(f32::INFINITY, f32::min)
    } else {
        -aabb_distance(bounds, p)
    }
}

impl SceneQuery {
    /// Prepares `meshes` (world frame) for queries; `bounds` closes the scene. Meshes without
    /// triangles are skipped.
    pub fn new(meshes: &[TriMesh], bounds: Aabb) -> Result<Self, SceneError> {
        if bounds.is_empty() {
            return Err(SceneError::InvalidParameter {
                name: "bounds",
                what: format!("empty box {:?}..{:?}", bounds.min, bounds.max),
            });
        }
        let mut out = Vec::with_capacity(meshes.len());
        for m in meshes {
            if m.triangles.is_empty() {
                continue;
            }
            m.check()?;
            let verts: Vec<Vector> =
                m.vertices.iter().map(|v| Vector::new(v[0], v[1], v[2])).collect();
            let parry = parry3d::shape::TriMesh::new(verts, m.triangles.clone()).map_err(|e| {
                SceneError::InvalidParameter {
                    name: "meshes",
                    what: format!("mesh '{}' rejected by parry3d: {e:?}", m.name),
                }
            })?;
            out.push(QueryMesh {
                name: m.name.clone(),
                aabb: m.aabb(),
                shell: is_room_shell(&m.aabb(), &bounds, crate::grid::DEFAULT_CELL),
                parry,
                winding: FastWinding::new(
                    m.vertices.iter().map(|v| v.map(|c| c as f64)).collect(),
                    &m.triangles,
                ),
            });
        }
        Ok(SceneQuery { bounds, meshes: out })
    }

    /// The bounds that close the scene.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Name of the `i`-th prepared mesh (see [`ClosestPoint::mesh`]).
    pub fn mesh_name(&self, i: usize) -> Option<&str> {
        self.meshes.get(i).map(|m| m.name.as_str())
    }

    /// The largest `|w|` over the meshes whose bounding box holds `p` (0 when none does).
    pub fn winding_number(&self, p: [f32; 3]) -> f64 {
        let pd = [p[0] as f64, p[1] as f64, p[2] as f64];
        self.meshes
            .iter()
            .filter(|m| !m.shell && m.aabb.contains(p))
            .map(|m| m.winding.eval(pd).abs())
            .fold(0.0, f64::max)
    }

    /// True when `p` is inside some mesh by the generalized winding number (bounds ignored).
    pub fn inside_meshes(&self, p: [f32; 3]) -> bool {
        let pd = [p[0] as f64, p[1] as f64, p[2] as f64];
        self.meshes
            .iter()
            .filter(|m| !m.shell && m.aabb.contains(p))
            .any(|m| m.winding.eval(pd).abs() >= WINDING_INSIDE)
    }

    /// True when `p` is occupied: outside the bounds, or inside some mesh.
    pub fn is_occupied(&self, p: [f32; 3]) -> bool {
        !self.bounds.contains(p) || self.inside_meshes(p)
    }

    /// The closest point on any mesh surface, or `None` for a scene without meshes.
    pub fn closest_point(&self, p: [f32; 3]) -> Option<ClosestPoint> {
        let q = Vector::new(p[0], p[1], p[2]);
        let mut best: Option<ClosestPoint> = None;
        // Visit meshes nearest box first so that the pruning bites early.
        let mut order: Vec<(f32, usize)> =
            self.meshes.iter().enumerate().map(|(i, m)| (aabb_distance(&m.aabb, p), i)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (box_d, i) in order {
            if best.is_some_and(|b| box_d > b.distance) {
                break;
            }
            let proj = self.meshes[i].parry.project_local_point(q, false);
            let d = (proj.point - q).length();
            if best.is_none_or(|b| d < b.distance) {
                best = Some(ClosestPoint {
                    point: [proj.point.x, proj.point.y, proj.point.z],
                    distance: d,
                    mesh: i,
                });
            }
        }
        best
    }

    /// Unsigned distance to the nearest mesh surface (infinite without meshes).
    pub fn distance(&self, p: [f32; 3]) -> f32 {
        self.closest_point(p).map_or(f32::INFINITY, |c| c.distance)
    }

    /// Signed distance of the scene's occupied set (meshes' solids plus everything outside the
    /// bounds): negative inside, positive in free space. Exact in free space; inside it is the
    /// depth below the nearest surface.
    pub fn signed_distance(&self, p: [f32; 3]) -> f32 {
        let d = self.distance(p);
        let mesh_sd = if self.inside_meshes(p) { -d } else { d };
        mesh_sd.min(bounds_signed_distance(&self.bounds, p))
    }

    /// First hit of the ray `origin + t·dir` (`dir` need not be unit; `t` is in units of
    /// `|dir|`) on any mesh with `0 <= t <= max_t`: `(t, mesh index)`.
    pub fn cast_ray(&self, origin: [f32; 3], dir: [f32; 3], max_t: f32) -> Option<(f32, usize)> {
        let ray = Ray::new(
            Vector::new(origin[0], origin[1], origin[2]),
            Vector::new(dir[0], dir[1], dir[2]),
        );
        let mut best: Option<(f32, usize)> = None;
        for (i, m) in self.meshes.iter().enumerate() {
            let limit = best.map_or(max_t, |b| b.0);
            if let Some(t) = m.parry.cast_local_ray(&ray, limit, false)
                && best.is_none_or(|b| t < b.0)
            {
                best = Some((t, i));
            }
        }
        best
    }
}
