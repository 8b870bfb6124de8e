//! Running the LINGO model: the first frames of a character, goals along A* paths, and the
//! autoregressive rollout of stages with the stage scheduler and penetration guidance, the
//! whole run from text ([`job`]), the joints-to-SMPL-X fit ([`smplx`]), carried objects, and
//! the outputs: [`export`] (BVH, AMASS npz, one GLB with scene, objects and skinned body) and
//! [`output`] (the store's Parquet frames, report and preview).

pub mod error;
pub mod export;
pub mod guidance;
pub mod job;
pub mod motion;
pub mod objects;
pub mod output;
pub mod rollout;
pub mod smplx;
pub mod start;

pub use error::SynthError;
pub use export::{BvhUnit, ExportError, write_amass_npz, write_bvh, write_motion_glb};
pub use motion::{ObjectTrack, SmplxMotion};
pub use rollout::{Ending, SceneView, StageGoal, StageReport, Synthesizer, subgoal};
pub use start::{Frame, standing};
