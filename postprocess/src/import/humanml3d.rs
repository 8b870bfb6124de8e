//! HumanML3D texts: `texts/<id>.txt`, one description a line as
//! `sentence#tokens#start#end` (tokens are `word/POS` pairs; start and end are seconds into
//! the motion, `0.0#0.0` for all of it). Lines describing the same span become one clip: the
//! first sentence is its text, the others its variants.

use std::path::{Path, PathBuf};

use lingo_schemas::{ClipRow, FrameRow};

use super::ImportError;
use super::motion::pelvis_clip;
use crate::frames::STORE_FPS;

/// One description line.
#[derive(Debug, Clone, PartialEq)]
pub struct TextLine {
    /// The sentence.
    pub sentence: String,
    /// The part-of-speech tokens (kept for reference; not used).
    pub tokens: String,
    /// Start, seconds (0 with `end` 0: the whole motion).
    pub start_s: f64,
    /// End, seconds.
    pub end_s: f64,
}

/// The text file of motion `id` under a HumanML3D folder: `DIR/texts/<id>.txt`, else
/// `DIR/<id>.txt`; an AMASS stem ending in `_poses` is also tried without it.
pub fn text_file(dir: &Path, id: &str) -> Option<PathBuf> {
    let ids = [Some(id), id.strip_suffix("_poses")];
    ids.into_iter()
        .flatten()
        .flat_map(|i| [dir.join("texts").join(format!("{i}.txt")), dir.join(format!("{i}.txt"))])
        .find(|p| p.is_file())
}

/// Parses one text file; a line without four `#` fields or with a bad time names the line.
pub fn read_texts(path: &Path) -> Result<Vec<TextLine>, ImportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ImportError::io(path, "reading", e))?;
    parse_texts(path, &text)
}

/// Parses the text of a file; `file` names it in errors.
pub fn parse_texts(file: &Path, text: &str) -> Result<Vec<TextLine>, ImportError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let err = |what: String| ImportError::Line {
            file: file.display().to_string(),
            line: i + 1,
            what,
        };
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.trim_end().split('#').collect();
        let [sentence, tokens, start, end] = fields[..] else {
            return Err(err(format!(
                "{} '#'-separated fields, expected 4 (sentence#tokens#start#end)",
                fields.len()
            )));
        };
        let time = |name: &str, v: &str| {
            let t: f64 = v
                .trim()
                .parse()
                .map_err(|_| err(format!("{name} '{v}' is not a number of seconds")))?;
            // HumanML3D writes nan for "no bound", like 0.0
            Ok::<f64, ImportError>(if t.is_nan() { 0.0 } else { t })
        };
        let (start_s, end_s) = (time("start", start)?, time("end", end)?);
        if sentence.trim().is_empty() {
            return Err(err("an empty sentence".into()));
        }
        if start_s < 0.0 || (end_s != 0.0 && end_s <= start_s) {
            return Err(err(format!(
                "span {start_s}..{end_s} s, expected 0 <= start < end (or 0#0)"
            )));
        }
        out.push(TextLine {
            sentence: sentence.trim().into(),
            tokens: tokens.into(),
            start_s,
            end_s,
        });
    }
    Ok(out)
}

/// Clips of a take's frames from its description lines; spans past the end are cut to it
/// and spans with no frame left are skipped with a warning.
pub fn clips_from_texts(frames: &[FrameRow], lines: &[TextLine]) -> (Vec<ClipRow>, Vec<String>) {
    let n = frames.len();
    let mut spans: Vec<((usize, usize), Vec<String>)> = Vec::new();
    let mut warnings = Vec::new();
    for l in lines {
        let whole = l.start_s == 0.0 && l.end_s == 0.0;
        let start = if whole { 0 } else { (l.start_s * STORE_FPS).round() as usize };
        let end = if whole { n } else { ((l.end_s * STORE_FPS).round() as usize).min(n) };
        if start >= end {
            warnings.push(format!(
                "'{}' spans {}..{} s, past the motion's {:.2} s: skipped",
                l.sentence,
                l.start_s,
                l.end_s,
                n as f64 / STORE_FPS
            ));
            continue;
        }
        match spans.iter_mut().find(|(s, _)| *s == (start, end)) {
            Some((_, texts)) => texts.push(l.sentence.clone()),
            None => spans.push(((start, end), vec![l.sentence.clone()])),
        }
    }
    let clips = spans
        .into_iter()
        .enumerate()
        .filter_map(|(i, ((s, e), texts))| {
            let variants = texts[1..].to_vec();
            pelvis_clip(frames, i + 1, s..e, &texts[0], variants)
        })
        .collect();
    (clips, warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_need_four_fields_and_a_span() {
        let f = Path::new("texts/x.txt");
        let ok = parse_texts(
            f,
            "a man walks.#a/DET man/NOUN walk/VERB#0.0#0.0\n\nhe waves#he/PRON#1.5#3\n",
        )
        .unwrap();
        assert_eq!(ok.len(), 2);
        assert_eq!((ok[1].start_s, ok[1].end_s), (1.5, 3.0));
        let e = parse_texts(f, "good#t#0#0\nbad line#tokens#0.0\n").unwrap_err().to_string();
        assert!(e.starts_with("texts/x.txt:2:") && e.contains("expected 4"), "{e}");
        let e = parse_texts(f, "s#t#2#1\n").unwrap_err().to_string();
        assert!(e.contains("texts/x.txt:1:"), "{e}");
    }
}
