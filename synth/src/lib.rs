//! Running the LINGO model: the first frames of a character, goals along A* paths, and the
//! autoregressive rollout of stages with the stage scheduler, and the exports of a synthesized
//! SMPL-X motion ([`export`]: BVH, AMASS npz, one GLB with scene, objects and skinned body).
//! The Parquet export and the joints-to-SMPL-X fit are the synthesis issue's remaining work.

pub mod error;
pub mod export;
pub mod motion;
pub mod rollout;
pub mod start;

pub use error::SynthError;
pub use export::{BvhUnit, ExportError, write_amass_npz, write_bvh, write_motion_glb};
pub use motion::{ObjectTrack, SmplxMotion};
pub use rollout::{Ending, SceneView, StageGoal, StageReport, Synthesizer, subgoal};
pub use start::{Frame, standing};
