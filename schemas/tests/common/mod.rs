//! Sample records and Arrow IPC / Parquet round-trip helpers shared by the integration tests.
#![allow(dead_code)]

use std::fmt::Debug;
use std::io::Cursor;
use std::sync::Arc;

use arrow_array::{ArrayRef, RecordBatch};
use arrow_ipc::reader::StreamReader;
use arrow_ipc::writer::StreamWriter;
use arrow_schema::{Field, Schema};
use lingo_schemas::event::Instruction;
use lingo_schemas::store::{JOINT_COUNT, POSE_DIM};
use lingo_schemas::*;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

/// Writes one batch to an Arrow IPC stream in memory and reads it back.
pub fn via_ipc(batch: &RecordBatch) -> Vec<RecordBatch> {
    let mut buf = Vec::new();
    {
        let mut w = StreamWriter::try_new(&mut buf, &batch.schema()).unwrap();
        w.write(batch).unwrap();
        w.finish().unwrap();
    }
    StreamReader::try_new(Cursor::new(buf), None).unwrap().collect::<Result<Vec<_>, _>>().unwrap()
}

/// Writes one batch to a zstd Parquet file on disk and reads it back.
pub fn via_parquet(batch: &RecordBatch) -> Vec<RecordBatch> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.parquet");
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).unwrap()))
        .build();
    let mut w =
        ArrowWriter::try_new(std::fs::File::create(&path).unwrap(), batch.schema(), Some(props))
            .unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&path).unwrap()).unwrap();
    // The Parquet reader strips schema metadata from the batches it yields; the file schema
    // (with `lingo.schema_version`) is on the builder, and readers must put it back.
    let file_schema = builder.schema().clone();
    builder.build().unwrap().map(|b| b.unwrap().with_schema(file_schema.clone()).unwrap()).collect()
}

/// Rust -> RecordBatch -> IPC and Parquet -> RecordBatch -> Rust must give `rows` back exactly.
pub fn assert_round_trips<T: Record + PartialEq + Debug>(rows: &[T]) {
    let batch = T::to_record_batch(rows).unwrap();
    assert_eq!(batch.num_rows(), rows.len());
    assert_eq!(T::from_record_batch(&batch).unwrap(), rows, "in-memory");
    for (how, batches) in [("ipc", via_ipc(&batch)), ("parquet", via_parquet(&batch))] {
        let mut back = Vec::new();
        for b in &batches {
            assert_eq!(
                b.schema().metadata().get(SCHEMA_VERSION_KEY).map(String::as_str),
                Some(SCHEMA_VERSION),
                "{how}: version metadata lost"
            );
            back.extend(T::from_record_batch(b).unwrap());
        }
        assert_eq!(back, rows, "{how}");
    }
}

/// `batch` with column `name` replaced by `array` under `field` (metadata kept).
pub fn replace_column(
    batch: &RecordBatch,
    name: &str,
    field: Field,
    array: ArrayRef,
) -> RecordBatch {
    let schema = batch.schema();
    let idx = schema.index_of(name).unwrap();
    let mut fields: Vec<Field> = schema.fields().iter().map(|f| f.as_ref().clone()).collect();
    fields[idx] = field;
    let mut columns = batch.columns().to_vec();
    columns[idx] = array;
    let schema = Schema::new_with_metadata(fields, schema.metadata().clone());
    RecordBatch::try_new(Arc::new(schema), columns).unwrap()
}

/// `batch` with its schema metadata replaced.
pub fn with_metadata(batch: &RecordBatch, pairs: &[(&str, &str)]) -> RecordBatch {
    let meta: std::collections::HashMap<String, String> =
        pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let schema = batch.schema().as_ref().clone().with_metadata(meta);
    RecordBatch::try_new(Arc::new(schema), batch.columns().to_vec()).unwrap()
}

pub fn marker(name: &str, xyz: [f64; 3], occluded: bool) -> LabeledMarker {
    LabeledMarker { name: name.into(), xyz, occluded }
}

