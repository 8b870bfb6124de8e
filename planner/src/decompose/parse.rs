//! From instruction text to ordered clauses, each with one activity, the objects it names,
//! the hand it states and a few modifiers.
//!
//! The text is cut into sentences at `.`, `;`, `!` and `?`, sentences into segments at
//! commas. A segment that opens with "after", "once" or "when" happens first when it opens
//! the sentence ("after you pick up the cup, sit down"), else before the segment it follows
//! ("sit down, after you pick up the cup"); one that opens the sentence with "before" happens
//! after the rest of it; one that opens with "but first" or "before that" happens before what
//! precedes it. Inside a segment, "A after B" is B then A, and "A before B" is A then B. What
//! is left is cut at "and", "then", "next", "finally", "after that" (and the like), and at
//! every further activity verb ("go sit on the sofa", "pick up the cup to drink"). Hand
//! phrases and object names are found first, so that "using" in "using your right hand" or
//! "stand" in "tv stand" is no verb.

use lingo_scene::spec::{Affordance, InteractionSpec, SceneObject};
use lingo_schemas::Hand;

use super::{DecomposeError, category_of_word};

/// What a clause asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Act {
    /// Walk to the object the clause names (without one, a bare "go").
    Walk,
    /// "stand": stand up, or with an object ("stand by the table"), walk to it.
    Stand,
    /// Stand up or get up from a seat or bed.
    StandUp,
    /// A move without an object; the text is the stage's ("walk forward", "turn left").
    Move(&'static str),
    /// Act on an object: `PickUp` grasps, `PutDown` releases, `Sit` and `Lie` settle, the
    /// rest are interactions.
    Do(Affordance),
}

/// The hand (or hands) a clause states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum HandSpec {
    /// One hand.
    One(Hand),
    /// Both hands.
    Both,
}

/// An object named in a clause: every scene object it may mean (one for an instance id, each
/// instance for a category), or none when the scene lacks what the word names.
#[derive(Debug, Clone)]
pub(crate) struct Mention<'a> {
    /// The category or id as written (synonyms resolved).
    pub name: String,
    /// Scene objects it may mean, in spec order.
    pub objects: Vec<&'a SceneObject>,
}

/// One clause of an instruction.
#[derive(Debug, Clone)]
pub(crate) struct Clause<'a> {
    /// Its words, for error messages.
    pub text: String,
    /// Its activity.
    pub act: Act,
    /// Objects it names, in text order.
    pub mentions: Vec<Mention<'a>>,
    /// The hand it states.
    pub hand: Option<HandSpec>,
    /// Whether it refers back ("it", "them", "there").
    pub pronoun: bool,
    /// Whether it says to stay standing ("watch TV standing").
    pub standing: bool,
}

