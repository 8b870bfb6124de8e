//! Capture times of frames that a source numbers at a known rate (VICON's frame number and
//! frame rate), on the host clock.
//!
//! Frame `n` was captured at `(n - n0) / rate` on the source's own clock (`n0` the first frame
//! of the current fit). Those instants are fitted to the host receive times minus the
//! source's reported latency with the lower-envelope [`ClockFit`] (offset and drift, refitted
//! as the take goes), so the receive jitter drops out of the capture times while the latency
//! estimate stays the prior: until the fit has enough frames a frame is stamped receive minus
//! latency. A fitted stamp is never later than the receive, but may pass receive minus
//! latency: the SDK's total latency carries a client share that a loaded host overstates, so
//! that prior is no bound (and a sample far under the others is not trusted as the floor). Dropped
//! frames are simply absent
//! frame numbers; a frame number that goes back (server restarted) or a rate change starts a
//! new fit and is reported as a [`FrameClockEvent`].

use std::collections::VecDeque;

use lingo_schemas::ViconFrame;

use crate::align::{ClockFit, ClockFitConfig, ClockFitResult};

/// Settings for VICON-rate streams: a 5 s window, refitted every 16 frames, drift within
/// 1000 ppm of the reported rate and trusted once the window spans well over 2 s.
pub fn default_fit_config() -> ClockFitConfig {
    ClockFitConfig {
        window_ns: 5_000_000_000,
        refit_every: 16,
        max_drift_ppm: 1000.0,
        drift_settle_ns: 2e9,
        ..ClockFitConfig::default()
    }
}

/// Why a [`FrameClock`] restarted its fit.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameClockEvent {
    /// The frame number went back (the server restarted or the take was rewound).
    Reset {
        /// The last frame number of the old fit.
        from: u32,
        /// The first frame number of the new fit.
        to: u32,
    },
    /// The source's frame rate changed.
    RateChanged {
        /// Rate of the old fit, Hz.
        from_hz: f64,
        /// The new rate, Hz.
        to_hz: f64,
        /// The first frame number at the new rate.
        frame: u32,
    },
}

impl FrameClockEvent {
    /// One line for the event log, naming the source.
    pub fn describe(&self, source: &str) -> String {
        match self {
            FrameClockEvent::Reset { from, to } => format!(
                "{source}: frame number reset from {from} to {to} (server restarted?); \
                 capture-time clock fit restarted"
            ),
            FrameClockEvent::RateChanged { from_hz, to_hz, frame } => format!(
                "{source}: frame rate changed from {from_hz} Hz to {to_hz} Hz at frame {frame}; \
                 capture-time clock fit restarted"
            ),
        }
    }
}

/// The running fit of frame numbers to host receive times.
#[derive(Debug, Clone)]
pub struct FrameClock {
    cfg: ClockFitConfig,
    fit: ClockFit,
    /// First frame number and rate of the current fit.
    base: Option<(u32, f64)>,
    last: Option<u32>,
    events: Vec<FrameClockEvent>,
    /// Sliding minimum of the network-transit estimates: (frame count, value), increasing.
    network: VecDeque<(u64, f64)>,
    network_seen: u64,
}

/// Frames over which the least network-transit estimate is taken (5 s at 200 Hz).
pub const NETWORK_FLOOR_FRAMES: u64 = 1000;

impl Default for FrameClock {
    fn default() -> Self {
        FrameClock::new(default_fit_config())
    }
}

impl FrameClock {
    /// An empty clock fitting with `cfg`.
    pub fn new(cfg: ClockFitConfig) -> FrameClock {
        FrameClock {
            fit: ClockFit::new(cfg.clone()),
            cfg,
            base: None,
            last: None,
            events: Vec::new(),
            network: VecDeque::new(),
            network_seen: 0,
        }
    }

    /// The capture time on the host clock of frame `frame_number` (at `rate_hz`) received at
    /// `host_receive_ns` with the source's latency estimate `latency_s`. A frame without a
    /// usable rate gets receive minus latency.
    pub fn stamp(
        &mut self,
        frame_number: u32,
        rate_hz: f64,
        host_receive_ns: i64,
        latency_s: f64,
    ) -> i64 {
        let prior = ViconFrame::estimate_capture_ns(host_receive_ns, latency_s);
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return prior;
        }
        self.restart_if_needed(frame_number, rate_hz);
        let (n0, rate) = *self.base.get_or_insert((frame_number, rate_hz));
        let source_ns = (f64::from(frame_number - n0) * 1e9 / rate).round() as i64;
        self.fit.push(source_ns, prior);
        self.last = Some(frame_number);
        self.fit.estimate(source_ns).unwrap_or(prior).min(host_receive_ns)
    }

    /// [`FrameClock::stamp`] for a latency in two shares: the server's pipeline (`pipeline_s`,
    /// what it measured) and the SDK's estimate of the network transit (`network_s`), which a
    /// loaded client host overstates now and then. The transit taken is the least estimate of
    /// the last [`NETWORK_FLOOR_FRAMES`] frames, so an inflated one cannot stamp a frame (or
    /// the fit's floor) before its capture.
    pub fn stamp_split(
        &mut self,
        frame_number: u32,
        rate_hz: f64,
        host_receive_ns: i64,
        pipeline_s: f64,
        network_s: f64,
    ) -> i64 {
        let network = self.network_floor(network_s);
        self.stamp(frame_number, rate_hz, host_receive_ns, pipeline_s + network)
    }

    /// Pushes `network_s` into the sliding minimum and returns it (0 for no usable value).
    fn network_floor(&mut self, network_s: f64) -> f64 {
        let v = if network_s.is_finite() { network_s.max(0.0) } else { 0.0 };
        let k = self.network_seen;
        self.network_seen += 1;
        while self.network.back().is_some_and(|&(_, b)| b >= v) {
            self.network.pop_back();
        }
        self.network.push_back((k, v));
        while self.network.front().is_some_and(|&(i, _)| k - i >= NETWORK_FLOOR_FRAMES) {
            self.network.pop_front();
        }
        self.network.front().map_or(0.0, |&(_, m)| m)
    }

    fn restart_if_needed(&mut self, frame_number: u32, rate_hz: f64) {
        let event = match (self.base, self.last) {
            (Some(_), Some(last)) if frame_number < last => {
                Some(FrameClockEvent::Reset { from: last, to: frame_number })
            }
            (Some((_, rate)), _) if (rate - rate_hz).abs() > 1e-9 * rate => {
                Some(FrameClockEvent::RateChanged {
                    from_hz: rate,
                    to_hz: rate_hz,
                    frame: frame_number,
                })
            }
            _ => None,
        };
        if let Some(e) = event {
            tracing::info!(event = ?e, "frame clock: fit restarted");
            self.events.push(e);
            self.fit = ClockFit::new(self.cfg.clone());
            self.base = None;
        }
    }

    /// The restarts since the last call.
    pub fn take_events(&mut self) -> Vec<FrameClockEvent> {
        std::mem::take(&mut self.events)
    }

    /// The current fit (source time is ns since the first frame of the fit).
    pub fn fit(&self) -> Option<&ClockFitResult> {
        self.fit.result()
    }
}
