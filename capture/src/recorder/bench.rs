//! The recorder benchmark behind `lingo bench capture`: synthetic VICON frames (one subject,
//! `markers` labeled markers) at `marker_rate_hz` plus headset samples at `headset_hz` and one
//! console event per second, paced on the host clock by one producer thread, through the real
//! recorder into a real take directory. Reports frames offered, written and lost, source-to-
//! durable latency (host receive stamp to `fsync` done), CPU seconds per second and bytes per
//! second.
//!
//! A latency to durable means nothing without the disk under it, so each run also names the
//! take directory's filesystem and device (from `/proc/self/mountinfo`) and measures that
//! disk's own `fdatasync` latency (write plus `fdatasync` of a 4 KiB block, repeated) before
//! recording: the recorder's p99 is reported as a ratio to the disk's p99, the physical floor.
//! On tmpfs (or wherever a sync takes under [`NOOP_SYNC_NS`]) the figures are marked as no
//! durability figures.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use lingo_schemas::{
    ActorInfo, EventKind, HeadsetSample, LabeledMarker, LocationFlags, SCHEMA_VERSION,
    SessionEvent, SourceInfo, SourceKind, SubjectFrame, TakeManifest, ViconFrame,
};
use serde::Serialize;

use super::{
    LatencyHistogram, LatencySummary, Recorder, RecorderConfig, RecorderError, RecorderHandle,
    io_err, process_cpu_seconds,
};
use crate::clock::HostClock;

/// What one benchmark run measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderBenchReport {
    /// Requested duration, s.
    pub seconds: f64,
    /// Measured duration from first offer to the end of `stop`, s.
    pub elapsed_s: f64,
    /// VICON rate, Hz.
    pub marker_rate_hz: f64,
    /// Labeled markers per frame.
    pub markers: usize,
    /// Headset rate, Hz.
    pub headset_hz: f64,
    /// The recorder's flush interval, ms.
    pub flush_interval_ms: f64,
    /// Whether the recorder also synced whenever its queues were empty (group commit).
    pub sync_when_idle: bool,
    /// VICON frames offered to the recorder.
    pub frames_offered: u64,
    /// VICON frames durable in the take.
    pub frames_written: u64,
    /// Frames offered but not written (must be 0).
    pub frames_lost: u64,
    /// Headset samples offered.
    pub headset_offered: u64,
    /// Headset samples written.
    pub headset_written: u64,
    /// Events written (console events plus recorder events).
    pub events_written: u64,
    /// Source-to-durable latency of frames and samples.
    pub latency: LatencySummary,
    /// Frames whose offer happened more than one frame period after its due time (the
    /// producer, not the recorder, fell behind).
    pub late_offers: u64,
    /// Process CPU seconds per wall second (producer thread included).
    pub cpu_s_per_s: f64,
    /// Writer thread CPU seconds per wall second.
    pub writer_cpu_s_per_s: Option<f64>,
    /// Segment bytes written per second.
    pub bytes_per_s: f64,
    /// Disk stalls seen.
    pub disk_stalls: u64,
    /// Rows that waited in the queues during stalls.
    pub frames_held_back: u64,
    /// The disk under the take directory and its own sync latency.
    pub disk: DiskSync,
    /// The recorder's p99 source-to-durable latency over the disk's p99 `fdatasync` latency
    /// (`None` when the disk's p99 is 0).
    pub p99_over_disk_p99: Option<f64>,
}

/// A sync faster than this (20 µs) did not reach a device: the filesystem's fsync is a no-op.
pub const NOOP_SYNC_NS: u64 = 20_000;

/// Filesystems whose fsync never reaches a device.
const MEMORY_FILESYSTEMS: [&str; 3] = ["tmpfs", "ramfs", "devtmpfs"];

/// The filesystem holding a directory, from `/proc/self/mountinfo`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Filesystem {
    /// Filesystem type (`ext4`, `tmpfs`, ...).
    pub fstype: String,
    /// Its source device (`/dev/nvme0n1p2`, or a name such as `tmpfs`).
    pub device: String,
    /// Where it is mounted.
    pub mount_point: String,
}