/// Activity phrases in base form (inflections are stemmed to these), longest match wins.
/// "turn" and "switch" are read by [`turn_at`].
const PHRASES: &[(&str, Act)] = &[
    ("walk", Act::Walk),
    ("go", Act::Walk),
    ("head", Act::Walk),
    ("move", Act::Walk),
    ("approach", Act::Walk),
    ("come", Act::Walk),
    ("step", Act::Walk),
    ("run", Act::Walk),
    ("reach", Act::Walk),
    ("navigate", Act::Walk),
    ("proceed", Act::Walk),
    ("get to", Act::Walk),
    ("stand", Act::Stand),
    ("stand up", Act::StandUp),
    ("get up", Act::StandUp),
    ("rise", Act::StandUp),
    ("pick up", Act::Do(Affordance::PickUp)),
    ("pick", Act::Do(Affordance::PickUp)),
    ("grab", Act::Do(Affordance::PickUp)),
    ("take", Act::Do(Affordance::PickUp)),
    ("lift", Act::Do(Affordance::PickUp)),
    ("hold", Act::Do(Affordance::PickUp)),
    ("grasp", Act::Do(Affordance::PickUp)),
    ("fetch", Act::Do(Affordance::PickUp)),
    ("get", Act::Do(Affordance::PickUp)),
    ("use", Act::Do(Affordance::PickUp)),
    ("collect", Act::Do(Affordance::PickUp)),
    ("put down", Act::Do(Affordance::PutDown)),
    ("put", Act::Do(Affordance::PutDown)),
    ("place", Act::Do(Affordance::PutDown)),
    ("set down", Act::Do(Affordance::PutDown)),
    ("set", Act::Do(Affordance::PutDown)),
    ("drop", Act::Do(Affordance::PutDown)),
    ("release", Act::Do(Affordance::PutDown)),
    ("lay", Act::Do(Affordance::PutDown)),
    ("sit down", Act::Do(Affordance::Sit)),
    ("sit", Act::Do(Affordance::Sit)),
    ("seat", Act::Do(Affordance::Sit)),
    ("take a seat", Act::Do(Affordance::Sit)),
    ("have a seat", Act::Do(Affordance::Sit)),
    ("lie down", Act::Do(Affordance::Lie)),
    ("lie", Act::Do(Affordance::Lie)),
    ("lay down", Act::Do(Affordance::Lie)),
    ("lay on", Act::Do(Affordance::Lie)),
    ("recline", Act::Do(Affordance::Lie)),
    ("sleep", Act::Do(Affordance::Lie)),
    ("nap", Act::Do(Affordance::Lie)),
    ("take a nap", Act::Do(Affordance::Lie)),
    ("watch", Act::Do(Affordance::Watch)),
    ("look at", Act::Do(Affordance::Watch)),
    ("drink", Act::Do(Affordance::Drink)),
    ("sip", Act::Do(Affordance::Drink)),
    ("eat", Act::Do(Affordance::Eat)),
    ("talk", Act::Do(Affordance::TalkOn)),
    ("call", Act::Do(Affordance::TalkOn)),
    ("take a photo", Act::Do(Affordance::TakePhoto)),
    ("take a picture", Act::Do(Affordance::TakePhoto)),
    ("take a photograph", Act::Do(Affordance::TakePhoto)),
    ("take a selfie", Act::Do(Affordance::TakePhoto)),
    ("photograph", Act::Do(Affordance::TakePhoto)),
    ("read", Act::Do(Affordance::Read)),
    ("write", Act::Do(Affordance::Write)),
    ("type", Act::Do(Affordance::Type)),
    ("text", Act::Do(Affordance::Type)),
    ("listen", Act::Do(Affordance::ListenToMusic)),
    ("brush", Act::Do(Affordance::BrushTeeth)),
    ("toss", Act::Do(Affordance::Toss)),
    ("throw", Act::Do(Affordance::Toss)),
    ("swing", Act::Do(Affordance::Swing)),
    ("wave", Act::Do(Affordance::Wave)),
    ("play", Act::Do(Affordance::Play)),
    ("wash", Act::Do(Affordance::Wash)),
    ("shower", Act::Do(Affordance::Shower)),
    ("take a shower", Act::Do(Affordance::Shower)),
    ("rotate", Act::Do(Affordance::Rotate)),
    ("twist", Act::Do(Affordance::Rotate)),
    ("punch", Act::Do(Affordance::Punch)),
    ("kick", Act::Do(Affordance::Kick)),
];

/// Irregular forms of the phrases' verbs.
const IRREGULAR: &[(&str, &str)] = &[
    ("sat", "sit"),
    ("took", "take"),
    ("went", "go"),
    ("held", "hold"),
    ("got", "get"),
    ("ran", "run"),
    ("stood", "stand"),
    ("came", "come"),
    ("drank", "drink"),
    ("ate", "eat"),
    ("threw", "throw"),
    ("wrote", "write"),
    ("rose", "rise"),
    ("slept", "sleep"),
];

/// Two-word object names, with the category they mean.
const TWO_WORD_OBJECTS: &[(&str, &str)] = &[
    ("remote control", "remote"),
    ("tv remote", "remote"),
    ("cell phone", "phone"),
    ("mobile phone", "phone"),
    ("coffee table", "table"),
    ("dining table", "table"),
    ("bedside table", "nightstand"),
    ("night stand", "nightstand"),
    ("bedside cabinet", "nightstand"),
    ("arm chair", "chair"),
    ("tv stand", "tv_stand"),
];

