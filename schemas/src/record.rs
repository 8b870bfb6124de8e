//! The [`Record`] trait: one Arrow table's type, schema, conversions and validation, so that
//! writers, readers and benchmarks can be generic over record families.

use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;

use crate::error::SchemaError;

/// A record family stored as one Arrow table, one row per value of `Self`.
pub trait Record: Sized {
    /// The table name (also stored under `lingo.table` in the schema metadata).
    const TABLE: &'static str;

    /// The Arrow schema, with the schema version in its metadata.
    fn schema() -> SchemaRef;

    /// Builds one batch from rows, keeping every value exactly (no validation).
    fn to_record_batch(rows: &[Self]) -> Result<RecordBatch, SchemaError>;

    /// Decodes a batch that may come from outside; never panics on a malformed batch.
    fn from_record_batch(batch: &RecordBatch) -> Result<Vec<Self>, SchemaError>;

    /// Semantic checks (finite numbers, unit quaternions, monotonic times); errors name the row.
    fn validate(rows: &[Self]) -> Result<(), SchemaError>;

    /// Decodes and validates a batch.
    fn from_record_batch_validated(batch: &RecordBatch) -> Result<Vec<Self>, SchemaError> {
        let rows = Self::from_record_batch(batch)?;
        Self::validate(&rows)?;
        Ok(rows)
    }
}

/// Implements [`Record`] for a type by delegating to the free functions `schema`,
/// `to_record_batch`, `from_record_batch` and `validate` of the module that invokes it.
macro_rules! impl_record {
    ($ty:ty, $table:expr) => {
        impl $crate::record::Record for $ty {
            const TABLE: &'static str = $table;
            fn schema() -> ::arrow_schema::SchemaRef {
                schema()
            }
            fn to_record_batch(
                rows: &[Self],
            ) -> Result<::arrow_array::RecordBatch, $crate::error::SchemaError> {
                to_record_batch(rows)
            }
            fn from_record_batch(
                batch: &::arrow_array::RecordBatch,
            ) -> Result<Vec<Self>, $crate::error::SchemaError> {
                from_record_batch(batch)
            }
            fn validate(rows: &[Self]) -> Result<(), $crate::error::SchemaError> {
                validate(rows)
            }
        }
    };
}
pub(crate) use impl_record;
