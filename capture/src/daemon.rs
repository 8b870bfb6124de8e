//! The capture daemon: configuration, and the wiring of sources → take route → recorder plus
//! the control server and its 10 Hz status broadcast.
//!
//! [`Daemon::start`] binds the server (127.0.0.1 unless told otherwise), writes the role
//! tokens to one 0600 file per role, starts the sources on their runner threads and returns; the caller
//! reads [`Daemon::addr`] and [`Daemon::token_dir`] and then awaits [`Daemon::run`], which
//! lasts until the shutdown future resolves (or, with `exit_when_sources_end`, until every
//! finite source has ended), stops the running take cleanly and reports.
//! [`run_daemon`] does both and prints `listening ws://ADDR` and `tokens DIR` on stdout.

use std::collections::VecDeque;
use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use lingo_planner::{Planner, ScriptedPlanner};
use lingo_schemas::control::{LiveMarker, LivePose, LiveView, SourceStatus};
use lingo_schemas::{EventKind, ServerMessage, SourceInfo};
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, watch};

use crate::clock::HostClock;
use crate::control::{ServerLimits, ServerShared, Tokens};
use crate::hub::Hub;
use crate::recorder::RecorderConfig;
use crate::session::{FinishedTake, Session, SessionConfig, TakeRoute};
use crate::source::replay::ReplaySpeed;
use crate::source::runner::{
    RunnerConfig, SourceOutput, spawn_headset_source, spawn_marker_source,
};
use crate::source::{HeadsetSource, MarkerSource};

/// Period of the status broadcast (10 Hz).
pub const STATUS_PERIOD: Duration = Duration::from_millis(100);

/// Capacity of the broadcast channel to the consoles; a console that lags further loses the
/// oldest messages, never stalls the daemon.
pub const BROADCAST_CAPACITY: usize = 1024;

/// Items each live consumer of the hub buffers before losing the oldest.
pub const LIVE_CAPACITY: usize = 4096;

/// Why the daemon could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The configuration file could not be read or parsed.
    #[error("config {file}: {message}")]
    Config {
        /// The file.
        file: String,
        /// What is wrong (key and expected value).
        message: String,
    },
    /// A source spec is not one of the accepted forms.
    #[error("bad {what} source '{spec}': expected {expected}")]
    BadSpec {
        /// `markers` or `headset`.
        what: &'static str,
        /// The spec given.
        spec: String,
        /// The accepted forms.
        expected: &'static str,
    },
    /// No marker source was given. There is no default: a forgotten one must not fill the real
    /// takes directory with synthetic markers.
    #[error(
        "no marker source: give --markers (or `markers` in the config file), one of \
         sim[:SCENE] | synthetic:HZ | csm:F | c3d:F | replay:TAKE | vicon:HOST[:PORT][?mode=pull]"
    )]
    NoMarkerSource,
    /// A source could not be opened (file named in the message).
    #[error("opening {what} source '{spec}': {message}")]
    Source {
        /// `markers` or `headset`.
        what: &'static str,
        /// The spec given.
        spec: String,
        /// What failed.
        message: String,
    },
    /// The server could not bind.
    #[error("binding {addr}: {source}")]
    Bind {
        /// Address asked for.
        addr: SocketAddr,
        /// The error.
        source: std::io::Error,
    },
    /// Tokens could not be generated or written.
    #[error(transparent)]
    Auth(#[from] crate::control::AuthError),
    /// The planner file could not be loaded.
    #[error(transparent)]
    Plan(#[from] lingo_planner::ScriptedPlanError),
    /// A take could not start or stop.
    #[error(transparent)]
    Session(#[from] crate::session::SessionError),
    /// The shutdown (joining the sources, stopping the take) panicked.
    #[error("daemon shutdown failed: {0}")]
    Shutdown(String),
}

/// Where marker frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum MarkerSpec {
    /// The synthetic test source at this rate.
    Synthetic {
        /// Frame rate, Hz.
        rate_hz: f64,
    },
    /// Replay of a recorded take's markers.
    Replay(PathBuf),
    /// A Character Studio Marker text file.
    Csm(PathBuf),
    /// A C3D file.
    C3d(PathBuf),
    /// The simulated actor in a scene (built-in name or path; `None`: the configured
    /// `scene_id`, or `living_room`).
    Sim {
        /// The scene.
        scene: Option<String>,
    },
    /// A VICON DataStream server through the real SDK (cargo feature `vicon`):
    /// `HOST[:PORT][?mode=pull]`, port 801 and ServerPush by default.
    Vicon(String),
}

const MARKER_FORMS: &str = "synthetic[:RATE_HZ] | replay:TAKE_DIR | csm:FILE | c3d:FILE | sim[:SCENE] \
                            | vicon:HOST[:PORT][?mode=pull]";
const HEADSET_FORMS: &str = "synthetic | replay:TAKE_DIR | sim | openxr[:RATE_HZ] | none";

impl FromStr for MarkerSpec {
    type Err = DaemonError;
    fn from_str(spec: &str) -> Result<Self, DaemonError> {
        let bad =
            || DaemonError::BadSpec { what: "markers", spec: spec.into(), expected: MARKER_FORMS };
        let (kind, arg) = match spec.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (spec, None),
        };
        match (kind, arg) {
            ("synthetic", None) => Ok(MarkerSpec::Synthetic { rate_hz: 240.0 }),
            ("synthetic", Some(rate)) => match rate.parse::<f64>() {
                Ok(r) if r.is_finite() && r > 0.0 => Ok(MarkerSpec::Synthetic { rate_hz: r }),
                _ => Err(bad()),
            },
            ("replay", Some(p)) if !p.is_empty() => Ok(MarkerSpec::Replay(p.into())),
            ("csm", Some(p)) if !p.is_empty() => Ok(MarkerSpec::Csm(p.into())),
            ("c3d", Some(p)) if !p.is_empty() => Ok(MarkerSpec::C3d(p.into())),
            ("sim", None) => Ok(MarkerSpec::Sim { scene: None }),
            ("sim", Some(s)) if !s.is_empty() => Ok(MarkerSpec::Sim { scene: Some(s.into()) }),
            ("vicon", Some(h)) if !h.is_empty() => Ok(MarkerSpec::Vicon(h.into())),
            _ => Err(bad()),
        }
    }
}