/// Words that say nothing of their own: a clause of only these is dropped, one with other
/// unknown words and no activity is an error.
const FILLERS: &[&str] = &[
    "a",
    "an",
    "the",
    "please",
    "now",
    "first",
    "then",
    "next",
    "finally",
    "also",
    "just",
    "ok",
    "okay",
    "you",
    "yourself",
    "i",
    "we",
    "me",
    "us",
    "let",
    "lets",
    "s",
    "can",
    "could",
    "would",
    "will",
    "should",
    "want",
    "need",
    "to",
    "from",
    "on",
    "onto",
    "in",
    "into",
    "at",
    "of",
    "over",
    "up",
    "down",
    "back",
    "again",
    "towards",
    "toward",
    "near",
    "by",
    "with",
    "and",
    "so",
    "slowly",
    "quickly",
    "carefully",
    "gently",
    "some",
    "ahead",
    "person",
    "someone",
    "he",
    "she",
    "they",
    "his",
    "her",
    "their",
    "your",
    "my",
    "is",
    "are",
    "be",
    "while",
    "around",
    "after",
    "before",
    "that",
    "afterwards",
    "do",
    "for",
    "one",
    "its",
    "both",
    "once",
    "when",
    "but",
    "then",
    "there",
    "here",
    "it",
    "them",
    "this",
    "way",
];

/// Words that refer back to an earlier object or place.
const PRONOUNS: &[&str] = &["it", "them", "there", "that", "this"];

/// A word of the text, or a separator.
#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Word(String),
    /// A comma (segments of a sentence).
    Comma,
    /// `.`, `;`, `!` or `?` (sentences).
    Stop,
}

/// Lower-case words and separators (hyphens, apostrophes and other marks split words).
fn tokenize(text: &str) -> Vec<Tok> {
    let mut out = Vec::new();
    let mut word = String::new();
    for c in text.chars() {
        if c.is_alphanumeric() || c == '_' {
            word.extend(c.to_lowercase());
            continue;
        }
        if !word.is_empty() {
            out.push(Tok::Word(std::mem::take(&mut word)));
        }
        match c {
            ',' => out.push(Tok::Comma),
            '.' | ';' | '!' | '?' => out.push(Tok::Stop),
            _ => {}
        }
    }
    if !word.is_empty() {
        out.push(Tok::Word(word));
    }
    out
}

/// A word marked by what it is.
#[derive(Debug, Clone)]
enum Item<'a> {
    /// An object name (one or two words).
    Object(Mention<'a>),
    /// A hand phrase.
    Hand(HandSpec),
    /// An activity phrase; `first` is its first word as written.
    Verb { act: Act, first: String },
    /// Any other word.
    Word(String),
}

fn is_word(item: &Item, w: &str) -> bool {
    matches!(item, Item::Word(x) if x == w)
}

/// Whether `w` is the first word of an activity phrase.
fn is_head(w: &str) -> bool {
    w == "turn" || w == "switch" || PHRASES.iter().any(|(p, _)| p.split(' ').next() == Some(w))
}

/// The base form of an inflected verb ("sitting" → "sit", "picks" → "pick", "lying" →
/// "lie"); other words as they are.
fn stem(w: &str) -> String {
    if let Some((_, base)) = IRREGULAR.iter().find(|(f, _)| *f == w) {
        return base.to_string();
    }
    let undouble = |s: &str| -> String {
        let mut c = s.chars().rev();
        match (c.next(), c.next()) {
            (Some(x), Some(y)) if x == y => s.chars().take(s.chars().count() - 1).collect(),
            _ => s.to_string(),
        }
    };
    let mut cand: Vec<String> = vec![w.to_string()];
    if let Some(s) = w.strip_suffix("ing") {
        cand.extend([s.to_string(), format!("{s}e"), undouble(s)]);
        if let Some(t) = s.strip_suffix('y') {
            cand.push(format!("{t}ie"));
        }
    }
    if let Some(s) = w.strip_suffix("ed") {
        cand.extend([s.to_string(), format!("{s}e"), undouble(s)]);
    }
    if let Some(s) = w.strip_suffix("es") {
        cand.push(s.to_string());
    }
    if let Some(s) = w.strip_suffix('s') {
        cand.push(s.to_string());
    }
    cand.into_iter().find(|c| is_head(c)).unwrap_or_else(|| w.to_string())
}

