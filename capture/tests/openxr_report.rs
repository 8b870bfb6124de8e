//! What `lingo capture serve --headset openxr` prints when the source connects: the runtime's
//! name and version, its extensions and the path taken. The test runs itself as a child
//! process (so the report goes to a real stderr) against our test runtime three times:
//! headless offered, headless hidden (Vulkan on lavapipe), and Vulkan forced.

#![cfg(feature = "openxr")]

mod openxr_common;

use std::process::Command;

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset};
use lingo_capture::source::HeadsetSource;

const TEST: &str = "report_names_runtime_extensions_and_path";
const CHILD: &str = "LINGO_XR_REPORT_CHILD";

/// The child's side: connect once (the source prints its report) and exit.
fn child() {
    let mut source =
        OpenXrHeadset::new(OpenXrConfig { name: "hmd".into(), ..OpenXrConfig::default() });
    source.connect(&HostClock::new()).expect("connect to the test runtime");
}

/// Runs the child with `env` and returns its stderr lines that start with "hmd: openxr".
fn report(env: &[(&str, &str)]) -> Vec<String> {
    let exe = std::env::current_exe().expect("test binary");
    let mut cmd = Command::new(exe);
    cmd.args(["--exact", TEST, "--nocapture", "--test-threads=1"]).env(CHILD, "1");
    for var in ["LINGO_XR_NO_HEADLESS", "LINGO_XR_NO_VULKAN", "LINGO_OPENXR_PATH"] {
        cmd.env_remove(var);
    }
    cmd.envs(env.iter().copied());
    let out = cmd.output().expect("run the child");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "child failed with {env:?}: {stderr}");
    stderr.lines().filter(|l| l.starts_with("hmd: openxr")).map(str::to_owned).collect()
}

#[test]
fn report_names_runtime_extensions_and_path() {
    if std::env::var_os(CHILD).is_some() {
        return child();
    }
    let Some((lib, dir)) = openxr_common::prerequisites("openxr_report") else { return };
    if !openxr_common::use_lavapipe("openxr_report") {
        return;
    }
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::remove_env("LINGO_XR_SCRIPT");
    let runtime = "hmd: openxr runtime: lingo scripted test runtime 0.1.0".to_string();
    let ts = format!(
        "XR_KHR_convert_timespec_time v{}",
        openxr::sys::KHR_convert_timespec_time_SPEC_VERSION
    );
    let headless = format!("XR_MND_headless v{}", openxr::sys::MND_headless_SPEC_VERSION);
    let vulkan = format!("XR_KHR_vulkan_enable2 v{}", openxr::sys::KHR_vulkan_enable2_SPEC_VERSION);

    // Headless offered: the headless path, all three extensions listed (the loader may add its
    // own, such as XR_EXT_debug_utils, after ours).
    let lines = report(&[]);
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert_eq!(lines[0], runtime);
    assert!(
        lines[1].starts_with(&format!("hmd: openxr extensions: {ts}, {headless}, {vulkan}")),
        "{lines:?}"
    );
    assert_eq!(
        lines[2],
        "hmd: openxr path: headless (XR_MND_headless; no graphics, no frame loop)"
    );

    // Headless hidden: the Vulkan path on lavapipe, saying why.
    let lines = report(&[("LINGO_XR_NO_HEADLESS", "1")]);
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert_eq!(lines[0], runtime);
    assert!(lines[1].starts_with(&format!("hmd: openxr extensions: {ts}, {vulkan}")), "{lines:?}");
    assert!(!lines[1].contains("XR_MND_headless"), "{lines:?}");
    assert!(
        lines[2].starts_with("hmd: openxr path: vulkan (XR_KHR_vulkan_enable2 on llvmpipe"),
        "{lines:?}"
    );
    assert!(lines[2].ends_with("no window; the runtime has no XR_MND_headless)"), "{lines:?}");

    // Vulkan forced where headless is offered.
    let lines = report(&[("LINGO_OPENXR_PATH", "vulkan")]);
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert!(lines[2].ends_with("no window; asked for by LINGO_OPENXR_PATH=vulkan)"), "{lines:?}");
}