/// Where headset samples come from.
#[derive(Debug, Clone, PartialEq)]
pub enum HeadsetSpec {
    /// The synthetic 90 Hz test source.
    Synthetic,
    /// Replay of a recorded take's headset stream.
    Replay(PathBuf),
    /// The simulated actor's head (the scene of the `sim` marker source).
    Sim,
    /// An OpenXR runtime through the Khronos loader (cargo feature `openxr`), VIEW in STAGE
    /// at this rate (Hz, 90 by default).
    OpenXr {
        /// Sampling rate, Hz.
        rate_hz: f64,
    },
    /// No headset.
    None,
}

impl FromStr for HeadsetSpec {
    type Err = DaemonError;
    fn from_str(spec: &str) -> Result<Self, DaemonError> {
        match spec.split_once(':') {
            None if spec == "synthetic" => Ok(HeadsetSpec::Synthetic),
            None if spec == "none" => Ok(HeadsetSpec::None),
            None if spec == "sim" => Ok(HeadsetSpec::Sim),
            Some(("replay", p)) if !p.is_empty() => Ok(HeadsetSpec::Replay(p.into())),
            None if spec == "openxr" => Ok(HeadsetSpec::OpenXr { rate_hz: 90.0 }),
            Some(("openxr", r)) if r.parse::<f64>().is_ok_and(|r| r.is_finite() && r > 0.0) => {
                Ok(HeadsetSpec::OpenXr { rate_hz: r.parse().unwrap_or(90.0) })
            }
            _ => Err(DaemonError::BadSpec {
                what: "headset",
                spec: spec.into(),
                expected: HEADSET_FORMS,
            }),
        }
    }
}

/// Recorder settings as written in a config file (milliseconds and bytes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderSettings {
    /// Flush and fsync interval, ms (default 50).
    pub flush_interval_ms: u64,
    /// Rotate a segment past this size, bytes.
    pub segment_max_bytes: Option<u64>,
    /// Rotate a segment past this age, s.
    pub segment_max_age_s: Option<f64>,
    /// Records the queue between sources and the writer holds.
    pub queue_capacity: Option<usize>,
}

impl Default for RecorderSettings {
    fn default() -> Self {
        RecorderSettings {
            flush_interval_ms: 50,
            segment_max_bytes: None,
            segment_max_age_s: None,
            queue_capacity: None,
        }
    }
}

impl RecorderSettings {
    /// The recorder's own configuration (its defaults where a setting is absent).
    pub fn to_recorder_config(&self) -> RecorderConfig {
        let mut cfg = RecorderConfig {
            flush_interval: Duration::from_millis(self.flush_interval_ms.max(1)),
            ..RecorderConfig::default()
        };
        if let Some(b) = self.segment_max_bytes {
            cfg.segment_max_bytes = b;
        }
        if let Some(s) = self.segment_max_age_s
            && s.is_finite()
            && s > 0.0
        {
            cfg.segment_max_age = Duration::from_secs_f64(s);
        }
        if let Some(q) = self.queue_capacity {
            cfg.queue_capacity = q.max(1);
        }
        cfg
    }
}

/// Everything `lingo capture serve` can be told, from a TOML or JSON file and flags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    /// Address of the control server; 127.0.0.1 with an OS-chosen port by default.
    pub bind: SocketAddr,
    /// Directory of the takes.
    pub takes_dir: PathBuf,
    /// The private directory (0700) of the role tokens files, `<role>.token` (0600) each;
    /// default `<takes_dir>/tokens`. (It replaces `token_file`, one file of all three tokens:
    /// a console machine now gets only its own role's file.)
    pub token_dir: Option<PathBuf>,
    /// Marker source: `sim[:SCENE]`, `synthetic[:RATE]`, `replay:TAKE`, `csm:FILE`, `c3d:FILE`
    /// or `vicon:HOST`. No default (empty): the daemon refuses to start without one.
    pub markers: String,
    /// Markers per frame of the synthetic source.
    pub synthetic_markers: usize,
    /// Length of the synthetic streams, s (`None`: endless); with `exit_when_sources_end` and
    /// `auto_take` this records a take of exactly `rate × seconds` frames (demo, tests).
    pub synthetic_seconds: Option<f64>,
    /// Headset source: `synthetic`, `replay:TAKE`, `sim`, `openxr[:RATE_HZ]` or `none`.
    pub headset: String,
    /// Replay speed: `1` (real time), any factor `N`, or `max` (as fast as possible).
    pub replay_speed: String,
    /// Scene shown in the headset (for the manifest).
    pub scene_id: String,
    /// Pseudonymous actor id (for the manifest).
    pub actor_id: String,
    /// Marker layout name (for the manifest).
    pub marker_layout: String,
    /// JSON list of instructions for the scripted planner; none: no instructions.
    pub planner: Option<PathBuf>,
    /// Recorder settings.
    pub recorder: RecorderSettings,
    /// Control server limits: handshake deadline, connection caps (`[server]`).
    pub server: ServerLimits,
    /// Start a take of this name at once (before the sources start, so it holds every frame).
    pub auto_take: Option<String>,
    /// Stop the take and exit once every source has ended (replays and files).
    pub exit_when_sources_end: bool,
    /// First reconnect wait of the source runners, ms.
    pub reconnect_initial_ms: u64,
    /// Seed of the simulated actor's plan and noise (`sim` sources); its length is
    /// `synthetic_seconds` (default 600 s) and `replay_speed = "max"` runs it unpaced.
    pub sim_seed: u64,
    /// Stream settings of the simulated actor (rates, noise, occlusion, swaps, dropouts).
    pub sim: crate::sim::SimSettings,
    /// With `sim` sources: advance the instructions on the actor's own schedule, each stamped
    /// with the capture time of the marker frame at which it starts (so unpaced sessions are
    /// timed right too), instead of waiting for a controller console.
    pub sim_auto_advance: bool,
    /// Instant (Unix ns) whose UTC date names the take ids instead of today's (a seeded
    /// simulated corpus names its takes alike on every run; `None`: the wall clock).
    pub take_id_unix_ns: Option<i64>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        DaemonConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            takes_dir: PathBuf::from("takes"),
            token_dir: None,
            markers: String::new(),
            synthetic_markers: 53,
            synthetic_seconds: None,
            headset: "synthetic".into(),
            replay_speed: "1".into(),
            scene_id: "synthetic".into(),
            actor_id: "anonymous".into(),
            marker_layout: "synthetic".into(),
            planner: None,
            recorder: RecorderSettings::default(),
            server: ServerLimits::default(),
            auto_take: None,
            exit_when_sources_end: false,
            reconnect_initial_ms: 100,
            sim_seed: 0,
            sim: crate::sim::SimSettings::default(),
            sim_auto_advance: false,
            take_id_unix_ns: None,
        }
    }
}

