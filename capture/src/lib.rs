//! The capture daemon: VICON and headset source adapters, time alignment, VR-to-VICON
//! calibration, the crash-safe take recorder and the control server for the consoles.
//!
//! Hardware bridges (VICON DataStream FFI, OpenXR) come in a later issue behind cargo features;
//! everything here runs on replayed, imported or synthetic sources behind the same traits.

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
