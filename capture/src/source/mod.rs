//! Sources of capture data behind two traits, so that the daemon runs the same on a real VICON
//! system, a replayed take, a C3D/CSM file, the simulated actor or a synthetic test stream.
//!
//! A source is a blocking, pull-style object: [`MarkerSource::next_frame`] blocks until the
//! next frame is there (a VICON `GetFrame`, a paced replay, a synthetic tick). Each source runs
//! on a dedicated thread in the runner ([`runner`]), which stamps nothing itself but handles
//! connect, reconnect with backoff, status events (up, down, gap, late) and the hand-off to the
//! daemon through a non-blocking fan-out, so that a slow consumer never stalls a source.

pub mod c3d;
pub mod csm;
pub mod playback;
pub mod replay;
pub mod runner;
pub mod synthetic;

use lingo_schemas::{EventKind, HeadsetSample, SourceInfo, ViconFrame};

use crate::clock::HostClock;

/// Why a source failed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The connection to the device or server is lost or was refused; the runner reconnects.
    #[error("source '{source_name}' disconnected: {reason}")]
    Disconnected {
        /// Source name.
        source_name: String,
        /// What happened.
        reason: String,
    },
    /// The input is malformed (file, frame or field named in the message); not retried.
    #[error("source '{source_name}': {message}")]
    BadInput {
        /// Source name.
        source_name: String,
        /// What is wrong, naming the file, line, frame or field.
        message: String,
    },
    /// An I/O error on a file source.
    #[error("source '{source_name}': reading {path}: {err}")]
    Io {
        /// Source name.
        source_name: String,
        /// The file.
        path: String,
        /// The error.
        err: std::io::Error,
    },
}

/// A VICON-like marker source: labeled and unlabeled markers and segments per frame.
pub trait MarkerSource: Send {
    /// What this source is, for the manifest and events.
    fn info(&self) -> SourceInfo;
    /// Connects (or reconnects after a [`SourceError::Disconnected`]).
    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError>;
    /// Blocks until the next frame and returns it with `host_receive_ns` (and, where the
    /// source knows its latency, `est_capture_ns`) stamped on `clock`; `Ok(None)` at the end
    /// of a finite stream (file, replay).
    fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError>;
    /// Status events the source noticed since the last call (a VICON frame-number reset);
    /// the runner records them after each connect and each frame. Sources with nothing to say
    /// keep the default, which returns none.
    fn take_events(&mut self) -> Vec<EventKind> {
        Vec::new()
    }
}

/// A headset pose source (OpenXR VIEW in stage space, or a replay/synthetic stand-in).
pub trait HeadsetSource: Send {
    /// What this source is, for the manifest and events.
    fn info(&self) -> SourceInfo;
    /// Connects (or reconnects after a [`SourceError::Disconnected`]).
    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError>;
    /// Blocks until the next sample, stamped on `clock`; `Ok(None)` at the end of the stream.
    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError>;
    /// Status events the source noticed since the last call (tracking-flag changes, runtime
    /// session states); the runner records them after each connect and each sample. Sources
    /// with nothing to say keep the default, which returns none.
    fn take_events(&mut self) -> Vec<EventKind> {
        Vec::new()
    }
}
