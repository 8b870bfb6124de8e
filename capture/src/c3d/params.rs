//! The parameter section: groups and parameters of any type and dimension, zero-dimension and
//! empty ones included, looked up by `GROUP:NAME` without regard to case.

use super::number::{Processor, Reader};
use super::{BLOCK, Fail};

/// One parameter as stored: its type, dimensions and raw data in the file's number format.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// The group's name (`#ID` if the file names no group with that id).
    pub group: String,
    /// The parameter's name.
    pub name: String,
    /// Stored type: -1 char, 1 byte, 2 16-bit integer, 4 float.
    pub kind: i8,
    /// Dimensions, first varying fastest; empty for a scalar.
    pub dims: Vec<usize>,
    /// The data bytes (elements × |kind|).
    pub data: Vec<u8>,
    /// Byte offset of the record in the file, for messages.
    pub offset: usize,
    processor: Processor,
}

impl Parameter {
    /// Number of elements (a zero dimension makes none).
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Whether the parameter holds no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `GROUP:NAME`.
    pub fn path(&self) -> String {
        format!("{}:{}", self.group, self.name)
    }

    /// The elements as numbers, whatever the stored type (chars as their byte values).
    pub fn numbers(&self) -> Vec<f64> {
        let r = Reader { bytes: &self.data, processor: self.processor };
        let n = self.len();
        match self.kind {
            2 => (0..n).filter_map(|i| r.i16_at(2 * i)).map(f64::from).collect(),
            4 => (0..n).filter_map(|i| r.f32_at(4 * i)).map(f64::from).collect(),
            _ => self.data.iter().map(|&b| f64::from(b)).collect(),
        }
    }

    /// The first element as a count: a byte or float as it is, a 16-bit integer read unsigned
    /// (counts past 32767 are stored in the sign bit); `None` when empty or not a whole number.
    pub fn count(&self) -> Option<u32> {
        let first = *self.numbers().first()?;
        let value = if self.kind == 2 && first < 0.0 { first + 65_536.0 } else { first };
        (value >= 0.0 && value.fract() == 0.0 && value <= f64::from(u32::MAX))
            .then_some(value as u32)
    }

    /// The first element as a number.
    pub fn number(&self) -> Option<f64> {
        self.numbers().first().copied()
    }

    /// The strings of a char parameter: the first dimension is the length of each, the others
    /// count them; trailing blanks and NULs are trimmed. A non-char parameter has none.
    pub fn strings(&self) -> Vec<String> {
        if self.kind != -1 {
            return Vec::new();
        }
        let width = self.dims.first().copied().unwrap_or(1).max(1);
        self.data
            .chunks(width)
            .take(if self.dims.is_empty() { 1 } else { self.len() / width })
            .map(|c| {
                String::from_utf8_lossy(c).trim_end_matches([' ', '\0']).trim_start().to_string()
            })
            .collect()
    }
}

/// Every parameter of a file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Parameters {
    /// In file order.
    pub list: Vec<Parameter>,
}

impl Parameters {
    /// The parameter `group:name` (case-insensitive).
    pub fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.list
            .iter()
            .find(|p| p.group.eq_ignore_ascii_case(group) && p.name.eq_ignore_ascii_case(name))
    }
}

/// A record as read, before its group id is resolved to a name.
struct RawRecord {
    group_id: i8,
    name: String,
    body: usize,
    next: Option<usize>,
    offset: usize,
}

/// Parses the parameter section starting at block `block`; `end` bounds it (the data start).
pub(super) fn parse(
    bytes: &[u8],
    block: usize,
    end: usize,
    processor: Processor,
    fail: &Fail,
) -> Result<Parameters, super::C3dError> {
    let r = Reader { bytes: &bytes[..end.min(bytes.len())], processor };
    let mut groups = std::collections::HashMap::new();
    let mut pending = Vec::new();
    let mut pos = (block - 1) * BLOCK + 4;
    while let Some(rec) = read_record(&r, pos, fail)? {
        if rec.group_id < 0 {
            groups.insert(rec.group_id.unsigned_abs(), rec.name.clone());
        } else {
            let id = rec.group_id.unsigned_abs();
            let group = groups.get(&id).cloned().unwrap_or_else(|| format!("#{id}"));
            pending.push((id, parse_value(&r, &rec, &group, fail)?));
        }
        match rec.next {
            Some(next) if next > pos => pos = next,
            _ => break,
        }
    }
    let list = pending
        .into_iter()
        .map(|(id, mut p)| {
            p.group = groups.get(&id).cloned().unwrap_or_else(|| format!("#{id}"));
            p
        })
        .collect();
    Ok(Parameters { list })
}

/// Reads the name, id and link of the record at `pos`; `None` at the end of the section.
fn read_record(r: &Reader, pos: usize, fail: &Fail) -> Result<Option<RawRecord>, super::C3dError> {
    let (Some(&len), Some(&id)) = (r.bytes.get(pos), r.bytes.get(pos + 1)) else {
        return Ok(None);
    };
    let (len, group_id) = ((len as i8).unsigned_abs() as usize, id as i8);
    if len == 0 || group_id == 0 {
        return Ok(None);
    }
    let name_bytes = r.bytes.get(pos + 2..pos + 2 + len).ok_or_else(|| {
        fail.at("parameters", pos, format!("a {len}-byte name runs past the parameter section"))
    })?;
    let name = String::from_utf8_lossy(name_bytes).trim().to_string();
    let link = pos + 2 + len;
    let step = r.u16_at(link).ok_or_else(|| {
        fail.at(&name, link, "the record's link to the next runs past the section".into())
    })?;
    let next = (step != 0).then_some(link + usize::from(step));
    Ok(Some(RawRecord { group_id, name, body: link + 2, next, offset: pos }))
}

/// Reads the type, dimensions and data of a parameter record.
fn parse_value(
    r: &Reader,
    rec: &RawRecord,
    group: &str,
    fail: &Fail,
) -> Result<Parameter, super::C3dError> {
    let what = format!("{group}:{}", rec.name);
    let past = |at: usize| fail.at(&what, at, "the parameter runs past the section".into());
    let kind = *r.bytes.get(rec.body).ok_or_else(|| past(rec.body))? as i8;
    if ![-1, 1, 2, 4].contains(&kind) {
        let message = format!("type {kind}, expected -1 (char), 1 (byte), 2 (int16) or 4 (float)");
        return Err(fail.at(&what, rec.body, message));
    }
    let ndims = usize::from(*r.bytes.get(rec.body + 1).ok_or_else(|| past(rec.body + 1))?);
    let dims_at = rec.body + 2;
    let dims: Vec<usize> = r
        .bytes
        .get(dims_at..dims_at + ndims)
        .ok_or_else(|| past(dims_at))?
        .iter()
        .map(|&d| usize::from(d))
        .collect();
    let data_at = dims_at + ndims;
    let size = dims.iter().product::<usize>() * usize::from(kind.unsigned_abs());
    let data = r.bytes.get(data_at..data_at + size).ok_or_else(|| past(data_at))?.to_vec();
    Ok(Parameter {
        group: String::new(),
        name: rec.name.clone(),
        kind,
        dims,
        data,
        offset: rec.offset,
        processor: r.processor,
    })
}
