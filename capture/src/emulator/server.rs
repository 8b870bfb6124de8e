//! The emulator's TCP server: an accept thread, one producer thread that paces frames at the
//! stream rate and publishes them to every connection, and per connection a writer thread
//! (ServerPush queue, ClientPull answers, static objects, ping echoes) and a reader thread
//! (the client's object requests, stream mode and pings).

use std::collections::{BTreeSet, VecDeque};
use std::io::ErrorKind;
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use lingo_schemas::ViconFrame;

use crate::clock::HostClock;
use crate::emulator::faults::Faults;
use crate::emulator::objects::{Layout, WireFrame, supported, write_frame, write_static};
use crate::emulator::timecode::TimecodeConfig;
use crate::emulator::wire::{self, ClientMessage, MAX_CLIENT_PACKET, Writer, ids};
use crate::source::MarkerSource;

/// How the emulator serves its frames.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// Stream rate, Hz; `None` takes the frame provider's nominal rate (120 Hz if it has none).
    pub rate_hz: Option<f64>,
    /// Faults to inject.
    pub faults: Faults,
    /// Wait between the first client's first frame request and frame 1, so that the object
    /// requests the SDK sends right after connecting have arrived.
    pub start_delay: Duration,
    /// Play a finite provider (a file, a take) again from the start when it ends, frame
    /// numbers continuing.
    pub loop_playback: bool,
    /// Stop producing after this many frames (`None`: as long as the provider lasts).
    pub max_frames: Option<u64>,
    /// Frames queued per connection before the oldest are dropped: ServerPush sends the queue
    /// as fast as the client reads. ClientPull answers each request with the newest frame the
    /// client has not had (waiting for the next one if it has had the newest), as a real
    /// server does, so a client that pulls slower than the rate skips frames.
    pub queue_frames: usize,
    /// Stamp every frame with this timecode source (`None`: no timecode is sent).
    pub timecode: Option<TimecodeConfig>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            rate_hz: None,
            faults: Faults::default(),
            start_delay: Duration::from_millis(100),
            loop_playback: true,
            max_frames: None,
            queue_frames: 4096,
            timecode: None,
        }
    }
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The listening socket could not be opened.
    #[error("vicon emulator: cannot listen on {addr}: {err}")]
    Bind {
        /// Address asked for.
        addr: String,
        /// The error.
        err: std::io::Error,
    },
    /// The frame provider failed to start or gave no frame.
    #[error("vicon emulator: frame provider '{provider}': {message}")]
    Provider {
        /// Provider name.
        provider: String,
        /// What went wrong.
        message: String,
    },
}

/// Counters of a running emulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EmulatorStats {
    /// Frames produced (including dropped ones).
    pub produced: u64,
    /// Frames published to clients.
    pub published: u64,
    /// Client connections accepted.
    pub connections: u64,
    /// Connections closed by the injected disconnect.
    pub disconnects: u64,
}

/// One published frame, shared by every connection.
#[derive(Debug)]
struct Published {
    wire: WireFrame,
    layout: Arc<Layout>,
    /// When the frame was due out (capture, injected latency and jitter), host ns.
    due_ns: i64,
}

#[derive(Debug, Default)]
struct ConnState {
    wanted: BTreeSet<u32>,
    enums_changed: bool,
    streaming: bool,
    pulls: u32,
    pings: Vec<u64>,
    pulling: bool,
    queue: VecDeque<Arc<Published>>,
    closed: bool,
    kill: bool,
}

#[derive(Debug, Default)]
struct Conn {
    st: Mutex<ConnState>,
    cv: Condvar,
}

#[derive(Debug, Default)]
struct State {
    armed: bool,
    conns: Vec<Arc<Conn>>,
}

const LOG_SLOTS: usize = 1 << 16;

/// Longest silence on a connection: an empty packet is sent after it.
const HEARTBEAT: Duration = Duration::from_millis(10);

struct Shared {
    stop: AtomicBool,
    clock: HostClock,
    rate_hz: f64,
    cfg: EmulatorConfig,
    first_layout: Arc<Layout>,
    state: Mutex<State>,
    armed_cv: Condvar,
    produced: AtomicU64,
    published: AtomicU64,
    connections: AtomicU64,
    disconnects: AtomicU64,
    /// Per frame number (mod [`LOG_SLOTS`]): the number, its capture and its publish time.
    publish_log: Mutex<Vec<(u32, i64, i64)>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking holder cannot leave these plain-data states half-written in a way that
    // matters more than stopping the server would; keep serving.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A running DataStream emulator; stops when dropped or [`Emulator::stop`]ped.
pub struct Emulator {
    addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator").field("addr", &self.addr).finish()
    }
}

