//! The capture session: takes (start, stop, one directory and one recorder each), the
//! instruction sequence from a [`Planner`], and what every accepted console message does.
//!
//! The session is plain synchronous state behind a mutex; the control server calls
//! [`Session::handle`] for each parsed message and sends the replies it returns, while
//! broadcasts (instructions, recorded events) go to every console through the broadcast
//! channel given at construction. Frames reach the running take's recorder through a
//! [`TakeRoute`], which the daemon's source sinks share.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use lingo_planner::Planner;
use lingo_schemas::control::{RecorderStatus, TakeStatus};
use lingo_schemas::{
    ActorInfo, Calibration, CalibrationEstimate, ClientBody, ClientMessage, ErrorCode, EventKind,
    Instruction, Role, SCHEMA_VERSION, ServerMessage, SessionEvent, SourceInfo, SourceKind,
    TakeManifest,
};
use tokio::sync::broadcast;

use crate::clock::HostClock;
use crate::control::dedupe::{
    Answered, AnsweredTable, check_client_id, console_origin, recover_answered,
};
use crate::hub::{Hub, RecordSink};
use crate::recorder::{Backpressure, FailureNotice, Recorder, RecorderConfig, RecorderHandle};
use crate::source::runner::SourceOutput;

/// Origin of events the daemon itself writes (instruction shown, take start/stop).
pub const DAEMON_ORIGIN: &str = "daemon";

/// Origin of the live calibration's events.
pub const CALIBRATION_ORIGIN: &str = "calibration";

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
    /// Another take's start is under way.
    #[error("a take is starting; wait for it")]
    TakeStarting,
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
    /// Instant (Unix ns) whose UTC date names the take ids instead of today's: a seeded
    /// simulated corpus names its takes alike on every run (`None`: the wall clock).
    pub take_id_unix_ns: Option<i64>,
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
    /// The newest accepted VR-to-VICON calibration: every take started after it carries it
    /// in its manifest, and the status reports it.
    calibration: Arc<Mutex<Option<Calibration>>>,
}

