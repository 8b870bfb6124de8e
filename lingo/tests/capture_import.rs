//! `lingo capture import` of C3D files (written by scripts/c3d-fixtures.py from the C3D
//! specification) and of the CSM capture, then `lingo capture validate`: the take stands upright
//! in millimetres whatever the file's units and vertical axis, `--up` overrides the file's
//! axis, the manifest records the file's frame, the scene and the layout, file events become
//! notes, and a take with no visible marker fails validation.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lingo_capture::take::TakeReader;
use lingo_schemas::EventKind;

fn lingo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lingo"))
}

/// Our own writer's C3D fixtures in a temp dir, or `None` (skipped) without python3.
fn fixtures() -> Option<tempfile::TempDir> {
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/c3d-fixtures.py");
    let Ok(out) =
        Command::new("python3").arg(script).arg("--no-reference").arg(dir.path()).output()
    else {
        lingo_testdata::missing("python3", "install python3");
        return None;
    };
    assert!(out.status.success(), "c3d-fixtures.py: {}", String::from_utf8_lossy(&out.stderr));
    Some(dir)
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// Runs `lingo capture import FILE --out TAKES ARGS` and returns the take directory.
fn import(file: &Path, takes: &Path, args: &[&str]) -> PathBuf {
    let out = lingo()
        .args(["capture", "import"])
        .arg(file)
        .arg("--out")
        .arg(takes)
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "import failed: {}", text(&out));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let line = stdout.lines().find_map(|l| l.strip_prefix("take ")).expect("no take line");
    PathBuf::from(line)
}

fn validate(take: &Path) -> Output {
    lingo().args(["capture", "validate"]).arg(take).output().unwrap()
}

/// The script's `motion()`, millimetres.
fn motion_mm(f: usize, p: usize) -> [f64; 3] {
    let (f, p) = (f as f64, p as f64);
    [100.0 * p + 1.5 * f + 0.25, -20.0 * p + 3.0 * f.sin(), 900.0 + 7.0 * p - 2.0 * f]
}

/// Every marker of the take against the motion mapped by `map`.
fn assert_markers(take: &Path, map: impl Fn([f64; 3]) -> [f64; 3]) {
    let frames = TakeReader::open(take).unwrap().vicon_frames().unwrap();
    assert_eq!(frames.len(), 4);
    for (f, frame) in frames.iter().enumerate() {
        assert_eq!(frame.frame_number, f as u32 + 1);
        for (p, m) in frame.subjects[0].markers.iter().enumerate() {
            let want = map(motion_mm(f, p));
            assert!(!m.occluded);
            for a in 0..3 {
                assert!(
                    (m.xyz[a] - want[a]).abs() < 1e-3,
                    "frame {f} marker {p}: {:?} vs {want:?}",
                    m.xyz
                );
            }
        }
    }
}

#[test]
fn a_y_up_metre_file_is_imported_upright_in_millimetres_and_validates() {
    let Some(dir) = fixtures() else { return };
    let takes = dir.path().join("takes");
    let file = dir.path().join("metres_y_up.c3d");
    let take = import(&file, &takes, &["--scene", "living_room", "--layout", "builtin"]);
    let out = validate(&take);
    assert!(out.status.success(), "validate: {}", text(&out));
    assert!(text(&out).contains("ok"));
    assert_markers(&take, |[x, y, z]| [x, -z, y]);

    let m = TakeReader::open(&take).unwrap().manifest().clone();
    assert_eq!(m.scene_id, "living_room");
    assert_eq!(m.marker_layout, lingo_body::markers::MarkerLayout::builtin().name);
    assert_eq!((m.sources[0].frame.as_str(), m.sources[0].units.as_str()), ("vicon_z_up_mm", "mm"));
    assert!(m.sources[1].frame.starts_with("c3d_+y_up_m "), "{:?}", m.sources[1]);
    assert!(m.sources[1].frame.contains("POINT:Y_SCREEN"), "{:?}", m.sources[1]);
    assert_eq!(m.sources[1].units, "m");
    assert!(m.stop_unix_ns.is_some());

    // --up z takes the file's Z as vertical, whatever Y_SCREEN says: only the units change.
    let take = import(&file, &takes, &["--up", "z"]);
    assert_markers(&take, |p| p);
    let m = TakeReader::open(&take).unwrap().manifest().clone();
    assert!(m.sources[1].frame.starts_with("c3d_+z_up_m "), "{:?}", m.sources[1]);
    assert!(m.sources[1].frame.contains("--up"), "{:?}", m.sources[1]);
    assert_eq!(m.scene_id, "none");
}

