//! Errors of the body crate: every failure names the file, key, field or marker involved.

use std::path::PathBuf;

/// Everything that can go wrong while loading, posing or mirroring a body model.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    /// A `.pkl` model was given; only the `.npz` release is read.
    #[error(
        "{path}: SMPL-X pickle (.pkl) files are not read; use the .npz version of the same model \
         (SMPL-X ships both, e.g. SMPLX_NEUTRAL.npz)"
    )]
    PickleNotSupported {
        /// The path that was given.
        path: PathBuf,
    },
    /// The file could not be opened, read, written or is not a zip/npz archive.
    #[error("{file}: {what}: {source}")]
    Io {
        /// File (or in-memory source) name.
        file: String,
        /// What was being done.
        what: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A required array is absent from the archive.
    #[error("{file}: missing array `{key}` (expected shape {expected})")]
    MissingKey {
        /// File name.
        file: String,
        /// Array name in the npz.
        key: String,
        /// Expected shape, in words.
        expected: String,
    },
    /// An array has the wrong shape.
    #[error("{file}: array `{key}` has shape {found:?}, expected {expected}")]
    BadShape {
        /// File name.
        file: String,
        /// Array name.
        key: String,
        /// Expected shape, in words.
        expected: String,
        /// The shape found.
        found: Vec<u64>,
    },
    /// An array has a dtype that cannot be read as numbers.
    #[error("{file}: array `{key}` has dtype {found}, expected {expected}")]
    BadDtype {
        /// File name.
        file: String,
        /// Array name.
        key: String,
        /// Expected dtype, in words.
        expected: String,
        /// The dtype found (numpy notation).
        found: String,
    },
    /// An array holds values that make no sense (NaN, bad index, bad tree).
    #[error("{file}: array `{key}`: {reason}")]
    BadValue {
        /// File name.
        file: String,
        /// Array name.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A parameter vector handed to posing has the wrong length.
    #[error("{what} has {found} values, expected {expected}")]
    Length {
        /// Which parameter.
        what: &'static str,
        /// Length given.
        found: usize,
        /// Length expected.
        expected: String,
    },
    /// A marker layout is malformed or does not fit the model.
    #[error("marker layout {source_name}: {reason}")]
    Layout {
        /// File or built-in name of the layout.
        source_name: String,
        /// What is wrong (names the marker).
        reason: String,
    },
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, BodyError>;