/// The disk's own sync latency, measured in the same run as the recorder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiskSync {
    /// The filesystem of the take directory, if `/proc/self/mountinfo` names it.
    pub filesystem: Option<Filesystem>,
    /// Write plus `fdatasync` of one 4 KiB block, repeated.
    pub fdatasync: LatencySummary,
    /// True when syncs do not reach a device (a memory filesystem, or syncs under
    /// [`NOOP_SYNC_NS`]): then no latency here is a durability figure.
    pub sync_is_noop: bool,
}

/// Parses `/proc/self/mountinfo` text: the mount whose point is the longest prefix of `path`
/// (an absolute, canonical path).
pub fn filesystem_in(mountinfo: &str, path: &Path) -> Option<Filesystem> {
    let mut best: Option<(usize, Filesystem)> = None;
    for line in mountinfo.lines() {
        let Some((left, right)) = line.split_once(" - ") else { continue };
        let Some(point) = left.split(' ').nth(4) else { continue };
        let mount_point = point.replace("\\040", " ");
        let mut r = right.split(' ');
        let (Some(fstype), Some(device)) = (r.next(), r.next()) else { continue };
        if !path.starts_with(&mount_point) {
            continue;
        }
        let len = mount_point.len();
        // Later lines over the same point are mounted on top: they win a tie.
        if best.as_ref().is_none_or(|(l, _)| len >= *l) {
            let fs = Filesystem {
                fstype: fstype.to_string(),
                device: device.to_string(),
                mount_point: mount_point.clone(),
            };
            best = Some((len, fs));
        }
    }
    best.map(|(_, fs)| fs)
}

/// The filesystem holding `dir`.
pub fn filesystem_of(dir: &Path) -> Option<Filesystem> {
    let canonical = std::fs::canonicalize(dir).ok()?;
    let text = std::fs::read_to_string("/proc/self/mountinfo").ok()?;
    filesystem_in(&text, &canonical)
}

/// Measures `samples` writes plus `fdatasync`s of a 4 KiB block in a scratch file in `dir`
/// (removed afterwards), and names the filesystem.
pub fn probe_disk(dir: &Path, samples: usize) -> Result<DiskSync, RecorderError> {
    let path: PathBuf = dir.join(".lingo-fdatasync-probe");
    let mut file = std::fs::File::create(&path).map_err(|e| io_err(&path, e))?;
    let block = [0x5Au8; 4096];
    let mut hist = LatencyHistogram::new();
    for _ in 0..samples.max(1) {
        let t = Instant::now();
        file.write_all(&block).map_err(|e| io_err(&path, e))?;
        file.sync_data().map_err(|e| io_err(&path, e))?;
        hist.record(u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX));
    }
    drop(file);
    let _ = std::fs::remove_file(&path);
    let filesystem = filesystem_of(dir);
    let memory =
        filesystem.as_ref().is_some_and(|f| MEMORY_FILESYSTEMS.contains(&f.fstype.as_str()));
    let fdatasync = hist.summary();
    let sync_is_noop = memory || (fdatasync.p50_ms * 1e6) < NOOP_SYNC_NS as f64;
    Ok(DiskSync { filesystem, fdatasync, sync_is_noop })
}

/// The manifest of a benchmark take.
pub fn bench_manifest(
    take_id: &str,
    marker_rate_hz: f64,
    headset_hz: f64,
    clock: &HostClock,
) -> TakeManifest {
    TakeManifest {
        schema_version: SCHEMA_VERSION.to_string(),
        take_id: take_id.to_string(),
        scene_id: "bench".into(),
        actor: ActorInfo { id: "synthetic".into(), height_m: None, notes: None },
        marker_layout: "synthetic".into(),
        sources: vec![
            SourceInfo {
                name: "vicon".into(),
                kind: SourceKind::Simulated,
                frame: "vicon_z_up_mm".into(),
                units: "mm".into(),
                nominal_rate_hz: Some(marker_rate_hz),
            },
            SourceInfo {
                name: "headset".into(),
                kind: SourceKind::Headset,
                frame: "openxr_stage_y_up_m".into(),
                units: "m".into(),
                nominal_rate_hz: Some(headset_hz),
            },
        ],
        calibration: None,
        planner_seed: 0,
        start_unix_ns: clock.origin_unix_ns(),
        stop_unix_ns: None,
        host_epoch_unix_ns: Some(clock.origin_unix_ns()),
        recorder_failure: None,
        repairs: Vec::new(),
        software_version: format!("lingo {}", env!("CARGO_PKG_VERSION")),
        segments: Vec::new(),
    }
}

