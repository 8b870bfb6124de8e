//! Raw VICON frames, one row per DataStream SDK frame, exactly as the SDK gave them: frame
//! number, timecode, hardware frame number, latency, and per subject the labeled markers and
//! segment poses in VICON's world (Z up, millimetres, f64), plus the unlabeled markers.
//!
//! Layout: `subjects` is `List<Struct{name, markers: List<Struct>, segments: List<Struct>}>`,
//! `unlabeled_markers` is `List<FixedSizeList<f64, 3>>`, `timecode` a nullable struct.
//!
//! `timecode` holds `GetTimecode` per frame (hours, minutes, seconds, frames, sub_frame,
//! field_flag, standard, sub_frames_per_frame, user_bits), null where the server sends none
//! (standard `none`); it is what lines a take up with video recorded against the same
//! timecode. It has been in the table since schema 1.0, so every take reads it.

use std::sync::Arc;

use arrow_array::types::{Float64Type, Int64Type, UInt32Type};
use arrow_array::{
    Array, ArrayRef, BooleanArray, ListArray, PrimitiveArray, RecordBatch, StringArray, StructArray,
};
use arrow_buffer::NullBuffer;
use arrow_schema::{ArrowError, DataType, Field, Fields, SchemaRef};
use serde::{Deserialize, Serialize};

use crate::VICON_TABLE as TABLE;
use crate::columns::{
    At, Fixed, Reader, child, child_fixed, fixed_array, fixed_type, list_array, list_type,
    list_values, prim, struct_array, table_schema,
};
use crate::error::SchemaError;
use crate::validate::{finite, finite_scalar, monotonic, require, unit_quaternion};

/// One VICON DataStream frame as the SDK reported it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViconFrame {
    /// `GetFrameNumber`: the server's frame counter.
    pub frame_number: u32,
    /// `GetHardwareFrameNumber`, the camera system's own stamp; `None` if the call failed.
    pub hardware_frame_number: Option<u32>,
    /// `GetFrameRate` in Hz at the time of this frame.
    pub frame_rate_hz: f64,
    /// `GetTimecode`; `None` when the server has no timecode source (call did not succeed).
    pub timecode: Option<ViconTimecode>,
    /// Host monotonic clock when the frame was received, ns.
    pub host_receive_ns: i64,
    /// Estimated capture time on the host clock, ns, never later than `host_receive_ns`:
    /// from a live VICON source, the frame number and rate fitted to the receive times with
    /// the latency as the prior (`lingo_capture::frame_clock`); the other sources document
    /// theirs (receive minus `latency_s` where they know no better).
    pub est_capture_ns: i64,
    /// `GetLatencyTotal` in seconds.
    pub latency_s: f64,
    /// Per-subject markers and segments, in SDK order.
    pub subjects: Vec<SubjectFrame>,
    /// `GetUnlabeledMarkerGlobalTranslation` for every unlabeled marker, source units (mm).
    pub unlabeled_markers: Vec<[f64; 3]>,
}

impl ViconFrame {
    /// The estimated capture time for a receive time and SDK latency (rounded to whole ns).
    pub fn estimate_capture_ns(host_receive_ns: i64, latency_s: f64) -> i64 {
        // `as` saturates for out-of-range floats and maps NaN to 0, which is what we want here.
        host_receive_ns.saturating_sub((latency_s * 1e9).round() as i64)
    }
}

/// The SDK's `Output_GetTimecode`, field for field.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ViconTimecode {
    /// Hours.
    pub hours: u32,
    /// Minutes.
    pub minutes: u32,
    /// Seconds.
    pub seconds: u32,
    /// Frames within the second.
    pub frames: u32,
    /// Subframe within the frame.
    pub sub_frame: u32,
    /// Field flag (interlaced field).
    pub field_flag: bool,
    /// Timecode standard.
    pub standard: TimecodeStandard,
    /// Subframes per timecode frame.
    pub sub_frames_per_frame: u32,
    /// User bits.
    pub user_bits: u32,
}

/// The SDK's `TimecodeStandard` enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimecodeStandard {
    /// No standard.
    None,
    /// PAL, 25 fps.
    Pal,
    /// NTSC, 29.97 fps.
    Ntsc,
    /// NTSC drop-frame.
    NtscDrop,
    /// Film, 24 fps.
    Film,
    /// NTSC film, 23.976 fps.
    NtscFilm,
    /// ATSC.
    Atsc,
}

impl TimecodeStandard {
    /// Every standard, in SDK enum order.
    pub const ALL: [Self; 7] =
        [Self::None, Self::Pal, Self::Ntsc, Self::NtscDrop, Self::Film, Self::NtscFilm, Self::Atsc];

