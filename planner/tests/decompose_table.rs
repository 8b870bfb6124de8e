//! The rule-based task decomposition, table-driven: each instruction with the stage list it
//! must give (kind, target object, hand) in the built-in living room, and in a copy of it with
//! a second cup on the nightstand (to tell instances of one category apart).
//!
//! The living room: `table_0` holds `cup_0` and `phone_0`, `sofa_0` holds `remote_0` (within
//! reach of its first seat) and faces `tv_0`; `bed_0` (lie, sit), `chair_0` (sit, next to the
//! table, within reach of the phone but not the cup) and `nightstand_0` (a surface). A stage is
//! written `kind object [hand]`, kinds `loc`, `grasp`, `int` (interaction) and `rel` (release),
//! `-` for no object; an expected error is `ERR:` and a part of its message.
#![allow(clippy::unwrap_used)]

use std::sync::OnceLock;

use lingo_planner::decompose::{Stage, decompose, decompose_spec};
use lingo_scene::builtin;
use lingo_scene::spec::{AnchorKind, InteractionSpec};

/// The three reproductions of the issue, which the rules of before got wrong.
const REPRODUCTIONS: &[(&str, &str)] = &[
    // The sitting was lost.
    (
        "pick up the cup and sit on the sofa",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0",
    ),
    // The grab was lost.
    (
        "grab the remote, then lie on the bed",
        "loc sofa_0 | grasp remote_0 left | loc bed_0 | int bed_0",
    ),
    // Sitting down is a scene interaction, not locomotion.
    ("sit down on the sofa", "loc sofa_0 | int sofa_0"),
];

/// Single activities, with the catalogue's verbs and their synonyms.
const SINGLES: &[(&str, &str)] = &[
    ("walk to the table", "loc table_0"),
    ("go to the bed", "loc bed_0"),
    ("head over to the sofa", "loc sofa_0"),
    ("move to the chair", "loc chair_0"),
    ("approach the TV", "loc tv_0"),
    ("pick up the cup", "loc table_0 | grasp cup_0 left"),
    ("grab the phone", "loc table_0 | grasp phone_0 left"),
    ("take the remote", "loc sofa_0 | grasp remote_0 left"),
    ("lift the cup with your right hand", "loc table_0 | grasp cup_0 right"),
    ("hold the phone in the right hand", "loc table_0 | grasp phone_0 right"),
    ("pick the remote up using the right hand", "loc sofa_0 | grasp remote_0 right"),
    ("grab the cup left-handed", "loc table_0 | grasp cup_0 left"),
    ("grab the cup right-handed", "loc table_0 | grasp cup_0 right"),
    ("using your right hand, pick up the phone", "loc table_0 | grasp phone_0 right"),
    ("sit on the chair", "loc chair_0 | int chair_0"),
    ("take a seat on the couch", "loc sofa_0 | int sofa_0"),
    ("have a seat on the bed", "loc bed_0 | int bed_0"),
    ("lie down on the bed", "loc bed_0 | int bed_0"),
    ("drink from the cup", "loc table_0 | grasp cup_0 left | int cup_0 left"),
    (
        "talk on the phone with the right hand",
        "loc table_0 | grasp phone_0 right | int phone_0 right",
    ),
    ("take a photo with the phone", "loc table_0 | grasp phone_0 left | int phone_0"),
    ("turn on the TV with the right hand", "loc sofa_0 | grasp remote_0 right | int tv_0 right"),
    (
        "put the cup on the nightstand",
        "loc table_0 | grasp cup_0 left | loc nightstand_0 | rel cup_0 left",
    ),
    // Already at the table after fetching the phone: no second walk.
    ("place the phone on the table", "loc table_0 | grasp phone_0 left | rel phone_0 left"),
    ("watch TV", "loc sofa_0 | int sofa_0 | grasp remote_0 left | int tv_0 left | int tv_0"),
    ("watch TV standing", "loc sofa_0 | grasp remote_0 left | loc tv_0 | int tv_0 left | int tv_0"),
    ("stand in front of the TV", "loc tv_0"),
    // No seat named: the catalogue's first category for sitting.
    ("sit down", "loc sofa_0 | int sofa_0"),
    ("walk forward", "loc -"),
    ("turn left", "loc -"),
];

