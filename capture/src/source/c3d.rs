//! C3D files (through the `c3dio` crate) as a marker source.
//!
//! Points keep the file's units (`POINT:UNITS`); a negative residual marks an occluded point;
//! analog data is ignored. The 512-byte header is checked here before `c3dio` parses the file,
//! so that a corrupt file gets an error naming the field rather than a failure deep inside the
//! parser; a parser panic on a malformed file is caught and reported as an error too. A file
//! holding fewer whole frames than its header declares (cut short) is refused, with both counts,
//! rather than imported as a shorter take that would validate.

use std::path::Path;

use lingo_schemas::{SourceInfo, ViconFrame};

use crate::clock::HostClock;
use crate::source::playback::{MarkerTable, MarkerTablePlayer};
use crate::source::{MarkerSource, SourceError};

/// What is wrong with a C3D file.
#[derive(Debug, thiserror::Error)]
pub enum C3dError {
    /// The file could not be read.
    #[error("{file}: {err}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        err: std::io::Error,
    },
    /// A header or parameter field is invalid.
    #[error("{file}: field {field}: {message}")]
    Field {
        /// The file.
        file: String,
        /// The field, e.g. `header.parameter_block` or `POINT:LABELS`.
        field: String,
        /// What was expected.
        message: String,
    },
}

/// Size of a C3D block, bytes.
const BLOCK: usize = 512;

fn word(bytes: &[u8], word_index: usize) -> u16 {
    let i = word_index * 2;
    u16::from_le_bytes([bytes[i], bytes[i + 1]])
}

/// Checks the header fields `c3dio` relies on, so bad files fail with a named field.
fn check_header(bytes: &[u8], file: &str) -> Result<(), C3dError> {
    let field_err = |field: &str, message: String| C3dError::Field {
        file: file.to_string(),
        field: field.to_string(),
        message,
    };
    if bytes.len() < 2 * BLOCK {
        return Err(field_err(
            "header",
            format!(
                "file is {} bytes; a C3D file holds at least a header and a parameter block ({} bytes)",
                bytes.len(),
                2 * BLOCK
            ),
        ));
    }
    if bytes[1] != 0x50 {
        return Err(field_err(
            "header.key",
            format!("byte 2 is 0x{:02x}, expected 0x50 (not a C3D file)", bytes[1]),
        ));
    }
    let param_block = usize::from(bytes[0]);
    if param_block < 2 || param_block * BLOCK > bytes.len() {
        return Err(field_err(
            "header.parameter_block",
            format!(
                "parameter section starts at block {param_block}; expected 2..={} for a {}-byte file",
                bytes.len() / BLOCK,
                bytes.len()
            ),
        ));
    }
    let p = (param_block - 1) * BLOCK;
    let processor = bytes[p + 3];
    if !(84..=86).contains(&processor) {
        return Err(field_err(
            "parameters.processor",
            format!("processor type {processor}, expected 84 (Intel), 85 (DEC) or 86 (MIPS)"),
        ));
    }
    // Header words are in the processor's byte order; only Intel (little-endian) is checked
    // field by field here, the others go to the parser as they are.
    if processor == 84 {
        let first = word(bytes, 3);
        let last = word(bytes, 4);
        if last < first {
            return Err(field_err(
                "header.last_frame",
                format!("last frame {last} is before first frame {first}"),
            ));
        }
        // c3dio allocates frames x points cells from these words before reading data; a
        // real file holds at least 8 bytes per cell, so a larger claim is a corrupt header.
        let cells = (usize::from(last - first) + 1) * usize::from(word(bytes, 1));
        if cells > bytes.len() / 8 + 65_536 {
            return Err(field_err(
                "header.points",
                format!(
                    "{} points x {} frames cannot fit in a {}-byte file",
                    word(bytes, 1),
                    usize::from(last - first) + 1,
                    bytes.len()
                ),
            ));
        }
        let data_block = usize::from(word(bytes, 8));
        if data_block <= param_block || (data_block - 1) * BLOCK > bytes.len() {
            return Err(field_err(
                "header.data_start",
                format!(
                    "data starts at block {data_block}; expected after the parameter block {param_block} and within the {}-byte file",
                    bytes.len()
                ),
            ));
        }
        // A file cut short (a copy or a recording that ended early) must not pass as a shorter
        // take: the header's frame count is checked against the whole frames on disk.
        let float_format = f32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) < 0.0;
        let (point_bytes, analog_bytes) = if float_format { (16, 4) } else { (8, 2) };
        let frame_bytes =
            usize::from(word(bytes, 1)) * point_bytes + usize::from(word(bytes, 2)) * analog_bytes;
        let declared = usize::from(last - first) + 1;
        let data_offset = (data_block - 1) * BLOCK;
        if let Some(held) = bytes.len().saturating_sub(data_offset).checked_div(frame_bytes)
            && held < declared
        {
            return Err(field_err(
                "POINT:DATA",
                format!(
                    "truncated: the header declares {declared} frames ({first} to {last}, \
                     {frame_bytes} bytes each from byte {data_offset}), the file holds \
                     {held} whole frames in {} bytes",
                    bytes.len()
                ),
            ));
        }
    }
    Ok(())
}

