//! `lingo synth` as a user runs it: the demo ends by synthesizing "walk to the sofa and sit
//! down" with the tiny model it trained and writes the six files, which other readers open
//! (our BVH and Parquet readers, numpy when installed); several samples differ; bad input is
//! refused with the scene, object, position, file or text named, never a panic.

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

/// The demo's output, made once for every test of this file.
fn demo() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let o = lingo(&["demo", "--out", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("walk to the sofa and sit down"), "{}", text(&o));
        dir
    })
}

const FILES: [&str; 6] =
    ["motion.glb", "motion.bvh", "motion.npz", "motion.parquet", "preview.png", "report.json"];

#[test]
fn the_demo_synthesizes_its_instruction_into_the_six_files() {
    let dir = demo().join("synth");
    for f in FILES {
        let p = dir.join(f);
        assert!(p.is_file() && std::fs::metadata(&p).unwrap().len() > 100, "{}", p.display());
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let stages = report["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 2, "{report:#}");
    assert_eq!(stages[0]["category"], "locomotion");
    assert_eq!(stages[1]["category"], "interaction");
    assert_eq!(report["reports"].as_array().unwrap().len(), 2);
    let rows: Vec<lingo_schemas::FrameRow> =
        lingo_postprocess::store::read_parquet(&dir.join("motion.parquet")).unwrap();
    let tenfps = (report["motion_s"].as_f64().unwrap() * 10.0).round() as usize;
    assert_eq!(rows.len(), (tenfps - 1) * 3 + 1);
    assert!(rows.windows(2).all(|w| w[1].frame_index == w[0].frame_index + 1));
    let bvh = lingo_body::bvh::Bvh::load(dir.join("motion.bvh")).unwrap();
    assert!((bvh.fps() - 30.0).abs() < 1e-6);
    assert_eq!(bvh.frames.len(), rows.len());
    numpy_reads(&dir.join("motion.npz"), rows.len());
}

/// `numpy.load` opens the AMASS npz with the expected shapes (skipped without numpy, failed
/// under CI=true).
fn numpy_reads(npz: &Path, frames: usize) {
    let probe = Command::new("python3").args(["-c", "import numpy"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        lingo_testdata::missing(
            "numpy (python3 -c 'import numpy')",
            "pip install numpy; .ci/run does",
        );
        return;
    }
    let code = format!(
        "import numpy as np; d = np.load('{}'); print(d['poses'].shape, d['trans'].shape, d['betas'].shape, str(d['gender']), float(d['mocap_frame_rate']))",
        npz.display()
    );
    let o = Command::new("python3").args(["-c", &code]).output().unwrap();
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains(&format!("({frames}, 165) ({frames}, 3) (16,) neutral 30.0")), "{out}");
}

#[test]
fn two_samples_differ() {
    let out = tempfile::tempdir().unwrap();
    let run = demo().join("run");
    let o = lingo(&[
        "synth",
        "--checkpoint",
        run.to_str().unwrap(),
        "--text",
        "sit down on the sofa",
        "--ddim",
        "4",
        "--stage-limit",
        "3",
        "--samples",
        "2",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let a = std::fs::read(out.path().join("sample_0/motion.bvh")).unwrap();
    let b = std::fs::read(out.path().join("sample_1/motion.bvh")).unwrap();
    assert!(a != b, "different seeds give different motion");
}

/// Runs `lingo synth` on the demo's run with `extra` arguments; expects a refusal naming all
/// of `want`.
fn refused(extra: &[&str], want: &[&str]) {
    let out = tempfile::tempdir().unwrap();
    let run = demo().join("run");
    let mut args =
        vec!["synth", "--checkpoint", run.to_str().unwrap(), "--out", out.path().to_str().unwrap()];
    if !extra.contains(&"--steps") {
        args.extend_from_slice(&["--ddim", "2"]);
    }
    args.extend_from_slice(extra);
    let o = lingo(&args);
    let t = text(&o);
    assert!(!o.status.success(), "{extra:?} should fail: {t}");
    assert!(!t.contains("panicked"), "{t}");
    for w in want {
        assert!(t.contains(w), "{extra:?}: expected '{w}' in: {t}");
    }
}

#[test]
fn bad_input_is_refused_with_what_is_wrong_named() {
    refused(&["--text", "sit on the sofa", "--scene", "castle"], &["castle"]);
    refused(&["--text", "sit on the sofa", "--object", "throne_0"], &["throne_0", "has no object"]);
    refused(&["--text", "fly to the moon"], &["no activity"]);
    refused(&["--text", "   "], &["nothing to decompose"]);
    refused(&["--text", "walk to the sofa", "--start", "99,99"], &["not on the walkable floor"]);
    refused(&["--text", "walk to the sofa", "--start", "1,x"], &["--start"]);
    refused(&["--text", "walk to the sofa", "--steps", "50"], &["--steps 50", "--ddim"]);
    refused(&["--text", "walk to the sofa", "--samples", "0"], &["--samples 0"]);
}

#[test]
fn a_checkpoint_of_another_config_is_refused_with_its_file() {
    let run = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(demo().join("run")).unwrap() {
        let e = e.unwrap();
        if e.path().is_file() {
            std::fs::copy(e.path(), run.path().join(e.file_name())).unwrap();
        }
    }
    let paper = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model/configs/paper.json");
    std::fs::copy(paper, run.path().join("config.json")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let o = lingo(&[
        "synth",
        "--checkpoint",
        run.path().to_str().unwrap(),
        "--text",
        "walk to the sofa",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    let t = text(&o);
    assert!(!o.status.success() && !t.contains("panicked"), "{t}");
    assert!(t.contains("safetensors") || t.contains("config"), "{t}");
}