/// Compound instructions: and, then, commas, before and after (which reorder), first ... then.
const COMPOUNDS: &[(&str, &str)] = &[
    ("walk to the table and pick up the cup", "loc table_0 | grasp cup_0 left"),
    (
        "go to the table, then grab the phone with the right hand",
        "loc table_0 | grasp phone_0 right",
    ),
    ("pick up the cup, then drink from it", "loc table_0 | grasp cup_0 left | int cup_0 left"),
    (
        "pick up the cup with the right hand and drink from it",
        "loc table_0 | grasp cup_0 right | int cup_0 right",
    ),
    ("grab the cup and the phone", "loc table_0 | grasp cup_0 left | grasp phone_0 right"),
    ("grab the cup, then the phone", "loc table_0 | grasp cup_0 left | grasp phone_0 right"),
    (
        "pick up the cup with the right hand and the phone with the left hand",
        "loc table_0 | grasp cup_0 right | grasp phone_0 left",
    ),
    ("pick up the remote and sit on the sofa", "loc sofa_0 | grasp remote_0 left | int sofa_0"),
    (
        "sit on the sofa and then pick up the remote",
        "loc sofa_0 | int sofa_0 | grasp remote_0 left",
    ),
    // The phone is within reach of the chair's seat, the cup is not: stand up and walk.
    ("sit on the chair and grab the phone", "loc chair_0 | int chair_0 | grasp phone_0 left"),
    (
        "sit on the chair, then pick up the cup",
        "loc chair_0 | int chair_0 | int chair_0 | loc table_0 | grasp cup_0 left",
    ),
    ("lie on the bed and then go to the table", "loc bed_0 | int bed_0 | int bed_0 | loc table_0"),
    (
        "sit on the sofa, then lie on the bed",
        "loc sofa_0 | int sofa_0 | int sofa_0 | loc bed_0 | int bed_0",
    ),
    ("walk to the sofa and sit down", "loc sofa_0 | int sofa_0"),
    ("go to the sofa, sit down on it", "loc sofa_0 | int sofa_0"),
    ("approach the bed and lie down on it", "loc bed_0 | int bed_0"),
    ("pick up the phone and then walk to the bed", "loc table_0 | grasp phone_0 left | loc bed_0"),
    (
        "sit on the sofa after picking up the cup",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0",
    ),
    (
        "after you pick up the phone, sit on the chair",
        "loc table_0 | grasp phone_0 left | loc chair_0 | int chair_0",
    ),
    (
        "before sitting on the sofa, grab the remote",
        "loc sofa_0 | grasp remote_0 left | int sofa_0",
    ),
    (
        "drink from the cup before you lie down on the bed",
        "loc table_0 | grasp cup_0 left | int cup_0 left | loc bed_0 | int bed_0",
    ),
    (
        "first pick up the cup, then put it on the nightstand",
        "loc table_0 | grasp cup_0 left | loc nightstand_0 | rel cup_0 left",
    ),
    (
        "pick up the cup, walk to the nightstand and put it down",
        "loc table_0 | grasp cup_0 left | loc nightstand_0 | rel cup_0 left",
    ),
    (
        "pick up the cup, drink from it and put it back on the table",
        "loc table_0 | grasp cup_0 left | int cup_0 left | rel cup_0 left",
    ),
    (
        "pick up the remote and put it down on the table",
        "loc sofa_0 | grasp remote_0 left | loc table_0 | rel remote_0 left",
    ),
    ("grab the remote and turn on the TV", "loc sofa_0 | grasp remote_0 left | int tv_0 left"),
    (
        "pick up the remote with the right hand, then watch TV",
        "loc sofa_0 | grasp remote_0 right | int sofa_0 | int tv_0 right | int tv_0",
    ),
    (
        "sit on the sofa and watch TV",
        "loc sofa_0 | int sofa_0 | grasp remote_0 left | int tv_0 left | int tv_0",
    ),
    (
        "go to the table, pick up the cup, go to the sofa, sit down on it, and drink from the cup",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0 | int cup_0 left",
    ),
    ("sit on the chair and stand up", "loc chair_0 | int chair_0 | int chair_0"),
    // A segment that opens with "after" goes before the one it follows.
    (
        "walk to the sofa, sit down, after you pick up the remote",
        "loc sofa_0 | grasp remote_0 left | int sofa_0",
    ),
    (
        "sit on the sofa, but first pick up the cup",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0",
    ),
    // No comma: the "after" part ends where the next verb begins; the nearest seat is the
    // chair by the table.
    (
        "after picking up the cup sit down",
        "loc table_0 | grasp cup_0 left | loc chair_0 | int chair_0",
    ),
    ("go sit on the sofa", "loc sofa_0 | int sofa_0"),
    ("pick up the cup to drink", "loc table_0 | grasp cup_0 left | int cup_0 left"),
    ("use the remote to turn the TV on", "loc sofa_0 | grasp remote_0 left | int tv_0 left"),
    (
        "lie on the bed before you watch TV",
        "loc bed_0 | int bed_0 | int bed_0 | loc sofa_0 | int sofa_0 | grasp remote_0 left \
         | int tv_0 left | int tv_0",
    ),
];