/// The hand phrase at `i` and its length: "left hand", "right-handed", "with the left",
/// "using your right hand", "both hands".
fn hand_at(w: &[String], i: usize) -> Option<(HandSpec, usize)> {
    let side = |s: &str| match s {
        "left" => Some(HandSpec::One(Hand::Left)),
        "right" => Some(HandSpec::One(Hand::Right)),
        "both" | "two" => Some(HandSpec::Both),
        _ => None,
    };
    let is_hand =
        |k: usize| w.get(k).is_some_and(|x| matches!(x.as_str(), "hand" | "hands" | "handed"));
    let prep = matches!(w[i].as_str(), "with" | "using" | "in" | "by");
    let det = |k: usize| {
        w.get(k)
            .is_some_and(|x| matches!(x.as_str(), "the" | "your" | "my" | "his" | "her" | "their"))
    };
    let mut k = i + usize::from(prep);
    if prep && det(k) {
        k += 1;
    }
    let h = w.get(k).and_then(|s| side(s))?;
    if is_hand(k + 1) {
        return Some((h, k + 2 - i));
    }
    (prep && (h != HandSpec::Both || k > i)).then_some((h, k + 1 - i))
}

/// The objects a word (or two joined by `_`) names: an instance id, a category of the scene,
/// or a known category the scene lacks.
fn object_named<'a>(name: &str, spec: &'a InteractionSpec) -> Option<Mention<'a>> {
    let by_id: Vec<&SceneObject> =
        spec.objects.iter().filter(|o| o.id.eq_ignore_ascii_case(name)).collect();
    if !by_id.is_empty() {
        return Some(Mention { name: name.to_string(), objects: by_id });
    }
    let cat = TWO_WORD_OBJECTS
        .iter()
        .find(|(n, _)| n.replace(' ', "_") == name)
        .map(|(_, c)| c.to_string())
        .or_else(|| category_of_word(name))
        .or_else(|| spec.objects.iter().any(|o| o.category == name).then(|| name.to_string()))?;
    let objects = spec.objects.iter().filter(|o| o.category == cat).collect();
    Some(Mention { name: cat, objects })
}

/// The object name at `i` and its length (two-word names first).
fn object_at<'a>(
    w: &[String],
    i: usize,
    spec: &'a InteractionSpec,
) -> Option<(Mention<'a>, usize)> {
    if let Some(next) = w.get(i + 1)
        && let Some(m) = object_named(&format!("{}_{next}", w[i]), spec)
    {
        return Some((m, 2));
    }
    object_named(&w[i], spec).map(|m| (m, 1))
}

/// "turn"/"switch" at `i`: turn on (also "turn the TV on"), turn left or right, or rotate.
fn turn_at(s: &[String], i: usize) -> Option<(Act, usize)> {
    match s.get(i + 1).map(String::as_str) {
        Some("on") => return Some((Act::Do(Affordance::TurnOn), 2)),
        Some("left") => return Some((Act::Move("turn left"), 2)),
        Some("right") => return Some((Act::Move("turn right"), 2)),
        Some("off") => return None,
        _ => {}
    }
    if s[i + 1..].iter().any(|w| w == "on") {
        Some((Act::Do(Affordance::TurnOn), 1))
    } else {
        (s[i] == "turn").then_some((Act::Do(Affordance::Rotate), 1))
    }
}

/// The activity phrase at `i` of the stemmed words and its length (the longest).
fn verb_at(s: &[String], i: usize) -> Option<(Act, usize)> {
    if s[i] == "turn" || s[i] == "switch" {
        return turn_at(s, i);
    }
    PHRASES
        .iter()
        .filter_map(|(p, act)| {
            let parts: Vec<&str> = p.split(' ').collect();
            let fits = parts.iter().enumerate().all(|(k, x)| s.get(i + k).is_some_and(|y| y == x));
            fits.then_some((*act, parts.len()))
        })
        .max_by_key(|(_, n)| *n)
}