impl DaemonConfig {
    /// Reads a config file: TOML unless the name ends in `.json`. Unknown keys are errors.
    pub fn load(path: &Path) -> Result<DaemonConfig, DaemonError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| DaemonError::Config { file: file.clone(), message: e.to_string() })?;
        if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text)
                .map_err(|e| DaemonError::Config { file, message: e.to_string() })
        } else {
            toml::from_str(&text).map_err(|e| DaemonError::Config { file, message: e.to_string() })
        }
    }

    /// The tokens directory (the configured one, else `<takes_dir>/tokens`).
    pub fn token_path(&self) -> PathBuf {
        self.token_dir.clone().unwrap_or_else(|| self.takes_dir.join("tokens"))
    }
}

/// Parses a replay speed: `1`, a positive factor `N`, or `max` (as fast as possible).
pub fn parse_speed(text: &str) -> Result<ReplaySpeed, DaemonError> {
    ReplaySpeed::parse(text).ok_or_else(|| DaemonError::BadSpec {
        what: "replay speed",
        spec: text.into(),
        expected: "1, a positive factor N, or max",
    })
}

/// Live counters of one source, written by its sink on the runner thread.
#[derive(Debug, Default)]
pub struct SourceCounters {
    name: String,
    up: AtomicBool,
    received: AtomicU64,
    /// Last frame number + 1 (0: none yet).
    last_frame_plus_one: AtomicU64,
    gap_frames: AtomicU64,
    late_frames: AtomicU64,
}

impl SourceCounters {
    fn new(name: &str) -> SourceCounters {
        SourceCounters { name: name.into(), ..SourceCounters::default() }
    }

    fn on_item(&self, frame: u64) {
        self.received.fetch_add(1, Ordering::Relaxed);
        self.last_frame_plus_one.store(frame.saturating_add(1), Ordering::Relaxed);
    }

    fn on_status(&self, kind: &EventKind) {
        match kind {
            EventKind::SourceUp { .. } => self.up.store(true, Ordering::Relaxed),
            EventKind::SourceDown { .. } => self.up.store(false, Ordering::Relaxed),
            EventKind::SourceGap { count, .. } => {
                self.gap_frames.fetch_add(*count, Ordering::Relaxed);
            }
            EventKind::LateFrame { .. } => {
                self.late_frames.fetch_add(1, Ordering::Relaxed);
            }
            _ => {}
        }
    }

    fn snapshot(&self, rate_hz: f64) -> SourceStatus {
        let last = self.last_frame_plus_one.load(Ordering::Relaxed);
        SourceStatus {
            name: self.name.clone(),
            up: self.up.load(Ordering::Relaxed),
            rate_hz,
            received: self.received.load(Ordering::Relaxed),
            last_frame: last.checked_sub(1),
            gap_frames: self.gap_frames.load(Ordering::Relaxed),
            late_frames: self.late_frames.load(Ordering::Relaxed),
        }
    }
}

/// What a daemon run did.
#[derive(Debug, Clone)]
pub struct DaemonReport {
    /// The address the server was bound to.
    pub addr: SocketAddr,
    /// Takes recorded, in order.
    pub takes: Vec<FinishedTake>,
    /// Final source figures.
    pub sources: Vec<SourceStatus>,
}

struct RunningSource {
    counters: Arc<SourceCounters>,
    thread: JoinHandle<()>,
}

/// A started daemon: server bound, tokens written, sources running.
pub struct Daemon {
    addr: SocketAddr,
    token_dir: PathBuf,
    tokens: Tokens,
    clock: HostClock,
    session: Arc<Mutex<Session>>,
    shared: Arc<ServerShared>,
    sources: Vec<RunningSource>,
    stop_sources: Arc<AtomicBool>,
    stop_server: watch::Sender<bool>,
    server: tokio::task::JoinHandle<()>,
    exit_when_sources_end: bool,
    marker_frame: String,
    /// The task copying a replayed take's events into the new take (replay sources only).
    event_replay: Option<tokio::task::JoinHandle<()>>,
}

/// How long a replay that reached its end waits for its copied events to be recorded.
const EVENT_REPLAY_DRAIN: Duration = Duration::from_secs(2);

/// Frames of a synthetic stream lasting `seconds` at `rate_hz` (rounded to the nearest).
fn synthetic_count(seconds: Option<f64>, rate_hz: f64) -> Option<u64> {
    seconds.filter(|s| s.is_finite() && *s >= 0.0).map(|s| (s * rate_hz).round() as u64)
}

/// Builds the simulated actor when a `sim` source asks for it.
fn open_sim_actor(
    cfg: &DaemonConfig,
    markers: &MarkerSpec,
    headset: &HeadsetSpec,
) -> Result<Option<Arc<crate::sim::SimActor>>, DaemonError> {
    let scene = match (markers, headset) {
        (MarkerSpec::Sim { scene: Some(s) }, _) => s.clone(),
        (MarkerSpec::Sim { scene: None }, _) | (_, HeadsetSpec::Sim) => {
            if cfg.scene_id == DaemonConfig::default().scene_id {
                "living_room".to_string()
            } else {
                cfg.scene_id.clone()
            }
        }
        _ => return Ok(None),
    };
    let fail = |message: String| DaemonError::Source {
        what: "markers",
        spec: cfg.markers.clone(),
        message,
    };
    let loaded = lingo_scene::builtin::resolve(&scene).map_err(|e| fail(e.to_string()))?;
    let pace = !cfg.replay_speed.trim().eq_ignore_ascii_case("max");
    let sim_cfg = cfg.sim.apply(crate::sim::SimConfig {
        seed: cfg.sim_seed,
        duration_s: cfg.synthetic_seconds.filter(|s| s.is_finite() && *s >= 0.0).unwrap_or(600.0),
        pace,
        ..crate::sim::SimConfig::default()
    });
    let actor = crate::sim::SimActor::new(&loaded, sim_cfg).map_err(|e| fail(e.to_string()))?;
    Ok(Some(Arc::new(actor)))
}

