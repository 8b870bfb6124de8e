//! Foreign or bad batches give typed errors naming the table, row and field — never a panic.
#![allow(clippy::unwrap_used)] // tests may unwrap; helpers outside #[test] fns need this

mod common;

use std::sync::Arc;

use arrow_array::types::Float32Type;
use arrow_array::{Array, ArrayRef, Int64Array, ListArray, RecordBatch, StringArray, UInt32Array};
use arrow_buffer::OffsetBuffer;
use arrow_schema::{DataType, Field};
use common::*;
use lingo_schemas::store::POSE_DIM;
use lingo_schemas::*;

fn vicon_batch() -> RecordBatch {
    ViconFrame::to_record_batch(&vicon_frames()).unwrap()
}

#[test]
fn missing_column_is_named() {
    let batch = vicon_batch();
    let keep: Vec<usize> = (0..batch.num_columns())
        .filter(|&i| batch.schema().field(i).name() != "latency_s")
        .collect();
    let projected = batch.project(&keep).unwrap();
    match ViconFrame::from_record_batch(&projected) {
        Err(SchemaError::MissingColumn { table, column, expected }) => {
            assert_eq!(table, VICON_TABLE);
            assert_eq!(column, "latency_s");
            assert_eq!(expected, "Float64");
        }
        other => panic!("expected MissingColumn, got {other:?}"),
    }
}

#[test]
fn wrong_type_names_column_and_both_types() {
    let batch = vicon_batch();
    let n = batch.num_rows();
    let foreign = replace_column(
        &batch,
        "frame_number",
        Field::new("frame_number", DataType::Int64, false),
        Arc::new(Int64Array::from(vec![1i64; n])),
    );
    match ViconFrame::from_record_batch(&foreign) {
        Err(SchemaError::WrongType { column, expected, found, .. }) => {
            assert_eq!(column, "frame_number");
            assert_eq!(expected, "UInt32");
            assert_eq!(found, "Int64");
        }
        other => panic!("expected WrongType, got {other:?}"),
    }
}

#[test]
fn wrong_nested_type_is_refused() {
    // unlabeled markers as f32 triples instead of f64
    let batch = vicon_batch();
    let values = Arc::new(arrow_array::Float32Array::from(vec![0.0f32; 3]));
    let item = Arc::new(Field::new_list_field(DataType::Float32, false));
    let fsl = arrow_array::FixedSizeListArray::try_new(item, 3, values, None).unwrap();
    let list_field = Arc::new(Field::new_list_field(fsl.data_type().clone(), false));
    let list =
        ListArray::try_new(list_field, OffsetBuffer::from_lengths([1, 0, 0]), Arc::new(fsl), None)
            .unwrap();
    let foreign = replace_column(
        &batch,
        "unlabeled_markers",
        Field::new("unlabeled_markers", list.data_type().clone(), false),
        Arc::new(list),
    );
    let err = ViconFrame::from_record_batch(&foreign).unwrap_err();
    assert!(matches!(err, SchemaError::WrongType { .. }), "{err:?}");
    assert_eq!(err.field(), Some("unlabeled_markers"));
}

#[test]
fn null_in_required_column_names_row() {
    let batch = vicon_batch();
    let foreign = replace_column(
        &batch,
        "frame_number",
        Field::new("frame_number", DataType::UInt32, true),
        Arc::new(UInt32Array::from(vec![Some(1), None, Some(3)])),
    );
    match ViconFrame::from_record_batch(&foreign) {
        Err(SchemaError::UnexpectedNull { row, field, .. }) => {
            assert_eq!(row, 1);
            assert_eq!(field, "frame_number");
        }
        other => panic!("expected UnexpectedNull, got {other:?}"),
    }
}

