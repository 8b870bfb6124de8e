//! Every record family survives Rust -> RecordBatch -> Arrow IPC stream / zstd Parquet ->
//! RecordBatch -> Rust unchanged, including nulls, empty lists and every enum value.
#![allow(clippy::unwrap_used)] // tests may unwrap; helpers outside #[test] fns need this

mod common;

use arrow_array::{Array, StringArray};
use common::*;
use lingo_schemas::*;

#[test]
fn vicon_frames_round_trip() {
    let rows = vicon_frames();
    ViconFrame::validate(&rows).unwrap();
    assert_round_trips(&rows);
}

#[test]
fn every_timecode_standard_round_trips() {
    let template = vicon_frames().remove(0);
    let rows: Vec<ViconFrame> = TimecodeStandard::ALL
        .iter()
        .enumerate()
        .map(|(i, &standard)| {
            let mut f = template.clone();
            f.frame_number = i as u32;
            if let Some(tc) = f.timecode.as_mut() {
                tc.standard = standard;
            }
            f
        })
        .collect();
    assert_round_trips(&rows);
}

#[test]
fn headset_samples_round_trip() {
    let rows = headset_samples();
    HeadsetSample::validate(&rows).unwrap();
    assert_round_trips(&rows);
}

#[test]
fn every_event_variant_round_trips() {
    let rows = session_events();
    SessionEvent::validate(&rows).unwrap();
    // Guard the fixture itself: it must cover every kind named in the schema docs.
    let mut names: Vec<&str> = rows.iter().map(|e| e.kind.name()).collect();
    names.sort_unstable();
    names.dedup();
    let mut all: Vec<&str> = event::KIND_NAMES.split('|').collect();
    all.sort_unstable();
    assert_eq!(names, all);
    assert_round_trips(&rows);
}

#[test]
fn every_locomotion_direction_round_trips() {
    let rows: Vec<SessionEvent> = LocomotionDirection::ALL
        .iter()
        .enumerate()
        .map(|(i, &direction)| SessionEvent {
            id: i as u64,
            host_ns: i as i64,
            origin: "controller".into(),
            kind: EventKind::LocomotionHint { direction },
        })
        .collect();
    assert_round_trips(&rows);
}

#[test]
fn event_attributes_are_plain_nullable_columns() {
    let rows = session_events();
    let batch = SessionEvent::to_record_batch(&rows).unwrap();
    let hand =
        batch.column_by_name("hand").unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    let kind =
        batch.column_by_name("kind").unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    for (i, e) in rows.iter().enumerate() {
        assert_eq!(kind.value(i), e.kind.name());
        let expected = match &e.kind {
            EventKind::Grasp { hand, .. } | EventKind::Release { hand, .. } => Some(hand.as_str()),
            EventKind::Correction { action: CorrectionAction::SetHand { hand }, .. } => {
                Some(hand.as_str())
            }
            _ => None,
        };
        assert_eq!(hand.is_valid(i).then(|| hand.value(i)), expected, "row {i}");
    }
}

#[test]
fn events_serialise_to_tagged_json_and_back() {
    let rows = session_events();
    let text = serde_json::to_string(&rows).unwrap();
    let back: Vec<SessionEvent> = serde_json::from_str(&text).unwrap();
    assert_eq!(back, rows);
    let grasp = serde_json::to_value(&rows[6]).unwrap();
    assert_eq!(grasp["kind"], "grasp");
    assert_eq!(grasp["hand"], "left");
    assert_eq!(grasp["id"], 7);
    // a kind whose payload has a field named like the event's keeps both (the consoles get
    // this JSON)
    let cal = rows.iter().find(|e| e.kind.name() == "calibration_estimated").unwrap();
    let json = serde_json::to_value(cal).unwrap();
    assert_eq!(json["estimate"]["host_ns"], 12_000_000_000i64);
    assert_eq!(json["host_ns"], cal.host_ns);
}

#[test]
fn store_frames_round_trip() {
    let rows = frame_rows();
    FrameRow::validate(&rows).unwrap();
    assert_round_trips(&rows);
}

#[test]
fn store_clips_round_trip() {
    let rows = clip_rows();
    ClipRow::validate(&rows).unwrap();
    assert_round_trips(&rows);
}

#[test]
fn empty_batches_round_trip() {
    assert_round_trips::<ViconFrame>(&[]);
    assert_round_trips::<HeadsetSample>(&[]);
    assert_round_trips::<SessionEvent>(&[]);
    assert_round_trips::<FrameRow>(&[]);
    assert_round_trips::<ClipRow>(&[]);
}

#[test]
fn schemas_carry_version_and_table_name() {
    let schemas = [
        (ViconFrame::schema(), VICON_TABLE),
        (HeadsetSample::schema(), HEADSET_TABLE),
        (SessionEvent::schema(), EVENTS_TABLE),
        (FrameRow::schema(), FRAMES_TABLE),
        (ClipRow::schema(), CLIPS_TABLE),
    ];
    for (schema, table) in schemas {
        assert_eq!(schema.metadata()[SCHEMA_VERSION_KEY], SCHEMA_VERSION);
        assert_eq!(schema.metadata()[TABLE_NAME_KEY], table);
    }
    assert_eq!(<ViconFrame as Record>::TABLE, VICON_TABLE);
}

