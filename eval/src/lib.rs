//! The LINGO paper's metrics on a motion in a scene, each a documented function with its
//! definition: scene penetration of the body's vertices ([`penetration`]), foot sliding
//! ([`foot_sliding`]), locomotion success and time ([`locomotion`]) and reaching error and
//! time ([`reaching`]). Motions are SMPL-X parameters or joint positions at a given rate, in
//! the scene's world frame (Y up, metres). The distribution metrics ([`distribution`]) compare
//! the features of the contrastive text-motion evaluator ([`evaluator`], trained by
//! [`evaluator_train`]) in the interaction protocol ([`interaction`]).

pub mod distribution;
pub mod error;
pub mod evaluator;
pub mod evaluator_train;
pub mod interaction;
pub mod metrics;
pub mod plots;
pub mod protocol;
pub mod store_clips;

pub use error::EvalError;
pub use evaluator::{EvaluatorConfig, EvaluatorRun};
pub use metrics::{
    FootSliding, GoalReach, Penetration, SceneSdf, foot_sliding, locomotion, penetration, reaching,
};