/// A synthetic frame: `markers` markers on a slow circle, values changing every frame.
pub fn synthetic_frame(
    frame_number: u32,
    rate_hz: f64,
    markers: usize,
    host_ns: i64,
) -> ViconFrame {
    let t = f64::from(frame_number) / rate_hz.max(1.0);
    let marker_list = (0..markers)
        .map(|k| {
            let a = t + k as f64 * 0.1;
            LabeledMarker {
                name: format!("M{k:03}"),
                xyz: [1000.0 * a.cos(), 1000.0 * a.sin(), 10.0 * k as f64],
                occluded: false,
            }
        })
        .collect();
    ViconFrame {
        frame_number,
        hardware_frame_number: Some(frame_number),
        frame_rate_hz: rate_hz,
        timecode: None,
        host_receive_ns: host_ns,
        est_capture_ns: host_ns,
        latency_s: 0.0,
        subjects: vec![SubjectFrame {
            name: "actor".into(),
            markers: marker_list,
            segments: vec![],
        }],
        unlabeled_markers: vec![],
    }
}

/// Runs the benchmark (see the module docs) into a new take under `dir` with the default
/// recorder settings and the given flush interval.
pub fn bench_recorder(
    seconds: f64,
    marker_rate_hz: f64,
    markers: usize,
    headset_hz: f64,
    dir: &Path,
    flush_interval: Duration,
) -> Result<RecorderBenchReport, RecorderError> {
    let cfg = RecorderConfig { flush_interval, ..RecorderConfig::default() };
    bench_recorder_with(seconds, marker_rate_hz, markers, headset_hz, dir, cfg)
}

