//! The crash-safe take recorder.
//!
//! Sources and the control server hand rows to a [`RecorderHandle`], which never blocks: it
//! `try_send`s into a bounded queue (frames and headset samples share one; events have their
//! own, so a flood of frames cannot crowd out console events). A dedicated writer thread
//! buffers rows per stream and, once per flush interval (default 50 ms), writes one Arrow
//! record batch per stream with rows, flushes it and `fsync`s (`sync_data`) the segment. So a
//! crash loses at most the rows of one interval (plus the queue), and every byte before the
//! last sync is a whole, readable batch.
//!
//! Drops are explicit: a full queue makes `record_*` return [`Backpressure::QueueFull`], the
//! drop is counted per source, and the writer records a `source_gap` event with the exact
//! frame range (VICON frame numbers; for headset samples the 0-based index of the sample among
//! all samples offered to this recorder) as soon as it runs again. A write plus sync slower
//! than [`RecorderConfig::stall_threshold`] records a `disk_stall` event and counts the rows
//! that waited in the queue meanwhile.
//!
//! Segments rotate by size and age. A new segment is created as `<name>.tmp` holding its
//! schema message, synced, then renamed into place, so a segment on disk always has a whole
//! schema. The manifest is written atomically (temp file, fsync, rename, directory fsync) at
//! start and at stop. Nothing already written is ever rewritten or truncated by the recorder.
//!
//! Every message written is logged with its CRC32C in the take's `checksums.crc32c`, synced
//! with the segments ([`crate::take::checksums`]).
//!
//! A new segment that cannot be opened at a rotation (too many open files, a transient
//! `EIO`) does not stop the writer: the stream's rows are held in memory (at most
//! [`RecorderConfig::held_rows_max`] per stream; rows past it are dropped, counted and recorded
//! as a `source_gap`) and the open is retried with backoff (10 ms doubling to 1 s) for
//! [`RecorderConfig::rotation_retry_for`]; the open that works records a `segment_retried`
//! event. Only an open still failing after that window fails the writer.
//!
//! A write error (a full disk) stops the writer: the failure and the host time of the last
//! durable sync go into [`RecorderStats::failure`], into the manifest (`recorder_failure`, at
//! once and again at stop) and to [`RecorderConfig::on_failure`]; rows and events offered
//! afterwards are refused with [`Backpressure::Stopped`].
//!
//! Recorder-generated events take ids from [`RECORDER_EVENT_ID_BASE`] upwards, so they never
//! collide with control-message ids.

pub mod bench;
mod histogram;

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use arrow_ipc::MetadataVersion;
use arrow_ipc::writer::{IpcWriteOptions, StreamWriter};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use lingo_schemas::{
    EventKind, HeadsetSample, Record, RecorderFailure, SchemaError, SegmentFile, SessionEvent,
    SourceKind, StreamSegments, TakeManifest, ViconFrame,
};
use serde::Serialize;

pub use histogram::{LatencyHistogram, LatencySummary};

use crate::clock::HostClock;
use crate::take::checksums::{CHECKSUM_FILE, MessageSum, log_line};
use crate::take::{
    Stream, TakeDir, TakeError, create_dir_durable, sync_dir, write_manifest_atomic,
};

/// First id of events the recorder itself writes (gaps, stalls): the top half of `u64`.
pub const RECORDER_EVENT_ID_BASE: u64 = 1 << 63;

/// Recorder settings.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// How often buffered rows are written and synced (bounds the loss on a crash).
    pub flush_interval: Duration,
    /// A segment is closed and a new one started once it holds this many bytes.
    pub segment_max_bytes: u64,
    /// A segment with rows is closed and a new one started once it is this old.
    pub segment_max_age: Duration,
    /// Capacity of the frame/sample queue between the sources and the writer (default 8192:
    /// about 4 s of 2 kHz frames, some 50 MB of 100-marker frames, before drops begin).
    pub queue_capacity: usize,
    /// Capacity of the event queue.
    pub event_queue_capacity: usize,
    /// A write plus sync slower than this is a disk stall (alarm event).
    pub stall_threshold: Duration,
    /// Group commit: also write and sync as soon as the queues are empty, instead of only at
    /// the interval tick. Lowest source-to-durable latency, at the cost of one sync per few
    /// rows; `flush_interval` stays the upper bound.
    pub sync_when_idle: bool,
    /// Fault injection (tests and drills): once armed, segment writes fail as on a full disk,
    /// or new segments fail to open.
    pub fault: WriteFault,
    /// How long a rotation whose next segment does not open is retried before the writer
    /// fails (default 30 s).
    pub rotation_retry_for: Duration,
    /// Most rows held per stream while its next segment does not open (default 8192, as the
    /// queue); later rows are dropped, counted and recorded as a gap.
    pub held_rows_max: usize,
    /// Called once, from the writer thread, when the writer fails (e.g. to tell the consoles).
    pub on_failure: Option<FailureNotice>,
}

/// A callback for a failed recorder; see [`RecorderConfig::on_failure`].
#[derive(Clone)]
pub struct FailureNotice(pub Arc<dyn Fn(&RecorderFailure) + Send + Sync>);

impl std::fmt::Debug for FailureNotice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("FailureNotice(..)")
    }
}

/// A switch that makes every later write to the take's files fail with "no space left on
/// device", for tests and drills of a full disk, or the next segment opens fail as with too
/// many open files. Clones share the switch.
#[derive(Debug, Clone, Default)]
pub struct WriteFault {
    armed: Arc<AtomicBool>,
    /// Segment opens still to fail (`u64::MAX`: all of them).
    open_failures: Arc<AtomicU64>,
}

impl WriteFault {
    /// From now on, writes fail.
    pub fn fail_writes(&self) {
        self.armed.store(true, Ordering::SeqCst);
    }

    /// The next `count` attempts to open a new segment fail (`u64::MAX`: every one).
    pub fn fail_segment_opens(&self, count: u64) {
        self.open_failures.store(count, Ordering::SeqCst);
    }

    /// Segment opens still to fail (`u64::MAX`: all of them).
    pub fn open_failures_left(&self) -> u64 {
        self.open_failures.load(Ordering::SeqCst)
    }

    fn check_open(&self) -> std::io::Result<()> {
        let left = self.open_failures.load(Ordering::SeqCst);
        if left == 0 {
            return Ok(());
        }
        if left != u64::MAX {
            self.open_failures.store(left - 1, Ordering::SeqCst);
        }
        Err(std::io::Error::other("too many open files (injected fault)"))
    }

