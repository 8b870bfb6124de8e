//! Typed errors for decoding and validating records; each names the table, row and field.

use arrow_schema::ArrowError;

/// An Arrow batch could not be built, decoded or validated.
///
/// Rows are 0-based indices into the batch (or slice); fields are dotted paths with list indices,
/// e.g. `subjects[1].markers[4].xyz`.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    /// A required column is absent from the batch.
    #[error("table `{table}`: missing column `{column}` (expected type {expected})")]
    MissingColumn {
        /// Table being read.
        table: &'static str,
        /// Column (or nested field path) that is missing.
        column: String,
        /// The Arrow type the column should have.
        expected: String,
    },
    /// A column exists but has the wrong Arrow type.
    #[error("table `{table}`: column `{column}` has type {found}, expected {expected}")]
    WrongType {
        /// Table being read.
        table: &'static str,
        /// Column (or nested field path) with the wrong type.
        column: String,
        /// The Arrow type the column should have.
        expected: String,
        /// The Arrow type found.
        found: String,
    },
    /// The schema metadata lacks the `lingo.schema_version` key.
    #[error("table `{table}`: schema metadata has no `lingo.schema_version` key")]
    MissingVersion {
        /// Table being read.
        table: &'static str,
    },
    /// The schema version cannot be read by this build (other major, or unparsable).
    #[error(
        "table `{table}`: schema version `{found}` is not readable by this build (reads {supported}.x)"
    )]
    IncompatibleVersion {
        /// Table being read.
        table: &'static str,
        /// Version string found in the metadata.
        found: String,
        /// Major version this build reads.
        supported: u32,
    },
    /// The schema metadata names another table (e.g. a headset batch given to the VICON reader).
    #[error("table `{table}`: batch is labelled as table `{found}`")]
    WrongTable {
        /// Table being read.
        table: &'static str,
        /// Table name found under `lingo.table`.
        found: String,
    },
    /// A value is null where the schema does not allow it.
    #[error("table `{table}` row {row}: field `{field}` is null, expected a value")]
    UnexpectedNull {
        /// Table being read.
        table: &'static str,
        /// Row of the batch.
        row: usize,
        /// Field path.
        field: String,
    },
    /// A list has the wrong number of items.
    #[error("table `{table}` row {row}: field `{field}` has {found} items, expected {expected}")]
    LengthMismatch {
        /// Table being read.
        table: &'static str,
        /// Row of the batch.
        row: usize,
        /// Field path.
        field: String,
        /// Expected item count.
        expected: usize,
        /// Item count found.
        found: usize,
    },
    /// A coordinate or time is NaN or infinite.
    #[error("table `{table}` row {row}: field `{field}` is {value}, expected a finite number")]
    NonFinite {
        /// Table being read.
        table: &'static str,
        /// Row of the batch.
        row: usize,
        /// Field path (with component index, e.g. `position[2]`).
        field: String,
        /// The offending value.
        value: f64,
    },
    /// A quaternion's norm is far from 1.
    #[error(
        "table `{table}` row {row}: quaternion `{field}` has norm {norm}, expected 1 ± {tolerance}"
    )]
    NonUnitQuaternion {
        /// Table being read.
        table: &'static str,
        /// Row of the batch.
        row: usize,
        /// Field path.
        field: String,
        /// Norm found.
        norm: f64,
        /// Allowed deviation from 1.
        tolerance: f64,
    },
    /// A time or counter that must not go backwards did.
    #[error(
        "table `{table}` row {row}: field `{field}` went from {previous} to {current}, expected {expected}"
    )]
    NonMonotonic {
        /// Table being read.
        table: &'static str,
        /// Row of the batch (the later one).
        row: usize,
        /// Field name.
        field: String,
        /// Value in the previous row.
        previous: String,
        /// Value in this row.
        current: String,
        /// What was expected ("non-decreasing", "strictly increasing").
        expected: &'static str,
    },
    /// A value is outside its allowed set or range.
    #[error("table `{table}` row {row}: field `{field}` is `{value}`, expected {expected}")]
    InvalidValue {
        /// Table being read.
        table: &'static str,
        /// Row of the batch.
        row: usize,
        /// Field path.
        field: String,
        /// The offending value, rendered.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// Arrow refused to assemble the arrays (a bug in the caller's rows or in this crate).
    #[error("table `{table}`: arrow error: {source}")]
    Arrow {
        /// Table being built or read.
        table: &'static str,
        /// The underlying Arrow error.
        #[source]
        source: ArrowError,
    },
}

