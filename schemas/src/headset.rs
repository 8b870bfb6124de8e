//! Raw headset samples, one row per located head pose: the runtime's `XrTime`, host receive
//! and estimated capture times, the pose in stage space (Y up, metres, f32 as OpenXR gives it)
//! and the four `XrSpaceLocationFlags` bits as boolean columns. Since schema 1.2 a row also
//! carries the left and right controllers' grip poses located at the same `XrTime`, in
//! nullable columns (null: the controller was inactive or untracked); files written before
//! have no such columns and read with both controllers absent.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::types::{Float32Type, Int64Type, UInt8Type};
use arrow_array::{ArrayRef, BooleanArray, PrimitiveArray, RecordBatch, StringArray, UInt8Array};
use arrow_schema::{ArrowError, DataType, Field, SchemaRef};
use serde::{Deserialize, Serialize};

use crate::HEADSET_TABLE as TABLE;
use crate::columns::{At, Fixed, Reader, fixed_array, fixed_type, prim, table_schema};
use crate::error::SchemaError;
use crate::validate::{finite, monotonic, require, unit_quaternion, wide};

/// One located pose of one OpenXR space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadsetSample {
    /// The runtime's `XrTime` of the located pose, ns.
    pub xr_time_ns: i64,
    /// Host monotonic clock when the pose was received, ns.
    pub host_receive_ns: i64,
    /// `XrTime` converted to the host monotonic clock, ns.
    pub est_capture_ns: i64,
    /// Position in stage space, metres (`XrPosef.position`).
    pub position: [f32; 3],
    /// Orientation quaternion x y z w (`XrPosef.orientation`).
    pub orientation_xyzw: [f32; 4],
    /// `XrSpaceLocationFlags` of this location.
    pub flags: LocationFlags,
    /// Which space was located, e.g. `view` or `left_grip`.
    pub space: String,
    /// The left controller's grip pose at `xr_time_ns`; `None` when it was inactive or
    /// untracked (schema 1.2; older files read as `None`).
    #[serde(default)]
    pub left_grip: Option<ControllerPose>,
    /// The right controller's grip pose, as [`HeadsetSample::left_grip`].
    #[serde(default)]
    pub right_grip: Option<ControllerPose>,
}

/// A controller's grip pose in stage space, with the flags the runtime located it with (at
/// least one valid bit is set: a pose with neither is recorded as absent instead).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerPose {
    /// Position in stage space, metres; meaningful only where `flags.position_valid`.
    pub position: [f32; 3],
    /// Orientation quaternion x y z w; meaningful only where `flags.orientation_valid`.
    pub orientation_xyzw: [f32; 4],
    /// `XrSpaceLocationFlags` of this location.
    pub flags: LocationFlags,
}

/// The controllers' column prefixes, left then right.
const HANDS: [&str; 2] = ["left_grip", "right_grip"];

/// The four `XrSpaceLocationFlags` bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LocationFlags {
    /// `XR_SPACE_LOCATION_ORIENTATION_VALID_BIT` (0x1).
    pub orientation_valid: bool,
    /// `XR_SPACE_LOCATION_POSITION_VALID_BIT` (0x2).
    pub position_valid: bool,
    /// `XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT` (0x4).
    pub orientation_tracked: bool,
    /// `XR_SPACE_LOCATION_POSITION_TRACKED_BIT` (0x8).
    pub position_tracked: bool,
}

impl LocationFlags {
    /// Reads the OpenXR bit mask (other bits are ignored).
    pub fn from_bits(bits: u64) -> Self {
        Self {
            orientation_valid: bits & 0x1 != 0,
            position_valid: bits & 0x2 != 0,
            orientation_tracked: bits & 0x4 != 0,
            position_tracked: bits & 0x8 != 0,
        }
    }

    /// The OpenXR bit mask.
    pub fn bits(self) -> u64 {
        u64::from(self.orientation_valid)
            | u64::from(self.position_valid) << 1
            | u64::from(self.orientation_tracked) << 2
            | u64::from(self.position_tracked) << 3
    }
}

