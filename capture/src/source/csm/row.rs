//! One `$Points` row of a CSM file, read by the marker count.
//!
//! A marker is three numbers, or a dropout written as one `DROPOUT` token or as three (one per
//! coordinate). Writers differ, and a run of `DROPOUT` tokens alone cannot say which form it
//! uses: three single dropouts look like one triple. The row's token count settles it: with
//! `n` markers, `v` value tokens and `d` dropout tokens, `n - v/3` markers are missing and
//! `(d - missing) / 2` of them are triples. The row is read only when exactly one split of
//! the dropout runs into markers gives that count; otherwise it is refused as ambiguous.

use super::CsmError;

/// Parses one frame row into `out` (one entry per marker); returns the frame number.
pub(super) fn parse_row(
    line: &str,
    line_no: usize,
    file: &str,
    names: &[String],
    out: &mut Vec<Option<[f64; 3]>>,
) -> Result<u32, CsmError> {
    let err = |field: &str, message: String| CsmError::Row {
        file: file.to_string(),
        line: line_no,
        field: field.to_string(),
        message,
    };
    let mut tokens = line.split_whitespace();
    let first = tokens.next().unwrap_or_default();
    let frame = first
        .parse::<u32>()
        .map_err(|_| err("frame", format!("expected a frame number, found '{first}'")))?;
    let cells: Vec<&str> = tokens.collect();
    let widths = match marker_widths(&cells, names.len()) {
        Widths::Unique(widths) => widths,
        Widths::Ambiguous => {
            return Err(err(
                "DROPOUT",
                format!(
                    "frame {frame}: {} tokens for {} markers: the DROPOUT tokens split into \
                     markers of one and three tokens in more than one way",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        Widths::Impossible => return Err(shape_error(&cells, names, frame, &err)),
    };
    let mut at = 0;
    for (name, width) in names.iter().zip(widths) {
        out.push(read_marker(&cells[at..at + width], name, frame, &err)?);
        at += width;
    }
    Ok(frame)
}

/// Whether a token is a dropout.
pub(super) fn is_dropout(token: &str) -> bool {
    token.eq_ignore_ascii_case("DROPOUT")
}

/// How a row's tokens split into markers.
#[derive(Debug, PartialEq)]
enum Widths {
    /// One split: the token count of each marker (1 or 3).
    Unique(Vec<usize>),
    /// Several splits give the marker count.
    Ambiguous,
    /// No split does.
    Impossible,
}

/// A maximal run of tokens of one kind.
#[derive(Debug, Clone, Copy)]
struct Run {
    dropout: bool,
    len: usize,
}

/// Splits `cells` into `markers` markers: value runs into triples, dropout runs into ones and
/// threes, such that the markers add up.
fn marker_widths(cells: &[&str], markers: usize) -> Widths {
    let runs = runs_of(cells);
    let mut values = 0;
    let mut dropouts = 0;
    for run in &runs {
        if run.dropout {
            dropouts += run.len;
        } else if run.len % 3 != 0 {
            return Widths::Impossible;
        } else {
            values += run.len;
        }
    }
    let Some(missing) = markers.checked_sub(values / 3) else {
        return Widths::Impossible;
    };
    // d = singles + 3 * triples and missing = singles + triples.
    if dropouts < missing || (dropouts - missing) % 2 != 0 {
        return Widths::Impossible;
    }
    let caps: Vec<usize> = runs.iter().filter(|r| r.dropout).map(|r| r.len / 3).collect();
    match triples_per_run(&caps, (dropouts - missing) / 2) {
        Split::One(triples) => Widths::Unique(expand(&runs, &triples)),
        Split::Many => Widths::Ambiguous,
        Split::None => Widths::Impossible,
    }
}

/// The runs of dropout and value tokens, in order.
fn runs_of(cells: &[&str]) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    for cell in cells {
        let dropout = is_dropout(cell);
        match runs.last_mut() {
            Some(run) if run.dropout == dropout => run.len += 1,
            _ => runs.push(Run { dropout, len: 1 }),
        }
    }
    runs
}

/// How many ways the triples distribute over the dropout runs.
enum Split {
    None,
    One(Vec<usize>),
    Many,
}

/// Distributes `total` triples over runs that hold at most `caps[i]` each; counts the ways
/// (saturating at two) and rebuilds the split when there is exactly one.
fn triples_per_run(caps: &[usize], total: usize) -> Split {
    // ways[i][s]: splits of s triples over the first i runs, saturated at 2.
    let mut ways = vec![vec![0u8; total + 1]; caps.len() + 1];
    ways[0][0] = 1;
    for (i, &cap) in caps.iter().enumerate() {
        for s in 0..=total {
            let sum: u32 = (0..=cap.min(s)).map(|b| u32::from(ways[i][s - b])).sum();
            ways[i + 1][s] = sum.min(2) as u8;
        }
    }
    match ways[caps.len()][total] {
        0 => Split::None,
        1 => {
            let mut triples = vec![0; caps.len()];
            let mut s = total;
            for i in (0..caps.len()).rev() {
                let b = (0..=caps[i].min(s)).find(|&b| ways[i][s - b] > 0).unwrap_or(0);
                triples[i] = b;
                s -= b;
            }
            Split::One(triples)
        }
        _ => Split::Many,
    }
}

/// Each marker's token count, from the runs and the triples in each dropout run.
fn expand(runs: &[Run], triples: &[usize]) -> Vec<usize> {
    let mut widths = Vec::new();
    let mut dropout_run = 0;
    for run in runs {
        if run.dropout {
            let t = triples[dropout_run];
            dropout_run += 1;
            widths.extend(std::iter::repeat_n(3, t));
            widths.extend(std::iter::repeat_n(1, run.len - 3 * t));
        } else {
            widths.extend(std::iter::repeat_n(3, run.len / 3));
        }
    }
    widths
}

/// One marker's tokens: a dropout (one or three tokens) or three finite numbers.
fn read_marker(
    cell: &[&str],
    name: &str,
    frame: u32,
    err: &dyn Fn(&str, String) -> CsmError,
) -> Result<Option<[f64; 3]>, CsmError> {
    if cell.iter().all(|t| is_dropout(t)) {
        return Ok(None);
    }
    let mut xyz = [0.0f64; 3];
    for (axis, (value, tok)) in xyz.iter_mut().zip(cell).enumerate() {
        *value = parse_coordinate(tok).ok_or_else(|| {
            err(
                &format!("{name}.{}", AXES[axis]),
                format!("frame {frame}: expected a number, found '{tok}'"),
            )
        })?;
    }
    Ok(Some(xyz))
}

const AXES: [&str; 3] = ["x", "y", "z"];

fn parse_coordinate(tok: &str) -> Option<f64> {
    tok.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// Names what is wrong with a row whose tokens fit no split: read marker by marker (a
/// dropout as one token), the first marker the row cannot hold, or the values left over.
fn shape_error(
    cells: &[&str],
    names: &[String],
    frame: u32,
    err: &dyn Fn(&str, String) -> CsmError,
) -> CsmError {
    let mut at = 0;
    for (m, name) in names.iter().enumerate() {
        let Some(&tok) = cells.get(at) else {
            return err(
                name,
                format!(
                    "frame {frame}: missing marker '{name}' (marker {} of {}): the row ends",
                    m + 1,
                    names.len()
                ),
            );
        };
        if is_dropout(tok) {
            at += 1;
            continue;
        }
        for (axis, axis_name) in AXES.iter().enumerate() {
            match cells.get(at + axis) {
                None => {
                    return err(
                        &format!("{name}.{axis_name}"),
                        format!("frame {frame}: missing marker '{name}' {axis_name}: the row ends"),
                    );
                }
                Some(t) if parse_coordinate(t).is_none() => {
                    return err(
                        &format!("{name}.{axis_name}"),
                        format!("frame {frame}: expected a number, found '{t}'"),
                    );
                }
                Some(_) => {}
            }
        }
        at += 3;
    }
    let extra = cells.len().saturating_sub(at);
    err(
        "columns",
        format!(
            "frame {frame}: wrong column count: {extra} values more than the {} markers of \
             $Order hold",
            names.len()
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn widths(row: &str, markers: usize) -> Widths {
        marker_widths(&row.split_whitespace().collect::<Vec<_>>(), markers)
    }

    #[test]
    fn three_single_dropouts_are_three_markers() {
        let w = widths("DROPOUT DROPOUT DROPOUT 1 2 3", 4);
        assert_eq!(w, Widths::Unique(vec![1, 1, 1, 3]));
        assert_eq!(widths("DROPOUT DROPOUT DROPOUT 1 2 3", 2), Widths::Unique(vec![3, 3]));
    }

    #[test]
    fn a_split_that_two_runs_could_take_is_ambiguous() {
        // Two runs of three dropouts, 4 markers missing: either run may be the triple.
        let w = widths("DROPOUT DROPOUT DROPOUT 1 2 3 DROPOUT DROPOUT DROPOUT", 5);
        assert_eq!(w, Widths::Ambiguous);
    }
}