/// The recorder of a running take as the hub's [`RecordSink`]: frames and samples go to its
/// queues as they are; source status items become events (origin = the source's name, a fresh
/// id, stamped now) that are recorded and, once recorded, shown to the consoles.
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
                // Shown to the consoles only once the recorder took it, like console events:
                // the consoles' log is the take's.
                let event = crate::hub::status_event(kind, &self.ids, &self.clock);
                let ok = self.handle.record_event(event.clone()).is_ok();
                if ok {
                    let _ = self.broadcast.send(ServerMessage::Event { event });
                }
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
            calibration: Arc::new(Mutex::new(None)),
        }
    }

    /// The newest accepted calibration, if any.
    pub fn calibration(&self) -> Option<Calibration> {
        self.calibration.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Accepts a new calibration estimate: it becomes the daemon's calibration (for the status
    /// and for the manifest of the running and later takes) and is recorded in the running
    /// take as a `calibration_estimated` event, shown to the consoles once recorded.
    pub fn accept_calibration(&self, estimate: &CalibrationEstimate) -> Option<SessionEvent> {
        let calibration = estimate.to_manifest(self.clock.origin_unix_ns() + self.clock.now_ns());
        *self.calibration.lock().unwrap_or_else(|p| p.into_inner()) = Some(calibration);
        let event = self.record_event(
            CALIBRATION_ORIGIN,
            EventKind::CalibrationEstimated { estimate: estimate.clone() },
        )?;
        let _ = self.broadcast.send(ServerMessage::Event { event: event.clone() });
        Some(event)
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

    /// Records an event built by the caller (id and stamp already set): `None` when no take
    /// runs, else whether the recorder took it.
    fn record_prepared(&self, event: SessionEvent) -> Option<Result<(), Backpressure>> {
        self.current().map(|h| h.record_event(event))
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

/// An `ack` of message `id` with what it did.
fn ack(id: u64, duplicate: bool, answered: &Answered) -> ServerMessage {
    ServerMessage::Ack {
        id,
        duplicate,
        event_id: answered.event_id,
        take_id: answered.take_id.clone(),
    }
}

/// Who sent a message whose handling waits on a [`TakeJob`].
#[derive(Debug, Clone)]
struct Sender {
    role: Role,
    client: String,
    id: u64,
}

/// What [`Session::dispatch`] made of a message: the reply, or blocking work first.
#[allow(
    clippy::large_enum_variant,
    reason = "made once per message and matched at once; boxing the reply would only add an allocation"
)]
pub enum Handled {
    /// Send this reply.
    Reply(ServerMessage),
    /// Run this job (off the async runtime, without the session lock), then
    /// [`Session::complete`] it for the reply.
    Blocking(TakeJob),
}

/// A take's start or stop, the part that blocks: directories, files, fsyncs, the writer's
/// join.
pub struct TakeJob {
    sender: Sender,
    work: TakeWork,
}

enum TakeWork {
    Start(Box<StartingTake>),
    Stop(Box<StoppingTake>),
}

/// A [`TakeJob`] that ran, for [`Session::complete`].
pub struct JobDone {
    sender: Sender,
    outcome: JobOutcome,
}

enum JobOutcome {
    Started(Box<Result<OpenedTake, SessionError>>),
    Stopped(Result<FinishedTake, SessionError>),
}

impl TakeJob {
    /// Does the blocking work (needs no session).
    pub fn run(self) -> JobDone {
        let outcome = match self.work {
            TakeWork::Start(t) => JobOutcome::Started(Box::new(t.open())),
            TakeWork::Stop(t) => JobOutcome::Stopped(t.finish()),
        };
        JobDone { sender: self.sender, outcome }
    }
}

/// A take being started: what its directory and recorder are made from.
struct StartingTake {
    cfg: SessionConfig,
    clock: HostClock,
    calibration: Option<Calibration>,
    name: String,
    origin: String,
    on_failure: FailureNotice,
}

/// A take whose directory and recorder exist, not yet attached to the session.
struct OpenedTake {
    take_id: String,
    name: String,
    dir: PathBuf,
    origin: String,
    recorder: Recorder,
    handle: RecorderHandle,
}

impl StartingTake {
    /// Makes the take's directory, manifest and recorder.
    fn open(self) -> Result<OpenedTake, SessionError> {
        let cfg = &self.cfg;
        let dated = cfg.take_id_unix_ns.unwrap_or_else(unix_now_ns);
        let take_id = next_take_id(&cfg.takes_dir, dated, &self.name);
        let dir = cfg.takes_dir.join(&take_id);
        std::fs::create_dir_all(&dir)
            .map_err(|source| SessionError::Io { dir: dir.display().to_string(), source })?;
        let mut sources = cfg.sources.clone();
        sources.push(SourceInfo {
            name: "consoles".into(),
            kind: SourceKind::Console,
            frame: "none".into(),
            units: "none".into(),
            nominal_rate_hz: None,
        });
        let mut manifest = new_take_manifest(
            &take_id,
            &cfg.scene_id,
            &cfg.actor_id,
            &cfg.marker_layout,
            sources,
            cfg.planner_seed,
        );
        manifest.calibration = self.calibration;
        let mut recorder_cfg = cfg.recorder.clone();
        recorder_cfg.on_failure = Some(self.on_failure);
        let (recorder, handle) =
            Recorder::start(&dir, manifest, recorder_cfg, self.clock.clone()).map_err(|e| {
                SessionError::Recorder { take_id: take_id.clone(), message: e.to_string() }
            })?;
        Ok(OpenedTake { take_id, name: self.name, dir, origin: self.origin, recorder, handle })
    }
}

/// A take detached from the session whose recorder still has to finish.
struct StoppingTake {
    take_id: String,
    dir: PathBuf,
    recorder: Recorder,
    route: TakeRoute,
}

impl StoppingTake {
    /// The recorder's final flush, its join and the manifest with the stop time.
    fn finish(self) -> Result<FinishedTake, SessionError> {
        // the newest calibration, which may have been accepted while the take ran
        let calibration = self.route.calibration();
        let keep = |m: &mut TakeManifest| {
            if calibration.is_some() {
                m.calibration = calibration;
            }
        };
        self.recorder.stop_with(unix_now_ns(), keep).map_err(|e| SessionError::Recorder {
            take_id: self.take_id.clone(),
            message: e.to_string(),
        })?;
        tracing::info!(take_id = self.take_id, "take stopped");
        Ok(FinishedTake { take_id: self.take_id, dir: self.dir })
    }
}

/// The state of one capture session.
pub struct Session {
    cfg: SessionConfig,
    clock: HostClock,
    planner: Box<dyn Planner>,
    current: Option<Instruction>,
    take: Option<ActiveTake>,
    /// A take's start is under way (its job runs without the session).
    starting: bool,
    answered: AnsweredTable,
    route: TakeRoute,
    broadcast: broadcast::Sender<ServerMessage>,
    finished: Vec<FinishedTake>,
    shown: u32,
    /// Why the last event [`Session::record_client`] tried was not recorded (taken by
    /// `handle`, which answers with an error instead of an ack).
    refused: Option<String>,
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
            starting: false,
            answered: AnsweredTable::default(),
            route,
            broadcast,
            finished: Vec::new(),
            shown: 0,
            refused: None,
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
                        last_durable_host_ns: s.last_durable_host_ns,
                        failure: s.failure,
                    }),
                )
            }
        }
    }

    fn emit(&self, msg: ServerMessage) {
        // No subscriber is fine: nobody is connected.
        let _ = self.broadcast.send(msg);
    }

    /// Records an event of the running take and shows it to the consoles; an event the
    /// recorder refused is not shown (it is not in the take).
    fn record(&self, event: SessionEvent) -> Result<(), Backpressure> {
        match self.route.record_prepared(event.clone()) {
            Some(Ok(())) => {
                self.emit(ServerMessage::Event { event });
                Ok(())
            }
            Some(Err(e)) => {
                tracing::error!(event_id = event.id, "event not recorded: {e}");
                Err(e)
            }
            None => Ok(()),
        }
    }

    fn event(&self, host_ns: i64, origin: &str, kind: EventKind) -> SessionEvent {
        SessionEvent { id: self.route.next_event_id(), host_ns, origin: origin.to_string(), kind }
    }

    /// Starts a take named `name`: a new directory `<takes>/<date>-<seq>-<name>`, its
    /// recorder, a `take_start` event (and `instruction_shown` for the instruction on display).
    pub fn start_take(&mut self, name: &str, origin: &str) -> Result<String, SessionError> {
        let starting = self.begin_start(name, origin)?;
        self.finish_start(starting.open())
    }

    /// The part of a take's start that needs the session: none may run or be starting.
    fn begin_start(&mut self, name: &str, origin: &str) -> Result<StartingTake, SessionError> {
        if let Some(t) = &self.take {
            return Err(SessionError::TakeRunning(t.take_id.clone()));
        }
        if self.starting {
            return Err(SessionError::TakeStarting);
        }
        self.starting = true;
        Ok(StartingTake {
            cfg: self.cfg.clone(),
            clock: self.clock.clone(),
            calibration: self.route.calibration(),
            name: name.to_string(),
            origin: origin.to_string(),
            on_failure: failure_notice(self.broadcast.clone(), self.route.clone()),
        })
    }

    /// Attaches a take whose directory and recorder [`StartingTake::open`] made.
    fn finish_start(
        &mut self,
        opened: Result<OpenedTake, SessionError>,
    ) -> Result<String, SessionError> {
        self.starting = false;
        let OpenedTake { take_id, name, dir, origin, recorder, handle } = opened?;
        let started_host_ns = self.clock.now_ns();
        self.route.set(Some(handle.clone()));
        self.take = Some(ActiveTake {
            take_id: take_id.clone(),
            name: name.clone(),
            dir,
            started_host_ns,
            recorder,
            handle,
        });
        tracing::info!(take_id, "take started");
        let start = self.event(
            started_host_ns,
            &origin,
            EventKind::TakeStart { take_id: take_id.clone(), name },
        );
        let _ = self.record(start);
        if let Some(instr) = self.current.clone() {
            let shown =
                self.event(started_host_ns, DAEMON_ORIGIN, EventKind::InstructionShown(instr));
            let _ = self.record(shown);
        }
        Ok(take_id)
    }

    /// Stops the running take: a `take_stop` event, then the recorder's final flush and the
    /// manifest with the stop time.
    pub fn stop_take(&mut self, origin: &str) -> Result<FinishedTake, SessionError> {
        let stopping = self.begin_stop(origin)?;
        self.finish_stop(stopping.finish())
    }

    /// The part of a take's stop that needs the session: the `take_stop` event, and the take
    /// detached from the sources.
    fn begin_stop(&mut self, origin: &str) -> Result<StoppingTake, SessionError> {
        let Some(t) = self.take.take() else {
            return Err(SessionError::NoTake);
        };
        let stop = self.event(
            self.clock.now_ns(),
            origin,
            EventKind::TakeStop { take_id: t.take_id.clone(), name: t.name.clone() },
        );
        let _ = self.record(stop);
        self.route.set(None);
        drop(t.handle);
        Ok(StoppingTake {
            take_id: t.take_id,
            dir: t.dir,
            recorder: t.recorder,
            route: self.route.clone(),
        })
    }

    fn finish_stop(
        &mut self,
        stopped: Result<FinishedTake, SessionError>,
    ) -> Result<FinishedTake, SessionError> {
        let done = stopped?;
        self.finished.push(done.clone());
        Ok(done)
    }

    /// The running take's writer pause switch (tests and drills: a stalled disk).
    pub fn writer_pause(&self) -> Option<crate::recorder::WriterPause> {
        self.take.as_ref().map(|t| t.recorder.pause_hook())
    }

    /// Shows the planner's next instruction (recording `instruction_advanced` by `origin` and
    /// `instruction_shown` by the daemon when a take runs) and broadcasts it. The actor sees
    /// the instruction even when the recorder refuses the events; the sender is then answered
    /// `not_recorded` (as for any refused event), so the take's gap is known.
    pub fn advance(&mut self, host_ns: i64, origin: &str) -> Option<u64> {
        self.current = self.planner.next_instruction();
        self.shown += u32::from(self.current.is_some());
        let mut event_id = None;
        if let Some(instr) = self.current.clone()
            && self.take.is_some()
        {
            let adv = self.event(host_ns, origin, EventKind::InstructionAdvanced(instr.clone()));
            let id = adv.id;
            event_id = Some(id);
            if let Err(e) = self.record(adv) {
                self.note_refused(id, &e);
            }
            let shown = self.event(host_ns, DAEMON_ORIGIN, EventKind::InstructionShown(instr));
            let shown_id = shown.id;
            if let Err(e) = self.record(shown)
                && self.refused.is_none()
            {
                self.note_refused(shown_id, &e);
            }
        }
        self.emit(self.instruction_message());
        event_id
    }

    /// Acts on one accepted console message received at `host_ns` from a client of `role`,
    /// and returns the reply for the sender (an `ack` or an `error`). A take's start or stop
    /// runs here, on the caller's thread; the control server uses [`Session::dispatch`] to run
    /// it off the async runtime and without the session's lock.
    pub fn handle(&mut self, role: Role, msg: ClientMessage, host_ns: i64) -> ServerMessage {
        match self.dispatch(role, msg, host_ns) {
            Handled::Reply(reply) => reply,
            Handled::Blocking(job) => {
                let done = job.run();
                self.complete(done)
            }
        }
    }

    /// Like [`Session::handle`], but a take's start or stop comes back as a [`TakeJob`] to be
    /// run (blocking: directories, files, fsyncs, the writer's join) without the session, and
    /// then given to [`Session::complete`] for the reply.
    pub fn dispatch(&mut self, role: Role, msg: ClientMessage, host_ns: i64) -> Handled {
        let error = |code, message: String| {
            Handled::Reply(ServerMessage::Error { id: Some(msg.id), code, message })
        };
        if !role.may_send(&msg.body) {
            return error(
                ErrorCode::Forbidden,
                format!("role {} may not send {}", role.as_str(), msg.body.type_name()),
            );
        }
        if let Err(why) = check_client_id(&msg.client) {
            return error(ErrorCode::BadRequest, why);
        }
        let now = std::time::Instant::now();
        if let Some(prev) = self.answered.get(role, &msg.client, msg.id, now) {
            return Handled::Reply(ack(msg.id, true, prev));
        }
        if msg.body.needs_take() && self.take.is_none() {
            return error(
                ErrorCode::NoTake,
                format!("{} needs a running take; none runs", msg.body.type_name()),
            );
        }
        let origin = console_origin(role, &msg.client, msg.id);
        let sender = Sender { role, client: msg.client.clone(), id: msg.id };
        // A refusal noted outside a console message (the simulated controller's advance) is
        // no answer to this one.
        self.refused = None;
        let answered = match msg.body {
            ClientBody::Ping => return Handled::Reply(ack(msg.id, false, &Answered::default())),
            ClientBody::StartTake { name } => {
                if name.trim().is_empty() {
                    return error(
                        ErrorCode::BadRequest,
                        "start_take needs a non-empty name".into(),
                    );
                }
                return match self.begin_start(&name, &origin) {
                    Ok(t) => {
                        Handled::Blocking(TakeJob { sender, work: TakeWork::Start(Box::new(t)) })
                    }
                    Err(e) => error(ErrorCode::BadRequest, e.to_string()),
                };
            }
            ClientBody::StopTake => {
                return match self.begin_stop(&origin) {
                    Ok(t) => {
                        Handled::Blocking(TakeJob { sender, work: TakeWork::Stop(Box::new(t)) })
                    }
                    Err(e) => error(ErrorCode::BadRequest, e.to_string()),
                };
            }
            ClientBody::Advance => {
                Answered { event_id: self.advance(host_ns, &origin), take_id: None }
            }
            ClientBody::LocomotionHint { direction } => {
                self.record_client(host_ns, &origin, EventKind::LocomotionHint { direction })
            }
            ClientBody::Grasp { hand, object_id } => {
                self.record_client(host_ns, &origin, EventKind::Grasp { hand, object_id })
            }
            ClientBody::Release { hand, object_id } => {
                self.record_client(host_ns, &origin, EventKind::Release { hand, object_id })
            }
            ClientBody::Correction { of, action } => {
                self.record_client(host_ns, &origin, EventKind::Correction { corrects: of, action })
            }
        };
        if let Some(why) = self.refused.take() {
            return error(ErrorCode::NotRecorded, why);
        }
        let reply = ack(msg.id, false, &answered);
        self.answered.insert(role, &sender.client, msg.id, answered, now);
        Handled::Reply(reply)
    }

    /// The reply to a [`TakeJob`] that ran, with the take attached (start) or listed as
    /// finished (stop); a successful one is remembered for resends.
    pub fn complete(&mut self, done: JobDone) -> ServerMessage {
        let JobDone { sender, outcome } = done;
        let answered = match outcome {
            JobOutcome::Started(opened) => {
                self.finish_start(*opened).map(|id| Answered { event_id: None, take_id: Some(id) })
            }
            JobOutcome::Stopped(stopped) => self
                .finish_stop(stopped)
                .map(|d| Answered { event_id: None, take_id: Some(d.take_id) }),
        };
        match answered {
            Ok(answered) => {
                let reply = ack(sender.id, false, &answered);
                let now = std::time::Instant::now();
                self.answered.insert(sender.role, &sender.client, sender.id, answered, now);
                reply
            }
            Err(e) => ServerMessage::Error {
                id: Some(sender.id),
                code: ErrorCode::BadRequest,
                message: e.to_string(),
            },
        }
    }

    /// A [`TakeJob`] whose thread panicked: a start no longer holds the session's place.
    pub fn job_lost(&mut self) {
        self.starting = false;
    }

    /// Refills the table of answered messages from the newest take's event log under the
    /// takes directory (after a daemon restart); returns how many it recovered.
    pub fn recover_answered(&mut self) -> usize {
        let takes = self.cfg.takes_dir.clone();
        recover_answered(&takes, &mut self.answered, std::time::Instant::now())
    }

    /// Answered messages remembered now.
    pub fn answered_len(&self) -> usize {
        self.answered.len()
    }

    fn record_client(&mut self, host_ns: i64, origin: &str, kind: EventKind) -> Answered {
        let event = self.event(host_ns, origin, kind);
        let id = event.id;
        if let Err(e) = self.record(event) {
            self.note_refused(id, &e);
        }
        Answered { event_id: Some(id), take_id: None }
    }

    /// Keeps why event `id` was refused, for the `not_recorded` reply to its sender.
    fn note_refused(&mut self, id: u64, e: &Backpressure) {
        let failure = self.take.as_ref().and_then(|t| t.handle.stats().failure);
        self.refused = Some(match failure {
            Some(f) => format!("event {id} was not recorded: the recorder failed: {f}"),
            None => format!("event {id} was not recorded: {e}"),
        });
    }
}

