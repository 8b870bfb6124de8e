//! Errors of synthesis; each names the stage, object or position concerned.

/// What can stop a rollout.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The run or its text encoder could not be loaded.
    #[error(transparent)]
    Model(#[from] lingo_model::ModelError),
    /// The start is not on the walkable floor.
    #[error(
        "start ({x:.2}, {z:.2}) is not on the walkable floor of scene '{scene}' (inside furniture or outside the room)"
    )]
    StartBlocked {
        /// Scene id.
        scene: String,
        /// Start x.
        x: f32,
        /// Start z.
        z: f32,
    },
    /// A stage needs a goal that it does not have.
    #[error("stage {step_id} '{text}': {message}")]
    Stage {
        /// Stage number.
        step_id: u32,
        /// Its text.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// Scene geometry could not be prepared.
    #[error("scene '{scene}': {message}")]
    Scene {
        /// Scene id.
        scene: String,
        /// What is wrong.
        message: String,
    },
    /// Fitting SMPL-X to the joints failed.
    #[error("fitting SMPL-X to the synthesized joints: {0}")]
    Fit(String),
    /// The instruction could not be decomposed into stages.
    #[error("decomposing the instruction: {0}")]
    Decompose(String),
    /// An object the scene does not have.
    #[error("scene '{scene}' has no object '{id}' (it has: {known})")]
    Object {
        /// Scene id.
        scene: String,
        /// The id asked for.
        id: String,
        /// The ids it has.
        known: String,
    },
    /// An output file could not be written.
    #[error("{}: {message}", file.display())]
    Write {
        /// The file.
        file: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}
