//! Column plumbing shared by the record modules: building typed Arrow arrays from flat columns,
//! and reading a foreign batch column by column with typed errors instead of panics.

use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;

use arrow_array::types::ArrowPrimitiveType;
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, ListArray, PrimitiveArray, RecordBatch,
    StringArray, StructArray,
};
use arrow_buffer::{NullBuffer, OffsetBuffer, ScalarBuffer};
use arrow_schema::{ArrowError, DataType, Field, FieldRef, Fields, Schema, SchemaRef};

use crate::error::SchemaError;
use crate::version::{SCHEMA_VERSION, SCHEMA_VERSION_KEY, SchemaVersion, TABLE_NAME_KEY};

/// The non-nullable item field of a list of `dt`.
pub(crate) fn item(dt: DataType) -> FieldRef {
    Arc::new(Field::new_list_field(dt, false))
}

/// `FixedSizeList<dt, n>` with non-nullable items.
pub(crate) fn fixed_type(dt: DataType, n: i32) -> DataType {
    DataType::FixedSizeList(item(dt), n)
}

/// `List<dt>` with non-nullable items.
pub(crate) fn list_type(dt: DataType) -> DataType {
    DataType::List(item(dt))
}

/// A table schema carrying the schema version and table name in its metadata.
pub(crate) fn table_schema(table: &'static str, fields: Vec<Field>) -> SchemaRef {
    let metadata = HashMap::from([
        (SCHEMA_VERSION_KEY.to_string(), SCHEMA_VERSION.to_string()),
        (TABLE_NAME_KEY.to_string(), table.to_string()),
    ]);
    Arc::new(Schema::new_with_metadata(fields, metadata))
}

/// A primitive array without nulls from its values.
pub(crate) fn prim<T: ArrowPrimitiveType>(values: Vec<T::Native>) -> ArrayRef {
    Arc::new(PrimitiveArray::<T>::new(ScalarBuffer::from(values), None))
}

/// A `FixedSizeList<T, n>` array from `len * n` flat values; `valid` marks non-null slots.
pub(crate) fn fixed_array<T: ArrowPrimitiveType>(
    n: i32,
    values: Vec<T::Native>,
    valid: Option<Vec<bool>>,
) -> Result<ArrayRef, ArrowError> {
    let values = prim::<T>(values);
    let nulls = valid.map(NullBuffer::from);
    Ok(Arc::new(FixedSizeListArray::try_new(item(T::DATA_TYPE), n, values, nulls)?))
}

/// A `List<values.type>` array from per-row lengths and the concatenated values.
pub(crate) fn list_array(lengths: Vec<usize>, values: ArrayRef) -> Result<ArrayRef, ArrowError> {
    let total: usize = lengths.iter().sum();
    if i32::try_from(total).is_err() {
        return Err(ArrowError::InvalidArgumentError(format!(
            "{total} list items do not fit 32-bit offsets; write smaller batches"
        )));
    }
    let field = item(values.data_type().clone());
    Ok(Arc::new(ListArray::try_new(field, OffsetBuffer::from_lengths(lengths), values, None)?))
}

/// A struct array (no struct-level nulls) from its fields and child columns.
pub(crate) fn struct_array(fields: Fields, columns: Vec<ArrayRef>) -> Result<ArrayRef, ArrowError> {
    Ok(Arc::new(StructArray::try_new(fields, columns, None)?))
}

/// Whether a foreign type `found` can be read as `expected`: same shape, ignoring field names,
/// nullability and extra struct children (nulls are checked value by value while reading).
fn compatible(found: &DataType, expected: &DataType) -> bool {
    match (found, expected) {
        (DataType::List(f), DataType::List(e)) => compatible(f.data_type(), e.data_type()),
        (DataType::FixedSizeList(f, fs), DataType::FixedSizeList(e, es)) => {
            fs == es && compatible(f.data_type(), e.data_type())
        }
        // A variable list may stand in for a fixed one; item counts are checked per row.
        (DataType::List(f), DataType::FixedSizeList(e, _)) => {
            compatible(f.data_type(), e.data_type())
        }
        (DataType::Struct(f), DataType::Struct(e)) => e.iter().all(|ef| {
            f.iter().any(|ff| ff.name() == ef.name() && compatible(ff.data_type(), ef.data_type()))
        }),
        _ => found == expected,
    }
}

