//! The take manifest, `takes/<take-id>/take.json`: what a take is and how to read its streams.
//!
//! Times are Unix-epoch nanoseconds in UTC as signed 64-bit integers (`*_unix_ns`): exact,
//! sortable and free of time-zone parsing. Loading checks `schema_version` first: another major
//! version is refused with a clear error, and then every field the manifest does not define is
//! reported by its dotted path.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::ManifestError;
use crate::validate::{QUATERNION_NORM_TOLERANCE, quaternion_norm};
use crate::version::SchemaVersion;

/// Name used in errors for manifests parsed from memory.
const IN_MEMORY: &str = "<memory>";

/// The manifest of one raw take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TakeManifest {
    /// Schema version the take was written with (`MAJOR.MINOR`, see [`crate::SCHEMA_VERSION`]).
    pub schema_version: String,
    /// Take id (also the directory name).
    pub take_id: String,
    /// Scene shown in the headset.
    pub scene_id: String,
    /// Who performed.
    pub actor: ActorInfo,
    /// Name of the VICON marker layout (see the `body` crate's layouts).
    pub marker_layout: String,
    /// Every source recorded in this take.
    pub sources: Vec<SourceInfo>,
    /// The VR-to-VICON calibration, if one was done.
    pub calibration: Option<Calibration>,
    /// Seed of the instruction planner.
    pub planner_seed: u64,
    /// Wall-clock start, Unix ns (UTC).
    pub start_unix_ns: i64,
    /// Wall-clock stop, Unix ns (UTC); `None` if the take did not stop cleanly.
    pub stop_unix_ns: Option<i64>,
    /// Version of the software that recorded the take (e.g. `lingo 0.1.0`).
    pub software_version: String,
    /// The segment files written, per stream.
    pub segments: Vec<StreamSegments>,
    /// Wall-clock time of the host clock's origin, Unix ns (UTC): every host time of the take
    /// (`host_receive_ns`, `est_capture_ns`, event `host_ns`) maps to UTC as
    /// `unix_ns = host_epoch_unix_ns + host_ns`. The host clock starts with the daemon, not
    /// with the take, so this is not `start_unix_ns`. `None` in takes written before 1.1.
    #[serde(default)]
    pub host_epoch_unix_ns: Option<i64>,
    /// Set when the recorder failed during the take (a write error such as a full disk): the
    /// rows after `last_durable_host_ns` were not recorded. `None` when it never failed.
    #[serde(default)]
    pub recorder_failure: Option<RecorderFailure>,
    /// What `lingo capture repair` cut from the segments, one entry per cut, in order.
    #[serde(default)]
    pub repairs: Vec<RepairCut>,
}

/// A recorder that failed during a take: what failed and how far the take is durable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecorderFailure {
    /// The writer's error (names the file).
    pub error: String,
    /// Host time of the last completed sync before the failure, ns (-1 when nothing was
    /// synced); rows received after it are lost.
    pub last_durable_host_ns: i64,
    /// Host time the failure was seen, ns.
    pub failed_host_ns: i64,
}

/// One cut `repair` made to a segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RepairCut {
    /// The segment file.
    pub file: String,
    /// Byte offset where the cut starts (the segment's new length).
    pub offset: u64,
    /// Bytes cut (moved to the side file `<segment>.cut`).
    pub bytes: u64,
    /// Whole batches cut because they were damaged (a torn tail holds no whole batch).
    pub batches_cut: u64,
    /// Rows the cut batches' headers state.
    pub rows_cut: u64,
    /// VICON frame numbers lost, `[first, last]` per cut between two kept batches (a markers
    /// segment only; what a cut tail lost is unknown).
    #[serde(default)]
    pub frames_cut: Vec<[u64; 2]>,
    /// Why (truncated tail, invalid bytes, checksum mismatch at batch N).
    pub reason: String,
    /// When the repair ran, Unix ns (UTC).
    pub repaired_unix_ns: i64,
}

/// The actor of a take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorInfo {
    /// Pseudonymous actor id.
    pub id: String,
    /// Standing height, metres.
    pub height_m: Option<f64>,
    /// Free-text notes.
    pub notes: Option<String>,
}

