//! CSM importer: the real ThomasFechten.csm against an independent reading of its text, and
//! malformed files rejected with the file, line and field named.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use lingo_capture::clock::HostClock;
use lingo_capture::source::MarkerSource;
use lingo_capture::source::csm::{CsmError, CsmFile, CsmMarkerSource};

const REAL: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A small valid file with three markers and two frames.
const SMALL: &str = "$Filename small.csm\n$Actor Bob\n$Comments\nfirst line\n\n$FirstFrame 1\n\
$LastFrame 2\n$Rate 60\n\n$Order\nA B\nC\n\n$Points\n\
1 1 2 3 4 5 6 7 8 9\n2 1.5 2.5 3.5 DROPOUT 7.5 8.5 9.5\n";

#[test]
fn real_file_matches_its_text() {
    let Some(path) = lingo_testdata::existing(REAL, lingo_testdata::ASSIMP_TESTMODELS) else {
        return;
    };
    let path = path.as_path();
    let csm = CsmFile::load(path).unwrap();
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Independent reading: the names are the line after `$Order`, the rows follow `$Points`.
    let order_at = lines.iter().position(|l| l.trim() == "$Order").unwrap();
    let names: Vec<&str> = lines[order_at + 1].split_whitespace().collect();
    let points_at = lines.iter().position(|l| l.trim() == "$Points").unwrap();
    let rows: Vec<&str> =
        lines[points_at + 1..].iter().copied().filter(|l| !l.trim().is_empty()).collect();

    assert_eq!(names.len(), 43);
    assert_eq!(csm.table.marker_names, names);
    assert_eq!(csm.table.frames(), 2439);
    assert_eq!(rows.len(), 2439);
    assert_eq!(csm.table.rate_hz, 120.0);
    assert_eq!(csm.table.subject, "Thomas_Neu");
    assert_eq!(csm.header.first_frame, Some(1));
    assert_eq!(csm.header.last_frame, Some(2439));
    assert_eq!(csm.header.comments.as_deref(), Some("General Capture"));

    for (row_index, row_text) in [(0usize, rows[0]), (1000, rows[1000]), (2438, rows[2438])] {
        let tokens: Vec<f64> = row_text.split_whitespace().map(|t| t.parse().unwrap()).collect();
        assert_eq!(tokens.len(), 1 + 43 * 3);
        assert_eq!(f64::from(csm.table.frame_numbers[row_index]), tokens[0]);
        let row = csm.table.row(row_index).unwrap();
        for (m, p) in row.iter().enumerate() {
            let p = p.expect("the real file has no dropouts");
            for axis in 0..3 {
                assert_eq!(
                    p[axis],
                    tokens[1 + 3 * m + axis],
                    "row {row_index} marker {m} axis {axis}"
                );
            }
        }
    }
}

#[test]
fn real_file_plays_as_a_source() {
    let Some(path) = lingo_testdata::existing(REAL, lingo_testdata::ASSIMP_TESTMODELS) else {
        return;
    };
    let path = path.as_path();
    let mut src = CsmMarkerSource::open_with(path, false).unwrap();
    let clock = HostClock::new();
    src.connect(&clock).unwrap();
    assert_eq!(src.info().nominal_rate_hz, Some(120.0));
    let mut n = 0u32;
    let mut last_host = i64::MIN;
    while let Some(f) = src.next_frame(&clock).unwrap() {
        n += 1;
        assert_eq!(f.frame_number, n);
        assert_eq!(f.subjects.len(), 1);
        assert_eq!(f.subjects[0].markers.len(), 43);
        assert!(f.host_receive_ns >= last_host);
        last_host = f.host_receive_ns;
    }
    assert_eq!(n, 2439);
}

#[test]
fn small_file_with_dropout_and_multiline_order() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "small.csm", SMALL);
    let csm = CsmFile::load(&p).unwrap();
    assert_eq!(csm.table.marker_names, ["A", "B", "C"]);
    assert_eq!(csm.table.subject, "Bob");
    assert_eq!(csm.table.frame_numbers, [1, 2]);
    assert_eq!(
        csm.table.row(0).unwrap(),
        &[Some([1.0, 2.0, 3.0]), Some([4.0, 5.0, 6.0]), Some([7.0, 8.0, 9.0])]
    );
    assert_eq!(csm.table.row(1).unwrap(), &[Some([1.5, 2.5, 3.5]), None, Some([7.5, 8.5, 9.5])]);
    let f = csm.table.frame(1, 1000, 0.0).unwrap();
    let b = &f.subjects[0].markers[1];
    assert!(b.occluded);
    assert_eq!(b.xyz, [0.0; 3]);
    lingo_schemas::vicon::validate(&[f]).unwrap();

    // No $Actor: the subject is the file stem.
    let p = write(dir.path(), "stemmed.csm", &SMALL.replace("$Actor Bob\n", ""));
    assert_eq!(CsmFile::load(&p).unwrap().table.subject, "stemmed");
}