    /// The string stored in Arrow.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Pal => "pal",
            Self::Ntsc => "ntsc",
            Self::NtscDrop => "ntsc_drop",
            Self::Film => "film",
            Self::NtscFilm => "ntsc_film",
            Self::Atsc => "atsc",
        }
    }

    /// Parses the stored string.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == text)
    }
}

/// One subject (VICON model) in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubjectFrame {
    /// Subject name.
    pub name: String,
    /// Labeled markers, `GetMarkerGlobalTranslation`.
    pub markers: Vec<LabeledMarker>,
    /// Segments, `GetSegmentGlobalTranslation` / `GetSegmentGlobalRotationQuaternion`.
    pub segments: Vec<SegmentPose>,
}

/// A labeled marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabeledMarker {
    /// Marker name.
    pub name: String,
    /// Global position in source units (mm); the SDK gives zeros when occluded.
    pub xyz: [f64; 3],
    /// The SDK's occluded flag.
    pub occluded: bool,
}

/// A segment's global pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentPose {
    /// Segment name.
    pub name: String,
    /// Global translation in source units (mm).
    pub translation: [f64; 3],
    /// Global rotation quaternion, x y z w.
    pub rotation_xyzw: [f64; 4],
    /// The SDK's occluded flag (then the pose is not meaningful).
    pub occluded: bool,
}

fn timecode_fields() -> Fields {
    let u = |n: &str| Field::new(n, DataType::UInt32, false);
    Fields::from(vec![
        u("hours"),
        u("minutes"),
        u("seconds"),
        u("frames"),
        u("sub_frame"),
        Field::new("field_flag", DataType::Boolean, false),
        Field::new("standard", DataType::Utf8, false),
        u("sub_frames_per_frame"),
        u("user_bits"),
    ])
}

fn marker_fields() -> Fields {
    Fields::from(vec![
        Field::new("name", DataType::Utf8, false),
        Field::new("xyz", fixed_type(DataType::Float64, 3), false),
        Field::new("occluded", DataType::Boolean, false),
    ])
}

fn segment_fields() -> Fields {
    Fields::from(vec![
        Field::new("name", DataType::Utf8, false),
        Field::new("translation", fixed_type(DataType::Float64, 3), false),
        Field::new("rotation_xyzw", fixed_type(DataType::Float64, 4), false),
        Field::new("occluded", DataType::Boolean, false),
    ])
}

fn subject_fields() -> Fields {
    Fields::from(vec![
        Field::new("name", DataType::Utf8, false),
        Field::new("markers", list_type(DataType::Struct(marker_fields())), false),
        Field::new("segments", list_type(DataType::Struct(segment_fields())), false),
    ])
}

/// The Arrow schema of VICON frames.
pub fn schema() -> SchemaRef {
    table_schema(
        TABLE,
        vec![
            Field::new("frame_number", DataType::UInt32, false),
            Field::new("hardware_frame_number", DataType::UInt32, true),
            Field::new("frame_rate_hz", DataType::Float64, false),
            Field::new("timecode", DataType::Struct(timecode_fields()), true),
            Field::new("host_receive_ns", DataType::Int64, false),
            Field::new("est_capture_ns", DataType::Int64, false),
            Field::new("latency_s", DataType::Float64, false),
            Field::new("subjects", list_type(DataType::Struct(subject_fields())), false),
            Field::new("unlabeled_markers", list_type(fixed_type(DataType::Float64, 3)), false),
        ],
    )
}

fn timecode_array(rows: &[ViconFrame]) -> Result<ArrayRef, ArrowError> {
    let default = ViconTimecode {
        hours: 0,
        minutes: 0,
        seconds: 0,
        frames: 0,
        sub_frame: 0,
        field_flag: false,
        standard: TimecodeStandard::None,
        sub_frames_per_frame: 0,
        user_bits: 0,
    };
    let tcs: Vec<&ViconTimecode> =
        rows.iter().map(|r| r.timecode.as_ref().unwrap_or(&default)).collect();
    let u = |f: fn(&ViconTimecode) -> u32| prim::<UInt32Type>(tcs.iter().map(|t| f(t)).collect());
    let columns: Vec<ArrayRef> = vec![
        u(|t| t.hours),
        u(|t| t.minutes),
        u(|t| t.seconds),
        u(|t| t.frames),
        u(|t| t.sub_frame),
        Arc::new(BooleanArray::from(tcs.iter().map(|t| t.field_flag).collect::<Vec<_>>())),
        Arc::new(StringArray::from_iter_values(tcs.iter().map(|t| t.standard.as_str()))),
        u(|t| t.sub_frames_per_frame),
        u(|t| t.user_bits),
    ];
    let valid = NullBuffer::from(rows.iter().map(|r| r.timecode.is_some()).collect::<Vec<_>>());
    Ok(Arc::new(StructArray::try_new(timecode_fields(), columns, Some(valid))?))
}

