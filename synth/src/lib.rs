//! Running the LINGO model: the first frames of a character, goals along A* paths, and the
//! autoregressive rollout of stages with the stage scheduler. Exports (glTF, BVH, AMASS npz,
//! Parquet) and the joints-to-SMPL-X fit are the synthesis issue's remaining work.

pub mod error;
pub mod guidance;
pub mod job;
pub mod motion;
pub mod objects;
pub mod output;
pub mod rollout;
pub mod smplx;
pub mod start;

pub use error::SynthError;
pub use motion::{ObjectTrack, SmplxMotion};
pub use rollout::{Ending, SceneView, StageGoal, StageReport, Synthesizer, subgoal};
pub use start::{Frame, standing};