    fn check(&self) -> std::io::Result<()> {
        if self.armed.load(Ordering::Relaxed) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                "no space left on device (injected fault)",
            ));
        }
        Ok(())
    }
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            flush_interval: Duration::from_millis(50),
            segment_max_bytes: 256 << 20,
            segment_max_age: Duration::from_secs(600),
            queue_capacity: 8_192,
            event_queue_capacity: 4_096,
            stall_threshold: Duration::from_millis(500),
            sync_when_idle: false,
            fault: WriteFault::default(),
            rotation_retry_for: Duration::from_secs(30),
            held_rows_max: 8_192,
            on_failure: None,
        }
    }
}

/// Why the recorder failed.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The take directory already holds a recording; it is never overwritten.
    #[error("{dir}: already holds a take (take.json or segments present); refusing to overwrite")]
    TakeExists {
        /// The directory.
        dir: String,
    },
    /// An I/O error on a file of the take.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// Writing the manifest or listing segments failed.
    #[error(transparent)]
    Take(#[from] TakeError),
    /// Rows could not be turned into an Arrow batch.
    #[error("stream `{stream}`: {source}")]
    Schema {
        /// The stream.
        stream: &'static str,
        /// The error.
        source: Box<SchemaError>,
    },
    /// The Arrow IPC writer failed on a segment.
    #[error("{file}: arrow IPC write failed: {source}")]
    Arrow {
        /// The segment.
        file: String,
        /// The error.
        source: arrow_schema::ArrowError,
    },
    /// The next segment of a rotation still did not open after the retry window.
    #[error(
        "{file}: opening the next segment failed {attempts} times over {waited_s:.1} s (first: \
         {first}; last: {last})"
    )]
    SegmentOpen {
        /// The segment that would not open.
        file: String,
        /// Failed attempts.
        attempts: u64,
        /// Seconds from the first failure to the last.
        waited_s: f64,
        /// The first failure.
        first: String,
        /// The last failure.
        last: String,
    },
    /// The writer thread panicked (a bug); whatever was synced before stays readable.
    #[error("the recorder's writer thread panicked")]
    WriterPanicked,
    /// A setting is out of range.
    #[error("recorder config: {0}")]
    Config(String),
}

fn io_err(path: &Path, source: std::io::Error) -> RecorderError {
    RecorderError::Io { file: path.display().to_string(), source }
}

/// Why a row was not taken; the drop is already counted and will be recorded as a gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Backpressure {
    /// The queue to the writer is full (the disk or the writer is behind).
    #[error("recorder queue full: row dropped and recorded as a gap")]
    QueueFull,
    /// The recorder has stopped or failed.
    #[error("recorder stopped: row dropped")]
    Stopped,
}

/// A snapshot of the recorder's counters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStats {
    /// VICON frames durable on disk.
    pub frames_written: u64,
    /// Headset samples durable on disk.
    pub headset_written: u64,
    /// Events durable on disk (recorder events included).
    pub events_written: u64,
    /// VICON frames dropped because the queue was full or the recorder stopped.
    pub frames_dropped: u64,
    /// Headset samples dropped.
    pub headset_dropped: u64,
    /// Events dropped.
    pub events_dropped: u64,
    /// Rows waiting in the frame/sample queue now.
    pub queue_depth: usize,
    /// Events waiting in the event queue now.
    pub event_queue_depth: usize,
    /// How far durability trails: now minus the receive time of the oldest row not yet
    /// synced, ms (0 when everything is synced).
    pub lag_ms: f64,
    /// Bytes written to segments (schema, batches, end markers).
    pub bytes_written: u64,
    /// Host time of the last completed sync, ns (-1 before the first).
    pub last_durable_host_ns: i64,
    /// Source-to-durable latency (host receive to sync done) of frames and samples.
    pub durable_latency: LatencySummary,
    /// Disk stalls seen (writes plus syncs slower than the threshold).
    pub disk_stalls: u64,
    /// Rows that waited in the queues during stalls.
    pub frames_held_back: u64,
    /// How long the write in progress has been running, ms (0 when none): a live stall
    /// shows here before its `disk_stall` event can be written.
    pub write_in_progress_ms: f64,
    /// The writer's error, if it failed (it then drops everything; `last_durable_host_ns`
    /// is how far the take is on disk).
    pub failure: Option<String>,
}

/// What a stopped recorder wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TakeSummary {
    /// The take id.
    pub take_id: String,
    /// The take directory.
    pub dir: String,
    /// The segment files per stream, with rows.
    pub segments: Vec<StreamSegments>,
    /// The final counters.
    pub stats: RecorderStats,
    /// CPU seconds the writer thread used (from `/proc/thread-self/stat`), if readable.
    pub writer_cpu_s: Option<f64>,
}

/// A pause switch for the writer, for tests and drills: while paused, the writer blocks
/// inside its next write exactly as on a stalled disk.
#[derive(Debug, Clone, Default)]
pub struct WriterPause {
    state: Arc<PauseState>,
}

#[derive(Debug, Default)]
struct PauseState {
    paused: AtomicBool,
    blocked: AtomicBool,
}

impl WriterPause {
    /// Makes the writer block at its next write.
    pub fn pause(&self) {
        self.state.paused.store(true, Ordering::SeqCst);
    }

    /// Lets the writer go on.
    pub fn resume(&self) {
        self.state.paused.store(false, Ordering::SeqCst);
    }

    /// True while the writer is blocked in a write by [`WriterPause::pause`].
    pub fn is_blocked(&self) -> bool {
        self.state.blocked.load(Ordering::SeqCst)
    }

    fn wait_while_paused(&self) {
        if !self.state.paused.load(Ordering::SeqCst) {
            return;
        }
        self.state.blocked.store(true, Ordering::SeqCst);
        while self.state.paused.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(1));
        }
        self.state.blocked.store(false, Ordering::SeqCst);
    }
}

enum Item {
    Vicon(ViconFrame),
    /// A sample and its 0-based offer index (its number in a gap).
    Headset(HeadsetSample, u64),
}

/// Open runs of dropped frame numbers for one source.
#[derive(Debug, Default)]
struct GapRuns {
    open: Option<(u64, u64)>,
    closed: Vec<(u64, u64)>,
}

impl GapRuns {
    fn drop_frame(&mut self, n: u64) {
        match &mut self.open {
            Some((_, last)) if last.checked_add(1) == Some(n) => *last = n,
            Some(run) => {
                self.closed.push(*run);
                self.open = Some((n, n));
            }
            None => self.open = Some((n, n)),
        }
    }

    fn take(&mut self) -> Vec<(u64, u64)> {
        let mut runs = std::mem::take(&mut self.closed);
        runs.extend(self.open.take());
        runs
    }

    fn is_empty(&self) -> bool {
        self.open.is_none() && self.closed.is_empty()
    }
}

#[derive(Debug, Default)]
struct Gaps {
    markers: GapRuns,
    headset: GapRuns,
}