impl Emulator {
    /// Listens on `bind` (port 0 picks a free port) and serves `provider`'s frames, which it
    /// pulls as fast as it needs them (give it an unpaced provider). `clock` stamps the
    /// publish time of every frame ([`Emulator::publish_ns`]).
    pub fn start(
        bind: &str,
        mut provider: Box<dyn MarkerSource>,
        cfg: EmulatorConfig,
        clock: HostClock,
    ) -> Result<Emulator, EmulatorError> {
        let info = provider.info();
        let fail =
            |message: String| EmulatorError::Provider { provider: info.name.clone(), message };
        provider.connect(&clock).map_err(|e| fail(e.to_string()))?;
        let first = provider
            .next_frame(&clock)
            .map_err(|e| fail(e.to_string()))?
            .ok_or_else(|| fail("gave no frame".into()))?;
        let rate_hz = cfg
            .rate_hz
            .or(info.nominal_rate_hz)
            .filter(|r| r.is_finite() && *r > 0.0)
            .unwrap_or(120.0);
        let listener = TcpListener::bind(bind)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|err| EmulatorError::Bind { addr: bind.into(), err })?;
        let addr =
            listener.local_addr().map_err(|err| EmulatorError::Bind { addr: bind.into(), err })?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            clock,
            rate_hz,
            cfg,
            first_layout: Arc::new(Layout::of(&first)),
            state: Mutex::new(State::default()),
            armed_cv: Condvar::new(),
            produced: AtomicU64::new(0),
            published: AtomicU64::new(0),
            connections: AtomicU64::new(0),
            disconnects: AtomicU64::new(0),
            publish_log: Mutex::new(vec![(u32::MAX, 0, 0); LOG_SLOTS]),
        });
        let s1 = shared.clone();
        let s2 = shared.clone();
        let threads = vec![
            std::thread::Builder::new()
                .name("vicon-emu-accept".into())
                .spawn(move || accept_loop(listener, s1))
                .map_err(|err| EmulatorError::Bind { addr: bind.into(), err })?,
            std::thread::Builder::new()
                .name("vicon-emu-frames".into())
                .spawn(move || produce(s2, provider, first))
                .map_err(|err| EmulatorError::Bind { addr: bind.into(), err })?,
        ];
        Ok(Emulator { addr, shared, threads })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The stream rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.shared.rate_hz
    }

    /// Counters so far.
    pub fn stats(&self) -> EmulatorStats {
        EmulatorStats {
            produced: self.shared.produced.load(Ordering::Relaxed),
            published: self.shared.published.load(Ordering::Relaxed),
            connections: self.shared.connections.load(Ordering::Relaxed),
            disconnects: self.shared.disconnects.load(Ordering::Relaxed),
        }
    }

    /// When SDK frame number `frame_number` was published, on the emulator's clock (kept for
    /// the last 65,536 frames).
    pub fn publish_ns(&self, frame_number: u32) -> Option<i64> {
        let log = lock(&self.shared.publish_log);
        let (n, _, ns) = log[frame_number as usize % LOG_SLOTS];
        (n == frame_number).then_some(ns)
    }

    /// The capture instant of SDK frame number `frame_number` on the emulator's clock: the
    /// frame's slot on the stream's pacing grid, before injected latency and jitter (kept for
    /// the last 65,536 frames).
    pub fn capture_ns(&self, frame_number: u32) -> Option<i64> {
        let log = lock(&self.shared.publish_log);
        let (n, ns, _) = log[frame_number as usize % LOG_SLOTS];
        (n == frame_number).then_some(ns)
    }

    /// Stops serving, closes every connection and joins the threads.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.armed_cv.notify_all();
        for c in lock(&self.shared.state).conns.iter() {
            c.cv.notify_all();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut conns: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                shared.connections.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%peer, "vicon emulator: client connected");
                let s = shared.clone();
                match std::thread::Builder::new()
                    .name("vicon-emu-conn".into())
                    .spawn(move || serve(stream, s))
                {
                    Ok(h) => conns.push(h),
                    Err(err) => tracing::error!(%err, "vicon emulator: no thread for a client"),
                }
                conns.retain(|h| !h.is_finished());
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(err) => {
                tracing::warn!(%err, "vicon emulator: accept failed");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    for h in conns {
        let _ = h.join();
    }
}

/// Frames from the provider, then (when looping) from the cache of what it gave.
struct Frames {
    provider: Box<dyn MarkerSource>,
    pending: Option<ViconFrame>,
    cache: Vec<ViconFrame>,
    cache_full: bool,
    replay: Option<usize>,
    looping: bool,
}

