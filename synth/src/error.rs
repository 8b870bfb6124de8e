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
}