struct Shared {
    clock: HostClock,
    pause: WriterPause,
    frames_written: AtomicU64,
    headset_written: AtomicU64,
    events_written: AtomicU64,
    frames_dropped: AtomicU64,
    headset_dropped: AtomicU64,
    events_dropped: AtomicU64,
    headset_offered: AtomicU64,
    bytes_written: AtomicU64,
    last_durable_host_ns: AtomicI64,
    oldest_pending_host_ns: AtomicI64,
    /// Host time the current write started, or `i64::MAX` when none is running.
    write_started_ns: AtomicI64,
    disk_stalls: AtomicU64,
    frames_held_back: AtomicU64,
    gaps_pending: AtomicBool,
    failed: AtomicBool,
    gaps: Mutex<Gaps>,
    latency: Mutex<LatencyHistogram>,
    failure: Mutex<Option<RecorderFailure>>,
}

/// Locks a mutex, taking the data even if another thread panicked while holding it (the
/// counters it guards stay meaningful).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The names the manifest gives the take's marker and headset sources, for their gap events.
fn source_names(manifest: &TakeManifest) -> (String, String) {
    let source_of = |kinds: &[SourceKind], fallback: &str| {
        manifest
            .sources
            .iter()
            .find(|s| kinds.contains(&s.kind))
            .map_or_else(|| fallback.to_string(), |s| s.name.clone())
    };
    (
        source_of(&[SourceKind::Vicon, SourceKind::Simulated, SourceKind::Replay], "markers"),
        source_of(&[SourceKind::Headset], "headset"),
    )
}

impl Shared {
    /// Fresh counters for a take recorded against `clock`.
    fn new(clock: HostClock) -> Shared {
        Shared {
            clock,
            pause: WriterPause::default(),
            frames_written: AtomicU64::new(0),
            headset_written: AtomicU64::new(0),
            events_written: AtomicU64::new(0),
            frames_dropped: AtomicU64::new(0),
            headset_dropped: AtomicU64::new(0),
            events_dropped: AtomicU64::new(0),
            headset_offered: AtomicU64::new(0),
            bytes_written: AtomicU64::new(0),
            last_durable_host_ns: AtomicI64::new(-1),
            oldest_pending_host_ns: AtomicI64::new(i64::MAX),
            write_started_ns: AtomicI64::new(i64::MAX),
            disk_stalls: AtomicU64::new(0),
            frames_held_back: AtomicU64::new(0),
            gaps_pending: AtomicBool::new(false),
            failed: AtomicBool::new(false),
            gaps: Mutex::new(Gaps::default()),
            latency: Mutex::new(LatencyHistogram::new()),
            failure: Mutex::new(None),
        }
    }

    fn note_drop(&self, stream: Stream, frame: u64) {
        match stream {
            Stream::Markers => self.frames_dropped.fetch_add(1, Ordering::Relaxed),
            Stream::Headset => self.headset_dropped.fetch_add(1, Ordering::Relaxed),
            Stream::Events => self.events_dropped.fetch_add(1, Ordering::Relaxed),
        };
        let mut gaps = lock(&self.gaps);
        match stream {
            Stream::Markers => gaps.markers.drop_frame(frame),
            Stream::Headset => gaps.headset.drop_frame(frame),
            Stream::Events => return,
        }
        self.gaps_pending.store(true, Ordering::Release);
    }
}

/// The producer side: cheap to clone, `Send`, never blocks.
#[derive(Clone)]
pub struct RecorderHandle {
    frames: Sender<Item>,
    events: Sender<SessionEvent>,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for RecorderHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderHandle").field("queue_depth", &self.frames.len()).finish()
    }
}

impl RecorderHandle {
    fn offer(&self, item: Item, stream: Stream, number: u64) -> Result<(), Backpressure> {
        if self.shared.failed.load(Ordering::Relaxed) {
            self.shared.note_drop(stream, number);
            return Err(Backpressure::Stopped);
        }
        match self.frames.try_send(item) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => {
                self.shared.note_drop(stream, number);
                Err(Backpressure::QueueFull)
            }
            Err(TrySendError::Disconnected(_)) => {
                self.shared.note_drop(stream, number);
                Err(Backpressure::Stopped)
            }
        }
    }

    /// Queues a VICON frame; a drop is counted and recorded as a gap of its frame number.
    pub fn record_vicon(&self, frame: ViconFrame) -> Result<(), Backpressure> {
        let number = u64::from(frame.frame_number);
        self.offer(Item::Vicon(frame), Stream::Markers, number)
    }

    /// Queues a headset sample; a drop is recorded as a gap of its offer index.
    pub fn record_headset(&self, sample: HeadsetSample) -> Result<(), Backpressure> {
        let index = self.shared.headset_offered.fetch_add(1, Ordering::Relaxed);
        self.offer(Item::Headset(sample, index), Stream::Headset, index)
    }

    /// Queues a session event (own queue, so frames cannot crowd events out). A failed
    /// recorder refuses it with [`Backpressure::Stopped`].
    pub fn record_event(&self, event: SessionEvent) -> Result<(), Backpressure> {
        let result = if self.shared.failed.load(Ordering::Acquire) {
            Err(Backpressure::Stopped)
        } else {
            match self.events.try_send(event) {
                Ok(()) => Ok(()),
                Err(TrySendError::Full(_)) => Err(Backpressure::QueueFull),
                Err(TrySendError::Disconnected(_)) => Err(Backpressure::Stopped),
            }
        };
        if result.is_err() {
            self.shared.note_drop(Stream::Events, 0);
            tracing::warn!("recorder dropped a session event: {result:?}");
        }
        result
    }

    /// The recorder's counters now.
    pub fn stats(&self) -> RecorderStats {
        stats_of(&self.shared, self.frames.len(), self.events.len())
    }
}

fn stats_of(shared: &Shared, queue_depth: usize, event_queue_depth: usize) -> RecorderStats {
    let now = shared.clock.now_ns();
    let last = shared.last_durable_host_ns.load(Ordering::Relaxed);
    let oldest = shared.oldest_pending_host_ns.load(Ordering::Relaxed);
    let lag_ns = if oldest != i64::MAX {
        now - oldest
    } else if queue_depth > 0 {
        now - last.max(0)
    } else {
        0
    };
    RecorderStats {
        frames_written: shared.frames_written.load(Ordering::Relaxed),
        headset_written: shared.headset_written.load(Ordering::Relaxed),
        events_written: shared.events_written.load(Ordering::Relaxed),
        frames_dropped: shared.frames_dropped.load(Ordering::Relaxed),
        headset_dropped: shared.headset_dropped.load(Ordering::Relaxed),
        events_dropped: shared.events_dropped.load(Ordering::Relaxed),
        queue_depth,
        event_queue_depth,
        lag_ms: lag_ns.max(0) as f64 / 1e6,
        bytes_written: shared.bytes_written.load(Ordering::Relaxed),
        last_durable_host_ns: last,
        durable_latency: lock(&shared.latency).summary(),
        disk_stalls: shared.disk_stalls.load(Ordering::Relaxed),
        frames_held_back: shared.frames_held_back.load(Ordering::Relaxed),
        write_in_progress_ms: match shared.write_started_ns.load(Ordering::Relaxed) {
            i64::MAX => 0.0,
            started => (now - started).max(0) as f64 / 1e6,
        },
        failure: lock(&shared.failure).as_ref().map(|f| f.error.clone()),
    }
}

