//! The Character Studio Marker (CSM) text format as a marker source.
//!
//! A CSM file is a header of `$Key value` lines (`$Filename`, `$Date`, `$Time`, `$Actor`,
//! `$Comments` with text on the following lines, `$FirstFrame`, `$LastFrame`, `$Spine`,
//! `$Rate`), then `$Order` followed by the marker names (on one or several lines), then
//! `$Points` followed by one row per frame: the frame number and `x y z` per marker, in
//! millimetres. A marker without data is written `DROPOUT` (one token, or three; the row's
//! token count tells which, see `csm/row.rs`).
//!
//! The file becomes one subject named after `$Actor` (or the file stem). Errors name the file,
//! the line and the field.

mod row;

use std::collections::HashSet;
use std::path::Path;

use lingo_schemas::{SourceInfo, ViconFrame};

use crate::clock::HostClock;
use crate::source::playback::{MarkerTable, MarkerTablePlayer};
use crate::source::{MarkerSource, SourceError};

/// What is wrong with a CSM file.
#[derive(Debug, thiserror::Error)]
pub enum CsmError {
    /// The file could not be read.
    #[error("{file}: {err}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        err: std::io::Error,
    },
    /// A header line or field is malformed or missing.
    #[error("{file}:{line}: header field {field}: {message}")]
    Header {
        /// The file.
        file: String,
        /// 1-based line (0 when a field is missing altogether).
        line: usize,
        /// The `$` field.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A data row is malformed.
    #[error("{file}:{line}: frame row, field {field}: {message}")]
    Row {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// The column: `frame`, a marker name with its axis, or `columns`.
        field: String,
        /// What was expected.
        message: String,
    },
}

/// The header of a CSM file, as written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CsmHeader {
    /// `$Filename`.
    pub filename: Option<String>,
    /// `$Date`.
    pub date: Option<String>,
    /// `$Time`.
    pub time: Option<String>,
    /// `$Actor`.
    pub actor: Option<String>,
    /// `$Comments` text (lines joined with `\n`).
    pub comments: Option<String>,
    /// `$FirstFrame`.
    pub first_frame: Option<u32>,
    /// `$LastFrame`.
    pub last_frame: Option<u32>,
    /// `$Spine`.
    pub spine: Option<String>,
    /// `$Rate`, Hz.
    pub rate_hz: f64,
}

/// A parsed CSM file: its header and the marker table.
#[derive(Debug, Clone, PartialEq)]
pub struct CsmFile {
    /// The header fields.
    pub header: CsmHeader,
    /// The markers, one subject.
    pub table: MarkerTable,
}

#[derive(PartialEq)]
enum Section {
    Header,
    Comments,
    Order,
    Points,
}

impl CsmFile {
    /// Reads and parses a CSM file.
    pub fn load(path: &Path) -> Result<CsmFile, CsmError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|err| CsmError::Io { file: file.clone(), err })?;
        let text = String::from_utf8_lossy(&bytes);
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        CsmFile::parse(&text, &file, &stem)
    }

    /// Parses CSM text; `file` names it in errors and `stem` is the subject name fallback.
    pub fn parse(text: &str, file: &str, stem: &str) -> Result<CsmFile, CsmError> {
        let mut parser = Parser::new(file);
        for (i, raw) in text.lines().enumerate() {
            parser.line(i + 1, raw.trim())?;
        }
        parser.finish(stem)
    }
}

/// What a CSM parse has read so far: the header fields, the marker names and the frames.
struct Parser<'a> {
    file: &'a str,
    header: CsmHeader,
    rate: Option<f64>,
    names: Vec<String>,
    order_line: usize,
    comments: Vec<String>,
    section: Section,
    frame_numbers: Vec<u32>,
    positions: Vec<Option<[f64; 3]>>,
    points_line: usize,
}

