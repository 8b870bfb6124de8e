//! Errors of evaluation; each names the frame, field or input at fault.

/// What can stop a metric.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The motion has no frames.
    #[error("{what}: the motion has no frames")]
    Empty {
        /// Which input.
        what: String,
    },
    /// A value is not finite or a length is wrong.
    #[error("{what}: frame {frame}: {reason}")]
    Frame {
        /// Which input.
        what: String,
        /// The frame.
        frame: usize,
        /// What is wrong.
        reason: String,
    },
    /// The body could not be posed.
    #[error("posing the body at frame {frame}: {source}")]
    Body {
        /// The frame.
        frame: usize,
        /// The body crate's error.
        source: lingo_body::BodyError,
    },
    /// A parameter is out of range.
    #[error("{name} = {value}: {expected}")]
    Parameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// A protocol cannot run (no valid trials, a synthesis failed).
    #[error("{0}")]
    Protocol(String),
    /// An evaluator directory is missing, unreadable or does not fit its config.
    #[error("{file}: {reason}")]
    Checkpoint {
        /// The file or directory.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// The store could not be read.
    #[error("{0}")]
    Store(String),
}
