//! The LINGO paper's metrics on a motion in a scene, each a documented function with its
//! definition: scene penetration of the body's vertices ([`penetration`]), foot sliding
//! ([`foot_sliding`]), locomotion success and time ([`locomotion`]) and reaching error and
//! time ([`reaching`]). Motions are SMPL-X parameters or joint positions at a given rate, in
//! the scene's world frame (Y up, metres).

pub mod distribution;
pub mod error;
pub mod metrics;
pub mod plots;
pub mod protocol;

pub use error::EvalError;
pub use metrics::{
    FootSliding, GoalReach, Penetration, SceneSdf, foot_sliding, locomotion, penetration, reaching,
};
