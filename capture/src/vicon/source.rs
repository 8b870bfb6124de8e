//! The VICON marker source: a dedicated thread owns the SDK client, blocks in `GetFrame` and
//! hands frames to [`MarkerSource::next_frame`] through a bounded queue. Names are cached and
//! refreshed when the subjects, markers or segments change; occlusion flags and the total
//! latency travel with each frame. Capture times come from the frame number and frame rate
//! fitted to the receive times ([`FrameClock`], the SDK latency as the prior), one fit kept
//! across reconnects; a frame-number reset restarts it and is recorded as a note event. A
//! lost connection surfaces as [`SourceError::Disconnected`], so the runner reconnects with
//! backoff and emits source down and up; gaps in frame numbers become gap events in the
//! runner.

use std::ffi::{CStr, CString};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};
use lingo_schemas::{
    EventKind, LabeledMarker, SegmentPose, SourceInfo, SourceKind, SubjectFrame, TimecodeStandard,
    ViconFrame, ViconTimecode,
};

use crate::clock::HostClock;
use crate::frame_clock::FrameClock;
use crate::source::{MarkerSource, SourceError};
use crate::vicon::client::{Client, Direction, ResultCode, StreamMode, ViconError};

/// How to reach and read a DataStream server.
#[derive(Debug, Clone, PartialEq)]
pub struct ViconConfig {
    /// `host[:port]`; the SDK's default port is 801.
    pub host: String,
    /// ServerPush (default) or ClientPull.
    pub mode: StreamMode,
    /// Frames queued between the SDK thread and the consumer (the SDK thread waits when full).
    pub queue_frames: usize,
    /// Frames the SDK itself buffers between `GetFrame` calls.
    pub sdk_buffer_frames: u32,
    /// Ask for segment poses.
    pub segments: bool,
    /// Ask for unlabeled markers.
    pub unlabeled: bool,
    /// A server silent this long counts as lost: the source reports it down and the runner
    /// reconnects (and can stop, which a source blocked forever would not let it do).
    pub silence_timeout: Duration,
}

impl ViconConfig {
    /// ServerPush from `host`, segments and unlabeled markers on.
    pub fn new(host: &str) -> ViconConfig {
        ViconConfig {
            host: host.into(),
            mode: StreamMode::ServerPush,
            queue_frames: 1024,
            sdk_buffer_frames: 64,
            segments: true,
            unlabeled: true,
            silence_timeout: Duration::from_secs(2),
        }
    }

    /// Parses `HOST[:PORT][?mode=push|pull|prefetch]`.
    pub fn parse(spec: &str) -> Result<ViconConfig, String> {
        let (host, query) = match spec.split_once('?') {
            Some((h, q)) => (h, Some(q)),
            None => (spec, None),
        };
        if host.is_empty() {
            return Err("empty host (expected HOST[:PORT][?mode=push|pull])".into());
        }
        let mut cfg = ViconConfig::new(host);
        for kv in query.into_iter().flat_map(|q| q.split('&')) {
            match kv.split_once('=') {
                Some(("mode", "push")) => cfg.mode = StreamMode::ServerPush,
                Some(("mode", "pull")) => cfg.mode = StreamMode::ClientPull,
                Some(("mode", "prefetch")) => cfg.mode = StreamMode::ClientPullPreFetch,
                _ => {
                    return Err(format!(
                        "unknown option '{kv}' (expected mode=push|pull|prefetch)"
                    ));
                }
            }
        }
        Ok(cfg)
    }
}

enum Msg {
    /// A frame and the SDK's own network-transit share of its `latency_s`, s.
    Frame(Box<ViconFrame>, f64),
    Lost(String),
}

/// Cached names of one subject, as C strings for the SDK's lookups.
#[derive(Debug, Clone, PartialEq)]
struct SubjectNames {
    name: String,
    c_name: CString,
    markers: Vec<(String, CString)>,
    segments: Vec<(String, CString)>,
}

/// The SDK thread's state: the client and the name cache.
struct Reader {
    client: Client,
    cfg: ViconConfig,
    names: Vec<SubjectNames>,
    name_refreshes: u64,
    last_frame: Option<u32>,
}

