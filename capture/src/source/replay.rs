//! Replay of a recorded take as marker and headset sources.
//!
//! The segments of a stream (`markers-NNN.arrows`, `headset-NNN.arrows`, Arrow IPC stream
//! format) are read in order, one batch at a time, so a long take never sits in memory whole.
//! Frames keep their source stamps (frame numbers, timecodes, `XrTime`); host times are
//! re-stamped on the replaying clock: frame `i` is due at `start + (h_i - h_0) / speed`, where
//! `h` are the recorded `host_receive_ns` and `h_0` is the take's first host time over both
//! streams, so markers and headset stay in step, and it is stamped with that due time (not
//! the instant the sleep ended), so replays differ only by their start. At max speed rows are
//! stamped when pulled. `est_capture_ns` keeps its recorded distance to the receive time. A corrupt or truncated segment gives an error naming the file and the
//! byte offset of the message that failed.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use arrow_array::RecordBatch;
use arrow_ipc::reader::StreamReader;
use lingo_schemas::{HeadsetSample, Record, SourceInfo, SourceKind, ViconFrame};

use crate::clock::HostClock;
use crate::source::playback::sleep_until;
use crate::source::{HeadsetSource, MarkerSource, SourceError};

/// How fast a take is replayed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplaySpeed {
    /// Original timing divided by this factor (1 = as recorded, 2 = twice as fast).
    Factor(f64),
    /// As fast as the consumer pulls.
    Max,
}

impl ReplaySpeed {
    /// Parses `1`, `2.5` or `max`.
    pub fn parse(text: &str) -> Option<ReplaySpeed> {
        if text.eq_ignore_ascii_case("max") {
            return Some(ReplaySpeed::Max);
        }
        text.parse::<f64>().ok().filter(|f| f.is_finite() && *f > 0.0).map(ReplaySpeed::Factor)
    }
}