const CACHE_FRAMES: usize = 200_000;

impl Frames {
    fn next(&mut self, clock: &HostClock) -> Option<ViconFrame> {
        if let Some(f) = self.pending.take() {
            return Some(self.keep(f));
        }
        if let Some(i) = self.replay {
            let f = self.cache.get(i % self.cache.len().max(1))?.clone();
            self.replay = Some(i + 1);
            return Some(f);
        }
        match self.provider.next_frame(clock) {
            Ok(Some(f)) => Some(self.keep(f)),
            Ok(None) if self.looping && !self.cache_full && !self.cache.is_empty() => {
                self.replay = Some(1);
                self.cache.first().cloned()
            }
            Ok(None) => None,
            Err(err) => {
                tracing::error!(%err, "vicon emulator: frame provider failed; stream ends");
                None
            }
        }
    }

    fn keep(&mut self, f: ViconFrame) -> ViconFrame {
        if self.looping && !self.cache_full {
            if self.cache.len() < CACHE_FRAMES {
                self.cache.push(f.clone());
            } else {
                self.cache_full = true;
                self.cache = Vec::new();
            }
        }
        f
    }
}

/// Waits until `due_ns`: sleeps, then yields through the last `spin_ns` so that a frame goes
/// out on time rather than a timer wake-up late (a sleep overshoots by 50 us or more, which
/// would be delay the clients' capture-time fit cannot tell from transport). False if the
/// emulator is stopping.
fn sleep_until(shared: &Shared, due_ns: i64, spin_ns: i64) -> bool {
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = shared.clock.now_ns();
        if now >= due_ns {
            return true;
        }
        if due_ns - now <= spin_ns {
            std::thread::yield_now();
        } else {
            let nap = (due_ns - now - spin_ns).min(20_000_000);
            std::thread::sleep(Duration::from_nanos(nap as u64));
        }
    }
}