#[test]
fn nan_marker_is_named_with_component() {
    let mut rows = vicon_frames();
    rows[2].subjects[0].markers[1].xyz[1] = f64::NAN;
    // The raw stream keeps what the source gave: writing and decoding succeed...
    let batch = ViconFrame::to_record_batch(&rows).unwrap();
    assert!(ViconFrame::from_record_batch(&batch).is_ok());
    // ...and validation names the value.
    match ViconFrame::from_record_batch_validated(&batch) {
        Err(SchemaError::NonFinite { table, row, field, value }) => {
            assert_eq!(table, VICON_TABLE);
            assert_eq!(row, 2);
            assert_eq!(field, "subjects[0].markers[1].xyz[1]");
            assert!(value.is_nan());
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn non_unit_segment_quaternion_is_refused_unless_occluded() {
    let mut rows = vicon_frames();
    rows[0].subjects[0].segments[0].rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
    let batch = ViconFrame::to_record_batch(&rows).unwrap();
    match ViconFrame::from_record_batch_validated(&batch) {
        Err(SchemaError::NonUnitQuaternion { row, field, norm, .. }) => {
            assert_eq!(row, 0);
            assert_eq!(field, "subjects[0].segments[0].rotation_xyzw");
            assert!((norm - 2.0).abs() < 1e-12);
        }
        other => panic!("expected NonUnitQuaternion, got {other:?}"),
    }
    // The fixture's occluded head segment has an all-zero quaternion and is accepted.
    assert_eq!(vicon_frames()[0].subjects[0].segments[1].rotation_xyzw, [0.0; 4]);
    ViconFrame::validate(&vicon_frames()).unwrap();
}

#[test]
fn headset_quaternion_checked_only_when_orientation_valid() {
    let mut rows = headset_samples();
    rows[0].orientation_xyzw = [0.0, 0.0, 0.0, 0.5];
    let err = HeadsetSample::validate(&rows).unwrap_err();
    assert!(matches!(err, SchemaError::NonUnitQuaternion { row: 0, .. }), "{err:?}");
    assert_eq!(err.field(), Some("orientation_xyzw"));
    // Row 2 has no valid bits: its orientation is undefined and not checked.
    let mut rows = headset_samples();
    rows[2].orientation_xyzw = [0.0; 4];
    rows[2].position = [f32::NAN; 3];
    HeadsetSample::validate(&rows).unwrap();
}

#[test]
fn headset_tracked_without_valid_is_refused() {
    let mut rows = headset_samples();
    rows[1].flags = LocationFlags::from_bits(0x8);
    let err = HeadsetSample::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(1), Some("position_tracked")));
}

#[test]
fn controllers_are_checked_like_the_head_and_need_a_valid_bit() {
    HeadsetSample::validate(&headset_samples()).unwrap();
    // Row 3's left controller has only its orientation valid: its position is not checked.
    let mut rows = headset_samples();
    if let Some(p) = rows[3].left_grip.as_mut() {
        p.position = [f32::NAN; 3];
    }
    HeadsetSample::validate(&rows).unwrap();
    let mut rows = headset_samples();
    if let Some(p) = rows[0].right_grip.as_mut() {
        p.orientation_xyzw = [0.0, 0.0, 0.0, 2.0];
    }
    let err = HeadsetSample::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(0), Some("right_grip_orientation_xyzw")));
    let mut rows = headset_samples();
    if let Some(p) = rows[2].right_grip.as_mut() {
        p.flags = LocationFlags::from_bits(0);
    }
    let err = HeadsetSample::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(2), Some("right_grip_flags")));
    let mut rows = headset_samples();
    if let Some(p) = rows[0].left_grip.as_mut() {
        p.flags = LocationFlags::from_bits(0x1 | 0x8);
    }
    let err = HeadsetSample::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(0), Some("left_grip_position_tracked")));
}

#[test]
fn headset_xr_time_monotonic_per_space() {
    // The fixture interleaves spaces; right_grip's XrTime is earlier than view's, which is fine.
    HeadsetSample::validate(&headset_samples()).unwrap();
    let mut rows = headset_samples();
    rows[2].xr_time_ns = 999_999; // view went backwards
    match HeadsetSample::validate(&rows) {
        Err(SchemaError::NonMonotonic { row, field, previous, current, .. }) => {
            assert_eq!((row, field.as_str()), (2, "xr_time_ns"));
            assert_eq!((previous.as_str(), current.as_str()), ("1000000", "999999"));
        }
        other => panic!("expected NonMonotonic, got {other:?}"),
    }
}

#[test]
fn vicon_frame_numbers_must_increase() {
    let mut rows = vicon_frames();
    rows[2].frame_number = rows[1].frame_number;
    match ViconFrame::validate(&rows) {
        Err(SchemaError::NonMonotonic { row, field, expected, .. }) => {
            assert_eq!((row, field.as_str(), expected), (2, "frame_number", "strictly increasing"));
        }
        other => panic!("expected NonMonotonic, got {other:?}"),
    }
    let mut rows = vicon_frames();
    rows[1].latency_s = -0.001;
    let err = ViconFrame::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(1), Some("latency_s")));
}

