//! Deterministic synthetic sources for tests, the demo and benchmarks.
//!
//! [`SyntheticMarkerSource`]: per subject a rigid cloud of markers (fixed random offsets, seeded)
//! that translates and turns about Z on slow sinusoids, each marker with a small sinusoidal
//! wobble of its own, two segments (`root`, `head`) with xyzw quaternions, plus a few unlabeled
//! markers. VICON world: Z up, millimetres. Frame numbers are consecutive from `first_frame`.
//!
//! [`SyntheticHeadsetSource`]: a 90 Hz head pose in stage space (Y up, metres) on smooth
//! sinusoids, with an `XrTime` that runs with a configurable offset and drift against the host
//! clock, so that [`crate::align::ClockFit`] has something to recover.
//!
//! Both are paced on the host clock (frame `k` is due at `start + k / rate`, computed from `k`
//! so no drift accumulates) or unpaced for benchmarks.

use lingo_planner::rng::SplitMix64;
use lingo_schemas::{
    HeadsetSample, LabeledMarker, LocationFlags, SegmentPose, SourceInfo, SourceKind, SubjectFrame,
    ViconFrame,
};

use crate::align::{ClockFit, ClockFitConfig, estimate_capture_ns, quat_axis_angle, quat_mul};
use crate::clock::HostClock;
use crate::source::playback::Pacer;
use crate::source::{HeadsetSource, MarkerSource, SourceError};

/// Settings of a [`SyntheticMarkerSource`].
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticConfig {
    /// Source name.
    pub name: String,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Labeled markers per subject.
    pub markers: usize,
    /// Number of subjects.
    pub subjects: usize,
    /// Unlabeled markers per frame.
    pub unlabeled: usize,
    /// Seed of the marker layout and motion phases.
    pub seed: u64,
    /// Frames to produce (`None`: endless).
    pub frames: Option<u64>,
    /// Pace on the host clock at `rate_hz` (false: as fast as pulled).
    pub pace: bool,
    /// Reported system latency, s (`est_capture_ns = receive - latency`).
    pub latency_s: f64,
    /// Frame number of the first frame.
    pub first_frame: u32,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            name: "synthetic-vicon".into(),
            rate_hz: 240.0,
            markers: 40,
            subjects: 1,
            unlabeled: 3,
            seed: 1,
            frames: None,
            pace: true,
            latency_s: 0.002,
            first_frame: 1,
        }
    }
}

#[derive(Debug, Clone)]
struct SubjectMotion {
    base: [f64; 3],
    phase: [f64; 4],
    offsets: Vec<[f64; 3]>,
    wobble: Vec<(f64, f64, f64)>,
}

/// A deterministic VICON-like marker stream (see the module docs).
#[derive(Debug, Clone)]
pub struct SyntheticMarkerSource {
    cfg: SyntheticConfig,
    motion: Vec<SubjectMotion>,
    template: ViconFrame,
    pacer: Pacer,
    next_index: u64,
}

impl SyntheticMarkerSource {
    /// A source with the given settings; the layout depends only on `seed`.
    pub fn new(cfg: SyntheticConfig) -> SyntheticMarkerSource {
        let mut rng = SplitMix64(cfg.seed ^ 0x5EED_0FC0_FFEE);
        let motion: Vec<SubjectMotion> = (0..cfg.subjects)
            .map(|s| SubjectMotion {
                base: [1500.0 * s as f64, 0.0, 1000.0],
                phase: [0, 1, 2, 3].map(|_| rng.uniform(0.0, std::f64::consts::TAU)),
                offsets: (0..cfg.markers)
                    .map(|_| {
                        [
                            rng.uniform(-200.0, 200.0),
                            rng.uniform(-200.0, 200.0),
                            rng.uniform(-900.0, 700.0),
                        ]
                    })
                    .collect(),
                wobble: (0..cfg.markers)
                    .map(|_| {
                        (
                            rng.uniform(3.0, 12.0),
                            rng.uniform(0.3, 2.0),
                            rng.uniform(0.0, std::f64::consts::TAU),
                        )
                    })
                    .collect(),
            })
            .collect();
        let subjects = (0..cfg.subjects)
            .map(|s| SubjectFrame {
                name: format!("subject{s}"),
                markers: (0..cfg.markers)
                    .map(|m| LabeledMarker {
                        name: format!("S{s}M{m:03}"),
                        xyz: [0.0; 3],
                        occluded: false,
                    })
                    .collect(),
                segments: ["root", "head"]
                    .iter()
                    .map(|n| SegmentPose {
                        name: (*n).into(),
                        translation: [0.0; 3],
                        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                        occluded: false,
                    })
                    .collect(),
            })
            .collect();
        let template = ViconFrame {
            frame_number: cfg.first_frame,
            hardware_frame_number: None,
            frame_rate_hz: cfg.rate_hz,
            timecode: None,
            host_receive_ns: 0,
            est_capture_ns: 0,
            latency_s: cfg.latency_s.max(0.0),
            subjects,
            unlabeled_markers: vec![[0.0; 3]; cfg.unlabeled],
        };
        let pacer = Pacer::new(cfg.rate_hz, cfg.pace);
        SyntheticMarkerSource { cfg, motion, template, pacer, next_index: 0 }
    }