#[test]
fn fixed_vectors_use_fixed_size_lists() {
    use arrow_schema::DataType;
    let frames = FrameRow::schema();
    for (name, size) in [("poses", 165), ("trans", 3), ("joints", 84)] {
        match frames.field_with_name(name).unwrap().data_type() {
            DataType::FixedSizeList(item, n) => {
                assert_eq!(*n, size, "{name}");
                assert_eq!(item.data_type(), &DataType::Float32, "{name}");
            }
            other => panic!("{name}: {other}"),
        }
    }
}

#[test]
fn estimate_capture_subtracts_latency() {
    assert_eq!(ViconFrame::estimate_capture_ns(1_000_000_000, 0.0125), 987_500_000);
    assert_eq!(ViconFrame::estimate_capture_ns(5, 0.0), 5);
}

#[test]
fn sliced_batches_decode_their_own_rows() {
    // Slicing leaves non-zero offsets into lists and fixed-size lists.
    let rows = vicon_frames();
    let batch = ViconFrame::to_record_batch(&rows).unwrap();
    assert_eq!(ViconFrame::from_record_batch(&batch.slice(1, 2)).unwrap(), rows[1..3]);
    let rows = frame_rows();
    let batch = FrameRow::to_record_batch(&rows).unwrap();
    assert_eq!(FrameRow::from_record_batch(&batch.slice(1, 3)).unwrap(), rows[1..4]);
    let rows = session_events();
    let batch = SessionEvent::to_record_batch(&rows).unwrap();
    assert_eq!(SessionEvent::from_record_batch(&batch.slice(2, 5)).unwrap(), rows[2..7]);
    let rows = clip_rows();
    let batch = ClipRow::to_record_batch(&rows).unwrap();
    assert_eq!(ClipRow::from_record_batch(&batch.slice(1, 2)).unwrap(), rows[1..3]);
}

#[test]
fn every_decoder_refuses_every_other_table_without_panicking() {
    // Strip the table name so each decoder has to find the mismatch in the columns themselves.
    let batches = [
        ViconFrame::to_record_batch(&vicon_frames()).unwrap(),
        HeadsetSample::to_record_batch(&headset_samples()).unwrap(),
        SessionEvent::to_record_batch(&session_events()).unwrap(),
        FrameRow::to_record_batch(&frame_rows()).unwrap(),
        ClipRow::to_record_batch(&clip_rows()).unwrap(),
    ];
    for (i, b) in batches.iter().enumerate() {
        let b = with_metadata(b, &[(SCHEMA_VERSION_KEY, SCHEMA_VERSION)]);
        let results = [
            ViconFrame::from_record_batch(&b).is_ok(),
            HeadsetSample::from_record_batch(&b).is_ok(),
            SessionEvent::from_record_batch(&b).is_ok(),
            FrameRow::from_record_batch(&b).is_ok(),
            ClipRow::from_record_batch(&b).is_ok(),
        ];
        for (j, ok) in results.into_iter().enumerate() {
            assert_eq!(ok, i == j, "batch {i} decoded by decoder {j}");
        }
    }
}

#[test]
fn marker_residuals_keep_nan_and_files_without_the_column_read_as_empty() {
    use std::sync::Arc;
    let mut rows = frame_rows();
    rows[0].marker_residual_m = vec![0.002, f32::NAN, 0.01];
    let batch = FrameRow::to_record_batch(&rows).unwrap();
    let back = FrameRow::from_record_batch(&batch).unwrap();
    let r = &back[0].marker_residual_m;
    assert_eq!(r.len(), 3);
    assert!(r[0] == 0.002 && r[1].is_nan() && r[2] == 0.01, "{r:?}");
    // a store written before the column (schema 1.1 without it) still reads
    let schema = batch.schema();
    let idx = schema.index_of("marker_residual_m").unwrap();
    let mut fields: Vec<arrow_schema::Field> =
        schema.fields().iter().map(|f| f.as_ref().clone()).collect();
    let mut columns = batch.columns().to_vec();
    fields.remove(idx);
    columns.remove(idx);
    let old = arrow_array::RecordBatch::try_new(
        Arc::new(arrow_schema::Schema::new_with_metadata(fields, schema.metadata().clone())),
        columns,
    )
    .unwrap();
    let back = FrameRow::from_record_batch(&old).unwrap();
    assert!(back.iter().all(|f| f.marker_residual_m.is_empty()));
    assert_eq!(back[1].marker_flags, rows[1].marker_flags);
}