#[test]
fn schema_version_is_checked() {
    let batch = vicon_batch();
    let future = with_metadata(&batch, &[(SCHEMA_VERSION_KEY, "2.0")]);
    match ViconFrame::from_record_batch(&future) {
        Err(SchemaError::IncompatibleVersion { found, supported, .. }) => {
            assert_eq!(found, "2.0");
            assert_eq!(supported, 1);
        }
        other => panic!("expected IncompatibleVersion, got {other:?}"),
    }
    let garbage = with_metadata(&batch, &[(SCHEMA_VERSION_KEY, "one")]);
    assert!(matches!(
        ViconFrame::from_record_batch(&garbage),
        Err(SchemaError::IncompatibleVersion { .. })
    ));
    let none = with_metadata(&batch, &[]);
    assert!(matches!(
        ViconFrame::from_record_batch(&none),
        Err(SchemaError::MissingVersion { .. })
    ));
    // A newer minor version of the same major is read.
    let minor = with_metadata(&batch, &[(SCHEMA_VERSION_KEY, "1.9")]);
    assert_eq!(ViconFrame::from_record_batch(&minor).unwrap(), vicon_frames());
}

#[test]
fn batch_of_another_table_is_refused() {
    let batch = HeadsetSample::to_record_batch(&headset_samples()).unwrap();
    match ViconFrame::from_record_batch(&batch) {
        Err(SchemaError::WrongTable { table, found }) => {
            assert_eq!((table, found.as_str()), (VICON_TABLE, HEADSET_TABLE));
        }
        other => panic!("expected WrongTable, got {other:?}"),
    }
}

#[test]
fn extra_and_reordered_columns_are_tolerated() {
    let batch = HeadsetSample::to_record_batch(&headset_samples()).unwrap();
    let mut indices: Vec<usize> = (0..batch.num_columns()).collect();
    indices.reverse();
    let reversed = batch.project(&indices).unwrap();
    let mut fields: Vec<Field> =
        reversed.schema().fields().iter().map(|f| f.as_ref().clone()).collect();
    fields.push(Field::new("added_in_1_1", DataType::Utf8, true));
    let mut columns = reversed.columns().to_vec();
    columns.push(Arc::new(StringArray::from(vec![None::<&str>; batch.num_rows()])));
    let schema =
        arrow_schema::Schema::new_with_metadata(fields, reversed.schema().metadata().clone());
    let wider = RecordBatch::try_new(Arc::new(schema), columns).unwrap();
    assert_eq!(HeadsetSample::from_record_batch(&wider).unwrap(), headset_samples());
}

/// A frames batch whose `poses` column is a variable `List<f32>` with the given row lengths.
fn frames_with_pose_lengths(lengths: &[usize]) -> RecordBatch {
    let rows: Vec<FrameRow> =
        (0..lengths.len() as u32).map(|i| frame_row("t", i, false, vec![])).collect();
    let batch = FrameRow::to_record_batch(&rows).unwrap();
    let values: Vec<f32> = rows
        .iter()
        .zip(lengths)
        .flat_map(|(r, &n)| r.poses.iter().copied().cycle().take(n).collect::<Vec<_>>())
        .collect();
    let values: ArrayRef = Arc::new(arrow_array::PrimitiveArray::<Float32Type>::from(values));
    let field = Arc::new(Field::new_list_field(DataType::Float32, true));
    let list =
        ListArray::try_new(field, OffsetBuffer::from_lengths(lengths.to_vec()), values, None)
            .unwrap();
    replace_column(
        &batch,
        "poses",
        Field::new("poses", list.data_type().clone(), true),
        Arc::new(list),
    )
}

#[test]
fn variable_list_for_fixed_vector_is_read_when_lengths_match() {
    let batch = frames_with_pose_lengths(&[POSE_DIM, POSE_DIM]);
    let expected: Vec<FrameRow> = (0..2).map(|i| frame_row("t", i, false, vec![])).collect();
    assert_eq!(FrameRow::from_record_batch(&batch).unwrap(), expected);
}

#[test]
fn list_length_mismatch_names_row_and_counts() {
    let batch = frames_with_pose_lengths(&[POSE_DIM, POSE_DIM - 1]);
    match FrameRow::from_record_batch(&batch) {
        Err(SchemaError::LengthMismatch { table, row, field, expected, found }) => {
            assert_eq!(table, FRAMES_TABLE);
            assert_eq!((row, field.as_str()), (1, "poses"));
            assert_eq!((expected, found), (POSE_DIM, POSE_DIM - 1));
        }
        other => panic!("expected LengthMismatch, got {other:?}"),
    }
}