/// Kinds of sources a take can record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// VICON DataStream.
    Vicon,
    /// OpenXR headset.
    Headset,
    /// Console events.
    Console,
    /// Simulated actor.
    Simulated,
    /// Replay of an earlier take.
    Replay,
}

/// One recorded source and its coordinate conventions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// Source name, as used in events (`source` column).
    pub name: String,
    /// What kind of source it is.
    pub kind: SourceKind,
    /// Coordinate frame, e.g. `vicon_z_up_mm` or `openxr_stage_y_up_m`.
    pub frame: String,
    /// Length units of its coordinates, e.g. `mm` or `m`.
    pub units: String,
    /// Nominal sample rate, Hz (`None` for event sources).
    pub nominal_rate_hz: Option<f64>,
}

/// The rigid transform from OpenXR stage space to the VICON world, both expressed in metres
/// (VICON millimetres are divided by 1000 first): `p_vicon = s * R * p_stage + t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Rotation R as a quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// Translation t, metres.
    pub translation_m: [f64; 3],
    /// Scale s; 1 for a rigid transform (the only accepted value).
    pub scale: f64,
    /// RMS residual of the fit, metres.
    pub rms_residual_m: f64,
    /// When the calibration was computed, Unix ns (UTC).
    pub calibrated_unix_ns: i64,
}

/// One VR-to-VICON calibration estimate, as the live calibration (or `lingo capture
/// calibrate`) found it: the stage → VICON transform `X`, the rigid body in the headset frame
/// `Y`, and the residuals over the inlier pose pairs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationEstimate {
    /// Stage → VICON world: rotation x y z w.
    pub stage_to_vicon_rotation_xyzw: [f64; 4],
    /// Stage → VICON world: translation, metres.
    pub stage_to_vicon_translation_m: [f64; 3],
    /// The rigid body's pose in the headset VIEW frame: rotation x y z w.
    pub body_in_headset_rotation_xyzw: [f64; 4],
    /// The rigid body's pose in the headset VIEW frame: translation, metres.
    pub body_in_headset_translation_m: [f64; 3],
    /// RMS position residual over the inliers, metres.
    pub rms_position_m: f64,
    /// RMS rotation residual over the inliers, degrees.
    pub rms_angle_deg: f64,
    /// Pairs used (inliers).
    pub inliers: usize,
    /// Pairs given.
    pub pairs: usize,
    /// Host time of the newest pair, ns.
    pub host_ns: i64,
}

impl CalibrationEstimate {
    /// The manifest's [`Calibration`] (the world transform; scale 1).
    pub fn to_manifest(&self, calibrated_unix_ns: i64) -> Calibration {
        Calibration {
            rotation_xyzw: self.stage_to_vicon_rotation_xyzw,
            translation_m: self.stage_to_vicon_translation_m,
            scale: 1.0,
            rms_residual_m: self.rms_position_m,
            calibrated_unix_ns,
        }
    }
}

/// The segment files of one stream, in write order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamSegments {
    /// Stream name: `markers`, `headset` or `events`.
    pub stream: String,
    /// Files in order.
    pub files: Vec<SegmentFile>,
}

/// One segment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentFile {
    /// Path relative to the take directory, e.g. `markers-000.arrows`.
    pub file: String,
    /// Rows it holds.
    pub rows: u64,
}

