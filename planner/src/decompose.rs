//! Task decomposition: an instruction ("watch TV on the sofa", "pick up the cup and sit on the
//! sofa", "before lying on the bed, put the phone on the nightstand") becomes ordered stages
//! of four kinds, locomotion, grasp, interaction and release, after the LINGO paper's task
//! planner:
//!
//! ```text
//! 1 walk to the sofa                locomotion
//! 2 sit down on the sofa            interaction
//! 3 pick up remote with left hand   grasp
//! 4 turn on TV with left hand       interaction
//! 5 watch TV                        interaction
//! ```
//!
//! The paper's example lists sitting down as locomotion; here it is an interaction with the
//! scene, as the catalogue (`sit_down`, a static-object interaction) and the store's clip
//! stages (`lingo_schemas::Stage`) have it, so that a clip and the stage that asked for it
//! agree. Putting an object down is a release, as in the store.
//!
//! The rules cut the text into clauses in the order they happen (commas, "and", "then",
//! "first ... then", "before" and "after", which reorder; see `decompose/parse.rs`), find
//! each clause's activity by the catalogue's verbs and their synonyms ("grab", "take a seat
//! on", "head over to", "place ... on"), its objects by category, synonym or instance id
//! among the scene's objects, and the hand it states ("with your left hand", "using the
//! right hand", "left-handed"). The stages then follow the actor's state from clause to
//! clause (see `decompose/build.rs`): a walk comes before a grasp or an interaction whose
//! target is out of reach, never twice to the same place; a seated actor stands up before it
//! walks; a held object is used with the hand that holds it. The goals come from the spec's
//! anchors: a stand anchor for a walk, the pelvis anchor for sitting or lying down, the hand
//! anchor for a grasp or a release, none for other interactions. A grasp uses the stated
//! hand, else a free one, the left first (as in the paper's example).

mod build;
mod parse;

use lingo_scene::scene::Scene;
use lingo_scene::spec::{Affordance, AnchorKind, InteractionSpec, Mobility, SceneObject};
use lingo_schemas::Hand;
use serde::{Deserialize, Serialize};

pub(crate) use parse::first_affordance;

/// The stage kinds: the paper's three (locomotion, grasp, interaction) and release, the
/// kinds of the store's clips (`lingo_schemas::Stage`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageCategory {
    /// Walking (to an object, or a move such as "turn left").
    Locomotion,
    /// Grabbing an object with a hand.
    Grasp,
    /// Acting on the scene or a held object: sitting or lying down, standing up, operating an
    /// appliance, using a held object.
    Interaction,
    /// Putting a held object down.
    Release,
}

/// One stage of a decomposed instruction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stage {
    /// The stage's instruction text.
    pub step: String,
    /// Position in the sequence, from 1.
    pub step_id: u32,
    /// Its category.
    pub category: StageCategory,
    /// The hand it uses, if one (both-hand stages have none).
    pub hand: Option<Hand>,
    /// Id of the scene object it concerns.
    pub object: Option<String>,
    /// Goal in the scene frame: stand anchor (walk, standing up), pelvis anchor (sit, lie),
    /// hand anchor (grasp, release), none (other interactions).
    pub goal: Option<[f64; 3]>,
    /// The affordance of the object it uses (`pick_up` for a grasp, `put_down` for a release,
    /// `sit`, `watch`, ...); none for walks and for standing up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affordance: Option<Affordance>,
}

/// Errors of the rule-based decomposer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecomposeError {
    /// No known activity verb in the text.
    #[error(
        "'{text}': no activity found (expected a verb such as walk to, pick up, put down, sit, \
         lie, watch, drink, read)"
    )]
    NotUnderstood {
        /// The instruction.
        text: String,
    },
    /// The text is empty, or only punctuation and words such as "please".
    #[error("'{text}': empty instruction, nothing to decompose")]
    Empty {
        /// The instruction.
        text: String,
    },
    /// One clause of an otherwise understood text names no activity and no object.
    #[error(
        "'{text}': '{clause}' names no activity (expected a verb such as walk to, pick up, \
         put down, sit, lie, watch, drink, read)"
    )]
    UnknownClause {
        /// The instruction.
        text: String,
        /// The clause's words.
        clause: String,
    },
    /// The text names an object for an activity the object does not afford.
    #[error("'{text}': {object} does not afford {affordance}")]
    NotAfforded {
        /// The instruction.
        text: String,
        /// Id of the object.
        object: String,
        /// The affordance asked for (`sit`, `pick_up`, ...).
        affordance: String,
    },
    /// A grasp finds no free hand (the stated one, or either, holds something).
    #[error("'{text}': no free hand ({hand}) to pick up {object}")]
    NoFreeHand {
        /// The instruction.
        text: String,
        /// Id of the object to pick up.
        object: String,
        /// `left`, `right` or `either`.
        hand: String,
    },
    /// The scene has no object for the activity.
    #[error("'{text}': scene '{scene}' has no {what}")]
    NoObject {
        /// The instruction.
        text: String,
        /// Scene id.
        scene: String,
        /// What was looked for.
        what: String,
    },
}