/// Checks the schema version (and table name, when present) in a batch's metadata.
fn check_metadata(table: &'static str, batch: &RecordBatch) -> Result<(), SchemaError> {
    let schema = batch.schema_ref();
    let meta = schema.metadata();
    let found = meta.get(SCHEMA_VERSION_KEY).ok_or(SchemaError::MissingVersion { table })?;
    match SchemaVersion::parse(found) {
        Some(v) if v.is_readable() => {}
        _ => {
            return Err(SchemaError::IncompatibleVersion {
                table,
                found: found.clone(),
                supported: SchemaVersion::CURRENT.major,
            });
        }
    }
    if let Some(name) = meta.get(TABLE_NAME_KEY)
        && name != table
    {
        return Err(SchemaError::WrongTable { table, found: name.clone() });
    }
    Ok(())
}

/// Reads the columns of one foreign batch against the expected schema.
pub(crate) struct Reader<'a> {
    table: &'static str,
    batch: &'a RecordBatch,
    expected: SchemaRef,
}

impl<'a> Reader<'a> {
    /// Checks the batch metadata and prepares column access.
    pub(crate) fn new(
        table: &'static str,
        batch: &'a RecordBatch,
        expected: SchemaRef,
    ) -> Result<Self, SchemaError> {
        check_metadata(table, batch)?;
        Ok(Self { table, batch, expected })
    }

    /// Number of rows in the batch.
    pub(crate) fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    /// The column `name` after checking presence, type and (for non-nullable columns) the
    /// absence of nulls.
    fn raw(&self, name: &str) -> Result<&'a ArrayRef, SchemaError> {
        let table = self.table;
        let field = self
            .expected
            .field_with_name(name)
            .map_err(|source| SchemaError::Arrow { table, source })?;
        let expected = field.data_type();
        let col = self.batch.column_by_name(name).ok_or_else(|| SchemaError::MissingColumn {
            table,
            column: name.to_string(),
            expected: expected.to_string(),
        })?;
        if !compatible(col.data_type(), expected) {
            return Err(SchemaError::WrongType {
                table,
                column: name.to_string(),
                expected: expected.to_string(),
                found: col.data_type().to_string(),
            });
        }
        if !field.is_nullable()
            && col.null_count() > 0
            && let Some(row) = (0..col.len()).find(|&i| col.is_null(i))
        {
            return Err(SchemaError::UnexpectedNull { table, row, field: name.to_string() });
        }
        Ok(col)
    }

    /// The column `name` as array type `A` (see [`Reader::raw`] for the checks).
    pub(crate) fn column<A: Array + 'static>(&self, name: &str) -> Result<&'a A, SchemaError> {
        let col = self.raw(name)?;
        col.as_any().downcast_ref::<A>().ok_or_else(|| SchemaError::WrongType {
            table: self.table,
            column: name.to_string(),
            expected: std::any::type_name::<A>().to_string(),
            found: col.data_type().to_string(),
        })
    }

    /// The fixed-size vector column `name` (a variable list is accepted too).
    pub(crate) fn fixed<T: ArrowPrimitiveType>(
        &self,
        name: &str,
    ) -> Result<Fixed<'a, T>, SchemaError> {
        Fixed::new(self.table, name, self.raw(name)?.as_ref())
    }
}

/// The fixed-size vector child `name` of a struct array; `path` names the struct for errors.
pub(crate) fn child_fixed<'a, T: ArrowPrimitiveType>(
    table: &'static str,
    parent: &'a StructArray,
    path: &str,
    name: &str,
) -> Result<Fixed<'a, T>, SchemaError> {
    let column = format!("{path}.{name}");
    let col = parent.column_by_name(name).ok_or_else(|| SchemaError::MissingColumn {
        table,
        column: column.clone(),
        expected: format!("FixedSizeList({})", T::DATA_TYPE),
    })?;
    Fixed::new(table, &column, col.as_ref())
}

