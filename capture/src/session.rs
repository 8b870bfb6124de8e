//! The capture session: takes (start, stop, one directory and one recorder each), the
//! instruction sequence from a [`Planner`], and what every accepted console message does.
//!
//! The session is plain synchronous state behind a mutex; the control server calls
//! [`Session::handle`] for each parsed message and sends the replies it returns, while
//! broadcasts (instructions, recorded events) go to every console through the broadcast
//! channel given at construction. Frames reach the running take's recorder through a
//! [`TakeRoute`], which the daemon's source sinks share.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use lingo_planner::Planner;
use lingo_schemas::control::{RecorderStatus, TakeStatus};
use lingo_schemas::{
    ActorInfo, ClientBody, ClientMessage, ErrorCode, EventKind, Instruction, Role, SCHEMA_VERSION,
    ServerMessage, SessionEvent, SourceInfo, SourceKind, TakeManifest,
};
use tokio::sync::broadcast;

use crate::clock::HostClock;
use crate::hub::{Hub, RecordSink};
use crate::recorder::{Recorder, RecorderConfig, RecorderHandle};
use crate::source::runner::SourceOutput;

/// Origin of events the daemon itself writes (instruction shown, take start/stop).
pub const DAEMON_ORIGIN: &str = "daemon";

/// How many upcoming instructions the `instruction` message lists.
pub const UPCOMING_SHOWN: usize = 3;

/// Why a take could not start or stop.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A take runs already.
    #[error("take {0} is running; stop it first")]
    TakeRunning(String),
    /// No take runs.
    #[error("no take is running")]
    NoTake,
    /// The take directory could not be made.
    #[error("creating take directory {dir}: {source}")]
    Io {
        /// The directory.
        dir: String,
        /// The error.
        source: std::io::Error,
    },
    /// The recorder failed to start or stop.
    #[error("recorder of take {take_id}: {message}")]
    Recorder {
        /// The take.
        take_id: String,
        /// What failed.
        message: String,
    },
}

/// What a take's manifest says beyond its id and times.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// Directory holding one sub-directory per take.
    pub takes_dir: PathBuf,
    /// Scene shown in the headset.
    pub scene_id: String,
    /// Pseudonymous actor id.
    pub actor_id: String,
    /// Marker layout name.
    pub marker_layout: String,
    /// Sources recorded (the console source is added by the session).
    pub sources: Vec<SourceInfo>,
    /// Seed of the planner, for the manifest.
    pub planner_seed: u64,
    /// Recorder settings of every take.
    pub recorder: RecorderConfig,
}

/// The way from source threads to the running take's recorder and to live consumers: the
/// daemon's [`Hub`] (fan-out, never blocking a source), with a [`TakeSink`] attached to it
/// while a take runs, plus the event id counter shared by every writer of events. Cheap to
/// clone.
#[derive(Clone)]
pub struct TakeRoute {
    hub: Hub,
    handle: Arc<Mutex<Option<RecorderHandle>>>,
    ids: Arc<AtomicU64>,
    clock: HostClock,
    broadcast: broadcast::Sender<ServerMessage>,
}

/// The recorder of a running take as the hub's [`RecordSink`]: frames and samples go to its
/// queues as they are; source status items become events (origin = the source's name, a fresh
/// id, stamped now) that are recorded and shown to the consoles.
pub struct TakeSink {
    handle: RecorderHandle,
    ids: Arc<AtomicU64>,
    clock: HostClock,
    broadcast: broadcast::Sender<ServerMessage>,
}

impl RecordSink for TakeSink {
    fn offer(&self, item: SourceOutput) -> bool {
        match item {
            SourceOutput::Vicon(f) => self.handle.record_vicon(f).is_ok(),
            SourceOutput::Headset(s) => self.handle.record_headset(s).is_ok(),
            SourceOutput::Status(kind) => {
                let event = crate::hub::status_event(kind, &self.ids, &self.clock);
                let ok = self.handle.record_event(event.clone()).is_ok();
                let _ = self.broadcast.send(ServerMessage::Event { event });
                ok
            }
        }
    }
}

