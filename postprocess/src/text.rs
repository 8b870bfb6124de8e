//! Text augmentation: the raw instruction is kept, and paraphrases are added, by default from a
//! deterministic rule-based paraphraser (verb-phrase synonyms and polite framings, the same
//! output for the same text on every run); optionally from an OpenAI-compatible chat endpoint
//! (as the paper's GPT-4 step), whose answers are validated and cached on disk.
//!
//! A variant is valid when it is one line of 2–160 printable characters, differs from the
//! original, and keeps the original's direction words (left/right/clockwise…) and the content
//! words that name things (the object), so that mirroring and goals stay true for it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use lingo_planner::chat::ChatConfig;
use serde::Serialize;
use sha2::{Digest, Sha256};

/// Verb phrases and their synonyms, matched at the start of the instruction.
const PHRASES: &[(&str, &[&str])] = &[
    ("walk to", &["go to", "head to", "make your way to", "walk over to"]),
    ("walk towards", &["go towards", "head towards", "move towards"]),
    ("walk forward", &["go forward", "move forward", "step forward"]),
    ("walk back", &["go back", "step back", "move backwards"]),
    ("sit down on", &["take a seat on", "have a seat on", "sit on"]),
    ("sit on", &["take a seat on", "have a seat on", "sit down on"]),
    ("lie down on", &["lie on", "lay yourself down on", "stretch out on"]),
    ("lie on", &["lie down on", "stretch out on"]),
    ("stand up", &["get up", "rise to your feet", "get to your feet"]),
    ("get up", &["stand up", "get to your feet"]),
    ("pick up", &["grab", "take", "lift"]),
    ("put down", &["set down", "place", "lay down"]),
    ("turn left", &["rotate to the left", "turn to the left"]),
    ("turn right", &["rotate to the right", "turn to the right"]),
    ("squat down", &["squat", "crouch down"]),
    ("bend forward", &["lean forward", "bend over"]),
    ("kneel down", &["kneel", "get down on your knees"]),
    ("stand still", &["stay still", "keep standing still"]),
    ("drink from", &["take a sip from", "sip from"]),
    ("talk on", &["make a call on", "speak on"]),
    ("type on", &["do some typing on", "tap on"]),
    ("watch", &["look at", "keep watching"]),
    ("wave", &["wave your hand", "give a wave"]),
];

/// Polite framings around the instruction; `{}` is the (lower-cased) instruction.
const FRAMES: &[&str] =
    &["please {}", "now {}", "{}, please", "go ahead and {}", "I'd like you to {}"];

/// Words that must survive paraphrasing.
const DIRECTION_WORDS: &[&str] = &[
    "left",
    "right",
    "clockwise",
    "counterclockwise",
    "leftward",
    "rightward",
    "leftwards",
    "rightwards",
];

/// Words that carry no content (ignored when checking that objects are kept).
const FUNCTION_WORDS: &[&str] = &[
    "the", "a", "an", "to", "on", "in", "at", "of", "with", "and", "then", "your", "you", "up",
    "down", "from", "over", "into", "onto", "towards", "toward", "for", "it", "by", "while",
    "back", "forward", "please", "now",
];

fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric() && c != '\'')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

/// Whether `candidate` is an acceptable paraphrase of `original` (see the module docs).
pub fn valid_variant(original: &str, candidate: &str) -> bool {
    let c = candidate.trim();
    if c.len() < 2 || c.len() > 160 || c.contains(['\n', '\r']) || c.chars().any(char::is_control) {
        return false;
    }
    if c.eq_ignore_ascii_case(original.trim()) {
        return false;
    }
    let (ow, cw) = (words(original), words(c));
    let count = |ws: &[String], w: &str| ws.iter().filter(|x| *x == w).count();
    if DIRECTION_WORDS.iter().any(|d| count(&ow, d) != count(&cw, d)) {
        return false;
    }
    // content words after the verb phrase (objects) must be kept
    let verbs: Vec<String> = PHRASES.iter().flat_map(|(p, _)| words(p)).collect();
    ow.iter()
        .filter(|w| !FUNCTION_WORDS.contains(&w.as_str()) && !verbs.contains(w))
        .all(|w| cw.contains(w))
}

