//! The Markov-chain motion planner (instruction sequences under constraints, with balanced
//! motion-type counts) and task decomposition of complex instructions into stages.
//!
//! Not built yet: the planner issue fills this crate.
