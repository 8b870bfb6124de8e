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

/// A one-row file with `n` markers named M0.. and the given row text.
fn one_row_file(n: usize, row: &str) -> String {
    let names: Vec<String> = (0..n).map(|m| format!("M{m}")).collect();
    format!("$Rate 60\n\n$Order\n{}\n\n$Points\n1 {row}\n", names.join(" "))
}

/// Row text for an occlusion pattern: marker m is visible at (m, 10m, 100m), or a dropout
/// written as one token (`form[m] == 1`) or three (`form[m] == 3`).
fn row_text(form: &[u8]) -> String {
    let mut cells = Vec::new();
    for (m, f) in form.iter().enumerate() {
        match f {
            0 => cells.push(format!("{} {} {}", m, 10 * m, 100 * m)),
            1 => cells.push("DROPOUT".into()),
            _ => cells.push("DROPOUT DROPOUT DROPOUT".into()),
        }
    }
    cells.join(" ")
}

/// Every row of `n` markers where each marker is visible, a one-token or a three-token dropout.
fn every_form(n: usize) -> Vec<Vec<u8>> {
    (0..3usize.pow(n as u32))
        .map(|mut code| {
            (0..n)
                .map(|_| {
                    let f = [0u8, 1, 3][code % 3];
                    code /= 3;
                    f
                })
                .collect()
        })
        .collect()
}

fn assert_read_as(table_row: &[Option<[f64; 3]>], form: &[u8]) {
    for (m, (got, f)) in table_row.iter().zip(form).enumerate() {
        let want = (*f == 0).then_some([m as f64, 10.0 * m as f64, 100.0 * m as f64]);
        assert_eq!(*got, want, "marker {m} of form {form:?}");
    }
}

#[test]
fn neighbouring_single_dropouts_are_two_markers() {
    // Issue 15 report: two neighbouring one-token dropouts were taken as the start of a
    // three-token dropout ("expected one or three DROPOUT tokens").
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "two.csm", &one_row_file(4, &row_text(&[0, 1, 1, 0])));
    let csm = CsmFile::load(&path).unwrap();
    assert_read_as(csm.table.row(0).unwrap(), &[0, 1, 1, 0]);
    // Three neighbouring single dropouts are three markers, not one.
    let path = write(dir.path(), "three.csm", &one_row_file(4, &row_text(&[1, 1, 1, 0])));
    let csm = CsmFile::load(&path).unwrap();
    assert_read_as(csm.table.row(0).unwrap(), &[1, 1, 1, 0]);
}

#[test]
fn every_dropout_mixture_is_read_right_or_refused_as_ambiguous() {
    let dir = tempfile::tempdir().unwrap();
    let n = 5;
    let (mut read, mut ambiguous) = (0, 0);
    for form in every_form(n) {
        let text = one_row_file(n, &row_text(&form));
        let uniform = form.iter().all(|f| *f != 3) || form.iter().all(|f| *f != 1);
        match CsmFile::load(&write(dir.path(), "mix.csm", &text)) {
            Ok(csm) => {
                assert_read_as(csm.table.row(0).unwrap(), &form);
                read += 1;
            }
            Err(CsmError::Row { field, message, .. }) if field == "DROPOUT" => {
                // One form throughout a row is never ambiguous; only a mixture may be.
                assert!(!uniform, "a one-form row {form:?} was refused: {message}");
                assert!(message.contains("more than one way"), "{message}");
                ambiguous += 1;
            }
            Err(e) => panic!("form {form:?}: {e}"),
        }
    }
    assert_eq!(read + ambiguous, 243);
    // Uniform rows: 2^5 one-token and 2^5 three-token patterns sharing the all-visible row.
    assert!(read >= 63, "only {read} rows read");
}

#[test]
fn a_file_mixing_forms_across_rows_reads_every_row() {
    // One writer per row, rows of both forms in one file.
    let dir = tempfile::tempdir().unwrap();
    let forms = [[1u8, 1, 0, 1], [3, 3, 0, 3], [0, 3, 3, 0], [1, 0, 1, 1], [3, 3, 3, 3]];
    let mut text = "$Rate 60\n\n$Order\nM0 M1 M2 M3\n\n$Points\n".to_string();
    for (i, form) in forms.iter().enumerate() {
        text.push_str(&format!("{} {}\n", i + 1, row_text(form)));
    }
    let csm = CsmFile::load(&write(dir.path(), "rows.csm", &text)).unwrap();
    for (i, form) in forms.iter().enumerate() {
        assert_read_as(csm.table.row(i).unwrap(), form);
    }
}
