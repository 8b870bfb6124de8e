//! Errors of the model crate; each names the file or field it is about.

/// What can go wrong loading configs, encoders and checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A config that does not parse, has unknown fields or sizes that do not fit.
    #[error("config {file}: {message}")]
    Config {
        /// The config file (or preset name).
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A preset name that does not exist.
    #[error("unknown config preset '{0}' (built-in: paper, tiny; or a path to a JSON file)")]
    UnknownPreset(String),
    /// The MiniLM files are missing or malformed.
    #[error("text encoder {file}: {message}")]
    TextEncoder {
        /// The file or directory.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint that is incomplete, damaged or made for another config.
    #[error("checkpoint {file}: {message}")]
    Checkpoint {
        /// The file or run directory.
        file: String,
        /// What is wrong.
        message: String,
    },
}
