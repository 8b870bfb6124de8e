//! Session events: what the consoles and the daemon said happened, one row per event.
//!
//! The Rust side is a typed enum ([`EventKind`]). The Arrow side is a `kind` string column plus
//! one nullable typed column per attribute (`hand`, `object_id`, `text`, `index`, `direction`,
//! `source`, frame columns, ...), so SQL engines can filter without parsing JSON. A column is
//! null exactly when the kind does not use it. Corrections never delete: they are new events that
//! point at the event they amend.

use std::collections::HashSet;
use std::sync::Arc;

use arrow_array::types::{Float64Type, Int64Type, UInt32Type, UInt64Type};
use arrow_array::{ArrayRef, PrimitiveArray, RecordBatch, StringArray};
use arrow_schema::{ArrowError, DataType, Field, SchemaRef};
use serde::{Deserialize, Serialize};

use crate::EVENTS_TABLE as TABLE;
use crate::columns::{At, Fixed, Reader, fixed_array, fixed_type, prim, table_schema};
use crate::error::SchemaError;
use crate::hand::Hand;
use crate::manifest::CalibrationEstimate;
use crate::validate::{finite, monotonic, require};

/// One session event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionEvent {
    /// The control message id (unique within a take).
    pub id: u64,
    /// Host monotonic clock when the daemon accepted the event, ns.
    pub host_ns: i64,
    /// Who produced it: for a console message `ROLE/CLIENT/ID` (the sender's role, e.g.
    /// `assistant`, its client id and the message id, so that a restarted daemon can answer a
    /// resend from the log), else a source's name, `daemon`, `recorder` or `calibration`.
    pub origin: String,
    /// What happened (flattened in JSON: `{"id":..,"kind":"grasp","hand":"left",..}`).
    #[serde(flatten)]
    pub kind: EventKind,
}

/// An instruction as shown to the actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instruction {
    /// Position in the planned sequence.
    pub index: u32,
    /// The text shown.
    pub text: String,
    /// Motion type label, e.g. `sit`.
    pub motion_type: String,
    /// Target object id, if any.
    pub target_object: Option<String>,
    /// Goal location in the scene frame (Y up, metres), if any.
    pub goal: Option<[f64; 3]>,
}

/// Direction of a locomotion hint given with the arrow keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocomotionDirection {
    /// Walk forward.
    Forward,
    /// Walk backward.
    Backward,
    /// Step left.
    Left,
    /// Step right.
    Right,
    /// Turn left in place.
    TurnLeft,
    /// Turn right in place.
    TurnRight,
    /// Stop.
    Stop,
}

impl LocomotionDirection {
    /// Every direction.
    pub const ALL: [Self; 7] = [
        Self::Forward,
        Self::Backward,
        Self::Left,
        Self::Right,
        Self::TurnLeft,
        Self::TurnRight,
        Self::Stop,
    ];

    /// The stored string.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Forward => "forward",
            Self::Backward => "backward",
            Self::Left => "left",
            Self::Right => "right",
            Self::TurnLeft => "turn_left",
            Self::TurnRight => "turn_right",
            Self::Stop => "stop",
        }
    }

    /// Parses the stored string.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.as_str() == text)
    }
}

/// How a correction amends an earlier event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum CorrectionAction {
    /// The corrected event did not happen (e.g. a grasp marked by mistake).
    Undo,
    /// The corrected event happened at another host time.
    Retime {
        /// The right host time, ns.
        host_ns: i64,
    },
    /// The corrected grasp/release was with the other hand.
    SetHand {
        /// The right hand.
        hand: Hand,
    },
    /// The corrected grasp/release concerned another object.
    SetObject {
        /// The right object id.
        object_id: String,
    },
}

impl CorrectionAction {
    fn as_str(&self) -> &'static str {
        match self {
            Self::Undo => "undo",
            Self::Retime { .. } => "retime",
            Self::SetHand { .. } => "set_hand",
            Self::SetObject { .. } => "set_object",
        }
    }
}

