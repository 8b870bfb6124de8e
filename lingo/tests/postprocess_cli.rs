//! `lingo demo` records a simulated session and post-processes it into a store; a rerun of
//! `lingo postprocess` on the same takes is a no-op; a corrupted take beside it is reported
//! (exit status 1) while the good one stays; pyarrow and DuckDB read the store as documented
//! (`scripts/check-store.py`, skipped with a note when Python lacks them; fails under CI).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;
use std::process::Command;

fn lingo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lingo")).args(args).output().unwrap()
}

fn text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn demo_store_rerun_noop_corrupt_take_and_real_clients() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = lingo(&["demo", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("[postprocess] 1 takes") && t.contains("1 processed"), "{t}");
    assert!(t.contains("[store]"), "{t}");
    let store = out.join("store");
    let takes = out.join("takes");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(store.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["stats"]["takes"], 1);
    let frames = manifest["takes"][0]["frames"].as_u64().unwrap();
    assert_eq!(frames, 300, "10 s at 30 fps");

    // rerun: nothing to do
    let args =
        ["postprocess", "--takes", takes.to_str().unwrap(), "--out", store.to_str().unwrap()];
    let before = std::fs::read(store.join("manifest.json")).unwrap();
    let o = lingo(&args);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("0 processed, 1 skipped, 0 failed"), "{}", text(&o));
    assert_eq!(std::fs::read(store.join("manifest.json")).unwrap(), before);

    // a corrupted copy of the take beside it: reported, exit status 1, the good take kept
    let good = std::fs::read_dir(&takes)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("take.json").is_file())
        .unwrap();
    let broken = takes.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for f in ["take.json", "markers-000.arrows", "events-000.arrows"] {
        std::fs::copy(good.join(f), broken.join(f)).unwrap();
    }
    // a copy under its own take id (two folders with one id are refused as a collision, see
    // postprocess/tests/pipeline.rs)
    let manifest_path = broken.join("take.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest_path).unwrap()).unwrap();
    m["take_id"] = "broken-copy".into();
    std::fs::write(&manifest_path, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let seg = broken.join("markers-000.arrows");
    let len = std::fs::metadata(&seg).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&seg).unwrap().set_len(len / 3).unwrap();
    let o = lingo(&args);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("broken") && t.contains("FAILED") && t.contains("markers-000.arrows"),
        "{t}"
    );
    assert!(t.contains("0 processed, 1 skipped, 1 failed"), "{t}");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(store.join("_reports").join("last-run.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["failed"], 1);
    check_with_python(&store);
}

fn check_with_python(store: &Path) {
    let probe = Command::new("python3").args(["-c", "import pyarrow, duckdb"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        lingo_testdata::missing(
            "python3 with pyarrow and duckdb (for scripts/check-store.py)",
            "python3 -m pip install pyarrow duckdb",
        );
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check-store.py");
    let o = Command::new("python3").arg(script).arg(store).output().unwrap();
    assert!(o.status.success(), "check-store.py: {}", text(&o));
    println!("{}", text(&o));
}
