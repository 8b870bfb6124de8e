//! C3D files (read by [`crate::c3d`]) as a marker source.
//!
//! Points are turned into the VICON frame (Z up, millimetres) from POINT:UNITS and the
//! vertical axis of POINT:Y_SCREEN (or a given override), so that every system's file comes in
//! standing upright at the right size; the file's own units and axes are kept in
//! [`C3dImport::to_vicon`] for the manifest. Labels `Subject:Marker` name a subject: the
//! subject holding the most labels becomes the table's subject and its markers lose the
//! prefix. Analog data is ignored; EVENT entries come with the table.

use std::path::Path;

use lingo_schemas::{SourceInfo, ViconFrame};

pub use crate::c3d::C3dError;
use crate::c3d::axes::{Axis, ToVicon};
use crate::c3d::{C3dFile, Event};
use crate::clock::HostClock;
use crate::source::playback::{MarkerTable, MarkerTablePlayer};
use crate::source::{MarkerSource, SourceError};

/// A C3D file read for import: its markers in the VICON frame, its events and how its
/// coordinates were converted.
#[derive(Debug, Clone)]
pub struct C3dImport {
    /// Markers, VICON Z-up millimetres.
    pub table: MarkerTable,
    /// EVENT entries, seconds from frame 1.
    pub events: Vec<Event>,
    /// The file's units and axes and the conversion applied.
    pub to_vicon: ToVicon,
    /// The file's number format (`Intel`, `DEC` or `MIPS`).
    pub processor: &'static str,
}

/// Reads a C3D file into a marker table (subject from the labels' prefix, else the file stem).
pub fn load_c3d(path: &Path) -> Result<MarkerTable, C3dError> {
    load_c3d_with(path, None).map(|i| i.table)
}

/// Reads a C3D file for import; `up` overrides the vertical axis the file names.
pub fn load_c3d_with(path: &Path, up: Option<Axis>) -> Result<C3dImport, C3dError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|err| C3dError::Io { file: file.clone(), err })?;
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    import_c3d(&bytes, &file, &stem, up)
}

/// Parses C3D bytes into a marker table; `file` names it in errors, `subject` names the subject
/// unless the labels carry one.
pub fn parse_c3d(bytes: &[u8], file: &str, subject: &str) -> Result<MarkerTable, C3dError> {
    import_c3d(bytes, file, subject, None).map(|i| i.table)
}

/// Parses C3D bytes for import.
pub fn import_c3d(
    bytes: &[u8],
    file: &str,
    subject: &str,
    up: Option<Axis>,
) -> Result<C3dImport, C3dError> {
    let c3d = crate::c3d::parse(bytes, file)?;
    let to_vicon = ToVicon::of(&c3d, file, up)?;
    let (subject, marker_names) = split_subject(&c3d.labels, subject);
    let positions = c3d.positions.iter().map(|p| p.map(|xyz| to_vicon.apply(xyz))).collect();
    let table = MarkerTable {
        file: file.to_string(),
        subject,
        rate_hz: c3d.rate_hz,
        units: "mm".into(),
        marker_names,
        frame_numbers: frame_numbers(&c3d),
        positions,
    };
    Ok(C3dImport { table, events: c3d.events, to_vicon, processor: c3d.processor.name() })
}

fn frame_numbers(c3d: &C3dFile) -> Vec<u32> {
    let first = c3d.first_frame.max(1);
    (0..c3d.frames()).map(|r| first.saturating_add(u32::try_from(r).unwrap_or(u32::MAX))).collect()
}

/// The subject named by the most `Subject:Marker` labels (else `fallback`) and the marker
/// names, that subject's prefix removed (labels of other subjects stay whole).
pub fn split_subject(labels: &[String], fallback: &str) -> (String, Vec<String>) {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for prefix in labels.iter().filter_map(|l| l.split_once(':').map(|(s, _)| s.trim())) {
        match counts.iter_mut().find(|(s, _)| *s == prefix) {
            Some((_, n)) => *n += 1,
            None => counts.push((prefix, 1)),
        }
    }
    // The first subject among those with the most labels.
    let best = counts.iter().fold(None::<(&str, usize)>, |best, &(s, n)| match best {
        Some((_, m)) if m >= n => best,
        _ => Some((s, n)),
    });
    let Some((subject, _)) = best.filter(|(s, _)| !s.is_empty()) else {
        return (fallback.to_string(), labels.to_vec());
    };
    let names: Vec<String> = labels
        .iter()
        .map(|l| match l.split_once(':') {
            Some((s, m)) if s.trim() == subject && !m.trim().is_empty() => m.trim().to_string(),
            _ => l.clone(),
        })
        .collect();
    // Stripping must not make two names equal (`S:A` next to a bare `A`): keep them whole then.
    let unique = names.iter().collect::<std::collections::HashSet<_>>().len() == names.len();
    if unique { (subject.to_string(), names) } else { (subject.to_string(), labels.to_vec()) }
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
