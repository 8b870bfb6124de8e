//! Loading scene meshes from glTF 2.0 (`.gltf`, `.glb`) and Wavefront OBJ into world-frame
//! [`TriMesh`]es.
//!
//! glTF: the default scene (or the first one) is walked from its root nodes; each node's
//! local transform is composed with its parents', and each node that carries a mesh becomes
//! one [`TriMesh`] named after the node (falling back to the mesh name, then `node<index>`),
//! all of its triangle primitives merged. `TRIANGLES`, `TRIANGLE_STRIP` and `TRIANGLE_FAN`
//! primitives are read (strips and fans are converted to triangles); `POINTS` and `LINES*`
//! primitives enclose no volume and are skipped. Morph targets and skins are ignored (the rest
//! pose is used).
//!
//! OBJ: each object/group becomes one [`TriMesh`] with an identity transform; polygons are
//! triangulated as fans; materials are not read (geometry only).

use std::io::BufReader;
use std::path::Path;

use nalgebra::Matrix4;

use crate::error::SceneError;
use crate::mesh::TriMesh;

/// Loads every triangle mesh of a `.glb`, `.gltf` or `.obj` file, in world coordinates.
///
/// The format is chosen by the extension (case-insensitive). External buffers of a `.gltf`
/// are resolved relative to the file's folder.
pub fn load_path(path: &Path) -> Result<Vec<TriMesh>, SceneError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        file: path.to_path_buf(),
        what: "reading mesh",
        source,
    })?;
    let label = path.display().to_string();
    match ext.as_str() {
        "glb" | "gltf" => load_gltf_with_base(&bytes, &label, path.parent()),
        "obj" => load_obj_slice(&bytes, &label),
        _ => Err(SceneError::UnsupportedFormat { file: path.to_path_buf(), ext }),
    }
}

/// Loads a glTF JSON or GLB document held in memory; `label` names it in errors.
///
/// Buffers must be embedded (the GLB binary chunk or `data:` URIs): there is no folder to
/// resolve external files against.
pub fn load_gltf_slice(bytes: &[u8], label: &str) -> Result<Vec<TriMesh>, SceneError> {
    load_gltf_with_base(bytes, label, None)
}

fn load_gltf_with_base(
    bytes: &[u8],
    label: &str,
    base: Option<&Path>,
) -> Result<Vec<TriMesh>, SceneError> {
    let gerr = |source| SceneError::Gltf { file: label.to_string(), source };
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice(bytes).map_err(gerr)?;
    let buffers = gltf::import_buffers(&document, base, blob).map_err(gerr)?;
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| SceneError::NoScene { file: label.to_string() })?;

    let mut out = Vec::new();
    let mut visited = vec![false; document.nodes().len()];
    // Depth-first walk with an explicit stack of (node, parent-to-world).
    let mut stack: Vec<(gltf::Node<'_>, Matrix4<f32>)> =
        scene.nodes().map(|n| (n, Matrix4::identity())).collect();
    stack.reverse();
    while let Some((node, parent)) = stack.pop() {
        let idx = node.index();
        let node_label = node.name().map(str::to_string).unwrap_or_else(|| format!("#{idx}"));
        match visited.get_mut(idx) {
            Some(v) if !*v => *v = true,
            _ => {
                return Err(SceneError::Primitive {
                    file: label.to_string(),
                    node: node_label,
                    mesh: 0,
                    primitive: 0,
                    what: "node is reached twice: the node hierarchy must be a forest".into(),
                });
            }
        }
        let local = node.transform().matrix();
        let local = Matrix4::from_fn(|r, c| local[c][r]);
        let world = parent * local;
        if let Some(mesh) = node.mesh() {
            let name = node
                .name()
                .or_else(|| mesh.name())
                .map(str::to_string)
                .unwrap_or_else(|| format!("node{idx}"));
            let (vertices, triangles) = read_gltf_mesh(&mesh, &buffers, label, &node_label)?;
            if !triangles.is_empty() {
                out.push(TriMesh::new(name, vertices, triangles).transformed(&world));
            }
        }
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, world));
        }
    }
    if out.is_empty() {
        return Err(SceneError::Empty { file: label.to_string() });
    }
    Ok(out)
}