/// Advances `session` whenever the simulated actor's marker stream reaches the start of its
/// next instruction, stamping the advance with that frame's estimated capture time (the
/// instant the actor starts it, on the clock every stream's capture times share).
fn spawn_sim_controller(
    actor: Arc<crate::sim::SimActor>,
    mut frames: broadcast::Receiver<Arc<SourceOutput>>,
    session: Arc<Mutex<Session>>,
) {
    let starts: Vec<f64> = actor.schedule().iter().map(|s| s.0).collect();
    let rate = actor.config().marker_rate_hz.max(1e-9);
    tokio::spawn(async move {
        let mut next = 0;
        while next < starts.len() {
            match frames.recv().await {
                Ok(item) => {
                    let SourceOutput::Vicon(f) = item.as_ref() else { continue };
                    // Frame n of the simulated stream is the actor at (n - 1) / rate.
                    let t = f64::from(f.frame_number.saturating_sub(1)) / rate;
                    while next < starts.len() && starts[next] <= t + 1e-9 {
                        lock(&session).advance(f.est_capture_ns, "sim-controller");
                        next += 1;
                    }
                }
                // Behind the stream: the next frame received stamps what is due.
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!(skipped = n, "the simulated controller fell behind the stream");
                }
                Err(broadcast::error::RecvError::Closed) => break,
            }
        }
    });
}

/// How far ahead of opening its sources a replay starts playing, so that both streams of a
/// take start on one instant of the daemon's clock, after the automatic take has started.
const REPLAY_LEAD_NS: i64 = 500_000_000;

/// The timing of a replay of `take`: its origin plays at one fixed instant of `clock`, the same
/// for the marker and headset replays of a take (they stay in step, and two replays of a take
/// differ only by that instant).
fn replay_timing(
    take: &Path,
    speed: ReplaySpeed,
    start_ns: i64,
) -> Result<crate::source::replay::ReplayTiming, String> {
    let timing =
        crate::source::replay::ReplayTiming::for_take(take, speed).map_err(|e| e.to_string())?;
    Ok(crate::source::replay::ReplayTiming { start_host_ns: Some(start_ns), ..timing })
}

fn open_marker_source(
    cfg: &DaemonConfig,
    spec: &MarkerSpec,
    sim: Option<&Arc<crate::sim::SimActor>>,
    replay_start_ns: i64,
) -> Result<Box<dyn MarkerSource>, DaemonError> {
    let fail = |message: String| DaemonError::Source {
        what: "markers",
        spec: cfg.markers.clone(),
        message,
    };
    Ok(match spec {
        MarkerSpec::Synthetic { rate_hz } => {
            Box::new(crate::source::synthetic::SyntheticMarkerSource::new(
                crate::source::synthetic::SyntheticConfig {
                    rate_hz: *rate_hz,
                    markers: cfg.synthetic_markers,
                    frames: synthetic_count(cfg.synthetic_seconds, *rate_hz),
                    ..crate::source::synthetic::SyntheticConfig::default()
                },
            ))
        }
        MarkerSpec::Csm(path) => Box::new(
            crate::source::csm::CsmMarkerSource::open(path).map_err(|e| fail(e.to_string()))?,
        ),
        MarkerSpec::C3d(path) => Box::new(
            crate::source::c3d::C3dMarkerSource::open(path).map_err(|e| fail(e.to_string()))?,
        ),
        MarkerSpec::Replay(take) => {
            let speed = parse_speed(&cfg.replay_speed)?;
            let timing = replay_timing(take, speed, replay_start_ns).map_err(fail)?;
            Box::new(
                crate::source::replay::ReplayMarkerSource::open_with(take, timing)
                    .map_err(|e| fail(e.to_string()))?,
            )
        }
        MarkerSpec::Sim { .. } => {
            let actor = sim.ok_or_else(|| fail("no simulated actor".into()))?;
            Box::new(crate::sim::SimMarkerSource::new(actor.clone()))
        }
        MarkerSpec::Vicon(host) => open_vicon(host).map_err(fail)?,
    })
}

#[cfg(feature = "vicon")]
fn open_vicon(spec: &str) -> Result<Box<dyn MarkerSource>, String> {
    let cfg = crate::vicon::ViconConfig::parse(spec)?;
    Ok(Box::new(crate::vicon::ViconMarkerSource::new(cfg)))
}

#[cfg(not(feature = "vicon"))]
fn open_vicon(_spec: &str) -> Result<Box<dyn MarkerSource>, String> {
    Err("this build has no VICON DataStream support; build the SDK with scripts/build-vicon-sdk, \
         export the VICON_DATASTREAM_SDK_DIR it prints and rebuild with the `vicon` feature \
         (`cargo build --release -p lingo --features vicon`)"
        .into())
}

fn open_headset_source(
    cfg: &DaemonConfig,
    spec: &HeadsetSpec,
    sim: Option<&Arc<crate::sim::SimActor>>,
    replay_start_ns: i64,
) -> Result<Option<Box<dyn HeadsetSource>>, DaemonError> {
    let fail = |message: String| DaemonError::Source {
        what: "headset",
        spec: cfg.headset.clone(),
        message,
    };
    Ok(match spec {
        HeadsetSpec::None => None,
        HeadsetSpec::Synthetic => {
            Some(Box::new(crate::source::synthetic::SyntheticHeadsetSource::new({
                let d = crate::source::synthetic::SyntheticHeadsetConfig::default();
                crate::source::synthetic::SyntheticHeadsetConfig {
                    samples: synthetic_count(cfg.synthetic_seconds, d.rate_hz),
                    ..d
                }
            })))
        }
        HeadsetSpec::Replay(take) => {
            let speed = parse_speed(&cfg.replay_speed)?;
            let timing = replay_timing(take, speed, replay_start_ns).map_err(fail)?;
            Some(Box::new(
                crate::source::replay::ReplayHeadsetSource::open_with(take, timing)
                    .map_err(|e| fail(e.to_string()))?,
            ))
        }
        HeadsetSpec::Sim => {
            let actor = sim.ok_or_else(|| fail("no simulated actor".into()))?;
            Some(Box::new(crate::sim::SimHeadsetSource::new(actor.clone())))
        }
        HeadsetSpec::OpenXr { rate_hz } => Some(open_openxr(*rate_hz).map_err(fail)?),
    })
}