fn c(text: &str) -> CString {
    // Names come from the SDK's own NUL-terminated buffers, so they hold no NUL; fall back
    // to an empty name (the lookup then fails with a clear SDK error) if one ever does.
    CString::new(text).unwrap_or_default()
}

impl Reader {
    fn open(cfg: &ViconConfig) -> Result<Reader, ViconError> {
        let mut client = Client::new()?;
        client.connect(&cfg.host)?;
        client.enable_marker_data()?;
        if cfg.segments {
            client.enable_segment_data()?;
        }
        if cfg.unlabeled {
            client.enable_unlabeled_marker_data()?;
        }
        client.set_axis_mapping(Direction::Forward, Direction::Left, Direction::Up)?;
        client.set_buffer_size(cfg.sdk_buffer_frames);
        client.set_stream_mode(cfg.mode)?;
        Ok(Reader {
            client,
            cfg: cfg.clone(),
            names: Vec::new(),
            name_refreshes: 0,
            last_frame: None,
        })
    }

    /// Whether the cached names still match the frame (counts and names, cheaply).
    fn names_current(&self) -> Result<bool, ViconError> {
        let n = self.client.subject_count()? as usize;
        if n != self.names.len() {
            return Ok(false);
        }
        for (i, s) in self.names.iter().enumerate() {
            if self.client.subject_name(i as u32)? != s.name
                || self.client.marker_count(&s.c_name)? as usize != s.markers.len()
                || (self.cfg.segments
                    && self.client.segment_count(&s.c_name)? as usize != s.segments.len())
            {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn refresh_names(&mut self) -> Result<(), ViconError> {
        let n = self.client.subject_count()?;
        let mut names = Vec::with_capacity(n as usize);
        for i in 0..n {
            let name = self.client.subject_name(i)?;
            let c_name = c(&name);
            let markers = (0..self.client.marker_count(&c_name)?)
                .map(|m| self.client.marker_name(&c_name, m).map(|s| (s.clone(), c(&s))))
                .collect::<Result<Vec<_>, _>>()?;
            let segments = if self.cfg.segments {
                (0..self.client.segment_count(&c_name)?)
                    .map(|g| self.client.segment_name(&c_name, g).map(|s| (s.clone(), c(&s))))
                    .collect::<Result<Vec<_>, _>>()?
            } else {
                Vec::new()
            };
            names.push(SubjectNames { name, c_name, markers, segments });
        }
        self.names = names;
        self.name_refreshes += 1;
        Ok(())
    }

    /// Reads the current frame out of the SDK, refreshing the name cache first when the
    /// subject list or a count changed, and again (once) when a cached name is refused (a
    /// rename that kept the counts).
    fn frame(&mut self, host_receive_ns: i64) -> Result<ViconFrame, ViconError> {
        if !self.names_current()? {
            self.refresh_names()?;
        }
        match self.read(host_receive_ns) {
            Err(ViconError::Sdk {
                code:
                    ResultCode::InvalidSubjectName
                    | ResultCode::InvalidMarkerName
                    | ResultCode::InvalidSegmentName
                    | ResultCode::InvalidIndex,
                ..
            }) => {
                self.refresh_names()?;
                self.read(host_receive_ns)
            }
            other => other,
        }
    }

    /// The SDK's own estimate of the network transit in the current frame's total latency
    /// (its "Network Transmission" sample), s; 0 when it sends none.
    fn network_share(&self) -> f64 {
        self.client.latency_sample(NETWORK_SAMPLE).unwrap_or(0.0)
    }

    /// Reads the current frame with the cached names.
    fn read(&self, host_receive_ns: i64) -> Result<ViconFrame, ViconError> {
        let cl = &self.client;
        let frame_number = cl.frame_number()?;
        let latency_s = cl.latency_total()?;
        let timecode = cl.timecode().ok().and_then(|t| {
            let standard = *TimecodeStandard::ALL.get(t.standard as usize)?;
            (standard != TimecodeStandard::None).then_some(ViconTimecode {
                hours: t.hmsf[0],
                minutes: t.hmsf[1],
                seconds: t.hmsf[2],
                frames: t.hmsf[3],
                sub_frame: t.hmsf[4],
                field_flag: t.field_flag,
                standard,
                sub_frames_per_frame: t.sub_frames_per_frame,
                user_bits: t.user_bits,
            })
        });
        let mut subjects = Vec::with_capacity(self.names.len());
        for s in &self.names {
            let mut markers = Vec::with_capacity(s.markers.len());
            for (name, cn) in &s.markers {
                let (xyz, occluded) = cl.marker_global_translation(&s.c_name, cn)?;
                markers.push(LabeledMarker { name: name.clone(), xyz, occluded });
            }
            let mut segments = Vec::with_capacity(s.segments.len());
            for (name, cn) in &s.segments {
                let (translation, t_occ) = cl.segment_global_translation(&s.c_name, cn)?;
                let (rotation_xyzw, r_occ) =
                    cl.segment_global_rotation_quaternion(&s.c_name, cn)?;
                segments.push(SegmentPose {
                    name: name.clone(),
                    translation,
                    rotation_xyzw,
                    occluded: t_occ || r_occ,
                });
            }
            subjects.push(SubjectFrame { name: s.name.clone(), markers, segments });
        }
        let unlabeled_markers = if self.cfg.unlabeled {
            (0..cl.unlabeled_marker_count()?)
                .map(|i| cl.unlabeled_marker_translation(i))
                .collect::<Result<Vec<_>, _>>()?
        } else {
            Vec::new()
        };
        Ok(ViconFrame {
            frame_number,
            // The SDK reports 0 when the server sends no hardware frame number.
            hardware_frame_number: cl.hardware_frame_number().ok().filter(|h| *h != 0),
            frame_rate_hz: cl.frame_rate()?,
            timecode,
            host_receive_ns,
            // The prior; `next_frame` replaces it with the clock fit's stamp.
            est_capture_ns: ViconFrame::estimate_capture_ns(host_receive_ns, latency_s),
            latency_s,
            subjects,
            unlabeled_markers,
        })
    }

    /// The SDK thread: `GetFrame` until the connection drops or `stop` is set.
    fn run(mut self, clock: HostClock, tx: Sender<Msg>, stop: Arc<AtomicBool>) {
        let started_ns = clock.now_ns();
        let mut settled = false;
        let lost = loop {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            match self.client.get_frame() {
                Ok(()) => {}
                Err(ViconError::Sdk { code: ResultCode::NoFrame, .. }) => {
                    if self.client.is_connected() {
                        continue;
                    }
                    break "connection lost (no frame and not connected)".to_string();
                }
                Err(ViconError::Sdk { code: ResultCode::NotConnected, .. }) => {
                    break "connection lost".to_string();
                }
                Err(e) => break e.to_string(),
            }
            let receive = clock.now_ns();
            match self.frame(receive) {
                Ok(f) => {
                    if self.last_frame == Some(f.frame_number) {
                        continue; // ClientPull can return the same frame twice
                    }
                    if !settled {
                        if carries_no_data(&f) && receive - started_ns < SETTLE_NS {
                            tracing::debug!(frame = f.frame_number, "vicon: frame before its data");
                            continue;
                        }
                        settled = true;
                    }
                    self.last_frame = Some(f.frame_number);
                    let network_s = self.network_share();
                    if tx.send(Msg::Frame(Box::new(f), network_s)).is_err() {
                        return; // the source was dropped
                    }
                }
                Err(ViconError::Sdk { code: ResultCode::NotConnected, .. }) => {
                    break "connection lost while reading a frame".to_string();
                }
                Err(e) => {
                    // A name that vanished between the count and the lookup: refresh and go on.
                    tracing::warn!(err = %e, "vicon: frame skipped");
                    self.names.clear();
                }
            }
        };
        tracing::debug!(refreshes = self.name_refreshes, "vicon: SDK thread ends");
        let _ = tx.send(Msg::Lost(lost));
    }
}

/// How long after a (re)connect frames without any subject or marker are taken as sent
/// before the server had the client's data request (the SDK sends it lazily), and skipped;
/// after that an empty frame is an empty scene and is delivered.
const SETTLE_NS: i64 = 500_000_000;

/// The latency sample the SDK adds itself: its estimate of the network transit, which on a
/// loaded client host runs higher than the frame's real transit.
const NETWORK_SAMPLE: &CStr = c"Network Transmission";

/// Whether a frame has no subject and no unlabeled marker.
fn carries_no_data(f: &ViconFrame) -> bool {
    f.subjects.is_empty() && f.unlabeled_markers.is_empty()
}

/// A VICON DataStream marker source (ServerPush or ClientPull) through the real SDK.
pub struct ViconMarkerSource {
    cfg: ViconConfig,
    rx: Option<Receiver<Msg>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    rate_hz: Option<f64>,
    timing: FrameClock,
    events: Vec<EventKind>,
}

impl std::fmt::Debug for ViconMarkerSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViconMarkerSource").field("cfg", &self.cfg).finish()
    }
}

impl ViconMarkerSource {
    /// A source for `cfg`; nothing connects until [`MarkerSource::connect`].
    pub fn new(cfg: ViconConfig) -> ViconMarkerSource {
        ViconMarkerSource {
            cfg,
            rx: None,
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            rate_hz: None,
            timing: FrameClock::default(),
            events: Vec::new(),
        }
    }

