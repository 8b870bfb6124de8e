//! A loaded scene: its meshes (world frame) and its validated interaction spec.

use std::path::Path;

use crate::error::SceneError;
use crate::grid::OccupancyGrid;
use crate::load::load_path;
use crate::mesh::{Aabb, TriMesh};
use crate::query::SceneQuery;
use crate::spec::{InteractionSpec, SPEC_VERSION};

/// Tolerance for anchors and object boxes against the scene bounds, metres.
pub const BOUNDS_TOLERANCE: f32 = 1e-3;

/// A scene: meshes in the world frame plus the interaction spec that names its objects.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Scene id (the spec's `scene`), used in store partitions.
    pub id: String,
    /// All meshes, world frame.
    pub meshes: Vec<TriMesh>,
    /// The validated interaction spec.
    pub spec: InteractionSpec,
}

impl Scene {
    /// Loads the mesh file (`.glb`, `.gltf`, `.obj`) and the spec JSON, and validates them
    /// against each other (see [`Scene::from_parts`]).
    pub fn load(mesh_path: &Path, spec_path: &Path) -> Result<Scene, SceneError> {
        let meshes = load_path(mesh_path)?;
        let spec = read_spec(spec_path)?;
        Self::validated(meshes, spec, &spec_path.display().to_string())
    }

    /// A scene from meshes and a spec already in memory, validated: the spec version is
    /// [`SPEC_VERSION`], the bounds are a finite non-empty box, object ids are unique, every
    /// mesh an object names exists, and every anchor lies inside the bounds.
    pub fn from_parts(meshes: Vec<TriMesh>, spec: InteractionSpec) -> Result<Scene, SceneError> {
        let label = format!("spec of scene '{}'", spec.scene);
        Self::validated(meshes, spec, &label)
    }

    fn validated(
        meshes: Vec<TriMesh>,
        spec: InteractionSpec,
        label: &str,
    ) -> Result<Scene, SceneError> {
        validate_spec(&spec, &meshes, label)?;
        Ok(Scene { id: spec.scene.clone(), meshes, spec })
    }

    /// The region the actor may occupy (the spec's bounds); outside counts as occupied.
    pub fn bounds(&self) -> Aabb {
        self.spec.bounds
    }

    /// Bounding box of all meshes.
    pub fn mesh_bounds(&self) -> Aabb {
        self.meshes.iter().fold(Aabb::EMPTY, |b, m| b.union(&m.aabb()))
    }

    /// The mesh with this name.
    pub fn mesh(&self, name: &str) -> Option<&TriMesh> {
        self.meshes.iter().find(|m| m.name == name)
    }

    /// The meshes of object `id`, in spec order (`None` for an unknown object).
    pub fn object_meshes(&self, id: &str) -> Option<Vec<&TriMesh>> {
        let obj = self.spec.object(id)?;
        Some(obj.meshes.iter().filter_map(|n| self.mesh(n)).collect())
    }

    /// The meshes that belong to no hand-held object: what stays put and blocks the body.
    pub fn static_meshes(&self) -> Vec<TriMesh> {
        let moving: std::collections::HashSet<&str> = self
            .spec
            .objects
            .iter()
            .filter(|o| o.mobility == crate::spec::Mobility::HandHeld)
            .flat_map(|o| o.meshes.iter().map(String::as_str))
            .collect();
        self.meshes.iter().filter(|m| !moving.contains(m.name.as_str())).cloned().collect()
    }

    /// Precomputes the occupancy of the whole scene over its bounds at `cell` metres
    /// (hand-held objects included; see [`Scene::static_meshes`] to leave them out).
    pub fn occupancy_grid(&self, cell: f32) -> Result<OccupancyGrid, SceneError> {
        OccupancyGrid::build(&self.meshes, self.spec.bounds, self.spec.floor_y, cell)
    }

    /// The occupancy of the static part of the scene only (hand-held objects left out), as
    /// the body sees it while those objects travel with a hand.
    pub fn static_occupancy_grid(&self, cell: f32) -> Result<OccupancyGrid, SceneError> {
        OccupancyGrid::build(&self.static_meshes(), self.spec.bounds, self.spec.floor_y, cell)
    }