fn subjects_array(rows: &[ViconFrame]) -> Result<ArrayRef, ArrowError> {
    let subjects: Vec<&SubjectFrame> = rows.iter().flat_map(|r| &r.subjects).collect();
    let markers: Vec<&LabeledMarker> = subjects.iter().flat_map(|s| &s.markers).collect();
    let segments: Vec<&SegmentPose> = subjects.iter().flat_map(|s| &s.segments).collect();

    let marker_struct = struct_array(
        marker_fields(),
        vec![
            Arc::new(StringArray::from_iter_values(markers.iter().map(|m| m.name.as_str()))),
            fixed_array::<Float64Type>(3, markers.iter().flat_map(|m| m.xyz).collect(), None)?,
            Arc::new(BooleanArray::from(markers.iter().map(|m| m.occluded).collect::<Vec<_>>())),
        ],
    )?;
    let segment_struct = struct_array(
        segment_fields(),
        vec![
            Arc::new(StringArray::from_iter_values(segments.iter().map(|s| s.name.as_str()))),
            fixed_array::<Float64Type>(
                3,
                segments.iter().flat_map(|s| s.translation).collect(),
                None,
            )?,
            fixed_array::<Float64Type>(
                4,
                segments.iter().flat_map(|s| s.rotation_xyzw).collect(),
                None,
            )?,
            Arc::new(BooleanArray::from(segments.iter().map(|s| s.occluded).collect::<Vec<_>>())),
        ],
    )?;
    let subject_struct = struct_array(
        subject_fields(),
        vec![
            Arc::new(StringArray::from_iter_values(subjects.iter().map(|s| s.name.as_str()))),
            list_array(subjects.iter().map(|s| s.markers.len()).collect(), marker_struct)?,
            list_array(subjects.iter().map(|s| s.segments.len()).collect(), segment_struct)?,
        ],
    )?;
    list_array(rows.iter().map(|r| r.subjects.len()).collect(), subject_struct)
}

/// Builds one batch of VICON frames, values kept exactly.
pub fn to_record_batch(rows: &[ViconFrame]) -> Result<RecordBatch, SchemaError> {
    let build = || -> Result<RecordBatch, ArrowError> {
        let unlabeled = fixed_array::<Float64Type>(
            3,
            rows.iter().flat_map(|r| r.unlabeled_markers.iter().flatten().copied()).collect(),
            None,
        )?;
        let columns: Vec<ArrayRef> = vec![
            prim::<UInt32Type>(rows.iter().map(|r| r.frame_number).collect()),
            Arc::new(PrimitiveArray::<UInt32Type>::from(
                rows.iter().map(|r| r.hardware_frame_number).collect::<Vec<_>>(),
            )),
            prim::<Float64Type>(rows.iter().map(|r| r.frame_rate_hz).collect()),
            timecode_array(rows)?,
            prim::<Int64Type>(rows.iter().map(|r| r.host_receive_ns).collect()),
            prim::<Int64Type>(rows.iter().map(|r| r.est_capture_ns).collect()),
            prim::<Float64Type>(rows.iter().map(|r| r.latency_s).collect()),
            subjects_array(rows)?,
            list_array(rows.iter().map(|r| r.unlabeled_markers.len()).collect(), unlabeled)?,
        ];
        RecordBatch::try_new(schema(), columns)
    };
    build().map_err(|source| SchemaError::Arrow { table: TABLE, source })
}

type U32s = PrimitiveArray<UInt32Type>;

