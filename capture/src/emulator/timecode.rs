//! The timecode the emulator stamps on its frames, as a timecode generator locked to the
//! camera clock would: timecode frames at the standard's nominal rate, each split into
//! `round(stream rate / timecode rate)` subframes, counted from a start timecode at the
//! stream's first frame. Drop-frame numbering (NTSC drop) is not modelled and is refused.

use std::str::FromStr;

use lingo_schemas::{TimecodeStandard, ViconTimecode};

/// A timecode source for the emulator: `STANDARD[@HH:MM:SS:FF]`, e.g. `pal@10:00:00:00`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TimecodeConfig {
    /// The standard sent (not `None` or `NtscDrop`).
    pub standard: TimecodeStandard,
    /// Hours, minutes, seconds and frames of the stream's first frame.
    pub start: [u32; 4],
    /// User bits sent with every frame.
    pub user_bits: u32,
}

/// A bad `--timecode` spec.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("timecode spec '{spec}': {why} (expected pal|ntsc|film|ntsc_film|atsc[@HH:MM:SS:FF])")]
pub struct TimecodeSpecError {
    /// The text.
    pub spec: String,
    /// What is wrong with it.
    pub why: String,
}

/// Timecode frames per second of `standard` as counted in the frames field (30 for NTSC's
/// 29.97); `None` for the standards the emulator does not generate.
pub fn nominal_fps(standard: TimecodeStandard) -> Option<u32> {
    match standard {
        TimecodeStandard::Pal => Some(25),
        TimecodeStandard::Ntsc | TimecodeStandard::Atsc => Some(30),
        TimecodeStandard::Film | TimecodeStandard::NtscFilm => Some(24),
        TimecodeStandard::None | TimecodeStandard::NtscDrop => None,
    }
}

impl TimecodeConfig {
    fn fps(&self) -> u32 {
        nominal_fps(self.standard).unwrap_or(25)
    }

    /// Subframes per timecode frame at stream rate `rate_hz` (at least 1).
    pub fn sub_frames_per_frame(&self, rate_hz: f64) -> u32 {
        let spf = (rate_hz / f64::from(self.fps())).round();
        if spf.is_finite() && spf >= 1.0 { spf.min(f64::from(u16::MAX)) as u32 } else { 1 }
    }

    /// The timecode of stream frame `k` (0 for the first frame served) at `rate_hz`.
    pub fn at(&self, k: u64, rate_hz: f64) -> ViconTimecode {
        let fps = u64::from(self.fps());
        let spf = self.sub_frames_per_frame(rate_hz);
        // Position in timecode frames; the small epsilon keeps exact ratios off the floor edge.
        let pos = k as f64 * fps as f64 / rate_hz.max(f64::MIN_POSITIVE);
        let whole = (pos + 1e-9).floor();
        let sub = (((pos - whole).max(0.0) * f64::from(spf) + 1e-6).floor() as u32).min(spf - 1);
        let [h, m, s, f] = self.start.map(u64::from);
        let total = ((h * 60 + m) * 60 + s) * fps + f + whole as u64;
        let secs = total / fps;
        ViconTimecode {
            hours: ((secs / 3600) % 24) as u32,
            minutes: ((secs / 60) % 60) as u32,
            seconds: (secs % 60) as u32,
            frames: (total % fps) as u32,
            sub_frame: sub,
            field_flag: false,
            standard: self.standard,
            sub_frames_per_frame: spf,
            user_bits: self.user_bits,
        }
    }
}

impl FromStr for TimecodeConfig {
    type Err = TimecodeSpecError;
    fn from_str(spec: &str) -> Result<Self, TimecodeSpecError> {
        let bad = |why: &str| TimecodeSpecError { spec: spec.into(), why: why.into() };
        let (name, start) = spec.split_once('@').unwrap_or((spec, "00:00:00:00"));
        let standard = TimecodeStandard::parse(name)
            .filter(|s| nominal_fps(*s).is_some())
            .ok_or_else(|| bad("unknown or unsupported standard"))?;
        let parts: Vec<u32> = start
            .split(':')
            .map(|p| p.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("start is not HH:MM:SS:FF"))?;
        let [h, m, s, f] =
            <[u32; 4]>::try_from(parts).map_err(|_| bad("start is not HH:MM:SS:FF"))?;
        let fps = nominal_fps(standard).unwrap_or(25);
        if h >= 24 || m >= 60 || s >= 60 || f >= fps {
            return Err(bad("start out of range"));
        }
        Ok(TimecodeConfig { standard, start: [h, m, s, f], user_bits: 0 })
    }
}

/// The standard as the wire's `VTimecode::m_Standard` carries it: `ETimecodePAL = 0` and on
/// in the SDK's order, `ETimecodeNone = -1`.
pub fn wire_standard(standard: TimecodeStandard) -> u32 {
    match TimecodeStandard::ALL.iter().position(|s| *s == standard) {
        Some(0) | None => u32::MAX,
        Some(i) => (i - 1) as u32,
    }
}
