//! A C3D reader written from the C3D file format specification (C3D.ORG user guide): the
//! header, the parameter section (any type, zero-dimension and empty parameters) and the 3D
//! point data, in Intel, DEC and MIPS formats, float or scaled-integer storage. Analog data is
//! skipped. Coordinates stay in the file's units and axes; [`axes`] turns them into the VICON
//! frame. Bad input never panics: errors name the file, the field (`GROUP:PARAMETER` or a
//! header word) and, where there is one, the byte offset.

pub mod axes;
mod header;
pub mod number;
pub mod params;
mod points;

pub use header::Header;
pub use number::Processor;
pub use params::{Parameter, Parameters};

/// Size of a C3D block, bytes.
pub const BLOCK: usize = 512;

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
    #[error("{file}: field {field}{}: {message}", at_byte(.offset))]
    Field {
        /// The file.
        file: String,
        /// The field, e.g. `header.parameter_block` or `POINT:LABELS`.
        field: String,
        /// Byte offset in the file of the record or value at fault, where known.
        offset: Option<usize>,
        /// What was expected.
        message: String,
    },
}

fn at_byte(offset: &Option<usize>) -> String {
    offset.map(|o| format!(" (byte {o})")).unwrap_or_default()
}

/// Makes errors that name one file.
pub(crate) struct Fail<'a> {
    file: &'a str,
}

impl Fail<'_> {
    /// An error about `field`.
    pub(crate) fn field(&self, field: &str, message: String) -> C3dError {
        C3dError::Field {
            file: self.file.to_string(),
            field: field.to_string(),
            offset: None,
            message,
        }
    }

    /// An error about `field` at byte `offset`.
    pub(crate) fn at(&self, field: &str, offset: usize, message: String) -> C3dError {
        C3dError::Field {
            file: self.file.to_string(),
            field: field.to_string(),
            offset: Some(offset),
            message,
        }
    }
}

/// One EVENT entry: its context (e.g. `Left`), label (e.g. `Foot Strike`) and time, seconds
/// from the start of the capture (frame 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// EVENT:CONTEXTS entry.
    pub context: String,
    /// EVENT:LABELS entry.
    pub label: String,
    /// EVENT:TIMES, minutes × 60 + seconds.
    pub time_s: f64,
}

/// A C3D file's points as stored: file units and file axes.
#[derive(Debug, Clone, PartialEq)]
pub struct C3dFile {
    /// The number format.
    pub processor: Processor,
    /// Every parameter.
    pub parameters: Parameters,
    /// Point rate, Hz (POINT:RATE, else the header's).
    pub rate_hz: f64,
    /// Number of the first frame (1-based: the header's, or TRIAL:ACTUAL_START_FIELD in a file
    /// longer than the header can count).
    pub first_frame: u32,
    /// Point labels (POINT:LABELS, LABELS2, ...), trimmed; `point N` (1-based) where missing.
    pub labels: Vec<String>,
    /// POINT:UNITS as written (empty when absent).
    pub units: String,
    /// Row-major positions, frames × points; `None` where the residual word marks the point
    /// invalid (negative) or a coordinate is not finite.
    pub positions: Vec<Option<[f64; 3]>>,
    /// Residual of each valid point (low byte of the fourth word × |scale|); -1 where invalid.
    pub residuals: Vec<f64>,
    /// EVENT entries.
    pub events: Vec<Event>,
}

impl C3dFile {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.positions.len().checked_div(self.labels.len()).unwrap_or(0)
    }

    /// The strings of a char parameter, empty when absent.
    pub fn strings(&self, group: &str, name: &str) -> Vec<String> {
        self.parameters.get(group, name).map(Parameter::strings).unwrap_or_default()
    }
}

/// Parses a whole C3D file; `file` names it in errors.
pub fn parse(bytes: &[u8], file: &str) -> Result<C3dFile, C3dError> {
    let fail = Fail { file };
    let header = header::read(bytes, &fail)?;
    let data_offset = (usize::from(header.data_start) - 1) * BLOCK;
    let parameters =
        params::parse(bytes, header.parameter_block, data_offset, header.processor, &fail)?;
    let layout = points::Layout::new(&header, &parameters, bytes.len(), &fail)?;
    let (positions, residuals) = points::read(bytes, &layout, header.processor);
    let labels = points::labels(&parameters, layout.points, &fail)?;
    let units = parameters
        .get("POINT", "UNITS")
        .and_then(|p| p.strings().into_iter().next())
        .unwrap_or_default();
    Ok(C3dFile {
        processor: header.processor,
        rate_hz: layout.rate_hz,
        first_frame: layout.first_frame,
        labels,
        units,
        positions,
        residuals,
        events: events(&parameters),
        parameters,
    })
}

/// The EVENT group's entries (as many as EVENT:USED, or as there are times).
fn events(params: &Parameters) -> Vec<Event> {
    let Some(times) = params.get("EVENT", "TIMES") else { return Vec::new() };
    let times = times.numbers();
    let strings = |name| params.get("EVENT", name).map(Parameter::strings).unwrap_or_default();
    let (contexts, labels) = (strings("CONTEXTS"), strings("LABELS"));
    let used = params.get("EVENT", "USED").and_then(Parameter::count).map(|n| n as usize);
    let n = used.unwrap_or(times.len() / 2).min(times.len() / 2);
    (0..n)
        .map(|i| Event {
            context: contexts.get(i).cloned().unwrap_or_default(),
            label: labels.get(i).cloned().unwrap_or_default(),
            time_s: times[2 * i] * 60.0 + times[2 * i + 1],
        })
        .collect()
}