/// Tells the consoles that the take's recorder failed: a `recorder_failed` event (not in the
/// take: its disk is what failed), sent from the writer thread.
fn failure_notice(broadcast: broadcast::Sender<ServerMessage>, route: TakeRoute) -> FailureNotice {
    FailureNotice(Arc::new(move |f: &lingo_schemas::RecorderFailure| {
        let since = if f.last_durable_host_ns < 0 { 0 } else { f.last_durable_host_ns };
        let event = SessionEvent {
            id: route.next_event_id(),
            host_ns: f.failed_host_ns,
            origin: "recorder".into(),
            kind: EventKind::RecorderFailed {
                reason: f.error.clone(),
                since_durable_ns: (f.failed_host_ns - since).max(0),
            },
        };
        let _ = broadcast.send(ServerMessage::Event { event });
    }))
}

/// The manifest of a take about to be recorded: started now, nothing written yet (the
/// recorder fills in the host epoch, the segments and the stop).
pub(crate) fn new_take_manifest(
    take_id: &str,
    scene_id: &str,
    actor_id: &str,
    marker_layout: &str,
    sources: Vec<SourceInfo>,
    planner_seed: u64,
) -> TakeManifest {
    TakeManifest {
        schema_version: SCHEMA_VERSION.to_string(),
        take_id: take_id.to_string(),
        scene_id: scene_id.to_string(),
        actor: ActorInfo { id: actor_id.to_string(), height_m: None, notes: None },
        marker_layout: marker_layout.to_string(),
        sources,
        calibration: None,
        planner_seed,
        start_unix_ns: unix_now_ns(),
        stop_unix_ns: None,
        host_epoch_unix_ns: None,
        recorder_failure: None,
        repairs: Vec::new(),
        software_version: format!("lingo {}", env!("CARGO_PKG_VERSION")),
        segments: Vec::new(),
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
