//! The Markov-chain planner on the built-in room: preconditions, hands, reachability,
//! balanced counts and determinism, checked against state tracked here from the
//! instructions alone.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::{Arc, OnceLock};

use lingo_planner::catalogue::{CATALOGUE, HandNeed, MotionCategory, Posture, Target, motion};
use lingo_planner::context::PlanContext;
use lingo_planner::{MarkovPlanner, PlanConfig, Planner};
use lingo_scene::builtin;
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::spec::{Affordance, AnchorKind, Mobility};
use lingo_schemas::Hand;

fn ctx() -> Arc<PlanContext> {
    static CTX: OnceLock<Arc<PlanContext>> = OnceLock::new();
    CTX.get_or_init(|| Arc::new(PlanContext::new(&builtin::load("living_room").unwrap()).unwrap()))
        .clone()
}

/// Arm's reach and seat reach the test allows (a little over the planner's own limits of 0.8 m
/// and 1.2 m, for float noise).
const HAND_REACH: f32 = 0.81;
const PELVIS_REACH: f32 = 1.21;
/// Stated bound on the total variation from the target after 10,000 steps.
const TV_BOUND: f64 = 0.05;

#[test]
fn the_catalogue_holds_every_row_of_the_papers_table() {
    // The paper's table, group by group (pick up / put down listed twice there).
    let rows: &[(&str, &[&str])] = &[
        ("locomotion", &["walk forward", "walk back", "walk front left", "walk front right"]),
        ("turning", &["turn left", "turn right"]),
        ("standing_up", &["stand up", "get up"]),
        (
            "hand_held",
            &[
                "take photo",
                "turn on",
                "write",
                "type on",
                "read",
                "play (game, guitar)",
                "drink",
                "eat",
                "talk on",
                "listen to music",
                "brush teeth",
                "toss",
                "swing",
                "wave",
            ],
        ),
        ("grasp", &["pick up", "put down"]),
        (
            "stationary",
            &[
                "stand still",
                "maintain lie",
                "maintain sit",
                "maintain bend",
                "maintain kneel",
                "maintain squat",
            ],
        ),
        ("in_place", &["bend forward", "straighten up", "kneel down", "squat down", "crawl"]),
        (
            "static",
            &[
                "sit down",
                "lie down",
                "punch",
                "kick",
                "wash",
                "take shower",
                "rotate",
                "play (drums, piano)",
                "type",
            ],
        ),
    ];
    let cat_of = |g: &str| match g {
        "locomotion" => MotionCategory::Locomotion,
        "turning" => MotionCategory::Turning,
        "standing_up" => MotionCategory::StandingUp,
        "hand_held" => MotionCategory::HandHeldInteraction,
        "grasp" => MotionCategory::Grasp,
        "stationary" => MotionCategory::Stationary,
        "in_place" => MotionCategory::InPlace,
        _ => MotionCategory::StaticObjectInteraction,
    };
    let total: usize = rows.iter().map(|r| r.1.len()).sum();
    assert_eq!(CATALOGUE.len(), total);
    for (group, names) in rows {
        for n in *names {
            let m = CATALOGUE.iter().find(|m| m.name == *n).unwrap_or_else(|| panic!("{n}"));
            assert_eq!(m.category, cat_of(group), "{n}");
        }
    }
    let ids: BTreeSet<&str> = CATALOGUE.iter().map(|m| m.id).collect();
    assert_eq!(ids.len(), CATALOGUE.len(), "ids are unique");
    for m in CATALOGUE {
        assert!(!m.from.is_empty() && !m.templates.is_empty(), "{}", m.id);
        assert!(m.duration_s.0 > 0.0 && m.duration_s.0 < m.duration_s.1, "{}", m.id);
    }
}

#[test]
fn the_room_lacks_exactly_the_objects_of_these_types() {
    // No pen, gamepad, food, toothbrush, ball, racket, flag, punching bag, basin, shower,
    // knob, piano or keyboard in the living room.
    let expected: BTreeSet<&str> = [
        "write",
        "play_hand_held",
        "eat",
        "brush_teeth",
        "toss",
        "swing",
        "wave",
        "punch",
        "kick",
        "wash",
        "take_shower",
        "rotate",
        "play_static",
        "type",
    ]
    .into();
    let got: BTreeSet<&str> = ctx().infeasible_ids().into_iter().collect();
    assert_eq!(got, expected);
}

/// Goal reachability with a cache: snap within 0.5 m and find an A* path from the start.
struct Reach {
    cache: HashMap<(i32, i32), bool>,
}

impl Reach {
    fn reachable(&mut self, c: &PlanContext, g: [f64; 3]) -> bool {
        let key = ((g[0] * 1000.0).round() as i32, (g[2] * 1000.0).round() as i32);
        *self.cache.entry(key).or_insert_with(|| {
            let Some(s) = c.map.nearest_walkable(g[0] as f32, g[2] as f32, 0.5) else {
                return false;
            };
            let start = [c.start[0], 0.0, c.start[1]];
            find_path(&c.map, start, [s[0], 0.0, s[1]], PathOptions::default()).is_some()
        })
    }
}

