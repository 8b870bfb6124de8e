//! Per-message integrity of segments: the take's checksum log `checksums.crc32c`.
//!
//! The log's format, its loading and the checking reader live in
//! [`lingo_schemas::checksums`], so that post-processing checks batches the same way without
//! depending on capture; this module re-exports them for capture's reader, `validate`,
//! `repair` and the recorder. Each logged span is exactly the message span
//! [`scan_with`](super::scan_with) finds.

pub use lingo_schemas::checksums::{
    CHECKSUM_FILE, CheckedReader, ChecksumLogError, MessageSum, Mismatch, SegmentSums, TakeSums,
    crc_of, log_line,
};

use super::TakeError;

impl From<ChecksumLogError> for TakeError {
    fn from(e: ChecksumLogError) -> TakeError {
        match e {
            ChecksumLogError::Io { file, source } => TakeError::Io { file, source },
            ChecksumLogError::BadLine { file, line, reason } => {
                TakeError::Corrupt { file, offset: 0, reason: format!("line {line}: {reason}") }
            }
        }
    }
}
