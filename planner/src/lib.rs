//! Instruction planning for capture sessions.
//!
//! The capture daemon asks a [`Planner`] for the instruction that the actor's headset shows
//! next: from a file ([`scripted`]) or from the Markov-chain planner ([`markov`]), which
//! draws motion types of the paper's table ([`catalogue`]) whose preconditions hold in the
//! actor's state ([`state`]) in a scene prepared by [`context`], balanced towards a target
//! distribution. [`decompose`] splits a complex instruction into locomotion, grasp and
//! interaction stages by rules, and [`chat`] optionally asks a chat endpoint instead.

pub mod catalogue;
pub mod chat;
pub mod context;
pub mod decompose;
pub mod markov;
pub mod rng;
pub mod rooms;
pub mod scripted;
pub mod state;

pub use lingo_schemas::Instruction;
pub use markov::{MarkovPlanner, PlanConfig, PlanStats, PlanStep};
pub use scripted::{ScriptedPlanError, ScriptedPlanner};

/// A source of instructions for a capture session, consulted when the controller advances.
pub trait Planner: Send {
    /// The next instruction, or `None` when the plan is exhausted.
    fn next_instruction(&mut self) -> Option<Instruction>;
    /// Up to `n` instructions that would follow, without consuming them (for the controller's
    /// "upcoming" list).
    fn upcoming(&self, n: usize) -> Vec<Instruction>;
}