#[cfg(feature = "openxr")]
fn open_openxr(rate_hz: f64) -> Result<Box<dyn HeadsetSource>, String> {
    let cfg = crate::openxr::OpenXrConfig { rate_hz, ..crate::openxr::OpenXrConfig::default() };
    Ok(Box::new(crate::openxr::OpenXrHeadset::new(cfg)))
}

#[cfg(not(feature = "openxr"))]
fn open_openxr(_rate_hz: f64) -> Result<Box<dyn HeadsetSource>, String> {
    Err("this build has no OpenXR support; rebuild with the `openxr` feature \
         (`cargo build --release -p lingo --features openxr`) and install the loader \
         (Debian: apt-get install libopenxr-loader1)"
        .into())
}

fn sink_for(
    counters: Arc<SourceCounters>,
    route: TakeRoute,
) -> impl FnMut(SourceOutput) + Send + 'static {
    let mut headset_index = 0u64;
    move |out| {
        match &out {
            SourceOutput::Vicon(frame) => counters.on_item(u64::from(frame.frame_number)),
            SourceOutput::Headset(_) => {
                counters.on_item(headset_index);
                headset_index += 1;
            }
            SourceOutput::Status(kind) => counters.on_status(kind),
        }
        route.publish(out);
    }
}

/// Binds the control server's listener, returning it with the address it got.
async fn bind_control(
    bind: SocketAddr,
) -> Result<(tokio::net::TcpListener, SocketAddr), DaemonError> {
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .map_err(|source| DaemonError::Bind { addr: bind, source })?;
    let addr = listener.local_addr().map_err(|source| DaemonError::Bind { addr: bind, source })?;
    Ok((listener, addr))
}

/// The planner a daemon hands its session: the configured script, else the simulated
/// actor's own plan, else an empty script.
fn choose_planner(
    cfg: &DaemonConfig,
    sim: Option<&Arc<crate::sim::SimActor>>,
) -> Result<Box<dyn Planner>, DaemonError> {
    Ok(match (&cfg.planner, sim) {
        (Some(path), _) => Box::new(ScriptedPlanner::from_json_file(path)?),
        // The simulated actor performs its own plan: advances hand out its instructions.
        (None, Some(actor)) => Box::new(crate::sim::SimPlanner::new(actor)),
        (None, None) => Box::new(ScriptedPlanner::new(Vec::new())),
    })
}

/// The session's settings from the daemon's, with the simulated actor's scene, layout and
/// seed when a `sim` source runs.
fn session_config(
    cfg: &DaemonConfig,
    sim: Option<&Arc<crate::sim::SimActor>>,
    sources: Vec<SourceInfo>,
) -> SessionConfig {
    SessionConfig {
        takes_dir: cfg.takes_dir.clone(),
        scene_id: sim.map_or_else(|| cfg.scene_id.clone(), |a| a.scene_id().into()),
        actor_id: cfg.actor_id.clone(),
        // The simulated actor wears the built-in layout, whatever the default says.
        marker_layout: if sim.is_some()
            && cfg.marker_layout == DaemonConfig::default().marker_layout
        {
            lingo_body::MarkerLayout::builtin().name.clone()
        } else {
            cfg.marker_layout.clone()
        },
        sources,
        planner_seed: if sim.is_some() { cfg.sim_seed } else { 0 },
        recorder: cfg.recorder.to_recorder_config(),
        take_id_unix_ns: cfg.take_id_unix_ns,
    }
}

/// The daemon's session, with the answers a crashed predecessor gave (from its take's event
/// log) recovered, so that a console resending an unacknowledged mark does not record it
/// twice, and the automatic take started, if configured.
fn open_session(
    cfg: &DaemonConfig,
    session_cfg: SessionConfig,
    clock: &HostClock,
    planner: Box<dyn Planner>,
    route: &TakeRoute,
    broadcast: &broadcast::Sender<ServerMessage>,
) -> Result<Arc<Mutex<Session>>, DaemonError> {
    let session = Arc::new(Mutex::new(Session::new(
        session_cfg,
        clock.clone(),
        planner,
        route.clone(),
        broadcast.clone(),
    )));
    lock(&session).recover_answered();
    if let Some(name) = &cfg.auto_take {
        lock(&session).start_take(name, crate::session::DAEMON_ORIGIN)?;
    }
    Ok(session)
}

/// Starts the VR-to-VICON calibration, re-estimated continuously while a headset and markers
/// run; each estimate becomes the daemon's calibration (status, take manifests) and is
/// recorded in the running take as a `calibration_estimated` event.
fn start_live_calibration(session: &Mutex<Session>, route: &TakeRoute, marker_units: &str) {
    let frames =
        crate::live::spawn_live_aligner(lock(session).route().hub().subscribe(), 25_000_000, 1024);
    let vicon_to_m = if marker_units == "m" { 1.0 } else { 1e-3 };
    let route = route.clone();
    let spawned = crate::calibrate::spawn_live_calibration(
        frames,
        None,
        vicon_to_m,
        crate::calibrate::CalibratorConfig::default(),
        move |est| {
            route.accept_calibration(est);
        },
    );
    if let Err(err) = spawned {
        tracing::warn!(%err, "live calibration not started");
    }
}