/// Paraphrases, upper case, trailing punctuation, and objects by instance id.
const PARAPHRASES: &[(&str, &str)] = &[
    (
        "PICK UP THE CUP AND SIT ON THE SOFA!",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0",
    ),
    (
        "Grab the remote. Then lie on the bed.",
        "loc sofa_0 | grasp remote_0 left | loc bed_0 | int bed_0",
    ),
    ("Sit down on the couch.", "loc sofa_0 | int sofa_0"),
    (
        "picking up the cup, then sitting on the sofa",
        "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0",
    ),
    (
        "Could you please grab the cup and then sit down on the chair?",
        "loc table_0 | grasp cup_0 left | loc chair_0 | int chair_0",
    ),
    (
        "Head to the table; pick up the phone; sit on the chair.",
        "loc table_0 | grasp phone_0 left | loc chair_0 | int chair_0",
    ),
    ("the person walks to the sofa and sits down", "loc sofa_0 | int sofa_0"),
    ("a person walks over to the bed and lies down", "loc bed_0 | int bed_0"),
    ("pick up the mug", "loc table_0 | grasp cup_0 left"),
    ("grab the controller", "loc sofa_0 | grasp remote_0 left"),
    ("walk over to the settee", "loc sofa_0"),
    ("go to the desk", "loc table_0"),
    (
        "Watch the television on the couch.",
        "loc sofa_0 | int sofa_0 | grasp remote_0 left | int tv_0 left | int tv_0",
    ),
    ("pick up cup_0 and sit on sofa_0", "loc table_0 | grasp cup_0 left | loc sofa_0 | int sofa_0"),
    ("walk to table_0", "loc table_0"),
    ("lie down on bed_0.", "loc bed_0 | int bed_0"),
    (
        "put phone_0 on nightstand_0 with the right hand",
        "loc table_0 | grasp phone_0 right | loc nightstand_0 | rel phone_0 right",
    ),
    ("Grab REMOTE_0 using the left hand.", "loc sofa_0 | grasp remote_0 left"),
];

