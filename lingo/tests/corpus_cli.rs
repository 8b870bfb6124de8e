//! `lingo corpus` as a user runs it: a small corpus (the built-in room and one composed room,
//! half a minute of motion) made twice with the same seed is the same store, byte for byte,
//! with both rooms' scenes in it; a missing furniture library names its Debian package.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().expect("lingo runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Every file under `root`, by path relative to it, with its bytes.
fn files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn corpus(out: &Path) -> Output {
    let out = out.to_str().unwrap();
    lingo(&[
        "corpus",
        "--out",
        out,
        "--rooms",
        "1",
        "--minutes",
        "0.5",
        "--seed",
        "3",
        "--jobs",
        "2",
    ])
}

#[test]
fn the_same_seed_gives_the_same_store_bytes() {
    let Some(_) = lingo_testdata::existing(
        lingo_scene::furniture::DEFAULT_LIBRARY,
        lingo_testdata::SWEETHOME3D_FURNITURE,
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let runs: Vec<Output> = [&a, &b].into_iter().map(|out| corpus(out)).collect();
    for o in &runs {
        assert!(o.status.success(), "{}", text(o));
    }
    let summary = String::from_utf8_lossy(&runs[0].stdout).into_owned();
    let (fa, fb) = (files(&a.join("store")), files(&b.join("store")));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (path, bytes) in &fa {
        assert!(fb[path] == *bytes, "{} differs between two runs of seed 3", path.display());
    }
    // Both rooms are in the store, each with its spec and mesh, and their takes hold the
    // half minute of motion, half each (30 fps, originals only).
    let manifest: serde_json::Value =
        serde_json::from_slice(&fa[Path::new("manifest.json")]).unwrap();
    let takes = manifest["takes"].as_array().unwrap();
    let scenes: Vec<&str> = takes.iter().map(|t| t["scene_id"].as_str().unwrap()).collect();
    assert_eq!(scenes, ["living_room", "sim_s3_r00"], "{summary}");
    for scene in &scenes {
        for f in ["spec.json", "scene.glb"] {
            assert!(fa.contains_key(&Path::new("scenes").join(scene).join(f)), "{scene}/{f}");
        }
    }
    for t in takes {
        assert_eq!(t["source"], "sim");
        assert_eq!(t["frames"].as_u64().unwrap(), 15 * 30, "{t}");
    }
    assert!(summary.contains("sim_s3_r00") && summary.contains("motion type"), "{summary}");
}

#[test]
fn a_missing_furniture_library_names_its_package() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let o = lingo(&[
        "corpus",
        "--out",
        out.to_str().unwrap(),
        "--rooms",
        "1",
        "--minutes",
        "0.1",
        "--catalog",
        "/nonexistent/furniture.sh3f",
    ]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("sweethome3d-furniture") && t.contains("/nonexistent/furniture.sh3f"),
        "{t}"
    );
}