fn produce(shared: Arc<Shared>, provider: Box<dyn MarkerSource>, first: ViconFrame) {
    {
        let mut st = lock(&shared.state);
        while !st.armed && !shared.stop.load(Ordering::Relaxed) {
            st = shared
                .armed_cv
                .wait_timeout(st, Duration::from_millis(50))
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }
    let faults = &shared.cfg.faults;
    let latency_ns = (faults.latency_s.max(0.0) * 1e9).round() as i64;
    let period_ns = 1e9 / shared.rate_hz;
    // At most 300 us and an eighth of the period of busy waiting per frame.
    let spin_ns = (period_ns / 8.0).min(300_000.0) as i64;
    let start_ns = shared.clock.now_ns() + shared.cfg.start_delay.as_nanos() as i64;
    let mut frames = Frames {
        provider,
        pending: Some(first),
        cache: Vec::new(),
        cache_full: false,
        replay: None,
        looping: shared.cfg.loop_playback,
    };
    let mut layout = shared.first_layout.clone();
    let mut disconnected = false;
    let mut k: u64 = 0;
    loop {
        if shared.cfg.max_frames.is_some_and(|m| k >= m) {
            break;
        }
        let Some(mut frame) = frames.next(&shared.clock) else { break };
        let frame_id = u32::try_from(k).unwrap_or(u32::MAX - 1);
        let number = frame_id + 1;
        let capture_ns = start_ns + (k as f64 * period_ns).round() as i64;
        let due_ns = capture_ns + latency_ns + faults.jitter_ns(number);
        if !sleep_until(&shared, due_ns, spin_ns) {
            return;
        }
        frame.timecode = shared.cfg.timecode.as_ref().map(|t| t.at(k, shared.rate_hz));
        k += 1;
        shared.produced.fetch_add(1, Ordering::Relaxed);
        if faults.dropped(number) {
            continue;
        }
        frame.frame_number = number;
        frame.frame_rate_hz = shared.rate_hz;
        for s in &mut frame.subjects {
            for m in &mut s.markers {
                if faults.occluded(&m.name, number) {
                    m.occluded = true;
                    m.xyz = [0.0; 3];
                }
            }
        }
        let this = Layout::of(&frame);
        if *layout != this {
            layout = Arc::new(this);
        }
        let mut latency = Vec::new();
        if latency_ns > 0 {
            latency.push(("Injected latency".into(), faults.latency_s));
        }
        let p = Arc::new(Published {
            wire: WireFrame { frame_id, frame, latency },
            layout: layout.clone(),
            due_ns,
        });
        let now = shared.clock.now_ns();
        lock(&shared.publish_log)[number as usize % LOG_SLOTS] = (number, capture_ns, now);
        publish(&shared, &p, &mut disconnected);
    }
    tracing::info!(frames = k, "vicon emulator: stream ended");
}

/// Queues a frame on every streaming or pulling connection, and injects the disconnect when
/// its count is reached.
fn publish(shared: &Shared, p: &Arc<Published>, disconnected: &mut bool) {
    let sent = shared.published.fetch_add(1, Ordering::Relaxed) + 1;
    let kill = !*disconnected && shared.cfg.faults.disconnect_after.is_some_and(|n| sent >= n);
    let st = lock(&shared.state);
    for c in &st.conns {
        let mut cs = lock(&c.st);
        // A connection being closed by the injected disconnect gets nothing after its last.
        if (cs.streaming || cs.pulling) && !cs.kill {
            if cs.queue.len() >= shared.cfg.queue_frames.max(1) {
                cs.queue.pop_front();
            }
            cs.queue.push_back(p.clone());
        }
        if kill {
            cs.kill = true;
        }
        c.cv.notify_all();
    }
    if kill {
        *disconnected = true;
        shared.disconnects.fetch_add(st.conns.len() as u64, Ordering::Relaxed);
        tracing::info!(after = sent, "vicon emulator: injected disconnect");
    }
}

fn read_client(mut stream: TcpStream, conn: Arc<Conn>, shared: Arc<Shared>) {
    loop {
        let msgs = wire::read_packet(&mut stream, MAX_CLIENT_PACKET)
            .and_then(|body| wire::client_messages(&body));
        let msgs = match msgs {
            Ok(m) => m,
            Err(err) => {
                tracing::debug!(%err, "vicon emulator: client reader ends");
                break;
            }
        };
        let mut arm = false;
        {
            let mut cs = lock(&conn.st);
            for m in msgs {
                match m {
                    ClientMessage::ObjectEnums(set) => {
                        cs.wanted = set;
                        cs.enums_changed = true;
                    }
                    ClientMessage::RequestFrame { streaming } => {
                        cs.streaming = streaming;
                        if !streaming {
                            cs.pulls = cs.pulls.saturating_add(1);
                            cs.pulling = true;
                        }
                        arm = true;
                    }
                    ClientMessage::RequestNextFrame(n) => {
                        cs.pulls = cs.pulls.saturating_add(n.max(1));
                        cs.pulling = true;
                        arm = true;
                    }
                    ClientMessage::Ping(id) => cs.pings.push(id),
                    ClientMessage::Other(_) => {}
                }
            }
            conn.cv.notify_all();
        }
        if arm {
            let mut st = lock(&shared.state);
            if !st.armed {
                st.armed = true;
                shared.armed_cv.notify_all();
            }
        }
    }
    lock(&conn.st).closed = true;
    conn.cv.notify_all();
}

fn serve(stream: TcpStream, shared: Arc<Shared>) {
    let conn = Arc::new(Conn::default());
    let result = serve_conn(&stream, &conn, &shared);
    if let Err(err) = result {
        tracing::info!(%err, "vicon emulator: client gone");
    }
    let _ = stream.shutdown(Shutdown::Both);
    lock(&shared.state).conns.retain(|c| !Arc::ptr_eq(c, &conn));
}

/// The frames to send now: in ServerPush every queued frame; in ClientPull the newest one for
/// a pending request, as a real server does (older ones this client has not had are skipped,
/// so its frame numbers jump), none while the client has had the newest.
fn due_frames(cs: &mut ConnState) -> Vec<Arc<Published>> {
    if cs.streaming {
        return cs.queue.drain(..).collect();
    }
    if cs.pulls == 0 {
        return Vec::new();
    }
    match cs.queue.pop_back() {
        Some(newest) => {
            cs.queue.clear();
            cs.pulls -= 1;
            vec![newest]
        }
        None => Vec::new(),
    }
}

/// What a connection has been sent: the layout its client last got, and how many frames.
#[derive(Default)]
struct Sent {
    layout: Option<Arc<Layout>>,
    frames: u32,
}

impl Sent {
    /// One packet for the frames due (or none): the static objects when asked for or when the
    /// layout changed, each frame's objects, and the ping echoes.
    fn packet(
        &mut self,
        shared: &Shared,
        wanted: &BTreeSet<u32>,
        frames: &[Arc<Published>],
        mut statics: bool,
        mut pings: Vec<u64>,
    ) -> Writer {
        let mut w = Writer::new();
        if frames.is_empty() {
            write_objects(&mut w, shared, wanted, None, statics, &pings);
        }
        for p in frames {
            let changed =
                self.layout.as_ref().is_none_or(|l| !Arc::ptr_eq(l, &p.layout) && **l != *p.layout);
            // An injected late request: the client's data request is taken as not there yet.
            let early = self.frames < shared.cfg.faults.late_request_frames;
            self.frames = self.frames.saturating_add(1);
            if early {
                write_objects(
                    &mut w,
                    shared,
                    &wanted_before_request(wanted),
                    Some(p),
                    true,
                    &pings,
                );
                pings.clear();
                continue;
            }
            write_objects(&mut w, shared, wanted, Some(p), statics || changed, &pings);
            statics = false;
            pings.clear();
            self.layout = Some(p.layout.clone());
        }
        w
    }
}

/// One OBJECTS block: the static objects (when `statics`), a frame's objects, ping echoes.
fn write_objects(
    w: &mut Writer,
    shared: &Shared,
    wanted: &BTreeSet<u32>,
    frame: Option<&Published>,
    statics: bool,
    pings: &[u64],
) {
    let m = w.begin(ids::OBJECTS);
    if statics {
        let layout = frame.map(|p| &*p.layout).unwrap_or(&shared.first_layout);
        write_static(w, wanted, layout, shared.rate_hz);
    }
    if let Some(p) = frame {
        // How late this host lets the frame out, reported as a real server reports its
        // pipeline's stages up to the send (the injected jitter is not latency: unreported).
        let pacing_s = (shared.clock.now_ns() - p.due_ns).max(0) as f64 / 1e9;
        write_frame(w, wanted, &p.wire, pacing_s);
    }
    for id in pings {
        let b = w.begin(ids::PING);
        w.u64(*id);
        w.end(b);
    }
    w.end(m);
}

/// What a connection gets before its client's data request arrives: `wanted` without the
/// subjects and their reconstructions and segments (frame, stream and timing info stay).
fn wanted_before_request(wanted: &BTreeSet<u32>) -> BTreeSet<u32> {
    let data =
        [ids::SUBJECT_INFO, ids::LABELED_RECONS, ids::UNLABELED_RECONS, ids::GLOBAL_SEGMENTS];
    wanted.iter().copied().filter(|id| !data.contains(id)).collect()
}

fn serve_conn(stream: &TcpStream, conn: &Arc<Conn>, shared: &Arc<Shared>) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    let mut out = stream.try_clone()?;
    wire::write_packet(&mut out, |w| {
        let m = w.begin(ids::OBJECT_ENUMS);
        w.set(&supported());
        w.end(m);
    })?;
    lock(&shared.state).conns.push(conn.clone());
    let reader = {
        let (s, c, sh) = (stream.try_clone()?, conn.clone(), shared.clone());
        std::thread::Builder::new()
            .name("vicon-emu-read".into())
            .spawn(move || read_client(s, c, sh))?
    };
    let mut sent = Sent::default();
    let mut last_write = Instant::now();
    let result = loop {
        let (wanted, send_static, frames, pings, closing) = {
            let mut cs = lock(&conn.st);
            loop {
                // The SDK's reader thread sends its pending object requests only after it
                // reads a packet; a heartbeat lets them out while no frames flow.
                let heartbeat = last_write.elapsed() >= HEARTBEAT;
                let pull_ready = cs.pulls > 0 && !cs.queue.is_empty();
                if cs.enums_changed
                    || pull_ready
                    || (cs.streaming && !cs.queue.is_empty())
                    || !cs.pings.is_empty()
                    || cs.closed
                    || cs.kill
                    || heartbeat
                    || shared.stop.load(Ordering::Relaxed)
                {
                    break;
                }
                cs = conn
                    .cv
                    .wait_timeout(cs, HEARTBEAT)
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
            if cs.closed || shared.stop.load(Ordering::Relaxed) {
                break Ok(());
            }
            let frames = due_frames(&mut cs);
            let send_static = std::mem::take(&mut cs.enums_changed);
            // An injected disconnect lands after the frames already due are sent.
            (cs.wanted.clone(), send_static, frames, std::mem::take(&mut cs.pings), cs.kill)
        };
        let w = sent.packet(shared, &wanted, &frames, send_static, pings);
        if let Err(e) = std::io::Write::write_all(&mut out, w.bytes()) {
            break Err(e);
        }
        last_write = Instant::now();
        if closing {
            break Ok(());
        }
    };
    let _ = stream.shutdown(Shutdown::Both);
    let _ = reader.join();
    result
}