/// Starts copying a replayed take's own events (instructions, marks) along its replayed
/// frames; `None` when the markers are not a replay.
fn start_event_replay(
    cfg: &DaemonConfig,
    marker_spec: &MarkerSpec,
    clock: &HostClock,
    session: &Mutex<Session>,
) -> Result<Option<tokio::task::JoinHandle<()>>, DaemonError> {
    let MarkerSpec::Replay(take) = marker_spec else {
        return Ok(None);
    };
    let replay = crate::replay_events::EventReplay::open(take, clock.now_ns()).map_err(|e| {
        DaemonError::Source { what: "markers", spec: cfg.markers.clone(), message: e.to_string() }
    })?;
    let route = lock(session).route().clone();
    let frames = route.hub().subscribe();
    Ok(Some(crate::replay_events::spawn_event_replay(replay, frames, route)))
}

/// Starts the marker source's runner thread and the headset's (if any), each counting what
/// it publishes into `route`; returns them with the flag that stops them.
fn start_sources(
    cfg: &DaemonConfig,
    markers: Box<dyn MarkerSource>,
    headset: Option<Box<dyn HeadsetSource>>,
    clock: &HostClock,
    route: &TakeRoute,
) -> (Vec<RunningSource>, Arc<AtomicBool>) {
    let stop_sources = Arc::new(AtomicBool::new(false));
    let runner_cfg = RunnerConfig {
        backoff_initial: Duration::from_millis(cfg.reconnect_initial_ms.max(1)),
        ..RunnerConfig::default()
    };
    let mut sources = Vec::new();
    let counters = Arc::new(SourceCounters::new(&markers.info().name));
    let thread = spawn_marker_source(
        markers,
        clock.clone(),
        sink_for(counters.clone(), route.clone()),
        runner_cfg.clone(),
        stop_sources.clone(),
    );
    sources.push(RunningSource { counters, thread });
    if let Some(h) = headset {
        let counters = Arc::new(SourceCounters::new(&h.info().name));
        let thread = spawn_headset_source(
            h,
            clock.clone(),
            sink_for(counters.clone(), route.clone()),
            runner_cfg,
            stop_sources.clone(),
        );
        sources.push(RunningSource { counters, thread });
    }
    (sources, stop_sources)
}

impl Daemon {
    /// Binds the server, writes the tokens file, opens and starts the sources (and the
    /// automatic take, if configured, before them).
    pub async fn start(cfg: DaemonConfig) -> Result<Daemon, DaemonError> {
        if cfg.markers.trim().is_empty() {
            return Err(DaemonError::NoMarkerSource);
        }
        let marker_spec: MarkerSpec = cfg.markers.parse()?;
        let headset_spec: HeadsetSpec = cfg.headset.parse()?;
        let sim = open_sim_actor(&cfg, &marker_spec, &headset_spec)?;
        let clock = HostClock::new();
        // Replays of a take start on one instant, a little ahead, for both streams.
        let replay_start = clock.now_ns() + REPLAY_LEAD_NS;
        let markers = open_marker_source(&cfg, &marker_spec, sim.as_ref(), replay_start)?;
        let headset = open_headset_source(&cfg, &headset_spec, sim.as_ref(), replay_start)?;
        let planner = choose_planner(&cfg, sim.as_ref())?;

        let (listener, addr) = bind_control(cfg.bind).await?;
        let tokens = Tokens::generate()?;
        let token_dir = cfg.token_path();
        tokens.write_dir(&token_dir)?;

        let marker_frame = markers.info().frame;
        let marker_units = markers.info().units;
        let infos: Vec<SourceInfo> =
            std::iter::once(markers.info()).chain(headset.as_ref().map(|h| h.info())).collect();
        let (broadcast, _) = broadcast::channel(BROADCAST_CAPACITY);
        let route = TakeRoute::new(clock.clone(), Hub::new(LIVE_CAPACITY), broadcast.clone());
        let session_cfg = session_config(&cfg, sim.as_ref(), infos);
        let session = open_session(&cfg, session_cfg, &clock, planner, &route, &broadcast)?;
        if headset.is_some() {
            start_live_calibration(&session, &route, &marker_units);
        }

        // The simulated actor's controller (before the sources start, so it sees frame 1).
        if cfg.sim_auto_advance
            && let Some(actor) = &sim
        {
            let frames = lock(&session).route().hub().subscribe();
            spawn_sim_controller(actor.clone(), frames, session.clone());
        }
        let event_replay = start_event_replay(&cfg, &marker_spec, &clock, &session)?;
        let (sources, stop_sources) = start_sources(&cfg, markers, headset, &clock, &route);

        let shared = Arc::new(ServerShared {
            tokens: tokens.clone(),
            session: session.clone(),
            broadcast,
            clock: clock.clone(),
            clients: Default::default(),
            limits: cfg.server.clone(),
        });
        let (stop_server, stop_rx) = watch::channel(false);
        let server = tokio::spawn(crate::control::serve(listener, shared.clone(), stop_rx));
        tracing::info!(%addr, "control server listening");
        Ok(Daemon {
            addr,
            token_dir,
            tokens,
            clock,
            session,
            shared,
            sources,
            stop_sources,
            stop_server,
            server,
            exit_when_sources_end: cfg.exit_when_sources_end,
            marker_frame,
            event_replay,
        })
    }

    /// The bound address of the control server.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The tokens directory (one `<role>.token` file per role).
    pub fn token_dir(&self) -> &Path {
        &self.token_dir
    }

    /// The tokens file of one role, the one to give that role's console.
    pub fn token_file(&self, role: lingo_schemas::Role) -> PathBuf {
        crate::control::auth::role_file(&self.token_dir, role)
    }

    /// The host clock every stream and event of this daemon is stamped on.
    pub fn clock(&self) -> &HostClock {
        &self.clock
    }

    /// The role tokens.
    pub fn tokens(&self) -> &Tokens {
        &self.tokens
    }

    /// The session (for in-process control, e.g. a replay's automatic take).
    pub fn session(&self) -> Arc<Mutex<Session>> {
        self.session.clone()
    }

    /// A live consumer of every source item (frames, samples, status) from now on; one that
    /// falls behind loses the oldest items and never stalls a source.
    pub fn subscribe_live(&self) -> broadcast::Receiver<Arc<SourceOutput>> {
        lock(&self.session).route().hub().subscribe()
    }

    /// Every message the daemon broadcasts to the consoles from now on (status at 10 Hz,
    /// recorded events), as a console would receive them.
    pub fn subscribe_messages(&self) -> broadcast::Receiver<ServerMessage> {
        self.shared.broadcast.subscribe()
    }