fn stable_hash(parts: &[&str]) -> u64 {
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p.as_bytes());
    }
    let d = h.finalize();
    u64::from_le_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]])
}

/// Up to `n` deterministic paraphrases of `text` (rule-based), each valid.
pub fn paraphrase_rules(text: &str, n: usize) -> Vec<String> {
    let t = text.trim();
    let lower = t.to_lowercase();
    let mut bodies: Vec<String> = vec![lower.clone()];
    for (phrase, alts) in PHRASES {
        if let Some(rest) = lower.strip_prefix(phrase)
            && (rest.is_empty() || rest.starts_with([' ', ',']))
        {
            bodies.extend(alts.iter().map(|a| format!("{a}{rest}")));
            break;
        }
    }
    // (framed, text): plain synonyms first, so that the first variants differ in wording
    let mut candidates: Vec<(bool, String)> = Vec::new();
    for b in &bodies {
        if b != &lower {
            candidates.push((false, b.clone()));
        }
        for f in FRAMES {
            candidates.push((true, f.replace("{}", b)));
        }
    }
    // capitalise like the original
    let cap = t.chars().next().is_some_and(char::is_uppercase);
    let mut out: Vec<(bool, u64, String)> = Vec::new();
    for (framed, c) in candidates {
        let c = if cap {
            let mut ch = c.chars();
            ch.next().map(|f| f.to_uppercase().chain(ch).collect()).unwrap_or_default()
        } else {
            c
        };
        if valid_variant(t, &c) && !out.iter().any(|(_, _, o)| *o == c) {
            out.push((framed, stable_hash(&[t, &c]), c));
        }
    }
    // a stable but text-dependent order within each group
    out.sort_by_key(|(framed, h, _)| (*framed, *h));
    out.into_iter().take(n).map(|(_, _, c)| c).collect()
}

/// Settings of text augmentation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextConfig {
    /// Variants per instruction.
    pub variants: usize,
    /// The chat endpoint, if paraphrases should come from a language model.
    #[serde(skip)]
    pub chat: Option<ChatConfig>,
    /// Model name (part of the settings hash, so that switching models redoes takes).
    pub chat_model: Option<String>,
}

impl Default for TextConfig {
    fn default() -> Self {
        TextConfig { variants: 4, chat: None, chat_model: None }
    }
}

/// Why the endpoint's paraphrases were not used.
#[derive(Debug, thiserror::Error)]
pub enum ParaphraseError {
    /// The request failed.
    #[error("paraphrase request to {url} failed: {what}")]
    Http {
        /// Address.
        url: String,
        /// What failed.
        what: String,
    },
    /// The reply was not a JSON array of strings or had no valid variant.
    #[error("paraphrase reply rejected: {what}")]
    Reply {
        /// What was wrong.
        what: String,
    },
}

/// The prompt sent to the endpoint.
pub fn prompt(text: &str, n: usize) -> String {
    format!(
        "Rewrite this instruction for a motion-capture actor in {n} different ways. Keep its \
         meaning, every object it names and every direction word (left, right, clockwise) \
         exactly. Answer with a JSON array of {n} strings and nothing else.\n\nInstruction: {text}"
    )
}

/// Checks an endpoint reply: a JSON array of strings (optionally in one code fence); the valid
/// ones are kept; none valid is an error.
pub fn validate_reply(text: &str, content: &str, n: usize) -> Result<Vec<String>, ParaphraseError> {
    let mut s = content.trim();
    if let Some(rest) = s.strip_prefix("```") {
        let rest = rest.strip_prefix("json").unwrap_or(rest);
        s = rest.trim_end().strip_suffix("```").unwrap_or(rest).trim();
    }
    let v: Vec<serde_json::Value> = serde_json::from_str(s)
        .map_err(|e| ParaphraseError::Reply { what: format!("not a JSON array: {e}") })?;
    let mut out: Vec<String> = Vec::new();
    for (k, item) in v.iter().enumerate() {
        let Some(c) = item.as_str() else {
            return Err(ParaphraseError::Reply { what: format!("item {k} is not a string") });
        };
        let c = c.trim().to_string();
        if valid_variant(text, &c) && !out.contains(&c) {
            out.push(c);
        }
    }
    if out.is_empty() {
        return Err(ParaphraseError::Reply {
            what: "no item keeps the objects and directions".into(),
        });
    }
    out.truncate(n);
    Ok(out)
}