/// Decodes VICON frames from a batch that may come from outside; never panics.
pub fn from_record_batch(batch: &RecordBatch) -> Result<Vec<ViconFrame>, SchemaError> {
    let r = Reader::new(TABLE, batch, schema())?;
    let frame_number = r.column::<U32s>("frame_number")?;
    let hardware = r.column::<U32s>("hardware_frame_number")?;
    let rate = r.column::<PrimitiveArray<Float64Type>>("frame_rate_hz")?;
    let timecode = r.column::<StructArray>("timecode")?;
    let host = r.column::<PrimitiveArray<Int64Type>>("host_receive_ns")?;
    let est = r.column::<PrimitiveArray<Int64Type>>("est_capture_ns")?;
    let latency = r.column::<PrimitiveArray<Float64Type>>("latency_s")?;
    let subjects = r.column::<ListArray>("subjects")?;
    let unlabeled = r.column::<ListArray>("unlabeled_markers")?;

    let tc = TimecodeCols::new(timecode)?;
    let subj = list_values::<StructArray>(TABLE, subjects, "subjects")?;
    let subj_name = child::<StringArray>(TABLE, subj, "subjects", "name")?;
    let subj_markers = child::<ListArray>(TABLE, subj, "subjects", "markers")?;
    let subj_segments = child::<ListArray>(TABLE, subj, "subjects", "segments")?;
    let mk = list_values::<StructArray>(TABLE, subj_markers, "subjects.markers")?;
    let mk_name = child::<StringArray>(TABLE, mk, "subjects.markers", "name")?;
    let mk_xyz = child_fixed::<Float64Type>(TABLE, mk, "subjects.markers", "xyz")?;
    let mk_occ = child::<BooleanArray>(TABLE, mk, "subjects.markers", "occluded")?;
    let sg = list_values::<StructArray>(TABLE, subj_segments, "subjects.segments")?;
    let sg_name = child::<StringArray>(TABLE, sg, "subjects.segments", "name")?;
    let sg_t = child_fixed::<Float64Type>(TABLE, sg, "subjects.segments", "translation")?;
    let sg_q = child_fixed::<Float64Type>(TABLE, sg, "subjects.segments", "rotation_xyzw")?;
    let sg_occ = child::<BooleanArray>(TABLE, sg, "subjects.segments", "occluded")?;
    let unl = Fixed::<Float64Type>::new(TABLE, "unlabeled_markers", unlabeled.values().as_ref())?;

    let mut out = Vec::with_capacity(r.rows());
    for row in 0..r.rows() {
        let at = At { table: TABLE, row };
        let mut subjects_out = Vec::new();
        for (si, s) in at.range(subjects, row, &|| "subjects".into())?.enumerate() {
            let path = |what: &str| format!("subjects[{si}]{what}");
            at.present(subj, s, &|| path(""))?;
            let mut markers = Vec::new();
            for (mi, m) in at.range(subj_markers, s, &|| path(".markers"))?.enumerate() {
                let f = |what: &str| format!("subjects[{si}].markers[{mi}]{what}");
                at.present(mk, m, &|| f(""))?;
                markers.push(LabeledMarker {
                    name: at.string(mk_name, m, &|| f(".name"))?,
                    xyz: mk_xyz.req::<3>(at, m, &|| f(".xyz"))?,
                    occluded: at.boolean(mk_occ, m, &|| f(".occluded"))?,
                });
            }
            let mut segments = Vec::new();
            for (gi, g) in at.range(subj_segments, s, &|| path(".segments"))?.enumerate() {
                let f = |what: &str| format!("subjects[{si}].segments[{gi}]{what}");
                at.present(sg, g, &|| f(""))?;
                segments.push(SegmentPose {
                    name: at.string(sg_name, g, &|| f(".name"))?,
                    translation: sg_t.req::<3>(at, g, &|| f(".translation"))?,
                    rotation_xyzw: sg_q.req::<4>(at, g, &|| f(".rotation_xyzw"))?,
                    occluded: at.boolean(sg_occ, g, &|| f(".occluded"))?,
                });
            }
            subjects_out.push(SubjectFrame {
                name: at.string(subj_name, s, &|| path(".name"))?,
                markers,
                segments,
            });
        }
        let mut unlabeled_out = Vec::new();
        for (ui, u) in at.range(unlabeled, row, &|| "unlabeled_markers".into())?.enumerate() {
            unlabeled_out.push(unl.req::<3>(at, u, &|| format!("unlabeled_markers[{ui}]"))?);
        }
        out.push(ViconFrame {
            frame_number: at.req(frame_number, row, &|| "frame_number".into())?,
            hardware_frame_number: at.opt(hardware, row, &|| "hardware_frame_number".into())?,
            frame_rate_hz: at.req(rate, row, &|| "frame_rate_hz".into())?,
            timecode: tc.get(at, row)?,
            host_receive_ns: at.req(host, row, &|| "host_receive_ns".into())?,
            est_capture_ns: at.req(est, row, &|| "est_capture_ns".into())?,
            latency_s: at.req(latency, row, &|| "latency_s".into())?,
            subjects: subjects_out,
            unlabeled_markers: unlabeled_out,
        });
    }
    Ok(out)
}

