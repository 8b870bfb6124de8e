//! The objects the emulator serves, built from a [`ViconFrame`]: the static ones (stream
//! info, application info, one subject info per subject) and the per-frame ones (contents,
//! frame info, hardware frame, latency, timecode, labeled and unlabeled reconstructions,
//! global segments). Layouts follow the SDK's `ViconCGStream` readers field for field.

use std::collections::{BTreeMap, BTreeSet};

use lingo_schemas::{ViconFrame, ViconTimecode};

use crate::emulator::timecode::wire_standard;
use crate::emulator::wire::{TICKS_PER_SECOND, Writer, ids};

/// Every object kind the emulator offers in its `ObjectEnums`.
pub fn supported() -> BTreeSet<u32> {
    [
        ids::CONTENTS,
        ids::STREAM_INFO,
        ids::SUBJECT_INFO,
        ids::FRAME_INFO,
        ids::HARDWARE_FRAME_INFO,
        ids::LATENCY_INFO,
        ids::TIMECODE,
        ids::APPLICATION_INFO,
        ids::LABELED_RECONS,
        ids::UNLABELED_RECONS,
        ids::GLOBAL_SEGMENTS,
    ]
    .into_iter()
    .collect()
}

/// The names of one subject: what its `SubjectInfo` lists, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubjectLayout {
    /// Subject name.
    pub name: String,
    /// Marker names; the marker id is the index.
    pub markers: Vec<String>,
    /// Segment names; the segment id is the index.
    pub segments: Vec<String>,
}

/// The names of every subject of a frame; a change is sent to clients as new static objects.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Layout {
    /// Subjects in frame order; the subject id is the index plus one.
    pub subjects: Vec<SubjectLayout>,
}

impl Layout {
    /// The layout of `frame`.
    pub fn of(frame: &ViconFrame) -> Layout {
        Layout {
            subjects: frame
                .subjects
                .iter()
                .map(|s| SubjectLayout {
                    name: s.name.clone(),
                    markers: s.markers.iter().map(|m| m.name.clone()).collect(),
                    segments: s.segments.iter().map(|g| g.name.clone()).collect(),
                })
                .collect(),
        }
    }
}

/// The subject id of subject index `i`.
fn subject_id(i: usize) -> u32 {
    u32::try_from(i + 1).unwrap_or(u32::MAX)
}

/// The frame period in 135 MHz ticks for `rate_hz` (0 when unknown).
pub fn frame_period_ticks(rate_hz: f64) -> i64 {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        (TICKS_PER_SECOND / rate_hz).round() as i64
    } else {
        0
    }
}

fn block(w: &mut Writer, tag: u32, body: impl FnOnce(&mut Writer)) {
    let m = w.begin(tag);
    body(w);
    w.end(m);
}

/// Writes the static objects `wanted` asks for: stream info, application info (Z up) and
/// one subject info per subject.
pub fn write_static(w: &mut Writer, wanted: &BTreeSet<u32>, layout: &Layout, rate_hz: f64) {
    if wanted.contains(&ids::STREAM_INFO) {
        block(w, ids::STREAM_INFO, |w| w.i64(frame_period_ticks(rate_hz)));
    }
    if wanted.contains(&ids::APPLICATION_INFO) {
        block(w, ids::APPLICATION_INFO, |w| w.u8(0)); // EZUp
    }
    if wanted.contains(&ids::SUBJECT_INFO) {
        for (i, s) in layout.subjects.iter().enumerate() {
            block(w, ids::SUBJECT_INFO, |w| {
                w.u32(subject_id(i));
                w.str(&s.name);
                w.count(s.segments.len());
                for (g, name) in s.segments.iter().enumerate() {
                    let id = g as u32;
                    w.u32(id); // parent: itself (each segment is a root)
                    w.u32(id);
                    for _ in 0..6 {
                        w.f32(0.0);
                    }
                    w.str(name);
                }
                w.count(s.markers.len());
                for (m, name) in s.markers.iter().enumerate() {
                    w.u32(m as u32);
                    w.str(name);
                }
                w.count(0); // attachments
            });
        }
    }
}

