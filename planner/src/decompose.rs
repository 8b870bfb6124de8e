//! Task decomposition: a complex instruction ("watch TV on the sofa", "drink from the cup on
//! the table") becomes ordered stages of three categories, locomotion, grasp and interaction,
//! in the shape of the LINGO paper's task-planner example:
//!
//! ```text
//! 1 walk to the sofa                locomotion
//! 2 sit down on the sofa            locomotion
//! 3 pick up remote with left hand   grasp
//! 4 turn on TV with left hand       interaction
//! 5 watch TV                        interaction
//! ```
//!
//! The rules find the activity by its verb, the objects by their categories (and a few
//! synonyms) among the scene's objects, and the goals from the spec's anchors: the stand
//! anchor for a walk, the pelvis anchor for sitting or lying down, the hand anchor for a
//! grasp, none for an interaction. The hand is the one the text names, else the left hand
//! (as in the paper's example).

use lingo_scene::scene::Scene;
use lingo_scene::spec::{Affordance, AnchorKind, InteractionSpec, Mobility, SceneObject};
use lingo_schemas::Hand;
use serde::{Deserialize, Serialize};

use crate::catalogue::display_name;
use crate::context::HAND_REACH_M;
use crate::state::hand_word;

/// The three stage categories of the paper's task planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageCategory {
    /// A change of the person's position (walking, sitting down, lying down).
    Locomotion,
    /// Grabbing or touching an object.
    Grasp,
    /// Operating an object or appliance.
    Interaction,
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
    /// Goal in the scene frame: stand anchor (walk), pelvis anchor (sit, lie), hand anchor
    /// (grasp), none (interaction).
    pub goal: Option<[f64; 3]>,
}