    fn name(&self) -> String {
        format!("vicon:{}", self.cfg.host)
    }

    fn close(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.rx = None; // unblocks a full queue
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    fn lost(&self, reason: String) -> SourceError {
        SourceError::Disconnected { source_name: self.name(), reason }
    }
}

impl Drop for ViconMarkerSource {
    fn drop(&mut self) {
        self.close();
    }
}

impl ViconMarkerSource {
    /// The current capture-time fit (offset, drift, spread), once enough frames arrived.
    pub fn clock_fit(&self) -> Option<&crate::align::ClockFitResult> {
        self.timing.fit()
    }
}

impl MarkerSource for ViconMarkerSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.name(),
            kind: SourceKind::Vicon,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: self.rate_hz,
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.close();
        let reader = Reader::open(&self.cfg).map_err(|e| {
            let hint = match e {
                ViconError::Sdk { code: ResultCode::ClientConnectionFailed, .. } => {
                    " (is a DataStream server, e.g. `lingo vicon-emu`, listening there?)"
                }
                _ => "",
            };
            self.lost(format!("cannot connect to {}: {e}{hint}", self.cfg.host))
        })?;
        let (tx, rx) = bounded(self.cfg.queue_frames.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        self.stop = stop.clone();
        let clock = clock.clone();
        let thread = std::thread::Builder::new()
            .name("vicon-sdk".into())
            .spawn(move || reader.run(clock, tx, stop))
            .map_err(|e| self.lost(format!("cannot start the SDK thread: {e}")))?;
        self.thread = Some(thread);
        self.rx = Some(rx);
        Ok(())
    }

