//! Faults the emulator injects: occluded markers over frame ranges, dropped frames, a fixed
//! latency and one disconnect mid-stream. Frame numbers here are the ones the SDK reports.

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
}

impl Faults {
    /// Whether frame `frame` is dropped.
    pub fn dropped(&self, frame: u32) -> bool {
        self.drop.iter().any(|r| r.contains(frame))
    }

    /// Whether marker `name` is hidden in `frame`.
    pub fn occluded(&self, name: &str, frame: u32) -> bool {
        self.occlude.iter().any(|o| o.hides(name, frame))
    }
}