/// A running recorder: owns the writer thread. Stop it with [`Recorder::stop`].
pub struct Recorder {
    dir: TakeDir,
    manifest: TakeManifest,
    handle: RecorderHandle,
    stop_tx: Option<Sender<()>>,
    thread: Option<JoinHandle<WriterOutcome>>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("dir", &self.dir).finish()
    }
}

struct WriterOutcome {
    segments: Vec<StreamSegments>,
    error: Option<RecorderError>,
    cpu_s: Option<f64>,
}

impl Recorder {
    /// Creates the take directory (which must not already hold a take), writes the manifest
    /// and the first segment of each stream, and starts the writer thread.
    pub fn start(
        take_dir: &Path,
        manifest: TakeManifest,
        cfg: RecorderConfig,
        clock: HostClock,
    ) -> Result<(Recorder, RecorderHandle), RecorderError> {
        if cfg.queue_capacity == 0 || cfg.event_queue_capacity == 0 {
            return Err(RecorderError::Config("queue capacities must be at least 1".into()));
        }
        if cfg.flush_interval.is_zero() {
            return Err(RecorderError::Config("flush_interval must be > 0".into()));
        }
        // The take's entry in its parent (and any directory made above it) is fsynced, so a
        // power loss cannot drop a whole new take.
        create_dir_durable(take_dir)?;
        let dir = TakeDir::new(take_dir);
        let occupied = dir.manifest_path().exists()
            || Stream::ALL.into_iter().any(|s| dir.segment_path(s, 0).exists());
        if occupied {
            return Err(RecorderError::TakeExists { dir: take_dir.display().to_string() });
        }
        let (marker_source, headset_source) = source_names(&manifest);

        let shared = Arc::new(Shared::new(clock.clone()));
        let mut sum_log = ChecksumLog::create(&dir, cfg.fault.clone())?;
        let fault = &cfg.fault;
        let mut markers = SegmentedStream::<ViconFrame>::open(&dir, Stream::Markers, fault, |f| {
            f.host_receive_ns
        })?;
        let mut headset =
            SegmentedStream::<HeadsetSample>::open(&dir, Stream::Headset, fault, |s| {
                s.host_receive_ns
            })?;
        let mut events =
            SegmentedStream::<SessionEvent>::open(&dir, Stream::Events, fault, |e| e.host_ns)?;
        sum_log.append(&mut [&mut markers.sums, &mut headset.sums, &mut events.sums])?;
        let mut start_manifest = manifest.clone();
        start_manifest.stop_unix_ns = None;
        start_manifest.host_epoch_unix_ns = Some(clock.origin_unix_ns());
        start_manifest.recorder_failure = None;
        start_manifest.segments = vec![markers.listing(), headset.listing(), events.listing()];
        write_manifest_atomic(take_dir, &start_manifest)?;

        let (frames_tx, frames_rx) = crossbeam_channel::bounded(cfg.queue_capacity);
        let (events_tx, events_rx) = crossbeam_channel::bounded(cfg.event_queue_capacity);
        let (stop_tx, stop_rx) = crossbeam_channel::bounded::<()>(1);
        let writer = Writer {
            cfg,
            shared: shared.clone(),
            frames_rx,
            events_rx,
            stop_rx,
            markers,
            headset,
            events,
            marker_source,
            headset_source,
            next_event_id: RECORDER_EVENT_ID_BASE,
            closed_bytes: 0,
            sum_log,
            manifest: start_manifest.clone(),
            held_gaps: Gaps::default(),
        };
        let thread = std::thread::Builder::new()
            .name("lingo-recorder".into())
            .spawn(move || writer.run())
            .map_err(|e| io_err(take_dir, e))?;
        let handle = RecorderHandle { frames: frames_tx, events: events_tx, shared };
        Ok((
            Recorder {
                dir,
                manifest: start_manifest,
                handle: handle.clone(),
                stop_tx: Some(stop_tx),
                thread: Some(thread),
            },
            handle,
        ))
    }

    /// A producer handle (the same as the one `start` returned).
    pub fn handle(&self) -> RecorderHandle {
        self.handle.clone()
    }

    /// The recorder's counters now.
    pub fn stats(&self) -> RecorderStats {
        self.handle.stats()
    }

    /// The writer's pause switch (tests and drills: simulate a stalled disk).
    pub fn pause_hook(&self) -> WriterPause {
        self.handle.shared.pause.clone()
    }

    /// Drains the queues, writes and syncs the last batches, closes every segment with its
    /// end-of-stream marker and rewrites the manifest atomically with the stop time and the
    /// segment list. Rows offered after this are refused with [`Backpressure::Stopped`].
    pub fn stop(self, stop_unix_ns: i64) -> Result<TakeSummary, RecorderError> {
        self.stop_with(stop_unix_ns, |_| {})
    }

    /// The manifest as written at start.
    pub fn manifest(&self) -> &TakeManifest {
        &self.manifest
    }