impl SchemaError {
    /// The field or column this error names, if any (for reports and tests).
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::MissingColumn { column, .. } | Self::WrongType { column, .. } => Some(column),
            Self::UnexpectedNull { field, .. }
            | Self::LengthMismatch { field, .. }
            | Self::NonFinite { field, .. }
            | Self::NonUnitQuaternion { field, .. }
            | Self::NonMonotonic { field, .. }
            | Self::InvalidValue { field, .. } => Some(field),
            Self::MissingVersion { .. }
            | Self::IncompatibleVersion { .. }
            | Self::WrongTable { .. }
            | Self::Arrow { .. } => None,
        }
    }

    /// The row this error names, if any.
    pub fn row(&self) -> Option<usize> {
        match self {
            Self::UnexpectedNull { row, .. }
            | Self::LengthMismatch { row, .. }
            | Self::NonFinite { row, .. }
            | Self::NonUnitQuaternion { row, .. }
            | Self::NonMonotonic { row, .. }
            | Self::InvalidValue { row, .. } => Some(*row),
            _ => None,
        }
    }
}

/// A take manifest (`take.json`) could not be read, parsed or accepted.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        /// File path.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid JSON or does not match the manifest's shape.
    #[error("{file}: invalid manifest JSON: {source}")]
    Json {
        /// File path (or `<memory>`).
        file: String,
        /// The serde_json error (with line and column).
        #[source]
        source: serde_json::Error,
    },
    /// The top-level `schema_version` string is absent or not a string.
    #[error("{file}: field `schema_version` is missing or not a string")]
    MissingVersion {
        /// File path (or `<memory>`).
        file: String,
    },
    /// The `schema_version` string is not `MAJOR.MINOR`.
    #[error("{file}: field `schema_version` is `{found}`, expected MAJOR.MINOR such as `1.0`")]
    BadVersion {
        /// File path (or `<memory>`).
        file: String,
        /// The string found.
        found: String,
    },
    /// The manifest was written by a newer major schema version than this build reads.
    #[error(
        "{file}: manifest schema version {found} is newer than this build reads ({supported}.x); upgrade lingo"
    )]
    FutureVersion {
        /// File path (or `<memory>`).
        file: String,
        /// Version found.
        found: String,
        /// Major version this build reads.
        supported: u32,
    },
    /// The manifest was written by an older major version that this build no longer reads.
    #[error(
        "{file}: manifest schema version {found} is older than this build reads ({supported}.x)"
    )]
    OldVersion {
        /// File path (or `<memory>`).
        file: String,
        /// Version found.
        found: String,
        /// Major version this build reads.
        supported: u32,
    },
    /// The manifest contains fields this version does not know.
    #[error("{file}: unknown manifest field(s): {}", fields.join(", "))]
    UnknownFields {
        /// File path (or `<memory>`).
        file: String,
        /// Dotted paths of every unknown field, e.g. `actor.shoe_size`.
        fields: Vec<String>,
    },
    /// A field parsed but its value is not acceptable.
    #[error("{file}: field `{field}` is {value}, expected {expected}")]
    InvalidField {
        /// File path (or `<memory>`).
        file: String,
        /// Dotted field path.
        field: String,
        /// The offending value, rendered.
        value: String,
        /// What was expected.
        expected: String,
    },
}
