//! The 512-byte header: where the parameters and data start, the point and analog counts, the
//! frame range, scale and rate. Its words are in the format of the processor named in the
//! parameter section, which is read first.

use super::number::{Processor, Reader};
use super::{BLOCK, C3dError, Fail};

/// The header fields the reader uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The number format (from the parameter section's fourth byte).
    pub processor: Processor,
    /// Block of the parameter section (1-based).
    pub parameter_block: usize,
    /// 3D points per frame.
    pub points: u16,
    /// Analog measurements per frame (channels × samples per point frame).
    pub analog_per_frame: u16,
    /// First frame number.
    pub first_frame: u16,
    /// Last frame number.
    pub last_frame: u16,
    /// Point scale: negative for float storage.
    pub scale: f32,
    /// Block where the data starts (1-based).
    pub data_start: u16,
    /// Point rate, Hz.
    pub rate_hz: f32,
}

/// Reads and checks the header.
pub(super) fn read(bytes: &[u8], fail: &Fail) -> Result<Header, C3dError> {
    if bytes.len() < 2 * BLOCK {
        let message = format!(
            "file is {} bytes; a C3D file holds at least a header and a parameter block ({} bytes)",
            bytes.len(),
            2 * BLOCK
        );
        return Err(fail.field("header", message));
    }
    if bytes[1] != 0x50 {
        let message = format!("byte 2 is 0x{:02x}, expected 0x50 (not a C3D file)", bytes[1]);
        return Err(fail.at("header.key", 1, message));
    }
    let parameter_block = usize::from(bytes[0]);
    if parameter_block < 2 || parameter_block * BLOCK > bytes.len() {
        let message = format!(
            "parameter section starts at block {parameter_block}; expected 2..={} for a {}-byte file",
            bytes.len() / BLOCK,
            bytes.len()
        );
        return Err(fail.at("header.parameter_block", 0, message));
    }
    let at = (parameter_block - 1) * BLOCK + 3;
    let processor = Processor::from_byte(bytes[at]).ok_or_else(|| {
        let message =
            format!("processor type {}, expected 84 (Intel), 85 (DEC) or 86 (MIPS)", bytes[at]);
        fail.at("parameters.processor", at, message)
    })?;
    let r = Reader { bytes: &bytes[..BLOCK], processor };
    // Word n (1-based) is at byte 2(n-1); the header is 512 bytes, so these reads succeed.
    let word = |n: usize| r.u16_at(2 * (n - 1)).unwrap_or(0);
    let header = Header {
        processor,
        parameter_block,
        points: word(2),
        analog_per_frame: word(3),
        first_frame: word(4),
        last_frame: word(5),
        scale: r.f32_at(12).unwrap_or(0.0),
        data_start: word(9),
        rate_hz: r.f32_at(20).unwrap_or(0.0),
    };
    check(&header, bytes.len(), fail)?;
    Ok(header)
}

/// Checks the frame range and data start against each other and the file's size.
fn check(h: &Header, len: usize, fail: &Fail) -> Result<(), C3dError> {
    if h.last_frame < h.first_frame {
        let message =
            format!("last frame {} is before first frame {}", h.last_frame, h.first_frame);
        return Err(fail.at("header.last_frame", 8, message));
    }
    // Frames × points cells are allocated before the data is read; a real file holds at least
    // 8 bytes a cell, so a larger claim is a corrupt header.
    let frames = usize::from(h.last_frame - h.first_frame) + 1;
    if frames * usize::from(h.points) > len / 8 + 65_536 {
        let message =
            format!("{} points x {frames} frames cannot fit in a {len}-byte file", h.points);
        return Err(fail.at("header.points", 2, message));
    }
    let data_block = usize::from(h.data_start);
    if data_block <= h.parameter_block || (data_block - 1) * BLOCK > len {
        let message = format!(
            "data starts at block {data_block}; expected after the parameter block {} and within the {len}-byte file",
            h.parameter_block
        );
        return Err(fail.at("header.data_start", 16, message));
    }
    Ok(())
}