    /// The settings.
    pub fn config(&self) -> &SyntheticConfig {
        &self.cfg
    }

    /// Frame `index` (0-based) of the stream, stamped with `host_receive_ns`; the same index
    /// always gives the same markers and segments.
    pub fn frame_at(&self, index: u64, host_receive_ns: i64) -> ViconFrame {
        let mut f = self.template.clone();
        self.fill(&mut f, index, host_receive_ns);
        f
    }

    fn fill(&self, f: &mut ViconFrame, index: u64, host_receive_ns: i64) {
        let t = index as f64 / self.cfg.rate_hz.max(f64::MIN_POSITIVE);
        let number = u64::from(self.cfg.first_frame) + index;
        f.frame_number = u32::try_from(number).unwrap_or(u32::MAX);
        f.hardware_frame_number = Some(f.frame_number);
        f.host_receive_ns = host_receive_ns;
        f.est_capture_ns = ViconFrame::estimate_capture_ns(host_receive_ns, f.latency_s);
        for (subject, m) in f.subjects.iter_mut().zip(&self.motion) {
            let centre = [
                m.base[0] + 800.0 * (0.21 * t + m.phase[0]).sin(),
                m.base[1] + 600.0 * (0.17 * t + m.phase[1]).sin(),
                m.base[2] + 30.0 * (1.7 * t + m.phase[2]).sin(),
            ];
            let yaw = 0.8 * (0.13 * t + m.phase[3]).sin();
            let (sy, cy) = yaw.sin_cos();
            for ((marker, off), &(amp, freq, ph)) in
                subject.markers.iter_mut().zip(&m.offsets).zip(&m.wobble)
            {
                let w = (std::f64::consts::TAU * freq * t + ph).sin() * amp;
                marker.xyz = [
                    centre[0] + cy * off[0] - sy * off[1] + w,
                    centre[1] + sy * off[0] + cy * off[1] + 0.5 * w,
                    centre[2] + off[2] - 0.3 * w,
                ];
            }
            let q_root = quat_axis_angle([0.0, 0.0, 1.0], yaw);
            let pitch = 0.2 * (0.5 * t + m.phase[0]).sin();
            let q_head = quat_mul(q_root, quat_axis_angle([1.0, 0.0, 0.0], pitch));
            if let Some(root) = subject.segments.get_mut(0) {
                root.translation = centre;
                root.rotation_xyzw = q_root;
            }
            if let Some(head) = subject.segments.get_mut(1) {
                head.translation = [centre[0], centre[1], centre[2] + 700.0];
                head.rotation_xyzw = q_head;
            }
        }
        for (u, p) in f.unlabeled_markers.iter_mut().enumerate() {
            let uf = u as f64;
            *p = [2000.0 + 100.0 * uf, -1500.0 + 50.0 * (0.5 * t + uf).sin(), 10.0 + 5.0 * t.sin()];
        }
    }
}

impl MarkerSource for SyntheticMarkerSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.cfg.name.clone(),
            kind: SourceKind::Vicon,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: Some(self.cfg.rate_hz),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        // Keep the schedule continuous across reconnects: frame `next_index` is due now.
        let back = (self.next_index as f64 * 1e9 / self.cfg.rate_hz.max(f64::MIN_POSITIVE)).round();
        self.pacer.start_at(clock.now_ns() - back as i64);
        Ok(())
    }

    fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        if self.cfg.frames.is_some_and(|n| self.next_index >= n) {
            return Ok(None);
        }
        let host = self.pacer.wait(clock, self.next_index);
        let frame = self.frame_at(self.next_index, host);
        self.next_index += 1;
        Ok(Some(frame))
    }
}

/// Settings of a [`SyntheticHeadsetSource`].
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticHeadsetConfig {
    /// Source name.
    pub name: String,
    /// Sample rate, Hz (90 for a typical headset).
    pub rate_hz: f64,
    /// Seed of the motion phases.
    pub seed: u64,
    /// Samples to produce (`None`: endless).
    pub samples: Option<u64>,
    /// Pace on the host clock (false: as fast as pulled).
    pub pace: bool,
    /// `XrTime` at host time 0, ns (must keep `XrTime > 0`).
    pub xr_offset_ns: i64,
    /// Drift of the runtime clock against the host clock, ppm.
    pub xr_drift_ppm: f64,
    /// Latency assumed before the clock fit has enough samples, ns.
    pub latency_ns: i64,
    /// The OpenXR space name.
    pub space: String,
}

