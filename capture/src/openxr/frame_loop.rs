//! The frame loop of a graphics-bound session, on its own thread: `xrWaitFrame`,
//! `xrBeginFrame`, VIEW and the controllers' grips located in STAGE at the frame's predicted
//! display time, `xrEndFrame` with no layers. A runtime without `XR_MND_headless` only keeps a
//! session running and focused while frames are submitted, so this loop is what keeps the
//! headset source alive; the poses it locates are the source's samples, at the runtime's
//! display rate.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

use openxr as xr;

use super::controllers::{Controllers, Grips};
use super::timespec::{Timespec, monotonic_ns};

/// How many located frames wait for the source before new ones are dropped (about 3 s at
/// 90 Hz; the runner drains them as fast as the recorder takes them).
const QUEUE: usize = 256;

/// The spaces a connection locates, shared with the frame loop.
pub(super) struct Spaces {
    pub(super) view: xr::Space,
    pub(super) stage: xr::Space,
    pub(super) local: xr::Space,
    /// The controllers, unless the runtime refused the input objects (a note says why).
    pub(super) controllers: Option<Controllers>,
    /// Whether the session is FOCUSED (set by the source as state events arrive): actions
    /// are synced only then.
    pub(super) focused: AtomicBool,
}

impl Spaces {
    /// The controllers' grips at `t` (both absent without controllers).
    pub(super) fn grips(&self, t: xr::Time) -> Result<Grips, xr::sys::Result> {
        match &self.controllers {
            Some(c) => c.locate(&self.stage, t, self.focused.load(Ordering::Relaxed)),
            None => Ok([None, None]),
        }
    }
}

/// One frame's pose.
#[derive(Clone, Copy)]
pub(super) struct Located {
    /// The frame's predicted display time.
    pub(super) xr_time: xr::Time,
    /// That time on `CLOCK_MONOTONIC`, ns.
    pub(super) display_mono_ns: i64,
    /// When the pose was located, `CLOCK_MONOTONIC` ns.
    pub(super) located_mono_ns: i64,
    pub(super) location: xr::SpaceLocation,
    /// The controllers' grips at the same time, or the failed call's result (the head is
    /// kept; the source decides whether the runtime is gone).
    pub(super) grips: Result<Grips, xr::sys::Result>,
    /// The runtime's predicted display period, ns.
    pub(super) period_ns: i64,
}

/// What the loop hands the source.
pub(super) enum Frame {
    Located(Located),
    /// The loop stopped: which call failed and how.
    Failed {
        call: &'static str,
        result: xr::sys::Result,
    },
}

/// The running loop; dropping it stops and joins the thread.
pub(super) struct FrameLoop {
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    rx: Receiver<Frame>,
    thread: Option<JoinHandle<()>>,
}

impl FrameLoop {
    /// Starts the loop of a session that `xrBeginSession` has just begun.
    pub(super) fn spawn(
        name: &str,
        frames: (xr::FrameWaiter, xr::FrameStream<xr::Vulkan>),
        spaces: Arc<Spaces>,
        times: Timespec,
    ) -> std::io::Result<FrameLoop> {
        let (tx, rx) = std::sync::mpsc::sync_channel(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let worker = Worker { stop: stop.clone(), dropped: dropped.clone(), tx, spaces, times };
        let thread = std::thread::Builder::new()
            .name(format!("{name}-xr-frames"))
            .spawn(move || worker.run(frames))?;
        Ok(FrameLoop { stop, dropped, rx, thread: Some(thread) })
    }

    /// The next located frame (or the loop's failure), waiting up to `timeout`.
    pub(super) fn recv(&self, timeout: Duration) -> Result<Frame, RecvTimeoutError> {
        self.rx.recv_timeout(timeout)
    }

    /// Frames located but dropped because the source fell behind, so far.
    pub(super) fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for FrameLoop {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // A full queue cannot block the worker (it only try_sends), so the join is bounded by
        // one xrWaitFrame.
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Worker {
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    tx: SyncSender<Frame>,
    spaces: Arc<Spaces>,
    times: Timespec,
}

impl Worker {
    fn run(self, (mut waiter, mut stream): (xr::FrameWaiter, xr::FrameStream<xr::Vulkan>)) {
        while !self.stop.load(Ordering::Relaxed) {
            match self.frame(&mut waiter, &mut stream) {
                Ok(located) => self.send(Frame::Located(located)),
                Err((call, result)) => {
                    self.send(Frame::Failed { call, result });
                    return;
                }
            }
        }
    }

    /// One frame: wait, begin, locate at the predicted display time, end with no layers.
    fn frame(
        &self,
        waiter: &mut xr::FrameWaiter,
        stream: &mut xr::FrameStream<xr::Vulkan>,
    ) -> Result<Located, (&'static str, xr::sys::Result)> {
        let state = waiter.wait().map_err(|e| ("xrWaitFrame", e))?;
        stream.begin().map_err(|e| ("xrBeginFrame", e))?;
        let t = state.predicted_display_time;
        let location =
            self.spaces.view.locate(&self.spaces.stage, t).map_err(|e| ("xrLocateSpace", e));
        let grips = self.spaces.grips(t);
        let located_mono_ns = monotonic_ns();
        let display = self.times.mono_of(t).map_err(|e| ("xrConvertTimeToTimespecTimeKHR", e));
        // End the frame even when locating failed, so the frame calls stay paired.
        stream.end(t, xr::EnvironmentBlendMode::OPAQUE, &[]).map_err(|e| ("xrEndFrame", e))?;
        let period_ns = state.predicted_display_period.as_nanos();
        Ok(Located {
            xr_time: t,
            display_mono_ns: display?,
            located_mono_ns,
            location: location?,
            grips,
            period_ns,
        })
    }

    fn send(&self, frame: Frame) {
        match self.tx.try_send(frame) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}
