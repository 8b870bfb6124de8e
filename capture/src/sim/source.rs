//! The simulated actor's streams: a VICON-like marker source, a headset source and the
//! planner that hands the daemon the instructions the actor performs.
//!
//! Marker frame `k` shows the body at `t = k / rate`. Coordinates are converted from the stage
//! frame (Y up, m) to VICON's (Z up, mm): `x_v = x`, `y_v = −z`, `z_v = y`, × 1000. Noise,
//! occlusions, label swaps and dropouts are drawn from a generator seeded by the seed and the
//! frame index, so a frame is the same however the stream is pulled.

use lingo_planner::rng::SplitMix64;
use std::sync::Arc;

use lingo_body::SkinWorkspace;
use lingo_planner::{Instruction, Planner};
use lingo_schemas::{
    HeadsetSample, LabeledMarker, LocationFlags, SegmentPose, SourceInfo, SourceKind, SubjectFrame,
    ViconFrame,
};
use nalgebra::{UnitQuaternion, Vector3};

use super::SimActor;
use crate::clock::HostClock;
use crate::source::playback::Pacer;
use crate::source::{HeadsetSource, MarkerSource, SourceError};

/// Name of the simulated sources.
pub const SIM_SOURCE_NAME: &str = "sim";

/// Stage point (Y up, m) to VICON (Z up, mm).
pub fn stage_to_vicon_mm(p: [f64; 3]) -> [f64; 3] {
    [p[0] * 1000.0, -p[2] * 1000.0, p[1] * 1000.0]
}

/// Stage rotation (x y z w) to VICON's frame: conjugated by the +90° turn about x that maps
/// the stage axes to VICON's.
pub fn stage_to_vicon_rotation(q: [f64; 4]) -> [f64; 4] {
    let m = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let v = m * r * m.inverse();
    [v.coords.x, v.coords.y, v.coords.z, v.coords.w]
}

/// The stage → VICON map of a take whose VICON world is tilted by `tilt_deg` about its x axis
/// after the axis turn ([`SimConfig::vicon_tilt_deg`](super::SimConfig::vicon_tilt_deg)).
#[derive(Debug, Clone, Copy)]
struct StageToVicon {
    tilt: UnitQuaternion<f64>,
}

impl StageToVicon {
    fn new(tilt_deg: f64) -> StageToVicon {
        StageToVicon {
            tilt: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt_deg.to_radians()),
        }
    }

    /// A stage point (m) in the tilted VICON world (mm).
    fn point_mm(&self, p: [f64; 3]) -> [f64; 3] {
        let v = self.tilt * Vector3::from(stage_to_vicon_mm(p));
        [v.x, v.y, v.z]
    }

    /// A stage orientation of the headset rigid body in the tilted VICON world.
    fn rotation(&self, q: [f64; 4]) -> [f64; 4] {
        let v = stage_to_vicon_rotation(q);
        let r = self.tilt
            * UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[3], v[0], v[1], v[2]));
        [r.coords.x, r.coords.y, r.coords.z, r.coords.w]
    }
}

/// Marker source `sim`: the actor's markers and its headset rigid body, in VICON convention.
pub struct SimMarkerSource {
    actor: Arc<SimActor>,
    ws: SkinWorkspace,
    clean: Vec<[f64; 3]>,
    pacer: Pacer,
    next_index: u64,
    frames: u64,
}

impl SimMarkerSource {
    /// A source over `actor`, producing its configured duration at its marker rate.
    pub fn new(actor: Arc<SimActor>) -> SimMarkerSource {
        let cfg = actor.config();
        let frames = (cfg.duration_s.max(0.0) * cfg.marker_rate_hz).floor() as u64;
        let pacer = Pacer::new(cfg.marker_rate_hz, cfg.pace);
        let ws = actor.model().workspace();
        SimMarkerSource { actor, ws, clean: Vec::new(), pacer, next_index: 0, frames }
    }

    /// Time of frame `index`, s.
    pub fn time_of(&self, index: u64) -> f64 {
        index as f64 / self.actor.config().marker_rate_hz.max(f64::MIN_POSITIVE)
    }

