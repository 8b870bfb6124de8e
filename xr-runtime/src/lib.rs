//! A scripted OpenXR runtime for tests: a shared library that the real Khronos loader loads
//! through `XR_RUNTIME_JSON`, serving VIEW poses from a script (`LINGO_XR_SCRIPT`: a file path
//! or inline JSON, see [`script`]) in a headless session, with scripted tracking loss (flags)
//! and runtime loss (`XrEventDataInstanceLossPending`, then `XR_ERROR_INSTANCE_LOST`).
//!
//! It implements what `XR_MND_headless`, the STAGE/LOCAL/VIEW reference spaces,
//! `xrLocateSpace`, `XR_KHR_convert_timespec_time`, the instance/system/session lifecycle and
//! `xrPollEvent` need, the input system for controllers (action sets, pose actions, suggested
//! bindings, `xrSyncActions` and action spaces located from the script's `controllers`, see
//! [`actions`]), and a Vulkan-bound session (`XR_KHR_vulkan_enable2`, see [`vulkan`])
//! with its frame loop ([`frames`]); every other function is `XR_ERROR_FUNCTION_UNSUPPORTED`.
//! Set `LINGO_XR_NO_HEADLESS=1` to hide `XR_MND_headless` (so an application must take the
//! Vulkan path), `LINGO_XR_NO_VULKAN=1` to hide `XR_KHR_vulkan_enable2`, and
//! `LINGO_XR_DISPLAY_HZ` for the display rate of the frame loop (90 by default).
//! `LINGO_XR_TRACE=1` prints every `xrGetInstanceProcAddr` lookup and its answer to stderr.
//!
//! Build: `cargo build --release -p lingo-xr-runtime` gives
//! `target/release/liblingo_xr_runtime.so`; [`write_manifest`] writes the runtime manifest that
//! names it, and `xr-runtime/lingo_xr_runtime.json` is one for the default target directory.

pub mod actions;
pub mod ffi;
pub mod frames;
pub mod pose;
pub mod script;
pub mod vulkan;

use std::path::Path;

/// File name of the built runtime library on Linux.
pub const LIBRARY_FILE_NAME: &str = "liblingo_xr_runtime.so";

/// The runtime manifest (loader JSON, file format 1.0.0) naming `library_path`, which the
/// loader resolves relative to the manifest's folder when it is relative.
pub fn manifest_json(library_path: &str) -> String {
    let manifest = serde_json::json!({
        "file_format_version": "1.0.0",
        "runtime": {
            "name": "lingo scripted test runtime",
            "library_path": library_path,
        }
    });
    format!("{manifest:#}\n")
}

/// Writes a runtime manifest at `manifest` that names `library` (absolute or relative to the
/// manifest's folder); point `XR_RUNTIME_JSON` at it.
pub fn write_manifest(manifest: &Path, library: &Path) -> std::io::Result<()> {
    std::fs::write(manifest, manifest_json(&library.to_string_lossy()))
}