/// The child `name` of a struct array as type `A`; `path` names the struct for errors.
pub(crate) fn child<'a, A: Array + 'static>(
    table: &'static str,
    parent: &'a StructArray,
    path: &str,
    name: &str,
) -> Result<&'a A, SchemaError> {
    let column = format!("{path}.{name}");
    let col = parent.column_by_name(name).ok_or_else(|| SchemaError::MissingColumn {
        table,
        column: column.clone(),
        expected: std::any::type_name::<A>().to_string(),
    })?;
    col.as_any().downcast_ref::<A>().ok_or_else(|| SchemaError::WrongType {
        table,
        column,
        expected: std::any::type_name::<A>().to_string(),
        found: col.data_type().to_string(),
    })
}

/// The values of a list column as type `A`.
pub(crate) fn list_values<'a, A: Array + 'static>(
    table: &'static str,
    list: &'a ListArray,
    path: &str,
) -> Result<&'a A, SchemaError> {
    list.values().as_any().downcast_ref::<A>().ok_or_else(|| SchemaError::WrongType {
        table,
        column: format!("{path}.item"),
        expected: std::any::type_name::<A>().to_string(),
        found: list.values().data_type().to_string(),
    })
}

/// Where a value is being read: table and batch row, for error messages.
#[derive(Debug, Clone, Copy)]
pub(crate) struct At {
    /// Table being read.
    pub table: &'static str,
    /// Batch row.
    pub row: usize,
}

impl At {
    /// The error for a null where a value is required.
    pub(crate) fn null(self, field: String) -> SchemaError {
        SchemaError::UnexpectedNull { table: self.table, row: self.row, field }
    }

    /// The error for an index past the end of a child array (a malformed foreign batch).
    fn short(self, field: String, expected: usize, found: usize) -> SchemaError {
        SchemaError::LengthMismatch { table: self.table, row: self.row, field, expected, found }
    }

