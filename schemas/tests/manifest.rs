//! The take manifest: JSON round trip, version gate and unknown-field refusal.
#![allow(clippy::unwrap_used)] // tests may unwrap; helpers outside #[test] fns need this

use lingo_schemas::*;
use serde_json::{Value, json};

fn manifest() -> TakeManifest {
    TakeManifest {
        schema_version: SCHEMA_VERSION.into(),
        take_id: "t001".into(),
        scene_id: "living_room".into(),
        actor: ActorInfo { id: "A07".into(), height_m: Some(1.74), notes: None },
        marker_layout: "lingo53".into(),
        sources: vec![
            SourceInfo {
                name: "vicon".into(),
                kind: SourceKind::Vicon,
                frame: "vicon_z_up_mm".into(),
                units: "mm".into(),
                nominal_rate_hz: Some(120.0),
            },
            SourceInfo {
                name: "headset".into(),
                kind: SourceKind::Headset,
                frame: "openxr_stage_y_up_m".into(),
                units: "m".into(),
                nominal_rate_hz: Some(90.0),
            },
            SourceInfo {
                name: "consoles".into(),
                kind: SourceKind::Console,
                frame: "none".into(),
                units: "none".into(),
                nominal_rate_hz: None,
            },
        ],
        calibration: Some(Calibration {
            rotation_xyzw: [
                std::f64::consts::FRAC_1_SQRT_2,
                0.0,
                0.0,
                std::f64::consts::FRAC_1_SQRT_2,
            ],
            translation_m: [0.1, -0.2, 0.0],
            scale: 1.0,
            rms_residual_m: 0.004,
            calibrated_unix_ns: 1_765_670_400_000_000_000,
        }),
        planner_seed: u64::MAX,
        start_unix_ns: 1_765_670_500_000_000_000,
        stop_unix_ns: Some(1_765_670_800_000_000_000),
        host_epoch_unix_ns: Some(1_765_670_499_000_000_000),
        recorder_failure: None,
        repairs: Vec::new(),
        software_version: "lingo 0.1.0".into(),
        segments: vec![StreamSegments {
            stream: "markers".into(),
            files: vec![
                SegmentFile { file: "markers-000.arrows".into(), rows: 36_000 },
                SegmentFile { file: "markers-001.arrows".into(), rows: 12 },
            ],
        }],
    }
}

fn json_of(m: &TakeManifest) -> Value {
    serde_json::from_str(&m.to_json_pretty().unwrap()).unwrap()
}

#[test]
fn file_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("take.json");
    let m = manifest();
    m.save(&path).unwrap();
    assert_eq!(TakeManifest::load(&path).unwrap(), m);
    let mut bare = manifest();
    bare.calibration = None;
    bare.stop_unix_ns = None;
    bare.actor.height_m = None;
    assert_eq!(TakeManifest::from_json_str(&bare.to_json_pretty().unwrap()).unwrap(), bare);
}

#[test]
fn optional_fields_may_be_omitted() {
    let mut v = json_of(&manifest());
    let obj = v.as_object_mut().unwrap();
    obj.remove("calibration");
    obj.remove("stop_unix_ns");
    v["actor"].as_object_mut().unwrap().remove("height_m");
    let m = TakeManifest::from_json_str(&v.to_string()).unwrap();
    assert_eq!((m.calibration, m.stop_unix_ns, m.actor.height_m), (None, None, None));
}

#[test]
fn future_major_version_is_refused() {
    let mut v = json_of(&manifest());
    v["schema_version"] = json!("2.0");
    v["field_from_the_future"] = json!(1); // the version error must win over unknown fields
    match TakeManifest::from_json_str(&v.to_string()) {
        Err(ManifestError::FutureVersion { found, supported, .. }) => {
            assert_eq!((found.as_str(), supported), ("2.0", 1));
        }
        other => panic!("expected FutureVersion, got {other:?}"),
    }
    v["schema_version"] = json!("0.9");
    assert!(matches!(
        TakeManifest::from_json_str(&v.to_string()),
        Err(ManifestError::OldVersion { .. })
    ));
}

#[test]
fn newer_minor_version_is_read() {
    let mut m = manifest();
    m.schema_version = "1.4".into();
    assert_eq!(TakeManifest::from_json_str(&m.to_json_pretty().unwrap()).unwrap(), m);
}

#[test]
fn missing_or_malformed_version_is_refused() {
    let mut v = json_of(&manifest());
    v.as_object_mut().unwrap().remove("schema_version");
    assert!(matches!(
        TakeManifest::from_json_str(&v.to_string()),
        Err(ManifestError::MissingVersion { .. })
    ));
    v["schema_version"] = json!("v1");
    match TakeManifest::from_json_str(&v.to_string()) {
        Err(ManifestError::BadVersion { found, .. }) => assert_eq!(found, "v1"),
        other => panic!("expected BadVersion, got {other:?}"),
    }
}

#[test]
fn unknown_fields_are_all_named() {
    let mut v = json_of(&manifest());
    v["colour"] = json!("red");
    v["actor"]["shoe_size"] = json!(43);
    v["sources"][1]["gain"] = json!(2.0);
    v["segments"][0]["files"][1]["crc"] = json!("abc");
    match TakeManifest::from_json_str(&v.to_string()) {
        Err(ManifestError::UnknownFields { fields, .. }) => {
            let mut fields = fields;
            fields.sort();
            assert_eq!(
                fields,
                ["actor.shoe_size", "colour", "segments[0].files[1].crc", "sources[1].gain"]
            );
        }
        other => panic!("expected UnknownFields, got {other:?}"),
    }
}

#[test]
fn explicit_nulls_are_not_unknown() {
    let mut v = json_of(&manifest());
    v["calibration"] = Value::Null;
    v["actor"]["notes"] = Value::Null;
    assert!(TakeManifest::from_json_str(&v.to_string()).unwrap().calibration.is_none());
}

#[test]
fn bad_values_are_named() {
    let field_of = |m: TakeManifest| match TakeManifest::from_json_str(&m.to_json_pretty().unwrap())
    {
        Err(ManifestError::InvalidField { field, .. }) => field,
        other => panic!("expected InvalidField, got {other:?}"),
    };
    let mut m = manifest();
    if let Some(c) = m.calibration.as_mut() {
        c.scale = 1000.0;
    }
    assert_eq!(field_of(m), "calibration.scale");
    let mut m = manifest();
    if let Some(c) = m.calibration.as_mut() {
        c.rotation_xyzw = [0.0, 0.0, 0.0, 0.5];
    }
    assert_eq!(field_of(m), "calibration.rotation_xyzw");
    let mut m = manifest();
    m.stop_unix_ns = Some(m.start_unix_ns - 1);
    assert_eq!(field_of(m), "stop_unix_ns");
    let mut m = manifest();
    m.sources[0].nominal_rate_hz = Some(0.0);
    assert_eq!(field_of(m), "sources[0].nominal_rate_hz");
}

#[test]
fn wrong_field_type_and_io_errors_name_the_file() {
    let mut v = json_of(&manifest());
    v["planner_seed"] = json!("forty-two");
    let err = TakeManifest::from_json_str(&v.to_string()).unwrap_err();
    assert!(matches!(err, ManifestError::Json { .. }), "{err:?}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing").join("take.json");
    let err = TakeManifest::load(&path).unwrap_err();
    assert!(matches!(err, ManifestError::Io { .. }));
    assert!(err.to_string().contains("take.json"), "{err}");
}
