//! Triangle meshes as the scene holds them: named, in the scene's world frame (Y up, metres).

use nalgebra::{Matrix4, Point3};

/// A named triangle mesh whose vertices are already in the scene's world frame.
///
/// `transform` keeps the node's local-to-world matrix that was applied at load time, so an
/// exporter can write the mesh back under its original node.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Node or object name (glTF node name, OBJ object/group name).
    pub name: String,
    /// Vertex positions in world coordinates, metres.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Local-to-world transform that was applied to the source vertices.
    pub transform: Matrix4<f32>,
}

/// Axis-aligned bounding box, world frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    /// Minimum corner.
    pub min: [f32; 3],
    /// Maximum corner.
    pub max: [f32; 3],
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf), the identity for [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb { min: [f32::INFINITY; 3], max: [f32::NEG_INFINITY; 3] };

    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        (0..3).any(|i| self.min[i] > self.max[i])
    }

    /// Grows the box to hold `p`.
    pub fn include(&mut self, p: [f32; 3]) {
        for (i, &c) in p.iter().enumerate() {
            self.min[i] = self.min[i].min(c);
            self.max[i] = self.max[i].max(c);
        }
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Aabb) -> Aabb {
        let mut b = *self;
        if !other.is_empty() {
            b.include(other.min);
            b.include(other.max);
        }
        b
    }

    /// True when `p` lies inside or on the boundary.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }

    /// Centre of the box.
    pub fn center(&self) -> [f32; 3] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }
}

impl TriMesh {
    /// A mesh from world-frame vertices and triangles, with an identity transform.
    pub fn new(name: impl Into<String>, vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh { name: name.into(), vertices, triangles, transform: Matrix4::identity() }
    }

    /// An axis-aligned box between `min` and `max`, 12 outward-facing triangles.
    pub fn cuboid(name: impl Into<String>, min: [f32; 3], max: [f32; 3]) -> Self {
        let [x0, y0, z0] = min;
        let [x1, y1, z1] = max;
        let vertices = vec![
            [x0, y0, z0],
            [x1, y0, z0],
            [x1, y1, z0],
            [x0, y1, z0],
            [x0, y0, z1],
            [x1, y0, z1],
            [x1, y1, z1],
            [x0, y1, z1],
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2], // -z
            [4, 5, 6],
            [4, 6, 7], // +z
            [0, 1, 5],
            [0, 5, 4], // -y
            [3, 7, 6],
            [3, 6, 2], // +y
            [0, 4, 7],
            [0, 7, 3], // -x
            [1, 2, 6],
            [1, 6, 5], // +x
        ];
        TriMesh::new(name, vertices, triangles)
    }

    /// Checks what every geometric query assumes: triangle indices within the vertices and
    /// finite coordinates. The error names the mesh and the first bad vertex.
    pub fn check(&self) -> Result<(), crate::error::SceneError> {
        let nv = self.vertices.len() as u32;
        if self.triangles.iter().flatten().any(|&i| i >= nv) {
            return Err(crate::error::SceneError::InvalidParameter {
                name: "meshes",
                what: format!("mesh '{}' has a triangle index >= its {nv} vertices", self.name),
            });
        }
        if let Some(bad) = self.vertices.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(crate::error::SceneError::InvalidParameter {
                name: "meshes",
                what: format!("mesh '{}' vertex {bad} is not finite", self.name),
            });
        }
        Ok(())
    }

    /// Bounding box of the vertices (empty for a mesh without vertices).
    pub fn aabb(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for v in &self.vertices {
            b.include(*v);
        }
        b
    }

    /// Applies a further world transform to the vertices and composes it into `transform`.
    pub fn transformed(mut self, m: &Matrix4<f32>) -> Self {
        for v in &mut self.vertices {
            let p = m.transform_point(&Point3::new(v[0], v[1], v[2]));
            *v = [p.x, p.y, p.z];
        }
        // A mirroring transform flips triangle orientation; keep the outside outward.
        if m.fixed_view::<3, 3>(0, 0).determinant() < 0.0 {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
        }
        self.transform = m * self.transform;
        self
    }
}
