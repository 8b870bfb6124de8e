//! Playing frames on the host clock: the [`Pacer`] that schedules frame `k` at
//! `start + k / rate` (computed from the index, so no drift accumulates), and the
//! [`MarkerTable`] that file importers (CSM, C3D) fill and [`MarkerTablePlayer`] plays.

use std::time::Duration;

use lingo_schemas::{LabeledMarker, SourceInfo, SourceKind, SubjectFrame, ViconFrame};

use crate::clock::HostClock;
use crate::source::SourceError;

/// Schedules frames at a fixed rate on the host clock, or not at all (unpaced, for benchmarks).
#[derive(Debug, Clone)]
pub struct Pacer {
    period_ns: f64,
    pace: bool,
    start_ns: Option<i64>,
}

impl Pacer {
    /// A pacer at `rate_hz`; with `pace == false` every frame is due at once.
    pub fn new(rate_hz: f64, pace: bool) -> Pacer {
        let period_ns = if rate_hz.is_finite() && rate_hz > 0.0 { 1e9 / rate_hz } else { 0.0 };
        Pacer { period_ns, pace, start_ns: None }
    }

    /// Fixes the host time of frame index 0 (the first call to [`Pacer::wait`] does it too).
    pub fn start_at(&mut self, host_ns: i64) {
        self.start_ns = Some(host_ns);
    }

    /// The host time frame `index` is due, once started.
    pub fn due_ns(&self, index: u64) -> Option<i64> {
        self.start_ns.map(|s| s + (index as f64 * self.period_ns).round() as i64)
    }

    /// Sleeps until frame `index` is due (when pacing) and returns the host time after it.
    pub fn wait(&mut self, clock: &HostClock, index: u64) -> i64 {
        if self.start_ns.is_none() {
            self.start_ns = Some(clock.now_ns());
        }
        if self.pace
            && let Some(due) = self.due_ns(index)
        {
            sleep_until(clock, due);
        }
        clock.now_ns()
    }
}

/// Sleeps until `host_ns` on `clock` (returns at once if it has passed).
pub fn sleep_until(clock: &HostClock, host_ns: i64) {
    let now = clock.now_ns();
    if host_ns > now {
        std::thread::sleep(Duration::from_nanos((host_ns - now) as u64));
    }
}

/// Markers of one subject over a whole file, as an importer read them.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerTable {
    /// The file it came from (for errors and the manifest).
    pub file: String,
    /// Subject name.
    pub subject: String,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Units of the coordinates, e.g. `mm`.
    pub units: String,
    /// Marker names, in column order.
    pub marker_names: Vec<String>,
    /// Frame number of each row.
    pub frame_numbers: Vec<u32>,
    /// Row-major positions, `frame_numbers.len() * marker_names.len()`; `None` where occluded.
    pub positions: Vec<Option<[f64; 3]>>,
}

impl MarkerTable {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frame_numbers.len()
    }

    /// The markers of row `row`, `None` past the end.
    pub fn row(&self, row: usize) -> Option<&[Option<[f64; 3]>]> {
        let n = self.marker_names.len();
        self.positions.get(row * n..(row + 1) * n)
    }

    /// Row `row` as a VICON frame with the given host stamps (occluded markers are zeros, as
    /// the SDK reports them).
    pub fn frame(&self, row: usize, host_receive_ns: i64, latency_s: f64) -> Option<ViconFrame> {
        let values = self.row(row)?;
        let markers = self
            .marker_names
            .iter()
            .zip(values)
            .map(|(name, p)| LabeledMarker {
                name: name.clone(),
                xyz: p.unwrap_or([0.0; 3]),
                occluded: p.is_none(),
            })
            .collect();
        let frame_number = *self.frame_numbers.get(row)?;
        Some(ViconFrame {
            frame_number,
            hardware_frame_number: None,
            frame_rate_hz: self.rate_hz,
            timecode: None,
            host_receive_ns,
            est_capture_ns: ViconFrame::estimate_capture_ns(host_receive_ns, latency_s),
            latency_s,
            subjects: vec![SubjectFrame { name: self.subject.clone(), markers, segments: vec![] }],
            unlabeled_markers: vec![],
        })
    }
}

/// Plays a [`MarkerTable`] as a marker source, paced at its rate or as fast as pulled.
#[derive(Debug, Clone)]
pub struct MarkerTablePlayer {
    table: MarkerTable,
    name: String,
    pacer: Pacer,
    next_row: usize,
    latency_s: f64,
}

impl MarkerTablePlayer {
    /// A player of `table` named `name`; `pace` plays at the file's rate.
    pub fn new(table: MarkerTable, name: &str, pace: bool) -> MarkerTablePlayer {
        let pacer = Pacer::new(table.rate_hz, pace);
        MarkerTablePlayer { table, name: name.to_string(), pacer, next_row: 0, latency_s: 0.0 }
    }

    /// The table being played.
    pub fn table(&self) -> &MarkerTable {
        &self.table
    }

    /// Sets the latency reported per frame (`est_capture_ns = receive - latency`).
    pub fn set_latency_s(&mut self, latency_s: f64) {
        self.latency_s = if latency_s.is_finite() { latency_s.max(0.0) } else { 0.0 };
    }

    /// The source description for the manifest.
    pub fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.name.clone(),
            kind: SourceKind::Replay,
            frame: format!("vicon_z_up_{}", self.table.units),
            units: self.table.units.clone(),
            nominal_rate_hz: Some(self.table.rate_hz),
        }
    }

    /// Starts (or restarts the clock of) playback; frames continue where they were.
    pub fn connect(&mut self, clock: &HostClock) {
        let now = clock.now_ns();
        // Keep the schedule continuous after a reconnect: row `next_row` is due now.
        let back = (self.next_row as f64 * 1e9 / self.table.rate_hz.max(f64::MIN_POSITIVE)).round();
        self.pacer.start_at(now - back as i64);
    }

    /// The next frame, paced; `None` after the last row.
    pub fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        if self.next_row >= self.table.frames() {
            return Ok(None);
        }
        let host = self.pacer.wait(clock, self.next_row as u64);
        let frame = self.table.frame(self.next_row, host, self.latency_s);
        self.next_row += 1;
        Ok(frame)
    }
}
