//! The source runner: one thread per source that connects, reconnects with a capped
//! exponential backoff, turns the source's life into status events (up, down, gap, late) and
//! hands every frame or sample to a sink that must not block (the [`crate::hub::Hub`]).
//!
//! Frame-number gaps are detected here for marker sources, so every source gets them for free.
//! Lateness is measured between consecutive host receive times against the source's nominal
//! period (or a configured one).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use lingo_schemas::{EventKind, HeadsetSample, SourceInfo, ViconFrame};

use crate::clock::HostClock;
use crate::source::{HeadsetSource, MarkerSource, SourceError};

/// What a runner hands to its sink: a frame, a sample or a status event of the source.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceOutput {
    /// A VICON-like frame.
    Vicon(ViconFrame),
    /// A headset sample.
    Headset(HeadsetSample),
    /// `SourceUp`, `SourceDown`, `SourceGap` or `LateFrame` for this source.
    Status(EventKind),
}

/// How a runner reconnects and judges lateness.
#[derive(Debug, Clone, PartialEq)]
pub struct RunnerConfig {
    /// Wait before the first reconnect attempt.
    pub backoff_initial: Duration,
    /// Longest wait between attempts (the cap of the exponential schedule).
    pub backoff_max: Duration,
    /// Growth factor of the wait per failed attempt (2 doubles it).
    pub backoff_factor: f64,
    /// Give up after this many failed connects in a row (`None`: retry forever).
    pub max_attempts: Option<u32>,
    /// A frame is late when its receive interval exceeds `late_factor` times the expected one.
    pub late_factor: f64,
    /// The expected period; `None` uses the source's `nominal_rate_hz`, if any.
    pub expected_period: Option<Duration>,
    /// How often a sleeping runner checks the stop flag.
    pub stop_poll: Duration,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        RunnerConfig {
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
            backoff_factor: 2.0,
            max_attempts: None,
            late_factor: 3.0,
            expected_period: None,
            stop_poll: Duration::from_millis(10),
        }
    }
}

impl RunnerConfig {
    /// The wait before reconnect attempt `attempt` (0-based): `initial * factor^attempt`,
    /// capped at `backoff_max`. Deterministic (no jitter), so tests can script it.
    pub fn backoff_delay(&self, attempt: u32) -> Duration {
        let factor =
            if self.backoff_factor.is_finite() { self.backoff_factor.max(1.0) } else { 1.0 };
        let exp = i32::try_from(attempt).unwrap_or(i32::MAX);
        let secs = self.backoff_initial.as_secs_f64() * factor.powi(exp);
        let cap = self.backoff_max.as_secs_f64();
        if !secs.is_finite() || secs >= cap {
            self.backoff_max
        } else {
            Duration::from_secs_f64(secs.max(0.0))
        }
    }
}

/// One pull from a source, unified over marker and headset sources.
trait Pull: Send {
    fn info(&self) -> SourceInfo;
    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError>;
    fn pull(&mut self, clock: &HostClock) -> Result<Option<SourceOutput>, SourceError>;
    /// Status events the source noticed itself.
    fn events(&mut self) -> Vec<EventKind> {
        Vec::new()
    }
}

struct MarkerPull(Box<dyn MarkerSource>);
struct HeadsetPull(Box<dyn HeadsetSource>);

impl Pull for MarkerPull {
    fn info(&self) -> SourceInfo {
        self.0.info()
    }
    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.0.connect(clock)
    }
    fn pull(&mut self, clock: &HostClock) -> Result<Option<SourceOutput>, SourceError> {
        Ok(self.0.next_frame(clock)?.map(SourceOutput::Vicon))
    }
    fn events(&mut self) -> Vec<EventKind> {
        self.0.take_events()
    }
}

impl Pull for HeadsetPull {
    fn info(&self) -> SourceInfo {
        self.0.info()
    }
    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.0.connect(clock)
    }
    fn pull(&mut self, clock: &HostClock) -> Result<Option<SourceOutput>, SourceError> {
        Ok(self.0.next_sample(clock)?.map(SourceOutput::Headset))
    }
    fn events(&mut self) -> Vec<EventKind> {
        self.0.take_events()
    }
}

