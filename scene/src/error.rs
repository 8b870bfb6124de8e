//! Errors of the scene crate. Every variant names the file (or label), node, field or key at
//! fault and what was expected, so that a bad input is found without a debugger.

use std::path::PathBuf;

/// Everything that can go wrong loading, validating or querying a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read or written.
    #[error("{}: {what}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// What was being done ("reading", "writing").
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file extension names no format this crate reads.
    #[error("{}: unsupported mesh format '{ext}', expected .glb, .gltf or .obj", file.display())]
    UnsupportedFormat {
        /// The file.
        file: PathBuf,
        /// Its extension (empty when it has none).
        ext: String,
    },
    /// The glTF/GLB container or JSON is invalid, or a buffer is missing.
    #[error("{file}: not a valid glTF 2.0 / GLB file: {source}")]
    Gltf {
        /// File path or label.
        file: String,
        /// The gltf crate's error.
        source: gltf::Error,
    },
    /// A glTF document has no scene to walk.
    #[error(
        "{file}: glTF document has no scene (expected `scene` or at least one entry in `scenes`)"
    )]
    NoScene {
        /// File path or label.
        file: String,
    },
    /// A mesh primitive is unusable (no positions, bad indices, ...).
    #[error("{file}: node '{node}', mesh {mesh}, primitive {primitive}: {what}")]
    Primitive {
        /// File path or label.
        file: String,
        /// Node name (or `#index` when unnamed).
        node: String,
        /// Mesh index in the document.
        mesh: usize,
        /// Primitive index within the mesh.
        primitive: usize,
        /// What was wrong and what was expected.
        what: String,
    },
    /// The OBJ parser rejected the file.
    #[error("{file}: invalid OBJ: {source}")]
    Obj {
        /// File path or label.
        file: String,
        /// tobj's error.
        source: tobj::LoadError,
    },
    /// An OBJ model is unusable (face index out of range, ...).
    #[error("{file}: OBJ object '{object}': {what}")]
    ObjModel {
        /// File path or label.
        file: String,
        /// The OBJ object/group name.
        object: String,
        /// What was wrong.
        what: String,
    },
    /// The file held no triangles at all.
    #[error("{file}: no triangle meshes found (expected at least one triangle)")]
    Empty {
        /// File path or label.
        file: String,
    },
    /// The interaction spec JSON does not parse.
    #[error("{}: invalid interaction spec JSON: {source}", file.display())]
    SpecJson {
        /// The spec file.
        file: PathBuf,
        /// serde_json's error (with line and column).
        source: serde_json::Error,
    },
    /// The interaction spec parses but contradicts itself or the meshes.
    #[error("{file}: spec field {field}: {what}")]
    Spec {
        /// Spec file path or label.
        file: String,
        /// The JSON path of the offending field, e.g. `objects[2].meshes[0]`.
        field: String,
        /// What was wrong and what was expected.
        what: String,
    },
    /// A saved occupancy grid is malformed.
    #[error("{file}: occupancy grid: {what}")]
    GridFormat {
        /// File path or label.
        file: String,
        /// What was wrong and what was expected.
        what: String,
    },
    /// A parameter given by the caller is out of range.
    #[error("invalid parameter {name}: {what}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What was wrong and what was expected.
        what: String,
    },
}
