//! Why a run or a take failed: the errors of the steps, each naming the take's file, frame
//! or field.

use lingo_schemas::SchemaError;

use crate::fit::FitError;
use crate::fit::sheet::SheetError;
use crate::frames::FramesError;
use crate::store::StoreError;
use crate::takes::TakeReadError;

/// Why the pipeline (or one take of it) failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The body model could not be loaded or posed, or the layout does not fit it.
    #[error("body model or marker layout: {0}")]
    Body(#[from] lingo_body::BodyError),
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The raw take could not be read (boxed: the errors of the steps vary in size).
    #[error(transparent)]
    Take(Box<TakeReadError>),
    /// The store could not be read or written.
    #[error(transparent)]
    Store(Box<StoreError>),
    /// The take's markers could not be put on a grid.
    #[error(transparent)]
    Frames(#[from] FramesError),
    /// The take's inputs could not be hashed.
    #[error("hashing the take's inputs: {0}")]
    InputHash(#[source] serde_json::Error),
    /// Too few of the layout's markers are in the take to fit it.
    #[error(
        "only {seen} of the {total} markers of layout '{layout}' are in the take ({names}): the \
         take uses another marker set; give `--layout NAME|FILE`"
    )]
    TooFewMarkers {
        /// The layout.
        layout: String,
        /// Layout markers seen at least once.
        seen: usize,
        /// Markers in the layout.
        total: usize,
        /// The ones seen.
        names: String,
    },
    /// Per-actor calibration failed.
    #[error("calibration: {0}")]
    Calibration(#[source] FitError),
    /// Per-frame fitting failed.
    #[error("fitting: {0}")]
    Fit(#[source] FitError),
    /// A solver other than the crate's failed.
    #[error("solver: {0}")]
    Solver(String),
    /// The solver returned another number of frames than it was given.
    #[error("the solver returned {found} frames for {expected}")]
    FrameCount {
        /// Frames returned.
        found: usize,
        /// Frames given.
        expected: usize,
    },
    /// A fitted frame is not a pose.
    #[error("fitted frame {frame}: pose of {values} values or non-finite numbers")]
    BadFrame {
        /// Store frame.
        frame: usize,
        /// Pose values found.
        values: usize,
    },
    /// A fitted frame could not be posed.
    #[error("fitted frame {frame}: {source}")]
    Pose {
        /// Store frame.
        frame: usize,
        /// The cause.
        source: lingo_body::BodyError,
    },
    /// The rows broke the store's schema (a bug, caught before writing).
    #[error("{table}: {source}")]
    Rows {
        /// `frames` or `clips`.
        table: &'static str,
        /// The check that failed.
        source: Box<SchemaError>,
    },
    /// The fit sheet could not be written.
    #[error("fit sheet: {0}")]
    Sheet(#[from] SheetError),
}

impl From<TakeReadError> for PipelineError {
    fn from(e: TakeReadError) -> Self {
        PipelineError::Take(Box::new(e))
    }
}

impl From<StoreError> for PipelineError {
    fn from(e: StoreError) -> Self {
        PipelineError::Store(Box::new(e))
    }
}