/// The timecode struct's children, downcast once.
struct TimecodeCols<'a> {
    parent: &'a StructArray,
    u: [&'a U32s; 7],
    field_flag: &'a BooleanArray,
    standard: &'a StringArray,
}

impl<'a> TimecodeCols<'a> {
    const U_NAMES: [&'static str; 7] =
        ["hours", "minutes", "seconds", "frames", "sub_frame", "sub_frames_per_frame", "user_bits"];

    fn new(parent: &'a StructArray) -> Result<Self, SchemaError> {
        let mut u = Vec::with_capacity(7);
        for name in Self::U_NAMES {
            u.push(child::<U32s>(TABLE, parent, "timecode", name)?);
        }
        let u: [&U32s; 7] = u.try_into().map_err(|_| SchemaError::MissingColumn {
            table: TABLE,
            column: "timecode".into(),
            expected: "7 unsigned timecode fields".into(),
        })?;
        Ok(Self {
            parent,
            u,
            field_flag: child::<BooleanArray>(TABLE, parent, "timecode", "field_flag")?,
            standard: child::<StringArray>(TABLE, parent, "timecode", "standard")?,
        })
    }

    fn get(&self, at: At, row: usize) -> Result<Option<ViconTimecode>, SchemaError> {
        if self.parent.is_null(row) {
            return Ok(None);
        }
        let mut v = [0u32; 7];
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = at.req(self.u[k], row, &|| format!("timecode.{}", Self::U_NAMES[k]))?;
        }
        Ok(Some(ViconTimecode {
            hours: v[0],
            minutes: v[1],
            seconds: v[2],
            frames: v[3],
            sub_frame: v[4],
            field_flag: at.boolean(self.field_flag, row, &|| "timecode.field_flag".into())?,
            standard: at.parsed(
                self.standard,
                row,
                &|| "timecode.standard".into(),
                TimecodeStandard::parse,
                "none|pal|ntsc|ntsc_drop|film|ntsc_film|atsc",
            )?,
            sub_frames_per_frame: v[5],
            user_bits: v[6],
        }))
    }
}

/// Checks VICON frames: finite coordinates, unit quaternions on unoccluded segments, frame
/// numbers strictly increasing, receive times non-decreasing, latency non-negative and the
/// capture estimate not after receipt.
pub fn validate(rows: &[ViconFrame]) -> Result<(), SchemaError> {
    for (row, f) in rows.iter().enumerate() {
        if row > 0 {
            let p = &rows[row - 1];
            monotonic(TABLE, row, "frame_number", p.frame_number, f.frame_number, true)?;
            monotonic(TABLE, row, "host_receive_ns", p.host_receive_ns, f.host_receive_ns, false)?;
        }
        finite_scalar(TABLE, row, "frame_rate_hz", f.frame_rate_hz)?;
        require(f.frame_rate_hz >= 0.0, TABLE, row, "frame_rate_hz", f.frame_rate_hz, ">= 0")?;
        finite_scalar(TABLE, row, "latency_s", f.latency_s)?;
        require(f.latency_s >= 0.0, TABLE, row, "latency_s", f.latency_s, ">= 0 seconds")?;
        require(
            f.est_capture_ns <= f.host_receive_ns,
            TABLE,
            row,
            "est_capture_ns",
            f.est_capture_ns,
            "<= host_receive_ns",
        )?;
        if let Some(tc) = &f.timecode {
            require(tc.minutes < 60, TABLE, row, "timecode.minutes", tc.minutes, "< 60")?;
            require(tc.seconds < 60, TABLE, row, "timecode.seconds", tc.seconds, "< 60")?;
        }
        for (si, s) in f.subjects.iter().enumerate() {
            for (mi, m) in s.markers.iter().enumerate() {
                finite(TABLE, row, &|| format!("subjects[{si}].markers[{mi}].xyz"), &m.xyz)?;
            }
            for (gi, g) in s.segments.iter().enumerate() {
                let f = |what: &str| format!("subjects[{si}].segments[{gi}].{what}");
                finite(TABLE, row, &|| f("translation"), &g.translation)?;
                if g.occluded {
                    finite(TABLE, row, &|| f("rotation_xyzw"), &g.rotation_xyzw)?;
                } else {
                    unit_quaternion(TABLE, row, &|| f("rotation_xyzw"), g.rotation_xyzw)?;
                }
            }
        }
        for (ui, u) in f.unlabeled_markers.iter().enumerate() {
            finite(TABLE, row, &|| format!("unlabeled_markers[{ui}]"), u)?;
        }
    }
    Ok(())
}

crate::record::impl_record!(ViconFrame, TABLE);
