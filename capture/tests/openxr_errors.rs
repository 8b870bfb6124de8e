//! What a user sees when OpenXR is not usable: no runtime behind the loader (a message that
//! says how to point the loader at one), and a runtime without `XR_MND_headless` (a message
//! that explains why there is no fallback session).

#![cfg(feature = "openxr")]

mod openxr_common;

use lingo_capture::clock::HostClock;
use lingo_capture::openxr::{OpenXrConfig, OpenXrHeadset};
use lingo_capture::source::{HeadsetSource, SourceError};

#[test]
fn missing_runtime_and_missing_headless_give_helpful_errors() {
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

    // A runtime without XR_MND_headless: refused for good, with the reason.
    openxr_common::set_env("XR_RUNTIME_JSON", openxr_common::write_manifest(dir.path(), &lib));
    openxr_common::set_env("LINGO_XR_NO_HEADLESS", "1");
    let mut source = OpenXrHeadset::new(OpenXrConfig::default());
    match source.connect(&clock) {
        Err(SourceError::BadInput { message, .. }) => {
            assert!(
                message.contains("XR_MND_headless") && message.contains("graphics"),
                "{message}"
            );
        }
        other => panic!("expected a headless error, got {other:?}"),
    }
}