    /// VICON frames paired with the headset pose at each frame's capture time (slerp), for
    /// live views; waits at most 25 ms for the headset sample after a frame.
    pub fn subscribe_aligned(&self) -> broadcast::Receiver<Arc<crate::live::LiveFrame>> {
        crate::live::spawn_live_aligner(self.subscribe_live(), 25_000_000, 1024)
    }

    /// The status report now (sources with their rates over `rates`).
    fn status(&self, rates: &[f64], live: Option<Box<LiveView>>) -> ServerMessage {
        let session = lock(&self.session);
        let (take, recorder) = session.status();
        ServerMessage::Status(lingo_schemas::control::StatusReport {
            host_ns: self.clock.now_ns(),
            take,
            sources: self
                .sources
                .iter()
                .zip(rates.iter().copied().chain(std::iter::repeat(0.0)))
                .map(|(s, r)| s.counters.snapshot(r))
                .collect(),
            recorder,
            instruction: session.current_instruction().cloned(),
            calibration: session.route().calibration(),
            clients: self.shared.clients.load(Ordering::Relaxed),
            instructions_total: session.instructions_total(),
            live,
        })
    }

    /// Broadcasts status at 10 Hz until `shutdown` resolves (or every source ended, when so
    /// configured); then stops the take, the sources and the server.
    pub async fn run(
        mut self,
        shutdown: impl Future<Output = ()>,
    ) -> Result<DaemonReport, DaemonError> {
        tokio::pin!(shutdown);
        let mut ticker = tokio::time::interval(STATUS_PERIOD);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        // (host time, received count) per source over the last second, for the rates.
        let mut history: Vec<VecDeque<(i64, u64)>> = vec![VecDeque::new(); self.sources.len()];
        // The newest frame and pose, for the consoles' top-down views.
        let mut live_rx = self.subscribe_live();
        let mut live = LiveTracker::new(self.marker_frame.clone());
        loop {
            tokio::select! {
                () = &mut shutdown => break,
                _ = ticker.tick() => {
                    let now = self.clock.now_ns();
                    let mut rates = Vec::with_capacity(self.sources.len());
                    for (s, h) in self.sources.iter().zip(history.iter_mut()) {
                        let n = s.counters.received.load(Ordering::Relaxed);
                        h.push_back((now, n));
                        while h.len() > 11 {
                            h.pop_front();
                        }
                        let rate = match (h.front(), h.back()) {
                            (Some(&(t0, n0)), Some(&(t1, n1))) if t1 > t0 => {
                                (n1 - n0) as f64 * 1e9 / (t1 - t0) as f64
                            }
                            _ => 0.0,
                        };
                        rates.push(rate);
                    }
                    live.drain(&mut live_rx);
                    let _ = self.shared.broadcast.send(self.status(&rates, live.view()));
                    if self.exit_when_sources_end
                        && self.sources.iter().all(|s| s.thread.is_finished())
                    {
                        tracing::info!("every source ended");
                        // The replayed events of the last frames, before the take stops.
                        if let Some(task) = self.event_replay.take() {
                            let _ = tokio::time::timeout(EVENT_REPLAY_DRAIN, task).await;
                        }
                        break;
                    }
                }
            }
        }
        // Joining the sources and stopping the take block (joins, fsyncs): not on the runtime.
        match tokio::task::spawn_blocking(move || self.shutdown()).await {
            Ok(report) => report,
            Err(e) => Err(DaemonError::Shutdown(e.to_string())),
        }
    }

    fn shutdown(self) -> Result<DaemonReport, DaemonError> {
        self.stop_sources.store(true, Ordering::Relaxed);
        let mut finals = Vec::new();
        for s in self.sources {
            if s.thread.join().is_err() {
                tracing::error!(source = s.counters.name, "source thread panicked");
            }
            finals.push(s.counters.snapshot(0.0));
        }
        let result = {
            let mut session = lock(&self.session);
            if session.running_take().is_some() {
                session.stop_take(crate::session::DAEMON_ORIGIN).map(|_| ())
            } else {
                Ok(())
            }
        };
        let _ = self.stop_server.send(true);
        self.server.abort();
        let takes = lock(&self.session).finished_takes().to_vec();
        result?;
        Ok(DaemonReport { addr: self.addr, takes, sources: finals })
    }
}

/// Keeps the newest marker frame and headset sample of the live stream, for the status
/// report's [`LiveView`].
struct LiveTracker {
    marker_frame: String,
    frame: Option<Arc<SourceOutput>>,
    headset: Option<Arc<SourceOutput>>,
}

impl LiveTracker {
    fn new(marker_frame: String) -> LiveTracker {
        LiveTracker { marker_frame, frame: None, headset: None }
    }

    /// Takes everything queued, keeping the newest of each kind (a lag only skips older ones).
    fn drain(&mut self, rx: &mut broadcast::Receiver<Arc<SourceOutput>>) {
        loop {
            match rx.try_recv() {
                Ok(item) => match &*item {
                    SourceOutput::Vicon(_) => self.frame = Some(item),
                    SourceOutput::Headset(_) => self.headset = Some(item),
                    SourceOutput::Status(_) => {}
                },
                Err(broadcast::error::TryRecvError::Lagged(_)) => continue,
                Err(_) => break,
            }
        }
    }

    fn view(&self) -> Option<Box<LiveView>> {
        if self.frame.is_none() && self.headset.is_none() {
            return None;
        }
        let markers = match self.frame.as_deref() {
            Some(SourceOutput::Vicon(f)) => f
                .subjects
                .iter()
                .flat_map(|s| s.markers.iter())
                .filter(|m| !m.occluded && m.xyz.iter().all(|c| c.is_finite()))
                .map(|m| LiveMarker {
                    name: m.name.clone(),
                    xyz: [m.xyz[0] as f32, m.xyz[1] as f32, m.xyz[2] as f32],
                })
                .collect(),
            _ => Vec::new(),
        };
        let headset = match self.headset.as_deref() {
            Some(SourceOutput::Headset(h)) => Some(LivePose {
                position: h.position,
                orientation_xyzw: h.orientation_xyzw,
                tracked: h.flags.position_tracked && h.flags.orientation_tracked,
            }),
            _ => None,
        };
        Some(Box::new(LiveView { marker_frame: self.marker_frame.clone(), markers, headset }))
    }
}