/// Marks the words of a segment: hand phrases, then object names, then activity phrases.
fn mark<'a>(words: &[String], spec: &'a InteractionSpec) -> Vec<Item<'a>> {
    let stems: Vec<String> = words.iter().map(|w| stem(w)).collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < words.len() {
        let (item, n) = if let Some((h, n)) = hand_at(words, i) {
            (Item::Hand(h), n)
        } else if let Some((m, n)) = object_at(words, i, spec) {
            (Item::Object(m), n)
        } else if let Some((act, n)) = verb_at(&stems, i) {
            (Item::Verb { act, first: words[i].clone() }, n)
        } else {
            (Item::Word(words[i].clone()), 1)
        };
        out.push(item);
        i += n;
    }
    out
}

/// How a segment's first words tie it to the rest of its sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Lead {
    /// "after ...", "once ...", "when ...": it happens first.
    After,
    /// "before ...": it happens after the rest.
    Before,
    /// "but first ...", "before that ...": it happens before what precedes it.
    Earlier,
}

/// The lead of a segment and how many words it takes.
fn lead(seg: &[Item]) -> Option<(Lead, usize)> {
    let w = |k: usize, x: &str| seg.get(k).is_some_and(|i| is_word(i, x));
    if (w(0, "but") && w(1, "first")) || (w(0, "before") && w(1, "that")) {
        return Some((Lead::Earlier, 2));
    }
    if w(0, "but") && w(1, "before") && w(2, "that") {
        return Some((Lead::Earlier, 3));
    }
    if w(1, "that") {
        return None;
    }
    if w(0, "after") || w(0, "once") || w(0, "when") {
        Some((Lead::After, 1))
    } else if w(0, "before") {
        Some((Lead::Before, 1))
    } else {
        None
    }
}

/// Orders the comma segments of one sentence.
fn order_segments<'a>(segs: &[Vec<Item<'a>>]) -> Vec<Vec<Item<'a>>> {
    let mut out: Vec<Vec<Item>> = Vec::new();
    // Where the runs of the previous segment begin in `out`.
    let mut prev = 0;
    for (j, seg) in segs.iter().enumerate() {
        let start = out.len();
        match lead(seg) {
            Some((Lead::Earlier, n)) if j > 0 => {
                let mut later = segs[j..].to_vec();
                later[0].drain(..n);
                return [order_segments(&later), out].concat();
            }
            Some((Lead::Before, n)) if j == 0 && segs.len() > 1 => {
                return [order_segments(&segs[1..]), order_segment(&seg[n..])].concat();
            }
            Some((lead @ (Lead::After | Lead::Before), n)) if segs.len() == 1 => {
                return lone_lead(lead, &seg[n..]);
            }
            Some((Lead::After, n)) if j > 0 => {
                // "A, after B": B, then A.
                let runs = order_segment(&seg[n..]);
                out.splice(prev..prev, runs);
                continue;
            }
            Some((_, n)) => out.extend(order_segment(&seg[n..])),
            None => out.extend(order_segment(seg)),
        }
        prev = start;
    }
    out
}

/// A sentence of one segment that opens with "after" or "before" ("after picking up the cup
/// sit down"): the subordinate part ends where its second activity begins.
fn lone_lead<'a>(lead: Lead, body: &[Item<'a>]) -> Vec<Vec<Item<'a>>> {
    let cut = verb_positions(body).get(1).copied().unwrap_or(body.len());
    let (sub, main) = body.split_at(cut);
    let (a, b) = if lead == Lead::After { (sub, main) } else { (main, sub) };
    [order_segment(a), order_segment(b)].concat()
}

fn verb_positions(items: &[Item]) -> Vec<usize> {
    items
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i, Item::Verb { .. }))
        .map(|(k, _)| k)
        .collect()
}