/// The Arrow schema of headset samples.
pub fn schema() -> SchemaRef {
    table_schema(
        TABLE,
        vec![
            Field::new("xr_time_ns", DataType::Int64, false),
            Field::new("host_receive_ns", DataType::Int64, false),
            Field::new("est_capture_ns", DataType::Int64, false),
            Field::new("position", fixed_type(DataType::Float32, 3), false),
            Field::new("orientation_xyzw", fixed_type(DataType::Float32, 4), false),
            Field::new("orientation_valid", DataType::Boolean, false),
            Field::new("position_valid", DataType::Boolean, false),
            Field::new("orientation_tracked", DataType::Boolean, false),
            Field::new("position_tracked", DataType::Boolean, false),
            Field::new("space", DataType::Utf8, false),
        ]
        .into_iter()
        .chain(HANDS.iter().flat_map(|hand| controller_fields(hand)))
        .collect(),
    )
}

/// The nullable columns of one controller (schema 1.2): position, orientation and the four
/// location bits as one `UInt8` (`XrSpaceLocationFlags`), all null where it is absent.
fn controller_fields(hand: &str) -> [Field; 3] {
    [
        Field::new(format!("{hand}_position"), fixed_type(DataType::Float32, 3), true),
        Field::new(format!("{hand}_orientation_xyzw"), fixed_type(DataType::Float32, 4), true),
        Field::new(format!("{hand}_flags"), DataType::UInt8, true),
    ]
}

/// The three columns of one controller from its per-row poses.
fn controller_columns(poses: &[Option<ControllerPose>]) -> Result<[ArrayRef; 3], ArrowError> {
    let valid: Vec<bool> = poses.iter().map(Option::is_some).collect();
    let pose = |p: &Option<ControllerPose>| p.unwrap_or(ControllerPose::ABSENT);
    let flags: UInt8Array =
        poses.iter().map(|p| p.map(|p| p.flags.bits() as u8)).collect::<UInt8Array>();
    Ok([
        fixed_array::<Float32Type>(
            3,
            poses.iter().flat_map(|p| pose(p).position).collect(),
            Some(valid.clone()),
        )?,
        fixed_array::<Float32Type>(
            4,
            poses.iter().flat_map(|p| pose(p).orientation_xyzw).collect(),
            Some(valid),
        )?,
        Arc::new(flags),
    ])
}

impl ControllerPose {
    /// The placeholder values under a null slot (never read back).
    const ABSENT: ControllerPose = ControllerPose {
        position: [0.0; 3],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        flags: LocationFlags {
            orientation_valid: false,
            position_valid: false,
            orientation_tracked: false,
            position_tracked: false,
        },
    };
}

/// Builds one batch of headset samples, values kept exactly.
pub fn to_record_batch(rows: &[HeadsetSample]) -> Result<RecordBatch, SchemaError> {
    let build = || -> Result<RecordBatch, ArrowError> {
        let flag = |f: fn(&LocationFlags) -> bool| -> ArrayRef {
            Arc::new(BooleanArray::from(rows.iter().map(|r| f(&r.flags)).collect::<Vec<_>>()))
        };
        let mut columns: Vec<ArrayRef> = vec![
            prim::<Int64Type>(rows.iter().map(|r| r.xr_time_ns).collect()),
            prim::<Int64Type>(rows.iter().map(|r| r.host_receive_ns).collect()),
            prim::<Int64Type>(rows.iter().map(|r| r.est_capture_ns).collect()),
            fixed_array::<Float32Type>(3, rows.iter().flat_map(|r| r.position).collect(), None)?,
            fixed_array::<Float32Type>(
                4,
                rows.iter().flat_map(|r| r.orientation_xyzw).collect(),
                None,
            )?,
            flag(|f| f.orientation_valid),
            flag(|f| f.position_valid),
            flag(|f| f.orientation_tracked),
            flag(|f| f.position_tracked),
            Arc::new(StringArray::from_iter_values(rows.iter().map(|r| r.space.as_str()))),
        ];
        for hand in [0, 1] {
            let poses: Vec<Option<ControllerPose>> =
                rows.iter().map(|r| if hand == 0 { r.left_grip } else { r.right_grip }).collect();
            columns.extend(controller_columns(&poses)?);
        }
        RecordBatch::try_new(schema(), columns)
    };
    build().map_err(|source| SchemaError::Arrow { table: TABLE, source })
}

