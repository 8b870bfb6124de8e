//! 3D scenes for lingo: meshes, occupancy, voxels, walkable maps, interaction specs.
//!
//! World frame: right-handed, Y up, metres (the glTF convention).

pub mod compose;
pub mod error;
pub mod furniture;
pub mod glb;
pub mod load;
pub mod mesh;
pub mod spec;

pub use error::SceneError;
pub use mesh::{Aabb, TriMesh};
pub use spec::{Affordance, Anchor, AnchorKind, InteractionSpec, Mobility, SceneObject};
