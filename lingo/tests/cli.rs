//! The `lingo` command line as a user runs it: real processes, real files.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers: a failed read is a failed test

use std::path::Path;
use std::process::{Command, Output};

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().expect("lingo runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Reads a `.npy` file of uint8 written by `lingo`: (shape, data), parsed here by hand from the
/// NumPy format description so that the test does not share the writer's code.
fn read_npy_u8(path: &Path) -> (Vec<usize>, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY", "magic of {}", path.display());
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
    };
    let header = std::str::from_utf8(&bytes[start..start + header_len]).unwrap();
    assert!(header.contains("'descr': '|u1'"), "dtype in {header}");
    assert!(header.contains("'fortran_order': False"), "order in {header}");
    let shape_txt = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
    let shape: Vec<usize> = shape_txt
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect();
    (shape, bytes[start + header_len..].to_vec())
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature of {}", path.display());
    let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    (w, h)
}

#[test]
fn scene_list_prints_one_name_a_line() {
    let o = lingo(&["scene", "list"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let names: Vec<String> = stdout(&o).lines().map(str::to_string).collect();
    assert!(names.contains(&"living_room".to_string()), "{names:?}");
    assert!(names.iter().all(|n| !n.is_empty() && !n.contains(' ')), "{names:?}");
}

#[test]
fn scene_info_json_lists_the_furniture() {
    let o = lingo(&["scene", "info", "living_room", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let cats: Vec<&str> =
        v["objects"].as_array().unwrap().iter().map(|o| o["category"].as_str().unwrap()).collect();
    for want in ["sofa", "bed", "chair", "table", "tv", "cup", "phone"] {
        assert!(cats.contains(&want), "{want} missing from {cats:?}");
    }
}

#[test]
fn unknown_scene_names_the_built_in_rooms() {
    let o = lingo(&["scene", "info", "no_such_room"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("no_such_room") && e.contains("living_room"), "{e}");
}

/// Facing a wall from 0.3 m away, every voxel whose centre lies beyond the wall's inner face is
/// outside the scene and must read occupied; the files have the documented shape.
#[test]
fn voxelize_writes_npy_and_pngs_and_sees_the_wall() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vox.npy");
    // The room's interior spans z in [-3, 3]; the pelvis is 0.3 m from the +Z wall, facing it.
    let o = lingo(&[
        "scene",
        "voxelize",
        "living_room",
        "--at",
        "0,0.9,2.7",
        "--heading",
        "0",
        "--goal",
        "0,0,2.9",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (shape, data) = read_npy_u8(&out);
    assert_eq!(shape, vec![2, 32, 32, 32]);
    assert_eq!(data.len(), 2 * 32 * 32 * 32);
    assert!(data.iter().all(|&v| v <= 1));
    let cell = 1.2f32 / 32.0;
    let current = &data[..32 * 32 * 32];
    let mut beyond = 0;
    for h in 0..32 {
        for f in 0..32 {
            let z = 2.7 - 0.6 + (f as f32 + 0.5) * cell;
            if z > 3.0 + 1e-3 {
                for l in 0..32 {
                    beyond += 1;
                    assert_eq!(current[(h * 32 + f) * 32 + l], 1, "h {h} f {f} l {l} at z {z}");
                }
            }
        }
    }
    assert!(beyond > 0);
    // Right behind the pelvis, at chest height, the room is empty.
    let free = (20 * 32 + 8) * 32 + 16;
    assert_eq!(current[free], 0);
    assert!(png_size(&dir.path().join("vox.png")).0 > 32 * 8);
    let (w, h) = png_size(&dir.path().join("vox_top.png"));
    assert!(w > 100 && h > 100);
}

#[test]
fn malformed_coordinates_get_a_clear_error() {
    let o = lingo(&[
        "scene",
        "voxelize",
        "living_room",
        "--at",
        "1,2",
        "--heading",
        "0",
        "--out",
        "/tmp/x.npy",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("expected 3 comma-separated numbers"), "{}", stderr(&o));
}

#[test]
fn body_export_then_info_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let npz = dir.path().join("body.npz");
    let o = lingo(&["body", "export-default", "--out", npz.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let builtin: serde_json::Value =
        serde_json::from_str(&stdout(&lingo(&["body", "info", "--json"]))).unwrap();
    let o = lingo(&["body", "info", "--json", "--model", npz.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let loaded: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for key in ["vertices", "faces", "joints", "betas", "standing_height_m"] {
        assert_eq!(builtin[key], loaded[key], "{key}");
    }
}

#[test]
fn a_pkl_model_asks_for_the_npz() {
    let dir = tempfile::tempdir().unwrap();
    let pkl = dir.path().join("SMPLX_NEUTRAL.pkl");
    std::fs::write(&pkl, b"not really").unwrap();
    let o = lingo(&["body", "info", "--model", pkl.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("npz"), "{}", stderr(&o));
}

#[test]
fn synth_and_eval_are_listed_and_say_what_they_need() {
    // synthesis was "[not built yet]" until issue 13; now every job is built
    let help = stdout(&lingo(&["--help"]));
    assert!(!help.contains("not built yet"), "{help}");
    assert!(help.contains("synth") && help.contains("eval"), "{help}");
    let o = lingo(&["synth", "--text", "x"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--checkpoint") && stderr(&o).contains("--out"), "{}", stderr(&o));
    let h = stdout(&lingo(&["synth", "--help"]));
    assert!(h.contains("motion.glb") && h.contains("report.json"), "{h}");
}

#[test]
fn scene_path_walks_around_the_sofa() {
    // From behind the sofa (west of it) to in front of it (east): the straight line crosses it.
    let o = lingo(&["scene", "path", "living_room", "--from", "-1.6,0", "--to", "0.9,0", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let len = v["path"]["length_m"].as_f64().unwrap();
    assert!(len > 2.5 + 0.3, "path of {len} m does not go around");
}

#[test]
fn demo_runs_and_every_listed_output_exists() {
    let dir = tempfile::tempdir().unwrap();
    let o = lingo(&["demo", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let listed: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Outputs in"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(listed.len() >= 8, "{text}");
    assert!(text.contains("validation: ok"), "{text}");
    for f in listed {
        let p = dir.path().join(f);
        if p.is_dir() {
            // The recorded take: a manifest and segments.
            assert!(p.join("take.json").is_file(), "{f} has no take.json");
        } else {
            assert!(p.is_file() && std::fs::metadata(&p).unwrap().len() > 0, "{f} missing");
        }
    }
}

#[test]
fn vicon_emu_listens_on_loopback_by_default() {
    // issue 15 item 13: it listened on 0.0.0.0 unless told otherwise
    let help = stdout(&lingo(&["vicon-emu", "--help"]));
    assert!(help.contains("[default: 127.0.0.1]"), "{help}");
}
