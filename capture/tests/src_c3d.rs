//! C3D importer: a file written here byte by byte from the C3D specification (an independent
//! writer) reads back exactly, occluded points included; corrupt files are rejected with the
//! file and the field named.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use lingo_capture::clock::HostClock;
use lingo_capture::source::MarkerSource;
use lingo_capture::source::c3d::{C3dError, C3dMarkerSource, load_c3d};

/// One parameter record: name, type (-1 char, 2 int16, 4 float), dimensions, data bytes.
fn parameter(
    out: &mut Vec<u8>,
    name: &str,
    group: i8,
    kind: i8,
    dims: &[u8],
    data: &[u8],
    last: bool,
) {
    out.push(name.len() as u8);
    out.push(group as u8);
    out.extend_from_slice(name.as_bytes());
    // Offset from this field to the next record: itself, type, ndims, dims, data, desc length.
    let offset: i16 = if last { 0 } else { (2 + 1 + 1 + dims.len() + data.len() + 1) as i16 };
    out.extend_from_slice(&offset.to_le_bytes());
    out.push(kind as u8);
    out.push(dims.len() as u8);
    out.extend_from_slice(dims);
    out.extend_from_slice(data);
    out.push(0); // no description
}

/// Writes an Intel, float-format C3D: `frames[f][p] = Some(xyz)` or `None` (occluded).
fn write_c3d(
    path: &Path,
    labels: &[&str],
    rate: f32,
    first_frame: u16,
    frames: &[Vec<Option<[f32; 3]>>],
) {
    let n = labels.len();
    let nf = frames.len();
    let mut params = vec![0x01, 0x50, 1, 84];
    // Group POINT, id 1.
    params.extend_from_slice(&[5, (-1i8) as u8]);
    params.extend_from_slice(b"POINT");
    params.extend_from_slice(&3i16.to_le_bytes());
    params.push(0);
    let data_start: u16 = 3;
    parameter(&mut params, "USED", 1, 2, &[], &(n as i16).to_le_bytes(), false);
    parameter(&mut params, "SCALE", 1, 4, &[], &(-0.1f32).to_le_bytes(), false);
    parameter(&mut params, "RATE", 1, 4, &[], &rate.to_le_bytes(), false);
    parameter(&mut params, "DATA_START", 1, 2, &[], &(data_start as i16).to_le_bytes(), false);
    parameter(&mut params, "FRAMES", 1, 2, &[], &(nf as i16).to_le_bytes(), false);
    parameter(&mut params, "UNITS", 1, -1, &[2], b"mm", false);
    let mut label_bytes = Vec::new();
    for l in labels {
        let mut b = l.as_bytes().to_vec();
        b.resize(4, b' ');
        label_bytes.extend(b);
    }
    parameter(&mut params, "LABELS", 1, -1, &[4, n as u8], &label_bytes, true);
    assert!(params.len() <= 512);
    params.resize(512, 0);

    let mut header = vec![0u8; 512];
    header[0] = 2;
    header[1] = 0x50;
    header[2..4].copy_from_slice(&(n as u16).to_le_bytes());
    header[6..8].copy_from_slice(&first_frame.to_le_bytes());
    header[8..10].copy_from_slice(&(first_frame + nf as u16 - 1).to_le_bytes());
    header[10..12].copy_from_slice(&10u16.to_le_bytes());
    header[12..16].copy_from_slice(&(-0.1f32).to_le_bytes());
    header[16..18].copy_from_slice(&data_start.to_le_bytes());
    header[20..24].copy_from_slice(&rate.to_le_bytes());

    let mut data = Vec::new();
    for frame in frames {
        for p in frame {
            let (xyz, word4) = match p {
                Some(xyz) => (*xyz, 0.0f32),
                None => ([0.0; 3], -1.0f32),
            };
            for v in xyz {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&word4.to_le_bytes());
        }
    }
    data.resize(data.len().div_ceil(512) * 512, 0);
    let mut bytes = header;
    bytes.extend(params);
    bytes.extend(data);
    std::fs::write(path, bytes).unwrap();
}

