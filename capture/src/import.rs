//! `lingo capture import FILE.c3d|FILE.csm`: an offline import of a marker file into a take,
//! written by the recorder as a recorded take is (no daemon, no control protocol). The take's
//! markers are VICON Z-up millimetres; the manifest lists the markers' source and, after it,
//! the file as it came (`file:NAME`, with its own frame such as `c3d_+y_up_m` and units), and
//! the marker layout and scene the user gave. C3D EVENT entries become `note` events at their
//! times.

use std::path::{Path, PathBuf};

use lingo_schemas::{EventKind, SessionEvent, SourceInfo, SourceKind, TakeManifest};

use crate::c3d::axes::Axis;
use crate::c3d::{C3dError, Event};
use crate::clock::HostClock;
use crate::recorder::{Recorder, RecorderConfig, RecorderError};
use crate::session::{new_take_manifest, next_take_id, unix_now_ns};
use crate::source::c3d::load_c3d_with;
use crate::source::csm::{CsmError, CsmFile};
use crate::source::playback::MarkerTable;

/// Why an import failed.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The C3D file is unreadable or malformed.
    #[error(transparent)]
    C3d(#[from] C3dError),
    /// The CSM file is unreadable or malformed.
    #[error(transparent)]
    Csm(#[from] CsmError),
    /// The file is neither `.c3d` nor `.csm`.
    #[error("{file}: unknown marker file type; expected a .c3d or .csm file")]
    UnknownType {
        /// The file.
        file: String,
    },
    /// `--up` was given for a file whose axes are fixed (CSM is always Z up).
    #[error("{file}: {message}")]
    Option {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The take could not be written.
    #[error("take {dir}: {source}")]
    Recorder {
        /// The take directory.
        dir: String,
        /// The recorder's error.
        source: RecorderError,
    },
    /// A frame or event was not accepted by the recorder (its queue was sized for the file).
    #[error("take {dir}: the recorder dropped {what}")]
    Dropped {
        /// The take directory.
        dir: String,
        /// What was dropped.
        what: String,
    },
}

/// What the take is given besides the file.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// The scene the take is of.
    pub scene_id: String,
    /// The marker layout's name (or file).
    pub marker_layout: String,
    /// The actor's id.
    pub actor_id: String,
    /// The vertical axis of the file, overriding what a C3D file says.
    pub up: Option<Axis>,
}

/// The take an import wrote.
#[derive(Debug, Clone)]
pub struct ImportedTake {
    /// Take id.
    pub take_id: String,
    /// Its directory.
    pub dir: PathBuf,
    /// Frames written.
    pub frames: usize,
    /// Markers per frame.
    pub markers: usize,
    /// File events written as notes.
    pub events: usize,
    /// The file's frame and units as it came.
    pub origin: SourceInfo,
}

/// A marker file read: the table in VICON Z-up millimetres, its events, the file as it came.
struct Loaded {
    table: MarkerTable,
    events: Vec<Event>,
    origin: SourceInfo,
}

fn load(path: &Path, up: Option<Axis>) -> Result<Loaded, ImportError> {
    let file = path.display().to_string();
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    let origin = |frame: String, units: String, rate: f64| SourceInfo {
        name: format!("file:{name}"),
        kind: SourceKind::Replay,
        frame,
        units,
        nominal_rate_hz: Some(rate),
    };
    match ext.as_deref() {
        Some("c3d") => {
            let c3d = load_c3d_with(path, up)?;
            let t = &c3d.to_vicon;
            let frame = format!("{} ({}, up from {})", t.file_frame(), c3d.processor, t.up_from);
            let origin = origin(frame, t.units.clone(), c3d.table.rate_hz);
            Ok(Loaded { table: c3d.table, events: c3d.events, origin })
        }
        Some("csm") => {
            if up.is_some_and(|a| a != Axis { index: 2, sign: 1.0 }) {
                let message = "--up: a CSM file is always Z up".to_string();
                return Err(ImportError::Option { file, message });
            }
            let csm = CsmFile::load(path)?;
            let origin = origin("csm_+z_up_mm".into(), "mm".into(), csm.table.rate_hz);
            Ok(Loaded { table: csm.table, events: Vec::new(), origin })
        }
        _ => Err(ImportError::UnknownType { file }),
    }
}

fn manifest(take_id: &str, loaded: &Loaded, opts: &ImportOptions) -> TakeManifest {
    let markers = SourceInfo {
        name: format!("import:{}", loaded.table.subject),
        kind: SourceKind::Replay,
        frame: "vicon_z_up_mm".into(),
        units: "mm".into(),
        nominal_rate_hz: Some(loaded.table.rate_hz),
    };
    new_take_manifest(
        take_id,
        &opts.scene_id,
        &opts.actor_id,
        &opts.marker_layout,
        vec![markers, loaded.origin.clone()],
        0,
    )
}

/// Imports `file` as a new take under `takes_dir`.
pub fn import_take(
    file: &Path,
    takes_dir: &Path,
    opts: &ImportOptions,
) -> Result<ImportedTake, ImportError> {
    let loaded = load(file, opts.up)?;
    let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let take_id = next_take_id(takes_dir, unix_now_ns(), &stem);
    let dir = takes_dir.join(&take_id);
    let fail = |source| ImportError::Recorder { dir: dir.display().to_string(), source };
    // Queues hold the whole file, so that no row is dropped (a drop would be a gap).
    let cfg = RecorderConfig {
        queue_capacity: loaded.table.frames().max(1),
        event_queue_capacity: loaded.events.len() + 2,
        // Rows are stamped on a timeline of the file's own, ahead of the clock: a disk-stall
        // event stamped now would fall out of order among them, and offline it means nothing.
        stall_threshold: std::time::Duration::from_secs(86_400),
        ..RecorderConfig::default()
    };
    let clock = HostClock::new();
    let (recorder, handle) =
        Recorder::start(&dir, manifest(&take_id, &loaded, opts), cfg, clock.clone())
            .map_err(fail)?;
    let t0 = clock.now_ns();
    let rows = timeline(&loaded, &take_id, &stem, t0);
    let dropped = |what: String| ImportError::Dropped { dir: dir.display().to_string(), what };
    let mut events = rows.events.into_iter();
    if let Some(start) = events.next() {
        handle.record_event(start).map_err(|_| dropped("the take_start event".into()))?;
    }
    for (k, frame) in rows.frames.into_iter().enumerate() {
        handle.record_vicon(frame).map_err(|_| dropped(format!("frame row {k}")))?;
    }
    for e in events {
        let what = format!("event {}", e.id);
        handle.record_event(e).map_err(|_| dropped(what))?;
    }
    drop(handle);
    recorder.stop(unix_now_ns()).map_err(fail)?;
    Ok(ImportedTake {
        take_id,
        dir,
        frames: loaded.table.frames(),
        markers: loaded.table.marker_names.len(),
        events: loaded.events.len(),
        origin: loaded.origin,
    })
}

/// The rows of a take, in host time order.
struct Timeline {
    frames: Vec<lingo_schemas::ViconFrame>,
    /// take_start, the file's events (notes), take_stop.
    events: Vec<SessionEvent>,
}

/// Stamps row `k` at `t0 + k / rate` and each file event at its time from frame 1.
fn timeline(loaded: &Loaded, take_id: &str, name: &str, t0: i64) -> Timeline {
    let t = &loaded.table;
    let period_ns = 1e9 / t.rate_hz;
    let host = |row: f64| t0 + (row * period_ns).round() as i64;
    let frames = (0..t.frames()).filter_map(|k| t.frame(k, host(k as f64), 0.0)).collect();
    let last = host(t.frames().saturating_sub(1) as f64);
    let first_frame = f64::from(t.frame_numbers.first().copied().unwrap_or(1));
    let event = |id: u64, host_ns: i64, kind: EventKind| SessionEvent {
        id,
        host_ns,
        origin: "import".into(),
        kind,
    };
    let mut notes: Vec<(i64, String)> = loaded
        .events
        .iter()
        .map(|e| {
            // Frame 1 is at time 0, so row k (frame first + k) is at (first - 1 + k) / rate.
            let row = e.time_s * t.rate_hz - (first_frame - 1.0);
            let text = format!("c3d event: {} {} at {:.4} s", e.context, e.label, e.time_s);
            (host(row).clamp(t0, last), text)
        })
        .collect();
    notes.sort_by_key(|(h, _)| *h);
    let (take_id, name) = (take_id.to_string(), name.to_string());
    let start = EventKind::TakeStart { take_id: take_id.clone(), name: name.clone() };
    let mut events = vec![event(1, t0, start)];
    for (k, (h, text)) in notes.into_iter().enumerate() {
        events.push(event(k as u64 + 2, h, EventKind::Note { text }));
    }
    let stop = EventKind::TakeStop { take_id, name };
    events.push(event(events.len() as u64 + 1, last, stop));
    Timeline { frames, events }
}