/// What happened, with the attributes of that kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// An instruction appeared on the actor's display.
    InstructionShown(Instruction),
    /// The controller advanced to this instruction.
    InstructionAdvanced(Instruction),
    /// The assistant marked a grasp: `object_id` is now bound to `hand`.
    Grasp {
        /// Grasping hand.
        hand: Hand,
        /// Grasped object.
        object_id: String,
    },
    /// The assistant marked a release.
    Release {
        /// Releasing hand.
        hand: Hand,
        /// Released object.
        object_id: String,
    },
    /// The controller steered locomotion.
    LocomotionHint {
        /// Direction given.
        direction: LocomotionDirection,
    },
    /// A take started.
    TakeStart {
        /// Take id.
        take_id: String,
        /// Human-readable take name.
        name: String,
    },
    /// A take stopped.
    TakeStop {
        /// Take id.
        take_id: String,
        /// Human-readable take name.
        name: String,
    },
    /// A source connected or resumed.
    SourceUp {
        /// Source name.
        source: String,
    },
    /// A source disconnected.
    SourceDown {
        /// Source name.
        source: String,
        /// Why, if known.
        reason: Option<String>,
    },
    /// Frames of a source are missing.
    SourceGap {
        /// Source name.
        source: String,
        /// First missing source frame number.
        first_missing: u64,
        /// Last missing source frame number.
        last_missing: u64,
        /// Number of missing frames.
        count: u64,
        /// Why, if known.
        reason: Option<String>,
    },
    /// A frame arrived later than the latency budget.
    LateFrame {
        /// Source name.
        source: String,
        /// Source frame number.
        frame: u64,
        /// How late, ns.
        late_ns: i64,
    },
    /// The recorder's disk write or sync stalled.
    DiskStall {
        /// Stall duration, ns.
        stall_ns: i64,
        /// File being written, if known.
        path: Option<String>,
    },
    /// The recorder failed (a write error such as a full disk) and records nothing more of
    /// the take; sent to the consoles, which show it in red.
    RecorderFailed {
        /// The writer's error (names the file).
        reason: String,
        /// Time from the recorder's last durable sync to the failure, ns: rows received in it
        /// (and everything after) are lost.
        since_durable_ns: i64,
    },
    /// Opening a new segment at a rotation failed (e.g. too many open files) and was retried,
    /// with backoff, until it worked: the rows meanwhile were held in memory and written to
    /// the new segment (any past the recorder's bound are counted in `source_gap` events).
    SegmentRetried {
        /// The segment file whose opening failed.
        path: String,
        /// The first failure.
        reason: String,
        /// Failed attempts before the one that worked.
        attempts: u64,
        /// Time from the first failure to the open that worked, ns.
        waited_ns: i64,
    },
    /// The live VR-to-VICON calibration accepted a new estimate (schema 1.1; a 1.0 take
    /// records estimates as `calibration {json}` notes instead).
    CalibrationEstimated {
        /// The estimate (a field of its own: its `host_ns` would clash with the event's in
        /// the event's JSON, where the kind's fields sit beside the event's).
        estimate: CalibrationEstimate,
    },
    /// A free-text note from a console.
    Note {
        /// The note.
        text: String,
    },
    /// Amends an earlier event; the earlier event stays in the log.
    Correction {
        /// Id of the amended event.
        corrects: u64,
        /// How it is amended.
        action: CorrectionAction,
    },
}

impl EventKind {
    /// The value of the `kind` column for this event.
    pub fn name(&self) -> &'static str {
        match self {
            Self::InstructionShown(_) => "instruction_shown",
            Self::InstructionAdvanced(_) => "instruction_advanced",
            Self::Grasp { .. } => "grasp",
            Self::Release { .. } => "release",
            Self::LocomotionHint { .. } => "locomotion_hint",
            Self::TakeStart { .. } => "take_start",
            Self::TakeStop { .. } => "take_stop",
            Self::SourceUp { .. } => "source_up",
            Self::SourceDown { .. } => "source_down",
            Self::SourceGap { .. } => "source_gap",
            Self::LateFrame { .. } => "late_frame",
            Self::DiskStall { .. } => "disk_stall",
            Self::RecorderFailed { .. } => "recorder_failed",
            Self::SegmentRetried { .. } => "segment_retried",
            Self::CalibrationEstimated { .. } => "calibration_estimated",
            Self::Note { .. } => "note",
            Self::Correction { .. } => "correction",
        }
    }
}

/// Every `kind` string, for error messages and documentation.
pub const KIND_NAMES: &str = "instruction_shown|instruction_advanced|grasp|release|\
locomotion_hint|take_start|take_stop|source_up|source_down|source_gap|late_frame|disk_stall|\
recorder_failed|segment_retried|calibration_estimated|note|correction";

