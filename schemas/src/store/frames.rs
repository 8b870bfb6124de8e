//! The store's `frames` table: one row per resampled (30 fps) body frame with SMPL-X
//! parameters in AMASS layout, the 28 feature joints, object poses and hand contact flags.

use std::sync::Arc;

use arrow_array::types::{Float32Type, Float64Type, UInt8Type, UInt32Type};
use arrow_array::{
    ArrayRef, BooleanArray, ListArray, PrimitiveArray, RecordBatch, StringArray, StructArray,
};
use arrow_schema::{ArrowError, DataType, Field, Fields, SchemaRef};

use super::{JOINT_COUNT, JOINTS_DIM, POSE_DIM};
use crate::FRAMES_TABLE as TABLE;
use crate::columns::{
    At, Reader, child, child_fixed, fixed_array, fixed_type, list_array, list_type, list_values,
    prim, struct_array, table_schema,
};
use crate::error::SchemaError;
use crate::validate::{finite, finite_scalar, monotonic, require, unit_quaternion, wide};

/// One body frame of the store.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    /// Scene id (partition key).
    pub scene_id: String,
    /// Take id (partition key).
    pub take_id: String,
    /// Frame index within the take at the store's rate.
    pub frame_index: u32,
    /// Time since the take's first frame, seconds.
    pub time_s: f64,
    /// SMPL-X axis-angle poses, AMASS order: root 0:3, body 3:66, jaw 66:69, eyes 69:75,
    /// hands 75:165.
    pub poses: [f32; POSE_DIM],
    /// Root translation, metres.
    pub trans: [f32; 3],
    /// Shape coefficients (10, 16 or more, as fitted).
    pub betas: Vec<f32>,
    /// The 28 feature joints' positions, metres.
    pub joints: [[f32; 3]; JOINT_COUNT],
    /// Poses of the scene's movable objects in this frame.
    pub objects: Vec<ObjectPose>,
    /// Left hand is in contact with (holding) an object.
    pub contact_left: bool,
    /// Right hand is in contact with (holding) an object.
    pub contact_right: bool,
    /// This frame belongs to a mirrored copy of the take.
    pub mirrored: bool,
    /// RMS distance between the observed (cleaned) markers and the fitted body's markers,
    /// metres; NaN when no marker was visible.
    pub marker_rms_m: f32,
    /// Clean-up flags per marker of the take's layout, in layout order (bits: 1 spline fill,
    /// 2 rigid fill, 4 spike removed, 8 label swap corrected, 16 still missing), OR-ed over
    /// the source frames this store frame was resampled from.
    pub marker_flags: Vec<u8>,
    /// Per marker of the take's layout (layout order), its distance from the fitted body's
    /// marker in this frame, metres; NaN where it was not seen. Empty for imported motion.
    pub marker_residual_m: Vec<f32>,
}

/// One object's pose in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPose {
    /// Object id in the scene.
    pub object_id: String,
    /// Translation, metres.
    pub translation: [f32; 3],
    /// Rotation quaternion x y z w.
    pub rotation_xyzw: [f32; 4],
}

fn object_fields() -> Fields {
    Fields::from(vec![
        Field::new("object_id", DataType::Utf8, false),
        Field::new("translation", fixed_type(DataType::Float32, 3), false),
        Field::new("rotation_xyzw", fixed_type(DataType::Float32, 4), false),
    ])
}

/// `n` as an Arrow list size (the constants here are small, so this cannot truncate).
const fn size(n: usize) -> i32 {
    n as i32
}

/// The Arrow schema of the `frames` table.
pub fn schema() -> SchemaRef {
    table_schema(
        TABLE,
        vec![
            Field::new("scene_id", DataType::Utf8, false),
            Field::new("take_id", DataType::Utf8, false),
            Field::new("frame_index", DataType::UInt32, false),
            Field::new("time_s", DataType::Float64, false),
            Field::new("poses", fixed_type(DataType::Float32, size(POSE_DIM)), false),
            Field::new("trans", fixed_type(DataType::Float32, 3), false),
            Field::new("betas", list_type(DataType::Float32), false),
            Field::new("joints", fixed_type(DataType::Float32, size(JOINTS_DIM)), false),
            Field::new("objects", list_type(DataType::Struct(object_fields())), false),
            Field::new("contact_left", DataType::Boolean, false),
            Field::new("contact_right", DataType::Boolean, false),
            Field::new("mirrored", DataType::Boolean, false),
            Field::new("marker_rms_m", DataType::Float32, false),
            Field::new("marker_flags", list_type(DataType::UInt8), false),
            Field::new("marker_residual_m", list_type(DataType::Float32), false),
        ],
    )
}

