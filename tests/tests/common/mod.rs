//! What the end-to-end tests share: the `lingo` binary they drive, the recorded fixture take,
//! and running a command with its output kept for the failure message.
//!
//! The binary: `env!("CARGO_BIN_EXE_lingo")` exists only inside the `lingo` crate, and cargo
//! has no stable artifact dependencies, so the tests take the binary cargo built into the same
//! target directory: `target/<profile>/lingo`, beside the `deps/` folder holding this test
//! executable (`LINGO_BIN` overrides it). `cargo test --workspace --release` builds it in the
//! same run; `cargo test --workspace --test NAME` needs `cargo build --release --workspace --bin
//! lingo` first. A binary older than any source file of the workspace is refused as stale
//! rather than tested.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test file uses a part

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

/// The workspace root (the folder above this crate).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The committed take recorded by `scripts/record-fixtures` from the simulated actor.
pub fn fixture_take() -> PathBuf {
    workspace().join("tests/fixtures/take-sim")
}

/// The `lingo` binary of this target directory, checked (once) to be newer than the sources.
pub fn lingo_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(find_lingo).clone()
}

fn find_lingo() -> PathBuf {
    if let Some(p) = std::env::var_os("LINGO_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("the test executable's path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps");
    let bin = profile_dir.join("lingo");
    assert!(
        bin.is_file(),
        "{} is missing: build it with `cargo build --release --workspace --bin lingo` (cargo \
         test --workspace --release builds it too), or point LINGO_BIN at a lingo binary",
        bin.display()
    );
    let built = modified(&bin);
    if let Some((newest, when)) = newest_source()
        && when > built
    {
        panic!(
            "{} is older than {}: rebuild it with `cargo build --release --workspace --bin \
             lingo` (with the features under test) before running these tests",
            bin.display(),
            newest.display()
        );
    }
    bin
}

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).and_then(|m| m.modified()).unwrap_or(SystemTime::UNIX_EPOCH)
}

/// The most recently modified `.rs` or `Cargo.toml` under the crates the binary is built from.
fn newest_source() -> Option<(PathBuf, SystemTime)> {
    let root = workspace();
    let mut stack: Vec<PathBuf> = std::fs::read_dir(&root)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir() && p.join("Cargo.toml").is_file() && !p.ends_with("tests"))
        .collect();
    let mut newest: Option<(PathBuf, SystemTime)> = None;
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let path = entry.path();
            let name = entry.file_name();
            if path.is_dir() && name != "target" && name != "tests" && name != "benches" {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") || name == "Cargo.toml" {
                let when = modified(&path);
                if newest.as_ref().is_none_or(|(_, w)| when > *w) {
                    newest = Some((path, when));
                }
            }
        }
    }
    newest
}

/// `lingo` with `args`, run to its end.
pub fn lingo<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(lingo_bin()).args(args).output().expect("lingo runs")
}

/// `lingo` with `args` run in `dir` (so that relative paths, and the paths the files it
/// writes record, are the same wherever `dir` is), which must succeed; returns its stdout.
pub fn lingo_ok_in<S: AsRef<std::ffi::OsStr>>(dir: &Path, args: &[S]) -> String {
    let o = Command::new(lingo_bin()).current_dir(dir).args(args).output().expect("lingo runs");
    succeeded(args, &o)
}

/// Stdout and stderr of a finished command, for messages.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `lingo` with `args`, which must succeed; returns its stdout.
pub fn lingo_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> String {
    succeeded(args, &lingo(args))
}

/// The stdout of a `lingo` run with `args`, after checking that it succeeded.
fn succeeded<S: AsRef<std::ffi::OsStr>>(args: &[S], o: &Output) -> String {
    let shown: Vec<String> =
        args.iter().map(|a| a.as_ref().to_string_lossy().into_owned()).collect();
    assert!(o.status.success(), "lingo {} failed ({}):\n{}", shown.join(" "), o.status, text(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The take directory printed by `serve`/`replay` on their `recorded ID DIR` line.
pub fn recorded_take(stdout: &str) -> PathBuf {
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("recorded "))
        .unwrap_or_else(|| panic!("no `recorded` line in:\n{stdout}"));
    let (_, dir) = line.split_once(' ').expect("recorded ID DIR");
    PathBuf::from(dir)
}

/// Every file under `root` as (relative path, bytes), sorted by path.
pub fn files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(root).unwrap().display().to_string();
                out.push((rel, std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// A JSON file's value.
pub fn json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Whether `python3 -c 'import MODULE'` works; otherwise the missing-data note (a failure
/// under CI) and `false`.
pub fn python_has(module: &str) -> bool {
    let probe = Command::new("python3").args(["-c", &format!("import {module}")]).output();
    if probe.is_ok_and(|o| o.status.success()) {
        return true;
    }
    lingo_testdata::missing(
        &format!("python3 with {module}"),
        &format!("python3 -m pip install {module}; .ci/run does"),
    );
    false
}