#[test]
fn null_inside_a_list_names_the_item() {
    let rows = clip_rows();
    let batch = ClipRow::to_record_batch(&rows).unwrap();
    // text_variants as List<nullable Utf8> with a null second item in row 0
    let values: ArrayRef = Arc::new(StringArray::from(vec![Some("a"), None]));
    let field = Arc::new(Field::new_list_field(DataType::Utf8, true));
    let list =
        ListArray::try_new(field, OffsetBuffer::from_lengths([2, 0, 0, 0]), values, None).unwrap();
    let foreign = replace_column(
        &batch,
        "text_variants",
        Field::new("text_variants", list.data_type().clone(), false),
        Arc::new(list),
    );
    match ClipRow::from_record_batch(&foreign) {
        Err(SchemaError::UnexpectedNull { row, field, .. }) => {
            assert_eq!((row, field.as_str()), (0, "text_variants[1]"));
        }
        other => panic!("expected UnexpectedNull, got {other:?}"),
    }
}

#[test]
fn unknown_event_kind_and_missing_attribute() {
    let rows = session_events();
    let batch = SessionEvent::to_record_batch(&rows).unwrap();
    let kinds =
        batch.column_by_name("kind").unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    let mut renamed: Vec<String> = (0..kinds.len()).map(|i| kinds.value(i).to_string()).collect();
    renamed[3] = "teleport".into();
    let foreign = replace_column(
        &batch,
        "kind",
        Field::new("kind", DataType::Utf8, false),
        Arc::new(StringArray::from(renamed)),
    );
    match SessionEvent::from_record_batch(&foreign) {
        Err(SchemaError::InvalidValue { row, field, value, .. }) => {
            assert_eq!((row, field.as_str(), value.as_str()), (3, "kind", "teleport"));
        }
        other => panic!("expected InvalidValue, got {other:?}"),
    }
    // A grasp row (index 6 in the fixture) with its hand nulled out.
    assert!(matches!(rows[6].kind, EventKind::Grasp { .. }));
    let hands =
        batch.column_by_name("hand").unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    let mut h: Vec<Option<String>> =
        (0..hands.len()).map(|i| hands.is_valid(i).then(|| hands.value(i).to_string())).collect();
    h[6] = None;
    let foreign = replace_column(
        &batch,
        "hand",
        Field::new("hand", DataType::Utf8, true),
        Arc::new(StringArray::from(h)),
    );
    let err = SessionEvent::from_record_batch(&foreign).unwrap_err();
    assert!(matches!(err, SchemaError::UnexpectedNull { row: 6, .. }), "{err:?}");
    assert_eq!(err.field(), Some("hand"));
}

#[test]
fn event_semantics_are_checked() {
    let mut rows = session_events();
    rows[8].kind = EventKind::SourceGap {
        source: "vicon".into(),
        first_missing: 10,
        last_missing: 12,
        count: 2,
        reason: None,
    };
    let err = SessionEvent::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(8), Some("frame_count")));
    let mut rows = session_events();
    rows[5].id = rows[4].id;
    let err = SessionEvent::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(5), Some("id")));
}

#[test]
fn clip_semantics_are_checked() {
    let mut rows = clip_rows();
    rows[2].goal = Some([0.0; 3]); // goal_kind is none
    let err = ClipRow::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(2), Some("goal")));
    let mut rows = clip_rows();
    rows[1].hand_contact_frame = Some(rows[1].end_frame);
    let err = ClipRow::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(1), Some("hand_contact_frame")));
    let mut rows = clip_rows();
    rows[0].end_frame = rows[0].start_frame;
    let err = ClipRow::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(0), Some("end_frame")));
}

#[test]
fn frame_semantics_are_checked() {
    let mut rows = frame_rows();
    rows[1].objects[1].rotation_xyzw = [0.0, 0.0, 0.0, 0.0];
    let err = FrameRow::validate(&rows).unwrap_err();
    assert!(matches!(err, SchemaError::NonUnitQuaternion { row: 1, .. }), "{err:?}");
    assert_eq!(err.field(), Some("objects[1].rotation_xyzw"));
    let mut rows = frame_rows();
    rows[2].joints[27][2] = f32::INFINITY;
    let err = FrameRow::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(2), Some("joints[27][2]")));
    // Row 3 restarts at frame 0 for the mirrored copy: allowed. Within one run it is not.
    let mut rows = frame_rows();
    rows[3].mirrored = false;
    let err = FrameRow::validate(&rows).unwrap_err();
    assert_eq!((err.row(), err.field()), (Some(3), Some("frame_index")));
}

#[test]
fn errors_display_table_row_and_field() {
    let mut rows = vicon_frames();
    rows[0].unlabeled_markers[1][0] = f64::INFINITY;
    let text = ViconFrame::validate(&rows).unwrap_err().to_string();
    assert!(text.contains("vicon_frames"), "{text}");
    assert!(text.contains("row 0"), "{text}");
    assert!(text.contains("unlabeled_markers[1][0]"), "{text}");
}