/// Builds one batch of frames, values kept exactly.
pub fn to_record_batch(rows: &[FrameRow]) -> Result<RecordBatch, SchemaError> {
    let build = || -> Result<RecordBatch, ArrowError> {
        let objects: Vec<&ObjectPose> = rows.iter().flat_map(|r| &r.objects).collect();
        let object_struct = struct_array(
            object_fields(),
            vec![
                Arc::new(StringArray::from_iter_values(
                    objects.iter().map(|o| o.object_id.as_str()),
                )),
                fixed_array::<Float32Type>(
                    3,
                    objects.iter().flat_map(|o| o.translation).collect(),
                    None,
                )?,
                fixed_array::<Float32Type>(
                    4,
                    objects.iter().flat_map(|o| o.rotation_xyzw).collect(),
                    None,
                )?,
            ],
        )?;
        let betas =
            prim::<Float32Type>(rows.iter().flat_map(|r| r.betas.iter().copied()).collect());
        let flags =
            prim::<UInt8Type>(rows.iter().flat_map(|r| r.marker_flags.iter().copied()).collect());
        let residuals = prim::<Float32Type>(
            rows.iter().flat_map(|r| r.marker_residual_m.iter().copied()).collect(),
        );
        let flag = |f: fn(&FrameRow) -> bool| -> ArrayRef {
            Arc::new(BooleanArray::from(rows.iter().map(f).collect::<Vec<_>>()))
        };
        let columns: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from_iter_values(rows.iter().map(|r| r.scene_id.as_str()))),
            Arc::new(StringArray::from_iter_values(rows.iter().map(|r| r.take_id.as_str()))),
            prim::<UInt32Type>(rows.iter().map(|r| r.frame_index).collect()),
            prim::<Float64Type>(rows.iter().map(|r| r.time_s).collect()),
            fixed_array::<Float32Type>(
                size(POSE_DIM),
                rows.iter().flat_map(|r| r.poses).collect(),
                None,
            )?,
            fixed_array::<Float32Type>(3, rows.iter().flat_map(|r| r.trans).collect(), None)?,
            list_array(rows.iter().map(|r| r.betas.len()).collect(), betas)?,
            fixed_array::<Float32Type>(
                size(JOINTS_DIM),
                rows.iter().flat_map(|r| r.joints.iter().flatten().copied()).collect(),
                None,
            )?,
            list_array(rows.iter().map(|r| r.objects.len()).collect(), object_struct)?,
            flag(|r| r.contact_left),
            flag(|r| r.contact_right),
            flag(|r| r.mirrored),
            prim::<Float32Type>(rows.iter().map(|r| r.marker_rms_m).collect()),
            list_array(rows.iter().map(|r| r.marker_flags.len()).collect(), flags)?,
            list_array(rows.iter().map(|r| r.marker_residual_m.len()).collect(), residuals)?,
        ];
        RecordBatch::try_new(schema(), columns)
    };
    build().map_err(|source| SchemaError::Arrow { table: TABLE, source })
}