/// Decodes headset samples from a batch that may come from outside; never panics.
pub fn from_record_batch(batch: &RecordBatch) -> Result<Vec<HeadsetSample>, SchemaError> {
    let r = Reader::new(TABLE, batch, schema())?;
    let xr = r.column::<PrimitiveArray<Int64Type>>("xr_time_ns")?;
    let host = r.column::<PrimitiveArray<Int64Type>>("host_receive_ns")?;
    let est = r.column::<PrimitiveArray<Int64Type>>("est_capture_ns")?;
    let pos = r.fixed::<Float32Type>("position")?;
    let ori = r.fixed::<Float32Type>("orientation_xyzw")?;
    let ov = r.column::<BooleanArray>("orientation_valid")?;
    let pv = r.column::<BooleanArray>("position_valid")?;
    let ot = r.column::<BooleanArray>("orientation_tracked")?;
    let pt = r.column::<BooleanArray>("position_tracked")?;
    let space = r.column::<StringArray>("space")?;
    let left = ControllerColumns::of(&r, batch, HANDS[0])?;
    let right = ControllerColumns::of(&r, batch, HANDS[1])?;
    (0..r.rows())
        .map(|row| {
            let at = At { table: TABLE, row };
            Ok(HeadsetSample {
                xr_time_ns: at.req(xr, row, &|| "xr_time_ns".into())?,
                host_receive_ns: at.req(host, row, &|| "host_receive_ns".into())?,
                est_capture_ns: at.req(est, row, &|| "est_capture_ns".into())?,
                position: pos.req::<3>(at, row, &|| "position".into())?,
                orientation_xyzw: ori.req::<4>(at, row, &|| "orientation_xyzw".into())?,
                flags: LocationFlags {
                    orientation_valid: at.boolean(ov, row, &|| "orientation_valid".into())?,
                    position_valid: at.boolean(pv, row, &|| "position_valid".into())?,
                    orientation_tracked: at.boolean(ot, row, &|| "orientation_tracked".into())?,
                    position_tracked: at.boolean(pt, row, &|| "position_tracked".into())?,
                },
                space: at.string(space, row, &|| "space".into())?,
                left_grip: left.as_ref().map_or(Ok(None), |c| c.pose(at, row))?,
                right_grip: right.as_ref().map_or(Ok(None), |c| c.pose(at, row))?,
            })
        })
        .collect()
}

/// One controller's columns in a batch being read.
struct ControllerColumns<'a> {
    hand: &'static str,
    position: Fixed<'a, Float32Type>,
    orientation: Fixed<'a, Float32Type>,
    flags: &'a PrimitiveArray<UInt8Type>,
}

impl<'a> ControllerColumns<'a> {
    /// The columns of `hand`, or `None` for a file from before schema 1.2, which has none of
    /// them (a file with only some of them is refused by the reader's missing-column error).
    fn of(
        r: &Reader<'a>,
        batch: &'a RecordBatch,
        hand: &'static str,
    ) -> Result<Option<Self>, SchemaError> {
        let names = controller_fields(hand).map(|f| f.name().clone());
        if names.iter().all(|n| batch.column_by_name(n).is_none()) {
            return Ok(None);
        }
        Ok(Some(ControllerColumns {
            hand,
            position: r.fixed::<Float32Type>(&names[0])?,
            orientation: r.fixed::<Float32Type>(&names[1])?,
            flags: r.column::<PrimitiveArray<UInt8Type>>(&names[2])?,
        }))
    }