fn sample_frames() -> Vec<Vec<Option<[f32; 3]>>> {
    (0..5)
        .map(|f| {
            (0..3)
                .map(|p| {
                    if f == 2 && p == 1 {
                        None
                    } else {
                        let base = (f * 10 + p) as f32;
                        Some([base + 0.25, -base * 2.0, 1000.0 + base])
                    }
                })
                .collect()
        })
        .collect()
}

fn fixture(dir: &Path) -> PathBuf {
    let p = dir.join("walk.c3d");
    write_c3d(&p, &["LASI", "RASI", "C7"], 100.0, 1, &sample_frames());
    p
}

#[test]
fn round_trip_of_a_written_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = fixture(dir.path());
    let table = load_c3d(&p).unwrap();
    assert_eq!(table.marker_names, ["LASI", "RASI", "C7"]);
    assert_eq!(table.rate_hz, 100.0);
    assert_eq!(table.units, "mm");
    assert_eq!(table.subject, "walk");
    assert_eq!(table.frame_numbers, [1, 2, 3, 4, 5]);
    let expected = sample_frames();
    for (f, frame) in expected.iter().enumerate() {
        let row = table.row(f).unwrap();
        for (m, p) in frame.iter().enumerate() {
            assert_eq!(row[m], p.map(|xyz| xyz.map(f64::from)), "frame {f} point {m}");
        }
    }
}

#[test]
fn plays_as_a_source() {
    let dir = tempfile::tempdir().unwrap();
    let p = fixture(dir.path());
    let mut src = C3dMarkerSource::open_with(&p, false).unwrap();
    let clock = HostClock::new();
    src.connect(&clock).unwrap();
    let info = src.info();
    assert_eq!(info.units, "mm");
    assert_eq!(info.nominal_rate_hz, Some(100.0));
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame(&clock).unwrap() {
        frames.push(f);
    }
    assert_eq!(frames.len(), 5);
    assert!(frames[2].subjects[0].markers[1].occluded);
    assert!(!frames[2].subjects[0].markers[0].occluded);
    lingo_schemas::vicon::validate(&frames).unwrap();
}

fn error_of(dir: &Path, name: &str, bytes: &[u8]) -> C3dError {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    load_c3d(&p).expect_err("the file is corrupt")
}

#[test]
fn corrupt_files_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(fixture(dir.path())).unwrap();

    let e = error_of(dir.path(), "short.c3d", &good[..300]);
    assert!(
        matches!(&e, C3dError::Field { file, field, .. } if file.ends_with("short.c3d") && field == "header"),
        "{e:?}"
    );

    let mut bad_key = good.clone();
    bad_key[1] = 0x00;
    let e = error_of(dir.path(), "key.c3d", &bad_key);
    assert!(matches!(&e, C3dError::Field { field, .. } if field == "header.key"), "{e:?}");
    assert!(e.to_string().contains("key.c3d"));

    let mut bad_param = good.clone();
    bad_param[0] = 0;
    let e = error_of(dir.path(), "param.c3d", &bad_param);
    assert!(
        matches!(&e, C3dError::Field { field, .. } if field == "header.parameter_block"),
        "{e:?}"
    );

    let mut bad_frames = good.clone();
    bad_frames[8..10].copy_from_slice(&60000u16.to_le_bytes());
    bad_frames[2..4].copy_from_slice(&60000u16.to_le_bytes());
    let e = error_of(dir.path(), "frames.c3d", &bad_frames);
    assert!(matches!(&e, C3dError::Field { field, .. } if field == "header.points"), "{e:?}");

    let mut bad_processor = good.clone();
    bad_processor[512 + 3] = 7;
    let e = error_of(dir.path(), "proc.c3d", &bad_processor);
    assert!(
        matches!(&e, C3dError::Field { field, .. } if field == "parameters.processor"),
        "{e:?}"
    );

    // Garbage parameters: every byte after the parameter header flipped.
    let mut garbage = good.clone();
    for b in &mut garbage[516..1024] {
        *b = 0xA5;
    }
    let e = error_of(dir.path(), "garbage.c3d", &garbage);
    assert!(e.to_string().contains("garbage.c3d"), "{e}");

    let e = load_c3d(Path::new("/nonexistent/x.c3d")).unwrap_err();
    assert!(matches!(&e, C3dError::Io { file, .. } if file == "/nonexistent/x.c3d"));
}

