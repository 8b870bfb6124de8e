//! Shared set-up of the OpenXR tests: finding the Khronos loader and our test runtime, and
//! pointing the loader at the runtime through `XR_RUNTIME_JSON`.

#![allow(unsafe_code, dead_code)]

use std::path::{Path, PathBuf};

/// The test runtime's shared library: `LINGO_XR_RUNTIME_LIB`, or the one cargo built beside
/// this test binary (the crate is a dev-dependency, so `target/<profile>/deps/` has it).
pub fn runtime_lib() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("LINGO_XR_RUNTIME_LIB") {
        return Some(PathBuf::from(p));
    }
    let exe = std::env::current_exe().ok()?;
    let deps = exe.parent()?;
    [
        deps.join(lingo_xr_runtime::LIBRARY_FILE_NAME),
        deps.parent()?.join(lingo_xr_runtime::LIBRARY_FILE_NAME),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Whether the dynamic linker can find `libopenxr_loader.so.1`.
pub fn loader_present() -> bool {
    let listed = std::process::Command::new("ldconfig")
        .arg("-p")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("libopenxr_loader.so.1"))
        .unwrap_or(false);
    listed
        || ["/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/usr/local/lib"]
            .iter()
            .any(|d| Path::new(d).join("libopenxr_loader.so.1").is_file())
}

/// The runtime library and a temp dir, or `None` after the missing-data note saying why the
/// test is skipped (`lingo_testdata::missing`: a failure under CI).
pub fn prerequisites(test: &str) -> Option<(PathBuf, tempfile::TempDir)> {
    if !loader_present() {
        lingo_testdata::missing(
            &format!("libopenxr_loader.so.1 (for {test})"),
            "apt-get install libopenxr-loader1",
        );
        return None;
    }
    let how = "cargo build --release -p lingo-xr-runtime, or point LINGO_XR_RUNTIME_LIB at it";
    let lib = match runtime_lib() {
        Some(lib) => lingo_testdata::existing(lib, how)?,
        None => {
            let what = format!("{} beside the test binary", lingo_xr_runtime::LIBRARY_FILE_NAME);
            lingo_testdata::missing(&format!("{what} (for {test})"), how);
            return None;
        }
    };
    let dir = tempfile::tempdir().expect("temp dir");
    Some((lib, dir))
}

/// Writes the runtime manifest for `lib` into `dir` and returns its path.
pub fn write_manifest(dir: &Path, lib: &Path) -> PathBuf {
    let manifest = dir.join("lingo_xr_runtime.json");
    let lib = lib.canonicalize().expect("runtime library path");
    lingo_xr_runtime::write_manifest(&manifest, &lib).expect("write runtime manifest");
    manifest
}

/// Sets an environment variable for the loader and the runtime, which read it in-process.
pub fn set_env(key: &str, value: impl AsRef<std::ffi::OsStr>) {
    // SAFETY: each OpenXR test binary has a single #[test] that sets its variables before it
    // starts any thread that reads the environment (the source thread and the loader).
    unsafe { std::env::set_var(key, value) };
}

/// Removes an environment variable (see [`set_env`]).
pub fn remove_env(key: &str) {
    // SAFETY: as in `set_env`.
    unsafe { std::env::remove_var(key) };
}

/// Mesa's lavapipe ICD manifest (Debian `mesa-vulkan-drivers`).
pub const LAVAPIPE_ICD: &str = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json";

/// Points the Vulkan loader at lavapipe alone, or returns `false` after the missing-data note
/// (a failure under CI) when lavapipe or the Vulkan loader is absent.
pub fn use_lavapipe(test: &str) -> bool {
    let how = "apt-get install mesa-vulkan-drivers libvulkan1";
    let loader = ["/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib"]
        .iter()
        .any(|d| Path::new(d).join("libvulkan.so.1").is_file());
    if !loader {
        lingo_testdata::missing(&format!("libvulkan.so.1 (for {test})"), how);
        return false;
    }
    if lingo_testdata::existing(LAVAPIPE_ICD, how).is_none() {
        return false;
    }
    // Both names: VK_DRIVER_FILES for newer loaders, VK_ICD_FILENAMES for bookworm's 1.3.239.
    set_env("VK_DRIVER_FILES", LAVAPIPE_ICD);
    set_env("VK_ICD_FILENAMES", LAVAPIPE_ICD);
    true
}

/// The scripted controllers both OpenXR source tests serve: rows every [`GRIP_STEP_S`], the
/// left one on but untracked (flags 0) over [`LEFT_UNTRACKED`], the right one switched off
/// (its action inactive) over [`RIGHT_OFF`].
pub const GRIP_STEP_S: f64 = 0.02;
/// Rows of the left controller's untracked period (0.4 .. 0.7 s).
pub const LEFT_UNTRACKED: std::ops::Range<usize> = 20..35;
/// Rows of the right controller's switched-off period (1.0 .. 1.3 s).
pub const RIGHT_OFF: std::ops::Range<usize> = 50..65;

/// One scripted controller row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripRow {
    pub position: [f32; 3],
    pub q: [f32; 4],
    pub flags: u64,
    pub active: bool,
}

