//! Importers of datasets a lab already has into the same store `lingo postprocess` writes
//! (`STORE.md`): the LINGO release ([`lingo_release`]), AMASS npz files with optional
//! HumanML3D texts ([`amass`], [`humanml3d`]) and BVH files through the body's retargeting
//! ([`bvh`]). Files are read by safe readers ([`npy`], [`pickle`]: data only, never code);
//! [`writer`] turns an imported take into store rows with the store's own writer, mirroring
//! and paraphrasing it like a processed take. A bad file is reported and the others go on.

pub mod amass;
pub mod bvh;
pub mod humanml3d;
pub mod lingo_release;
pub mod motion;
pub mod npy;
pub mod pickle;
pub mod writer;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::store::{StoreError, StoreStats};

/// Why a file could not be imported; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file could not be read.
    #[error("{file}: {what}: {source}")]
    Io {
        /// The file.
        file: String,
        /// What was being done.
        what: String,
        /// The error.
        source: std::io::Error,
    },
    /// An array or field is missing or does not have the expected dtype, shape or value.
    #[error("{file}: `{key}`: {what}")]
    Data {
        /// The file.
        file: String,
        /// The array, key or field.
        key: String,
        /// What was expected and found.
        what: String,
    },
    /// A pickle was refused (a class or function reference, or not a pickle).
    #[error("{file}: pickle refused: {what}")]
    Pickle {
        /// The file.
        file: String,
        /// Why.
        what: String,
    },
    /// A line of a text file does not follow its format.
    #[error("{file}:{line}: {what}")]
    Line {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What was expected.
        what: String,
    },
    /// The body model failed (an npz array, forward kinematics).
    #[error(transparent)]
    Body(#[from] lingo_body::BodyError),
    /// A BVH file could not be read or retargeted.
    #[error(transparent)]
    Bvh(#[from] lingo_body::bvh::BvhError),
    /// The store could not be written.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl ImportError {
    /// A [`ImportError::Data`] error.
    pub fn data(file: &Path, key: &str, what: impl Into<String>) -> ImportError {
        ImportError::Data { file: file.display().to_string(), key: key.into(), what: what.into() }
    }

    /// An [`ImportError::Io`] error.
    pub fn io(file: &Path, what: &str, source: std::io::Error) -> ImportError {
        ImportError::Io { file: file.display().to_string(), what: what.into(), source }
    }
}

/// One input file (or dataset folder) that was imported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportedFile {
    /// The file.
    pub file: PathBuf,
    /// Takes written from it.
    pub takes: Vec<String>,
    /// Store frames written (originals).
    pub frames: usize,
    /// Clips written (originals).
    pub clips: usize,
    /// Notes (skipped segments, defaults taken).
    pub warnings: Vec<String>,
}

/// What an import did: the files imported, the files refused (with the error that names
/// the file), and the store's totals after it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportReport {
    /// The store.
    pub store: PathBuf,
    /// Files imported.
    pub imported: Vec<ImportedFile>,
    /// Files refused, with why.
    pub failed: Vec<FailedFile>,
    /// The store's totals after the import.
    pub store_stats: StoreStats,
}

/// A file that could not be imported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailedFile {
    /// The file.
    pub file: PathBuf,
    /// The error, naming the file.
    pub error: String,
}

impl ImportReport {
    /// A plain-text summary: one line per file, then the errors and the store's totals.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<40} {:>6} {:>8} {:>6} {:>8}\n",
            "file", "takes", "frames", "clips", "warnings"
        );
        for f in &self.imported {
            let name = f.file.display().to_string();
            s += &format!(
                "{:<40} {:>6} {:>8} {:>6} {:>8}\n",
                name,
                f.takes.len(),
                f.frames,
                f.clips,
                f.warnings.len()
            );
            for w in &f.warnings {
                s += &format!("    warning: {w}\n");
            }
        }
        for f in &self.failed {
            s += &format!("{:<40} FAILED\n    error: {}\n", f.file.display().to_string(), f.error);
        }
        s += &format!(
            "{} imported, {} failed; store: {} takes, {} frame rows, {} clip rows, {:.3} h\n",
            self.imported.len(),
            self.failed.len(),
            self.store_stats.takes,
            self.store_stats.frame_rows,
            self.store_stats.clip_rows,
            self.store_stats.hours
        );
        s
    }
}

/// A store id made from a name: characters other than letters, digits, `.`, `_` and `-`
/// become `_`, and a leading `.` or `_` gets a `x` before it (ids name store folders).
pub fn sanitize_id(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') { c } else { '_' })
        .collect();
    if s.is_empty() || s.starts_with(['.', '_']) {
        s.insert(0, 'x');
    }
    s
}

/// SHA-256 of a file's bytes (hex), the input hash of an imported take.
pub fn file_hash(path: &Path) -> Result<String, ImportError> {
    use sha2::{Digest, Sha256};
    let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, "reading", e))?;
    Ok(hex::encode(Sha256::digest(bytes)))
}