/// Three frames: two subjects with markers and segments, an occluded segment, an empty subject,
/// a frame with no subjects, with and without timecode and hardware frame number.
pub fn vicon_frames() -> Vec<ViconFrame> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let actor = SubjectFrame {
        name: "actor".into(),
        markers: vec![
            marker("LFHD", [101.5, -20.25, 1650.125], false),
            marker("RFHD", [0.0, 0.0, 0.0], true),
        ],
        segments: vec![
            SegmentPose {
                name: "pelvis".into(),
                translation: [10.0, 20.0, 980.5],
                rotation_xyzw: [0.0, 0.0, h, h],
                occluded: false,
            },
            SegmentPose {
                name: "head".into(),
                translation: [0.0; 3],
                rotation_xyzw: [0.0; 4],
                occluded: true,
            },
        ],
    };
    let empty = SubjectFrame { name: "cup".into(), markers: vec![], segments: vec![] };
    let tc = |standard| ViconTimecode {
        hours: 10,
        minutes: 59,
        seconds: 58,
        frames: 24,
        sub_frame: 3,
        field_flag: true,
        standard,
        sub_frames_per_frame: 4,
        user_bits: 0xdead_beef,
    };
    vec![
        ViconFrame {
            frame_number: 1000,
            hardware_frame_number: Some(77_000),
            frame_rate_hz: 120.0,
            timecode: Some(tc(TimecodeStandard::Pal)),
            host_receive_ns: 5_000_000_000,
            est_capture_ns: 4_988_000_000,
            latency_s: 0.012,
            subjects: vec![actor.clone(), empty],
            unlabeled_markers: vec![[1.0, 2.0, 3.0], [-4.0, 5.5, 6.25]],
        },
        ViconFrame {
            frame_number: 1001,
            hardware_frame_number: None,
            frame_rate_hz: 120.0,
            timecode: None,
            host_receive_ns: 5_008_333_333,
            est_capture_ns: 4_996_333_333,
            latency_s: 0.012,
            subjects: vec![],
            unlabeled_markers: vec![],
        },
        ViconFrame {
            frame_number: 1003,
            hardware_frame_number: Some(77_003),
            frame_rate_hz: 120.0,
            timecode: Some(tc(TimecodeStandard::NtscDrop)),
            host_receive_ns: 5_025_000_000,
            est_capture_ns: 5_013_000_000,
            latency_s: 0.012,
            subjects: vec![actor],
            unlabeled_markers: vec![[7.0, 8.0, 9.0]],
        },
    ]
}

pub fn headset_samples() -> Vec<HeadsetSample> {
    let s = |xr: i64, host: i64, space: &str, bits: u64| HeadsetSample {
        xr_time_ns: xr,
        host_receive_ns: host,
        est_capture_ns: host - 3_000_000,
        position: [0.1, 1.6, -0.25],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        flags: LocationFlags::from_bits(bits),
        space: space.into(),
        left_grip: None,
        right_grip: None,
    };
    let grip = |x: f32, bits: u64| ControllerPose {
        position: [x, 1.1, -0.3],
        orientation_xyzw: [0.0, 0.6, 0.0, 0.8],
        flags: LocationFlags::from_bits(bits),
    };
    let mut rows = vec![
        s(1_000_000, 10, "view", 0xf),
        s(1_000_100, 11, "left_grip", 0x3),
        s(1_011_111, 12, "view", 0x0),
        s(1_011_000, 13, "right_grip", 0x1),
    ];
    // Both controllers, one only, none, and one with its orientation alone valid.
    rows[0].left_grip = Some(grip(-0.2, 0xf));
    rows[0].right_grip = Some(grip(0.2, 0xf));
    rows[2].right_grip = Some(grip(0.25, 0x3));
    rows[3].left_grip = Some(grip(-0.25, 0x1));
    rows
}

/// One event of every kind (and every correction action), with and without optional values.
pub fn session_events() -> Vec<SessionEvent> {
    let instruction = |index, goal, target: Option<&str>| Instruction {
        index,
        text: "sit down on the sofa".into(),
        motion_type: "sit".into(),
        target_object: target.map(String::from),
        goal,
    };
    let kinds = vec![
        EventKind::TakeStart { take_id: "t001".into(), name: "warm-up".into() },
        EventKind::SourceUp { source: "vicon".into() },
        EventKind::InstructionShown(instruction(0, Some([1.0, 0.0, -2.5]), Some("sofa_0"))),
        EventKind::InstructionAdvanced(instruction(1, None, None)),
        EventKind::LocomotionHint { direction: LocomotionDirection::TurnLeft },
        EventKind::LocomotionHint { direction: LocomotionDirection::Stop },
        EventKind::Grasp { hand: Hand::Left, object_id: "cup_1".into() },
        EventKind::Release { hand: Hand::Right, object_id: "cup_1".into() },
        EventKind::SourceGap {
            source: "vicon".into(),
            first_missing: 1001,
            last_missing: 1002,
            count: 2,
            reason: None,
        },
        EventKind::SourceGap {
            source: "headset".into(),
            first_missing: 7,
            last_missing: 7,
            count: 1,
            reason: Some("runtime paused".into()),
        },
        EventKind::LateFrame { source: "vicon".into(), frame: 1003, late_ns: 4_500_000 },
        EventKind::DiskStall { stall_ns: 250_000_000, path: Some("markers-000.arrows".into()) },
        EventKind::DiskStall { stall_ns: 0, path: None },
        EventKind::SourceDown { source: "headset".into(), reason: Some("usb reset".into()) },
        EventKind::SourceDown { source: "vicon".into(), reason: None },
        EventKind::RecorderFailed {
            reason: "markers-000.arrows: No space left on device".into(),
            since_durable_ns: 48_000_000,
        },
        EventKind::SegmentRetried {
            path: "markers-003.arrows".into(),
            reason: "Too many open files (os error 24)".into(),
            attempts: 4,
            waited_ns: 350_000_000,
        },
        EventKind::CalibrationEstimated {
            estimate: lingo_schemas::CalibrationEstimate {
                stage_to_vicon_rotation_xyzw: [0.5, 0.0, 0.0, 0.866_025_403_784_438_6],
                stage_to_vicon_translation_m: [0.125, -2.5, 0.0],
                body_in_headset_rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                body_in_headset_translation_m: [0.0, -0.08, -0.1],
                rms_position_m: 0.0012,
                rms_angle_deg: 0.15,
                inliers: 480,
                pairs: 500,
                host_ns: 12_000_000_000,
            },
        },
        EventKind::Note { text: "actor sneezed".into() },
        EventKind::Correction { corrects: 7, action: CorrectionAction::Undo },
        EventKind::Correction { corrects: 7, action: CorrectionAction::Retime { host_ns: -5 } },
        EventKind::Correction {
            corrects: 8,
            action: CorrectionAction::SetHand { hand: Hand::Left },
        },
        EventKind::Correction {
            corrects: 8,
            action: CorrectionAction::SetObject { object_id: "mug_2".into() },
        },
        EventKind::TakeStop { take_id: "t001".into(), name: "warm-up".into() },
    ];
    kinds
        .into_iter()
        .enumerate()
        .map(|(i, kind)| SessionEvent {
            id: i as u64 + 1,
            host_ns: 1_000 * i as i64,
            origin: if i.is_multiple_of(2) { "assistant".into() } else { "daemon".into() },
            kind,
        })
        .collect()
}