/// Words that name an object category, with the category they mean.
const SYNONYMS: &[(&str, &str)] = &[
    ("couch", "sofa"),
    ("settee", "sofa"),
    ("television", "tv"),
    ("telly", "tv"),
    ("cellphone", "phone"),
    ("smartphone", "phone"),
    ("mobile", "phone"),
    ("mug", "cup"),
    ("controller", "remote"),
    ("desk", "table"),
    ("armchair", "chair"),
];

/// Object nouns the decomposer knows besides the scene's own categories (to tell an unknown
/// object from a word that names none).
pub const KNOWN_OBJECTS: &[&str] = &[
    "sofa",
    "chair",
    "bed",
    "table",
    "tv",
    "remote",
    "cup",
    "phone",
    "nightstand",
    "lamp",
    "book",
    "laptop",
    "keyboard",
    "computer",
    "gamepad",
    "guitar",
    "piano",
    "drums",
    "pen",
    "notebook",
    "bottle",
    "glass",
    "apple",
    "bowl",
    "toothbrush",
    "ball",
    "racket",
    "bat",
    "flag",
    "headphones",
    "camera",
    "shower",
    "sink",
    "washbasin",
    "knob",
    "wheel",
    "door",
    "stool",
    "shelf",
    "magazine",
    "sandwich",
    "fan",
];

/// The words of a text, lower case, letters and digits only.
pub(crate) fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric() && c != '_')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

/// The category a word names, if any (synonyms resolved, a plural `s` dropped).
pub(crate) fn category_of_word(w: &str) -> Option<String> {
    let base = |w: &str| -> Option<String> {
        if let Some((_, c)) = SYNONYMS.iter().find(|(s, _)| *s == w) {
            return Some(c.to_string());
        }
        KNOWN_OBJECTS.contains(&w).then(|| w.to_string())
    };
    base(w).or_else(|| w.strip_suffix('s').and_then(base))
}

/// Scene objects the text names, in the order of the text.
pub(crate) fn named_objects<'a>(text: &str, spec: &'a InteractionSpec) -> Vec<&'a SceneObject> {
    let mut out: Vec<&SceneObject> = Vec::new();
    for w in words(text) {
        let cat = category_of_word(&w).unwrap_or(w.clone());
        for o in spec.objects.iter().filter(|o| o.category == cat || o.id == w) {
            if !out.iter().any(|p| p.id == o.id) {
                out.push(o);
            }
        }
    }
    out
}

/// The hand a text names ("left hand", "with the right", "left-handed"), if any.
pub(crate) fn named_hand(text: &str) -> Option<Hand> {
    parse::stated_hand(text)
}