/// The segment files of `stream` (`markers`, `headset`, `events`) in a take, in order.
pub fn segment_files(take_dir: &Path, stream: &str) -> Result<Vec<PathBuf>, SourceError> {
    let io = |err| SourceError::Io {
        source_name: format!("replay:{stream}"),
        path: take_dir.display().to_string(),
        err,
    };
    let mut found: Vec<(u32, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(take_dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(num) = name
            .strip_prefix(stream)
            .and_then(|r| r.strip_prefix('-'))
            .and_then(|r| r.strip_suffix(".arrows"))
        else {
            continue;
        };
        if num.len() >= 3
            && num.bytes().all(|b| b.is_ascii_digit())
            && let Ok(n) = num.parse::<u32>()
        {
            found.push((n, entry.path()));
        }
    }
    found.sort();
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// Counts the bytes the IPC reader has consumed, to name the offset of a bad message.
struct Counting<R> {
    inner: R,
    count: Arc<AtomicU64>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// The segment being read: its name, the IPC reader and the byte count under it.
type OpenSegment = (String, StreamReader<Counting<BufReader<File>>>, Arc<AtomicU64>);

/// Reads the rows of one stream across its segments, a batch at a time.
struct SegmentRows<T> {
    name: String,
    files: VecDeque<PathBuf>,
    current: Option<OpenSegment>,
    rows: VecDeque<T>,
}

impl<T: Record> SegmentRows<T> {
    fn new(name: &str, files: Vec<PathBuf>) -> Self {
        SegmentRows {
            name: name.to_string(),
            files: files.into(),
            current: None,
            rows: VecDeque::new(),
        }
    }

    fn bad(&self, file: &str, offset: u64, what: String) -> SourceError {
        SourceError::BadInput {
            source_name: self.name.clone(),
            message: format!("{file}: at byte offset {offset}: {what}"),
        }
    }

    fn open(&mut self, path: &Path) -> Result<(), SourceError> {
        let file = path.display().to_string();
        let f = File::open(path).map_err(|err| SourceError::Io {
            source_name: self.name.clone(),
            path: file.clone(),
            err,
        })?;
        let count = Arc::new(AtomicU64::new(0));
        let reader = Counting { inner: BufReader::new(f), count: count.clone() };
        let reader = StreamReader::try_new(reader, None)
            .map_err(|e| self.bad(&file, 0, format!("reading the schema message: {e}")))?;
        self.current = Some((file, reader, count));
        Ok(())
    }

    /// The next row, `None` after the last segment.
    fn next(&mut self) -> Result<Option<T>, SourceError> {
        loop {
            if let Some(row) = self.rows.pop_front() {
                return Ok(Some(row));
            }
            if self.current.is_none() {
                let Some(path) = self.files.pop_front() else {
                    return Ok(None);
                };
                self.open(&path)?;
            }
            let Some((file, reader, count)) = self.current.as_mut() else {
                continue;
            };
            let offset = count.load(Ordering::Relaxed);
            match reader.next() {
                None => self.current = None,
                Some(Ok(batch)) => {
                    let rows = decode::<T>(&batch).map_err(|e| format!("decoding the batch: {e}"));
                    match rows {
                        Ok(rows) => self.rows.extend(rows),
                        Err(msg) => {
                            let file = file.clone();
                            return Err(self.bad(&file, offset, msg));
                        }
                    }
                }
                Some(Err(e)) => {
                    let file = file.clone();
                    return Err(self.bad(&file, offset, format!("reading a message: {e}")));
                }
            }
        }
    }
}

fn decode<T: Record>(batch: &RecordBatch) -> Result<Vec<T>, lingo_schemas::SchemaError> {
    T::from_record_batch(batch)
}

/// The first host receive time of a stream (peeking at its first batch), if any.
fn first_host_ns<T: Record>(
    files: &[PathBuf],
    name: &str,
    host: fn(&T) -> i64,
) -> Result<Option<i64>, SourceError> {
    let mut rows: SegmentRows<T> = SegmentRows::new(name, files.to_vec());
    Ok(rows.next()?.map(|r| host(&r)))
}

/// The replay clock shared by the marker and headset replays of one take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayTiming {
    /// Speed.
    pub speed: ReplaySpeed,
    /// The recorded host time that maps to the replay start, ns.
    pub take_origin_ns: i64,
    /// Host time on the replaying clock at which the take origin plays (`None`: at connect).
    pub start_host_ns: Option<i64>,
}

impl ReplayTiming {
    /// Timing for a take: the origin is the first host time over its marker and headset streams.
    pub fn for_take(take_dir: &Path, speed: ReplaySpeed) -> Result<ReplayTiming, SourceError> {
        let m = first_host_ns::<ViconFrame>(
            &segment_files(take_dir, "markers")?,
            "replay:markers",
            |f| f.host_receive_ns,
        )?;
        let h = first_host_ns::<HeadsetSample>(
            &segment_files(take_dir, "headset")?,
            "replay:headset",
            |s| s.host_receive_ns,
        )?;
        let take_origin_ns = match (m, h) {
            (Some(a), Some(b)) => a.min(b),
            (a, b) => a.or(b).unwrap_or(0),
        };
        Ok(ReplayTiming { speed, take_origin_ns, start_host_ns: None })
    }

    /// When a recorded host time plays on the replaying clock (`None` at max speed).
    fn due(&self, start: i64, recorded_ns: i64) -> Option<i64> {
        match self.speed {
            ReplaySpeed::Max => None,
            ReplaySpeed::Factor(f) => {
                Some(start + ((recorded_ns - self.take_origin_ns) as f64 / f).round() as i64)
            }
        }
    }
}

/// Shared state of both replays: the rows, the timing and the start.
struct Replayer<T> {
    rows: SegmentRows<T>,
    timing: ReplayTiming,
    start: Option<i64>,
}

impl<T: Record> Replayer<T> {
    fn connect(&mut self, clock: &HostClock) {
        if self.start.is_none() {
            self.start = Some(self.timing.start_host_ns.unwrap_or_else(|| clock.now_ns()));
        }
    }

    /// The next row and its new receive time: the time it was due at (so that two replays of
    /// a take at one speed stamp it alike, up to their start), or now at max speed.
    fn next(
        &mut self,
        clock: &HostClock,
        host: fn(&T) -> i64,
    ) -> Result<Option<(T, i64)>, SourceError> {
        let Some(row) = self.rows.next()? else {
            return Ok(None);
        };
        let start = self.start.unwrap_or_else(|| clock.now_ns());
        let stamp = match self.timing.due(start, host(&row)) {
            Some(due) => {
                sleep_until(clock, due);
                due
            }
            None => clock.now_ns(),
        };
        Ok(Some((row, stamp)))
    }
}

/// A recorded take's marker stream played as a marker source.
pub struct ReplayMarkerSource {
    inner: Replayer<ViconFrame>,
    name: String,
    rate_hz: Option<f64>,
}

impl ReplayMarkerSource {
    /// Replays `take_dir`'s markers at `speed`, on the take's own origin.
    pub fn open(take_dir: &Path, speed: ReplaySpeed) -> Result<ReplayMarkerSource, SourceError> {
        let timing = ReplayTiming::for_take(take_dir, speed)?;
        Self::open_with(take_dir, timing)
    }

    /// Replays with a given timing (share one between the marker and headset replays).
    pub fn open_with(
        take_dir: &Path,
        timing: ReplayTiming,
    ) -> Result<ReplayMarkerSource, SourceError> {
        let files = segment_files(take_dir, "markers")?;
        let name = "replay:markers".to_string();
        let rate_hz = first_rate(&files, &name)?;
        let rows = SegmentRows::new(&name, files);
        Ok(ReplayMarkerSource { inner: Replayer { rows, timing, start: None }, name, rate_hz })
    }
}

fn first_rate(files: &[PathBuf], name: &str) -> Result<Option<f64>, SourceError> {
    let mut rows: SegmentRows<ViconFrame> = SegmentRows::new(name, files.to_vec());
    Ok(rows.next()?.map(|f| f.frame_rate_hz).filter(|r| *r > 0.0))
}

impl MarkerSource for ReplayMarkerSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.name.clone(),
            kind: SourceKind::Replay,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: self.rate_hz,
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.inner.connect(clock);
        Ok(())
    }

    fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        Ok(self.inner.next(clock, |f: &ViconFrame| f.host_receive_ns)?.map(|(mut f, now)| {
            let latency = f.host_receive_ns.saturating_sub(f.est_capture_ns).max(0);
            f.host_receive_ns = now;
            f.est_capture_ns = now - latency;
            f
        }))
    }
}

