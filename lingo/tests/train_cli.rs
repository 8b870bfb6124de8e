//! `lingo train` as a user runs it on the demo's store: it lowers the validation loss, writes
//! the run's files, resumes exactly (10 + 10 steps = 20 steps), refuses bad input with the
//! file named, and mirrored windows see the mirrored scene.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().expect("lingo runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The demo's output (store and its tiny run), made once for every test of this file.
fn demo() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let o = lingo(&["demo", "--out", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        dir
    })
}

fn train(run: &Path, extra: &[&str]) -> Output {
    let store = demo().join("store");
    let mut args =
        vec!["train", "--store", store.to_str().unwrap(), "--out", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    lingo(&args)
}

/// Every tensor of a safetensors file as f32 values, by name.
fn tensors(path: &Path) -> Vec<(String, Vec<f32>)> {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut v: Vec<(String, Vec<f32>)> = st
        .tensors()
        .into_iter()
        .map(|(n, t)| {
            (
                n,
                t.data()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect(),
            )
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn demo_trains_a_tiny_model_and_a_longer_run_lowers_the_validation_loss() {
    let demo_run = demo().join("run");
    for f in [
        "config.json",
        "normalisation.json",
        "model.safetensors",
        "ema.safetensors",
        "scheduler.safetensors",
        "metrics.jsonl",
        "loss.png",
        "state.json",
    ] {
        assert!(demo_run.join(f).is_file(), "demo run lacks {f}");
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("r");
    let o = train(&run, &["--config", "tiny", "--steps", "200", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (before, after) = (s["val_before"].as_f64().unwrap(), s["val_after"].as_f64().unwrap());
    assert!(after < 0.8 * before, "validation loss {before} -> {after}");
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    assert!(lines.lines().filter(|l| l.contains("\"loss\"")).count() == 200);
}

#[test]
fn resume_continues_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let o = train(&a, &["--config", "tiny", "--steps", "10", "--seed", "5", "--batch", "8"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&a, &["--resume", "--steps", "20", "--batch", "8"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&b, &["--config", "tiny", "--steps", "20", "--seed", "5", "--batch", "8"]);
    assert!(o.status.success(), "{}", text(&o));
    for file in ["model.safetensors", "ema.safetensors", "scheduler.safetensors"] {
        let (ta, tb) = (tensors(&a.join(file)), tensors(&b.join(file)));
        assert_eq!(ta.len(), tb.len());
        let mut worst = 0f32;
        for ((na, va), (nb, vb)) in ta.iter().zip(&tb) {
            assert_eq!(na, nb);
            for (x, y) in va.iter().zip(vb) {
                worst = worst.max((x - y).abs());
            }
        }
        assert!(worst <= 1e-5, "{file}: 10 + 10 steps differ from 20 steps by {worst}");
    }
}

#[test]
fn bad_input_is_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("r");
    // a missing store, and an empty folder
    let o = lingo(&["train", "--store", "/nonexistent/store", "--out", run.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/store"), "{}", text(&o));
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = lingo(&["train", "--store", empty.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("manifest.json"), "{}", text(&o));
    // a store of another schema major version
    let other = dir.path().join("other");
    copy_dir(&demo().join("store"), &other);
    let m = other.join("manifest.json");
    let v = std::fs::read_to_string(&m).unwrap();
    let mut j: serde_json::Value = serde_json::from_str(&v).unwrap();
    j["schema_version"] = "9.0".into();
    std::fs::write(&m, j.to_string()).unwrap();
    let o = lingo(&["train", "--store", other.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("9.0"), "{}", text(&o));
    // a config with an unknown field
    let cfg = dir.path().join("cfg.json");
    std::fs::write(&cfg, r#"{"base": "tiny", "denoiser": {"depth": 3}}"#).unwrap();
    let o = train(&run, &["--config", cfg.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("cfg.json") && text(&o).contains("depth"),
        "{}",
        text(&o)
    );
    // resuming a run with another config, and resuming nothing
    let o = train(&run, &["--config", "tiny", "--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&run, &["--config", "paper", "--resume", "--steps", "3"]);
    assert!(
        !o.status.success() && text(&o).contains("paper") && text(&o).contains("tiny"),
        "{}",
        text(&o)
    );
    let o = train(&dir.path().join("none"), &["--resume"]);
    assert!(!o.status.success() && text(&o).contains("config.json"), "{}", text(&o));
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

#[test]
fn mirrored_windows_see_the_mirrored_scene() {
    let store_dir = demo().join("store");
    let store = lingo_postprocess::reader::Store::open(&store_dir).unwrap();
    let cfg = lingo_model::ModelConfig::preset("tiny").unwrap();
    let set = lingo_train::windows::build(&store, &cfg).unwrap();
    let grids = lingo_train::voxels::SceneGrids::load(&store_dir, &set.windows).unwrap();
    let (mut pairs, mut differing, mut total) = (0, 0usize, 0usize);
    for (i, w) in set.windows.iter().enumerate().filter(|(_, w)| !w.mirrored) {
        // the mirror of window i: same clip number with -m, same position in its clip
        let Some(m) = set.windows.iter().skip(i).find(|m| {
            m.mirrored
                && m.split_key == w.clip_id
                && m.frame == w.frame
                && (m.pelvis[2] - w.pelvis[2]).abs() < 1e-6
        }) else {
            continue;
        };
        let (a, b) = (grids.window_voxels(w).unwrap(), grids.window_voxels(m).unwrap());
        for (ga, gb) in [(&a.current, &b.current), (&a.predictive, &b.predictive)] {
            for h in 0..32 {
                for f in 0..32 {
                    for l in 0..32 {
                        total += 1;
                        differing += (ga.get(h, f, l) != gb.get(h, f, 31 - l)) as usize;
                    }
                }
            }
        }
        pairs += 1;
        if pairs >= 40 {
            break;
        }
    }
    assert!(pairs >= 10, "only {pairs} window/mirror pairs found");
    // identical up to voxel centres that fall exactly on a cell boundary
    assert!(
        differing as f64 <= 1e-4 * total as f64,
        "{differing} of {total} voxels differ from the flip"
    );
}