impl TakeRoute {
    /// A route over `hub` with no take attached; recorded events are also sent on `broadcast`.
    pub fn new(
        clock: HostClock,
        hub: Hub,
        broadcast: broadcast::Sender<ServerMessage>,
    ) -> TakeRoute {
        TakeRoute {
            hub,
            handle: Arc::new(Mutex::new(None)),
            ids: Arc::new(AtomicU64::new(1)),
            clock,
            broadcast,
        }
    }

    /// The hub the sources publish to.
    pub fn hub(&self) -> &Hub {
        &self.hub
    }

    fn current(&self) -> Option<RecorderHandle> {
        // A poisoned lock only means a panicking holder; the handle inside is still valid.
        self.handle.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    fn set(&self, handle: Option<RecorderHandle>) {
        match &handle {
            Some(h) => self.hub.set_recorder(Arc::new(TakeSink {
                handle: h.clone(),
                ids: self.ids.clone(),
                clock: self.clock.clone(),
                broadcast: self.broadcast.clone(),
            })),
            None => {
                self.hub.clear_recorder();
            }
        }
        *self.handle.lock().unwrap_or_else(|p| p.into_inner()) = handle;
    }

    /// Whether a take is attached.
    pub fn is_recording(&self) -> bool {
        self.handle.lock().unwrap_or_else(|p| p.into_inner()).is_some()
    }

    /// A fresh event id (unique over the daemon's life, hence within a take).
    pub fn next_event_id(&self) -> u64 {
        self.ids.fetch_add(1, Ordering::Relaxed)
    }

    /// Publishes a source item: to the running take, if any, and to live consumers.
    pub fn publish(&self, item: SourceOutput) {
        self.hub.publish(item);
    }

    /// Records an event stamped now with a fresh id, if a take runs; returns it.
    pub fn record_event(&self, origin: &str, kind: EventKind) -> Option<SessionEvent> {
        let h = self.current()?;
        let event = SessionEvent {
            id: self.next_event_id(),
            host_ns: self.clock.now_ns(),
            origin: origin.to_string(),
            kind,
        };
        let _ = h.record_event(event.clone());
        Some(event)
    }

    /// Records an event stamped `host_ns` (not now) with a fresh id, if a take runs, and sends
    /// it to the consoles; returns it. A replay's copied events are stamped this way.
    pub fn record_event_at(
        &self,
        host_ns: i64,
        origin: &str,
        kind: EventKind,
    ) -> Option<SessionEvent> {
        let h = self.current()?;
        let event =
            SessionEvent { id: self.next_event_id(), host_ns, origin: origin.to_string(), kind };
        let _ = h.record_event(event.clone());
        let _ = self.broadcast.send(ServerMessage::Event { event: event.clone() });
        Some(event)
    }

    /// Records an event built by the caller (id and stamp already set).
    fn record_prepared(&self, event: SessionEvent) -> bool {
        match self.current() {
            Some(h) => {
                let _ = h.record_event(event);
                true
            }
            None => false,
        }
    }
}

/// A take that ran and stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct FinishedTake {
    /// Take id.
    pub take_id: String,
    /// Its directory.
    pub dir: PathBuf,
}

struct ActiveTake {
    take_id: String,
    name: String,
    dir: PathBuf,
    started_host_ns: i64,
    recorder: Recorder,
    handle: RecorderHandle,
}

/// The answer remembered for a (client, message id), replayed to a resend.
#[derive(Debug, Clone)]
struct Answered {
    event_id: Option<u64>,
    take_id: Option<String>,
}

/// The state of one capture session.
pub struct Session {
    cfg: SessionConfig,
    clock: HostClock,
    planner: Box<dyn Planner>,
    current: Option<Instruction>,
    take: Option<ActiveTake>,
    answered: HashMap<(String, u64), Answered>,
    route: TakeRoute,
    broadcast: broadcast::Sender<ServerMessage>,
    finished: Vec<FinishedTake>,
    shown: u32,
}

/// Longest plan whose length the session reports (a longer or endless planner reports none).
const PLAN_LENGTH_LIMIT: usize = 100_000;

