//! From a C3D file's units and axes to the VICON frame the rest of lingo reads (Z up,
//! millimetres): POINT:UNITS gives the scale, POINT:Y_SCREEN the vertical axis (the axis that
//! points up on screen) and POINT:X_SCREEN the one to the right, unless the user overrides the
//! vertical axis.

use super::{C3dError, C3dFile, Fail};

/// A signed coordinate axis, e.g. `+Z` or `-Y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// 0 for X, 1 for Y, 2 for Z.
    pub index: usize,
    /// +1 or -1.
    pub sign: f64,
}

impl Axis {
    /// Parses `X`, `+y`, `-Z` and the like.
    pub fn parse(s: &str) -> Option<Axis> {
        let s = s.trim();
        let (sign, rest) = match s.as_bytes().first() {
            Some(b'-') => (-1.0, &s[1..]),
            Some(b'+') => (1.0, &s[1..]),
            _ => (1.0, s),
        };
        let index = match rest.to_ascii_uppercase().as_str() {
            "X" => 0,
            "Y" => 1,
            "Z" => 2,
            _ => return None,
        };
        Some(Axis { index, sign })
    }

    fn vector(self) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[self.index] = self.sign;
        v
    }
}

impl std::fmt::Display for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sign = if self.sign < 0.0 { '-' } else { '+' };
        write!(f, "{sign}{}", ['X', 'Y', 'Z'][self.index])
    }
}

/// How a file's coordinates become VICON Z-up millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct ToVicon {
    /// The file's units as named (`mm` when the file names none).
    pub units: String,
    /// Millimetres per file unit.
    pub mm_per_unit: f64,
    /// The file's vertical axis.
    pub up: Axis,
    /// The file's axis that becomes VICON +X.
    pub right: Axis,
    /// Where `up` came from: `POINT:Y_SCREEN`, `--up` or `default`.
    pub up_from: &'static str,
    /// Rows: the file's coordinates of VICON X, Y and Z.
    rows: [[f64; 3]; 3],
}

impl ToVicon {
    /// The transform of a file; `up` overrides its POINT:Y_SCREEN.
    pub fn of(file: &C3dFile, name: &str, up: Option<Axis>) -> Result<ToVicon, C3dError> {
        let fail = Fail { file: name };
        let units = file.units.trim().to_ascii_lowercase();
        let (units, mm_per_unit) = match units.as_str() {
            "" | "mm" => ("mm".to_string(), 1.0),
            "cm" => (units, 10.0),
            "m" => (units, 1000.0),
            other => {
                let offset = file.parameters.get("POINT", "UNITS").map_or(0, |p| p.offset);
                let message = format!("units '{other}', expected mm, cm or m");
                return Err(fail.at("POINT:UNITS", offset, message));
            }
        };
        let screen = |name| file.strings("POINT", name).first().and_then(|s| Axis::parse(s));
        let (up, up_from) = match (up, screen("Y_SCREEN")) {
            (Some(a), _) => (a, "--up"),
            (None, Some(a)) => (a, "POINT:Y_SCREEN"),
            (None, None) => (Axis { index: 2, sign: 1.0 }, "default"),
        };
        let right = screen("X_SCREEN")
            .filter(|r| r.index != up.index)
            .unwrap_or(Axis { index: (up.index + 1) % 3, sign: 1.0 });
        let (x, z) = (right.vector(), up.vector());
        let y = cross(z, x);
        Ok(ToVicon { units, mm_per_unit, up, right, up_from, rows: [x, y, z] })
    }

    /// A point in VICON Z-up millimetres.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        self.rows.map(|row| self.mm_per_unit * (row[0] * p[0] + row[1] * p[1] + row[2] * p[2]))
    }

    /// The file's frame, named like the manifest's frames: e.g. `c3d_+y_up_m`.
    pub fn file_frame(&self) -> String {
        format!("c3d_{}_up_{}", self.up.to_string().to_ascii_lowercase(), self.units)
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