/// Row `i` of hand `hand` (0 left, 1 right): each hand its own path, distinct from the head's.
pub fn grip_row(hand: usize, i: usize) -> GripRow {
    let t = i as f64 * GRIP_STEP_S;
    let side = if hand == 0 { -1.0 } else { 1.0 };
    let a = (1.1 * t + 0.3 * hand as f64) as f32;
    GripRow {
        position: [
            (side * 0.25 + 0.05 * (2.3 * t).sin()) as f32,
            1.05 + 0.003 * i as f32,
            -0.3 - 0.1 * (1.7 * t).cos() as f32,
        ],
        q: [(a / 2.0).sin(), 0.0, 0.0, (a / 2.0).cos()],
        flags: if hand == 0 && LEFT_UNTRACKED.contains(&i) { 0 } else { 0xF },
        active: !(hand == 1 && RIGHT_OFF.contains(&i)),
    }
}

/// The script's `controllers` object for `rows` rows.
pub fn controllers_json(rows: usize) -> serde_json::Value {
    let hand = |h: usize| -> Vec<serde_json::Value> {
        (0..rows)
            .map(|i| {
                let r = grip_row(h, i);
                serde_json::json!({ "t_s": i as f64 * GRIP_STEP_S, "position": r.position,
                    "orientation_xyzw": r.q, "flags": r.flags, "active": r.active })
            })
            .collect()
    };
    serde_json::json!({ "left": hand(0), "right": hand(1) })
}

/// What a sample at script time `t_ns` must carry for `hand`: the row's pose and flags, or
/// absent where it is untracked or off; `None` within `slack_ns` of a switch on or off (the
/// runtime decides "on" at the sync, which may precede the located time by a frame or two).
pub fn expected_grip(
    hand: usize,
    t_ns: i64,
    slack_ns: i64,
) -> Option<Option<lingo_schemas::ControllerPose>> {
    let row_at = |t: i64| {
        let i = (0..).take_while(|i| (*i as f64 * GRIP_STEP_S * 1e9).round() as i64 <= t).last();
        grip_row(hand, i.unwrap_or(0))
    };
    let r = row_at(t_ns);
    if row_at(t_ns - slack_ns).active != r.active || row_at(t_ns + slack_ns).active != r.active {
        return None;
    }
    Some((r.active && r.flags != 0).then_some(lingo_schemas::ControllerPose {
        position: r.position,
        orientation_xyzw: r.q,
        flags: lingo_schemas::LocationFlags::from_bits(r.flags),
    }))
}

/// What one connection showed of the controllers.
#[derive(Debug, Default)]
pub struct GripSummary {
    /// Samples compared with the script (after focus, away from switch-over slack).
    pub checked: usize,
    /// Of those, samples with the hand absent, per hand.
    pub absent: [usize; 2],
    /// Changes of each hand's state along the samples, and the notes that recorded one.
    pub changes: [usize; 2],
    pub change_notes: [usize; 2],
}

/// Checks one connection's items (from its source-up to the next): after the session's
/// FOCUSED note every sample's grips equal the script at its `XrTime`, and each change of a
/// hand's state (absent, or present with its flags) has a note `"<name>: <side> controller:
/// tracking ..."` before the sample that shows it.
pub fn check_grips(
    items: &[lingo_capture::source::runner::SourceOutput],
    name: &str,
    base_ns: i64,
    slack_ns: i64,
) -> GripSummary {
    use lingo_capture::source::runner::SourceOutput;
    use lingo_schemas::EventKind;
    let mut sum = GripSummary::default();
    let mut focused = false;
    let mut last: [Option<Option<u64>>; 2] = [None, None];
    let mut pending = [0usize; 2];
    for item in items {
        match item {
            SourceOutput::Status(EventKind::Note { text }) => {
                focused |= text == &format!("{name}: openxr session FOCUSED");
                for (h, side) in ["left", "right"].iter().enumerate() {
                    if text.starts_with(&format!("{name}: {side} controller: tracking ")) {
                        pending[h] += 1;
                        sum.change_notes[h] += 1;
                    }
                }
            }
            SourceOutput::Headset(s) => {
                for (h, grip) in [s.left_grip, s.right_grip].iter().enumerate() {
                    let state = grip.map(|g| g.flags.bits());
                    if last[h].is_some_and(|l| l != state) {
                        sum.changes[h] += 1;
                        assert!(pending[h] > 0, "hand {h} changed with no note before {s:?}");
                        pending[h] -= 1;
                    }
                    last[h] = Some(state);
                }
                if !focused {
                    continue;
                }
                let t = s.xr_time_ns - base_ns;
                let want = [expected_grip(0, t, slack_ns), expected_grip(1, t, slack_ns)];
                if let [Some(l), Some(r)] = want {
                    assert_eq!(
                        (s.left_grip, s.right_grip),
                        (l, r),
                        "grips at XrTime {}",
                        s.xr_time_ns
                    );
                    sum.checked += 1;
                    sum.absent[0] += usize::from(l.is_none());
                    sum.absent[1] += usize::from(r.is_none());
                }
            }
            _ => {}
        }
    }
    assert_eq!(sum.changes, sum.change_notes, "one note per controller change: {sum:?}");
    sum
}
