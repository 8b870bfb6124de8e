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
