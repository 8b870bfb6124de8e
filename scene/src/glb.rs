//! Writing scenes as binary glTF 2.0 (GLB): one node per named mesh, one material per colour.
//!
//! The JSON chunk is built with `gltf-json`; the binary chunk holds, per mesh, the positions
//! (with min/max), area-weighted vertex normals and `u32` indices, each 4-byte aligned.
//! Vertices are written in world coordinates, so every node has the identity transform.
//! [`GlbBuilder`] holds these steps for other writers (the motion export of `lingo-synth`).

use std::path::Path;

use gltf_json as json;
use json::validation::{Checked::Valid, USize64};

use crate::mesh::TriMesh;

/// Errors writing a GLB file; each names the file or the mesh at fault.
#[derive(Debug, thiserror::Error)]
pub enum GlbError {
    /// A mesh has no triangles or a triangle indexes past its vertices.
    #[error("mesh '{mesh}': {what}")]
    Mesh {
        /// The mesh name.
        mesh: String,
        /// What was wrong and what was expected.
        what: String,
    },
    /// The buffer would exceed the 4 GiB a GLB can address.
    #[error("scene too large for one GLB buffer ({bytes} bytes, at most 4 GiB)")]
    TooLarge {
        /// Bytes needed.
        bytes: usize,
    },
    /// The glTF JSON could not be serialised.
    #[error("serialising glTF JSON: {0}")]
    Json(#[from] json::Error),
    /// The output file could not be written.
    #[error("{}: writing GLB: {source}", file.display())]
    Io {
        /// The output path.
        file: std::path::PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Text written to `asset.generator`.
pub const GENERATOR: &str = "lingo";

/// Writes `meshes` (each with a linear RGBA base colour) to `path` as a GLB file.
pub fn write_glb(path: &Path, meshes: &[(TriMesh, [f32; 4])]) -> Result<(), GlbError> {
    let bytes = glb_bytes(meshes)?;
    std::fs::write(path, bytes).map_err(|source| GlbError::Io { file: path.to_path_buf(), source })
}

/// Encodes `meshes` as GLB bytes (deterministic: same input, same bytes).
pub fn glb_bytes(meshes: &[(TriMesh, [f32; 4])]) -> Result<Vec<u8>, GlbError> {
    let mut glb = GlbBuilder::new();
    let mut nodes = Vec::with_capacity(meshes.len());
    for (mesh, rgba) in meshes {
        let gl_mesh = glb.mesh(mesh, *rgba)?;
        nodes.push(glb.root.push(json::Node {
            mesh: Some(gl_mesh),
            name: Some(mesh.name.clone()),
            ..Default::default()
        }));
    }
    glb.finish(nodes)
}

/// A GLB being assembled: the glTF JSON and its one binary buffer. Shared by the scene writer
/// and the motion exporter of `lingo-synth`, so both lay out meshes, views and chunks alike.
pub struct GlbBuilder {
    /// The glTF JSON; push nodes, skins and animations into it directly.
    pub root: json::Root,
    bin: Vec<u8>,
    buffer: json::Index<json::Buffer>,
    materials: Vec<([u32; 4], json::Index<json::Material>)>,
}

impl Default for GlbBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl GlbBuilder {
    /// An empty asset (generator [`GENERATOR`]) with its binary buffer declared.
    pub fn new() -> Self {
        let mut root = json::Root {
            asset: json::Asset {
                generator: Some(GENERATOR.to_string()),
                version: "2.0".to_string(),
                ..Default::default()
            },
            ..Default::default()
        };
        let buffer = root.push(json::Buffer {
            byte_length: USize64(0), // set by `finish` once the binary chunk is complete
            name: None,
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        Self { root, bin: Vec::new(), buffer, materials: Vec::new() }
    }

    /// Appends little-endian `data` to the binary chunk (4-byte aligned) as a buffer view;
    /// `target` is `None` for data that no vertex or index binding reads (animation, skins).
    pub fn view<const N: usize, T: LeBytes>(
        &mut self,
        data: &[[T; N]],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        for item in data {
            for x in item {
                x.put_le(&mut self.bin);
            }
        }
        self.root.push(json::buffer::View {
            buffer: self.buffer,
            byte_length: USize64((self.bin.len() - offset) as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    /// An accessor of `count` elements over a whole view, with optional per-component
    /// min/max (required for positions and animation inputs).
    pub fn accessor(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: u64,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        min_max: Option<(Vec<f32>, Vec<f32>)>,
    ) -> json::Index<json::Accessor> {
        self.root.push(accessor(view, count, component, type_, min_max))
    }

    /// The material of this base colour, made once per distinct colour.
    pub fn material(&mut self, rgba: [f32; 4]) -> json::Index<json::Material> {
        let key = rgba.map(f32::to_bits);
        if let Some((_, m)) = self.materials.iter().find(|(k, _)| *k == key) {
            return *m;
        }
        let m = self.root.push(material(rgba, self.materials.len()));
        self.materials.push((key, m));
        m
    }

    /// A glTF mesh of one triangle primitive: positions (with min/max), area-weighted vertex
    /// normals and `u32` indices, in the material of `rgba`.
    pub fn mesh(
        &mut self,
        mesh: &TriMesh,
        rgba: [f32; 4],
    ) -> Result<json::Index<json::Mesh>, GlbError> {
        use json::accessor::{ComponentType, Type};
        use json::buffer::Target;
        check_mesh(mesh)?;
        let material = self.material(rgba);
        let normals = vertex_normals(mesh);
        let (min, max) = bounds(&mesh.vertices);
        let n_vert = mesh.vertices.len() as u64;
        let pos_view = self.view(&mesh.vertices, Some(Target::ArrayBuffer));
        let nrm_view = self.view(&normals, Some(Target::ArrayBuffer));
        let idx_view = self.view(&mesh.triangles, Some(Target::ElementArrayBuffer));
        let minmax = Some((min.to_vec(), max.to_vec()));
        let positions = self.accessor(pos_view, n_vert, ComponentType::F32, Type::Vec3, minmax);
        let normal_acc = self.accessor(nrm_view, n_vert, ComponentType::F32, Type::Vec3, None);
        let n_idx = 3 * mesh.triangles.len() as u64;
        let indices = self.accessor(idx_view, n_idx, ComponentType::U32, Type::Scalar, None);
        let mut attributes = std::collections::BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normal_acc);
        Ok(self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(mesh.name.clone()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        }))
    }

    /// Declares the one scene with these root nodes and encodes the GLB (header, JSON chunk
    /// padded with spaces, binary chunk).
    pub fn finish(mut self, nodes: Vec<json::Index<json::Node>>) -> Result<Vec<u8>, GlbError> {
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: Some("scene".to_string()),
            nodes,
        });
        self.root.scene = Some(scene);
        self.root.buffers[self.buffer.value()].byte_length = USize64(self.bin.len() as u64);
        let bin = self.bin;
        let mut json_bytes = self.root.to_vec()?;
        while !json_bytes.len().is_multiple_of(4) {
            json_bytes.push(b' ');
        }
        let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
        let total32 = u32::try_from(total).map_err(|_| GlbError::TooLarge { bytes: total })?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        // Both chunk lengths are bounded by `total`, which fits u32 (checked above).
        out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json_bytes);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        Ok(out)
    }
}

fn check_mesh(mesh: &TriMesh) -> Result<(), GlbError> {
    let err = |what: String| GlbError::Mesh { mesh: mesh.name.clone(), what };
    if mesh.triangles.is_empty() || mesh.vertices.is_empty() {
        return Err(err("no triangles (glTF accessors need at least one element)".into()));
    }
    let n = mesh.vertices.len();
    if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= n)) {
        return Err(err(format!("triangle {t:?} indexes past {n} vertices")));
    }
    if mesh.vertices.iter().flatten().any(|c| !c.is_finite()) {
        return Err(err("non-finite vertex coordinate".into()));
    }
    Ok(())
}

fn material(rgba: [f32; 4], index: usize) -> json::Material {
    let alpha_mode = if rgba[3] < 1.0 {
        json::material::AlphaMode::Blend
    } else {
        json::material::AlphaMode::Opaque
    };
    json::Material {
        alpha_mode: Valid(alpha_mode),
        name: Some(format!("colour_{index}")),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor(rgba.map(|c| c.clamp(0.0, 1.0))),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(0.8),
            ..Default::default()
        },
        ..Default::default()
    }
}

fn accessor(
    view: json::Index<json::buffer::View>,
    count: u64,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    min_max: Option<(Vec<f32>, Vec<f32>)>,
) -> json::Accessor {
    let (min, max) = match min_max {
        Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
        None => (None, None),
    };
    json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64(count),
        component_type: Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Valid(type_),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    }
}

