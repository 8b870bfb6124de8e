//! Multi-stage auto-regressive synthesis in a scene, exports and evaluation metrics.
//!
//! Not built yet: the synthesis issue fills this crate.