type Geometry = (Vec<[f32; 3]>, Vec<[u32; 3]>);

fn read_gltf_mesh(
    mesh: &gltf::Mesh<'_>,
    buffers: &[gltf::buffer::Data],
    label: &str,
    node: &str,
) -> Result<Geometry, SceneError> {
    use gltf::mesh::Mode;
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for prim in mesh.primitives() {
        let perr = |what: String| SceneError::Primitive {
            file: label.to_string(),
            node: node.to_string(),
            mesh: mesh.index(),
            primitive: prim.index(),
            what,
        };
        let mode = prim.mode();
        if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
            continue;
        }
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
        let positions: Vec<[f32; 3]> = reader
            .read_positions()
            .ok_or_else(|| {
                perr("no readable POSITION attribute (accessor or buffer missing)".into())
            })?
            .collect();
        if let Some(acc) = prim.get(&gltf::Semantic::Positions)
            && positions.len() != acc.count()
        {
            return Err(perr(format!(
                "POSITION accessor declares {} vertices but the buffer holds {}",
                acc.count(),
                positions.len()
            )));
        }
        if let Some(bad) = positions.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(perr(format!("vertex {bad} has a non-finite coordinate")));
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(ix) => ix.into_u32().collect(),
            None => (0..positions.len() as u32).collect(),
        };
        let n = positions.len() as u32;
        if let Some(&bad) = indices.iter().find(|&&i| i >= n) {
            return Err(perr(format!("index {bad} out of range, the primitive has {n} vertices")));
        }
        let base = vertices.len() as u32;
        let mut push = |a: u32, b: u32, c: u32| {
            if a != b && b != c && a != c {
                triangles.push([base + a, base + b, base + c]);
            }
        };
        match mode {
            Mode::Triangles => {
                if !indices.len().is_multiple_of(3) {
                    return Err(perr(format!(
                        "TRIANGLES primitive has {} indices, expected a multiple of 3",
                        indices.len()
                    )));
                }
                for t in indices.chunks_exact(3) {
                    push(t[0], t[1], t[2]);
                }
            }
            Mode::TriangleStrip => {
                for i in 0..indices.len().saturating_sub(2) {
                    let (a, b, c) = (indices[i], indices[i + 1], indices[i + 2]);
                    if i % 2 == 0 { push(a, b, c) } else { push(b, a, c) }
                }
            }
            _ => {
                // TRIANGLE_FAN: the only other mode that reaches here.
                for i in 1..indices.len().saturating_sub(1) {
                    push(indices[0], indices[i], indices[i + 1]);
                }
            }
        }
        vertices.extend(positions);
    }
    Ok((vertices, triangles))
}

/// Loads an OBJ file held in memory; `label` names it in errors. Materials are not read.
pub fn load_obj_slice(bytes: &[u8], label: &str) -> Result<Vec<TriMesh>, SceneError> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: false, ..Default::default() };
    let mut reader = BufReader::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|source| SceneError::Obj { file: label.to_string(), source })?;
    let mut out = Vec::new();
    for model in models {
        let m = &model.mesh;
        let oerr = |what: String| SceneError::ObjModel {
            file: label.to_string(),
            object: model.name.clone(),
            what,
        };
        if !m.positions.len().is_multiple_of(3) {
            return Err(oerr("position array length is not a multiple of 3".into()));
        }
        let vertices: Vec<[f32; 3]> =
            m.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        if let Some(bad) = vertices.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(oerr(format!("vertex {bad} has a non-finite coordinate")));
        }
        let n = vertices.len() as u32;
        if let Some(&bad) = m.indices.iter().find(|&&i| i >= n) {
            return Err(oerr(format!("face index {bad} out of range, the file has {n} vertices")));
        }
        let triangles: Vec<[u32; 3]> = m
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        if !triangles.is_empty() {
            out.push(TriMesh::new(model.name.clone(), vertices, triangles));
        }
    }
    if out.is_empty() {
        return Err(SceneError::Empty { file: label.to_string() });
    }
    Ok(out)
}
