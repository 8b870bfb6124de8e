//! Training of the LINGO motion diffusion model and its autonomous scheduler from the store.
//!
//! Not built yet: the training issue fills this crate.