impl Session {
    /// A session with no take running and no instruction shown yet.
    pub fn new(
        cfg: SessionConfig,
        clock: HostClock,
        planner: Box<dyn Planner>,
        route: TakeRoute,
        broadcast: broadcast::Sender<ServerMessage>,
    ) -> Session {
        Session {
            cfg,
            clock,
            planner,
            current: None,
            take: None,
            answered: HashMap::new(),
            route,
            broadcast,
            finished: Vec::new(),
            shown: 0,
        }
    }

    /// Instructions of the whole plan (shown so far plus still to come), when the planner's
    /// remaining list is finite and shorter than a limit.
    pub fn instructions_total(&self) -> Option<u32> {
        let rest = self.planner.upcoming(PLAN_LENGTH_LIMIT).len();
        if rest >= PLAN_LENGTH_LIMIT {
            return None;
        }
        u32::try_from(rest).ok().map(|r| r.saturating_add(self.shown))
    }

    /// The route frames take to the running take.
    pub fn route(&self) -> &TakeRoute {
        &self.route
    }

    /// The instruction shown now.
    pub fn current_instruction(&self) -> Option<&Instruction> {
        self.current.as_ref()
    }

    /// The `instruction` message for the current state.
    pub fn instruction_message(&self) -> ServerMessage {
        ServerMessage::Instruction {
            current: self.current.clone(),
            upcoming: self.planner.upcoming(UPCOMING_SHOWN),
        }
    }

    /// Takes that ran and stopped, in order.
    pub fn finished_takes(&self) -> &[FinishedTake] {
        &self.finished
    }

    /// The running take's id and directory.
    pub fn running_take(&self) -> Option<(&str, &Path)> {
        self.take.as_ref().map(|t| (t.take_id.as_str(), t.dir.as_path()))
    }

    /// The take and recorder parts of the status report.
    pub fn status(&self) -> (Option<TakeStatus>, Option<RecorderStatus>) {
        match &self.take {
            None => (None, None),
            Some(t) => {
                let s = t.handle.stats();
                (
                    Some(TakeStatus {
                        take_id: t.take_id.clone(),
                        name: t.name.clone(),
                        started_host_ns: t.started_host_ns,
                    }),
                    Some(RecorderStatus {
                        frames_written: s.frames_written,
                        frames_dropped: s.frames_dropped,
                        queue_depth: s.queue_depth as u64,
                        lag_ms: s.lag_ms,
                        bytes_written: s.bytes_written,
                    }),
                )
            }
        }
    }

    fn emit(&self, msg: ServerMessage) {
        // No subscriber is fine: nobody is connected.
        let _ = self.broadcast.send(msg);
    }

    fn record(&self, event: SessionEvent) {
        if self.route.record_prepared(event.clone()) {
            self.emit(ServerMessage::Event { event });
        }
    }

    fn event(&self, host_ns: i64, origin: &str, kind: EventKind) -> SessionEvent {
        SessionEvent { id: self.route.next_event_id(), host_ns, origin: origin.to_string(), kind }
    }

    /// Starts a take named `name`: a new directory `<takes>/<date>-<seq>-<name>`, its
    /// recorder, a `take_start` event (and `instruction_shown` for the instruction on display).
    pub fn start_take(&mut self, name: &str, origin: &str) -> Result<String, SessionError> {
        if let Some(t) = &self.take {
            return Err(SessionError::TakeRunning(t.take_id.clone()));
        }
        let take_id = next_take_id(&self.cfg.takes_dir, unix_now_ns(), name);
        let dir = self.cfg.takes_dir.join(&take_id);
        std::fs::create_dir_all(&dir)
            .map_err(|source| SessionError::Io { dir: dir.display().to_string(), source })?;
        let mut sources = self.cfg.sources.clone();
        sources.push(SourceInfo {
            name: "consoles".into(),
            kind: SourceKind::Console,
            frame: "none".into(),
            units: "none".into(),
            nominal_rate_hz: None,
        });
        let manifest = TakeManifest {
            schema_version: SCHEMA_VERSION.to_string(),
            take_id: take_id.clone(),
            scene_id: self.cfg.scene_id.clone(),
            actor: ActorInfo { id: self.cfg.actor_id.clone(), height_m: None, notes: None },
            marker_layout: self.cfg.marker_layout.clone(),
            sources,
            calibration: None,
            planner_seed: self.cfg.planner_seed,
            start_unix_ns: unix_now_ns(),
            stop_unix_ns: None,
            software_version: format!("lingo {}", env!("CARGO_PKG_VERSION")),
            segments: Vec::new(),
        };
        let (recorder, handle) =
            Recorder::start(&dir, manifest, self.cfg.recorder.clone(), self.clock.clone())
                .map_err(|e| SessionError::Recorder {
                    take_id: take_id.clone(),
                    message: e.to_string(),
                })?;
        let started_host_ns = self.clock.now_ns();
        self.route.set(Some(handle.clone()));
        self.take = Some(ActiveTake {
            take_id: take_id.clone(),
            name: name.to_string(),
            dir,
            started_host_ns,
            recorder,
            handle,
        });
        tracing::info!(take_id, "take started");
        let start = self.event(
            started_host_ns,
            origin,
            EventKind::TakeStart { take_id: take_id.clone(), name: name.to_string() },
        );
        self.record(start);
        if let Some(instr) = self.current.clone() {
            let shown =
                self.event(started_host_ns, DAEMON_ORIGIN, EventKind::InstructionShown(instr));
            self.record(shown);
        }
        Ok(take_id)
    }

