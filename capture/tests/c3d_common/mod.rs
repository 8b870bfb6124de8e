//! C3D fixtures for the tests: written by scripts/c3d-fixtures.py (ezc3d's writer and our own
//! writer from the C3D specification) into a temp dir, with ezc3d's reading of each as JSON.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// How `.ci/run` provides ezc3d.
pub const HOW: &str = ".ci/run installs it: python3 -m pip install ezc3d==1.7.2 (sha256-checked)";

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/c3d-fixtures.py")
}

/// The real Vicon file of scripts/fetch-test-data, when there.
pub fn real_file() -> Option<PathBuf> {
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_default();
    let cached = home.join(".cache/lingo/data/vicon_CMJ_kinem_kinet_emg.c3d");
    lingo_testdata::from_env("LINGO_C3D_FIXTURE", Some(&cached), lingo_testdata::FETCH_TEST_DATA)
}

/// Fixtures with ezc3d's reference JSON (and the real file's, if given), or `None` (skipped
/// with a note; a failure under CI) when python3 cannot import ezc3d.
pub fn with_reference(real: Option<&Path>) -> Option<(tempfile::TempDir, Vec<String>)> {
    let ok = Command::new("python3")
        .args(["-c", "import ezc3d, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        lingo_testdata::missing("python3 with ezc3d", HOW);
        return None;
    }
    Some(generate(&[], real))
}

/// Our own writer's fixtures only (python3 needed, not ezc3d).
pub fn without_reference() -> Option<(tempfile::TempDir, Vec<String>)> {
    if Command::new("python3").arg("--version").output().is_err() {
        lingo_testdata::missing("python3", "install python3");
        return None;
    }
    Some(generate(&["--no-reference"], None))
}

fn generate(flags: &[&str], real: Option<&Path>) -> (tempfile::TempDir, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new("python3");
    cmd.arg(script()).args(flags).arg(dir.path());
    if let Some(r) = real {
        cmd.arg(r);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "c3d-fixtures.py: {}", String::from_utf8_lossy(&out.stderr));
    let cases = std::fs::read_to_string(dir.path().join("cases.txt")).unwrap();
    let cases = cases.lines().map(str::to_string).collect();
    (dir, cases)
}

/// ezc3d's reading of a case.
#[derive(Debug, serde::Deserialize)]
pub struct Reference {
    pub file: String,
    pub labels: Vec<String>,
    pub rate: f64,
    pub first_frame: u32,
    pub units: String,
    pub x_screen: String,
    pub y_screen: String,
    pub event_contexts: Vec<String>,
    pub event_labels: Vec<String>,
    pub event_times: Vec<f64>,
    pub points: Vec<Vec<Option<[f64; 3]>>>,
}

pub fn reference(dir: &Path, case: &str) -> Reference {
    let text = std::fs::read_to_string(dir.join(format!("{case}.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The fixture file of a case.
pub fn c3d(dir: &Path, case: &str) -> PathBuf {
    dir.join(format!("{case}.c3d"))
}

/// The position the script's `motion()` gives frame `f`, point `p`, in millimetres.
pub fn motion_mm(f: usize, p: usize) -> [f64; 3] {
    let (f, p) = (f as f64, p as f64);
    [100.0 * p + 1.5 * f + 0.25, -20.0 * p + 3.0 * f.sin(), 900.0 + 7.0 * p - 2.0 * f]
}