fn request(cfg: &ChatConfig, text: &str, n: usize) -> Result<Vec<String>, ParaphraseError> {
    let content = lingo_planner::chat::complete(cfg, &prompt(text, n)).map_err(|e| match e {
        lingo_planner::chat::ChatError::Http { url, what } => ParaphraseError::Http { url, what },
        other => ParaphraseError::Reply { what: other.to_string() },
    })?;
    validate_reply(text, &content, n)
}

/// Paraphrases instructions with the configured source, caching endpoint answers in a JSON
/// file (`key → variants`, key = SHA-256 of model, count and text). Thread-safe.
#[derive(Debug)]
pub struct Paraphraser {
    cfg: TextConfig,
    cache_path: Option<PathBuf>,
    cache: Mutex<BTreeMap<String, Vec<String>>>,
}

impl Paraphraser {
    /// A paraphraser; `cache_path` is read if it exists (a damaged cache is ignored).
    pub fn new(cfg: TextConfig, cache_path: Option<&Path>) -> Paraphraser {
        let cache = cache_path
            .and_then(|p| std::fs::read_to_string(p).ok())
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or_default();
        Paraphraser { cfg, cache_path: cache_path.map(Path::to_path_buf), cache: Mutex::new(cache) }
    }

    /// Variants of `text`, and a warning when the endpoint failed and rules were used.
    pub fn variants(&self, text: &str) -> (Vec<String>, Option<String>) {
        let n = self.cfg.variants;
        if n == 0 || text.trim().is_empty() {
            return (vec![], None);
        }
        let Some(chat) = &self.cfg.chat else { return (paraphrase_rules(text, n), None) };
        let key = hex::encode(Sha256::digest(format!("{}\n{n}\n{text}", chat.model)));
        if let Some(hit) = self.cache.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
            return (hit.clone(), None);
        }
        match request(chat, text, n) {
            Ok(v) => {
                let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
                cache.insert(key, v.clone());
                if let Some(p) = &self.cache_path
                    && let Ok(json) = serde_json::to_string_pretty(&*cache)
                {
                    let tmp = p.with_extension("json.tmp");
                    if std::fs::write(&tmp, json).is_ok() {
                        let _ = std::fs::rename(&tmp, p);
                    }
                }
                (v, None)
            }
            Err(e) => {
                (paraphrase_rules(text, n), Some(format!("{e}; rule-based paraphrases used")))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_are_deterministic_valid_and_keep_objects_and_directions() {
        for t in [
            "walk to the cup",
            "Sit down on the sofa",
            "turn left",
            "pick up the phone with your right hand",
        ] {
            let a = paraphrase_rules(t, 4);
            assert_eq!(a, paraphrase_rules(t, 4));
            assert!(!a.is_empty(), "{t}");
            for v in &a {
                assert!(valid_variant(t, v), "{t} -> {v}");
                assert_ne!(v, t);
            }
        }
        let v = paraphrase_rules("pick up the phone with your right hand", 4);
        assert!(v.iter().all(|x| x.contains("phone") && x.contains("right")), "{v:?}");
    }

    #[test]
    fn validation_rejects_lost_objects_directions_and_junk() {
        assert!(!valid_variant("walk to the cup", "walk to the mug"));
        assert!(!valid_variant("turn left", "turn right"));
        assert!(!valid_variant("walk to the cup", "walk to the cup"));
        assert!(!valid_variant("walk to the cup", "go to\nthe cup"));
        assert!(valid_variant("walk to the cup", "head over to the cup"));
        assert!(
            validate_reply("walk to the cup", "```json\n[\"go to the cup\", \"run\"]\n```", 4)
                .is_ok_and(|v| v == ["go to the cup"])
        );
        assert!(validate_reply("walk to the cup", "[1, 2]", 4).is_err());
        assert!(validate_reply("walk to the cup", "sure! go to the cup", 4).is_err());
    }
}
