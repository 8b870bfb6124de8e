//! Workspace-level tests that run whole pipelines through the `lingo` binary.
//!
//! The tests live in `tests/tests/` (see `tests/README.md`); the recorded takes they replay
//! live in `tests/fixtures/` and are re-recorded by `scripts/record-fixtures`. This library is
//! empty on purpose.