fn hdist(a: [f32; 2], g: [f64; 3]) -> f32 {
    ((a[0] - g[0] as f32).powi(2) + (a[1] - g[2] as f32).powi(2)).sqrt()
}

#[test]
fn every_step_is_valid_and_counts_converge_over_many_seeds() {
    let c = ctx();
    assert!(c.map.is_walkable(c.start[0], c.start[1]));
    let mut reach = Reach { cache: HashMap::new() };
    let spec = &c.spec;
    for seed in 0..20u64 {
        let mut p = MarkovPlanner::new(c.clone(), &PlanConfig::with_seed(seed)).unwrap();
        // State tracked here from the instructions alone.
        let mut posture = Posture::Standing;
        let mut hands: [Option<String>; 2] = [None, None];
        let mut pos = c.start;
        let mut seat_return: Option<[f32; 2]> = None;
        let mut where_is: HashMap<String, [f64; 3]> = spec
            .objects
            .iter()
            .filter(|o| o.mobility == Mobility::HandHeld)
            .map(|o| {
                let a = o.anchors(Affordance::PickUp, AnchorKind::Hand).next().unwrap().position;
                (o.id.clone(), [a[0] as f64, a[1] as f64, a[2] as f64])
            })
            .collect();
        let mut counts: BTreeMap<String, u64> = BTreeMap::new();
        for k in 0..10_000 {
            let step = p.step().unwrap();
            let ins = &step.instruction;
            let m = motion(&ins.motion_type).unwrap();
            let ctxt = format!("seed {seed} step {k}: {} ({})", ins.text, ins.motion_type);
            *counts.entry(m.id.to_string()).or_default() += 1;
            assert_eq!(ins.index, k as u32);
            // Posture precondition and effect.
            assert!(m.from.contains(&posture), "{ctxt}: from {posture:?}");
            assert_eq!(step.before.posture, posture, "{ctxt}");
            let slot = |h: Hand| if h == Hand::Left { 0 } else { 1 };
            let obj = ins.target_object.clone();
            // Hands.
            match m.target {
                Target::PickUp => {
                    let h = step.hand.unwrap();
                    let o = obj.clone().unwrap();
                    assert!(hands[slot(h)].is_none(), "{ctxt}: hand already holds");
                    assert!(!hands.contains(&Some(o.clone())), "{ctxt}: already held");
                    let g = ins.goal.unwrap();
                    assert_eq!(where_is.get(&o), Some(&g), "{ctxt}: goal is where the object is");
                    assert!(hdist(pos, g) <= HAND_REACH, "{ctxt}: out of reach");
                    hands[slot(h)] = Some(o.clone());
                    where_is.remove(&o);
                }
                Target::PutDown => {
                    let h = step.hand.unwrap();
                    let o = obj.clone().unwrap();
                    assert_eq!(hands[slot(h)], Some(o.clone()), "{ctxt}");
                    let g = ins.goal.unwrap();
                    assert!(hdist(pos, g) <= HAND_REACH, "{ctxt}: out of reach");
                    hands[slot(h)] = None;
                    where_is.insert(o, g);
                }
                Target::Held(aff) => {
                    let h = step.hand.unwrap();
                    let o = obj.clone().unwrap();
                    assert_eq!(hands[slot(h)], Some(o.clone()), "{ctxt}: not in that hand");
                    let so = spec.object(&o).unwrap();
                    assert!(so.interactions.iter().any(|i| i.affordance == aff), "{ctxt}");
                    if m.hands == HandNeed::Both {
                        assert!(hands[1 - slot(h)].is_none(), "{ctxt}: other hand busy");
                    }
                    assert!(ins.goal.is_none(), "{ctxt}");
                }
                Target::Crawl => assert!(hands.iter().all(Option::is_none), "{ctxt}"),
                Target::Static(aff) => {
                    let so = spec.object(obj.as_deref().unwrap()).unwrap();
                    assert!(so.interactions.iter().any(|i| i.affordance == aff), "{ctxt}");
                    let g = ins.goal.unwrap();
                    if matches!(aff, Affordance::Sit | Affordance::Lie) {
                        assert!(hdist(pos, g) <= PELVIS_REACH, "{ctxt}: seat out of reach");
                        assert!(
                            so.anchors(aff, AnchorKind::Pelvis)
                                .any(|a| hdist([a.position[0], a.position[2]], g) < 1e-6),
                            "{ctxt}: goal is no pelvis anchor"
                        );
                        seat_return = Some(pos);
                        pos = [g[0] as f32, g[2] as f32];
                    }
                }
                _ => {}
            }
            // Reachability of every goal on the floor; walks move the actor there.
            let on_floor = matches!(m.target, Target::Walk { .. } | Target::Crawl);
            if on_floor {
                let g = ins.goal.unwrap();
                assert!(reach.reachable(&c, g), "{ctxt}: goal {g:?} unreachable");
                pos = [g[0] as f32, g[2] as f32];
            }
            if (m.id == "stand_up" || m.id == "get_up")
                && let Some(r) = seat_return.take()
            {
                pos = r;
            }
            posture = m.to.unwrap_or(posture);
            // The planner's own state agrees with the one tracked here; no hand holds two
            // objects and an object is in at most one hand.
            let ids: Vec<Option<String>> =
                step.after.hands.iter().map(|h| h.map(|i| spec.objects[i].id.clone())).collect();
            assert_eq!(ids, hands.to_vec(), "{ctxt}");
            if let [Some(a), Some(b)] = &hands {
                assert_ne!(a, b, "{ctxt}");
            }
            assert_eq!(step.after.posture, posture, "{ctxt}");
            assert!(hdist(step.after.pos, [pos[0] as f64, 0.0, pos[1] as f64]) < 1e-4, "{ctxt}");
        }
        // Convergence, recomputed here from the instructions.
        let stats = p.stats();
        let qsum: f64 = stats.target.values().sum();
        assert!((qsum - 1.0).abs() < 1e-9);
        let infeasible: BTreeSet<String> = stats.infeasible.iter().cloned().collect();
        assert!(stats.target.keys().all(|k| !infeasible.contains(k)));
        let mut tv = 0.0;
        let mut kl = 0.0;
        for m in CATALOGUE {
            let pshare = *counts.get(m.id).unwrap_or(&0) as f64 / 10_000.0;
            let q = *stats.target.get(m.id).unwrap_or(&0.0);
            tv += (pshare - q).abs() / 2.0;
            if pshare > 0.0 {
                assert!(q > 0.0, "seed {seed}: {} planned outside the target", m.id);
                kl += pshare * (pshare / q).ln();
            }
        }
        assert!((tv - stats.total_variation).abs() < 1e-9);
        assert!((kl - stats.kl_divergence).abs() < 1e-9);
        eprintln!("seed {seed}: total variation {tv:.4}, KL {kl:.4}");
        assert!(tv < TV_BOUND, "seed {seed}: total variation {tv} (counts {counts:?})");
    }
}

