//! 3D scenes for lingo: meshes, occupancy, voxels, walkable maps, interaction specs.
//!
//! World frame: right-handed, Y up, metres (the glTF convention).

pub mod builtin;
pub mod compose;
pub mod compose_random;
pub mod error;
pub mod furniture;
pub mod glb;
pub mod grid;
pub mod load;
pub mod mesh;
pub mod path;
pub mod preview;
pub mod query;
pub mod scene;
pub mod spec;
pub mod voxel;
pub mod walkable;

pub use error::SceneError;
pub use grid::OccupancyGrid;
pub use mesh::{Aabb, TriMesh};
pub use scene::Scene;
pub use spec::{Affordance, Anchor, AnchorKind, InteractionSpec, Mobility, SceneObject};
pub use voxel::{DualVoxels, VoxelGrid, VoxelStage, dual_voxels};
pub use walkable::WalkableMap;