    /// Prepares point and ray queries (winding number, signed distance) on the scene.
    pub fn query(&self) -> Result<SceneQuery, SceneError> {
        SceneQuery::new(&self.meshes, self.spec.bounds)
    }

    /// Queries on the static part only (hand-held objects left out), for the body's contact
    /// with the scene while those objects travel with a hand.
    pub fn static_query(&self) -> Result<SceneQuery, SceneError> {
        SceneQuery::new(&self.static_meshes(), self.spec.bounds)
    }
}

/// Reads and parses an interaction spec JSON file (not validated against meshes).
pub fn read_spec(path: &Path) -> Result<InteractionSpec, SceneError> {
    let text = std::fs::read(path).map_err(|source| SceneError::Io {
        file: path.to_path_buf(),
        what: "reading interaction spec",
        source,
    })?;
    serde_json::from_slice(&text)
        .map_err(|source| SceneError::SpecJson { file: path.to_path_buf(), source })
}

/// Checks a spec on its own and against the meshes it names; `label` names it in errors.
pub fn validate_spec(
    spec: &InteractionSpec,
    meshes: &[TriMesh],
    label: &str,
) -> Result<(), SceneError> {
    let err =
        |field: String, what: String| SceneError::Spec { file: label.to_string(), field, what };
    if spec.version != SPEC_VERSION {
        return Err(err("version".into(), format!("{}, expected {SPEC_VERSION}", spec.version)));
    }
    let b = spec.bounds;
    if b.is_empty() || b.min.iter().chain(&b.max).any(|v| !v.is_finite()) {
        return Err(err(
            "bounds".into(),
            format!("{:?}..{:?}, expected a finite non-empty box", b.min, b.max),
        ));
    }
    if !spec.floor_y.is_finite()
        || spec.floor_y < b.min[1] - BOUNDS_TOLERANCE
        || spec.floor_y > b.max[1]
    {
        return Err(err(
            "floor_y".into(),
            format!("{}, expected within bounds y {}..{}", spec.floor_y, b.min[1], b.max[1]),
        ));
    }
    let names: std::collections::HashSet<&str> = meshes.iter().map(|m| m.name.as_str()).collect();
    let mut ids = std::collections::HashSet::new();
    let inside = |p: [f32; 3]| {
        (0..3).all(|i| p[i] >= b.min[i] - BOUNDS_TOLERANCE && p[i] <= b.max[i] + BOUNDS_TOLERANCE)
    };
    for (oi, o) in spec.objects.iter().enumerate() {
        if o.id.is_empty() {
            return Err(err(format!("objects[{oi}].id"), "empty, expected a unique id".into()));
        }
        if !ids.insert(o.id.as_str()) {
            return Err(err(
                format!("objects[{oi}].id"),
                format!("'{}' appears twice, ids must be unique", o.id),
            ));
        }
        if o.meshes.is_empty() {
            return Err(err(
                format!("objects[{oi}].meshes"),
                format!("object '{}' names no mesh", o.id),
            ));
        }
        for (mi, m) in o.meshes.iter().enumerate() {
            if !names.contains(m.as_str()) {
                return Err(err(
                    format!("objects[{oi}].meshes[{mi}]"),
                    format!(
                        "object '{}' names mesh '{m}', which the scene file does not hold",
                        o.id
                    ),
                ));
            }
        }
        for (ii, inter) in o.interactions.iter().enumerate() {
            for (ai, a) in inter.anchors.iter().enumerate() {
                if a.position.iter().any(|v| !v.is_finite()) || !inside(a.position) {
                    return Err(err(
                        format!("objects[{oi}].interactions[{ii}].anchors[{ai}].position"),
                        format!(
                            "{:?} of object '{}' lies outside the bounds {:?}..{:?}",
                            a.position, o.id, b.min, b.max
                        ),
                    ));
                }
                if let Some(hd) = a.heading_deg
                    && !hd.is_finite()
                {
                    return Err(err(
                        format!("objects[{oi}].interactions[{ii}].anchors[{ai}].heading_deg"),
                        format!("{hd}, expected a finite angle in degrees"),
                    ));
                }
            }
        }
    }
    Ok(())
}