/// Text that gives no stages, or names what the room lacks: a clear error each.
const ERRORS: &[(&str, &str)] = &[
    ("hello", "ERR:no activity"),
    ("dance a waltz", "ERR:no activity"),
    ("", "ERR:empty instruction"),
    ("  ...  ", "ERR:empty instruction"),
    ("play the piano", "ERR:has no piano"),
    ("pick up the guitar", "ERR:has no guitar"),
    ("sit on the table", "ERR:table_0 does not afford sit"),
    ("lie on the sofa", "ERR:sofa_0 does not afford lie"),
    ("pick up the table", "ERR:table_0 does not afford pick_up"),
    ("pick up the cup and dance", "ERR:'dance' names no activity"),
    ("watch the sofa", "ERR:sofa_0 does not afford watch"),
    ("turn off the TV", "ERR:no activity"),
    ("put the cup on the shelf", "ERR:has no shelf"),
    (
        "pick up the cup with the left hand and the phone with the left hand",
        "ERR:no free hand (left) to pick up phone_0",
    ),
    ("grab the cup, the phone and the remote", "ERR:no free hand (either) to pick up remote_0"),
];

/// The room with a second cup, `cup_1`, on the nightstand.
const TWO_CUPS: &[(&str, &str)] = &[
    ("pick up the cup", "loc table_0 | grasp cup_0 left"),
    ("pick up cup_1", "loc nightstand_0 | grasp cup_1 left"),
    ("drink from cup_1", "loc nightstand_0 | grasp cup_1 left | int cup_1 left"),
    ("walk to the nightstand and pick up the cup", "loc nightstand_0 | grasp cup_1 left"),
    (
        "pick up cup_1 and cup_0",
        "loc nightstand_0 | grasp cup_1 left | loc table_0 | grasp cup_0 right",
    ),
];

fn living_room() -> &'static InteractionSpec {
    static S: OnceLock<InteractionSpec> = OnceLock::new();
    S.get_or_init(|| builtin::spec("living_room").unwrap())
}

/// The living room with `cup_1`, a copy of `cup_0` moved onto the nightstand.
fn two_cups() -> &'static InteractionSpec {
    static S: OnceLock<InteractionSpec> = OnceLock::new();
    S.get_or_init(|| {
        let mut spec = living_room().clone();
        let mut cup = spec.object("cup_0").unwrap().clone();
        cup.id = "cup_1".into();
        let (hand, stand) = ([-1.26, 0.5, -2.73], [-1.26, 0.0, -2.14]);
        cup.aabb.min = [hand[0] - 0.04, 0.45, hand[2] - 0.04];
        cup.aabb.max = [hand[0] + 0.04, 0.55, hand[2] + 0.04];
        for i in &mut cup.interactions {
            i.anchors.retain(|a| a.kind == AnchorKind::Hand);
            for a in &mut i.anchors {
                a.position = hand;
            }
            if i.anchors.is_empty() {
                continue;
            }
            let mut s = i.anchors[0];
            s.kind = AnchorKind::Stand;
            s.position = stand;
            s.heading_deg = Some(180.0);
            i.anchors.push(s);
        }
        spec.objects.push(cup);
        spec
    })
}

/// A stage as the table writes it.
fn written(s: &Stage) -> String {
    let kind = serde_json::to_value(s.category).unwrap();
    let kind = match kind.as_str().unwrap() {
        "locomotion" => "loc",
        "grasp" => "grasp",
        "interaction" => "int",
        "release" => "rel",
        other => panic!("unknown stage kind {other}"),
    };
    let mut out = format!("{kind} {}", s.object.as_deref().unwrap_or("-"));
    if let Some(h) = s.hand {
        out.push(' ');
        out.push_str(h.as_str());
    }
    out
}

/// What the decomposer gives for `text`, written as the table writes it.
fn outcome(text: &str, spec: &InteractionSpec) -> String {
    match decompose_spec(text, spec) {
        Ok(stages) => stages.iter().map(written).collect::<Vec<_>>().join(" | "),
        Err(e) => format!("ERR:{e}"),
    }
}