impl Default for SyntheticHeadsetConfig {
    fn default() -> Self {
        SyntheticHeadsetConfig {
            name: "synthetic-headset".into(),
            rate_hz: 90.0,
            seed: 1,
            samples: None,
            pace: true,
            xr_offset_ns: 1_000_000_000_000,
            xr_drift_ppm: 20.0,
            latency_ns: 1_000_000,
            space: "view".into(),
        }
    }
}

/// A deterministic headset pose stream (see the module docs).
#[derive(Debug, Clone)]
pub struct SyntheticHeadsetSource {
    cfg: SyntheticHeadsetConfig,
    phase: [f64; 3],
    pacer: Pacer,
    next_index: u64,
    fit: ClockFit,
}

impl SyntheticHeadsetSource {
    /// A source with the given settings.
    pub fn new(cfg: SyntheticHeadsetConfig) -> SyntheticHeadsetSource {
        let mut rng = SplitMix64(cfg.seed ^ 0x04EA_D5E7);
        let phase = [0, 1, 2].map(|_| rng.uniform(0.0, std::f64::consts::TAU));
        let pacer = Pacer::new(cfg.rate_hz, cfg.pace);
        let fit =
            ClockFit::new(ClockFitConfig { window_ns: 5_000_000_000, ..ClockFitConfig::default() });
        SyntheticHeadsetSource { cfg, phase, pacer, next_index: 0, fit }
    }

    /// The head pose at `t_s` seconds into the stream: position (m, Y up) and orientation
    /// x y z w (yaw about Y, then pitch about X).
    pub fn pose_at(&self, t_s: f64) -> ([f64; 3], [f64; 4]) {
        let p = &self.phase;
        let position = [
            0.4 * (0.5 * t_s + p[0]).sin(),
            1.65 + 0.03 * (2.1 * t_s + p[1]).sin(),
            0.3 * (0.37 * t_s + p[2]).sin(),
        ];
        let yaw = 0.9 * (0.23 * t_s + p[0]).sin();
        let pitch = 0.15 * (0.7 * t_s + p[1]).sin();
        let q = quat_mul(
            quat_axis_angle([0.0, 1.0, 0.0], yaw),
            quat_axis_angle([1.0, 0.0, 0.0], pitch),
        );
        (position, q)
    }

    /// The runtime's `XrTime` for a host time, ns.
    pub fn xr_time_of(&self, host_ns: i64) -> i64 {
        let drift = host_ns as f64 * self.cfg.xr_drift_ppm * 1e-6;
        self.cfg.xr_offset_ns + host_ns + drift.round() as i64
    }
}

impl HeadsetSource for SyntheticHeadsetSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            name: self.cfg.name.clone(),
            kind: SourceKind::Headset,
            frame: "openxr_stage_y_up_m".into(),
            units: "m".into(),
            nominal_rate_hz: Some(self.cfg.rate_hz),
        }
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        let back = (self.next_index as f64 * 1e9 / self.cfg.rate_hz.max(f64::MIN_POSITIVE)).round();
        self.pacer.start_at(clock.now_ns() - back as i64);
        Ok(())
    }

    fn next_sample(&mut self, clock: &HostClock) -> Result<Option<HeadsetSample>, SourceError> {
        if self.cfg.samples.is_some_and(|n| self.next_index >= n) {
            return Ok(None);
        }
        let index = self.next_index;
        let receive = self.pacer.wait(clock, index);
        // The pose is "captured" when due (paced) or now (unpaced).
        let captured =
            if self.cfg.pace { self.pacer.due_ns(index).unwrap_or(receive) } else { receive };
        let xr_time_ns = self.xr_time_of(captured);
        self.fit.push(xr_time_ns, receive);
        let est = estimate_capture_ns(Some(&self.fit), xr_time_ns, receive, self.cfg.latency_ns);
        let t = index as f64 / self.cfg.rate_hz.max(f64::MIN_POSITIVE);
        let (p, q) = self.pose_at(t);
        self.next_index += 1;
        Ok(Some(HeadsetSample {
            xr_time_ns,
            host_receive_ns: receive,
            est_capture_ns: est,
            position: p.map(|v| v as f32),
            orientation_xyzw: q.map(|v| v as f32),
            flags: LocationFlags::from_bits(0xF),
            space: self.cfg.space.clone(),
            left_grip: None,
            right_grip: None,
        }))
    }
}