/// The Arrow schema of session events.
pub fn schema() -> SchemaRef {
    let n = |name: &str, dt: DataType| Field::new(name, dt, true);
    table_schema(
        TABLE,
        vec![
            Field::new("id", DataType::UInt64, false),
            Field::new("host_ns", DataType::Int64, false),
            Field::new("origin", DataType::Utf8, false),
            Field::new("kind", DataType::Utf8, false),
            n("index", DataType::UInt32),
            n("text", DataType::Utf8),
            n("motion_type", DataType::Utf8),
            n("object_id", DataType::Utf8),
            n("goal", fixed_type(DataType::Float64, 3)),
            n("hand", DataType::Utf8),
            n("direction", DataType::Utf8),
            n("take_id", DataType::Utf8),
            n("take_name", DataType::Utf8),
            n("source", DataType::Utf8),
            n("reason", DataType::Utf8),
            n("first_frame", DataType::UInt64),
            n("last_frame", DataType::UInt64),
            n("frame_count", DataType::UInt64),
            n("frame", DataType::UInt64),
            n("duration_ns", DataType::Int64),
            n("path", DataType::Utf8),
            n("corrects", DataType::UInt64),
            n("correction", DataType::Utf8),
            n("corrected_host_ns", DataType::Int64),
        ],
    )
}

/// The nullable attribute columns of one batch, filled event by event.
#[derive(Default)]
struct Attrs {
    index: Vec<Option<u32>>,
    text: Vec<Option<String>>,
    motion_type: Vec<Option<String>>,
    object_id: Vec<Option<String>>,
    goal: Vec<Option<[f64; 3]>>,
    hand: Vec<Option<&'static str>>,
    direction: Vec<Option<&'static str>>,
    take_id: Vec<Option<String>>,
    take_name: Vec<Option<String>>,
    source: Vec<Option<String>>,
    reason: Vec<Option<String>>,
    first_frame: Vec<Option<u64>>,
    last_frame: Vec<Option<u64>>,
    frame_count: Vec<Option<u64>>,
    frame: Vec<Option<u64>>,
    duration_ns: Vec<Option<i64>>,
    path: Vec<Option<String>>,
    corrects: Vec<Option<u64>>,
    correction: Vec<Option<&'static str>>,
    corrected_host_ns: Vec<Option<i64>>,
}

/// One row's attributes before they are pushed (all null by default).
#[derive(Default)]
struct Row {
    index: Option<u32>,
    text: Option<String>,
    motion_type: Option<String>,
    object_id: Option<String>,
    goal: Option<[f64; 3]>,
    hand: Option<&'static str>,
    direction: Option<&'static str>,
    take_id: Option<String>,
    take_name: Option<String>,
    source: Option<String>,
    reason: Option<String>,
    first_frame: Option<u64>,
    last_frame: Option<u64>,
    frame_count: Option<u64>,
    frame: Option<u64>,
    duration_ns: Option<i64>,
    path: Option<String>,
    corrects: Option<u64>,
    correction: Option<&'static str>,
    corrected_host_ns: Option<i64>,
}