#[test]
fn file_events_become_notes_at_their_times() {
    let Some(dir) = fixtures() else { return };
    let takes = dir.path().join("takes");
    let take = import(&dir.path().join("analog_events.c3d"), &takes, &[]);
    assert!(validate(&take).status.success());
    let reader = TakeReader::open(&take).unwrap();
    let frames = reader.vicon_frames().unwrap();
    assert_eq!(frames.first().unwrap().frame_number, 21);
    assert!(frames[5].subjects[0].markers[1].occluded);
    let notes: Vec<(i64, String)> = reader
        .events()
        .unwrap()
        .into_iter()
        .filter_map(|e| match e.kind {
            EventKind::Note { text } => Some((e.host_ns, text)),
            _ => None,
        })
        .collect();
    assert_eq!(notes.len(), 2, "{notes:?}");
    assert!(notes[0].1.contains("Left Foot Strike"), "{notes:?}");
    // 0.25 s is frame 26 at 100 Hz (frame 1 at 0 s): row 5 of a take starting at frame 21.
    assert_eq!(notes[0].0, frames[5].host_receive_ns, "{notes:?}");
    assert!(notes[1].1.contains("Right Foot Off"), "{notes:?}");
}

#[test]
fn a_take_with_no_visible_marker_fails_validation() {
    let Some(dir) = fixtures() else { return };
    let take = import(&dir.path().join("all_occluded.c3d"), &dir.path().join("takes"), &[]);
    let out = validate(&take);
    assert!(!out.status.success(), "validate passed a blind take: {}", text(&out));
    assert!(text(&out).contains("no visible marker"), "{}", text(&out));
}

#[test]
fn bad_arguments_are_refused_with_a_message() {
    let Some(dir) = fixtures() else { return };
    let file = dir.path().join("intel_float.c3d");
    let takes = dir.path().join("takes");
    for (args, needle) in [
        (vec!["--up", "x"], "--up x"),
        (vec!["--layout", "no-such-layout"], "--layout no-such-layout"),
    ] {
        let out = lingo()
            .args(["capture", "import"])
            .arg(&file)
            .arg("--out")
            .arg(&takes)
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(text(&out).contains(needle), "{}", text(&out));
    }
    let bad = dir.path().join("notes.txt");
    std::fs::write(&bad, "x").unwrap();
    let out =
        lingo().args(["capture", "import"]).arg(&bad).arg("--out").arg(&takes).output().unwrap();
    assert!(!out.status.success());
    assert!(text(&out).contains("notes.txt"), "{}", text(&out));
}

#[test]
fn the_csm_capture_imports_and_validates() {
    let Some(csm) = lingo_testdata::existing(
        "/usr/share/assimp/models/CSM/ThomasFechten.csm",
        lingo_testdata::ASSIMP_TESTMODELS,
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let take = import(&csm, dir.path(), &["--scene", "living_room"]);
    let out = validate(&take);
    assert!(out.status.success(), "validate: {}", text(&out));
    let m = TakeReader::open(&take).unwrap().manifest().clone();
    assert_eq!(m.sources[1].frame, "csm_+z_up_mm");
    let frames = TakeReader::open(&take).unwrap().vicon_frames().unwrap();
    let table = lingo_capture::source::csm::CsmFile::load(&csm).unwrap().table;
    assert_eq!(frames.len(), table.frames());
    assert_eq!(frames[0].subjects[0].markers.len(), table.marker_names.len());
}
