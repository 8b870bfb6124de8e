//! Faults the emulator injects: occluded markers over frame ranges, dropped frames, a fixed
//! latency, a seeded random send delay per frame (receive jitter) and one disconnect
//! mid-stream. Frame numbers here are the ones the SDK reports.

use std::str::FromStr;

/// A range of SDK frame numbers, inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame number.
    pub first: u32,
    /// Last frame number.
    pub last: u32,
}

impl FrameRange {
    /// Whether `frame` is in the range.
    pub fn contains(&self, frame: u32) -> bool {
        (self.first..=self.last).contains(&frame)
    }
}

/// A bad fault spec.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("fault spec '{spec}': expected {expected}")]
pub struct FaultSpecError {
    /// The text.
    pub spec: String,
    /// The forms accepted.
    pub expected: &'static str,
}

impl FromStr for FrameRange {
    type Err = FaultSpecError;
    fn from_str(s: &str) -> Result<Self, FaultSpecError> {
        let bad =
            || FaultSpecError { spec: s.into(), expected: "FRAME or FIRST-LAST (frame numbers)" };
        let (a, b) = s.split_once('-').unwrap_or((s, s));
        let first: u32 = a.trim().parse().map_err(|_| bad())?;
        let last: u32 = b.trim().parse().map_err(|_| bad())?;
        if last < first {
            return Err(bad());
        }
        Ok(FrameRange { first, last })
    }
}

/// Markers reported occluded over a range of frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Occlusion {
    /// Marker name, or `*` for every marker.
    pub marker: String,
    /// The frames.
    pub frames: FrameRange,
}

impl Occlusion {
    /// Whether marker `name` is occluded in `frame`.
    pub fn hides(&self, name: &str, frame: u32) -> bool {
        (self.marker == "*" || self.marker == name) && self.frames.contains(frame)
    }
}

impl FromStr for Occlusion {
    type Err = FaultSpecError;
    fn from_str(s: &str) -> Result<Self, FaultSpecError> {
        let bad =
            || FaultSpecError { spec: s.into(), expected: "MARKER:FIRST-LAST (MARKER may be *)" };
        let (marker, range) = s.rsplit_once(':').ok_or_else(bad)?;
        if marker.is_empty() {
            return Err(bad());
        }
        Ok(Occlusion { marker: marker.into(), frames: range.parse().map_err(|_| bad())? })
    }
}

/// Every fault to inject.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Occlusions.
    pub occlude: Vec<Occlusion>,
    /// Frames produced but never sent (the SDK sees a jump in frame numbers).
    pub drop: Vec<FrameRange>,
    /// Latency added before each frame is sent and reported in `LatencyInfo`, seconds.
    pub latency_s: f64,
    /// Close every client connection once, right after this many frames have been sent.
    pub disconnect_after: Option<u64>,
    /// An extra delay before each frame is sent, uniform in `[0, jitter_s)` and drawn per
    /// frame number from `jitter_seed`; unlike `latency_s` it is not reported in
    /// `LatencyInfo`, so clients see it as receive jitter. Seconds.
    pub jitter_s: f64,
    /// Seed of the jitter draws (the same seed gives the same delays).
    pub jitter_seed: u64,
    /// The first this many frames of every connection go out with the frame's numbers and
    /// timing but without subjects or reconstructions, as a server sends them before a
    /// client's request for that data has reached it (the SDK asks for it lazily).
    pub late_request_frames: u32,
}

impl Faults {
    /// Whether frame `frame` is dropped.
    pub fn dropped(&self, frame: u32) -> bool {
        self.drop.iter().any(|r| r.contains(frame))
    }

    /// The injected send delay of `frame`, ns: `jitter_s` times a uniform draw in [0, 1)
    /// that depends only on the seed and the frame number.
    pub fn jitter_ns(&self, frame: u32) -> i64 {
        if !(self.jitter_s.is_finite() && self.jitter_s > 0.0) {
            return 0;
        }
        let u = (splitmix64(self.jitter_seed ^ (u64::from(frame) << 1)) >> 11) as f64
            / (1u64 << 53) as f64;
        (u * self.jitter_s * 1e9) as i64
    }

    /// Whether marker `name` is hidden in `frame`.
    pub fn occluded(&self, name: &str, frame: u32) -> bool {
        self.occlude.iter().any(|o| o.hides(name, frame))
    }
}

/// SplitMix64 (Steele, Lea and Flood 2014): a stateless, well-mixed hash of a 64-bit value.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