    /// Row `row`'s pose: `None` where all three are null; a partly null row is an error.
    fn pose(&self, at: At, row: usize) -> Result<Option<ControllerPose>, SchemaError> {
        let hand = self.hand;
        let position = self.position.get::<3>(at, row, &|| format!("{hand}_position"))?;
        let orientation =
            self.orientation.get::<4>(at, row, &|| format!("{hand}_orientation_xyzw"))?;
        let flags = at.opt(self.flags, row, &|| format!("{hand}_flags"))?;
        match (position, orientation, flags) {
            (None, None, None) => Ok(None),
            (Some(position), Some(orientation_xyzw), Some(bits)) => {
                if u64::from(bits) & !0xF != 0 {
                    return Err(at.invalid(
                        format!("{hand}_flags"),
                        &bits.to_string(),
                        "the four XrSpaceLocationFlags bits (0..=15)",
                    ));
                }
                Ok(Some(ControllerPose {
                    position,
                    orientation_xyzw,
                    flags: LocationFlags::from_bits(bits.into()),
                }))
            }
            _ => Err(at.null(format!(
                "{hand}_* (position, orientation and flags must be all null or all set)"
            ))),
        }
    }
}

/// Checks headset samples: a finite position where `position_valid`, a unit quaternion where
/// `orientation_valid`, no tracked bit without its valid bit (head and controllers alike), a
/// present controller with at least one valid bit, `XrTime` positive and non-decreasing per
/// space, host receive time non-decreasing.
pub fn validate(rows: &[HeadsetSample]) -> Result<(), SchemaError> {
    let mut last_xr: HashMap<&str, i64> = HashMap::new();
    for (row, s) in rows.iter().enumerate() {
        require(s.xr_time_ns > 0, TABLE, row, "xr_time_ns", s.xr_time_ns, "> 0 (a valid XrTime)")?;
        if let Some(&prev) = last_xr.get(s.space.as_str()) {
            monotonic(TABLE, row, "xr_time_ns", prev, s.xr_time_ns, false)?;
        }
        last_xr.insert(&s.space, s.xr_time_ns);
        if row > 0 {
            let prev = rows[row - 1].host_receive_ns;
            monotonic(TABLE, row, "host_receive_ns", prev, s.host_receive_ns, false)?;
        }
        check_pose(row, "", s.flags, s.position, s.orientation_xyzw)?;
        for (hand, pose) in HANDS.iter().zip([&s.left_grip, &s.right_grip]) {
            let Some(p) = pose else { continue };
            let prefix = format!("{hand}_");
            require(
                p.flags.position_valid || p.flags.orientation_valid,
                TABLE,
                row,
                &format!("{prefix}flags"),
                p.flags.bits(),
                "a valid bit (a controller located with neither is recorded as absent)",
            )?;
            check_pose(row, &prefix, p.flags, p.position, p.orientation_xyzw)?;
        }
    }
    Ok(())
}

/// The checks of one located pose whose columns start with `prefix`.
fn check_pose(
    row: usize,
    prefix: &str,
    flags: LocationFlags,
    position: [f32; 3],
    orientation_xyzw: [f32; 4],
) -> Result<(), SchemaError> {
    let field = |name: &str| format!("{prefix}{name}");
    require(
        flags.orientation_valid || !flags.orientation_tracked,
        TABLE,
        row,
        &field("orientation_tracked"),
        true,
        "orientation_tracked only with orientation_valid",
    )?;
    require(
        flags.position_valid || !flags.position_tracked,
        TABLE,
        row,
        &field("position_tracked"),
        true,
        "position_tracked only with position_valid",
    )?;
    if flags.position_valid {
        finite(TABLE, row, &|| field("position"), &wide(position))?;
    }
    if flags.orientation_valid {
        unit_quaternion(TABLE, row, &|| field("orientation_xyzw"), wide(orientation_xyzw))?;
    }
    Ok(())
}

crate::record::impl_record!(HeadsetSample, TABLE);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_bits_round_trip_all_sixteen_masks() {
        for bits in 0..16u64 {
            assert_eq!(LocationFlags::from_bits(bits).bits(), bits);
        }
        let f = LocationFlags::from_bits(0x2 | 0x8);
        assert!(f.position_valid && f.position_tracked);
        assert!(!f.orientation_valid && !f.orientation_tracked);
    }
}
