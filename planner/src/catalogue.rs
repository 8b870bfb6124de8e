//! The catalogue of LINGO's motion types (the paper's table "Motion types of LINGO").
//!
//! The table has 46 rows in 8 groups. "pick up" and "put down" are listed both under
//! hand-held interaction and under their own group; they are one entry each here, in the
//! `grasp` group. "play" appears twice with different objects (game pad and guitar in the
//! hand; drums and piano in the scene) and so is two entries, `play_hand_held` and
//! `play_static`; likewise "type on" (a hand-held phone or laptop) and "type" (a keyboard in
//! the scene). That leaves 44 distinct entries, [`CATALOGUE`] (the paper's text says 40; its
//! table lists 44 distinct motion/object pairs, and all of them are kept).
//!
//! Each entry states the postures it may start in and the posture it leaves, the hands it
//! needs, the scene affordance (and object mobility) it needs, a typical duration range and
//! its text templates. The templates use `{object}`, `{hand}` and `{support}` placeholders.

use lingo_scene::spec::{Affordance, Mobility};
use serde::Serialize;

/// The groups of the paper's table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionCategory {
    /// Move from one place to another by taking steps.
    Locomotion,
    /// Change the orientation of the body.
    Turning,
    /// Change to a standing position.
    StandingUp,
    /// Interact with hand-held objects.
    HandHeldInteraction,
    /// Pick up and put down hand-held objects.
    Grasp,
    /// Keep a posture.
    Stationary,
    /// Motions in place (bend, kneel, squat, crawl).
    InPlace,
    /// Interact with static scene objects.
    StaticObjectInteraction,
}

/// Body posture of the actor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Posture {
    /// On the feet, upright.
    Standing,
    /// Seated on a sittable object.
    Sitting,
    /// Lying on a bed or sofa.
    Lying,
    /// On the knees.
    Kneeling,
    /// Squatting.
    Squatting,
    /// Bent forward at the hips.
    Bending,
}

/// The hands a motion needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HandNeed {
    /// No hand (walking, sitting, keeping a posture).
    None,
    /// One hand, left or right (the instruction names it).
    One,
    /// Both hands.
    Both,
}

/// Where a motion happens and what it acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// Walk in a direction relative to the heading, degrees (0 forward, 90 left), or to an
    /// object's stand anchor.
    Walk {
        /// Direction of the steps relative to the heading, degrees counter-clockwise seen from
        /// above (0 forward, +45 front left, -45 front right, 180 back).
        direction_deg: i32,
    },
    /// Turn in place by this many degrees (positive: left).
    Turn {
        /// Turn angle, degrees.
        degrees: i32,
    },
    /// A short crawl forward on the floor.
    Crawl,
    /// Nothing outside the body.
    Body,
    /// Pick up a hand-held object that offers `pick_up`, within reach.
    PickUp,
    /// Put a held object down on a `put_down` surface or its home spot, within reach.
    PutDown,
    /// Use a held object that offers this affordance.
    Held(Affordance),
    /// Use a static object that offers this affordance, from its anchors.
    Static(Affordance),
}

/// One motion type of the catalogue.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionType {
    /// Stable id, used as `Instruction::motion_type` (e.g. `walk_forward`, `play_static`).
    pub id: &'static str,
    /// The name in the paper's table.
    pub name: &'static str,
    /// Its group in the table.
    pub category: MotionCategory,
    /// Postures it may start in.
    pub from: &'static [Posture],
    /// Posture after it, `None` when unchanged.
    pub to: Option<Posture>,
    /// The hands it needs: free hands for grasp and static interactions; for hand-held
    /// interactions `One` means the object in one hand, `Both` also the other hand free.
    pub hands: HandNeed,
    /// What it acts on.
    pub target: Target,
    /// Mobility of the object it needs, if any.
    pub mobility: Option<Mobility>,
    /// Typical object categories (for text matching and documentation; the scene's
    /// affordances decide what is valid).
    pub categories: &'static [&'static str],
    /// Typical duration range, seconds (the paper: 1–12 s, mostly 2–6 s).
    pub duration_s: (f32, f32),
    /// Text templates; the first is the default.
    pub templates: &'static [&'static str],
}

use HandNeed as H;
use MotionCategory as C;
use Posture as P;