    fn next_frame(&mut self, _clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        let Some(rx) = &self.rx else {
            return Err(self.lost("not connected".into()));
        };
        match rx.recv_timeout(self.cfg.silence_timeout) {
            Ok(Msg::Frame(mut f, network_s)) => {
                if f.frame_rate_hz > 0.0 {
                    self.rate_hz = Some(f.frame_rate_hz);
                }
                let network_s = network_s.clamp(0.0, f.latency_s.max(0.0));
                f.est_capture_ns = self.timing.stamp_split(
                    f.frame_number,
                    f.frame_rate_hz,
                    f.host_receive_ns,
                    f.latency_s - network_s,
                    network_s,
                );
                let name = self.name();
                self.events.extend(
                    self.timing
                        .take_events()
                        .into_iter()
                        .map(|e| EventKind::Note { text: e.describe(&name) }),
                );
                Ok(Some(*f))
            }
            Ok(Msg::Lost(reason)) => {
                self.close();
                Err(self.lost(reason))
            }
            Err(RecvTimeoutError::Timeout) => {
                let secs = self.cfg.silence_timeout.as_secs_f64();
                self.close();
                Err(self.lost(format!("no frame for {secs:.1} s")))
            }
            Err(RecvTimeoutError::Disconnected) => {
                self.close();
                Err(self.lost("SDK thread ended".into()))
            }
        }
    }

    fn take_events(&mut self) -> Vec<EventKind> {
        std::mem::take(&mut self.events)
    }
}