pub fn frame_row(take: &str, index: u32, mirrored: bool, objects: Vec<ObjectPose>) -> FrameRow {
    let mut poses = [0.0f32; POSE_DIM];
    for (k, p) in poses.iter_mut().enumerate() {
        *p = (k as f32 * 0.01).sin();
    }
    let mut joints = [[0.0f32; 3]; JOINT_COUNT];
    for (j, joint) in joints.iter_mut().enumerate() {
        *joint = [j as f32 * 0.1, 1.0 + j as f32 * 0.01, -(j as f32)];
    }
    FrameRow {
        scene_id: "living_room".into(),
        take_id: take.into(),
        frame_index: index,
        time_s: f64::from(index) / 30.0,
        poses,
        trans: [0.5, 0.9, -1.25],
        betas: (0..10).map(|b| b as f32 * -0.1).collect(),
        joints,
        objects,
        contact_left: index.is_multiple_of(2),
        contact_right: mirrored,
        mirrored,
        marker_rms_m: 0.004,
        marker_flags: vec![0, 1, 2, 4, 8, 16],
        marker_residual_m: vec![0.001, 0.25, 0.0, 0.02, 0.003, 0.0],
    }
}

pub fn frame_rows() -> Vec<FrameRow> {
    let cup = ObjectPose {
        object_id: "cup_1".into(),
        translation: [0.3, 0.8, 0.1],
        rotation_xyzw: [0.0, 0.6, 0.0, 0.8],
    };
    let mut empty_betas = frame_row("t001", 2, false, vec![]);
    empty_betas.betas.clear();
    vec![
        frame_row("t001", 0, false, vec![cup.clone()]),
        frame_row("t001", 1, false, vec![cup.clone(), cup]),
        empty_betas,
        frame_row("t001", 0, true, vec![]),
    ]
}

pub fn clip_rows() -> Vec<ClipRow> {
    let base = ClipRow {
        clip_id: "t001-000".into(),
        scene_id: "living_room".into(),
        take_id: "t001".into(),
        start_frame: 0,
        end_frame: 90,
        motion_type: "walk".into(),
        stage: Stage::Locomotion,
        text: "walk to the left of the sofa".into(),
        text_variants: vec!["go left of the couch".into(), "head to the sofa's left".into()],
        goal: Some([1.0, 0.0, -2.0]),
        goal_kind: GoalKind::Pelvis,
        object_id: None,
        hand: None,
        hand_contact_frame: None,
        mirrored: false,
        source_clip_id: None,
    };
    vec![
        base.clone(),
        ClipRow {
            clip_id: "t001-001".into(),
            start_frame: 90,
            end_frame: 150,
            motion_type: "pick_up".into(),
            stage: Stage::Grasp,
            text: "pick up the cup".into(),
            text_variants: vec![],
            goal: Some([0.3, 0.8, 0.1]),
            goal_kind: GoalKind::Hand,
            object_id: Some("cup_1".into()),
            hand: Some(Hand::Right),
            hand_contact_frame: Some(130),
            ..base.clone()
        },
        ClipRow {
            clip_id: "t001-002".into(),
            stage: Stage::Interaction,
            goal: None,
            goal_kind: GoalKind::None,
            ..base.clone()
        },
        ClipRow {
            clip_id: "t001-000-m".into(),
            stage: Stage::Release,
            text: "walk to the right of the sofa".into(),
            mirrored: true,
            source_clip_id: Some("t001-000".into()),
            hand: Some(Hand::Left),
            ..base
        },
    ]
}
