//! `lingo eval` as a user runs it on the demo's store and tiny run, with an evaluator from
//! `lingo train-evaluator`: the report is written with every figure of the three protocols
//! and its interval, the held-out clips' own row scoring FID 0; the store's own captured
//! frames barely penetrate the scene they were captured in; ablations are trained and
//! reported beside the full model; bad input is refused in words.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use lingo_eval::SceneSdf;

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().expect("lingo runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The demo's output, made once for every test of this file.
fn demo() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let o = lingo(&["demo", "--out", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        dir
    })
}

/// An evaluator trained briefly on the demo store's training clips (the demo run's split).
fn evaluator() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let (run, store) = (demo().join("run"), demo().join("store"));
        let o = lingo(&[
            "train-evaluator",
            "--store",
            store.to_str().unwrap(),
            "--split",
            run.to_str().unwrap(),
            "--steps",
            "40",
            "--batch",
            "8",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        println!("{}", text(&o));
        for f in ["config.json", "training.json", "evaluator.safetensors", "metrics.jsonl"] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        dir
    })
}

#[test]
fn eval_writes_every_protocol_with_intervals() {
    let out = tempfile::tempdir().unwrap();
    let (run, store) = (demo().join("run"), demo().join("store"));
    let o = lingo(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
        "--protocol",
        "all",
        "--n",
        "2",
        "--replications",
        "2",
        "--stage-limit",
        "3",
        "--evaluator",
        evaluator().to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for png in ["metrics.png", "trajectories_living_room.png"] {
        let bytes = std::fs::read(out.path().join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 1000, "{png}");
    }
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(md.contains("## Locomotion (2 trials x 2 replications)"), "{md}");
    assert!(md.contains("## Reaching (2 trials x 2 replications)"), "{md}");
    // a time no trial reached (the demo's tiny run succeeds in none) is "-", not "NaN ± NaN"
    assert!(!md.contains("NaN"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("report.json")).unwrap())
            .unwrap();
    for p in json["protocols"].as_array().unwrap() {
        let figures = p["figures"].as_array().unwrap();
        let names: Vec<&str> = figures.iter().map(|f| f[0].as_str().unwrap()).collect();
        for want in [
            "pene_vertex_pct",
            "pene_mean",
            "pene_max",
            "foot_sliding_m_s",
            "error_m",
            "success_pct",
        ] {
            assert!(names.contains(&want), "{names:?}");
        }
        for f in figures.iter().filter(|f| f[0] != "time_s") {
            assert!(
                f[1]["mean"].as_f64().unwrap().is_finite() && f[1]["ci95"].as_f64().unwrap() >= 0.0,
                "{f}"
            );
        }
        assert_eq!(p["scores"].as_array().unwrap().len(), 2, "two replications");
    }
    assert!(md.contains("## Interaction ("), "{md}");
    let rows = json["interaction"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "model, ground truth, retrieval: {rows:?}");
    let figure = |row: &serde_json::Value, name: &str| {
        row["figures"].as_array().unwrap().iter().find(|f| f[0] == name).map(|f| f[1].clone())
    };
    for row in rows {
        let fid = figure(row, "fid").unwrap();
        assert!(fid["mean"].as_f64().unwrap() >= 0.0, "{row}");
        assert!(figure(row, "r_precision_top1").is_some(), "{row}");
    }
    // the held-out clips against themselves: FID 0
    let truth = figure(&rows[1], "fid").unwrap()["mean"].as_f64().unwrap();
    assert!(truth.abs() < 1e-9, "{truth}");
    assert_eq!(json["interaction"]["per_replication"].as_array().unwrap().len(), 2);
}

#[test]
fn the_stores_captured_frames_barely_penetrate_their_scene() {
    let store = demo().join("store");
    let scene_dir = store.join("scenes/living_room");
    let scene =
        lingo_scene::Scene::load(&scene_dir.join("scene.glb"), &scene_dir.join("spec.json"))
            .unwrap();
    let grid = scene.static_occupancy_grid(lingo_scene::grid::DEFAULT_CELL).unwrap();
    let sdf = SceneSdf::new(grid, scene.static_query().unwrap());
    let frames_dir = std::fs::read_dir(store.join("frames/scene=living_room"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let rows: Vec<lingo_schemas::FrameRow> =
        lingo_postprocess::store::read_parquet(&frames_dir.join("original.parquet")).unwrap();
    // every 10th frame of the take, as the body the store holds
    let picked: Vec<_> = rows.iter().step_by(10).collect();
    let poses: Vec<Vec<f64>> =
        picked.iter().map(|r| r.poses.iter().map(|&v| f64::from(v)).collect()).collect();
    let trans: Vec<[f64; 3]> = picked.iter().map(|r| r.trans.map(f64::from)).collect();
    let betas: Vec<f64> = picked[0].betas.iter().map(|&b| f64::from(b)).collect();
    let body = lingo_body::BodyModel::builtin();
    let p = lingo_eval::penetration(&sdf, body, &betas, &poses, &trans).unwrap();
    println!("store frames: {p:?}");
    // the same body 0.5 m down through the floor, as a scale for "near zero"
    let sunk: Vec<[f64; 3]> = trans.iter().map(|t| [t[0], t[1] - 0.5, t[2]]).collect();
    let bad = lingo_eval::penetration(&sdf, body, &betas, &poses, &sunk).unwrap();
    println!("sunk 0.5 m: {bad:?}");
    assert!(p.pene_vertex_pct < 2.0, "{p:?}");
    assert!(p.pene_mean < 0.02 * bad.pene_mean, "{p:?} vs {bad:?}");
}

#[test]
fn bad_input_is_refused_in_words() {
    let out = tempfile::tempdir().unwrap();
    let run = demo().join("run");
    let args = |store: &str, extra: &[&str]| {
        let mut a = vec![
            "eval".to_string(),
            "--checkpoint".into(),
            run.display().to_string(),
            "--store".into(),
            store.into(),
            "--n".into(),
            "1".into(),
            "--replications".into(),
            "1".into(),
            "--out".into(),
            out.path().display().to_string(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let check = |a: Vec<String>, want: &str| {
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        let o = lingo(&refs);
        let t = text(&o);
        assert!(!o.status.success() && !t.contains("panicked"), "{t}");
        assert!(t.contains(want), "expected '{want}' in: {t}");
    };
    check(args("/nonexistent/store", &[]), "not a store written by lingo postprocess");
    let empty = tempfile::tempdir().unwrap();
    std::fs::write(empty.path().join("manifest.json"), r#"{"takes": []}"#).unwrap();
    check(args(empty.path().to_str().unwrap(), &[]), "no takes");
    let store = demo().join("store");
    check(args(store.to_str().unwrap(), &["--protocol", "interaction"]), "needs --evaluator");
    let ev = evaluator().display().to_string();
    // one held-out clip is no distribution
    check(
        args(store.to_str().unwrap(), &["--protocol", "interaction", "--evaluator", &ev]),
        "no valid pairs",
    );
    let mut zero = args(store.to_str().unwrap(), &[]);
    let n_at = zero.iter().position(|a| a == "--n").unwrap();
    zero[n_at + 1] = "0".into();
    check(zero, "at least 1");
    // a checkpoint whose config has another joint layout
    let other = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(&run).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), other.path().join(e.file_name())).unwrap();
        }
    }
    let cfg_path = other.path().join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["motion"]["joints"] = 22.into();
    std::fs::write(&cfg_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    let mut a = args(store.to_str().unwrap(), &[]);
    a[2] = other.path().display().to_string();
    let refs: Vec<&str> = a.iter().map(String::as_str).collect();
    let o = lingo(&refs);
    let t = text(&o);
    assert!(!o.status.success() && !t.contains("panicked"), "{t}");
    assert!(t.contains("joints") || t.contains("features"), "{t}");
}

/// A copy of the files of `from` in a new directory, `edit` applied to its config.json.
fn copy_with_config(from: &Path, edit: impl Fn(&mut serde_json::Value)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
        }
    }
    let cfg_path = dir.path().join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    edit(&mut cfg);
    std::fs::write(&cfg_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    dir
}

#[test]
fn interaction_bad_input_is_refused_in_words() {
    let out = tempfile::tempdir().unwrap();
    let store = demo().join("store");
    let run = |checkpoint: &Path, evaluator: &Path| {
        let o = lingo(&[
            "eval",
            "--checkpoint",
            checkpoint.to_str().unwrap(),
            "--store",
            store.to_str().unwrap(),
            "--protocol",
            "interaction",
            "--evaluator",
            evaluator.to_str().unwrap(),
            "--replications",
            "1",
            "--out",
            out.path().to_str().unwrap(),
        ]);
        let t = text(&o);
        assert!(!o.status.success() && !t.contains("panicked"), "{t}");
        t
    };
    let demo_run = demo().join("run");
    // a run whose config holds nothing out: no held-out split
    let none_held = copy_with_config(&demo_run, |c| c["train"]["val_fraction"] = 0.0.into());
    let t = run(none_held.path(), evaluator());
    assert!(t.contains("no held-out split"), "{t}");
    // an evaluator of another joint layout
    let other = copy_with_config(evaluator(), |c| c["joints"] = 22.into());
    let t = run(&demo_run, other.path());
    assert!(t.contains("22 joints"), "{t}");
    // an evaluator trained on every clip, the held-out ones too
    let all = tempfile::tempdir().unwrap();
    let cfg = all.path().join("split.json");
    std::fs::write(&cfg, r#"{"base": "tiny", "train": {"val_fraction": 0.0}}"#).unwrap();
    let o = lingo(&[
        "train-evaluator",
        "--store",
        store.to_str().unwrap(),
        "--split",
        cfg.to_str().unwrap(),
        "--steps",
        "2",
        "--batch",
        "4",
        "--out",
        all.path().join("ev").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = run(&demo_run, &all.path().join("ev"));
    assert!(t.contains("trained on") && t.contains("held-out"), "{t}");
}

#[test]
fn ablations_are_trained_and_reported_beside_the_full_model() {
    let out = tempfile::tempdir().unwrap();
    let (run, store) = (demo().join("run"), demo().join("store"));
    let o = lingo(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
        "--protocol",
        "locomotion",
        "--n",
        "1",
        "--replications",
        "1",
        "--stage-limit",
        "2",
        "--ablations",
        "--ablation-steps",
        "3",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(md.contains("## Ablations"), "{md}");
    for name in ["no_frame_embedding", "flat_voxel", "single_voxel"] {
        assert!(md.contains(&format!("| {name} |")), "{name}: {md}");
        let cfg: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.path().join("ablations").join(name).join("config.json"))
                .unwrap(),
        )
        .unwrap();
        let flipped = match name {
            "no_frame_embedding" => cfg["text"]["frame_embedding"] == false,
            "flat_voxel" => cfg["scene"]["encoder"] == "flat",
            _ => cfg["scene"]["dual"] == false,
        };
        assert!(flipped, "{name}: {cfg}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("report.json")).unwrap())
            .unwrap();
    assert_eq!(json["ablations"].as_array().unwrap().len(), 3);
}
