//! What live consumers see: each VICON frame paired with the headset pose at that frame's
//! capture time (position lerp, orientation slerp between the two headset samples around it).
//!
//! The headset (90 Hz) is slower than VICON (up to 2 kHz), so at the moment a frame arrives the
//! headset sample after it has usually not arrived yet. [`LiveAligner`] therefore holds a frame
//! until a later headset sample is there, or until `max_wait_ns` has passed on the frames'
//! own clock, and then pairs it (holding the newest pose when it must). The recorded take is not
//! affected: it keeps the raw samples of both sources.

use std::collections::VecDeque;
use std::sync::Arc;

use lingo_schemas::ViconFrame;
use tokio::sync::broadcast;

use crate::align::{HeadsetResampler, ResampledPose};
use crate::source::runner::SourceOutput;

/// A VICON frame with the headset pose at its capture time.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveFrame {
    /// The frame as the source gave it.
    pub frame: ViconFrame,
    /// The headset pose at `frame.est_capture_ns`; `None` without headset samples near it.
    pub headset: Option<ResampledPose>,
}

/// Pairs VICON frames with resampled headset poses (see the module docs).
#[derive(Debug)]
pub struct LiveAligner {
    resampler: HeadsetResampler,
    pending: VecDeque<ViconFrame>,
    newest_headset_ns: Option<i64>,
    max_wait_ns: i64,
    max_pending: usize,
}

impl LiveAligner {
    /// An aligner that waits at most `max_wait_ns` (host time between a frame's capture and
    /// the newest frame's) for the headset sample after a frame, and holds at most
    /// `max_pending` frames.
    pub fn new(max_wait_ns: i64, max_pending: usize) -> LiveAligner {
        LiveAligner {
            // Keep about a second of 90 Hz samples; hold the newest pose up to the wait.
            resampler: HeadsetResampler::new(128, max_wait_ns.max(0)),
            pending: VecDeque::new(),
            newest_headset_ns: None,
            max_wait_ns: max_wait_ns.max(0),
            max_pending: max_pending.max(1),
        }
    }

    /// Takes one source item and returns the frames that are ready, in arrival order.
    pub fn push(&mut self, item: &SourceOutput) -> Vec<LiveFrame> {
        match item {
            SourceOutput::Headset(s) => {
                self.newest_headset_ns = Some(
                    self.newest_headset_ns.map_or(s.est_capture_ns, |n| n.max(s.est_capture_ns)),
                );
                self.resampler.push(s.clone());
            }
            SourceOutput::Vicon(f) => self.pending.push_back(f.clone()),
            SourceOutput::Status(_) => {}
        }
        self.ready()
    }

    fn ready(&mut self) -> Vec<LiveFrame> {
        let newest_frame = self.pending.back().map(|f| f.est_capture_ns);
        let mut out = Vec::new();
        while let Some(front) = self.pending.front() {
            let t = front.est_capture_ns;
            let bracketed = self.newest_headset_ns.is_some_and(|h| h >= t);
            let waited = newest_frame.is_some_and(|n| n - t >= self.max_wait_ns);
            if !(bracketed || waited || self.pending.len() > self.max_pending) {
                break;
            }
            let Some(frame) = self.pending.pop_front() else { break };
            let headset = self.resampler.pose_at(frame.est_capture_ns);
            out.push(LiveFrame { frame, headset });
        }
        out
    }
}

/// Starts a task that turns a hub subscription into a stream of [`LiveFrame`]s. A receiver
/// that falls behind loses the oldest frames, as on the hub; the task ends when the hub does.
pub fn spawn_live_aligner(
    mut items: broadcast::Receiver<Arc<SourceOutput>>,
    max_wait_ns: i64,
    capacity: usize,
) -> broadcast::Receiver<Arc<LiveFrame>> {
    let (tx, rx) = broadcast::channel(capacity.max(1));
    tokio::spawn(async move {
        let mut aligner = LiveAligner::new(max_wait_ns, 4096);
        loop {
            match items.recv().await {
                Ok(item) => {
                    for frame in aligner.push(&item) {
                        // No receivers left is fine: the task keeps draining the hub.
                        let _ = tx.send(Arc::new(frame));
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!(skipped = n, "live aligner fell behind the hub");
                }
                Err(broadcast::error::RecvError::Closed) => break,
            }
        }
    });
    rx
}