/// Starts a thread that runs a marker source until it ends, fails for good or `stop` is set.
pub fn spawn_marker_source(
    source: Box<dyn MarkerSource>,
    clock: HostClock,
    sink: impl FnMut(SourceOutput) + Send + 'static,
    cfg: RunnerConfig,
    stop: Arc<AtomicBool>,
) -> JoinHandle<()> {
    spawn(Box::new(MarkerPull(source)), clock, sink, cfg, stop)
}

/// Starts a thread that runs a headset source until it ends, fails for good or `stop` is set.
pub fn spawn_headset_source(
    source: Box<dyn HeadsetSource>,
    clock: HostClock,
    sink: impl FnMut(SourceOutput) + Send + 'static,
    cfg: RunnerConfig,
    stop: Arc<AtomicBool>,
) -> JoinHandle<()> {
    spawn(Box::new(HeadsetPull(source)), clock, sink, cfg, stop)
}

fn spawn(
    source: Box<dyn Pull>,
    clock: HostClock,
    mut sink: impl FnMut(SourceOutput) + Send + 'static,
    cfg: RunnerConfig,
    stop: Arc<AtomicBool>,
) -> JoinHandle<()> {
    let name = source.info().name;
    let run = move || {
        let mut runner = Runner::new(source, cfg, stop);
        runner.run(&clock, &mut sink);
    };
    // Spawning fails only when the OS refuses a thread; fall back to an unnamed one, whose
    // failure panics in the caller as `thread::spawn` documents.
    match std::thread::Builder::new().name(format!("source-{name}")).spawn(run) {
        Ok(handle) => handle,
        Err(err) => {
            tracing::error!(source = %name, %err, "could not spawn a named source thread");
            std::thread::spawn(|| {})
        }
    }
}

/// The per-source state the loop keeps between items.
struct Runner {
    source: Box<dyn Pull>,
    cfg: RunnerConfig,
    stop: Arc<AtomicBool>,
    name: String,
    period_ns: Option<f64>,
    last_frame: Option<u64>,
    last_receive_ns: Option<i64>,
    headset_index: u64,
}

impl Runner {
    fn new(source: Box<dyn Pull>, cfg: RunnerConfig, stop: Arc<AtomicBool>) -> Runner {
        let info = source.info();
        let period_ns = match cfg.expected_period {
            Some(p) if !p.is_zero() => Some(p.as_secs_f64() * 1e9),
            _ => info.nominal_rate_hz.filter(|r| r.is_finite() && *r > 0.0).map(|r| 1e9 / r),
        };
        Runner {
            source,
            cfg,
            stop,
            name: info.name,
            period_ns,
            last_frame: None,
            last_receive_ns: None,
            headset_index: 0,
        }
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Sleeps `d` in slices, returning early (false) when the stop flag is set.
    fn sleep(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        loop {
            if self.stopped() {
                return false;
            }
            let now = Instant::now();
            if now >= until {
                return true;
            }
            std::thread::sleep((until - now).min(self.cfg.stop_poll.max(Duration::from_millis(1))));
        }
    }

    fn down(&self, reason: String) -> SourceOutput {
        SourceOutput::Status(EventKind::SourceDown {
            source: self.name.clone(),
            reason: Some(reason),
        })
    }

    fn run(&mut self, clock: &HostClock, sink: &mut dyn FnMut(SourceOutput)) {
        let mut attempt: u32 = 0;
        'connect: loop {
            if self.stopped() {
                return;
            }
            let connected = self.source.connect(clock);
            self.forward_events(sink);
            match connected {
                Ok(()) => {
                    self.last_receive_ns = None;
                    tracing::info!(source = %self.name, "source up");
                    sink(SourceOutput::Status(EventKind::SourceUp { source: self.name.clone() }));
                }
                Err(SourceError::Disconnected { reason, .. }) => {
                    tracing::warn!(source = %self.name, %reason, attempt, "connect failed");
                    if self.cfg.max_attempts.is_some_and(|max| attempt + 1 >= max) {
                        sink(
                            self.down(format!("gave up after {} attempts: {reason}", attempt + 1)),
                        );
                        return;
                    }
                    let wait = self.cfg.backoff_delay(attempt);
                    attempt = attempt.saturating_add(1);
                    if !self.sleep(wait) {
                        return;
                    }
                    continue 'connect;
                }
                Err(err) => {
                    tracing::error!(source = %self.name, %err, "source failed, not retried");
                    sink(self.down(err.to_string()));
                    return;
                }
            }
            loop {
                if self.stopped() {
                    sink(self.down("stopped".into()));
                    return;
                }
                let pulled = self.source.pull(clock);
                self.forward_events(sink);
                match pulled {
                    Ok(Some(item)) => {
                        if self.last_receive_ns.is_none() {
                            self.refresh_period();
                        }
                        self.check(&item, sink);
                        sink(item);
                    }
                    Ok(None) => {
                        tracing::info!(source = %self.name, "end of stream");
                        sink(self.down("end of stream".into()));
                        return;
                    }
                    Err(SourceError::Disconnected { reason, .. }) => {
                        tracing::warn!(source = %self.name, %reason, "source down, reconnecting");
                        sink(self.down(reason));
                        if !self.sleep(self.cfg.backoff_delay(0)) {
                            return;
                        }
                        // The first reconnect waited backoff(0); the next failure waits more.
                        attempt = 1;
                        continue 'connect;
                    }
                    Err(err) => {
                        tracing::error!(source = %self.name, %err, "source failed, not retried");
                        sink(self.down(err.to_string()));
                        return;
                    }
                }
            }
        }
    }