/// Loads `text` as `name` and returns the error.
fn error_of(dir: &Path, name: &str, text: &str) -> CsmError {
    let p = write(dir, name, text);
    CsmFile::load(&p).expect_err("the file is malformed")
}

#[test]
fn bad_header_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = error_of(dir.path(), "rate.csm", &SMALL.replace("$Rate 60", "$Rate sixty"));
    match &e {
        CsmError::Header { file, line, field, .. } => {
            assert!(file.ends_with("rate.csm"));
            assert_eq!(*line, 8);
            assert_eq!(field, "$Rate");
        }
        other => panic!("expected a header error, got {other:?}"),
    }
    let msg = e.to_string();
    assert!(msg.contains("rate.csm:8") && msg.contains("sixty"), "{msg}");

    let e = error_of(dir.path(), "unknown.csm", &SMALL.replace("$Actor Bob", "$Actress Bob"));
    assert!(matches!(&e, CsmError::Header { line: 2, field, .. } if field == "$Actress"), "{e:?}");

    let e = error_of(dir.path(), "norate.csm", &SMALL.replace("$Rate 60\n", ""));
    assert!(matches!(&e, CsmError::Header { field, .. } if field == "$Rate"), "{e:?}");

    let e = error_of(dir.path(), "nopoints.csm", SMALL.split("$Points").next().unwrap());
    assert!(matches!(&e, CsmError::Header { field, .. } if field == "$Points"), "{e:?}");

    let e = error_of(dir.path(), "dup.csm", &SMALL.replace("A B\nC", "A B\nA"));
    assert!(matches!(&e, CsmError::Header { line: 10, field, .. } if field == "$Order"), "{e:?}");
}

#[test]
fn wrong_column_count_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = error_of(dir.path(), "cols.csm", &SMALL.replace("7 8 9\n", "7 8 9 10 11\n"));
    match &e {
        CsmError::Row { file, line, field, message } => {
            assert!(file.ends_with("cols.csm"));
            assert_eq!(*line, 15);
            assert_eq!(field, "columns");
            assert!(message.contains("2 values more"), "{message}");
        }
        other => panic!("expected a row error, got {other:?}"),
    }
    assert!(e.to_string().contains("cols.csm:15"));
}

#[test]
fn missing_marker_is_named() {
    let dir = tempfile::tempdir().unwrap();
    // Frame 2 ends after marker B: marker C is missing.
    let e = error_of(dir.path(), "short.csm", &SMALL.replace(" 7.5 8.5 9.5\n", "\n"));
    match &e {
        CsmError::Row { line, field, message, .. } => {
            assert_eq!(*line, 16);
            assert_eq!(field, "C");
            assert!(message.contains("missing marker 'C'"), "{message}");
        }
        other => panic!("expected a row error, got {other:?}"),
    }
    // A marker cut after its x.
    let e = error_of(dir.path(), "cut.csm", &SMALL.replace(" 8.5 9.5\n", "\n"));
    assert!(matches!(&e, CsmError::Row { line: 16, field, .. } if field == "C.y"), "{e:?}");
}

#[test]
fn non_number_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = error_of(dir.path(), "nan.csm", &SMALL.replace("1 2 3 4 5", "1 2 3 4 five"));
    assert!(matches!(&e, CsmError::Row { line: 15, field, .. } if field == "B.y"), "{e:?}");
    assert!(e.to_string().contains("five"));
    let e = error_of(dir.path(), "frame.csm", &SMALL.replace("\n2 1.5", "\nx 1.5"));
    assert!(matches!(&e, CsmError::Row { line: 16, field, .. } if field == "frame"), "{e:?}");
    let e = error_of(dir.path(), "back.csm", &SMALL.replace("\n2 1.5", "\n1 1.5"));
    assert!(matches!(&e, CsmError::Row { line: 16, field, .. } if field == "frame"), "{e:?}");
}

#[test]
fn missing_file_names_the_file() {
    let e = CsmFile::load(Path::new("/nonexistent/dir/none.csm")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dir/none.csm"));
}

#[test]
fn absurd_rates_are_refused() {
    // issue 15 item 16: $Rate 1e-300 and 1e300 were accepted; the range is 1 Hz to 100 kHz
    let dir = tempfile::tempdir().unwrap();
    for bad in ["1e-300", "1e300", "0.5", "200000"] {
        let e = error_of(dir.path(), "r.csm", &SMALL.replace("$Rate 60", &format!("$Rate {bad}")));
        assert!(matches!(&e, CsmError::Header { field, .. } if field == "$Rate"), "{bad}: {e:?}");
        assert!(e.to_string().contains("100 kHz"), "{e}");
    }
    for good in ["1", "100000", "29.97"] {
        let p = write(dir.path(), "g.csm", &SMALL.replace("$Rate 60", &format!("$Rate {good}")));
        assert!(CsmFile::load(&p).is_ok(), "{good}");
    }
}
