//! The store's `clips` table: one row per clip cut from a take by instruction, with its text,
//! text variants, stage, goal and hand-object contact. Frame ranges are half-open
//! `[start_frame, end_frame)` in the `frames` table's `frame_index`.

use std::sync::Arc;

use arrow_array::types::{Float32Type, UInt32Type};
use arrow_array::{ArrayRef, BooleanArray, ListArray, PrimitiveArray, RecordBatch, StringArray};
use arrow_schema::{ArrowError, DataType, Field, SchemaRef};
use serde::{Deserialize, Serialize};

use super::{GoalKind, Stage};
use crate::CLIPS_TABLE as TABLE;
use crate::columns::{
    At, Reader, fixed_array, fixed_type, list_array, list_type, list_values, prim, table_schema,
};
use crate::error::SchemaError;
use crate::hand::Hand;
use crate::validate::{finite, require, wide};

/// One clip of the store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipRow {
    /// Clip id, unique in the store.
    pub clip_id: String,
    /// Scene id (partition key).
    pub scene_id: String,
    /// Take the clip was cut from.
    pub take_id: String,
    /// First frame (inclusive).
    pub start_frame: u32,
    /// End frame (exclusive).
    pub end_frame: u32,
    /// Motion type label, e.g. `sit`.
    pub motion_type: String,
    /// Stage of the clip.
    pub stage: Stage,
    /// The instruction text.
    pub text: String,
    /// Augmented paraphrases of `text` (may be empty).
    pub text_variants: Vec<String>,
    /// Goal location in the scene frame (Y up, metres); `None` iff `goal_kind` is `None`.
    pub goal: Option<[f32; 3]>,
    /// What the goal constrains.
    pub goal_kind: GoalKind,
    /// Object involved, if any.
    pub object_id: Option<String>,
    /// Hand involved, if any.
    pub hand: Option<Hand>,
    /// Frame where the hand first touches the object, if any.
    pub hand_contact_frame: Option<u32>,
    /// This clip is a left/right mirrored copy.
    pub mirrored: bool,
    /// For a derived clip (mirrored, resampled), the clip it came from.
    pub source_clip_id: Option<String>,
}

/// The Arrow schema of the `clips` table.
pub fn schema() -> SchemaRef {
    table_schema(
        TABLE,
        vec![
            Field::new("clip_id", DataType::Utf8, false),
            Field::new("scene_id", DataType::Utf8, false),
            Field::new("take_id", DataType::Utf8, false),
            Field::new("start_frame", DataType::UInt32, false),
            Field::new("end_frame", DataType::UInt32, false),
            Field::new("motion_type", DataType::Utf8, false),
            Field::new("stage", DataType::Utf8, false),
            Field::new("text", DataType::Utf8, false),
            Field::new("text_variants", list_type(DataType::Utf8), false),
            Field::new("goal", fixed_type(DataType::Float32, 3), true),
            Field::new("goal_kind", DataType::Utf8, false),
            Field::new("object_id", DataType::Utf8, true),
            Field::new("hand", DataType::Utf8, true),
            Field::new("hand_contact_frame", DataType::UInt32, true),
            Field::new("mirrored", DataType::Boolean, false),
            Field::new("source_clip_id", DataType::Utf8, true),
        ],
    )
}

/// Builds one batch of clips, values kept exactly.
pub fn to_record_batch(rows: &[ClipRow]) -> Result<RecordBatch, SchemaError> {
    let build = || -> Result<RecordBatch, ArrowError> {
        let text = |f: fn(&ClipRow) -> &str| -> ArrayRef {
            Arc::new(StringArray::from_iter_values(rows.iter().map(f)))
        };
        let variants = Arc::new(StringArray::from_iter_values(
            rows.iter().flat_map(|r| r.text_variants.iter().map(String::as_str)),
        ));
        let columns: Vec<ArrayRef> = vec![
            text(|r| &r.clip_id),
            text(|r| &r.scene_id),
            text(|r| &r.take_id),
            prim::<UInt32Type>(rows.iter().map(|r| r.start_frame).collect()),
            prim::<UInt32Type>(rows.iter().map(|r| r.end_frame).collect()),
            text(|r| &r.motion_type),
            text(|r| r.stage.as_str()),
            text(|r| &r.text),
            list_array(rows.iter().map(|r| r.text_variants.len()).collect(), variants)?,
            fixed_array::<Float32Type>(
                3,
                rows.iter().flat_map(|r| r.goal.unwrap_or([0.0; 3])).collect(),
                Some(rows.iter().map(|r| r.goal.is_some()).collect()),
            )?,
            text(|r| r.goal_kind.as_str()),
            Arc::new(StringArray::from_iter(rows.iter().map(|r| r.object_id.as_deref()))),
            Arc::new(StringArray::from_iter(rows.iter().map(|r| r.hand.map(Hand::as_str)))),
            Arc::new(PrimitiveArray::<UInt32Type>::from(
                rows.iter().map(|r| r.hand_contact_frame).collect::<Vec<_>>(),
            )),
            Arc::new(BooleanArray::from(rows.iter().map(|r| r.mirrored).collect::<Vec<_>>())),
            Arc::new(StringArray::from_iter(rows.iter().map(|r| r.source_clip_id.as_deref()))),
        ];
        RecordBatch::try_new(schema(), columns)
    };
    build().map_err(|source| SchemaError::Arrow { table: TABLE, source })
}