    /// Stops the running take: a `take_stop` event, then the recorder's final flush and the
    /// manifest with the stop time.
    pub fn stop_take(&mut self, origin: &str) -> Result<FinishedTake, SessionError> {
        let Some(t) = self.take.take() else {
            return Err(SessionError::NoTake);
        };
        let stop = self.event(
            self.clock.now_ns(),
            origin,
            EventKind::TakeStop { take_id: t.take_id.clone(), name: t.name.clone() },
        );
        self.record(stop);
        self.route.set(None);
        drop(t.handle);
        t.recorder.stop(unix_now_ns()).map_err(|e| SessionError::Recorder {
            take_id: t.take_id.clone(),
            message: e.to_string(),
        })?;
        tracing::info!(take_id = t.take_id, "take stopped");
        let done = FinishedTake { take_id: t.take_id, dir: t.dir };
        self.finished.push(done.clone());
        Ok(done)
    }

    /// Shows the planner's next instruction (recording `instruction_advanced` by `origin` and
    /// `instruction_shown` by the daemon when a take runs) and broadcasts it.
    pub fn advance(&mut self, host_ns: i64, origin: &str) -> Option<u64> {
        self.current = self.planner.next_instruction();
        self.shown += u32::from(self.current.is_some());
        let mut event_id = None;
        if let Some(instr) = self.current.clone()
            && self.take.is_some()
        {
            let adv = self.event(host_ns, origin, EventKind::InstructionAdvanced(instr.clone()));
            event_id = Some(adv.id);
            self.record(adv);
            let shown = self.event(host_ns, DAEMON_ORIGIN, EventKind::InstructionShown(instr));
            self.record(shown);
        }
        self.emit(self.instruction_message());
        event_id
    }

    /// Acts on one accepted console message received at `host_ns` from a client of `role`,
    /// and returns the reply for the sender (an `ack` or an `error`).
    pub fn handle(&mut self, role: Role, msg: ClientMessage, host_ns: i64) -> ServerMessage {
        let key = (msg.client.clone(), msg.id);
        if let Some(prev) = self.answered.get(&key) {
            return ServerMessage::Ack {
                id: msg.id,
                duplicate: true,
                event_id: prev.event_id,
                take_id: prev.take_id.clone(),
            };
        }
        let error =
            |code, message: String| ServerMessage::Error { id: Some(msg.id), code, message };
        if !role.may_send(&msg.body) {
            return error(
                ErrorCode::Forbidden,
                format!("role {} may not send {}", role.as_str(), msg.body.type_name()),
            );
        }
        if msg.body.needs_take() && self.take.is_none() {
            return error(
                ErrorCode::NoTake,
                format!("{} needs a running take; none runs", msg.body.type_name()),
            );
        }
        let origin = role.as_str();
        let answered = match msg.body {
            ClientBody::Ping => Answered { event_id: None, take_id: None },
            ClientBody::StartTake { name } => {
                if name.trim().is_empty() {
                    return error(
                        ErrorCode::BadRequest,
                        "start_take needs a non-empty name".into(),
                    );
                }
                match self.start_take(&name, origin) {
                    Ok(id) => Answered { event_id: None, take_id: Some(id) },
                    Err(e) => return error(ErrorCode::BadRequest, e.to_string()),
                }
            }
            ClientBody::StopTake => match self.stop_take(origin) {
                Ok(done) => Answered { event_id: None, take_id: Some(done.take_id) },
                Err(e) => return error(ErrorCode::BadRequest, e.to_string()),
            },
            ClientBody::Advance => {
                Answered { event_id: self.advance(host_ns, origin), take_id: None }
            }
            ClientBody::LocomotionHint { direction } => {
                self.record_client(host_ns, origin, EventKind::LocomotionHint { direction })
            }
            ClientBody::Grasp { hand, object_id } => {
                self.record_client(host_ns, origin, EventKind::Grasp { hand, object_id })
            }
            ClientBody::Release { hand, object_id } => {
                self.record_client(host_ns, origin, EventKind::Release { hand, object_id })
            }
            ClientBody::Correction { of, action } => {
                self.record_client(host_ns, origin, EventKind::Correction { corrects: of, action })
            }
        };
        let reply = ServerMessage::Ack {
            id: msg.id,
            duplicate: false,
            event_id: answered.event_id,
            take_id: answered.take_id.clone(),
        };
        self.answered.insert(key, answered);
        reply
    }

