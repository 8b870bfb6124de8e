//! The three number formats of C3D files, named by the processor type byte of the parameter
//! section: Intel (little-endian IEEE), DEC (little-endian words, VAX F-floats) and MIPS
//! (big-endian IEEE).

/// The processor type of a file, which fixes how its integers and floats are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// 84: little-endian integers, IEEE floats.
    Intel,
    /// 85: little-endian integers, VAX F-floats (word-swapped, exponent biased by 128).
    Dec,
    /// 86: big-endian integers and IEEE floats.
    Mips,
}

impl Processor {
    /// The processor of a type byte, `None` for anything but 84, 85 and 86.
    pub fn from_byte(byte: u8) -> Option<Processor> {
        match byte {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    /// The name used in messages and manifests.
    pub fn name(self) -> &'static str {
        match self {
            Processor::Intel => "Intel",
            Processor::Dec => "DEC",
            Processor::Mips => "MIPS",
        }
    }

    /// A 16-bit word from two bytes.
    pub fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
        }
    }

    /// A signed 16-bit integer from two bytes.
    pub fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    /// A 32-bit float from four bytes.
    pub fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => dec_f32(b),
        }
    }
}

/// A VAX F-float: the high 16-bit word comes first; with the words swapped the bits read as an
/// IEEE single whose exponent is two too large (bias 128 and a 0.1f mantissa), so the value is
/// a quarter of that. A zero exponent is zero (the reserved operand reads as zero too).
fn dec_f32(b: [u8; 4]) -> f32 {
    let ieee = f32::from_le_bytes([b[2], b[3], b[0], b[1]]);
    if ieee.to_bits() & 0x7F80_0000 == 0 { 0.0 } else { ieee / 4.0 }
}

/// Reads numbers of one processor's format from a byte slice, bounds-checked.
#[derive(Debug, Clone, Copy)]
pub struct Reader<'a> {
    /// The bytes.
    pub bytes: &'a [u8],
    /// Their format.
    pub processor: Processor,
}

impl Reader<'_> {
    /// The word at byte `at`, `None` past the end.
    pub fn u16_at(&self, at: usize) -> Option<u16> {
        let b = self.bytes.get(at..at.checked_add(2)?)?;
        Some(self.processor.u16([b[0], b[1]]))
    }

    /// The signed word at byte `at`.
    pub fn i16_at(&self, at: usize) -> Option<i16> {
        self.u16_at(at).map(|w| w as i16)
    }

    /// The float at byte `at`.
    pub fn f32_at(&self, at: usize) -> Option<f32> {
        let b = self.bytes.get(at..at.checked_add(4)?)?;
        Some(self.processor.f32([b[0], b[1], b[2], b[3]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_floats_decode_known_values() {
        // VAX F-float 1.0 is 0x4080 0x0000 (high word first), stored little-endian per word.
        assert_eq!(Processor::Dec.f32([0x80, 0x40, 0x00, 0x00]), 1.0);
        // -0.1: IEEE bits of -0.4 are 0xBECCCCCD.
        assert_eq!(Processor::Dec.f32([0xCC, 0xBE, 0xCD, 0xCC]), -0.1);
        assert_eq!(Processor::Dec.f32([0, 0, 0, 0]), 0.0);
    }

    #[test]
    fn mips_is_big_endian() {
        assert_eq!(Processor::Mips.u16([0x01, 0x02]), 0x0102);
        assert_eq!(Processor::Mips.f32(1.5f32.to_be_bytes()), 1.5);
        assert_eq!(Processor::Intel.i16((-3i16).to_le_bytes()), -3);
    }
}