/// Floats carried as JSON inside a take (a calibration estimate in the event table, the
/// manifest's calibration) come back bit for bit: serde_json's default float parser is off by
/// one unit in the last place for about 9% of 17-digit values, which made a take's estimate
/// differ from the one the daemon showed (calibrate_live failed on it in CI).
#[test]
fn json_carried_floats_round_trip_exactly() {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let rows: Vec<SessionEvent> = (0..2000)
        .map(|i| SessionEvent {
            id: i,
            host_ns: i as i64,
            origin: "calibration".into(),
            kind: EventKind::CalibrationEstimated {
                estimate: CalibrationEstimate {
                    stage_to_vicon_rotation_xyzw: [next(), next(), next(), next()],
                    stage_to_vicon_translation_m: [next() * 5.0, -next(), next()],
                    body_in_headset_rotation_xyzw: [next(), next(), next(), next()],
                    body_in_headset_translation_m: [next(), next() * 0.1, -next()],
                    rms_position_m: next() * 0.005,
                    rms_angle_deg: next(),
                    inliers: 100,
                    pairs: 120,
                    host_ns: 1,
                },
            },
        })
        .collect();
    assert_round_trips(&rows);
    let text = serde_json::to_string(&rows).unwrap();
    let back: Vec<SessionEvent> = serde_json::from_str(&text).unwrap();
    assert_eq!(back, rows);
}

#[test]
fn a_headset_file_of_schema_1_1_reads_with_both_controllers_absent() {
    // The first 24 rows of the fixture take's headset segment as the 1.1 recorder wrote it
    // (no controller columns), in two batches; values below as pyarrow reads them.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/headset-schema-1.1.arrows");
    let file = std::fs::File::open(path).unwrap();
    let reader = arrow_ipc::reader::StreamReader::try_new(file, None).unwrap();
    assert_eq!(reader.schema().metadata()[SCHEMA_VERSION_KEY], "1.1");
    assert!(reader.schema().column_with_name("left_grip_position").is_none());
    let mut rows = Vec::new();
    for batch in reader {
        rows.extend(HeadsetSample::from_record_batch(&batch.unwrap()).unwrap());
    }
    assert_eq!(rows.len(), 24);
    HeadsetSample::validate(&rows).unwrap();
    assert_eq!(rows[0].xr_time_ns, 1_000_027_724_782);
    assert_eq!(rows[23].est_capture_ns, 283_280_338);
    assert_eq!(rows[23].orientation_xyzw[0], 0.239_805_88);
    assert!(rows.iter().all(|r| r.left_grip.is_none() && r.right_grip.is_none()));
    // Written again, it carries the 1.2 controller columns, all null.
    let batch = HeadsetSample::to_record_batch(&rows).unwrap();
    for name in ["left_grip_position", "right_grip_orientation_xyzw", "left_grip_flags"] {
        assert_eq!(batch.column_by_name(name).unwrap().null_count(), 24, "{name}");
    }
    assert_eq!(HeadsetSample::from_record_batch(&batch).unwrap(), rows);
}

#[test]
fn controller_columns_are_null_exactly_where_a_controller_is_absent() {
    use arrow_array::UInt8Array;
    let rows = headset_samples();
    let batch = HeadsetSample::to_record_batch(&rows).unwrap();
    let schema = batch.schema();
    for hand in ["left_grip", "right_grip"] {
        for part in ["position", "orientation_xyzw", "flags"] {
            let name = format!("{hand}_{part}");
            assert!(schema.field_with_name(&name).unwrap().is_nullable(), "{name}");
            let col = batch.column_by_name(&name).unwrap();
            for (i, r) in rows.iter().enumerate() {
                let pose = if hand == "left_grip" { r.left_grip } else { r.right_grip };
                assert_eq!(col.is_valid(i), pose.is_some(), "{name} row {i}");
            }
        }
    }
    let flags =
        batch.column_by_name("right_grip_flags").unwrap().as_any().downcast_ref::<UInt8Array>();
    assert_eq!(flags.unwrap().value(2), 0x3);
}

#[test]
fn a_partly_null_or_out_of_range_controller_is_refused() {
    use std::sync::Arc;
    let batch = HeadsetSample::to_record_batch(&headset_samples()).unwrap();
    let replace = |name: &str, col: arrow_array::ArrayRef| {
        let idx = batch.schema().index_of(name).unwrap();
        let mut columns = batch.columns().to_vec();
        columns[idx] = col;
        arrow_array::RecordBatch::try_new(batch.schema(), columns).unwrap()
    };
    // Row 0's left controller has a pose but no flags.
    let flags = arrow_array::UInt8Array::from(vec![None, None, None, Some(1)]);
    let err = HeadsetSample::from_record_batch(&replace("left_grip_flags", Arc::new(flags)))
        .unwrap_err()
        .to_string();
    assert!(err.contains("left_grip") && err.contains("row 0"), "{err}");
    let flags = arrow_array::UInt8Array::from(vec![Some(0x1f), None, Some(3), None]);
    let err = HeadsetSample::from_record_batch(&replace("right_grip_flags", Arc::new(flags)))
        .unwrap_err()
        .to_string();
    assert!(err.contains("right_grip_flags") && err.contains("31"), "{err}");
}
