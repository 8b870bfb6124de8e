//! Issue 18 item 4 through the binary, as a lab would use it: the fixture take's markers with
//! a third of them renamed (M01, M02, …) are written as a CSM file, imported with `lingo
//! capture import`, placed with `lingo layout fit`, and the layout it writes is read by
//! `lingo postprocess --layout FILE`. A take whose names no layout knows is refused, naming
//! the take and the layouts tried.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::{Path, PathBuf};

use common::{fixture_take, lingo, lingo_ok, text};
use lingo_postprocess::takes::RawTake;

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Writes the fixture take's markers as a CSM file (VICON millimetres, `DROPOUT` where
/// occluded) with every third marker renamed `Mnn`; returns the names written.
fn write_renamed_csm(path: &Path) -> Vec<String> {
    let take = RawTake::read(&fixture_take()).unwrap();
    let original: Vec<String> =
        take.frames[0].subjects[0].markers.iter().map(|m| m.name.clone()).collect();
    let names: Vec<String> = original
        .iter()
        .enumerate()
        .map(|(i, n)| if i % 3 == 1 { format!("M{:02}", i / 3 + 1) } else { n.clone() })
        .collect();
    let mut csm =
        format!("$Rate {}\n$Order\n{}\n$Points\n", take.frames[0].frame_rate_hz, names.join(" "));
    for (k, f) in take.frames.iter().enumerate() {
        csm.push_str(&(k + 1).to_string());
        for n in &original {
            match f.subjects[0].markers.iter().find(|m| &m.name == n) {
                Some(m) if !m.occluded => {
                    csm.push_str(&format!(" {:.3} {:.3} {:.3}", m.xyz[0], m.xyz[1], m.xyz[2]));
                }
                _ => csm.push_str(" DROPOUT"),
            }
        }
        csm.push('\n');
    }
    std::fs::write(path, csm).unwrap();
    names
}

/// The one take folder under `takes`.
fn only_take(takes: &Path) -> PathBuf {
    let dirs: Vec<PathBuf> = std::fs::read_dir(takes)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("take.json").is_file())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].clone()
}

#[test]
fn a_renamed_marker_set_is_imported_placed_and_post_processed() {
    let root = tempfile::tempdir().unwrap();
    let csm = root.path().join("renamed.csm");
    let names = write_renamed_csm(&csm);
    let takes = root.path().join("takes");
    lingo_ok(&["capture", "import", &s(&csm), "--out", &s(&takes)]);
    let take = only_take(&takes);
    let layout = root.path().join("my-set.json");
    let out = lingo_ok(&["layout", "fit", &s(&take), "--out", &s(&layout)]);
    // the table: one row per marker with its role, then the summary
    let placed = names.iter().filter(|n| n.starts_with('M')).count();
    for n in &names {
        let role = if n.starts_with('M') { "placed" } else { "anchor" };
        assert!(
            out.lines().any(|l| l.split_whitespace().take(2).eq([n.as_str(), role])),
            "no `{n} {role}` row in:\n{out}"
        );
    }
    assert!(out.contains(&format!("{} anchors, {placed} placed", names.len() - placed)), "{out}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&layout).unwrap()).unwrap();
    let markers = json["markers"].as_array().unwrap();
    assert_eq!(markers.len(), names.len());
    let m01 = markers.iter().find(|m| m["name"] == "M01").expect("M01 in the layout");
    assert!(m01["joint"].is_string() && m01["at"].is_array(), "{m01}");
    let store = root.path().join("store");
    let pp = lingo_ok(&[
        "postprocess",
        "--takes",
        &s(&takes),
        "--out",
        &s(&store),
        "--layout",
        &s(&layout),
    ]);
    assert!(pp.contains("1 processed, 0 skipped, 0 failed"), "{pp}");
}

#[test]
fn a_take_whose_names_no_layout_knows_is_refused_naming_it() {
    let root = tempfile::tempdir().unwrap();
    let out = lingo(&[
        "layout",
        "fit",
        &s(&fixture_take()),
        "--start",
        "qualisys-sports",
        "--out",
        &s(&root.path().join("q.json")),
    ]);
    assert!(!out.status.success());
    let msg = text(&out);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture_take().join("take.json")).unwrap())
            .unwrap();
    let id = manifest["take_id"].as_str().unwrap();
    assert!(msg.contains(&format!("take {id}")) && msg.contains("qualisys-sports: 0"), "{msg}");
    assert!(!root.path().join("q.json").exists(), "no layout written on failure");
}