/// Orders one segment around an inner "after" or "before" ("A after B": B, A).
fn order_segment<'a>(seg: &[Item<'a>]) -> Vec<Vec<Item<'a>>> {
    let inner = (1..seg.len()).find(|&k| {
        (is_word(&seg[k], "after") || is_word(&seg[k], "before"))
            && !seg.get(k + 1).is_some_and(|i| is_word(i, "that"))
    });
    match inner {
        Some(k) => {
            let (left, right) = (&seg[..k], &seg[k + 1..]);
            if is_word(&seg[k], "after") {
                [order_segment(right), order_segment(left)].concat()
            } else {
                [order_segment(left), order_segment(right)].concat()
            }
        }
        None if seg.is_empty() => Vec::new(),
        None => vec![seg.to_vec()],
    }
}

/// Cuts an ordered run at sequence words and before every activity after the first (a
/// "standing" after an activity modifies it instead).
fn cut_run<'a>(run: Vec<Item<'a>>) -> Vec<Vec<Item<'a>>> {
    const SEQ: &[&str] = &["and", "then", "next", "finally", "afterwards", "thereafter", "later"];
    let mut out: Vec<Vec<Item>> = Vec::new();
    let mut cur: Vec<Item> = Vec::new();
    let mut k = 0;
    while k < run.len() {
        let item = &run[k];
        let next_is = |x: &str| run.get(k + 1).is_some_and(|i| is_word(i, x));
        let cut = match item {
            Item::Word(w) if SEQ.contains(&w.as_str()) => 1,
            Item::Word(w)
                if (w == "after" && next_is("that")) || (w == "followed" && next_is("by")) =>
            {
                2
            }
            _ => 0,
        };
        k += cut.max(1);
        if cut > 0 {
            out.push(std::mem::take(&mut cur));
            continue;
        }
        match item {
            Item::Verb { act: Act::Stand, first } if first == "standing" && has_verb(&cur) => {
                cur.push(Item::Word(first.clone()));
            }
            Item::Verb { .. } if has_verb(&cur) => {
                out.push(std::mem::take(&mut cur));
                cur.push(item.clone());
            }
            _ => cur.push(item.clone()),
        }
    }
    out.push(cur);
    out.retain(|c| !c.is_empty());
    out
}

fn has_verb(items: &[Item]) -> bool {
    items.iter().any(|i| matches!(i, Item::Verb { .. }))
}

/// A clause before the elisions are resolved: its activity may be missing.
struct Draft<'a> {
    clause: Clause<'a>,
    act: Option<Act>,
    /// Words that are no filler, no object, no hand and no activity.
    unknown: bool,
}

fn draft<'a>(items: &[Item<'a>]) -> Draft<'a> {
    let mut text = Vec::new();
    let mut clause = Clause {
        text: String::new(),
        act: Act::Walk,
        mentions: Vec::new(),
        hand: None,
        pronoun: false,
        standing: false,
    };
    let (mut act, mut unknown) = (None, false);
    for item in items {
        match item {
            Item::Object(m) => {
                text.push(m.name.clone());
                clause.mentions.push(m.clone());
            }
            Item::Hand(h) => clause.hand = Some(*h),
            Item::Verb { act: a, first } => {
                text.push(first.clone());
                act = act.or(Some(*a));
            }
            Item::Word(w) => {
                text.push(w.clone());
                clause.pronoun |= PRONOUNS.contains(&w.as_str());
                clause.standing |= w == "standing";
                unknown |= !FILLERS.contains(&w.as_str())
                    && !matches!(
                        w.as_str(),
                        "standing" | "forward" | "forwards" | "backward" | "backwards"
                    );
            }
        }
    }
    clause.text = text.join(" ");
    Draft { clause, act, unknown }
}

/// The clauses of `text`, in the order they happen, with every elision resolved: a clause
/// without a verb takes the previous one's ("the cup and the phone"), one with only a hand
/// lends it to the next, a bare "go" before another clause is dropped.
pub(crate) fn clauses<'a>(
    text: &str,
    spec: &'a InteractionSpec,
) -> Result<Vec<Clause<'a>>, DecomposeError> {
    let toks = tokenize(text);
    let mut runs = Vec::new();
    for sentence in toks.split(|t| *t == Tok::Stop) {
        let segs: Vec<Vec<Item>> = sentence
            .split(|t| *t == Tok::Comma)
            .map(|seg| {
                let w: Vec<String> = seg
                    .iter()
                    .filter_map(|t| if let Tok::Word(w) = t { Some(w.clone()) } else { None })
                    .collect();
                mark(&w, spec)
            })
            .filter(|s| !s.is_empty())
            .collect();
        runs.extend(order_segments(&segs));
    }
    let drafts: Vec<Draft> = runs.into_iter().flat_map(cut_run).map(|c| draft(&c)).collect();
    resolve(text, drafts)
}

