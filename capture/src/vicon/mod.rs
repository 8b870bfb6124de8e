//! The VICON DataStream bridge (cargo feature `vicon`): bindgen FFI over the SDK's C API
//! ([`ffi`]), a safe client ([`client`]) and the [`crate::source::MarkerSource`] that the
//! daemon runs as `--markers vicon:HOST[:PORT][?mode=pull]` ([`source`]).

pub mod client;
pub mod ffi;
pub mod source;

pub use client::{Client, ResultCode, StreamMode, ViconError};
pub use source::{ViconConfig, ViconMarkerSource};
