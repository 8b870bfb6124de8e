//! Workspace-level tests that run whole pipelines through the `lingo` crates.
//!
//! The tests live in `tests/tests/`; this library is empty on purpose.