/// Resolves elisions and drops filler clauses (see [`clauses`]).
fn resolve<'a>(text: &str, drafts: Vec<Draft<'a>>) -> Result<Vec<Clause<'a>>, DecomposeError> {
    let says_something = |d: &Draft| d.act.is_some() || d.unknown || !d.clause.mentions.is_empty();
    if !drafts.iter().any(says_something) {
        return Err(DecomposeError::Empty { text: text.into() });
    }
    if drafts.iter().all(|d| d.act.is_none()) {
        return Err(DecomposeError::NotUnderstood { text: text.into() });
    }
    let mut out: Vec<Clause> = Vec::new();
    let mut pending_hand = None;
    let mut prev_act = None;
    for d in drafts {
        let Draft { mut clause, act, unknown } = d;
        let act = match act {
            Some(a) => a,
            None if !clause.mentions.is_empty() => match prev_act {
                Some(a) => a,
                None => return Err(unknown_clause(text, &clause)),
            },
            None if unknown => return Err(unknown_clause(text, &clause)),
            None => {
                // Only a hand ("using your right hand, ..."), or only fillers.
                pending_hand = clause.hand.or(pending_hand);
                continue;
            }
        };
        clause.hand = clause.hand.or(pending_hand.take());
        clause.act = act;
        prev_act = Some(act);
        out.push(clause);
    }
    if let (Some(h), Some(last)) = (pending_hand, out.last_mut()) {
        last.hand = last.hand.or(Some(h));
    }
    Ok(settle_bare_walks(out))
}

fn unknown_clause(text: &str, c: &Clause) -> DecomposeError {
    DecomposeError::UnknownClause { text: text.into(), clause: c.text.clone() }
}

/// "stand" with an object walks to it, without one stands up; a walk without an object is
/// dropped before other clauses ("go and sit"), else it walks forward (or back).
fn settle_bare_walks(mut out: Vec<Clause>) -> Vec<Clause> {
    let n = out.len();
    for c in &mut out {
        if c.act == Act::Stand {
            c.act = if c.mentions.is_empty() { Act::StandUp } else { Act::Walk };
        }
        if c.act == Act::Walk && c.mentions.is_empty() && !c.pronoun {
            let w: Vec<&str> = c.text.split(' ').collect();
            let back = w.iter().any(|x| matches!(*x, "back" | "backward" | "backwards"));
            let forward = w.iter().any(|x| matches!(*x, "forward" | "forwards" | "ahead"));
            if back {
                c.act = Act::Move("walk back");
            } else if forward || n == 1 {
                c.act = Act::Move("walk forward");
            }
        }
    }
    out.retain(|c| !(c.act == Act::Walk && c.mentions.is_empty() && !c.pronoun));
    out
}

/// The affordance of the first activity in `text` (for steps of a chat reply).
pub(crate) fn first_affordance(text: &str, spec: &InteractionSpec) -> Option<Affordance> {
    let w: Vec<String> = tokenize(text)
        .into_iter()
        .filter_map(|t| if let Tok::Word(w) = t { Some(w) } else { None })
        .collect();
    mark(&w, spec).into_iter().find_map(|i| match i {
        Item::Verb { act: Act::Do(a), .. } => Some(a),
        _ => None,
    })
}

/// The hand the words of `text` state, if exactly one.
pub(crate) fn stated_hand(text: &str) -> Option<Hand> {
    let w: Vec<String> = tokenize(text)
        .into_iter()
        .filter_map(|t| if let Tok::Word(w) = t { Some(w) } else { None })
        .collect();
    (0..w.len()).find_map(|i| match hand_at(&w, i) {
        Some((HandSpec::One(h), _)) => Some(h),
        _ => None,
    })
}
