//! The 3D point data: where each frame lies, the coordinates in float or scaled-integer
//! storage, and the fourth (residual) word as the standard defines it: a negative word marks
//! the point invalid, else its low byte × |scale| is the residual (the high byte is the camera
//! mask). Analog samples between point frames are stepped over.

use super::header::Header;
use super::number::{Processor, Reader};
use super::params::{Parameter, Parameters};
use super::{BLOCK, C3dError, Fail};

/// Where the point data lies and how it is stored.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub points: usize,
    /// Number of the first frame (1-based).
    pub first_frame: u32,
    pub frames: usize,
    pub float: bool,
    pub scale: f64,
    pub data_offset: usize,
    pub frame_bytes: usize,
    pub rate_hz: f64,
}

impl Layout {
    /// The layout from the header and POINT parameters, checked against the file's size.
    pub fn new(h: &Header, p: &Parameters, len: usize, fail: &Fail) -> Result<Layout, C3dError> {
        let points = usize::from(h.points);
        let Some(used) = p.get("POINT", "USED") else {
            let message = "missing: the parameter section has no POINT:USED".to_string();
            return Err(fail.at("POINT:USED", (h.parameter_block - 1) * BLOCK, message));
        };
        if used.count() != Some(u32::from(h.points)) {
            let message = format!(
                "{:?} points, the header says {points}",
                used.numbers().first().copied().unwrap_or(f64::NAN)
            );
            return Err(fail.at("POINT:USED", used.offset, message));
        }
        let scale = match p.get("POINT", "SCALE").and_then(Parameter::number) {
            Some(s) if s.is_finite() => s,
            _ => f64::from(h.scale),
        };
        let rate_hz = match p.get("POINT", "RATE").and_then(Parameter::number) {
            Some(r) if r.is_finite() && r > 0.0 => r,
            _ => f64::from(h.rate_hz),
        };
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(fail.at("POINT:RATE", 20, format!("{rate_hz} Hz, expected > 0")));
        }
        if points == 0 {
            return Err(fail.at("POINT:USED", 2, "the file holds no 3D points".into()));
        }
        let float = scale < 0.0;
        let value_bytes = if float { 4 } else { 2 };
        let frame_bytes = (points * 4 + usize::from(h.analog_per_frame)) * value_bytes;
        let (first_frame, frames) = frame_range(h, p);
        let layout = Layout {
            points,
            first_frame,
            frames,
            float,
            scale,
            data_offset: (usize::from(h.data_start) - 1) * BLOCK,
            frame_bytes,
            rate_hz,
        };
        layout.check_length(h, len, fail)?;
        Ok(layout)
    }

    /// A file cut short (a copy or a recording that ended early) must not pass as a shorter
    /// take: the declared frames are checked against the whole frames on disk.
    fn check_length(&self, h: &Header, len: usize, fail: &Fail) -> Result<(), C3dError> {
        let held = len.saturating_sub(self.data_offset) / self.frame_bytes;
        if held >= self.frames {
            return Ok(());
        }
        let message = format!(
            "truncated: the file declares {} frames (header {} to {}, {} bytes each from byte {}), \
             the file holds {held} whole frames in {len} bytes",
            self.frames, h.first_frame, h.last_frame, self.frame_bytes, self.data_offset
        );
        Err(fail.at("POINT:DATA", self.data_offset, message))
    }
}