    /// Fails if slot `i` of `a` is null.
    pub(crate) fn present(
        self,
        a: &dyn Array,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<(), SchemaError> {
        if i >= a.len() {
            return Err(self.short(field(), i + 1, a.len()));
        }
        if a.is_null(i) { Err(self.null(field())) } else { Ok(()) }
    }

    /// A required primitive value.
    pub(crate) fn req<T: ArrowPrimitiveType>(
        self,
        a: &PrimitiveArray<T>,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<T::Native, SchemaError> {
        self.present(a, i, field)?;
        Ok(a.value(i))
    }

    /// An optional primitive value.
    pub(crate) fn opt<T: ArrowPrimitiveType>(
        self,
        a: &PrimitiveArray<T>,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<Option<T::Native>, SchemaError> {
        if i >= a.len() {
            return Err(self.short(field(), i + 1, a.len()));
        }
        Ok(if a.is_null(i) { None } else { Some(a.value(i)) })
    }

    /// A required string.
    pub(crate) fn string(
        self,
        a: &StringArray,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<String, SchemaError> {
        self.present(a, i, field)?;
        Ok(a.value(i).to_string())
    }

    /// An optional string.
    pub(crate) fn opt_string(
        self,
        a: &StringArray,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<Option<String>, SchemaError> {
        if i >= a.len() {
            return Err(self.short(field(), i + 1, a.len()));
        }
        Ok(if a.is_null(i) { None } else { Some(a.value(i).to_string()) })
    }

    /// A required boolean.
    pub(crate) fn boolean(
        self,
        a: &BooleanArray,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<bool, SchemaError> {
        self.present(a, i, field)?;
        Ok(a.value(i))
    }

    /// The item range of non-null list slot `i`, checked against the values' length.
    pub(crate) fn range(
        self,
        a: &ListArray,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<Range<usize>, SchemaError> {
        self.present(a, i, field)?;
        let offsets = a.value_offsets();
        let (start, end) = (offsets[i], offsets[i + 1]);
        let (Ok(start), Ok(end)) = (usize::try_from(start), usize::try_from(end)) else {
            return Err(self.short(field(), 0, 0));
        };
        if end < start || end > a.values().len() {
            return Err(self.short(field(), end, a.values().len()));
        }
        Ok(start..end)
    }

    /// A parsed enum value from a required string column.
    pub(crate) fn parsed<E>(
        self,
        a: &StringArray,
        i: usize,
        field: &dyn Fn() -> String,
        parse: fn(&str) -> Option<E>,
        expected: &str,
    ) -> Result<E, SchemaError> {
        self.present(a, i, field)?;
        let text = a.value(i);
        parse(text).ok_or_else(|| self.invalid(field(), text, expected))
    }

    /// A parsed enum value from an optional string column.
    pub(crate) fn opt_parsed<E>(
        self,
        a: &StringArray,
        i: usize,
        field: &dyn Fn() -> String,
        parse: fn(&str) -> Option<E>,
        expected: &str,
    ) -> Result<Option<E>, SchemaError> {
        match self.opt_string(a, i, field)? {
            None => Ok(None),
            Some(text) => {
                parse(&text).map(Some).ok_or_else(|| self.invalid(field(), &text, expected))
            }
        }
    }

    /// The error for a value outside its allowed set.
    pub(crate) fn invalid(self, field: String, value: &str, expected: &str) -> SchemaError {
        SchemaError::InvalidValue {
            table: self.table,
            row: self.row,
            field,
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }
}

/// A column of fixed-length primitive vectors, read slot by slot as `[T; N]`: Arrow
/// `FixedSizeList<T, N>`, or a variable `List<T>` whose rows must then hold exactly `N` items.
pub(crate) struct Fixed<'a, T: ArrowPrimitiveType> {
    array: &'a dyn Array,
    values: &'a PrimitiveArray<T>,
    layout: Layout<'a>,
}

/// Where a slot's items are in the values.
enum Layout<'a> {
    /// Slot `i` holds `values[i * size ..][.. size]`.
    Fixed(usize),
    /// Slot `i` holds `values[offsets[i] .. offsets[i + 1]]`.
    List(&'a ListArray),
}

impl<'a, T: ArrowPrimitiveType> Fixed<'a, T> {
    /// Wraps a fixed-size-list or list array whose items must be `T`; `path` names it.
    pub(crate) fn new(
        table: &'static str,
        path: &str,
        array: &'a dyn Array,
    ) -> Result<Self, SchemaError> {
        let (values, layout) =
            if let Some(fsl) = array.as_any().downcast_ref::<FixedSizeListArray>() {
                (fsl.values(), Layout::Fixed(usize::try_from(fsl.value_length()).unwrap_or(0)))
            } else if let Some(list) = array.as_any().downcast_ref::<ListArray>() {
                (list.values(), Layout::List(list))
            } else {
                return Err(SchemaError::WrongType {
                    table,
                    column: path.to_string(),
                    expected: format!("FixedSizeList({})", T::DATA_TYPE),
                    found: array.data_type().to_string(),
                });
            };
        let values = values.as_any().downcast_ref::<PrimitiveArray<T>>().ok_or_else(|| {
            SchemaError::WrongType {
                table,
                column: format!("{path}.item"),
                expected: T::DATA_TYPE.to_string(),
                found: values.data_type().to_string(),
            }
        })?;
        Ok(Self { array, values, layout })
    }

    /// Slot `i`, `None` when the slot is null; errors on a wrong item count or a null item.
    pub(crate) fn get<const N: usize>(
        &self,
        at: At,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<Option<[T::Native; N]>, SchemaError> {
        if i >= self.array.len() {
            return Err(at.short(field(), i + 1, self.array.len()));
        }
        if self.array.is_null(i) {
            return Ok(None);
        }
        let items = match &self.layout {
            Layout::Fixed(size) => i * size..(i + 1) * size,
            Layout::List(list) => at.range(list, i, field)?,
        };
        if items.len() != N {
            return Err(SchemaError::LengthMismatch {
                table: at.table,
                row: at.row,
                field: field(),
                expected: N,
                found: items.len(),
            });
        }
        if items.end > self.values.len() {
            return Err(at.short(field(), items.end, self.values.len()));
        }
        let mut out = [T::Native::default(); N];
        for (k, (slot, idx)) in out.iter_mut().zip(items).enumerate() {
            if self.values.is_null(idx) {
                return Err(at.null(format!("{}[{k}]", field())));
            }
            *slot = self.values.value(idx);
        }
        Ok(Some(out))
    }

    /// Slot `i`, which must not be null.
    pub(crate) fn req<const N: usize>(
        &self,
        at: At,
        i: usize,
        field: &dyn Fn() -> String,
    ) -> Result<[T::Native; N], SchemaError> {
        self.get::<N>(at, i, field)?.ok_or_else(|| at.null(field()))
    }
}
