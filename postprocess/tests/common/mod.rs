//! Test takes written directly with the schemas types and Arrow IPC, from known body motion of
//! the built-in body (so that every stored value has an independent expected value), and a
//! solver that answers with that known motion.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use arrow_ipc::writer::StreamWriter;
use lingo_body::{BodyModel, BodyParams, MarkerLayout};
use lingo_postprocess::fit::MarkerObs;
use lingo_postprocess::pipeline::{BodySolver, BodyTrack, FittedFrame, PipelineError};
use lingo_schemas::{
    ActorInfo, EventKind, Hand, Instruction, LabeledMarker, Record, SegmentFile, SessionEvent,
    SourceInfo, SourceKind, StreamSegments, SubjectFrame, TakeManifest, ViconFrame,
};

/// Source rate of the test takes, Hz.
pub const RATE: f64 = 120.0;
/// Host clock of source frame 0, ns.
pub const T0_NS: i64 = 5_000_000_000;

/// The known motion: walking-like root travel along +x with swinging arms and legs; `phase`
/// makes takes differ.
pub fn truth(t: f64, phase: f64) -> (Vec<f64>, [f64; 3]) {
    let mut pose = vec![0.0; lingo_body::POSE_LEN];
    let w = 2.0 * std::f64::consts::PI * 0.8;
    let s = (w * t + phase).sin();
    pose[1] = 0.3 * (0.5 * t + phase).sin(); // root yaw
    pose[3] = 0.4 * s; // left hip
    pose[6] = -0.4 * s; // right hip
    pose[12] = 0.5 * (1.0 + s); // left knee
    pose[15] = 0.5 * (1.0 - s); // right knee
    pose[3 * 16 + 2] = -1.1 + 0.2 * s; // left shoulder down
    pose[3 * 17 + 2] = 1.1 + 0.2 * s; // right shoulder down
    pose[3 * 18 + 1] = 0.6 + 0.3 * s; // left elbow
    pose[3 * 19 + 1] = -0.6 - 0.5 * (w * t).cos().abs(); // right elbow (reaches)
    (pose, [0.35 * t + phase * 0.1, 0.02 * s, 0.1 * t])
}

/// VICON (Z up, mm) from the canonical world (Y up, m).
pub fn to_vicon_mm(p: [f64; 3]) -> [f64; 3] {
    [p[0] * 1000.0, -p[2] * 1000.0, p[1] * 1000.0]
}

/// Known marker positions (world, m) of the built-in layout at time `t`.
pub fn truth_markers(t: f64, phase: f64) -> Vec<[f64; 3]> {
    let model = BodyModel::builtin();
    let bound = MarkerLayout::builtin().bind(model).unwrap();
    let (pose, trans) = truth(t, phase);
    let mut ws = model.workspace();
    model.skin_into(&BodyParams { betas: &[], pose: &pose, trans }, &mut ws).unwrap();
    bound.positions(ws.vertices()).unwrap()
}