impl<'a> Parser<'a> {
    /// An empty parse of `file` (the name errors give), in the header section.
    fn new(file: &'a str) -> Parser<'a> {
        Parser {
            file,
            header: CsmHeader::default(),
            rate: None,
            names: Vec::new(),
            order_line: 0,
            comments: Vec::new(),
            section: Section::Header,
            frame_numbers: Vec::new(),
            positions: Vec::new(),
            points_line: 0,
        }
    }

    /// A header error at `line` (0: missing altogether) in `field`.
    fn header_err(&self, line: usize, field: &str, message: String) -> CsmError {
        CsmError::Header { file: self.file.to_string(), line, field: field.to_string(), message }
    }

    /// Reads one trimmed line: a frame row once in `$Points`, else a `$` field or the
    /// continuation of `$Comments` or `$Order`.
    fn line(&mut self, line_no: usize, line: &str) -> Result<(), CsmError> {
        if self.section == Section::Points {
            return self.points_row(line_no, line);
        }
        if let Some(rest) = line.strip_prefix('$') {
            return self.header_field(line_no, rest);
        }
        match self.section {
            Section::Comments => self.comments.push(line.to_string()),
            Section::Order => self.names.extend(line.split_whitespace().map(str::to_string)),
            _ if line.is_empty() => {}
            _ => {
                return Err(self.header_err(
                    line_no,
                    "header",
                    format!("expected a '$' header field, found '{}'", truncate(line)),
                ));
            }
        }
        Ok(())
    }

    /// Reads one frame row after `$Points`; frame numbers must increase.
    fn points_row(&mut self, line_no: usize, line: &str) -> Result<(), CsmError> {
        if line.is_empty() {
            return Ok(());
        }
        if line.starts_with('$') {
            return Err(self.header_err(
                line_no,
                line,
                "no header field may follow $Points".into(),
            ));
        }
        let n = row::parse_row(line, line_no, self.file, &self.names, &mut self.positions)?;
        if let Some(&prev) = self.frame_numbers.last()
            && n <= prev
        {
            return Err(CsmError::Row {
                file: self.file.into(),
                line: line_no,
                field: "frame".into(),
                message: format!("frame number {n} does not increase (previous {prev})"),
            });
        }
        self.frame_numbers.push(n);
        Ok(())
    }

    /// Reads one `$Key value` header line (`rest` is the line after its `$`).
    fn header_field(&mut self, line_no: usize, rest: &str) -> Result<(), CsmError> {
        let (key, value) = match rest.split_once(char::is_whitespace) {
            Some((k, v)) => (k, v.trim()),
            None => (rest, ""),
        };
        let field = format!("${key}");
        let text_value = || (!value.is_empty()).then(|| value.to_string());
        let file = self.file;
        let number = |what: &str| -> Result<u32, CsmError> {
            value.parse::<u32>().map_err(|_| CsmError::Header {
                file: file.to_string(),
                line: line_no,
                field: field.clone(),
                message: format!("expected {what}, found '{value}'"),
            })
        };
        let mut section = Section::Header;
        match key.to_ascii_lowercase().as_str() {
            "filename" => self.header.filename = text_value(),
            "date" => self.header.date = text_value(),
            "time" => self.header.time = text_value(),
            "actor" => self.header.actor = text_value(),
            "spine" => self.header.spine = text_value(),
            "comments" => {
                if !value.is_empty() {
                    self.comments.push(value.to_string());
                }
                section = Section::Comments;
            }
            "firstframe" => self.header.first_frame = Some(number("a frame number")?),
            "lastframe" => self.header.last_frame = Some(number("a frame number")?),
            "rate" => self.rate = Some(self.rate_value(line_no, &field, value)?),
            "order" => {
                self.order_line = line_no;
                self.names.extend(value.split_whitespace().map(str::to_string));
                section = Section::Order;
            }
            "points" => {
                self.check_names(line_no)?;
                self.points_line = line_no;
                section = Section::Points;
            }
            _ => {
                return Err(self.header_err(
                    line_no,
                    &field,
                    "unknown header field (expected $Filename, $Date, $Time, $Actor, \
                     $Comments, $FirstFrame, $LastFrame, $Spine, $Rate, $Order or $Points)"
                        .into(),
                ));
            }
        }
        self.section = section;
        Ok(())
    }

    /// The `$Rate` value, from 1 Hz to 100 kHz.
    fn rate_value(&self, line_no: usize, field: &str, value: &str) -> Result<f64, CsmError> {
        let r = value.parse::<f64>().ok().filter(|r| (1.0..=100_000.0).contains(r));
        r.ok_or_else(|| {
            self.header_err(
                line_no,
                field,
                format!("expected a rate from 1 Hz to 100 kHz, found '{value}'"),
            )
        })
    }

    /// Checks, at `$Points`, that a rate was given and the marker names are there and unique.
    fn check_names(&self, line_no: usize) -> Result<(), CsmError> {
        if self.rate.is_none() {
            return Err(self.header_err(0, "$Rate", "missing before $Points".into()));
        }
        if self.names.is_empty() {
            return Err(self.header_err(
                line_no,
                "$Order",
                "no marker names before $Points".into(),
            ));
        }
        let mut seen = HashSet::new();
        for name in &self.names {
            if !seen.insert(name.as_str()) {
                return Err(self.header_err(
                    self.order_line,
                    "$Order",
                    format!("marker name '{name}' appears twice"),
                ));
            }
        }
        Ok(())
    }

    /// The parsed file, once every line is read: it must have reached `$Points` and frames.
    fn finish(mut self, stem: &str) -> Result<CsmFile, CsmError> {
        if self.section != Section::Points {
            return Err(self.header_err(
                0,
                "$Points",
                "missing: the file has no frame data".into(),
            ));
        }
        if self.frame_numbers.is_empty() {
            return Err(self.header_err(
                self.points_line,
                "$Points",
                "no frame rows follow".into(),
            ));
        }
        // Comments keep their inner blank lines but not the blank lines before the next field.
        while self.comments.last().is_some_and(|c| c.is_empty()) {
            self.comments.pop();
        }
        let mut header = self.header;
        header.comments = (!self.comments.is_empty()).then(|| self.comments.join("\n"));
        header.rate_hz = self.rate.unwrap_or(0.0);
        let subject = header.actor.clone().unwrap_or_else(|| stem.to_string());
        let table = MarkerTable {
            file: self.file.to_string(),
            subject,
            rate_hz: header.rate_hz,
            units: "mm".into(),
            marker_names: self.names,
            frame_numbers: self.frame_numbers,
            positions: self.positions,
        };
        Ok(CsmFile { header, table })
    }
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// A CSM file played as a marker source at its `$Rate`.
#[derive(Debug, Clone)]
pub struct CsmMarkerSource {
    player: MarkerTablePlayer,
    header: CsmHeader,
}

impl CsmMarkerSource {
    /// Opens a CSM file, paced at its rate.
    pub fn open(path: &Path) -> Result<CsmMarkerSource, CsmError> {
        Self::open_with(path, true)
    }

    /// Opens a CSM file; `pace == false` plays it as fast as it is pulled.
    pub fn open_with(path: &Path, pace: bool) -> Result<CsmMarkerSource, CsmError> {
        let csm = CsmFile::load(path)?;
        Ok(Self::from_file(csm, pace))
    }

    /// Plays an already parsed file.
    pub fn from_file(csm: CsmFile, pace: bool) -> CsmMarkerSource {
        let name = format!("csm:{}", csm.table.subject);
        CsmMarkerSource {
            player: MarkerTablePlayer::new(csm.table, &name, pace),
            header: csm.header,
        }
    }

    /// The file's header.
    pub fn header(&self) -> &CsmHeader {
        &self.header
    }

    /// The markers being played.
    pub fn table(&self) -> &MarkerTable {
        self.player.table()
    }
}

impl MarkerSource for CsmMarkerSource {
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