    fn record_client(&mut self, host_ns: i64, origin: &str, kind: EventKind) -> Answered {
        let event = self.event(host_ns, origin, kind);
        let id = event.id;
        self.record(event);
        Answered { event_id: Some(id), take_id: None }
    }
}

/// Wall-clock now, Unix ns.
pub fn unix_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

/// `YYYYMMDD` (UTC) of a Unix time in ns.
pub fn utc_date(unix_ns: i64) -> String {
    // Days to civil date (Howard Hinnant's algorithm, proleptic Gregorian).
    let days = unix_ns.div_euclid(86_400_000_000_000);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}")
}

/// A take name reduced to `[A-Za-z0-9_-]` (others become `_`), at most 48 characters.
pub fn sanitize_name(name: &str) -> String {
    let s: String = name
        .trim()
        .chars()
        .take(48)
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .collect();
    if s.is_empty() { "take".into() } else { s }
}

/// The next take id `<YYYYMMDD>-<NNN>-<name>` under `takes_dir`: NNN is one more than the
/// largest sequence number of that date already there (from 001).
pub fn next_take_id(takes_dir: &Path, unix_ns: i64, name: &str) -> String {
    let date = utc_date(unix_ns);
    let mut max_seq = 0u32;
    if let Ok(entries) = std::fs::read_dir(takes_dir) {
        for entry in entries.flatten() {
            let file_name = entry.file_name();
            let Some(text) = file_name.to_str() else { continue };
            let Some(rest) = text.strip_prefix(&date).and_then(|r| r.strip_prefix('-')) else {
                continue;
            };
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            if let Ok(seq) = digits.parse::<u32>() {
                max_seq = max_seq.max(seq);
            }
        }
    }
    format!("{date}-{:03}-{}", max_seq + 1, sanitize_name(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates_of_known_instants() {
        assert_eq!(utc_date(0), "19700101");
        // 2000-02-29T12:00:00Z = 951825600 s.
        assert_eq!(utc_date(951_825_600 * 1_000_000_000), "20000229");
        // 2026-12-14T01:00:00Z = 1797210000 s.
        assert_eq!(utc_date(1_797_210_000 * 1_000_000_000), "20261214");
    }

    #[test]
    fn take_ids_count_up_per_date() {
        let dir = tempfile::tempdir().unwrap();
        let t = 951_825_600 * 1_000_000_000;
        assert_eq!(next_take_id(dir.path(), t, "warm up!"), "20000229-001-warm_up_");
        std::fs::create_dir(dir.path().join("20000229-001-a")).unwrap();
        std::fs::create_dir(dir.path().join("20000229-007-b")).unwrap();
        std::fs::create_dir(dir.path().join("19991231-042-c")).unwrap();
        assert_eq!(next_take_id(dir.path(), t, "x"), "20000229-008-x");
        assert_eq!(sanitize_name("  "), "take");
    }
}
