//! What a user sees when OpenXR is not usable: no runtime behind the loader (a message that
//! says how to point the loader at one), a runtime with neither `XR_MND_headless` nor
//! `XR_KHR_vulkan_enable2` (a message that explains why no session is possible), and a path
//! forced with `LINGO_OPENXR_PATH` that the runtime does not offer.

#![cfg(feature = "openxr")]

mod openxr_common;

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset, XrPath};
use lingo_capture::source::{HeadsetSource, SourceError};

#[test]
fn missing_runtime_and_missing_session_kinds_give_helpful_errors() {
    let Some((lib, dir)) = openxr_common::prerequisites("openxr_errors") else { return };
    let clock = HostClock::new();

    // No runtime: the manifest the loader is told to use does not exist.
    openxr_common::set_env("XR_RUNTIME_JSON", dir.path().join("no-such-runtime.json"));
    let mut source = OpenXrHeadset::new(OpenXrConfig::default());
    match source.connect(&clock) {
        Err(SourceError::Disconnected { reason, .. }) => {
            assert!(
                reason.contains("XR_RUNTIME_JSON") && reason.contains("lingo-xr-runtime"),
                "the message should say how to get a runtime: {reason}"
            );
        }
        other => panic!("expected a retryable no-runtime error, got {other:?}"),
    }

    // A runtime with neither session kind: refused for good, with the reason.
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::set_env("LINGO_XR_NO_HEADLESS", "1");
    openxr_common::set_env("LINGO_XR_NO_VULKAN", "1");
    let cfg = OpenXrConfig { path: XrPath::Auto, ..OpenXrConfig::default() };
    match OpenXrHeadset::new(cfg).connect(&clock) {
        Err(SourceError::BadInput { message, .. }) => {
            assert!(
                message.contains("XR_MND_headless")
                    && message.contains("XR_KHR_vulkan_enable2")
                    && message.contains("no session"),
                "{message}"
            );
        }
        other => panic!("expected a no-session error, got {other:?}"),
    }

    // Headless offered, Vulkan hidden, but the Vulkan path forced: refused, naming the switch.
    openxr_common::remove_env("LINGO_XR_NO_HEADLESS");
    let cfg = OpenXrConfig { path: XrPath::Vulkan, ..OpenXrConfig::default() };
    match OpenXrHeadset::new(cfg).connect(&clock) {
        Err(SourceError::BadInput { message, .. }) => {
            assert!(
                message.contains("LINGO_OPENXR_PATH=vulkan")
                    && message.contains("XR_KHR_vulkan_enable2"),
                "{message}"
            );
        }
        other => panic!("expected a forced-path error, got {other:?}"),
    }
}