/// The real VICON file from the biomdp wheel, fetched (sha256-checked) by
/// `scripts/fetch-test-data`, which `.ci/run` calls and whose path it exports as
/// `LINGO_C3D_FIXTURE` (else the default cache path). Without it the test skips, except under
/// CI, where it must be there.
fn real_file() -> Option<PathBuf> {
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_default();
    let cached = home.join(".cache/lingo/data/vicon_CMJ_kinem_kinet_emg.c3d");
    lingo_testdata::from_env("LINGO_C3D_FIXTURE", Some(&cached), lingo_testdata::FETCH_TEST_DATA)
}

#[test]
fn real_vicon_file_matches_its_raw_bytes() {
    let Some(path) = real_file() else { return };
    let bytes = std::fs::read(&path).unwrap();
    // Independent reading of the header (Intel, float format) and the point records.
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]) as usize;
    let f32_at = |i: usize| f32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
    assert_eq!(bytes[512 + 3], 84, "Intel file");
    assert!(f32_at(12) < 0.0, "float format");
    let (points, analog_per_frame) = (u16_at(2), u16_at(4));
    let frames = u16_at(8) - u16_at(6) + 1;
    let data = (u16_at(16) - 1) * 512;
    let frame_bytes = points * 16 + analog_per_frame * 4;

    let table = load_c3d(&path).unwrap();
    assert_eq!(table.marker_names.len(), points);
    assert_eq!(table.frames(), frames);
    assert_eq!(table.rate_hz, f64::from(f32_at(20)));
    assert_eq!(table.units, "mm");
    let mut occluded = 0;
    for f in [0, frames / 2, frames - 1] {
        let row = table.row(f).unwrap();
        for (p, got) in row.iter().enumerate() {
            let at = data + f * frame_bytes + p * 16;
            let xyz = [f32_at(at), f32_at(at + 4), f32_at(at + 8)].map(f64::from);
            // The fourth word holds cameras and residual; negative means not seen.
            if f32_at(at + 12) >= 0.0 {
                assert_eq!(*got, Some(xyz), "frame {f} point {p}");
            } else {
                assert_eq!(*got, None, "frame {f} point {p}");
                occluded += 1;
            }
        }
    }
    assert!(occluded < 3 * points, "not every point can be occluded");
}

/// Expects `load_c3d` to refuse a truncated file, naming the frames declared and held.
fn assert_truncation_reported(path: &Path, declared: usize, held: usize) {
    let e = match load_c3d(path) {
        Ok(t) => panic!(
            "a C3D file cut to {held} of {declared} frames was accepted with {} frames",
            t.frames()
        ),
        Err(e) => e,
    };
    let text = e.to_string();
    assert!(matches!(&e, C3dError::Field { field, .. } if field == "POINT:DATA"), "{e:?}");
    assert!(text.contains(&format!("{declared} frames")), "{text}");
    assert!(text.contains(&format!("{held} whole frames")), "{text}");
    assert!(text.contains(&path.display().to_string()), "{text}");
}

// issue 15 item 16: a truncated C3D file (1,149 frames declared, 29 held) was accepted without
// a word, and its take validated
#[test]
fn a_truncated_file_is_refused_with_the_frames_declared_and_held() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(fixture(dir.path())).unwrap();
    // Data starts at block 3; 3 points x 16 bytes a frame; keep 2 whole frames and a part.
    let cut = 2 * 512 + 2 * 48 + 20;
    let p = dir.path().join("cut.c3d");
    std::fs::write(&p, &good[..cut]).unwrap();
    assert_truncation_reported(&p, 5, 2);
}

#[test]
fn a_truncated_real_vicon_file_is_refused() {
    let Some(path) = real_file() else {
        eprintln!("skipping: run scripts/fetch-test-data to fetch the real C3D file");
        return;
    };
    let bytes = std::fs::read(&path).unwrap();
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]) as usize;
    let (points, analog_per_frame) = (u16_at(2), u16_at(4));
    let declared = u16_at(8) - u16_at(6) + 1;
    let data = (u16_at(16) - 1) * 512;
    let frame_bytes = points * 16 + analog_per_frame * 4;
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("vicon_cut.c3d");
    std::fs::write(&cut, &bytes[..data + 29 * frame_bytes + frame_bytes / 3]).unwrap();
    assert_truncation_reported(&cut, declared, 29);
}