/// The header's 16-bit frame range cannot count past 65,535 frames: a longer file writes the
/// header as 1 to 65,535 and the real count in POINT:FRAMES (a float), POINT:LONG_FRAMES, or
/// TRIAL:ACTUAL_START_FIELD and ACTUAL_END_FIELD (two 16-bit words each, low word first), as
/// c3d.org's note on the frame count describes. Those are read only when the header's last
/// frame is 65,535, so a stale parameter in an ordinary file cannot change its length.
fn frame_range(h: &Header, p: &Parameters) -> (u32, usize) {
    let header = (u32::from(h.first_frame), usize::from(h.last_frame - h.first_frame) + 1);
    if h.last_frame < u16::MAX {
        return header;
    }
    let word = |x: f64| (x as i64 & 0xFFFF) as u32;
    let field = |name: &str| -> Option<u32> {
        match p.get("TRIAL", name)?.numbers().as_slice() {
            [lo, hi, ..] => Some(word(*lo) + (word(*hi) << 16)),
            [lo] => Some(word(*lo)),
            [] => None,
        }
    };
    let trial = match (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
        (Some(s), Some(e)) if e >= s => Some((s, (e - s) as usize + 1)),
        _ => None,
    };
    let count = |group: &str, name: &str| {
        p.get(group, name).and_then(Parameter::count).map(|n| n as usize).filter(|&n| n > 0)
    };
    let frames = [count("POINT", "FRAMES"), count("POINT", "LONG_FRAMES"), trial.map(|t| t.1)]
        .into_iter()
        .flatten()
        .max()
        .unwrap_or(header.1)
        .max(header.1);
    (trial.map_or(header.0, |t| t.0), frames)
}

/// Reads every point: positions (`None` where invalid) and residuals (-1 where invalid).
/// The layout was checked against the file's length, so every read is in bounds.
pub(super) fn read(
    bytes: &[u8],
    l: &Layout,
    processor: Processor,
) -> (Vec<Option<[f64; 3]>>, Vec<f64>) {
    let r = Reader { bytes, processor };
    let cells = l.frames * l.points;
    let (mut positions, mut residuals) = (Vec::with_capacity(cells), Vec::with_capacity(cells));
    let size = if l.float { 4 } else { 2 };
    let value = |at: usize| -> f64 {
        if l.float {
            r.f32_at(at).map_or(f64::NAN, f64::from)
        } else {
            r.i16_at(at).map_or(f64::NAN, |v| f64::from(v) * l.scale)
        }
    };
    for f in 0..l.frames {
        for p in 0..l.points {
            let at = l.data_offset + f * l.frame_bytes + p * 4 * size;
            let xyz = [value(at), value(at + size), value(at + 2 * size)];
            let word = if l.float {
                r.f32_at(at + 3 * size).map_or(-1.0, f64::from)
            } else {
                r.i16_at(at + 3 * size).map_or(-1.0, f64::from)
            };
            match residual(word, l.scale) {
                Some(res) if xyz.iter().all(|v| v.is_finite()) => {
                    positions.push(Some(xyz));
                    residuals.push(res);
                }
                _ => {
                    positions.push(None);
                    residuals.push(-1.0);
                }
            }
        }
    }
    (positions, residuals)
}

/// The residual of a fourth word (as a number, the float storage's value or the integer):
/// `None` when negative (invalid), else its low byte, unsigned, × |scale|.
fn residual(word: f64, scale: f64) -> Option<f64> {
    // NaN is invalid too.
    if word.is_nan() || word < 0.0 {
        return None;
    }
    let low = (word as i64 & 0xFF) as f64;
    Some(low * scale.abs())
}

/// The point labels: POINT:LABELS then LABELS2, LABELS3, ... (255 each), `point N` where a
/// label is missing or blank; a label given twice is refused.
pub(super) fn labels(p: &Parameters, n: usize, fail: &Fail) -> Result<Vec<String>, C3dError> {
    let mut all = Vec::with_capacity(n);
    let mut offsets = Vec::with_capacity(n);
    for k in 1.. {
        let name = if k == 1 { "LABELS".to_string() } else { format!("LABELS{k}") };
        let Some(param) = p.get("POINT", &name) else { break };
        for s in param.strings() {
            all.push(s);
            offsets.push(param.offset);
        }
        if all.len() >= n {
            break;
        }
    }
    all.truncate(n);
    let mut labels = Vec::with_capacity(n);
    let mut seen = std::collections::HashSet::new();
    for i in 0..n {
        let label = all.get(i).filter(|s| !s.is_empty()).cloned();
        let label = label.unwrap_or_else(|| format!("point{}", i + 1));
        if !seen.insert(label.clone()) {
            let offset = offsets.get(i).copied().unwrap_or(0);
            return Err(fail.at("POINT:LABELS", offset, format!("label '{label}' appears twice")));
        }
        labels.push(label);
    }
    Ok(labels)
}