/// Scalars that the binary chunk stores little-endian (glTF component types).
pub trait LeBytes {
    /// Appends the little-endian bytes of `self`.
    fn put_le(&self, out: &mut Vec<u8>);
}
impl LeBytes for f32 {
    fn put_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl LeBytes for u32 {
    fn put_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl LeBytes for u16 {
    fn put_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}
impl LeBytes for u8 {
    fn put_le(&self, out: &mut Vec<u8>) {
        out.push(*self);
    }
}

fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in v {
        for i in 0..3 {
            min[i] = min[i].min(p[i]);
            max[i] = max[i].max(p[i]);
        }
    }
    (min, max)
}

/// Area-weighted vertex normals, unit length; a vertex with no usable face gets +Y.
pub fn vertex_normals(mesh: &TriMesh) -> Vec<[f32; 3]> {
    let n_vert = mesh.vertices.len();
    let mut acc = vec![[0.0f64; 3]; n_vert];
    for t in &mesh.triangles {
        if t.iter().any(|&i| i as usize >= n_vert) {
            continue;
        }
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize].map(f64::from));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
        for &i in t {
            for k in 0..3 {
                acc[i as usize][k] += n[k];
            }
        }
    }
    acc.iter()
        .map(|n| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len > 1e-20 {
                [(n[0] / len) as f32, (n[1] / len) as f32, (n[2] / len) as f32]
            } else {
                [0.0, 1.0, 0.0]
            }
        })
        .collect()
}