/// Rows whose outcome differs from the table: (instruction, expected, got).
fn mismatches(rows: &[(&str, &str)], spec: &InteractionSpec) -> Vec<String> {
    rows.iter()
        .filter_map(|(text, want)| {
            let got = outcome(text, spec);
            let ok = match want.strip_prefix("ERR:") {
                Some(part) => got.starts_with("ERR:") && got.contains(part),
                None => got == *want,
            };
            (!ok).then(|| format!("{text:?}\n    want {want}\n    got  {got}"))
        })
        .collect()
}

fn check(name: &str, rows: &[(&str, &str)], spec: &InteractionSpec) {
    let bad = mismatches(rows, spec);
    assert!(
        bad.is_empty(),
        "{name}: {} of {} rows differ:\n{}",
        bad.len(),
        rows.len(),
        bad.join("\n")
    );
}

#[test]
fn the_table_has_at_least_sixty_rows() {
    let n = [REPRODUCTIONS, SINGLES, COMPOUNDS, PARAPHRASES, ERRORS, TWO_CUPS]
        .iter()
        .map(|r| r.len())
        .sum::<usize>();
    assert!(n >= 60, "{n} rows");
}

#[test]
fn the_three_reproductions_decompose_fully() {
    check("reproductions", REPRODUCTIONS, living_room());
}

#[test]
fn single_activities_and_their_synonyms() {
    check("singles", SINGLES, living_room());
}

#[test]
fn compound_instructions_keep_every_clause_in_order() {
    check("compounds", COMPOUNDS, living_room());
}

#[test]
fn paraphrases_case_punctuation_and_instance_ids() {
    check("paraphrases", PARAPHRASES, living_room());
}

#[test]
fn text_without_stages_or_objects_is_a_clear_error() {
    check("errors", ERRORS, living_room());
}

#[test]
fn instances_of_one_category_are_told_apart() {
    check("two cups", TWO_CUPS, two_cups());
}

#[test]
fn stages_carry_their_own_text_ids_and_goals() {
    let spec = living_room();
    let stages = decompose_spec("pick up the cup and sit on the sofa", spec).unwrap();
    let steps: Vec<&str> = stages.iter().map(|s| s.step.as_str()).collect();
    assert_eq!(
        steps,
        [
            "walk to the table",
            "pick up cup with left hand",
            "walk to the sofa",
            "sit down on the sofa"
        ]
    );
    assert_eq!(stages.iter().map(|s| s.step_id).collect::<Vec<_>>(), [1, 2, 3, 4]);
    assert!(stages.iter().all(|s| s.goal.is_some()), "{stages:?}");
    let stages = decompose_spec("grab the remote, then lie on the bed", spec).unwrap();
    let steps: Vec<&str> = stages.iter().map(|s| s.step.as_str()).collect();
    assert_eq!(
        steps,
        [
            "walk to the sofa",
            "pick up remote with left hand",
            "walk to the bed",
            "lie down on the bed"
        ]
    );
    let stages = decompose_spec("put the cup on the nightstand", spec).unwrap();
    assert_eq!(stages[3].step, "put down cup on the nightstand with left hand");
    // The scene entry point gives what the spec one gives.
    let scene = builtin::load("living_room").unwrap();
    for (text, _) in REPRODUCTIONS.iter().chain(COMPOUNDS) {
        assert_eq!(decompose(text, &scene).unwrap(), decompose_spec(text, spec).unwrap(), "{text}");
    }
}