fn lock(session: &Mutex<Session>) -> std::sync::MutexGuard<'_, Session> {
    // A poisoned lock means a console handler panicked; stopping the take cleanly matters more.
    session.lock().unwrap_or_else(|p| p.into_inner())
}

/// Starts the daemon, prints `listening ws://ADDR` and `tokens DIR` (one line each, for
/// consoles and scripts) and runs it until `shutdown` resolves.
pub async fn run_daemon(
    cfg: DaemonConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<DaemonReport, DaemonError> {
    let daemon = Daemon::start(cfg).await?;
    // A closed stdout (its reader gone) must not stop a recording: write errors are ignored.
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "listening ws://{}", daemon.addr());
    let _ = writeln!(out, "tokens {}", daemon.token_dir().display());
    if let Some((take_id, dir)) = lock(&daemon.session).running_take() {
        let _ = writeln!(out, "take {take_id} {}", dir.display());
    }
    let _ = out.flush();
    drop(out);
    daemon.run(shutdown).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vicon_spec_parses_and_without_the_feature_says_how_to_enable_it() {
        assert_eq!(
            "vicon:10.0.0.5:801?mode=pull".parse::<MarkerSpec>().unwrap(),
            MarkerSpec::Vicon("10.0.0.5:801?mode=pull".into())
        );
        assert!("vicon:".parse::<MarkerSpec>().is_err());
        let opened = open_marker_source(
            &DaemonConfig::default(),
            &MarkerSpec::Vicon("localhost".into()),
            None,
            0,
        );
        #[cfg(not(feature = "vicon"))]
        {
            let err = opened.err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("--features vicon"), "{err}");
            assert!(err.contains("scripts/build-vicon-sdk"), "{err}");
        }
        #[cfg(feature = "vicon")]
        assert!(opened.is_ok(), "the source opens lazily; it connects in the runner");
    }

    #[test]
    fn specs_parse_and_bad_ones_name_the_forms() {
        assert_eq!(
            "synthetic".parse::<MarkerSpec>().unwrap(),
            MarkerSpec::Synthetic { rate_hz: 240.0 }
        );
        assert_eq!(
            "synthetic:2000".parse::<MarkerSpec>().unwrap(),
            MarkerSpec::Synthetic { rate_hz: 2000.0 }
        );
        assert_eq!(
            "csm:/a/b.csm".parse::<MarkerSpec>().unwrap(),
            MarkerSpec::Csm("/a/b.csm".into())
        );
        assert_eq!("replay:t".parse::<MarkerSpec>().unwrap(), MarkerSpec::Replay("t".into()));
        let err = "synthetic:-3".parse::<MarkerSpec>().unwrap_err().to_string();
        assert!(err.contains("synthetic[:RATE_HZ]"), "{err}");
        assert!("teleport:x".parse::<MarkerSpec>().is_err());
        assert_eq!("sim".parse::<MarkerSpec>().unwrap(), MarkerSpec::Sim { scene: None });
        assert_eq!(
            "sim:bedroom".parse::<MarkerSpec>().unwrap(),
            MarkerSpec::Sim { scene: Some("bedroom".into()) }
        );
        assert_eq!("sim".parse::<HeadsetSpec>().unwrap(), HeadsetSpec::Sim);
        assert_eq!("none".parse::<HeadsetSpec>().unwrap(), HeadsetSpec::None);
        assert_eq!("replay:t".parse::<HeadsetSpec>().unwrap(), HeadsetSpec::Replay("t".into()));
        assert!("hologram".parse::<HeadsetSpec>().is_err());
        assert_eq!(parse_speed("max").unwrap(), ReplaySpeed::Max);
        assert_eq!(parse_speed("4").unwrap(), ReplaySpeed::Factor(4.0));
        assert!(parse_speed("0").is_err());
    }

    #[test]
    fn config_defaults_to_loopback_and_files_override() {
        let d = DaemonConfig::default();
        assert!(d.bind.ip().is_loopback());
        let dir = tempfile::tempdir().unwrap();
        let toml_path = dir.path().join("c.toml");
        std::fs::write(
            &toml_path,
            "markers = \"synthetic:100\"\n[recorder]\nflush_interval_ms = 20\n",
        )
        .unwrap();
        let c = DaemonConfig::load(&toml_path).unwrap();
        assert_eq!(c.markers, "synthetic:100");
        assert_eq!(c.recorder.flush_interval_ms, 20);
        assert_eq!(c.bind, d.bind);
        let json_path = dir.path().join("c.json");
        std::fs::write(&json_path, r#"{"headset": "none", "colour": 3}"#).unwrap();
        let err = DaemonConfig::load(&json_path).unwrap_err().to_string();
        assert!(err.contains("c.json") && err.contains("colour"), "{err}");
        assert_eq!(c.token_path(), PathBuf::from("takes/tokens"));
        let sim_path = dir.path().join("s.toml");
        std::fs::write(&sim_path, "markers = \"sim\"\n[sim]\nnoise_mm = 2.5\n").unwrap();
        let s = DaemonConfig::load(&sim_path).unwrap();
        assert_eq!(s.sim.noise_mm, 2.5);
        assert_eq!(s.sim.marker_rate_hz, crate::sim::SimSettings::default().marker_rate_hz);
        let applied = s.sim.apply(crate::sim::SimConfig::default());
        assert_eq!(applied.noise_mm, 2.5);
        assert_eq!(applied.look_around_deg, 0.0);
        assert!(applied.motion_dir.is_some(), "captured gait by default");
        // The look-around and the procedural gait (no clip directories) for a calibration run.
        std::fs::write(&sim_path, "[sim]\nlook_around_deg = 20.0\ncaptured_gait = false\n")
            .unwrap();
        let s = DaemonConfig::load(&sim_path).unwrap();
        let applied = s.sim.apply(crate::sim::SimConfig::default());
        assert_eq!(applied.look_around_deg, 20.0);
        assert!(applied.motion_dir.is_none() && applied.deepmimic_dir.is_none());
    }
}