/// The spec's name of an affordance (`pick_up`, `sit`).
fn affordance_name(aff: Affordance) -> String {
    serde_json::to_value(aff).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

/// The verb phrase of an interaction stage with an object name.
fn phrase(aff: Affordance, object: &str) -> String {
    match aff {
        Affordance::Drink => format!("drink from {object}"),
        Affordance::TalkOn => format!("talk on {object}"),
        Affordance::TakePhoto => format!("take a photo with {object}"),
        Affordance::Write => format!("write with {object}"),
        Affordance::Type => format!("type on {object}"),
        Affordance::ListenToMusic => format!("listen to music with {object}"),
        Affordance::BrushTeeth => format!("brush teeth with {object}"),
        Affordance::TurnOn => format!("turn on {object}"),
        Affordance::Shower => format!("take a shower in {object}"),
        Affordance::Wash => format!("wash hands at {object}"),
        Affordance::Watch => format!("watch {object}"),
        Affordance::Eat => format!("eat {object}"),
        Affordance::Read => format!("read {object}"),
        Affordance::Toss => format!("toss {object}"),
        Affordance::Swing => format!("swing {object}"),
        Affordance::Wave => format!("wave {object}"),
        Affordance::Play => format!("play {object}"),
        Affordance::Rotate => format!("rotate {object}"),
        Affordance::Punch => format!("punch {object}"),
        Affordance::Kick => format!("kick {object}"),
        Affordance::Sit => format!("sit down on the {object}"),
        Affordance::Lie => format!("lie down on the {object}"),
        Affordance::PickUp => format!("pick up {object}"),
        Affordance::PutDown => format!("put down {object}"),
    }
}

/// Whether an interaction needs both hands (the text then names none).
fn both_hands(aff: Affordance) -> bool {
    matches!(aff, Affordance::TakePhoto | Affordance::Type | Affordance::Play | Affordance::Wash)
}

fn offers(o: &SceneObject, aff: Affordance) -> bool {
    o.interactions.iter().any(|i| i.affordance == aff)
}

fn f64x3(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

fn hdist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The stand anchor of `o` nearest to `near` (any interaction's), if any.
fn stand_near(o: &SceneObject, near: [f32; 3]) -> Option<[f32; 3]> {
    o.interactions
        .iter()
        .flat_map(|i| &i.anchors)
        .filter(|a| a.kind == AnchorKind::Stand)
        .map(|a| a.position)
        .min_by(|a, b| hdist(*a, near).total_cmp(&hdist(*b, near)))
}

/// The static object a hand-held object rests on (smallest footprint under its centre).
fn support<'a>(spec: &'a InteractionSpec, o: &SceneObject) -> Option<&'a SceneObject> {
    let c = o.aabb.center();
    spec.objects
        .iter()
        .filter(|s| {
            s.mobility == Mobility::Static
                && s.aabb.min[0] <= c[0]
                && c[0] <= s.aabb.max[0]
                && s.aabb.min[2] <= c[2]
                && c[2] <= s.aabb.max[2]
                && s.aabb.min[1] < c[1]
        })
        .min_by(|a, b| {
            let area = |s: &&SceneObject| {
                (s.aabb.max[0] - s.aabb.min[0]) * (s.aabb.max[2] - s.aabb.min[2])
            };
            area(a).total_cmp(&area(b))
        })
}

/// The hand anchor of a hand-held object (its pick-up anchor, else its box centre).
fn hand_anchor(o: &SceneObject) -> [f32; 3] {
    o.anchors(Affordance::PickUp, AnchorKind::Hand)
        .next()
        .map(|a| a.position)
        .unwrap_or(o.aabb.center())
}

/// Rule-based decomposition of `text` in `scene`.
pub fn decompose(text: &str, scene: &Scene) -> Result<Vec<Stage>, DecomposeError> {
    decompose_spec(text, &scene.spec)
}

/// Rule-based decomposition over an interaction spec (what [`decompose`] uses): the stages
/// of every clause of `text`, in the order they happen, numbered from 1. Text with no
/// activity, an empty text, a clause that names none, an object the scene lacks or one that
/// does not afford what is asked are errors, never an empty or shortened list.
pub fn decompose_spec(text: &str, spec: &InteractionSpec) -> Result<Vec<Stage>, DecomposeError> {
    let clauses = parse::clauses(text, spec)?;
    let mut b = build::Builder::new(text, spec);
    for c in &clauses {
        b.clause(c)?;
    }
    let stages = b.finish();
    if stages.is_empty() {
        return Err(DecomposeError::Empty { text: text.into() });
    }
    Ok(stages)
}

/// The sittable object whose seats best face `device`: the smallest angle between a seat's
/// heading and the direction to the device, plus 10 degrees per metre from `near` (the
/// remote, when there is one).
fn facing_seat<'a>(
    spec: &'a InteractionSpec,
    device: &SceneObject,
    near: Option<[f32; 3]>,
) -> Option<&'a SceneObject> {
    let d = device.aabb.center();
    let score = |o: &SceneObject| -> f32 {
        o.anchors(Affordance::Sit, AnchorKind::Pelvis)
            .map(|a| {
                let to = (d[0] - a.position[0]).atan2(d[2] - a.position[2]).to_degrees();
                let off = ((to - a.heading_deg.unwrap_or(to)) + 540.0).rem_euclid(360.0) - 180.0;
                off.abs() + near.map(|n| 10.0 * hdist(n, a.position)).unwrap_or(0.0)
            })
            .fold(f32::INFINITY, f32::min)
    };
    spec.objects
        .iter()
        .filter(|o| o.mobility == Mobility::Static && offers(o, Affordance::Sit))
        .min_by(|a, b| score(a).total_cmp(&score(b)))
}
