//! Errors of training; each names the store, run directory, file or scene concerned.

use lingo_model::ModelError;
use lingo_postprocess::store::StoreError;

/// What can stop a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The store could not be read.
    #[error("store: {0}")]
    Store(StoreError),
    /// The store has nothing to learn from.
    #[error("store {store}: {message}")]
    EmptyStore {
        /// Store root.
        store: String,
        /// What is missing.
        message: String,
    },
    /// A scene of the store could not be loaded.
    #[error("scene '{scene}': {message}")]
    Scene {
        /// Scene id.
        scene: String,
        /// What is wrong.
        message: String,
    },
    /// Config, text encoder or checkpoint trouble.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A run directory that cannot be resumed or written.
    #[error("run {dir}: {message}")]
    Run {
        /// The run directory.
        dir: String,
        /// What is wrong.
        message: String,
    },
    /// A worker thread panicked.
    #[error("a voxel worker thread panicked")]
    Worker,
}