/// A recorded take's headset stream played as a headset source.
pub struct ReplayHeadsetSource {
    inner: Replayer<HeadsetSample>,
    name: String,
}

impl ReplayHeadsetSource {
    /// Replays `take_dir`'s headset samples at `speed`, on the take's own origin.
    pub fn open(take_dir: &Path, speed: ReplaySpeed) -> Result<ReplayHeadsetSource, SourceError> {
        let timing = ReplayTiming::for_take(take_dir, speed)?;
        Self::open_with(take_dir, timing)
    }

    /// Replays with a given timing (share one between the marker and headset replays).
    pub fn open_with(
        take_dir: &Path,
        timing: ReplayTiming,
    ) -> Result<ReplayHeadsetSource, SourceError> {
        let files = segment_files(take_dir, "headset")?;
        let name = "replay:headset".to_string();
        let rows = SegmentRows::new(&name, files);
        Ok(ReplayHeadsetSource { inner: Replayer { rows, timing, start: None }, name })
    }
}

impl HeadsetSource for ReplayHeadsetSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.name.clone(),
            kind: SourceKind::Replay,
            frame: "openxr_stage_y_up_m".into(),
            units: "m".into(),
            nominal_rate_hz: None,
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.inner.connect(clock);
        Ok(())
    }

    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError> {
        Ok(self.inner.next(clock, |s: &HeadsetSample| s.host_receive_ns)?.map(|(mut s, now)| {
            let latency = s.host_receive_ns.saturating_sub(s.est_capture_ns);
            s.host_receive_ns = now;
            s.est_capture_ns = now - latency;
            s
        }))
    }
}

/// `(frame_number, est_capture_ns)` of every marker frame of a take, in recorded order, read a
/// batch at a time (the frames themselves are not kept).
pub fn marker_capture_times(take_dir: &Path) -> Result<Vec<(u32, i64)>, SourceError> {
    let mut rows: SegmentRows<ViconFrame> =
        SegmentRows::new("replay:markers", segment_files(take_dir, "markers")?);
    let mut out = Vec::new();
    while let Some(f) = rows.next()? {
        out.push((f.frame_number, f.est_capture_ns));
    }
    Ok(out)
}

/// Reads every row of a stream in a take (all segments, in order), for tests and tools.
pub fn read_stream<T: Record>(take_dir: &Path, stream: &str) -> Result<Vec<T>, SourceError> {
    let mut rows: SegmentRows<T> =
        SegmentRows::new(&format!("replay:{stream}"), segment_files(take_dir, stream)?);
    let mut out = Vec::new();
    while let Some(r) = rows.next()? {
        out.push(r);
    }
    Ok(out)
}