/// [`bench_recorder`] with full recorder settings (e.g. `sync_when_idle`).
pub fn bench_recorder_with(
    seconds: f64,
    marker_rate_hz: f64,
    markers: usize,
    headset_hz: f64,
    dir: &Path,
    cfg: RecorderConfig,
) -> Result<RecorderBenchReport, RecorderError> {
    let (flush_interval, sync_when_idle) = (cfg.flush_interval, cfg.sync_when_idle);
    if !(seconds > 0.0 && marker_rate_hz > 0.0 && headset_hz >= 0.0) {
        return Err(RecorderError::Config(
            "bench: seconds and marker rate must be > 0, headset rate >= 0".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let disk = probe_disk(dir, 200)?;
    let clock = HostClock::new();
    let take_id = format!("bench-{}", clock.origin_unix_ns());
    let take_dir = dir.join(&take_id);
    let manifest = bench_manifest(&take_id, marker_rate_hz, headset_hz, &clock);
    let (recorder, handle) = Recorder::start(&take_dir, manifest, cfg, clock.clone())?;
    let cpu0 = process_cpu_seconds();
    let t0 = clock.now_ns();
    let offers = offer_paced(&handle, &clock, t0, seconds, marker_rate_hz, markers, headset_hz);
    let summary = recorder.stop(clock.origin_unix_ns() + clock.now_ns())?;
    let elapsed_s = (clock.now_ns() - t0) as f64 / 1e9;
    let cpu = match (cpu0, process_cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / elapsed_s,
        _ => f64::NAN,
    };
    let stats = summary.stats;
    let disk_p99 = disk.fdatasync.p99_ms;
    let p99_over_disk_p99 = (disk_p99 > 0.0).then(|| stats.durable_latency.p99_ms / disk_p99);
    Ok(RecorderBenchReport {
        seconds,
        elapsed_s,
        marker_rate_hz,
        markers,
        headset_hz,
        flush_interval_ms: flush_interval.as_secs_f64() * 1e3,
        sync_when_idle,
        frames_offered: offers.frames,
        frames_written: stats.frames_written,
        frames_lost: offers.frames.saturating_sub(stats.frames_written),
        headset_offered: offers.headset,
        headset_written: stats.headset_written,
        events_written: stats.events_written,
        latency: stats.durable_latency,
        late_offers: offers.late,
        cpu_s_per_s: cpu,
        writer_cpu_s_per_s: summary.writer_cpu_s.map(|c| c / elapsed_s),
        bytes_per_s: stats.bytes_written as f64 / elapsed_s,
        disk_stalls: stats.disk_stalls,
        frames_held_back: stats.frames_held_back,
        disk,
        p99_over_disk_p99,
    })
}

/// What the bench's producer offered the recorder.
#[derive(Debug, Default)]
struct Offers {
    frames: u64,
    headset: u64,
    /// Frames offered more than a frame period after they were due.
    late: u64,
}

/// The producer loop: one VICON frame per tick on the host clock from `t0`, headset samples
/// at `headset_hz` between them and one console event per second.
fn offer_paced(
    handle: &RecorderHandle,
    clock: &HostClock,
    t0: i64,
    seconds: f64,
    marker_rate_hz: f64,
    markers: usize,
    headset_hz: f64,
) -> Offers {
    // Template frame, cloned per tick with fresh numbers and stamps (the names are fixed).
    let template = synthetic_frame(0, marker_rate_hz, markers, 0);
    let total_frames = (seconds * marker_rate_hz).round() as u64;
    let frame_ns = 1e9 / marker_rate_hz;
    let headset_ns = if headset_hz > 0.0 { 1e9 / headset_hz } else { f64::INFINITY };
    let per_second = marker_rate_hz.round().max(1.0) as u64;
    let mut offers = Offers::default();
    for k in 0..total_frames {
        let due = t0 + (k as f64 * frame_ns) as i64;
        let now = clock.now_ns();
        if now < due {
            std::thread::sleep(
                clock.instant_at(due).saturating_duration_since(std::time::Instant::now()),
            );
        } else if now - due > frame_ns as i64 {
            offers.late += 1;
        }
        let host = clock.now_ns();
        let _ = handle.record_vicon(bench_frame(&template, k, host, marker_rate_hz));
        offers.frames += 1;
        while (offers.headset as f64) * headset_ns <= (host - t0) as f64 {
            let _ = handle.record_headset(bench_headset(host));
            offers.headset += 1;
        }
        if k % per_second == 0 {
            let id = k / per_second + 1;
            let _ = handle.record_event(SessionEvent {
                id,
                host_ns: host,
                origin: "controller".into(),
                kind: EventKind::Note { text: format!("tick {id}") },
            });
        }
    }
    offers
}

/// Tick `k` of the bench stream: `template` renumbered, stamped `host` and its markers moved.
fn bench_frame(template: &ViconFrame, k: u64, host: i64, marker_rate_hz: f64) -> ViconFrame {
    let mut frame = template.clone();
    frame.frame_number = u32::try_from(k).unwrap_or(u32::MAX);
    frame.hardware_frame_number = Some(frame.frame_number);
    frame.host_receive_ns = host;
    frame.est_capture_ns = host;
    let phase = k as f64 / marker_rate_hz;
    for (i, m) in frame.subjects.iter_mut().flat_map(|s| s.markers.iter_mut()).enumerate() {
        m.xyz[0] = 1000.0 * (phase + i as f64 * 0.1).cos();
    }
    frame
}

/// A tracked headset sample stamped `host`, moving on a circle.
fn bench_headset(host: i64) -> HeadsetSample {
    let s = host as f32 * 1e-9;
    HeadsetSample {
        xr_time_ns: host.max(1),
        host_receive_ns: host,
        est_capture_ns: host,
        position: [s.sin(), 1.6, s.cos()],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        flags: LocationFlags::from_bits(0xF),
        space: "view".into(),
        left_grip: None,
        right_grip: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_mount_prefix_names_the_filesystem() {
        let info = "22 28 0:21 / /proc rw - proc proc rw\n\
28 1 254:0 / / rw,relatime - ext4 /dev/vda rw\n\
31 28 0:28 / /tmp rw - tmpfs tmpfs rw,size=4k\n\
40 28 259:2 / /data\\040disk rw - xfs /dev/nvme0n1p2 rw\n";
        let fs = |p: &str| filesystem_in(info, Path::new(p)).map(|f| (f.fstype, f.device));
        assert_eq!(fs("/tmp/x/take"), Some(("tmpfs".into(), "tmpfs".into())));
        assert_eq!(fs("/home/u"), Some(("ext4".into(), "/dev/vda".into())));
        assert_eq!(fs("/data disk/takes"), Some(("xfs".into(), "/dev/nvme0n1p2".into())));
        // A path merely sharing a string prefix is not under the mount.
        assert_eq!(fs("/tmpfoo"), Some(("ext4".into(), "/dev/vda".into())));
    }
}