const STAND: &[Posture] = &[P::Standing];
const UPRIGHT_OR_SEATED: &[Posture] = &[P::Standing, P::Sitting];

/// One catalogue row: one argument per column of the table.
#[allow(clippy::too_many_arguments)]
const fn mt(
    id: &'static str,
    name: &'static str,
    category: MotionCategory,
    from: &'static [Posture],
    to: Option<Posture>,
    hands: HandNeed,
    target: Target,
    duration_s: (f32, f32),
    templates: &'static [&'static str],
) -> MotionType {
    let mobility = match target {
        Target::PickUp | Target::PutDown | Target::Held(_) => Some(Mobility::HandHeld),
        Target::Static(_) => Some(Mobility::Static),
        _ => None,
    };
    MotionType {
        id,
        name,
        category,
        from,
        to,
        hands,
        target,
        mobility,
        categories: &[],
        duration_s,
        templates,
    }
}

const fn with_categories(mut m: MotionType, categories: &'static [&'static str]) -> MotionType {
    m.categories = categories;
    m
}

const fn held(
    id: &'static str,
    name: &'static str,
    aff: Affordance,
    hands: HandNeed,
    categories: &'static [&'static str],
    templates: &'static [&'static str],
) -> MotionType {
    with_categories(
        mt(
            id,
            name,
            C::HandHeldInteraction,
            UPRIGHT_OR_SEATED,
            None,
            hands,
            Target::Held(aff),
            (2.0, 8.0),
            templates,
        ),
        categories,
    )
}

const fn stat(
    id: &'static str,
    name: &'static str,
    aff: Affordance,
    hands: HandNeed,
    categories: &'static [&'static str],
    templates: &'static [&'static str],
) -> MotionType {
    with_categories(
        mt(
            id,
            name,
            C::StaticObjectInteraction,
            STAND,
            None,
            hands,
            Target::Static(aff),
            (2.0, 8.0),
            templates,
        ),
        categories,
    )
}