    /// Whether frame `index` is dropped.
    fn dropped(&self, index: u64) -> bool {
        let mut rng =
            SplitMix64(self.actor.config().seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
        rng.unit() < self.actor.config().dropout_prob
    }

    /// Frame `index` (0-based; frame number `index + 1`) stamped with `host_receive_ns`.
    pub fn frame_at(
        &mut self,
        index: u64,
        host_receive_ns: i64,
    ) -> Result<ViconFrame, SourceError> {
        let cfg = self.actor.config().clone();
        let to_vicon = StageToVicon::new(cfg.vicon_tilt_deg);
        let t = self.time_of(index);
        let bad = |e: super::SimError| SourceError::BadInput {
            source_name: SIM_SOURCE_NAME.into(),
            message: format!("frame {index}: {e}"),
        };
        self.actor.markers_at(t, &mut self.ws, &mut self.clean).map_err(bad)?;
        let (hp, hq) = self.actor.headset_at(t, &mut self.ws).map_err(bad)?;
        let mut rng =
            SplitMix64(cfg.seed.rotate_left(17) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut markers: Vec<LabeledMarker> = self
            .actor
            .marker_names()
            .iter()
            .zip(&self.clean)
            .map(|(name, p)| {
                let v = to_vicon.point_mm(*p);
                let noisy = v.map(|c| c + cfg.noise_mm * rng.normal());
                if rng.unit() < cfg.occlusion_prob {
                    LabeledMarker { name: name.clone(), xyz: [0.0; 3], occluded: true }
                } else {
                    LabeledMarker { name: name.clone(), xyz: noisy, occluded: false }
                }
            })
            .collect();
        if markers.len() >= 2 && rng.unit() < cfg.swap_prob {
            let n = markers.len();
            let a = (rng.unit() * n as f64) as usize % n;
            let b = (a + 1 + (rng.unit() * (n - 1) as f64) as usize % (n - 1)) % n;
            let (xa, xb) = (markers[a].xyz, markers[b].xyz);
            markers[a].xyz = xb;
            markers[b].xyz = xa;
        }
        let number = u32::try_from(index + 1).unwrap_or(u32::MAX);
        let latency_s = 0.002;
        Ok(ViconFrame {
            frame_number: number,
            hardware_frame_number: Some(number),
            frame_rate_hz: cfg.marker_rate_hz,
            timecode: None,
            host_receive_ns,
            est_capture_ns: ViconFrame::estimate_capture_ns(host_receive_ns, latency_s),
            latency_s,
            subjects: vec![SubjectFrame {
                name: cfg.subject.clone(),
                markers,
                segments: vec![SegmentPose {
                    name: "headset".into(),
                    translation: to_vicon.point_mm(hp),
                    rotation_xyzw: to_vicon.rotation(hq),
                    occluded: false,
                }],
            }],
            unlabeled_markers: Vec::new(),
        })
    }
}

impl MarkerSource for SimMarkerSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: SIM_SOURCE_NAME.into(),
            kind: SourceKind::Simulated,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: Some(self.actor.config().marker_rate_hz),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        let rate = self.actor.config().marker_rate_hz.max(f64::MIN_POSITIVE);
        let back = (self.next_index as f64 * 1e9 / rate).round();
        self.pacer.start_at(clock.now_ns() - back as i64);
        Ok(())
    }

    fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        while self.next_index < self.frames && self.dropped(self.next_index) {
            self.next_index += 1;
        }
        if self.next_index >= self.frames {
            return Ok(None);
        }
        let index = self.next_index;
        let host = self.pacer.wait(clock, index);
        let frame = self.frame_at(index, host)?;
        self.next_index += 1;
        Ok(Some(frame))
    }
}

/// Headset source `sim`: the actor's head with the fixed offset, stage frame (Y up, m).
pub struct SimHeadsetSource {
    actor: Arc<SimActor>,
    ws: SkinWorkspace,
    pacer: Pacer,
    next_index: u64,
    samples: u64,
}

/// `XrTime` of host time 0 in the simulated runtime, ns (keeps `XrTime` positive).
pub const SIM_XR_OFFSET_NS: i64 = 1_000_000_000_000;

impl SimHeadsetSource {
    /// A source over `actor`, producing its configured duration at its headset rate.
    pub fn new(actor: Arc<SimActor>) -> SimHeadsetSource {
        let cfg = actor.config();
        let samples = (cfg.duration_s.max(0.0) * cfg.headset_rate_hz).floor() as u64;
        let pacer = Pacer::new(cfg.headset_rate_hz, cfg.pace);
        let ws = actor.model().workspace();
        SimHeadsetSource { actor, ws, pacer, next_index: 0, samples }
    }
}

impl HeadsetSource for SimHeadsetSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: format!("{SIM_SOURCE_NAME}-headset"),
            kind: SourceKind::Simulated,
            frame: "openxr_stage_y_up_m".into(),
            units: "m".into(),
            nominal_rate_hz: Some(self.actor.config().headset_rate_hz),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        let rate = self.actor.config().headset_rate_hz.max(f64::MIN_POSITIVE);
        let back = (self.next_index as f64 * 1e9 / rate).round();
        self.pacer.start_at(clock.now_ns() - back as i64);
        Ok(())
    }

    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError> {
        if self.next_index >= self.samples {
            return Ok(None);
        }
        let index = self.next_index;
        let receive = self.pacer.wait(clock, index);
        let captured =
            self.pacer.due_ns(index).filter(|_| self.actor.config().pace).unwrap_or(receive);
        let t = index as f64 / self.actor.config().headset_rate_hz.max(f64::MIN_POSITIVE);
        let (p, q) = self.actor.headset_at(t, &mut self.ws).map_err(|e| SourceError::BadInput {
            source_name: SIM_SOURCE_NAME.into(),
            message: format!("headset sample {index}: {e}"),
        })?;
        self.next_index += 1;
        Ok(Some(HeadsetSample {
            xr_time_ns: SIM_XR_OFFSET_NS + captured,
            host_receive_ns: receive,
            est_capture_ns: captured,
            position: p.map(|v| v as f32),
            orientation_xyzw: q.map(|v| v as f32),
            flags: LocationFlags::from_bits(0xF),
            space: "view".into(),
            left_grip: None,
            right_grip: None,
        }))
    }
}

/// The planner of a simulated session: the instructions the actor performs, in order, one
/// per advance.
#[derive(Debug, Clone)]
pub struct SimPlanner {
    instructions: Vec<Instruction>,
    next: usize,
}

impl SimPlanner {
    /// The actor's plan.
    pub fn new(actor: &SimActor) -> SimPlanner {
        SimPlanner { instructions: actor.instructions(), next: 0 }
    }
}

impl Planner for SimPlanner {
    fn next_instruction(&mut self) -> Option<Instruction> {
        let i = self.instructions.get(self.next).cloned();
        self.next += usize::from(i.is_some());
        i
    }

    fn upcoming(&self, n: usize) -> Vec<Instruction> {
        self.instructions.iter().skip(self.next).take(n).cloned().collect()
    }
}