/// Checks what every decomposition must keep: ids from 1, objects of the scene, grasps of a
/// hand-held object into a free hand, releases and one-hand uses of what that hand holds, and
/// no walk straight after a walk to the same place.
fn check_invariants(text: &str, stages: &[Stage], spec: &InteractionSpec) {
    use lingo_planner::decompose::StageCategory as K;
    use lingo_scene::spec::Mobility;
    assert!(!stages.is_empty(), "{text}: no stages and no error");
    let mut held: [Option<String>; 2] = [None, None];
    let slot = |s: &Stage| s.hand.map(|h| if h.as_str() == "left" { 0 } else { 1 });
    for (k, s) in stages.iter().enumerate() {
        assert_eq!(s.step_id as usize, k + 1, "{text}: {stages:?}");
        let obj = s.object.as_deref().map(|id| spec.object(id).unwrap());
        match s.category {
            K::Grasp => {
                let (o, h) = (obj.unwrap(), slot(s).unwrap());
                assert_eq!(o.mobility, Mobility::HandHeld, "{text}: {s:?}");
                assert!(held[h].is_none() && !held.contains(&Some(o.id.clone())), "{text}: {s:?}");
                held[h] = Some(o.id.clone());
            }
            K::Release => {
                let h = slot(s).unwrap();
                assert_eq!(held[h], s.object, "{text}: {s:?}");
                held[h] = None;
            }
            K::Interaction => {
                if let (Some(h), Some(o)) = (slot(s), obj)
                    && o.mobility == Mobility::HandHeld
                {
                    assert_eq!(held[h].as_deref(), Some(o.id.as_str()), "{text}: {s:?}");
                }
            }
            K::Locomotion => {
                let prev = k.checked_sub(1).map(|p| &stages[p]);
                let again = prev.is_some_and(|p| {
                    p.category == K::Locomotion && p.object.is_some() && p.object == s.object
                });
                assert!(!again, "{text}: walks twice to {:?}: {stages:?}", s.object);
            }
        }
    }
}

#[test]
fn every_table_row_keeps_the_invariants() {
    for (text, want) in [REPRODUCTIONS, SINGLES, COMPOUNDS, PARAPHRASES].concat() {
        if !want.starts_with("ERR:") {
            check_invariants(text, &decompose_spec(text, living_room()).unwrap(), living_room());
        }
    }
}

/// Words and phrases the random instructions are made of.
const SALAD: &[&str] = &[
    "pick up",
    "grab",
    "take",
    "hold",
    "put",
    "put down",
    "place",
    "on",
    "sit",
    "sit down on",
    "take a seat on",
    "lie",
    "lie down on",
    "get up",
    "stand up",
    "stand",
    "walk to",
    "go to",
    "head over to",
    "approach",
    "watch",
    "turn on",
    "turn",
    "left",
    "right",
    "drink from",
    "talk on",
    "read",
    "the",
    "cup",
    "phone",
    "remote",
    "sofa",
    "couch",
    "bed",
    "table",
    "chair",
    "nightstand",
    "tv",
    "tv stand",
    "cup_0",
    "sofa_0",
    "piano",
    "it",
    "there",
    "and",
    "then",
    "and then",
    ",",
    ".",
    "before",
    "after",
    "first",
    "but first",
    "with",
    "the left hand",
    "using your right hand",
    "left-handed",
    "both hands",
    "hello",
    "please",
    "standing",
    "forward",
    "back",
    "é",
    "🙂",
];

#[test]
fn random_word_salads_never_panic_and_keep_the_invariants() {
    let vocab = SALAD;
    let mut rng = lingo_planner::rng::SplitMix64(13);
    let spec = living_room();
    let (mut ok, mut errors) = (0, 0);
    for _ in 0..3000 {
        let n = 1 + rng.below(9);
        let text: Vec<&str> = (0..n).map(|_| vocab[rng.below(vocab.len())]).collect();
        let text = text.join(" ");
        match decompose_spec(&text, spec) {
            Ok(stages) => {
                check_invariants(&text, &stages, spec);
                ok += 1;
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                errors += 1;
            }
        }
    }
    // Both outcomes occur, so the salad exercises the rules.
    assert!(ok > 300 && errors > 300, "{ok} decomposed, {errors} errors");
}