impl Row {
    fn of(kind: &EventKind) -> Self {
        let instruction = |i: &Instruction| Row {
            index: Some(i.index),
            text: Some(i.text.clone()),
            motion_type: Some(i.motion_type.clone()),
            object_id: i.target_object.clone(),
            goal: i.goal,
            ..Row::default()
        };
        match kind {
            EventKind::InstructionShown(i) | EventKind::InstructionAdvanced(i) => instruction(i),
            EventKind::Grasp { hand, object_id } | EventKind::Release { hand, object_id } => Row {
                hand: Some(hand.as_str()),
                object_id: Some(object_id.clone()),
                ..Row::default()
            },
            EventKind::LocomotionHint { direction } => {
                Row { direction: Some(direction.as_str()), ..Row::default() }
            }
            EventKind::TakeStart { take_id, name } | EventKind::TakeStop { take_id, name } => Row {
                take_id: Some(take_id.clone()),
                take_name: Some(name.clone()),
                ..Row::default()
            },
            EventKind::SourceUp { source } => {
                Row { source: Some(source.clone()), ..Row::default() }
            }
            EventKind::SourceDown { source, reason } => {
                Row { source: Some(source.clone()), reason: reason.clone(), ..Row::default() }
            }
            EventKind::SourceGap { source, first_missing, last_missing, count, reason } => Row {
                source: Some(source.clone()),
                first_frame: Some(*first_missing),
                last_frame: Some(*last_missing),
                frame_count: Some(*count),
                reason: reason.clone(),
                ..Row::default()
            },
            EventKind::LateFrame { source, frame, late_ns } => Row {
                source: Some(source.clone()),
                frame: Some(*frame),
                duration_ns: Some(*late_ns),
                ..Row::default()
            },
            EventKind::DiskStall { stall_ns, path } => {
                Row { duration_ns: Some(*stall_ns), path: path.clone(), ..Row::default() }
            }
            EventKind::RecorderFailed { reason, since_durable_ns } => Row {
                reason: Some(reason.clone()),
                duration_ns: Some(*since_durable_ns),
                ..Row::default()
            },
            EventKind::SegmentRetried { path, reason, attempts, waited_ns } => Row {
                path: Some(path.clone()),
                reason: Some(reason.clone()),
                frame_count: Some(*attempts),
                duration_ns: Some(*waited_ns),
                ..Row::default()
            },
            EventKind::CalibrationEstimated { estimate } => {
                // serialising plain numbers and strings cannot fail; NaN would become null,
                // which decoding then refuses by name
                let json = serde_json::to_string(estimate).unwrap_or_default();
                Row { text: Some(json), ..Row::default() }
            }
            EventKind::Note { text } => Row { text: Some(text.clone()), ..Row::default() },
            EventKind::Correction { corrects, action } => {
                let mut row = Row {
                    corrects: Some(*corrects),
                    correction: Some(action.as_str()),
                    ..Row::default()
                };
                match action {
                    CorrectionAction::Undo => {}
                    CorrectionAction::Retime { host_ns } => row.corrected_host_ns = Some(*host_ns),
                    CorrectionAction::SetHand { hand } => row.hand = Some(hand.as_str()),
                    CorrectionAction::SetObject { object_id } => {
                        row.object_id = Some(object_id.clone())
                    }
                }
                row
            }
        }
    }
}

impl Attrs {
    fn push(&mut self, r: Row) {
        self.index.push(r.index);
        self.text.push(r.text);
        self.motion_type.push(r.motion_type);
        self.object_id.push(r.object_id);
        self.goal.push(r.goal);
        self.hand.push(r.hand);
        self.direction.push(r.direction);
        self.take_id.push(r.take_id);
        self.take_name.push(r.take_name);
        self.source.push(r.source);
        self.reason.push(r.reason);
        self.first_frame.push(r.first_frame);
        self.last_frame.push(r.last_frame);
        self.frame_count.push(r.frame_count);
        self.frame.push(r.frame);
        self.duration_ns.push(r.duration_ns);
        self.path.push(r.path);
        self.corrects.push(r.corrects);
        self.correction.push(r.correction);
        self.corrected_host_ns.push(r.corrected_host_ns);
    }
}

fn strings<S: AsRef<str>>(v: Vec<Option<S>>) -> ArrayRef {
    Arc::new(StringArray::from_iter(v))
}

/// Builds one batch of session events, values kept exactly.
pub fn to_record_batch(rows: &[SessionEvent]) -> Result<RecordBatch, SchemaError> {
    let build = || -> Result<RecordBatch, ArrowError> {
        let mut a = Attrs::default();
        for e in rows {
            a.push(Row::of(&e.kind));
        }
        let goal_valid: Vec<bool> = a.goal.iter().map(Option::is_some).collect();
        let goal_values: Vec<f64> = a.goal.iter().flat_map(|g| g.unwrap_or([0.0; 3])).collect();
        let columns: Vec<ArrayRef> = vec![
            prim::<UInt64Type>(rows.iter().map(|e| e.id).collect()),
            prim::<Int64Type>(rows.iter().map(|e| e.host_ns).collect()),
            Arc::new(StringArray::from_iter_values(rows.iter().map(|e| e.origin.as_str()))),
            Arc::new(StringArray::from_iter_values(rows.iter().map(|e| e.kind.name()))),
            Arc::new(PrimitiveArray::<UInt32Type>::from(a.index)),
            strings(a.text),
            strings(a.motion_type),
            strings(a.object_id),
            fixed_array::<Float64Type>(3, goal_values, Some(goal_valid))?,
            strings(a.hand),
            strings(a.direction),
            strings(a.take_id),
            strings(a.take_name),
            strings(a.source),
            strings(a.reason),
            Arc::new(PrimitiveArray::<UInt64Type>::from(a.first_frame)),
            Arc::new(PrimitiveArray::<UInt64Type>::from(a.last_frame)),
            Arc::new(PrimitiveArray::<UInt64Type>::from(a.frame_count)),
            Arc::new(PrimitiveArray::<UInt64Type>::from(a.frame)),
            Arc::new(PrimitiveArray::<Int64Type>::from(a.duration_ns)),
            strings(a.path),
            Arc::new(PrimitiveArray::<UInt64Type>::from(a.corrects)),
            strings(a.correction),
            Arc::new(PrimitiveArray::<Int64Type>::from(a.corrected_host_ns)),
        ];
        RecordBatch::try_new(schema(), columns)
    };
    build().map_err(|source| SchemaError::Arrow { table: TABLE, source })
}