impl TakeManifest {
    /// Reads and checks `take.json`.
    pub fn load(path: &Path) -> Result<Self, ManifestError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ManifestError::Io { file: file.clone(), source })?;
        Self::parse(&text, &file)
    }

    /// Parses and checks a manifest held in memory.
    pub fn from_json_str(text: &str) -> Result<Self, ManifestError> {
        Self::parse(text, IN_MEMORY)
    }

    /// Writes the manifest as pretty JSON (the caller makes the write atomic if needed).
    pub fn save(&self, path: &Path) -> Result<(), ManifestError> {
        let file = path.display().to_string();
        let text = self.to_json_pretty()?;
        std::fs::write(path, text).map_err(|source| ManifestError::Io { file, source })
    }

    /// The manifest as pretty JSON.
    pub fn to_json_pretty(&self) -> Result<String, ManifestError> {
        serde_json::to_string_pretty(self)
            .map_err(|source| ManifestError::Json { file: IN_MEMORY.into(), source })
    }

    fn parse(text: &str, file: &str) -> Result<Self, ManifestError> {
        let json = |source| ManifestError::Json { file: file.to_string(), source };
        let value: Value = serde_json::from_str(text).map_err(json)?;
        let found = value
            .get("schema_version")
            .and_then(Value::as_str)
            .ok_or_else(|| ManifestError::MissingVersion { file: file.to_string() })?;
        let version = SchemaVersion::parse(found).ok_or_else(|| ManifestError::BadVersion {
            file: file.to_string(),
            found: found.to_string(),
        })?;
        let supported = SchemaVersion::CURRENT.major;
        if version.major > supported {
            return Err(ManifestError::FutureVersion {
                file: file.to_string(),
                found: found.to_string(),
                supported,
            });
        }
        if version.major < supported {
            return Err(ManifestError::OldVersion {
                file: file.to_string(),
                found: found.to_string(),
                supported,
            });
        }
        let manifest: TakeManifest = serde_json::from_str(text).map_err(json)?;
        let known = serde_json::to_value(&manifest).map_err(json)?;
        let mut fields = Vec::new();
        unknown_fields(&value, &known, "", &mut fields);
        if !fields.is_empty() {
            return Err(ManifestError::UnknownFields { file: file.to_string(), fields });
        }
        manifest.check(file)?;
        Ok(manifest)
    }

    /// Checks values serde cannot: calibration quaternion and scale, residual, time order,
    /// source rates.
    fn check(&self, file: &str) -> Result<(), ManifestError> {
        let bad = |field: &str, value: String, expected: &str| ManifestError::InvalidField {
            file: file.to_string(),
            field: field.to_string(),
            value,
            expected: expected.to_string(),
        };
        if self.take_id.is_empty() {
            return Err(bad("take_id", "\"\"".into(), "a non-empty id"));
        }
        if let Some(stop) = self.stop_unix_ns
            && stop < self.start_unix_ns
        {
            return Err(bad("stop_unix_ns", stop.to_string(), ">= start_unix_ns"));
        }
        for (k, s) in self.sources.iter().enumerate() {
            if let Some(rate) = s.nominal_rate_hz
                && !(rate.is_finite() && rate > 0.0)
            {
                return Err(bad(
                    &format!("sources[{k}].nominal_rate_hz"),
                    rate.to_string(),
                    "> 0 Hz",
                ));
            }
        }
        if let Some(c) = &self.calibration {
            let norm = quaternion_norm(c.rotation_xyzw);
            if !norm.is_finite() || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                return Err(bad(
                    "calibration.rotation_xyzw",
                    format!("a quaternion of norm {norm}"),
                    "a unit quaternion",
                ));
            }
            if c.scale != 1.0 {
                return Err(bad("calibration.scale", c.scale.to_string(), "1 (rigid transform)"));
            }
            if !(c.rms_residual_m.is_finite() && c.rms_residual_m >= 0.0) {
                return Err(bad(
                    "calibration.rms_residual_m",
                    c.rms_residual_m.to_string(),
                    ">= 0 metres",
                ));
            }
        }
        Ok(())
    }
}

/// Collects the paths of keys in `input` that do not appear in `known` (the re-serialised
/// manifest, which writes every field it defines, `null` included).
fn unknown_fields(input: &Value, known: &Value, path: &str, out: &mut Vec<String>) {
    match (input, known) {
        (Value::Object(given), Value::Object(defined)) => {
            for (key, value) in given {
                let child = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
                match defined.get(key) {
                    None => out.push(child),
                    Some(def) => unknown_fields(value, def, &child, out),
                }
            }
        }
        (Value::Array(given), Value::Array(defined)) => {
            for (k, (value, def)) in given.iter().zip(defined).enumerate() {
                unknown_fields(value, def, &format!("{path}[{k}]"), out);
            }
        }
        _ => {}
    }
}