/// Decodes clips from a batch that may come from outside; never panics.
pub fn from_record_batch(batch: &RecordBatch) -> Result<Vec<ClipRow>, SchemaError> {
    type U32s = PrimitiveArray<UInt32Type>;
    let r = Reader::new(TABLE, batch, schema())?;
    let clip_id = r.column::<StringArray>("clip_id")?;
    let scene_id = r.column::<StringArray>("scene_id")?;
    let take_id = r.column::<StringArray>("take_id")?;
    let start = r.column::<U32s>("start_frame")?;
    let end = r.column::<U32s>("end_frame")?;
    let motion_type = r.column::<StringArray>("motion_type")?;
    let stage = r.column::<StringArray>("stage")?;
    let text = r.column::<StringArray>("text")?;
    let variants = r.column::<ListArray>("text_variants")?;
    let variant_values = list_values::<StringArray>(TABLE, variants, "text_variants")?;
    let goal = r.fixed::<Float32Type>("goal")?;
    let goal_kind = r.column::<StringArray>("goal_kind")?;
    let object_id = r.column::<StringArray>("object_id")?;
    let hand = r.column::<StringArray>("hand")?;
    let contact = r.column::<U32s>("hand_contact_frame")?;
    let mirrored = r.column::<BooleanArray>("mirrored")?;
    let source = r.column::<StringArray>("source_clip_id")?;

    let mut out = Vec::with_capacity(r.rows());
    for row in 0..r.rows() {
        let at = At { table: TABLE, row };
        let mut text_variants = Vec::new();
        for (k, v) in at.range(variants, row, &|| "text_variants".into())?.enumerate() {
            text_variants.push(at.string(variant_values, v, &|| format!("text_variants[{k}]"))?);
        }
        out.push(ClipRow {
            clip_id: at.string(clip_id, row, &|| "clip_id".into())?,
            scene_id: at.string(scene_id, row, &|| "scene_id".into())?,
            take_id: at.string(take_id, row, &|| "take_id".into())?,
            start_frame: at.req(start, row, &|| "start_frame".into())?,
            end_frame: at.req(end, row, &|| "end_frame".into())?,
            motion_type: at.string(motion_type, row, &|| "motion_type".into())?,
            stage: at.parsed(
                stage,
                row,
                &|| "stage".into(),
                Stage::parse,
                "locomotion|grasp|interaction|release",
            )?,
            text: at.string(text, row, &|| "text".into())?,
            text_variants,
            goal: goal.get::<3>(at, row, &|| "goal".into())?,
            goal_kind: at.parsed(
                goal_kind,
                row,
                &|| "goal_kind".into(),
                GoalKind::parse,
                "pelvis|hand|none",
            )?,
            object_id: at.opt_string(object_id, row, &|| "object_id".into())?,
            hand: at.opt_parsed(hand, row, &|| "hand".into(), Hand::parse, "left|right")?,
            hand_contact_frame: at.opt(contact, row, &|| "hand_contact_frame".into())?,
            mirrored: at.boolean(mirrored, row, &|| "mirrored".into())?,
            source_clip_id: at.opt_string(source, row, &|| "source_clip_id".into())?,
        });
    }
    Ok(out)
}

/// Checks clips: a non-empty frame range, a contact frame inside it (and only with a hand),
/// a goal present exactly when `goal_kind` is not `none`, and a finite goal.
pub fn validate(rows: &[ClipRow]) -> Result<(), SchemaError> {
    for (row, c) in rows.iter().enumerate() {
        require(
            c.end_frame > c.start_frame,
            TABLE,
            row,
            "end_frame",
            c.end_frame,
            &format!("> start_frame ({})", c.start_frame),
        )?;
        if let Some(contact) = c.hand_contact_frame {
            require(
                (c.start_frame..c.end_frame).contains(&contact),
                TABLE,
                row,
                "hand_contact_frame",
                contact,
                &format!("within [{}, {})", c.start_frame, c.end_frame),
            )?;
            require(
                c.hand.is_some(),
                TABLE,
                row,
                "hand",
                "null",
                "a hand when hand_contact_frame is set",
            )?;
        }
        let has_goal = c.goal.is_some();
        require(
            has_goal == (c.goal_kind != GoalKind::None),
            TABLE,
            row,
            "goal",
            if has_goal { "a value" } else { "null" },
            &format!("a goal exactly when goal_kind is not none (it is {})", c.goal_kind.as_str()),
        )?;
        if let Some(g) = c.goal {
            finite(TABLE, row, &|| "goal".into(), &wide(g))?;
        }
    }
    Ok(())
}

crate::record::impl_record!(ClipRow, TABLE);