#[test]
fn a_seed_gives_the_same_plan_and_upcoming_previews_it() {
    let c = ctx();
    let mut a = MarkovPlanner::new(c.clone(), &PlanConfig::with_seed(7)).unwrap();
    let mut b = MarkovPlanner::new(c.clone(), &PlanConfig::with_seed(7)).unwrap();
    let mut other = MarkovPlanner::new(c.clone(), &PlanConfig::with_seed(8)).unwrap();
    let preview = a.upcoming(50);
    let pa: Vec<_> = (0..500).map(|_| a.next_instruction().unwrap()).collect();
    let pb: Vec<_> = (0..500).map(|_| b.next_instruction().unwrap()).collect();
    let po: Vec<_> = (0..500).map(|_| other.next_instruction().unwrap()).collect();
    assert_eq!(pa, pb);
    assert_ne!(pa, po);
    assert_eq!(preview, pa[..50].to_vec());
}

#[test]
fn an_unbalanced_target_is_followed_too() {
    // Standing still (valid whenever standing, never twice in a row) gets 30 % of the
    // target: its share follows the configuration.
    let c = ctx();
    let mut cfg = PlanConfig::with_seed(3);
    let feasible: BTreeSet<String> = {
        let p = MarkovPlanner::new(c.clone(), &cfg).unwrap();
        p.stats().target.keys().cloned().collect()
    };
    let rest: f64 = cfg
        .target
        .iter()
        .filter(|(k, _)| k.as_str() != "stand_still" && feasible.contains(k.as_str()))
        .map(|x| x.1)
        .sum();
    cfg.target.insert("stand_still".into(), rest * 3.0 / 7.0);
    let mut p = MarkovPlanner::new(c, &cfg).unwrap();
    let steps = p.plan(5000);
    let fw = steps.iter().filter(|s| s.instruction.motion_type == "stand_still").count();
    let share = fw as f64 / 5000.0;
    let q = p.stats().target["stand_still"];
    assert!((q - 0.3).abs() < 1e-9, "{q}");
    assert!((share - q).abs() < 0.03, "share {share} vs target {q}");
}

#[test]
fn bad_targets_are_rejected() {
    let c = ctx();
    let mut cfg = PlanConfig::with_seed(1);
    cfg.target.insert("moonwalk".into(), 1.0);
    let e = MarkovPlanner::new(c.clone(), &cfg).unwrap_err().to_string();
    assert!(e.contains("moonwalk"), "{e}");
    let mut cfg = PlanConfig::with_seed(1);
    cfg.target = [("wash".to_string(), 1.0)].into();
    let e = MarkovPlanner::new(c, &cfg).unwrap_err().to_string();
    assert!(e.contains("no motion type feasible"), "{e}");
}