/// Every motion type of the paper's table, in table order (duplicates merged, see the module
/// documentation).
pub const CATALOGUE: &[MotionType] = &[
    // Locomotion.
    mt(
        "walk_forward",
        "walk forward",
        C::Locomotion,
        STAND,
        None,
        H::None,
        Target::Walk { direction_deg: 0 },
        (1.5, 6.0),
        &["walk forward", "walk to the {object}"],
    ),
    mt(
        "walk_back",
        "walk back",
        C::Locomotion,
        STAND,
        None,
        H::None,
        Target::Walk { direction_deg: 180 },
        (1.5, 4.0),
        &["walk back", "walk back to the {object}"],
    ),
    mt(
        "walk_front_left",
        "walk front left",
        C::Locomotion,
        STAND,
        None,
        H::None,
        Target::Walk { direction_deg: 45 },
        (1.5, 6.0),
        &["walk to the front left", "walk to the left, to the {object}"],
    ),
    mt(
        "walk_front_right",
        "walk front right",
        C::Locomotion,
        STAND,
        None,
        H::None,
        Target::Walk { direction_deg: -45 },
        (1.5, 6.0),
        &["walk to the front right", "walk to the right, to the {object}"],
    ),
    // Turning.
    mt(
        "turn_left",
        "turn left",
        C::Turning,
        STAND,
        None,
        H::None,
        Target::Turn { degrees: 90 },
        (1.0, 3.0),
        &["turn left"],
    ),
    mt(
        "turn_right",
        "turn right",
        C::Turning,
        STAND,
        None,
        H::None,
        Target::Turn { degrees: -90 },
        (1.0, 3.0),
        &["turn right"],
    ),
    // Standing up.
    mt(
        "stand_up",
        "stand up",
        C::StandingUp,
        &[P::Sitting, P::Kneeling, P::Squatting],
        Some(P::Standing),
        H::None,
        Target::Body,
        (1.5, 5.0),
        &["stand up", "stand up from the {object}"],
    ),
    mt(
        "get_up",
        "get up",
        C::StandingUp,
        &[P::Lying],
        Some(P::Standing),
        H::None,
        Target::Body,
        (2.0, 6.0),
        &["get up from the {object}"],
    ),
    // Hand-held interaction (pick up and put down are in the grasp group below).
    held(
        "take_photo",
        "take photo",
        Affordance::TakePhoto,
        H::Both,
        &["phone", "camera"],
        &["take a photo with the {object}"],
    ),
    held(
        "turn_on",
        "turn on",
        Affordance::TurnOn,
        H::One,
        &["remote", "phone", "lamp"],
        &["turn on the {object} with the {hand} hand"],
    ),
    held(
        "write",
        "write",
        Affordance::Write,
        H::One,
        &["pen", "notebook"],
        &["write with the {object} in the {hand} hand"],
    ),
    held(
        "type_on",
        "type on",
        Affordance::Type,
        H::Both,
        &["phone", "laptop"],
        &["type on the {object}"],
    ),
    held(
        "read",
        "read",
        Affordance::Read,
        H::One,
        &["book", "phone", "magazine"],
        &["read the {object} in the {hand} hand"],
    ),
    held(
        "play_hand_held",
        "play (game, guitar)",
        Affordance::Play,
        H::Both,
        &["gamepad", "guitar"],
        &["play the {object}"],
    ),
    held(
        "drink",
        "drink",
        Affordance::Drink,
        H::One,
        &["cup", "bottle", "glass", "mug"],
        &["drink from the {object} with the {hand} hand"],
    ),
    held(
        "eat",
        "eat",
        Affordance::Eat,
        H::One,
        &["apple", "bowl", "sandwich"],
        &["eat the {object} in the {hand} hand"],
    ),
    held(
        "talk_on",
        "talk on",
        Affordance::TalkOn,
        H::One,
        &["phone"],
        &["talk on the {object} in the {hand} hand"],
    ),
    held(
        "listen_to_music",
        "listen to music",
        Affordance::ListenToMusic,
        H::One,
        &["headphones", "phone"],
        &["listen to music with the {object}"],
    ),
    held(
        "brush_teeth",
        "brush teeth",
        Affordance::BrushTeeth,
        H::One,
        &["toothbrush"],
        &["brush your teeth with the {object} in the {hand} hand"],
    ),
    held(
        "toss",
        "toss",
        Affordance::Toss,
        H::One,
        &["ball", "apple"],
        &["toss the {object} with the {hand} hand"],
    ),
    held(
        "swing",
        "swing",
        Affordance::Swing,
        H::One,
        &["racket", "bat", "club"],
        &["swing the {object} with the {hand} hand"],
    ),
    held(
        "wave",
        "wave",
        Affordance::Wave,
        H::One,
        &["flag", "fan"],
        &["wave the {object} with the {hand} hand"],
    ),
    // Pick up and put down.
    with_categories(
        mt(
            "pick_up",
            "pick up",
            C::Grasp,
            UPRIGHT_OR_SEATED,
            None,
            H::One,
            Target::PickUp,
            (1.5, 4.0),
            &["pick up the {object} with the {hand} hand"],
        ),
        &["cup", "phone", "remote", "book"],
    ),
    with_categories(
        mt(
            "put_down",
            "put down",
            C::Grasp,
            UPRIGHT_OR_SEATED,
            None,
            H::One,
            Target::PutDown,
            (1.5, 4.0),
            &["put down the {object} on the {support} with the {hand} hand"],
        ),
        &["table", "nightstand", "shelf"],
    ),
    // Stationary.
    mt(
        "stand_still",
        "stand still",
        C::Stationary,
        STAND,
        None,
        H::None,
        Target::Body,
        (2.0, 6.0),
        &["stand still"],
    ),
    mt(
        "maintain_lie",
        "maintain lie",
        C::Stationary,
        &[P::Lying],
        None,
        H::None,
        Target::Body,
        (3.0, 12.0),
        &["keep lying on the {object}"],
    ),
    mt(
        "maintain_sit",
        "maintain sit",
        C::Stationary,
        &[P::Sitting],
        None,
        H::None,
        Target::Body,
        (2.0, 8.0),
        &["keep sitting on the {object}"],
    ),
    mt(
        "maintain_bend",
        "maintain bend",
        C::Stationary,
        &[P::Bending],
        None,
        H::None,
        Target::Body,
        (2.0, 5.0),
        &["stay bent forward"],
    ),
    mt(
        "maintain_kneel",
        "maintain kneel",
        C::Stationary,
        &[P::Kneeling],
        None,
        H::None,
        Target::Body,
        (2.0, 6.0),
        &["stay kneeling"],
    ),
    mt(
        "maintain_squat",
        "maintain squat",
        C::Stationary,
        &[P::Squatting],
        None,
        H::None,
        Target::Body,
        (2.0, 5.0),
        &["stay squatting"],
    ),
    // In place.
    mt(
        "bend_forward",
        "bend forward",
        C::InPlace,
        STAND,
        Some(P::Bending),
        H::None,
        Target::Body,
        (1.5, 4.0),
        &["bend forward"],
    ),
    mt(
        "straighten_up",
        "straighten up",
        C::InPlace,
        &[P::Bending],
        Some(P::Standing),
        H::None,
        Target::Body,
        (1.0, 3.0),
        &["straighten up"],
    ),
    mt(
        "kneel_down",
        "kneel down",
        C::InPlace,
        STAND,
        Some(P::Kneeling),
        H::None,
        Target::Body,
        (1.5, 4.0),
        &["kneel down"],
    ),
    mt(
        "squat_down",
        "squat down",
        C::InPlace,
        STAND,
        Some(P::Squatting),
        H::None,
        Target::Body,
        (1.5, 4.0),
        &["squat down"],
    ),
    mt(
        "crawl",
        "crawl",
        C::InPlace,
        &[P::Kneeling],
        None,
        H::Both,
        Target::Crawl,
        (2.0, 8.0),
        &["crawl forward"],
    ),
    // Static-object interaction.
    with_categories(
        mt(
            "sit_down",
            "sit down",
            C::StaticObjectInteraction,
            STAND,
            Some(P::Sitting),
            H::None,
            Target::Static(Affordance::Sit),
            (1.5, 6.0),
            &["sit down on the {object}"],
        ),
        &["sofa", "chair", "bed", "stool"],
    ),
    with_categories(
        mt(
            "lie_down",
            "lie down",
            C::StaticObjectInteraction,
            STAND,
            Some(P::Lying),
            H::None,
            Target::Static(Affordance::Lie),
            (2.0, 8.0),
            &["lie down on the {object}"],
        ),
        &["bed", "sofa"],
    ),
    stat(
        "punch",
        "punch",
        Affordance::Punch,
        H::One,
        &["punching_bag"],
        &["punch the {object} with the {hand} hand"],
    ),
    stat(
        "kick",
        "kick",
        Affordance::Kick,
        H::None,
        &["punching_bag", "ball"],
        &["kick the {object}"],
    ),
    stat(
        "wash",
        "wash",
        Affordance::Wash,
        H::Both,
        &["washbasin", "sink"],
        &["wash your hands at the {object}"],
    ),
    stat(
        "take_shower",
        "take shower",
        Affordance::Shower,
        H::None,
        &["shower"],
        &["take a shower in the {object}"],
    ),
    stat(
        "rotate",
        "rotate",
        Affordance::Rotate,
        H::One,
        &["knob", "wheel", "valve"],
        &["rotate the {object} with the {hand} hand"],
    ),
    stat(
        "play_static",
        "play (drums, piano)",
        Affordance::Play,
        H::Both,
        &["piano", "drums"],
        &["play the {object}"],
    ),
    stat(
        "type",
        "type",
        Affordance::Type,
        H::Both,
        &["keyboard", "computer"],
        &["type on the {object}"],
    ),
];

/// The catalogue entry with this id.
pub fn motion(id: &str) -> Option<&'static MotionType> {
    CATALOGUE.iter().find(|m| m.id == id)
}

/// Index of the entry with this id in [`CATALOGUE`].
pub fn index_of(id: &str) -> Option<usize> {
    CATALOGUE.iter().position(|m| m.id == id)
}

/// How an object category reads in text: underscores become spaces, `tv` becomes `TV`.
pub fn display_name(category: &str) -> String {
    if category.eq_ignore_ascii_case("tv") { "TV".to_string() } else { category.replace('_', " ") }
}

/// Fills a template's `{object}`, `{hand}` and `{support}` placeholders.
pub fn fill(template: &str, object: &str, hand: &str, support: &str) -> String {
    template.replace("{object}", object).replace("{hand}", hand).replace("{support}", support)
}