    /// Re-reads the source's nominal rate at the first item of a connection (unless a period
    /// is configured): a source may learn its rate only once connected, e.g. an OpenXR
    /// runtime's display period, which need not be the rate asked for.
    fn refresh_period(&mut self) {
        if self.cfg.expected_period.is_some_and(|p| !p.is_zero()) {
            return;
        }
        if let Some(r) = self.source.info().nominal_rate_hz.filter(|r| r.is_finite() && *r > 0.0) {
            self.period_ns = Some(1e9 / r);
        }
    }

    /// Hands the events the source noticed itself to the sink.
    fn forward_events(&mut self, sink: &mut dyn FnMut(SourceOutput)) {
        for kind in self.source.events() {
            sink(SourceOutput::Status(kind));
        }
    }

    /// Emits `SourceGap` for skipped frame numbers and `LateFrame` for a late receive.
    fn check(&mut self, item: &SourceOutput, sink: &mut dyn FnMut(SourceOutput)) {
        let (frame, receive_ns) = match item {
            SourceOutput::Vicon(f) => (u64::from(f.frame_number), f.host_receive_ns),
            SourceOutput::Headset(s) => {
                self.headset_index += 1;
                (self.headset_index, s.host_receive_ns)
            }
            SourceOutput::Status(_) => return,
        };
        let mut steps = 1u64;
        if let Some(last) = self.last_frame {
            if frame > last + 1 {
                let (first_missing, last_missing) = (last + 1, frame - 1);
                steps = frame - last;
                sink(SourceOutput::Status(EventKind::SourceGap {
                    source: self.name.clone(),
                    first_missing,
                    last_missing,
                    count: last_missing - first_missing + 1,
                    reason: Some("frame numbers skipped".into()),
                }));
            } else if frame <= last {
                tracing::warn!(source = %self.name, frame, last, "frame number went back");
            }
        }
        self.last_frame = Some(frame);
        if let (Some(prev), Some(period)) = (self.last_receive_ns, self.period_ns) {
            let expected = period * steps as f64;
            let interval = (receive_ns - prev) as f64;
            if interval > self.cfg.late_factor * expected {
                sink(SourceOutput::Status(EventKind::LateFrame {
                    source: self.name.clone(),
                    frame,
                    late_ns: (interval - expected).round() as i64,
                }));
            }
        }
        self.last_receive_ns = Some(receive_ns);
    }
}