/// Errors of the rule-based decomposer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecomposeError {
    /// No known activity verb in the text.
    #[error("'{text}': no activity found (expected a verb such as watch, drink, sit, lie, read)")]
    NotUnderstood {
        /// The instruction.
        text: String,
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

/// The hand a text names ("left hand", "right hand"), if any.
pub(crate) fn named_hand(text: &str) -> Option<Hand> {
    let w = words(text);
    w.windows(2).find_map(|p| match (p[0].as_str(), p[1].as_str()) {
        ("left", "hand") => Some(Hand::Left),
        ("right", "hand") => Some(Hand::Right),
        _ => None,
    })
}

/// Activity verbs, first match wins (multi-word phrases first).
const VERBS: &[(&str, Affordance)] = &[
    ("turn on", Affordance::TurnOn),
    ("switch on", Affordance::TurnOn),
    ("pick up", Affordance::PickUp),
    ("put down", Affordance::PutDown),
    ("listen", Affordance::ListenToMusic),
    ("watch", Affordance::Watch),
    ("drink", Affordance::Drink),
    ("eat", Affordance::Eat),
    ("talk", Affordance::TalkOn),
    ("call", Affordance::TalkOn),
    ("photo", Affordance::TakePhoto),
    ("picture", Affordance::TakePhoto),
    ("read", Affordance::Read),
    ("write", Affordance::Write),
    ("type", Affordance::Type),
    ("text", Affordance::Type),
    ("brush", Affordance::BrushTeeth),
    ("toss", Affordance::Toss),
    ("throw", Affordance::Toss),
    ("swing", Affordance::Swing),
    ("wave", Affordance::Wave),
    ("play", Affordance::Play),
    ("wash", Affordance::Wash),
    ("shower", Affordance::Shower),
    ("rotate", Affordance::Rotate),
    ("punch", Affordance::Punch),
    ("kick", Affordance::Kick),
    ("lie", Affordance::Lie),
    ("sleep", Affordance::Lie),
    ("nap", Affordance::Lie),
    ("sit", Affordance::Sit),
    ("grab", Affordance::PickUp),
];

/// The activity of a text: the first verb of [`VERBS`] found as whole words.
pub(crate) fn activity(text: &str) -> Option<Affordance> {
    let w = words(text);
    let joined = format!(" {} ", w.join(" "));
    VERBS.iter().find(|(v, _)| joined.contains(&format!(" {v} "))).map(|(_, a)| *a)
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

/// Builds the stage list, numbering as it goes.
struct Stages(Vec<Stage>);

impl Stages {
    fn push(
        &mut self,
        step: String,
        category: StageCategory,
        hand: Option<Hand>,
        object: Option<&SceneObject>,
        goal: Option<[f32; 3]>,
    ) {
        let step_id = self.0.len() as u32 + 1;
        self.0.push(Stage {
            step,
            step_id,
            category,
            hand,
            object: object.map(|o| o.id.clone()),
            goal: goal.map(f64x3),
        });
    }

    /// Walk to a hand-held object (named by its support) and pick it up.
    fn fetch(&mut self, spec: &InteractionSpec, o: &SceneObject, hand: Hand) {
        let at = hand_anchor(o);
        let place = support(spec, o);
        let name = display_name(&place.unwrap_or(o).category);
        let stand = o
            .anchors(Affordance::PickUp, AnchorKind::Stand)
            .map(|a| a.position)
            .min_by(|a, b| hdist(*a, at).total_cmp(&hdist(*b, at)))
            .or_else(|| place.and_then(|p| stand_near(p, at)));
        self.push(
            format!("walk to the {name}"),
            StageCategory::Locomotion,
            None,
            place.or(Some(o)),
            stand,
        );
        self.grasp(o, hand);
    }

    fn grasp(&mut self, o: &SceneObject, hand: Hand) {
        let text = format!("pick up {} with {} hand", display_name(&o.category), hand_word(hand));
        self.push(text, StageCategory::Grasp, Some(hand), Some(o), Some(hand_anchor(o)));
    }

    /// Walk to a seat (the pelvis anchor nearest to `near`) and sit or lie down on it.
    fn settle(&mut self, o: &SceneObject, aff: Affordance, near: Option<[f32; 3]>) {
        let mut seats: Vec<[f32; 3]> =
            o.anchors(aff, AnchorKind::Pelvis).map(|a| a.position).collect();
        if let Some(n) = near {
            seats.sort_by(|a, b| hdist(*a, n).total_cmp(&hdist(*b, n)));
        }
        let seat = seats.first().copied();
        let stand = seat.and_then(|s| stand_near(o, s));
        let name = display_name(&o.category);
        self.push(format!("walk to the {name}"), StageCategory::Locomotion, None, Some(o), stand);
        self.push(phrase(aff, &name), StageCategory::Locomotion, None, Some(o), seat);
    }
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

/// Rule-based decomposition over an interaction spec (what [`decompose`] uses).
pub fn decompose_spec(text: &str, spec: &InteractionSpec) -> Result<Vec<Stage>, DecomposeError> {
    let aff = activity(text).ok_or_else(|| DecomposeError::NotUnderstood { text: text.into() })?;
    let named = named_objects(text, spec);
    let hand = named_hand(text).unwrap_or(Hand::Left);
    let missing = |what: String| DecomposeError::NoObject {
        text: text.into(),
        scene: spec.scene.clone(),
        what,
    };
    // The object for an affordance: a named one first, else the first in the scene.
    let pick = |aff: Affordance, mobility: Option<Mobility>| -> Option<&SceneObject> {
        let ok = |o: &&SceneObject| offers(o, aff) && mobility.is_none_or(|m| o.mobility == m);
        named.iter().copied().find(ok).or_else(|| spec.objects.iter().find(ok))
    };
    let mut st = Stages(Vec::new());
    let wants_standing = words(text).iter().any(|w| w == "stand" || w == "standing");
    match aff {
        Affordance::Watch => {
            let device = pick(Affordance::Watch, None)
                .ok_or_else(|| missing("object to watch (a 'watch' affordance)".into()))?;
            let remote = spec.objects.iter().find(|o| {
                o.mobility == Mobility::HandHeld
                    && offers(o, Affordance::TurnOn)
                    && o.category == "remote"
            });
            let dname = display_name(&device.category);
            let named_seat = named
                .iter()
                .copied()
                .find(|o| o.mobility == Mobility::Static && offers(o, Affordance::Sit));
            let seat = named_seat
                .or_else(|| facing_seat(spec, device, remote.map(hand_anchor)))
                .filter(|_| !wants_standing);
            match seat {
                Some(seat) => {
                    let near = remote.map(hand_anchor);
                    let seat_pos = near.and_then(|n| {
                        seat.anchors(Affordance::Sit, AnchorKind::Pelvis)
                            .map(|a| a.position)
                            .min_by(|a, b| hdist(*a, n).total_cmp(&hdist(*b, n)))
                    });
                    let reachable = matches!((near, seat_pos), (Some(n), Some(s)) if hdist(n, s) <= HAND_REACH_M);
                    if let (Some(r), false) = (remote, reachable) {
                        st.fetch(spec, r, hand);
                    }
                    st.settle(seat, Affordance::Sit, near);
                    if let (Some(r), true) = (remote, reachable) {
                        st.grasp(r, hand);
                    }
                }
                None => {
                    if let Some(r) = remote {
                        st.fetch(spec, r, hand);
                    }
                    let stand = device
                        .anchors(Affordance::Watch, AnchorKind::Stand)
                        .next()
                        .map(|a| a.position);
                    st.push(
                        format!("walk to the front of the {dname}"),
                        StageCategory::Locomotion,
                        None,
                        Some(device),
                        stand,
                    );
                }
            }
            if remote.is_some() {
                st.push(
                    format!("turn on {dname} with {} hand", hand_word(hand)),
                    StageCategory::Interaction,
                    Some(hand),
                    Some(device),
                    None,
                );
            }
            st.push(
                phrase(Affordance::Watch, &dname),
                StageCategory::Interaction,
                None,
                Some(device),
                None,
            );
        }
        Affordance::Sit | Affordance::Lie => {
            let o = pick(aff, Some(Mobility::Static)).ok_or_else(|| {
                missing(format!(
                    "object to {}",
                    if aff == Affordance::Sit { "sit on" } else { "lie on" }
                ))
            })?;
            st.settle(o, aff, None);
        }
        Affordance::TurnOn => {
            // A named device turned on by a remote, or a hand-held object turned on itself.
            let device = named.iter().copied().find(|o| o.mobility == Mobility::Static);
            let tool = pick(Affordance::TurnOn, Some(Mobility::HandHeld)).ok_or_else(|| {
                missing("hand-held object to turn on (a 'turn_on' affordance)".into())
            })?;
            st.fetch(spec, tool, hand);
            let target = device.unwrap_or(tool);
            let t = phrase(Affordance::TurnOn, &display_name(&target.category));
            st.push(
                format!("{t} with {} hand", hand_word(hand)),
                StageCategory::Interaction,
                Some(hand),
                Some(target),
                None,
            );
        }
        Affordance::PickUp | Affordance::PutDown => {
            let o = pick(Affordance::PickUp, Some(Mobility::HandHeld))
                .ok_or_else(|| missing("hand-held object to pick up".into()))?;
            st.fetch(spec, o, hand);
            if aff == Affordance::PutDown {
                let onto = named
                    .iter()
                    .copied()
                    .find(|s| s.mobility == Mobility::Static && offers(s, Affordance::PutDown))
                    .or_else(|| {
                        spec.offering(Affordance::PutDown).find(|s| s.mobility == Mobility::Static)
                    })
                    .ok_or_else(|| missing("surface to put things down on".into()))?;
                let spot =
                    onto.anchors(Affordance::PutDown, AnchorKind::Hand).next().map(|a| a.position);
                let sname = display_name(&onto.category);
                st.push(
                    format!("walk to the {sname}"),
                    StageCategory::Locomotion,
                    None,
                    Some(onto),
                    spot.and_then(|p| stand_near(onto, p)),
                );
                st.push(
                    format!(
                        "put down {} on the {sname} with {} hand",
                        display_name(&o.category),
                        hand_word(hand)
                    ),
                    StageCategory::Grasp,
                    Some(hand),
                    Some(o),
                    spot,
                );
            }
        }
        Affordance::Drink
        | Affordance::Eat
        | Affordance::TalkOn
        | Affordance::TakePhoto
        | Affordance::Read
        | Affordance::Write
        | Affordance::ListenToMusic
        | Affordance::BrushTeeth
        | Affordance::Toss
        | Affordance::Swing
        | Affordance::Wave => {
            let o = pick(aff, Some(Mobility::HandHeld))
                .ok_or_else(|| missing(format!("hand-held object for {aff:?}")))?;
            st.fetch(spec, o, hand);
            let p = phrase(aff, &display_name(&o.category));
            if both_hands(aff) {
                st.push(
                    format!("{p} with both hands"),
                    StageCategory::Interaction,
                    None,
                    Some(o),
                    None,
                );
            } else {
                st.push(
                    format!("{p} with {} hand", hand_word(hand)),
                    StageCategory::Interaction,
                    Some(hand),
                    Some(o),
                    None,
                );
            }
        }
        Affordance::Play | Affordance::Type => {
            // Hand-held (game pad, phone) or static (piano, keyboard), whichever the scene has.
            if let Some(o) = pick(aff, Some(Mobility::HandHeld)) {
                st.fetch(spec, o, hand);
                let p = phrase(aff, &display_name(&o.category));
                st.push(
                    format!("{p} with both hands"),
                    StageCategory::Interaction,
                    None,
                    Some(o),
                    None,
                );
            } else {
                let o = pick(aff, Some(Mobility::Static))
                    .ok_or_else(|| missing(format!("object for {aff:?}")))?;
                static_interaction(&mut st, o, aff, hand);
            }
        }
        Affordance::Wash
        | Affordance::Shower
        | Affordance::Rotate
        | Affordance::Punch
        | Affordance::Kick => {
            let o = pick(aff, Some(Mobility::Static))
                .ok_or_else(|| missing(format!("object for {aff:?}")))?;
            static_interaction(&mut st, o, aff, hand);
        }
    }
    Ok(st.0)
}

fn static_interaction(st: &mut Stages, o: &SceneObject, aff: Affordance, hand: Hand) {
    let name = display_name(&o.category);
    let stand = stand_near(o, o.aabb.center());
    st.push(format!("walk to the {name}"), StageCategory::Locomotion, None, Some(o), stand);
    let p = phrase(aff, &name);
    match aff {
        Affordance::Rotate | Affordance::Punch => st.push(
            format!("{p} with {} hand", hand_word(hand)),
            StageCategory::Interaction,
            Some(hand),
            Some(o),
            None,
        ),
        _ => st.push(p, StageCategory::Interaction, None, Some(o), None),
    }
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