/// Reads a C3D file into a marker table (one subject named after the file stem).
pub fn load_c3d(path: &Path) -> Result<MarkerTable, C3dError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|err| C3dError::Io { file: file.clone(), err })?;
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    parse_c3d(&bytes, &file, &stem)
}

/// Parses C3D bytes into a marker table; `file` names it in errors, `subject` names the subject.
pub fn parse_c3d(bytes: &[u8], file: &str, subject: &str) -> Result<MarkerTable, C3dError> {
    check_header(bytes, file)?;
    let field_err = |field: &str, message: String| C3dError::Field {
        file: file.to_string(),
        field: field.to_string(),
        message,
    };
    // The parser's error is large; box it so the closure's result stays small.
    let parsed = std::panic::catch_unwind(|| c3dio::C3d::from_bytes(bytes).map_err(Box::new));
    let c3d = match parsed {
        Ok(Ok(c3d)) => c3d,
        Ok(Err(err)) => return Err(field_err(&parse_error_field(&err), format!("{err:?}"))),
        Err(_) => {
            return Err(field_err("file", "the C3D parser failed on malformed data".into()));
        }
    };
    let points = &c3d.points;
    let rate_hz = f64::from(points.frame_rate);
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(field_err("header.frame_rate", format!("{rate_hz} Hz, expected > 0")));
    }
    let (rows, cols) = (points.rows(), points.cols());
    if cols == 0 {
        return Err(field_err("POINT:USED", "the file holds no 3D points".into()));
    }
    let marker_names: Vec<String> = (0..cols)
        .map(|c| {
            points
                .labels
                .get(c)
                .map(|l| l.trim().to_string())
                .filter(|l| !l.is_empty())
                .unwrap_or_else(|| format!("point{}", c + 1))
        })
        .collect();
    let mut seen = std::collections::HashSet::new();
    for n in &marker_names {
        if !seen.insert(n.as_str()) {
            return Err(field_err("POINT:LABELS", format!("label '{n}' appears twice")));
        }
    }
    let units: String = points.units.iter().collect::<String>().trim().to_string();
    let units = if units.is_empty() { "mm".to_string() } else { units };
    let first = u32::from(points.first_frame.max(1));
    let mut positions = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            let p = points.points.get(r, c).ok_or_else(|| {
                field_err(
                    "POINT:DATA",
                    format!("frame {} point {c} is missing", u64::from(first) + r as u64),
                )
            })?;
            let xyz = p.point.map(f64::from);
            let visible = p.residual >= 0.0 && xyz.iter().all(|v| v.is_finite());
            positions.push(visible.then_some(xyz));
        }
    }
    let frame_numbers =
        (0..rows).map(|r| first + u32::try_from(r).unwrap_or(u32::MAX - first)).collect();
    Ok(MarkerTable {
        file: file.to_string(),
        subject: subject.to_string(),
        rate_hz,
        units,
        marker_names,
        frame_numbers,
        positions,
    })
}

/// The field a `c3dio` parse error is about, for the error message.
fn parse_error_field(err: &c3dio::C3dParseError) -> String {
    use c3dio::C3dParseError as E;
    match err {
        E::MissingGroup(g) | E::GroupNotFound(g) => g.clone(),
        E::MissingParameter(p) | E::RequiredParameterNotFound(p) => p.clone(),
        E::ParameterNotFound(g, p) => format!("{g}:{p}"),
        E::InvalidParameterStartBlock | E::InvalidParametersOffset => {
            "header.parameter_block".into()
        }
        E::InvalidDataStartBlock => "header.data_start".into(),
        E::InvalidProcessorType => "parameters.processor".into(),
        E::FrameRateMismatch(..) => "POINT:RATE".into(),
        E::ScaleFactorMismatch(..) => "POINT:SCALE".into(),
        E::NumFramesMismatch(..) | E::NotEnoughData => "POINT:FRAMES".into(),
        _ => "parameters".into(),
    }
}

/// A C3D file played as a marker source at its point rate.
#[derive(Debug, Clone)]
pub struct C3dMarkerSource {
    player: MarkerTablePlayer,
}

impl C3dMarkerSource {
    /// Opens a C3D file, paced at its rate.
    pub fn open(path: &Path) -> Result<C3dMarkerSource, C3dError> {
        Self::open_with(path, true)
    }

    /// Opens a C3D file; `pace == false` plays it as fast as it is pulled.
    pub fn open_with(path: &Path, pace: bool) -> Result<C3dMarkerSource, C3dError> {
        let table = load_c3d(path)?;
        Ok(Self::from_table(table, pace))
    }

    /// Plays an already read table.
    pub fn from_table(table: MarkerTable, pace: bool) -> C3dMarkerSource {
        let name = format!("c3d:{}", table.subject);
        C3dMarkerSource { player: MarkerTablePlayer::new(table, &name, pace) }
    }

    /// The markers being played.
    pub fn table(&self) -> &MarkerTable {
        self.player.table()
    }
}

impl MarkerSource for C3dMarkerSource {
    fn info(&self) -> SourceInfo {
        self.player.info()
    }

    fn connect(&mut self, clock: &HostClock) -> Result<(), SourceError> {
        self.player.connect(clock);
        Ok(())
    }

    fn next_frame(&mut self, clock: &HostClock) -> Result<Option<ViconFrame>, SourceError> {
        self.player.next_frame(clock)
    }
}
