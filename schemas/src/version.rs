//! Schema versions: the `MAJOR.MINOR` string written into every Arrow schema and manifest.
//!
//! A reader accepts any minor version of its own major version (minor versions only add
//! columns or optional fields) and refuses any other major version.

use std::fmt;

/// The schema version this build writes, `MAJOR.MINOR`.
pub const SCHEMA_VERSION: &str = "1.2";

/// Arrow schema metadata key holding the schema version.
pub const SCHEMA_VERSION_KEY: &str = "lingo.schema_version";

/// Arrow schema metadata key holding the table name (e.g. `vicon_frames`).
pub const TABLE_NAME_KEY: &str = "lingo.table";

/// A parsed `MAJOR.MINOR` schema version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SchemaVersion {
    /// Incompatible changes bump this.
    pub major: u32,
    /// Compatible additions bump this.
    pub minor: u32,
}

impl SchemaVersion {
    /// The version this build writes; must equal [`SCHEMA_VERSION`] parsed.
    pub const CURRENT: SchemaVersion = SchemaVersion { major: 1, minor: 2 };

    /// Parses `MAJOR.MINOR` (both plain decimal integers); `None` for anything else.
    pub fn parse(text: &str) -> Option<Self> {
        let (major, minor) = text.split_once('.')?;
        let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        if !digits(major) || !digits(minor) {
            return None;
        }
        Some(Self { major: major.parse().ok()?, minor: minor.parse().ok()? })
    }

    /// Whether this build can read data of this version (same major).
    pub fn is_readable(&self) -> bool {
        self.major == Self::CURRENT.major
    }
}

impl fmt::Display for SchemaVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn current_matches_string_constant() {
        assert_eq!(SchemaVersion::parse(SCHEMA_VERSION), Some(SchemaVersion::CURRENT));
        assert_eq!(SchemaVersion::CURRENT.to_string(), SCHEMA_VERSION);
    }

    #[test]
    fn parse_rejects_malformed() {
        for bad in ["", "1", "1.", ".1", "1.0.0", "a.b", "-1.0", "1.+0", " 1.0"] {
            assert_eq!(SchemaVersion::parse(bad), None, "{bad:?}");
        }
        assert_eq!(SchemaVersion::parse("12.34"), Some(SchemaVersion { major: 12, minor: 34 }));
    }

    #[test]
    fn readability_follows_major() {
        assert!(SchemaVersion { major: 1, minor: 7 }.is_readable());
        assert!(!SchemaVersion { major: 2, minor: 0 }.is_readable());
        assert!(!SchemaVersion { major: 0, minor: 9 }.is_readable());
    }
}