/// Decodes frames from a batch that may come from outside; never panics.
pub fn from_record_batch(batch: &RecordBatch) -> Result<Vec<FrameRow>, SchemaError> {
    let r = Reader::new(TABLE, batch, schema())?;
    let scene = r.column::<StringArray>("scene_id")?;
    let take = r.column::<StringArray>("take_id")?;
    let index = r.column::<PrimitiveArray<UInt32Type>>("frame_index")?;
    let time = r.column::<PrimitiveArray<Float64Type>>("time_s")?;
    let poses = r.fixed::<Float32Type>("poses")?;
    let trans = r.fixed::<Float32Type>("trans")?;
    let betas = r.column::<ListArray>("betas")?;
    let beta_values = list_values::<PrimitiveArray<Float32Type>>(TABLE, betas, "betas")?;
    let joints = r.fixed::<Float32Type>("joints")?;
    let objects = r.column::<ListArray>("objects")?;
    let obj = list_values::<StructArray>(TABLE, objects, "objects")?;
    let obj_id = child::<StringArray>(TABLE, obj, "objects", "object_id")?;
    let obj_t = child_fixed::<Float32Type>(TABLE, obj, "objects", "translation")?;
    let obj_q = child_fixed::<Float32Type>(TABLE, obj, "objects", "rotation_xyzw")?;
    let cl = r.column::<BooleanArray>("contact_left")?;
    let cr = r.column::<BooleanArray>("contact_right")?;
    let mirrored = r.column::<BooleanArray>("mirrored")?;
    let rms = r.column::<PrimitiveArray<Float32Type>>("marker_rms_m")?;
    let flags = r.column::<ListArray>("marker_flags")?;
    let flag_values = list_values::<PrimitiveArray<UInt8Type>>(TABLE, flags, "marker_flags")?;
    // written since schema 1.1 stores gained it; older files read with empty residuals
    let residuals = match batch.column_by_name("marker_residual_m") {
        Some(_) => {
            let list = r.column::<ListArray>("marker_residual_m")?;
            let values =
                list_values::<PrimitiveArray<Float32Type>>(TABLE, list, "marker_residual_m")?;
            Some((list, values))
        }
        None => None,
    };

    let mut out = Vec::with_capacity(r.rows());
    for row in 0..r.rows() {
        let at = At { table: TABLE, row };
        let mut betas_out = Vec::new();
        for (k, b) in at.range(betas, row, &|| "betas".into())?.enumerate() {
            betas_out.push(at.req(beta_values, b, &|| format!("betas[{k}]"))?);
        }
        let mut flags_out = Vec::new();
        for (k, b) in at.range(flags, row, &|| "marker_flags".into())?.enumerate() {
            flags_out.push(at.req(flag_values, b, &|| format!("marker_flags[{k}]"))?);
        }
        let mut residuals_out = Vec::new();
        if let Some((list, values)) = residuals {
            for (k, b) in at.range(list, row, &|| "marker_residual_m".into())?.enumerate() {
                residuals_out.push(at.req(values, b, &|| format!("marker_residual_m[{k}]"))?);
            }
        }
        let mut objects_out = Vec::new();
        for (k, o) in at.range(objects, row, &|| "objects".into())?.enumerate() {
            let f = |what: &str| format!("objects[{k}]{what}");
            at.present(obj, o, &|| f(""))?;
            objects_out.push(ObjectPose {
                object_id: at.string(obj_id, o, &|| f(".object_id"))?,
                translation: obj_t.req::<3>(at, o, &|| f(".translation"))?,
                rotation_xyzw: obj_q.req::<4>(at, o, &|| f(".rotation_xyzw"))?,
            });
        }
        let flat = joints.req::<JOINTS_DIM>(at, row, &|| "joints".into())?;
        let mut joints_out = [[0.0f32; 3]; JOINT_COUNT];
        for (j, joint) in joints_out.iter_mut().enumerate() {
            joint.copy_from_slice(&flat[j * 3..j * 3 + 3]);
        }
        out.push(FrameRow {
            scene_id: at.string(scene, row, &|| "scene_id".into())?,
            take_id: at.string(take, row, &|| "take_id".into())?,
            frame_index: at.req(index, row, &|| "frame_index".into())?,
            time_s: at.req(time, row, &|| "time_s".into())?,
            poses: poses.req::<POSE_DIM>(at, row, &|| "poses".into())?,
            trans: trans.req::<3>(at, row, &|| "trans".into())?,
            betas: betas_out,
            joints: joints_out,
            objects: objects_out,
            contact_left: at.boolean(cl, row, &|| "contact_left".into())?,
            contact_right: at.boolean(cr, row, &|| "contact_right".into())?,
            mirrored: at.boolean(mirrored, row, &|| "mirrored".into())?,
            marker_rms_m: at.req(rms, row, &|| "marker_rms_m".into())?,
            marker_flags: flags_out,
            marker_residual_m: residuals_out,
        });
    }
    Ok(out)
}

/// Checks frames: finite numbers everywhere, unit object quaternions, `time_s >= 0`, and within
/// consecutive rows of one (scene, take, mirrored) run, frame index and time strictly increasing.
pub fn validate(rows: &[FrameRow]) -> Result<(), SchemaError> {
    for (row, f) in rows.iter().enumerate() {
        finite_scalar(TABLE, row, "time_s", f.time_s)?;
        require(f.time_s >= 0.0, TABLE, row, "time_s", f.time_s, ">= 0 seconds")?;
        if let Some(p) = row.checked_sub(1).map(|i| &rows[i])
            && p.scene_id == f.scene_id
            && p.take_id == f.take_id
            && p.mirrored == f.mirrored
        {
            monotonic(TABLE, row, "frame_index", p.frame_index, f.frame_index, true)?;
            monotonic(TABLE, row, "time_s", p.time_s, f.time_s, true)?;
        }
        finite(TABLE, row, &|| "poses".into(), &wide(f.poses))?;
        finite(TABLE, row, &|| "trans".into(), &wide(f.trans))?;
        finite(
            TABLE,
            row,
            &|| "betas".into(),
            &f.betas.iter().map(|&b| f64::from(b)).collect::<Vec<_>>(),
        )?;
        for (j, joint) in f.joints.iter().enumerate() {
            finite(TABLE, row, &|| format!("joints[{j}]"), &wide(*joint))?;
        }
        for (k, o) in f.objects.iter().enumerate() {
            finite(TABLE, row, &|| format!("objects[{k}].translation"), &wide(o.translation))?;
            unit_quaternion(
                TABLE,
                row,
                &|| format!("objects[{k}].rotation_xyzw"),
                wide(o.rotation_xyzw),
            )?;
        }
    }
    Ok(())
}

crate::record::impl_record!(FrameRow, TABLE);
