//! `lingo import` as a user runs it on the miniatures of `scripts/make-import-fixtures.py`,
//! and `lingo train` on what it wrote: every kind of imported store trains, `--source` keeps
//! only the takes of a source, and a folder with bad files imports the rest and exits 1.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().expect("lingo runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn fixtures() -> Option<PathBuf> {
    let ok = Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        lingo_testdata::missing("python3 with numpy", ".ci/run installs numpy (pip install numpy)");
        return None;
    }
    let dir = tempfile::tempdir().unwrap().keep();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/make-import-fixtures.py");
    let o = Command::new("python3").arg(script).arg(&dir).output().unwrap();
    assert!(o.status.success(), "fixtures: {}", text(&o));
    Some(dir)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Trains the tiny model 2 steps on `store` with `extra` arguments; the JSON summary.
fn train(store: &Path, run: &Path, extra: &[&str]) -> Result<serde_json::Value, String> {
    let mut args = vec!["train", "--store", s(store), "--out", s(run), "--config", "tiny"];
    args.extend_from_slice(&["--steps", "2", "--batch", "4", "--json"]);
    args.extend_from_slice(extra);
    let o = lingo(&args);
    if !o.status.success() {
        return Err(text(&o));
    }
    Ok(serde_json::from_slice(&o.stdout).unwrap())
}

fn windows(summary: &serde_json::Value) -> u64 {
    summary["train_windows"].as_u64().unwrap() + summary["val_windows"].as_u64().unwrap()
}

#[test]
fn every_imported_store_trains_and_source_filters_its_takes() {
    let Some(fx) = fixtures() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (amass, release, both) =
        (dir.path().join("amass"), dir.path().join("release"), dir.path().join("both"));
    let texts = fx.join("humanml3d");
    for store in [&amass, &both] {
        let o = lingo(&[
            "import",
            "amass",
            s(&fx.join("amass")),
            "--out",
            s(store),
            "--texts",
            s(&texts),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    for store in [&release, &both] {
        let o =
            lingo(&["import", "lingo-release", s(&fx.join("lingo-release")), "--out", s(store)]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let bvh = Path::new(lingo_body::bvh::CMU_BVH_DIR).join("01_01.bvh");
    let bvh_store = dir.path().join("bvh");
    if let Some(bvh) = lingo_testdata::existing(&bvh, lingo_testdata::ASSIMP_TESTMODELS) {
        let o = lingo(&[
            "import",
            "bvh",
            s(&bvh),
            "--out",
            s(&bvh_store),
            "--text",
            "walk in a circle",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        train(&bvh_store, &dir.path().join("run-bvh"), &[]).unwrap();
    }
    let a = train(&amass, &dir.path().join("run-amass"), &[]).unwrap();
    let r = train(&release, &dir.path().join("run-release"), &[]).unwrap();
    let all = train(&both, &dir.path().join("run-both"), &[]).unwrap();
    assert_eq!(windows(&all), windows(&a) + windows(&r), "one store holds both imports");
    let only = train(&both, &dir.path().join("run-only"), &["--source", "amass"]).unwrap();
    assert_eq!(windows(&only), windows(&a), "--source amass keeps the AMASS takes alone");
    let e = train(&both, &dir.path().join("run-sim"), &["--source", "sim"]).unwrap_err();
    assert!(e.contains("source sim"), "{e}");
    let e = train(&both, &dir.path().join("run-bad"), &["--source", "mocap"]).unwrap_err();
    assert!(e.contains("unknown source 'mocap'"), "{e}");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(both.join("manifest.json")).unwrap()).unwrap();
    let sources: Vec<&str> = manifest["takes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["source"].as_str().unwrap())
        .collect();
    assert_eq!(sources, ["amass", "amass", "lingo-release", "lingo-release"]);
}

#[test]
fn a_folder_with_bad_files_imports_the_rest_and_exits_non_zero() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let o = lingo(&["import", "amass", s(&fx.join("amass-mixed")), "--out", s(store.path())]);
    assert!(!o.status.success(), "{}", text(&o));
    let out = text(&o);
    for name in ["truncated.npz", "no_trans.npz", "bad_shape.npz"] {
        assert!(out.contains(name), "{name} not reported: {out}");
    }
    assert!(out.contains("3 file(s) could not be imported"), "{out}");
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(store.path().join("_reports/last-import.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["imported"].as_array().unwrap().len(), 2);
    assert_eq!(report["store_stats"]["takes"], 2);
}
