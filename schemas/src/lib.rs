//! The lingo data contract: Rust types and Arrow schemas for every record that crosses a crate
//! boundary (raw VICON frames, headset samples, session events, the take manifest and the
//! post-processed store tables), with schema versions and validation of records from outside.
//!
//! Every record family lives in its own module and offers the same three functions:
//! `schema()`, `to_record_batch(&[T])` and `from_record_batch(&RecordBatch)`, plus
//! `validate(&[T])` for the semantic checks (finite coordinates, unit quaternions, monotonic
//! time). The [`Record`] trait exposes the same functions generically.
//!
//! Every Arrow schema carries its version under the metadata key [`SCHEMA_VERSION_KEY`] and its
//! table name under [`TABLE_NAME_KEY`]. Columns are looked up by name, so readers tolerate
//! reordered or extra columns (a newer minor version), but never a missing one or a wrong type.
//!
//! Parquet: `ParquetRecordBatchReader` strips schema metadata from the batches it yields, so
//! re-attach the file schema before decoding:
//! `batch.with_schema(builder.schema().clone())`, where `builder` is the
//! `ParquetRecordBatchReaderBuilder`. Without it decoding fails with
//! [`SchemaError::MissingVersion`].

pub mod checksums;
mod columns;
pub mod control;
pub mod error;
pub mod event;
pub mod hand;
pub mod headset;
pub mod manifest;
pub mod record;
pub mod store;
pub mod validate;
pub mod version;
pub mod vicon;

pub use control::{ClientBody, ClientMessage, ErrorCode, PROTOCOL_VERSION, Role, ServerMessage};
pub use error::{ManifestError, SchemaError};
pub use event::{CorrectionAction, EventKind, Instruction, LocomotionDirection, SessionEvent};
pub use hand::Hand;
pub use headset::{ControllerPose, HeadsetSample, LocationFlags};
pub use manifest::{
    ActorInfo, Calibration, CalibrationEstimate, RecorderFailure, RepairCut, SegmentFile,
    SourceInfo, SourceKind, StreamSegments, TakeManifest,
};
pub use record::Record;
pub use store::{ClipRow, FrameRow, GoalKind, ObjectPose, Stage};
pub use version::{SCHEMA_VERSION, SCHEMA_VERSION_KEY, SchemaVersion, TABLE_NAME_KEY};
pub use vicon::{
    LabeledMarker, SegmentPose, SubjectFrame, TimecodeStandard, ViconFrame, ViconTimecode,
};

/// Table name of raw VICON frames (`takes/<id>/markers-NNN.arrows`).
pub const VICON_TABLE: &str = "vicon_frames";
/// Table name of raw headset samples (`takes/<id>/headset-NNN.arrows`).
pub const HEADSET_TABLE: &str = "headset_samples";
/// Table name of session events (`takes/<id>/events-NNN.arrows`).
pub const EVENTS_TABLE: &str = "session_events";
/// Table name of the store's per-frame body table (`store/frames/...`).
pub const FRAMES_TABLE: &str = "frames";
/// Table name of the store's clip table (`store/clips/...`).
pub const CLIPS_TABLE: &str = "clips";