type Strs = StringArray;
type U64s = PrimitiveArray<UInt64Type>;
type I64s = PrimitiveArray<Int64Type>;

/// Decodes session events from a batch that may come from outside; never panics. A column the
/// row's kind needs must be non-null there; columns the kind does not use are ignored.
pub fn from_record_batch(batch: &RecordBatch) -> Result<Vec<SessionEvent>, SchemaError> {
    let r = Reader::new(TABLE, batch, schema())?;
    let columns = EventColumns::read(&r)?;
    (0..r.rows()).map(|row| columns.event(At { table: TABLE, row })).collect()
}

/// The events table's columns, looked up (and type-checked) once per batch.
struct EventColumns<'a> {
    id: &'a U64s,
    host: &'a I64s,
    origin: &'a Strs,
    kind: &'a Strs,
    index: &'a PrimitiveArray<UInt32Type>,
    text: &'a Strs,
    motion_type: &'a Strs,
    object_id: &'a Strs,
    goal: Fixed<'a, Float64Type>,
    hand: &'a Strs,
    direction: &'a Strs,
    take_id: &'a Strs,
    take_name: &'a Strs,
    source: &'a Strs,
    reason: &'a Strs,
    first_frame: &'a U64s,
    last_frame: &'a U64s,
    frame_count: &'a U64s,
    frame: &'a U64s,
    duration: &'a I64s,
    path: &'a Strs,
    corrects: &'a U64s,
    correction: &'a Strs,
    corrected_host: &'a I64s,
}

/// The error-message name of a column, as the readers of [`At`] take it.
fn column_name(n: &'static str) -> impl Fn() -> String {
    move || n.to_string()
}

/// A required string in column `a` (named `n`) at `at`.
fn req_str(at: At, a: &Strs, n: &'static str) -> Result<String, SchemaError> {
    at.string(a, at.row, &column_name(n))
}

/// An optional string in column `a` (named `n`) at `at`.
fn opt_str(at: At, a: &Strs, n: &'static str) -> Result<Option<String>, SchemaError> {
    at.opt_string(a, at.row, &column_name(n))
}

/// A required unsigned value in column `a` (named `n`) at `at`.
fn req_u64(at: At, a: &U64s, n: &'static str) -> Result<u64, SchemaError> {
    at.req(a, at.row, &column_name(n))
}

/// A required signed value in column `a` (named `n`) at `at`.
fn req_i64(at: At, a: &I64s, n: &'static str) -> Result<i64, SchemaError> {
    at.req(a, at.row, &column_name(n))
}