/// Row-major rotation matrix of a unit quaternion (x, y, z, w).
pub fn quaternion_matrix(q: [f64; 4]) -> [f64; 9] {
    let [x, y, z, w] = q;
    let n = (x * x + y * y + z * z + w * w).sqrt();
    let (x, y, z, w) = if n > 0.0 { (x / n, y / n, z / n, w / n) } else { (0.0, 0.0, 0.0, 1.0) };
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// What one frame carries on the wire, after fault injection.
#[derive(Debug, Clone, PartialEq)]
pub struct WireFrame {
    /// `FrameInfo` id: the SDK reports it plus one as the frame number.
    pub frame_id: u32,
    /// The frame (markers flagged occluded are left out of the labeled reconstructions).
    pub frame: ViconFrame,
    /// Named latency samples, seconds.
    pub latency: Vec<(String, f64)>,
}

/// Writes the per-frame objects `wanted` asks for; the latency info starts with the sample
/// "Emulator pacing", `pacing_s` (how late the frame went out), then `f.latency`.
pub fn write_frame(w: &mut Writer, wanted: &BTreeSet<u32>, f: &WireFrame, pacing_s: f64) {
    let has = |t: u32| wanted.contains(&t);
    if has(ids::CONTENTS) {
        write_contents(w, wanted, f);
    }
    block(w, ids::FRAME_INFO, |w| w.u32(f.frame_id));
    if has(ids::HARDWARE_FRAME_INFO)
        && let Some(hw) = f.frame.hardware_frame_number
    {
        block(w, ids::HARDWARE_FRAME_INFO, |w| w.u32(hw));
    }
    if has(ids::LATENCY_INFO) {
        block(w, ids::LATENCY_INFO, |w| {
            w.count(f.latency.len() + 1);
            w.str("Emulator pacing");
            w.f64(pacing_s);
            for (name, s) in &f.latency {
                w.str(name);
                w.f64(*s);
            }
        });
    }
    if has(ids::TIMECODE)
        && let Some(tc) = &f.frame.timecode
    {
        block(w, ids::TIMECODE, |w| write_timecode(w, tc));
    }
    if has(ids::LABELED_RECONS) {
        block(w, ids::LABELED_RECONS, |w| write_labeled(w, &f.frame));
    }
    if has(ids::UNLABELED_RECONS) {
        block(w, ids::UNLABELED_RECONS, |w| {
            w.count(f.frame.unlabeled_markers.len());
            for (k, p) in f.frame.unlabeled_markers.iter().enumerate() {
                w.f64(7.0);
                p.iter().for_each(|v| w.f64(*v));
                (0..9).for_each(|_| w.f64(0.0));
                w.u32(k as u32);
            }
        });
    }
    if has(ids::GLOBAL_SEGMENTS) {
        write_global_segments(w, &f.frame);
    }
}

/// Writes the `Contents` object: the per-frame objects this packet carries, whole.
fn write_contents(w: &mut Writer, wanted: &BTreeSet<u32>, f: &WireFrame) {
    let has = |t: u32| wanted.contains(&t);
    let mut table = BTreeMap::new();
    for t in [ids::FRAME_INFO, ids::LABELED_RECONS, ids::UNLABELED_RECONS, ids::LATENCY_INFO] {
        if has(t) {
            table.insert(t, 1u32);
        }
    }
    if has(ids::TIMECODE) && f.frame.timecode.is_some() {
        table.insert(ids::TIMECODE, 1u32);
    }
    block(w, ids::CONTENTS, |w| {
        w.count(table.len());
        for (k, v) in &table {
            w.u32(*k);
            w.u32(*v);
        }
        w.count(0); // nothing unchanged: every packet carries its objects whole
    });
}

/// Writes the labeled reconstructions' body: every marker not flagged occluded, with its
/// subject id and its marker id (the index in its subject).
fn write_labeled(w: &mut Writer, frame: &ViconFrame) {
    let visible: Vec<(u32, u32, [f64; 3])> = frame
        .subjects
        .iter()
        .enumerate()
        .flat_map(|(si, s)| {
            s.markers
                .iter()
                .enumerate()
                .filter(|(_, m)| !m.occluded)
                .map(move |(mi, m)| (subject_id(si), mi as u32, m.xyz))
        })
        .collect();
    w.count(visible.len());
    for (sid, mid, p) in visible {
        w.u32(sid);
        w.u32(mid);
        w.f64(7.0); // radius, mm
        p.iter().for_each(|v| w.f64(*v));
        (0..9).for_each(|_| w.f64(0.0));
        w.u32(0); // trajectory id
    }
}

/// Writes one `GlobalSegments` object per subject with segments: the segments not flagged
/// occluded, translation then row-major rotation matrix.
fn write_global_segments(w: &mut Writer, frame: &ViconFrame) {
    for (si, s) in frame.subjects.iter().enumerate() {
        if s.segments.is_empty() {
            continue;
        }
        block(w, ids::GLOBAL_SEGMENTS, |w| {
            w.u32(subject_id(si));
            let visible: Vec<_> =
                s.segments.iter().enumerate().filter(|(_, g)| !g.occluded).collect();
            w.count(visible.len());
            for (gi, g) in visible {
                w.u32(gi as u32);
                g.translation.iter().for_each(|v| w.f64(*v));
                quaternion_matrix(g.rotation_xyzw).iter().for_each(|v| w.f64(*v));
            }
        });
    }
}

/// Writes a `VTimecode` body in the order of the SDK's `VTimecode::Write`
/// (Vicon/CrossMarket/DataStream/ViconCGStream/Timecode.h in the SDK 1.11 source): hours,
/// minutes, seconds and frames as `u8`, subframe and subframes per frame as `u16`, then the
/// standard and the user bits as `u32`, and the field flag as `u8`.
fn write_timecode(w: &mut Writer, tc: &ViconTimecode) {
    let u8_of = |v: u32| u8::try_from(v).unwrap_or(u8::MAX);
    let u16_of = |v: u32| u16::try_from(v).unwrap_or(u16::MAX);
    w.u8(u8_of(tc.hours));
    w.u8(u8_of(tc.minutes));
    w.u8(u8_of(tc.seconds));
    w.u8(u8_of(tc.frames));
    w.u16(u16_of(tc.sub_frame));
    w.u16(u16_of(tc.sub_frames_per_frame));
    w.u32(wire_standard(tc.standard));
    w.u32(tc.user_bits);
    w.u8(u8::from(tc.field_flag));
}