    /// Like [`Recorder::stop`], letting `update` amend the final manifest (e.g. a calibration
    /// done during the take) before it is written; the stop time and segment list are set
    /// after `update` runs.
    pub fn stop_with(
        mut self,
        stop_unix_ns: i64,
        update: impl FnOnce(&mut TakeManifest),
    ) -> Result<TakeSummary, RecorderError> {
        drop(self.stop_tx.take());
        let outcome = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(outcome)) => outcome,
            Some(Err(_)) | None => return Err(RecorderError::WriterPanicked),
        };
        let mut manifest = self.manifest.clone();
        update(&mut manifest);
        manifest.stop_unix_ns = Some(stop_unix_ns.max(manifest.start_unix_ns));
        manifest.segments = outcome.segments.clone();
        manifest.recorder_failure = lock(&self.handle.shared.failure).clone();
        write_manifest_atomic(self.dir.root(), &manifest)?;
        if let Some(e) = outcome.error {
            return Err(e);
        }
        Ok(TakeSummary {
            take_id: manifest.take_id.clone(),
            dir: self.dir.root().display().to_string(),
            segments: outcome.segments,
            stats: self.handle.stats(),
            writer_cpu_s: outcome.cpu_s,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Dropped without stop: still finish the writer so buffered rows become durable.
        drop(self.stop_tx.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A `File` that counts the bytes written through it and keeps the CRC32C of the bytes since
/// the last [`CountingFile::take_sum`] (one message, as the writer syncs after each).
struct CountingFile {
    file: File,
    bytes: u64,
    mark: u64,
    crc: u32,
    fault: WriteFault,
}

impl CountingFile {
    fn new(file: File, fault: WriteFault) -> Self {
        CountingFile { file, bytes: 0, mark: 0, crc: 0, fault }
    }

    /// The checksum of the bytes written since the last call (`None` if there were none).
    fn take_sum(&mut self) -> Option<MessageSum> {
        let sum = (self.bytes > self.mark).then_some(MessageSum {
            start: self.mark,
            end: self.bytes,
            crc: self.crc,
        });
        self.mark = self.bytes;
        self.crc = 0;
        sum
    }
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.fault.check()?;
        let n = self.file.write(buf)?;
        self.crc = crc32c::crc32c_append(self.crc, &buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

type SegmentWriter = StreamWriter<BufWriter<CountingFile>>;

/// One stream's buffered rows and its current segment.
struct SegmentedStream<T: Record> {
    stream: Stream,
    dir: TakeDir,
    index: u32,
    path: PathBuf,
    writer: SegmentWriter,
    opened: Instant,
    segment_rows: u64,
    closed: Vec<SegmentFile>,
    /// True once the current segment is closed (and listed in `closed`).
    current_closed: bool,
    rows: Vec<T>,
    host_ns: fn(&T) -> i64,
    fault: WriteFault,
    /// Checksums of messages written and synced, not yet in the checksum log.
    sums: Vec<(String, MessageSum)>,
    /// Set while the next segment of a rotation has not opened (rows are held meanwhile).
    waiting: Option<OpenRetry>,
}

/// A rotation whose next segment has not opened yet.
#[derive(Debug)]
struct OpenRetry {
    first_error: String,
    since: Instant,
    attempts: u64,
    next_try: Instant,
}

/// Wait before retry `attempts + 1` of a segment open: 10 ms doubling, at most 1 s.
fn open_backoff(attempts: u64) -> Duration {
    let shift = u32::try_from(attempts.saturating_sub(1)).unwrap_or(u32::MAX).min(7);
    Duration::from_millis(10u64 << shift).min(Duration::from_secs(1))
}

impl<T: Record> SegmentedStream<T> {
    fn open(
        dir: &TakeDir,
        stream: Stream,
        fault: &WriteFault,
        host_ns: fn(&T) -> i64,
    ) -> Result<Self, RecorderError> {
        let (path, mut writer) = create_segment::<T>(dir, stream, 0, fault)?;
        let schema = writer.get_mut().get_mut().take_sum();
        Ok(SegmentedStream {
            stream,
            dir: dir.clone(),
            index: 0,
            path,
            writer,
            opened: Instant::now(),
            segment_rows: 0,
            closed: Vec::new(),
            current_closed: false,
            rows: Vec::new(),
            host_ns,
            fault: fault.clone(),
            sums: schema.map(|m| (stream.segment_file_name(0), m)).into_iter().collect(),
            waiting: None,
        })
    }

    /// True while the stream waits for its next segment and holds `max` rows or more.
    fn held_full(&self, max: usize) -> bool {
        self.waiting.is_some() && self.rows.len() >= max
    }

    /// Bytes of the open segment (0 while the next one has not opened).
    fn open_bytes(&self) -> u64 {
        if self.waiting.is_some() { 0 } else { self.segment_bytes() }
    }

    /// Queues the checksum of the message just written and synced.
    fn note_sum(&mut self) {
        let name = self.file_name();
        if let Some(m) = self.writer.get_mut().get_mut().take_sum() {
            self.sums.push((name, m));
        }
    }

    fn file_name(&self) -> String {
        self.stream.segment_file_name(self.index)
    }

    fn listing(&self) -> StreamSegments {
        let mut files = self.closed.clone();
        if !self.current_closed {
            files.push(SegmentFile { file: self.file_name(), rows: self.segment_rows });
        }
        StreamSegments { stream: self.stream.name().to_string(), files }
    }

    fn segment_bytes(&self) -> u64 {
        self.writer.get_ref().get_ref().bytes
    }

    /// Writes the buffered rows as one batch and syncs. Returns the rows' host times and the
    /// time the write plus sync took.
    fn flush(
        &mut self,
        pause: &WriterPause,
    ) -> Result<Option<(Vec<i64>, Duration)>, RecorderError> {
        if self.rows.is_empty() || self.waiting.is_some() {
            return Ok(None);
        }
        let batch = T::to_record_batch(&self.rows).map_err(|source| RecorderError::Schema {
            stream: self.stream.name(),
            source: Box::new(source),
        })?;
        let started = Instant::now();
        pause.wait_while_paused();
        let file = self.path.display().to_string();
        self.writer
            .write(&batch)
            .map_err(|source| RecorderError::Arrow { file: file.clone(), source })?;
        self.sync()?;
        self.note_sum();
        let took = started.elapsed();
        let hosts: Vec<i64> = self.rows.iter().map(self.host_ns).collect();
        self.segment_rows += self.rows.len() as u64;
        self.rows.clear();
        Ok(Some((hosts, took)))
    }

    fn sync(&mut self) -> Result<(), RecorderError> {
        let path = self.path.clone();
        self.writer.get_mut().flush().map_err(|e| io_err(&path, e))?;
        self.writer.get_ref().get_ref().file.sync_data().map_err(|e| io_err(&path, e))
    }

    /// Closes the current segment (end-of-stream marker, sync) and records it.
    fn close(&mut self) -> Result<(), RecorderError> {
        let file = self.path.display().to_string();
        self.writer.finish().map_err(|source| RecorderError::Arrow { file, source })?;
        self.sync()?;
        // The end-of-stream marker is no message; it is not logged.
        let _ = self.writer.get_mut().get_mut().take_sum();
        self.closed.push(SegmentFile { file: self.file_name(), rows: self.segment_rows });
        self.current_closed = true;
        Ok(())
    }

    /// Closes the current segment and opens the next. A next segment that does not open
    /// leaves the stream waiting (rows held) for [`SegmentedStream::retry_open`]; only the
    /// close itself (a write error) fails.
    fn rotate(&mut self) -> Result<(), RecorderError> {
        self.close()?;
        if let Err(e) = self.open_next() {
            let now = Instant::now();
            tracing::warn!(stream = self.stream.name(), "next segment did not open: {e}; retrying");
            let retry =
                OpenRetry { first_error: e.to_string(), since: now, attempts: 1, next_try: now };
            self.waiting = Some(OpenRetry { next_try: now + open_backoff(1), ..retry });
        }
        Ok(())
    }

    fn open_next(&mut self) -> Result<(), RecorderError> {
        let next = self.index + 1;
        let (path, writer) = create_segment::<T>(&self.dir, self.stream, next, &self.fault)?;
        self.index = next;
        self.path = path;
        self.writer = writer;
        self.note_sum();
        self.opened = Instant::now();
        self.segment_rows = 0;
        self.current_closed = false;
        tracing::info!(file = %self.path.display(), "recorder rotated to a new segment");
        Ok(())
    }

    /// Retries a waiting open once its backoff has passed (or at once with `force`): the
    /// `segment_retried` event when it opened, `None` while it still waits or nothing does,
    /// an error once it has failed for longer than `limit` (or, forced, at all).
    fn retry_open(
        &mut self,
        limit: Duration,
        force: bool,
    ) -> Result<Option<EventKind>, RecorderError> {
        let Some(mut r) = self.waiting.take() else { return Ok(None) };
        let now = Instant::now();
        if !force && now < r.next_try {
            self.waiting = Some(r);
            return Ok(None);
        }
        let file = self.dir.segment_path(self.stream, self.index + 1).display().to_string();
        let waited = now.duration_since(r.since);
        match self.open_next() {
            Ok(()) => {
                tracing::warn!(%file, attempts = r.attempts, "next segment opened after retries");
                Ok(Some(EventKind::SegmentRetried {
                    path: file,
                    reason: r.first_error,
                    attempts: r.attempts,
                    waited_ns: i64::try_from(waited.as_nanos()).unwrap_or(i64::MAX),
                }))
            }
            Err(e) => {
                r.attempts += 1;
                r.next_try = now + open_backoff(r.attempts);
                let error = (force || waited >= limit).then(|| RecorderError::SegmentOpen {
                    file,
                    attempts: r.attempts,
                    waited_s: waited.as_secs_f64(),
                    first: r.first_error.clone(),
                    last: e.to_string(),
                });
                self.waiting = Some(r);
                error.map_or(Ok(None), Err)
            }
        }
    }
}

/// Creates segment `index`: schema message into `<name>.tmp`, sync, rename into place, sync
/// the directory. The file never appears without its whole schema.
fn create_segment<T: Record>(
    dir: &TakeDir,
    stream: Stream,
    index: u32,
    fault: &WriteFault,
) -> Result<(PathBuf, SegmentWriter), RecorderError> {
    let path = dir.segment_path(stream, index);
    if path.exists() {
        return Err(RecorderError::TakeExists { dir: path.display().to_string() });
    }
    let tmp = path.with_file_name(format!("{}.tmp", stream.segment_file_name(index)));
    fault.check_open().map_err(|e| io_err(&tmp, e))?;
    let file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&tmp)
        .map_err(|e| io_err(&tmp, e))?;
    let buffered = BufWriter::with_capacity(1 << 20, CountingFile::new(file, fault.clone()));
    // 8-byte buffer alignment (the format's minimum) instead of the default 64: a batch of a
    // few frames has dozens of nested buffers, and 64-byte padding would double its size.
    let arrow_err = |source| RecorderError::Arrow { file: tmp.display().to_string(), source };
    let options = IpcWriteOptions::try_new(8, false, MetadataVersion::V5).map_err(arrow_err)?;
    let mut writer =
        StreamWriter::try_new_with_options(buffered, &T::schema(), options).map_err(arrow_err)?;
    writer.get_mut().flush().map_err(|e| io_err(&tmp, e))?;
    writer.get_ref().get_ref().file.sync_data().map_err(|e| io_err(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
    sync_dir(dir.root())?;
    Ok((path, writer))
}

/// The take's checksum log, appended and synced after the segments at every flush.
struct ChecksumLog {
    path: PathBuf,
    file: File,
    fault: WriteFault,
}

impl ChecksumLog {
    fn create(dir: &TakeDir, fault: WriteFault) -> Result<Self, RecorderError> {
        let path = dir.root().join(CHECKSUM_FILE);
        let file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        Ok(ChecksumLog { path, file, fault })
    }

    /// Writes and syncs the queued checksums of every stream.
    fn append(
        &mut self,
        queues: &mut [&mut Vec<(String, MessageSum)>],
    ) -> Result<(), RecorderError> {
        let mut text = String::new();
        for q in queues.iter_mut() {
            for (file, sum) in q.drain(..) {
                text.push_str(&log_line(&file, &sum));
            }
        }
        if text.is_empty() {
            return Ok(());
        }
        let path = &self.path;
        self.fault.check().map_err(|e| io_err(path, e))?;
        self.file.write_all(text.as_bytes()).map_err(|e| io_err(path, e))?;
        self.file.sync_data().map_err(|e| io_err(path, e))
    }
}

struct Writer {
    cfg: RecorderConfig,
    shared: Arc<Shared>,
    frames_rx: Receiver<Item>,
    events_rx: Receiver<SessionEvent>,
    stop_rx: Receiver<()>,
    markers: SegmentedStream<ViconFrame>,
    headset: SegmentedStream<HeadsetSample>,
    events: SegmentedStream<SessionEvent>,
    marker_source: String,
    headset_source: String,
    next_event_id: u64,
    /// Bytes of the segments already closed.
    closed_bytes: u64,
    sum_log: ChecksumLog,
    /// The manifest as written at start (rewritten with the failure if the writer fails).
    manifest: TakeManifest,
    /// Rows dropped because their stream held [`RecorderConfig::held_rows_max`] rows while
    /// its next segment did not open.
    held_gaps: Gaps,
}

/// Most rows taken from a queue in one go before checking the flush deadline.
const DRAIN_CHUNK: usize = 4096;

impl Writer {
    fn run(mut self) -> WriterOutcome {
        let error = self.run_loop().err();
        let segments = vec![self.markers.listing(), self.headset.listing(), self.events.listing()];
        if let Some(e) = &error {
            self.note_failure(e, &segments);
        }
        WriterOutcome { segments, error, cpu_s: thread_cpu_seconds() }
    }

    /// Records a failure: in the shared state (refusing rows from now on), in the manifest at
    /// once (best effort: the disk may be full) and to the failure callback.
    fn note_failure(&self, e: &RecorderError, segments: &[StreamSegments]) {
        tracing::error!("recorder writer failed: {e}");
        let failure = RecorderFailure {
            error: e.to_string(),
            last_durable_host_ns: self.shared.last_durable_host_ns.load(Ordering::Relaxed),
            failed_host_ns: self.shared.clock.now_ns(),
        };
        *lock(&self.shared.failure) = Some(failure.clone());
        self.shared.failed.store(true, Ordering::SeqCst);
        let mut manifest = self.manifest.clone();
        manifest.segments = segments.to_vec();
        manifest.recorder_failure = Some(failure.clone());
        if let Err(m) = write_manifest_atomic(self.dir_root(), &manifest) {
            tracing::error!("recording the failure in the manifest failed too: {m}");
        }
        if let Some(notice) = &self.cfg.on_failure {
            (notice.0)(&failure);
        }
    }

    fn dir_root(&self) -> &Path {
        self.markers.dir.root()
    }

    /// Writes and syncs the checksums of the messages written since the last call.
    fn log_sums(&mut self) -> Result<(), RecorderError> {
        self.sum_log.append(&mut [
            &mut self.markers.sums,
            &mut self.headset.sums,
            &mut self.events.sums,
        ])
    }

    fn run_loop(&mut self) -> Result<(), RecorderError> {
        let interval = self.cfg.flush_interval;
        let mut next_flush = Instant::now() + interval;
        let mut stopping = false;
        loop {
            let timeout = next_flush.saturating_duration_since(Instant::now());
            crossbeam_channel::select! {
                recv(self.frames_rx) -> item => {
                    if let Ok(item) = item {
                        self.take_item(item);
                    }
                }
                recv(self.events_rx) -> event => {
                    if let Ok(event) = event {
                        self.take_event(event);
                    }
                }
                recv(self.stop_rx) -> _ => stopping = true,
                default(timeout) => {}
            }
            for _ in 0..DRAIN_CHUNK {
                match self.frames_rx.try_recv() {
                    Ok(item) => self.take_item(item),
                    Err(_) => break,
                }
            }
            while let Ok(event) = self.events_rx.try_recv() {
                self.take_event(event);
            }
            if self.shared.gaps_pending.swap(false, Ordering::AcqRel) || self.held_gaps_ready() {
                self.record_gaps();
            }
            if stopping {
                return self.finish();
            }
            let now = Instant::now();
            let idle_flush = self.cfg.sync_when_idle
                && self.frames_rx.is_empty()
                && self.events_rx.is_empty()
                && self.has_rows();
            if idle_flush {
                self.retry_opens(false)?;
                self.flush_all()?;
                self.rotate_due()?;
                next_flush = now + interval;
            } else if now >= next_flush {
                self.retry_opens(false)?;
                self.flush_all()?;
                self.rotate_due()?;
                next_flush += interval;
                if next_flush <= now {
                    next_flush = now + interval;
                }
            }
        }
    }

    fn has_rows(&self) -> bool {
        !(self.markers.rows.is_empty()
            && self.headset.rows.is_empty()
            && self.events.rows.is_empty())
    }

    fn mark_pending(&self, host_ns: i64) {
        // Only the writer stores this value, so a load-then-store is race free.
        if self.shared.oldest_pending_host_ns.load(Ordering::Relaxed) == i64::MAX {
            self.shared.oldest_pending_host_ns.store(host_ns, Ordering::Relaxed);
        }
    }

    fn take_item(&mut self, item: Item) {
        let max = self.cfg.held_rows_max;
        match item {
            Item::Vicon(f) if self.markers.held_full(max) => {
                self.shared.frames_dropped.fetch_add(1, Ordering::Relaxed);
                self.held_gaps.markers.drop_frame(u64::from(f.frame_number));
            }
            Item::Vicon(f) => {
                self.mark_pending(f.host_receive_ns);
                self.markers.rows.push(f);
            }
            Item::Headset(_, index) if self.headset.held_full(max) => {
                self.shared.headset_dropped.fetch_add(1, Ordering::Relaxed);
                self.held_gaps.headset.drop_frame(index);
            }
            Item::Headset(s, _) => {
                self.mark_pending(s.host_receive_ns);
                self.headset.rows.push(s);
            }
        }
    }

    fn take_event(&mut self, event: SessionEvent) {
        if self.events.held_full(self.cfg.held_rows_max) {
            // Events have no numbering to record a gap by: counted, and logged.
            self.shared.events_dropped.fetch_add(1, Ordering::Relaxed);
            tracing::error!(id = event.id, "event dropped: the events segment does not open");
            return;
        }
        self.events.rows.push(event);
    }

    /// Retries the opens of streams waiting for their next segment (see
    /// [`SegmentedStream::retry_open`]) and records each that worked.
    fn retry_opens(&mut self, force: bool) -> Result<(), RecorderError> {
        let limit = self.cfg.rotation_retry_for;
        let opened = [
            self.markers.retry_open(limit, force)?,
            self.headset.retry_open(limit, force)?,
            self.events.retry_open(limit, force)?,
        ];
        let mut any = false;
        for kind in opened.into_iter().flatten() {
            self.own_event(kind);
            any = true;
        }
        if any { self.log_sums() } else { Ok(()) }
    }

    /// Rows were dropped while a stream waited for its next segment, and it has opened: the
    /// drops are recorded then, as one run per stretch rather than one per loop.
    fn held_gaps_ready(&self) -> bool {
        (!self.held_gaps.markers.is_empty() && self.markers.waiting.is_none())
            || (!self.held_gaps.headset.is_empty() && self.headset.waiting.is_none())
    }

    fn waiting_with_rows(&self) -> bool {
        (self.markers.waiting.is_some() && !self.markers.rows.is_empty())
            || (self.headset.waiting.is_some() && !self.headset.rows.is_empty())
    }

    fn own_event(&mut self, kind: EventKind) {
        let id = self.next_event_id;
        self.next_event_id += 1;
        let host_ns = self.shared.clock.now_ns();
        self.events.rows.push(SessionEvent { id, host_ns, origin: "recorder".into(), kind });
    }

    fn record_gaps(&mut self) {
        let (markers, headset) = {
            let mut gaps = lock(&self.shared.gaps);
            (gaps.markers.take(), gaps.headset.take())
        };
        self.record_gap_runs(markers, headset, "recorder queue full");
        let (markers, headset) = (self.held_gaps.markers.take(), self.held_gaps.headset.take());
        self.record_gap_runs(
            markers,
            headset,
            "next segment did not open; rows held past the bound",
        );
    }

    fn record_gap_runs(&mut self, markers: Vec<(u64, u64)>, headset: Vec<(u64, u64)>, why: &str) {
        let reason = Some(why.to_string());
        for (runs, source) in
            [(markers, self.marker_source.clone()), (headset, self.headset_source.clone())]
        {
            for (first, last) in runs {
                tracing::warn!(source = %source, first, last, "recorder dropped rows");
                self.own_event(EventKind::SourceGap {
                    source: source.clone(),
                    first_missing: first,
                    last_missing: last,
                    count: last - first + 1,
                    reason: reason.clone(),
                });
            }
        }
    }

    fn flush_all(&mut self) -> Result<(), RecorderError> {
        self.shared.write_started_ns.store(self.shared.clock.now_ns(), Ordering::Relaxed);
        let result = self.flush_all_inner();
        self.shared.write_started_ns.store(i64::MAX, Ordering::Relaxed);
        result
    }

    fn flush_all_inner(&mut self) -> Result<(), RecorderError> {
        let pause = self.shared.pause.clone();
        let mut slowest: Option<(Duration, String)> = None;
        let mut note = |took: Duration, path: &Path| {
            if slowest.as_ref().is_none_or(|(d, _)| took > *d) {
                slowest = Some((took, path.display().to_string()));
            }
        };
        let mut latencies: Vec<i64> = Vec::new();
        if let Some((hosts, took)) = self.markers.flush(&pause)? {
            self.shared.frames_written.fetch_add(hosts.len() as u64, Ordering::Relaxed);
            latencies.extend(hosts);
            note(took, &self.markers.path);
        }
        if let Some((hosts, took)) = self.headset.flush(&pause)? {
            self.shared.headset_written.fetch_add(hosts.len() as u64, Ordering::Relaxed);
            latencies.extend(hosts);
            note(took, &self.headset.path);
        }
        // Events are written in host-time order within a batch.
        self.events.rows.sort_by_key(|e| e.host_ns);
        if let Some((hosts, took)) = self.events.flush(&pause)? {
            self.shared.events_written.fetch_add(hosts.len() as u64, Ordering::Relaxed);
            note(took, &self.events.path);
        }
        // Rows count as durable once their checksums are too.
        self.log_sums()?;
        let durable_ns = self.shared.clock.now_ns();
        if !latencies.is_empty() {
            let mut hist = lock(&self.shared.latency);
            for host in &latencies {
                hist.record((durable_ns - host).max(0) as u64);
            }
        }
        if slowest.is_some() {
            self.shared.last_durable_host_ns.store(durable_ns, Ordering::Relaxed);
            if !self.waiting_with_rows() {
                self.shared.oldest_pending_host_ns.store(i64::MAX, Ordering::Relaxed);
            }
        }
        let bytes =
            self.markers.open_bytes() + self.headset.open_bytes() + self.events.open_bytes();
        let closed = self.closed_bytes;
        self.shared.bytes_written.store(closed + bytes, Ordering::Relaxed);
        if let Some((took, path)) = slowest
            && took > self.cfg.stall_threshold
        {
            let held = (self.frames_rx.len() + self.events_rx.len()) as u64;
            self.shared.disk_stalls.fetch_add(1, Ordering::Relaxed);
            self.shared.frames_held_back.fetch_add(held, Ordering::Relaxed);
            tracing::warn!(file = %path, took_ms = took.as_secs_f64() * 1e3, held, "disk stall");
            self.own_event(EventKind::DiskStall {
                stall_ns: i64::try_from(took.as_nanos()).unwrap_or(i64::MAX),
                path: Some(path),
            });
        }
        Ok(())
    }

    fn rotate_due(&mut self) -> Result<(), RecorderError> {
        let (max_bytes, max_age) = (self.cfg.segment_max_bytes, self.cfg.segment_max_age);
        // A stream waiting for its next segment has nothing open to rotate.
        let due = |rows: u64, bytes: u64, opened: Instant, waiting: bool| {
            !waiting && rows > 0 && (bytes >= max_bytes || opened.elapsed() >= max_age)
        };
        let m = &self.markers;
        if due(m.segment_rows, m.segment_bytes(), m.opened, m.waiting.is_some()) {
            self.closed_bytes += self.markers.segment_bytes();
            self.markers.rotate()?;
        }
        let h = &self.headset;
        if due(h.segment_rows, h.segment_bytes(), h.opened, h.waiting.is_some()) {
            self.closed_bytes += self.headset.segment_bytes();
            self.headset.rotate()?;
        }
        let e = &self.events;
        if due(e.segment_rows, e.segment_bytes(), e.opened, e.waiting.is_some()) {
            self.closed_bytes += self.events.segment_bytes();
            self.events.rotate()?;
        }
        self.log_sums()
    }

    fn finish(&mut self) -> Result<(), RecorderError> {
        // Drain whatever is still queued, then write, sync and close.
        while let Ok(item) = self.frames_rx.try_recv() {
            self.take_item(item);
        }
        while let Ok(event) = self.events_rx.try_recv() {
            self.take_event(event);
        }
        // A stream still waiting for its next segment gets one last try: its held rows are
        // lost (and the take marked failed) only if that fails too.
        self.retry_opens(true)?;
        self.record_gaps();
        self.flush_all()?;
        self.markers.close()?;
        self.headset.close()?;
        self.events.close()?;
        let total = self.closed_bytes
            + self.markers.segment_bytes()
            + self.headset.segment_bytes()
            + self.events.segment_bytes();
        self.shared.bytes_written.store(total, Ordering::Relaxed);
        Ok(())
    }
}

/// CPU seconds (user + system) of the calling thread, from `/proc/thread-self/stat`.
pub fn thread_cpu_seconds() -> Option<f64> {
    proc_stat_cpu_seconds("/proc/thread-self/stat")
}

/// CPU seconds (user + system) of the whole process, from `/proc/self/stat`.
pub fn process_cpu_seconds() -> Option<f64> {
    proc_stat_cpu_seconds("/proc/self/stat")
}

/// Clock ticks per second of `/proc/*/stat` times (`USER_HZ`, 100 on Linux).
const USER_HZ: f64 = 100.0;

fn proc_stat_cpu_seconds(path: &str) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    parse_proc_stat_cpu(&text)
}

/// Parses utime + stime (fields 14 and 15) of a `/proc/<pid>/stat` line, in seconds.
fn parse_proc_stat_cpu(text: &str) -> Option<f64> {
    // The command name (field 2) is in parentheses and may contain spaces.
    let after = &text[text.rfind(')')? + 1..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    // `after` starts at field 3 (state), so utime (14) is index 11 and stime (15) index 12.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / USER_HZ)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_parse_takes_fields_14_and_15() {
        let line = "1234 (my (odd) name) S 1 2 3 4 5 6 7 8 9 10 250 50 0 0 20 0 1 0 100 0 0";
        // utime = 250 ticks, stime = 50 ticks at 100 Hz.
        assert_eq!(parse_proc_stat_cpu(line), Some(3.0));
        assert_eq!(parse_proc_stat_cpu("garbage"), None);
    }

    #[test]
    fn gap_runs_merge_consecutive_drops_only() {
        let mut g = GapRuns::default();
        for n in [5, 6, 7, 9, 10, 20] {
            g.drop_frame(n);
        }
        assert_eq!(g.take(), vec![(5, 7), (9, 10), (20, 20)]);
        assert!(g.take().is_empty());
    }
}