impl<'a> EventColumns<'a> {
    /// Looks up every column of the events schema in `r`.
    fn read(r: &Reader<'a>) -> Result<EventColumns<'a>, SchemaError> {
        Ok(EventColumns {
            id: r.column::<U64s>("id")?,
            host: r.column::<I64s>("host_ns")?,
            origin: r.column::<Strs>("origin")?,
            kind: r.column::<Strs>("kind")?,
            index: r.column::<PrimitiveArray<UInt32Type>>("index")?,
            text: r.column::<Strs>("text")?,
            motion_type: r.column::<Strs>("motion_type")?,
            object_id: r.column::<Strs>("object_id")?,
            goal: r.fixed::<Float64Type>("goal")?,
            hand: r.column::<Strs>("hand")?,
            direction: r.column::<Strs>("direction")?,
            take_id: r.column::<Strs>("take_id")?,
            take_name: r.column::<Strs>("take_name")?,
            source: r.column::<Strs>("source")?,
            reason: r.column::<Strs>("reason")?,
            first_frame: r.column::<U64s>("first_frame")?,
            last_frame: r.column::<U64s>("last_frame")?,
            frame_count: r.column::<U64s>("frame_count")?,
            frame: r.column::<U64s>("frame")?,
            duration: r.column::<I64s>("duration_ns")?,
            path: r.column::<Strs>("path")?,
            corrects: r.column::<U64s>("corrects")?,
            correction: r.column::<Strs>("correction")?,
            corrected_host: r.column::<I64s>("corrected_host_ns")?,
        })
    }

    /// The event at row `at`: its kind first, then the id, time and origin.
    fn event(&self, at: At) -> Result<SessionEvent, SchemaError> {
        let kind_text = req_str(at, self.kind, "kind")?;
        let kind = match self.planned_kind(at, &kind_text)? {
            Some(kind) => kind,
            None => self.recorded_kind(at, &kind_text)?,
        };
        Ok(SessionEvent {
            id: req_u64(at, self.id, "id")?,
            host_ns: req_i64(at, self.host, "host_ns")?,
            origin: req_str(at, self.origin, "origin")?,
            kind,
        })
    }

    /// The hand column at `at`.
    fn hand_of(&self, at: At) -> Result<Hand, SchemaError> {
        at.parsed(self.hand, at.row, &column_name("hand"), Hand::parse, "left|right")
    }

    /// The instruction columns at `at`.
    fn instruction(&self, at: At) -> Result<Instruction, SchemaError> {
        Ok(Instruction {
            index: at.req(self.index, at.row, &column_name("index"))?,
            text: req_str(at, self.text, "text")?,
            motion_type: req_str(at, self.motion_type, "motion_type")?,
            target_object: opt_str(at, self.object_id, "object_id")?,
            goal: self.goal.get::<3>(at, at.row, &column_name("goal"))?,
        })
    }

    /// The kinds of the plan, the marks and the takes; `None` for another kind.
    fn planned_kind(&self, at: At, kind: &str) -> Result<Option<EventKind>, SchemaError> {
        Ok(Some(match kind {
            "instruction_shown" => EventKind::InstructionShown(self.instruction(at)?),
            "instruction_advanced" => EventKind::InstructionAdvanced(self.instruction(at)?),
            "grasp" => EventKind::Grasp {
                hand: self.hand_of(at)?,
                object_id: req_str(at, self.object_id, "object_id")?,
            },
            "release" => EventKind::Release {
                hand: self.hand_of(at)?,
                object_id: req_str(at, self.object_id, "object_id")?,
            },
            "locomotion_hint" => EventKind::LocomotionHint {
                direction: at.parsed(
                    self.direction,
                    at.row,
                    &column_name("direction"),
                    LocomotionDirection::parse,
                    "forward|backward|left|right|turn_left|turn_right|stop",
                )?,
            },
            "take_start" => EventKind::TakeStart {
                take_id: req_str(at, self.take_id, "take_id")?,
                name: req_str(at, self.take_name, "take_name")?,
            },
            "take_stop" => EventKind::TakeStop {
                take_id: req_str(at, self.take_id, "take_id")?,
                name: req_str(at, self.take_name, "take_name")?,
            },
            "note" => EventKind::Note { text: req_str(at, self.text, "text")? },
            "correction" => self.correction_kind(at)?,
            _ => return Ok(None),
        }))
    }

    /// The kinds the sources, the recorder and the calibration give; an unknown kind fails.
    fn recorded_kind(&self, at: At, kind: &str) -> Result<EventKind, SchemaError> {
        Ok(match kind {
            "source_up" => EventKind::SourceUp { source: req_str(at, self.source, "source")? },
            "source_down" => EventKind::SourceDown {
                source: req_str(at, self.source, "source")?,
                reason: opt_str(at, self.reason, "reason")?,
            },
            "source_gap" => EventKind::SourceGap {
                source: req_str(at, self.source, "source")?,
                first_missing: req_u64(at, self.first_frame, "first_frame")?,
                last_missing: req_u64(at, self.last_frame, "last_frame")?,
                count: req_u64(at, self.frame_count, "frame_count")?,
                reason: opt_str(at, self.reason, "reason")?,
            },
            "late_frame" => EventKind::LateFrame {
                source: req_str(at, self.source, "source")?,
                frame: req_u64(at, self.frame, "frame")?,
                late_ns: req_i64(at, self.duration, "duration_ns")?,
            },
            "disk_stall" => EventKind::DiskStall {
                stall_ns: req_i64(at, self.duration, "duration_ns")?,
                path: opt_str(at, self.path, "path")?,
            },
            "recorder_failed" => EventKind::RecorderFailed {
                reason: req_str(at, self.reason, "reason")?,
                since_durable_ns: req_i64(at, self.duration, "duration_ns")?,
            },
            "segment_retried" => EventKind::SegmentRetried {
                path: req_str(at, self.path, "path")?,
                reason: req_str(at, self.reason, "reason")?,
                attempts: req_u64(at, self.frame_count, "frame_count")?,
                waited_ns: req_i64(at, self.duration, "duration_ns")?,
            },
            "calibration_estimated" => {
                let json = req_str(at, self.text, "text")?;
                let estimate = serde_json::from_str(&json).map_err(|e| {
                    at.invalid(
                        "text".into(),
                        &json,
                        &format!("a calibration estimate as JSON ({e})"),
                    )
                })?;
                EventKind::CalibrationEstimated { estimate }
            }
            other => return Err(at.invalid("kind".into(), other, KIND_NAMES)),
        })
    }

    /// A correction event at `at`: its action, then the event it corrects.
    fn correction_kind(&self, at: At) -> Result<EventKind, SchemaError> {
        let action = match req_str(at, self.correction, "correction")?.as_str() {
            "undo" => CorrectionAction::Undo,
            "retime" => CorrectionAction::Retime {
                host_ns: req_i64(at, self.corrected_host, "corrected_host_ns")?,
            },
            "set_hand" => CorrectionAction::SetHand { hand: self.hand_of(at)? },
            "set_object" => {
                CorrectionAction::SetObject { object_id: req_str(at, self.object_id, "object_id")? }
            }
            other => {
                return Err(at.invalid(
                    "correction".into(),
                    other,
                    "undo|retime|set_hand|set_object",
                ));
            }
        };
        Ok(EventKind::Correction { corrects: req_u64(at, self.corrects, "corrects")?, action })
    }
}

/// Checks events: unique ids, host times non-decreasing, finite goals, a correction pointing
/// at another event, gap frame ranges ordered with a matching count, non-negative durations.
pub fn validate(rows: &[SessionEvent]) -> Result<(), SchemaError> {
    let mut ids = HashSet::new();
    for (row, e) in rows.iter().enumerate() {
        require(ids.insert(e.id), TABLE, row, "id", e.id, "an id unique within the take")?;
        if row > 0 {
            monotonic(TABLE, row, "host_ns", rows[row - 1].host_ns, e.host_ns, false)?;
        }
        match &e.kind {
            EventKind::InstructionShown(i) | EventKind::InstructionAdvanced(i) => {
                if let Some(g) = &i.goal {
                    finite(TABLE, row, &|| "goal".into(), g)?;
                }
            }
            EventKind::SourceGap { first_missing, last_missing, count, .. } => {
                require(
                    last_missing >= first_missing,
                    TABLE,
                    row,
                    "last_frame",
                    last_missing,
                    "last_frame >= first_frame",
                )?;
                let span = (last_missing - first_missing).checked_add(1);
                require(
                    span == Some(*count),
                    TABLE,
                    row,
                    "frame_count",
                    count,
                    "last - first + 1",
                )?;
            }
            EventKind::LateFrame { late_ns, .. } => {
                require(*late_ns >= 0, TABLE, row, "duration_ns", late_ns, ">= 0 ns")?;
            }
            EventKind::DiskStall { stall_ns, .. } => {
                require(*stall_ns >= 0, TABLE, row, "duration_ns", stall_ns, ">= 0 ns")?;
            }
            EventKind::RecorderFailed { since_durable_ns: d, .. }
            | EventKind::SegmentRetried { waited_ns: d, .. } => {
                require(*d >= 0, TABLE, row, "duration_ns", d, ">= 0 ns")?;
            }
            EventKind::Correction { corrects, .. } => {
                require(*corrects != e.id, TABLE, row, "corrects", corrects, "another event's id")?;
            }
            _ => {}
        }
    }
    Ok(())
}

crate::record::impl_record!(SessionEvent, TABLE);
