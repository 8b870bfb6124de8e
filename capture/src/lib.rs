//! The capture daemon: VICON and headset source adapters, time alignment, VR-to-VICON
//! calibration, the crash-safe take recorder and the control server for the consoles.
//!
//! The hardware bridges (VICON DataStream through the SDK's C API, OpenXR through the Khronos
//! loader) are behind the `vicon` and `openxr` cargo features; everything else runs on
//! replayed, imported, emulated or simulated sources behind the same traits.

pub mod align;
pub mod c3d;
pub mod calibrate;
pub mod clock;
pub mod control;
pub mod daemon;
pub mod emulator;
pub mod frame_clock;
pub mod hub;
pub mod import;
pub mod live;
#[cfg(feature = "openxr")]
pub mod openxr;
pub mod recorder;
pub mod repair;
pub mod replay_events;
pub mod session;
pub mod sim;
pub mod source;
pub mod take;
pub mod validate;
#[cfg(feature = "vicon")]
pub mod vicon;