/// What a test take holds.
#[derive(Debug, Clone)]
pub struct TakeSpec {
    /// Take id.
    pub id: String,
    /// Motion phase.
    pub phase: f64,
    /// Source frames.
    pub frames: usize,
    /// (time s, motion type, text, target object) per instruction advance.
    pub advances: Vec<(f64, &'static str, &'static str, Option<&'static str>)>,
    /// (time s, grasp?, hand, object) per hand mark.
    pub marks: Vec<(f64, bool, Hand, &'static str)>,
}

impl TakeSpec {
    /// A 4 s take: walk, pick up the cup with the right hand, drink, put it down.
    pub fn standard(id: &str, phase: f64) -> TakeSpec {
        TakeSpec {
            id: id.into(),
            phase,
            frames: 480,
            advances: vec![
                (0.0, "walk_forward", "walk to the cup", Some("cup_0")),
                (1.2, "pick_up", "pick up the cup with your right hand", Some("cup_0")),
                (2.0, "drink", "drink from the cup", Some("cup_0")),
                (3.0, "put_down", "put down the cup", Some("cup_0")),
            ],
            marks: vec![(1.5, true, Hand::Right, "cup_0"), (3.5, false, Hand::Right, "cup_0")],
        }
    }
}

/// Writes a segment of batches of 120 rows and returns its lines of the checksum log, as the
/// recorder writes them (`<file> <start> <end> <crc32c>` per message: the schema message and
/// each batch; the end-of-stream marker is no message), computed here from the bytes the
/// writer produced after each message.
fn write_stream<T: Record>(path: &Path, rows: &[T]) -> String {
    let mut w = StreamWriter::try_new(Vec::new(), &T::schema()).unwrap();
    let mut ends = vec![w.get_ref().len()];
    for chunk in rows.chunks(120) {
        w.write(&T::to_record_batch(chunk).unwrap()).unwrap();
        ends.push(w.get_ref().len());
    }
    w.finish().unwrap();
    let bytes = w.into_inner().unwrap();
    std::fs::write(path, &bytes).unwrap();
    let name = path.file_name().unwrap().to_str().unwrap();
    let mut log = String::new();
    let mut start = 0;
    for end in ends {
        let crc = crc32c::crc32c(&bytes[start..end]);
        log.push_str(&format!("{name} {start} {end} {crc:08x}\n"));
        start = end;
    }
    log
}

/// The start and end byte of record batch `k` of a segment written by [`write_take`] (from
/// the take's checksum log).
pub fn batch_span(dir: &Path, file: &str, k: usize) -> (usize, usize) {
    let log = std::fs::read_to_string(dir.join(CHECKSUM_FILE)).unwrap();
    let spans: Vec<(usize, usize)> = log
        .lines()
        .filter(|l| l.starts_with(&format!("{file} ")))
        .map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            (f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect();
    // spans[0] is the schema message
    spans[k + 1]
}

/// File name of a take's checksum log.
pub const CHECKSUM_FILE: &str = "checksums.crc32c";

/// Host time of a take time, ns.
pub fn host_ns(t: f64) -> i64 {
    T0_NS + (t * 1e9).round() as i64
}

/// One VICON frame at `RATE`: subject `subject` with `markers`, captured at host time `ns`
/// and received 4 ms later (the reported latency).
pub fn vicon_frame(number: u32, ns: i64, subject: &str, markers: Vec<LabeledMarker>) -> ViconFrame {
    ViconFrame {
        frame_number: number,
        hardware_frame_number: None,
        frame_rate_hz: RATE,
        timecode: None,
        host_receive_ns: ns + 4_000_000,
        est_capture_ns: ns,
        latency_s: 0.004,
        subjects: vec![SubjectFrame { name: subject.into(), markers, segments: vec![] }],
        unlabeled_markers: vec![],
    }
}

/// Writes a take folder under `root`; returns its path. Marker damage: marker 5 occluded for
/// 6 frames (spline), marker 10 for 120 frames (rigid fill), one spike on marker 3.
pub fn write_take(root: &Path, spec: &TakeSpec) -> PathBuf {
    write_take_at(root, spec, 0)
}

/// [`write_take`] with every host time `shift_ns` later and the wall times with them, as
/// a second recording of the same performance would be.
pub fn write_take_at(root: &Path, spec: &TakeSpec, shift_ns: i64) -> PathBuf {
    let host_ns = |t: f64| host_ns(t) + shift_ns;
    let dir = root.join(&spec.id);
    std::fs::create_dir_all(&dir).unwrap();
    let layout = MarkerLayout::builtin();
    let mut frames = Vec::new();
    for k in 0..spec.frames {
        let t = k as f64 / RATE;
        let pts = truth_markers(t, spec.phase);
        let markers = layout
            .markers
            .iter()
            .zip(&pts)
            .enumerate()
            .map(|(i, (m, p))| {
                let occluded =
                    (i == 5 && (100..106).contains(&k)) || (i == 10 && (200..320).contains(&k));
                let mut xyz = if occluded { [0.0; 3] } else { to_vicon_mm(*p) };
                if i == 3 && k == 50 {
                    xyz[2] += 150.0;
                }
                LabeledMarker { name: m.name.clone(), xyz, occluded }
            })
            .collect();
        let mut frame = vicon_frame(1000 + k as u32, host_ns(t), "actor", markers);
        frame.hardware_frame_number = Some(frame.frame_number);
        frames.push(frame);
    }
    let mut events = vec![SessionEvent {
        id: 1,
        host_ns: host_ns(0.0) - 1_000_000,
        origin: "daemon".into(),
        kind: EventKind::TakeStart { take_id: spec.id.clone(), name: spec.id.clone() },
    }];
    for (k, (t, motion, text, object)) in spec.advances.iter().enumerate() {
        events.push(SessionEvent {
            id: events.len() as u64 + 1,
            host_ns: host_ns(*t),
            origin: "controller".into(),
            kind: EventKind::InstructionAdvanced(Instruction {
                index: k as u32,
                text: (*text).into(),
                motion_type: (*motion).into(),
                target_object: object.map(String::from),
                goal: None,
            }),
        });
    }
    for (t, grasp, hand, object) in &spec.marks {
        let kind = if *grasp {
            EventKind::Grasp { hand: *hand, object_id: (*object).into() }
        } else {
            EventKind::Release { hand: *hand, object_id: (*object).into() }
        };
        events.push(SessionEvent {
            id: events.len() as u64 + 1,
            host_ns: host_ns(*t),
            origin: "assistant".into(),
            kind,
        });
    }
    events.sort_by_key(|e| e.host_ns);
    let mut sums = write_stream(&dir.join("markers-000.arrows"), &frames);
    sums += &write_stream(&dir.join("events-000.arrows"), &events);
    std::fs::write(dir.join(CHECKSUM_FILE), sums).unwrap();
    let segments = vec![
        segment("markers", "markers-000.arrows", frames.len()),
        segment("events", "events-000.arrows", events.len()),
    ];
    let manifest = test_manifest(&spec.id, &layout.name, segments, shift_ns);
    manifest.save(&dir.join("take.json")).unwrap();
    dir
}

/// The manifest of one stream's single segment.
fn segment(stream: &str, file: &str, rows: usize) -> StreamSegments {
    StreamSegments {
        stream: stream.into(),
        files: vec![SegmentFile { file: file.into(), rows: rows as u64 }],
    }
}

/// The manifest of a test take recorded from VICON at [`RATE`] with `layout` named.
fn test_manifest(
    id: &str,
    layout: &str,
    segments: Vec<StreamSegments>,
    shift_ns: i64,
) -> TakeManifest {
    TakeManifest {
        schema_version: lingo_schemas::SCHEMA_VERSION.into(),
        take_id: id.into(),
        scene_id: "living_room".into(),
        actor: ActorInfo { id: "test".into(), height_m: None, notes: None },
        marker_layout: layout.into(),
        sources: vec![SourceInfo {
            name: "vicon".into(),
            kind: SourceKind::Vicon,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: Some(RATE),
        }],
        calibration: None,
        planner_seed: 1,
        start_unix_ns: 1_700_000_000_000_000_000 + shift_ns,
        stop_unix_ns: Some(1_700_000_004_000_000_000 + shift_ns),
        host_epoch_unix_ns: None,
        recorder_failure: None,
        repairs: Vec::new(),
        software_version: "test".into(),
        segments,
    }
}

/// Writes a take folder of `frames` alone (no events) under `root`; returns its path.
pub fn write_frames_take(root: &Path, id: &str, layout: &str, frames: &[ViconFrame]) -> PathBuf {
    let dir = root.join(id);
    std::fs::create_dir_all(&dir).unwrap();
    let sums = write_stream(&dir.join("markers-000.arrows"), frames);
    std::fs::write(dir.join(CHECKSUM_FILE), sums).unwrap();
    let segments = vec![segment("markers", "markers-000.arrows", frames.len())];
    test_manifest(id, layout, segments, 0).save(&dir.join("take.json")).unwrap();
    dir
}

/// A solver that returns the known motion (by the take's phase) and records how far the
/// markers it was given are from the known markers.
pub struct Oracle {
    /// Phase per take id.
    pub phases: Vec<(String, f64)>,
    /// Per take: marker errors (m) of every visible marker of every store frame.
    pub errors: Mutex<Vec<(String, Vec<f64>)>>,
}

impl Oracle {
    /// An oracle for these takes.
    pub fn new(specs: &[TakeSpec]) -> Oracle {
        Oracle {
            phases: specs.iter().map(|s| (s.id.clone(), s.phase)).collect(),
            errors: Mutex::new(vec![]),
        }
    }
}

impl BodySolver for Oracle {
    fn id(&self) -> String {
        "oracle".into()
    }
    fn model(&self) -> &BodyModel {
        BodyModel::builtin()
    }
    fn solve(
        &self,
        take_id: &str,
        _layout: &MarkerLayout,
        markers: &[MarkerObs],
    ) -> Result<BodyTrack, PipelineError> {
        let phase = self
            .phases
            .iter()
            .find(|p| p.0 == take_id)
            .ok_or_else(|| PipelineError::Solver(format!("unknown take {take_id}")))?
            .1;
        let mut errs = Vec::new();
        let frames = markers
            .iter()
            .enumerate()
            .map(|(k, obs)| {
                let t = k as f64 / 30.0;
                for (o, p) in obs.iter().zip(truth_markers(t, phase)) {
                    if let Some(o) = o {
                        errs.push(
                            ((o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2) + (o[2] - p[2]).powi(2))
                                .sqrt(),
                        );
                    }
                }
                let (pose, trans) = truth(t, phase);
                FittedFrame { pose, trans, marker_rms_m: 0.001, marker_residual_m: vec![] }
            })
            .collect();
        self.errors.lock().unwrap().push((take_id.to_string(), errs));
        Ok(BodyTrack { betas: vec![0.0; 10], frames, sheet: vec![] })
    }
}

/// Every file under `dir` with its bytes and modification time.
pub fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
                out.push((p.clone(), std::fs::read(&p).unwrap(), mtime));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
