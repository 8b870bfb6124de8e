//! A VICON DataStream server emulator, written from the wire facts in the SDK's MIT source
//! (`ViconCGStream`, `ViconCGStreamClient`): the real DataStream SDK connects to it, in
//! ServerPush and ClientPull modes (a pull is answered with the newest frame, as a real
//! server does), and receives stream, subject and frame info, labeled and unlabeled
//! reconstructions, global segments, contents, latency info and (when configured) timecode.
//!
//! Frames come from any [`crate::source::MarkerSource`] (a take, a CSM or C3D file, the
//! synthetic source), paced at the stream rate, with injected occlusions, drops, latency,
//! receive jitter and a disconnect ([`faults`]). SDK frame numbers count from 1 at the first frame served,
//! whatever the file's own numbering; a looping file keeps counting. `lingo vicon-emu` runs it.

pub mod faults;
pub mod objects;
pub mod server;
pub mod timecode;
pub mod wire;

pub use faults::{Faults, FrameRange, Occlusion};
pub use server::{Emulator, EmulatorConfig, EmulatorError, EmulatorStats};
pub use timecode::TimecodeConfig;
