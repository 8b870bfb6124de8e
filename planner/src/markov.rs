//! The Markov-chain planner: a sequence of instructions whose preconditions hold in the
//! actor's state, with motion-type counts balanced towards a target distribution.
//!
//! Each step lists every option valid now (a motion type with its hand, object and goal),
//! groups the options by motion type and draws a type with weight
//!
//! `w_t = exp(clamp(gain · (q_t·n − c_t) / sqrt(q_t·n + 1), −30, 30))`,
//!
//! where `q_t` is the type's share of the target distribution, `n` the steps planned so far
//! and `c_t` the type's count among them. The exponent is the type's deficit in counts in
//! units of its binomial spread: types below their target are raised and types above it
//! lowered, and a deficit that persists grows with `n`, so the shares converge to the target
//! wherever the scene and the posture flows allow it (the base weights are all 1).
//! Types with a target share of zero are drawn only when nothing else is valid. The option
//! within the type is then drawn uniformly. The draws use a SplitMix64 generator seeded by
//! the configuration, so a seed always gives the same plan.
//!
//! Goals: a walk ends at an object's stand spot or, for a free walk, at a walkable point of a
//! 0.25 m lattice in the walking direction (in line of sight); sitting and lying target the
//! pelvis anchor; grasps and put-downs target the hand anchor; a static interaction targets
//! the stand spot (pelvis over the floor); hand-held interactions and postures have none.

use crate::rng::SplitMix64;
use std::collections::BTreeMap;
use std::sync::Arc;

use lingo_scene::spec::{Affordance, Mobility};
use lingo_schemas::{Hand, Instruction};
use serde::Serialize;

use crate::Planner;
use crate::catalogue::{
    CATALOGUE, HandNeed, MotionCategory, MotionType, Posture, Target, display_name, fill, index_of,
};
use crate::context::{HAND_REACH_M, LATTICE_M, PlanContext, dist2};
use crate::state::{ActorState, Location, ObjectPlace, hand_word, other, slot};

/// Errors configuring the planner.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A target names a motion type the catalogue lacks.
    #[error("target distribution: '{id}' is no motion type of the catalogue")]
    UnknownMotion {
        /// The id given.
        id: String,
    },
    /// A target weight is negative or not finite.
    #[error("target distribution: weight {weight} of '{id}' is not a finite number >= 0")]
    BadWeight {
        /// The motion id.
        id: String,
        /// The weight given.
        weight: f64,
    },
    /// Nothing feasible in the scene has a positive target weight.
    #[error("target distribution: no motion type feasible in scene '{scene}' has a weight > 0")]
    EmptyTarget {
        /// Scene id.
        scene: String,
    },
}

/// Default gain of the balancing term.
pub const DEFAULT_GAIN: f64 = 1.0;

/// Default target weights, relative, per motion id (normalised over the types feasible in
/// the scene). They keep the posture flows balanced: `stand_up` = `sit_down` + `kneel_down` +
/// `squat_down`, `get_up` = `lie_down`, `straighten_up` = `bend_forward`, `put_down` =
/// `pick_up`; every stationary type is at most its posture's entries, and walks are
/// plentiful enough to reach every object.
pub const DEFAULT_TARGET: &[(&str, f64)] = &[
    ("walk_forward", 6.0),
    ("walk_back", 2.0),
    ("walk_front_left", 3.0),
    ("walk_front_right", 3.0),
    ("turn_left", 2.0),
    ("turn_right", 2.0),
    ("stand_up", 6.0),
    ("get_up", 1.5),
    ("take_photo", 2.0),
    ("turn_on", 2.0),
    ("write", 2.0),
    ("type_on", 2.0),
    ("read", 2.0),
    ("play_hand_held", 2.0),
    ("drink", 2.0),
    ("eat", 2.0),
    ("talk_on", 2.0),
    ("listen_to_music", 2.0),
    ("brush_teeth", 2.0),
    ("toss", 2.0),
    ("swing", 2.0),
    ("wave", 2.0),
    ("pick_up", 4.0),
    ("put_down", 4.0),
    ("stand_still", 2.0),
    ("maintain_lie", 1.5),
    ("maintain_sit", 2.0),
    ("maintain_bend", 1.0),
    ("maintain_kneel", 1.0),
    ("maintain_squat", 1.0),
    ("bend_forward", 1.5),
    ("straighten_up", 1.5),
    ("kneel_down", 1.5),
    ("squat_down", 1.5),
    ("crawl", 1.0),
    ("sit_down", 3.0),
    ("lie_down", 1.5),
    ("punch", 1.5),
    ("kick", 1.5),
    ("wash", 1.5),
    ("take_shower", 1.5),
    ("rotate", 1.5),
    ("play_static", 1.5),
    ("type", 1.5),
];

/// How the planner is configured.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanConfig {
    /// Seed of the generator.
    pub seed: u64,
    /// Target weights per motion id (relative; types left out get 0).
    pub target: BTreeMap<String, f64>,
    /// Gain of the balancing term (0: no balancing, draws follow the base weights).
    pub gain: f64,
}

impl PlanConfig {
    /// The default target and gain with this seed.
    pub fn with_seed(seed: u64) -> PlanConfig {
        PlanConfig {
            seed,
            target: DEFAULT_TARGET.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            gain: DEFAULT_GAIN,
        }
    }
}

/// One planned step: the instruction and what the test and the actor need besides.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanStep {
    /// The instruction shown to the actor.
    pub instruction: Instruction,
    /// The hand the instruction names, if any.
    pub hand: Option<Hand>,
    /// A duration drawn from the motion type's typical range, seconds.
    pub duration_s: f32,
    /// The state the step was chosen in.
    pub before: ActorState,
    /// The state after it.
    pub after: ActorState,
}

/// Counts of the planned motion types and their divergence from the target.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanStats {
    /// Steps planned.
    pub steps: u64,
    /// Count per motion id (every catalogue id).
    pub counts: BTreeMap<String, u64>,
    /// Target share per motion id, normalised over the feasible types.
    pub target: BTreeMap<String, f64>,
    /// Total variation distance between observed and target shares, `½ Σ |p − q|`.
    pub total_variation: f64,
    /// Kullback–Leibler divergence `Σ p ln(p / q)` of the observed shares from the target
    /// (infinite when a type outside the target was planned).
    pub kl_divergence: f64,
    /// Motion ids the scene cannot offer (left out of the target).
    pub infeasible: Vec<String>,
}

/// A surface a held object may be put down on.
#[derive(Debug, Clone)]
struct Surface {
    at: [f32; 3],
    support: String,
}

/// One valid choice in the current state.
struct Opt {
    motion: usize,
    hand: Option<Hand>,
    object: Option<usize>,
    goal: Option<[f32; 3]>,
    text: String,
    next: ActorState,
}

/// The Markov-chain planner over a prepared scene.
#[derive(Debug, Clone)]
pub struct MarkovPlanner {
    ctx: Arc<PlanContext>,
    rng: SplitMix64,
    state: ActorState,
    counts: Vec<u64>,
    total: u64,
    target: Vec<f64>,
    gain: f64,
    index: u32,
    last: Option<usize>,
    home: Vec<Option<[f32; 3]>>,
    surfaces: Vec<Surface>,
}

impl MarkovPlanner {
    /// A planner over `ctx` with `cfg`; the actor starts standing at the context's start,
    /// facing +Z, hands empty.
    pub fn new(ctx: Arc<PlanContext>, cfg: &PlanConfig) -> Result<MarkovPlanner, PlanError> {
        let mut target = vec![0.0; CATALOGUE.len()];
        for (id, &w) in &cfg.target {
            let i = index_of(id).ok_or_else(|| PlanError::UnknownMotion { id: id.clone() })?;
            if !(w.is_finite() && w >= 0.0) {
                return Err(PlanError::BadWeight { id: id.clone(), weight: w });
            }
            if ctx.is_feasible(i) {
                target[i] = w;
            }
        }
        let sum: f64 = target.iter().sum();
        if sum <= 0.0 {
            return Err(PlanError::EmptyTarget { scene: ctx.spec.scene.clone() });
        }
        target.iter_mut().for_each(|t| *t /= sum);
        let objects: Vec<Option<ObjectPlace>> = ctx
            .spec
            .objects
            .iter()
            .map(|o| {
                (o.mobility == Mobility::HandHeld)
                    .then(|| ObjectPlace::Resting { at: hand_anchor(o).unwrap_or(o.aabb.center()) })
            })
            .collect();
        let home: Vec<Option<[f32; 3]>> = objects
            .iter()
            .map(|p| match p {
                Some(ObjectPlace::Resting { at }) => Some(*at),
                _ => None,
            })
            .collect();
        let mut surfaces = Vec::new();
        for o in &ctx.spec.objects {
            if o.mobility == Mobility::Static {
                for a in o.anchors(Affordance::PutDown, lingo_scene::spec::AnchorKind::Hand) {
                    surfaces.push(Surface { at: a.position, support: display_name(&o.category) });
                }
            }
        }
        for h in home.iter().flatten() {
            surfaces.push(Surface { at: *h, support: support_of(&ctx, *h) });
        }
        let state = ActorState {
            posture: Posture::Standing,
            hands: [None, None],
            location: Location::Free,
            pos: ctx.start,
            heading_deg: 0.0,
            objects,
        };
        Ok(MarkovPlanner {
            rng: SplitMix64(cfg.seed ^ 0x6C69_6E67_6F00_0000),
            ctx,
            state,
            counts: vec![0; CATALOGUE.len()],
            total: 0,
            target,
            gain: cfg.gain,
            index: 0,
            last: None,
            home,
            surfaces,
        })
    }

    /// The actor's state now.
    pub fn state(&self) -> &ActorState {
        &self.state
    }

    /// The prepared scene.
    pub fn context(&self) -> &PlanContext {
        &self.ctx
    }

    /// Plans the next step, or `None` when no motion type is valid (cannot happen while
    /// standing on walkable floor: standing still is always valid).
    pub fn step(&mut self) -> Option<PlanStep> {
        let opts = self.options();
        let mut by_type: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for (k, o) in opts.iter().enumerate() {
            by_type.entry(o.motion).or_default().push(k);
        }
        if by_type.is_empty() {
            return None;
        }
        let mut weights: Vec<(usize, f64)> = by_type
            .keys()
            .filter(|&&t| self.target[t] > 0.0)
            .map(|&t| (t, self.weight(t)))
            .collect();
        if weights.is_empty() {
            weights = by_type.keys().map(|&t| (t, 1.0)).collect();
        }
        let sum: f64 = weights.iter().map(|w| w.1).sum();
        let mut r = self.rng.unit() * sum;
        let mut chosen = weights[weights.len() - 1].0;
        for &(t, w) in &weights {
            if r < w {
                chosen = t;
                break;
            }
            r -= w;
        }
        let list = &by_type[&chosen];
        let pick = list[self.rng.below(list.len())];
        let opt = opts.into_iter().nth(pick)?;
        let m = &CATALOGUE[opt.motion];
        let (lo, hi) = m.duration_s;
        let duration_s = lo + (hi - lo) * self.rng.unit() as f32;
        let instruction = Instruction {
            index: self.index,
            text: opt.text,
            motion_type: m.id.to_string(),
            target_object: opt.object.map(|i| self.ctx.spec.objects[i].id.clone()),
            goal: opt.goal.map(|g| [g[0] as f64, g[1] as f64, g[2] as f64]),
        };
        let before = std::mem::replace(&mut self.state, opt.next);
        self.index += 1;
        self.counts[opt.motion] += 1;
        self.total += 1;
        self.last = Some(opt.motion);
        Some(PlanStep {
            instruction,
            hand: opt.hand,
            duration_s,
            before,
            after: self.state.clone(),
        })
    }

    /// Plans `n` steps (fewer only if the chain gets stuck, see [`MarkovPlanner::step`]).
    pub fn plan(&mut self, n: usize) -> Vec<PlanStep> {
        (0..n).map_while(|_| self.step()).collect()
    }

    /// Counts so far and their divergence from the target.
    pub fn stats(&self) -> PlanStats {
        let n = self.total.max(1) as f64;
        let mut tv = 0.0;
        let mut kl = 0.0;
        for (t, &q) in self.target.iter().enumerate() {
            let p = self.counts[t] as f64 / n;
            tv += (p - q).abs();
            if p > 0.0 {
                kl += if q > 0.0 { p * (p / q).ln() } else { f64::INFINITY };
            }
        }
        PlanStats {
            steps: self.total,
            counts: CATALOGUE
                .iter()
                .zip(&self.counts)
                .map(|(m, c)| (m.id.to_string(), *c))
                .collect(),
            target: CATALOGUE
                .iter()
                .zip(&self.target)
                .filter(|(_, q)| **q > 0.0)
                .map(|(m, q)| (m.id.to_string(), *q))
                .collect(),
            total_variation: tv / 2.0,
            kl_divergence: kl,
            infeasible: self.ctx.infeasible_ids().into_iter().map(str::to_string).collect(),
        }
    }

    fn weight(&self, t: usize) -> f64 {
        let expected = self.target[t] * self.total as f64;
        let deficit = expected - self.counts[t] as f64;
        (self.gain * deficit / (expected + 1.0).sqrt()).clamp(-30.0, 30.0).exp()
    }

    fn name(&self, oi: usize) -> String {
        display_name(&self.ctx.spec.objects[oi].category)
    }

    fn options(&mut self) -> Vec<Opt> {
        let mut out = Vec::new();
        for (mi, m) in CATALOGUE.iter().enumerate() {
            if !m.from.contains(&self.state.posture) || !self.ctx.is_feasible(mi) {
                continue;
            }
            if m.category == MotionCategory::Stationary && self.last == Some(mi) {
                continue;
            }
            match m.target {
                Target::Walk { direction_deg } => self.walk_options(mi, m, direction_deg, &mut out),
                Target::Turn { degrees } => {
                    let mut next = self.state.clone();
                    next.heading_deg = (next.heading_deg + degrees as f32).rem_euclid(360.0);
                    out.push(self.opt(mi, None, None, None, m.templates[0].to_string(), next));
                }
                Target::Crawl => {
                    if self.state.hands.iter().all(Option::is_none)
                        && let Some(g) = self.free_goal(0.0, 0.5, 1.0)
                    {
                        let mut next = self.state.clone();
                        next.pos = g;
                        next.location = Location::Free;
                        let goal = [g[0], self.ctx.spec.floor_y, g[1]];
                        out.push(self.opt(mi, None, None, Some(goal), m.templates[0].into(), next));
                    }
                }
                Target::Body => self.body_option(mi, m, &mut out),
                Target::PickUp => self.pick_up_options(mi, m, &mut out),
                Target::PutDown => self.put_down_options(mi, m, &mut out),
                Target::Held(aff) => self.held_options(mi, m, aff, &mut out),
                Target::Static(aff) => self.static_options(mi, m, aff, &mut out),
            }
        }
        out
    }

    fn opt(
        &self,
        motion: usize,
        hand: Option<Hand>,
        object: Option<usize>,
        goal: Option<[f32; 3]>,
        text: String,
        next: ActorState,
    ) -> Opt {
        Opt { motion, hand, object, goal, text, next }
    }

    /// A lattice point `lo..hi` metres away in direction `dir_deg` relative to the heading,
    /// reachable and in line of sight; up to four tries.
    fn free_goal(&mut self, dir_deg: f32, lo: f32, hi: f32) -> Option<[f32; 2]> {
        let h = (self.state.heading_deg + dir_deg).to_radians();
        let p = self.state.pos;
        for _ in 0..4 {
            let d = lo + (hi - lo) * self.rng.unit() as f32;
            let q = [
                ((p[0] + d * h.sin()) / LATTICE_M).round() * LATTICE_M,
                ((p[1] + d * h.cos()) / LATTICE_M).round() * LATTICE_M,
            ];
            let y = self.ctx.spec.floor_y;
            if dist2(p, q) >= 0.3 * 0.3
                && self.ctx.is_reachable(q)
                && lingo_scene::path::line_of_sight(&self.ctx.map, [p[0], y, p[1]], [q[0], y, q[1]])
            {
                return Some(q);
            }
        }
        None
    }

    fn walk_options(&mut self, mi: usize, m: &MotionType, dir: i32, out: &mut Vec<Opt>) {
        // A free walk in the type's direction.
        let (lo, hi) = if dir == 180 { (0.5, 1.0) } else { (1.0, 2.5) };
        if let Some(g) = self.free_goal(dir as f32, lo, hi) {
            let mut next = self.state.clone();
            if dir != 180 {
                let v = [g[0] - next.pos[0], g[1] - next.pos[1]];
                next.heading_deg = v[0].atan2(v[1]).to_degrees().rem_euclid(360.0);
            }
            next.pos = g;
            next.location = Location::Free;
            let goal = [g[0], self.ctx.spec.floor_y, g[1]];
            out.push(self.opt(mi, None, None, Some(goal), m.templates[0].to_string(), next));
        }
        if dir == 180 {
            return;
        }
        // Walks to stand spots whose bearing falls in this type's sector.
        let current = match self.state.location {
            Location::Stand { spot } => Some(spot),
            _ => None,
        };
        for (si, s) in self.ctx.spots.iter().enumerate() {
            if Some(si) == current || dist2(s.pos, self.state.pos) < 0.3 * 0.3 {
                continue;
            }
            // A hand-held object's spots are only worth walking to while it rests at home.
            if let Some(home) = self.home[s.object]
                && self.state.objects[s.object] != Some(ObjectPlace::Resting { at: home })
            {
                continue;
            }
            let v = [s.pos[0] - self.state.pos[0], s.pos[1] - self.state.pos[1]];
            let bearing = (v[0].atan2(v[1]).to_degrees() - self.state.heading_deg + 540.0)
                .rem_euclid(360.0)
                - 180.0;
            let sector = if bearing.abs() <= 45.0 {
                0
            } else if bearing > 0.0 {
                45
            } else {
                -45
            };
            if sector != dir {
                continue;
            }
            let mut next = self.state.clone();
            next.pos = s.pos;
            next.heading_deg = s.heading_deg;
            next.location = Location::Stand { spot: si };
            let text = fill(m.templates[1], &self.name(s.object), "", "");
            let goal = [s.pos[0], self.ctx.spec.floor_y, s.pos[1]];
            out.push(self.opt(mi, None, Some(s.object), Some(goal), text, next));
        }
    }

    fn body_option(&self, mi: usize, m: &MotionType, out: &mut Vec<Opt>) {
        let mut next = self.state.clone();
        if let Some(p) = m.to {
            next.posture = p;
        }
        let seat = match self.state.location {
            Location::Seat { object, from_spot, .. } => Some((object, from_spot)),
            _ => None,
        };
        let mut object = None;
        let text = match (m.id, seat) {
            ("stand_up" | "get_up", Some((oi, from_spot))) => {
                let s = self.ctx.spots[from_spot];
                next.pos = s.pos;
                next.location = Location::Stand { spot: from_spot };
                object = Some(oi);
                fill(m.templates[m.templates.len() - 1], &self.name(oi), "", "")
            }
            ("maintain_sit" | "maintain_lie", Some((oi, _))) => {
                object = Some(oi);
                fill(m.templates[0], &self.name(oi), "", "")
            }
            (_, None) if m.templates[0].contains("{object}") => return,
            _ => m.templates[0].to_string(),
        };
        out.push(self.opt(mi, None, object, None, text, next));
    }

    fn free_hands(&self) -> Vec<Hand> {
        [Hand::Left, Hand::Right].into_iter().filter(|h| self.state.holding(*h).is_none()).collect()
    }

    fn pick_up_options(&self, mi: usize, m: &MotionType, out: &mut Vec<Opt>) {
        for (oi, o) in self.ctx.spec.objects.iter().enumerate() {
            let Some(ObjectPlace::Resting { at }) = self.state.objects[oi] else { continue };
            if !o.interactions.iter().any(|i| i.affordance == Affordance::PickUp)
                || dist2(self.state.pos, [at[0], at[2]]).sqrt() > HAND_REACH_M
            {
                continue;
            }
            for h in self.free_hands() {
                let mut next = self.state.clone();
                next.hands[slot(h)] = Some(oi);
                next.objects[oi] = Some(ObjectPlace::Held { hand: h });
                let text = fill(m.templates[0], &self.name(oi), hand_word(h), "");
                out.push(self.opt(mi, Some(h), Some(oi), Some(at), text, next));
            }
        }
    }

    fn put_down_options(&self, mi: usize, m: &MotionType, out: &mut Vec<Opt>) {
        for h in [Hand::Left, Hand::Right] {
            let Some(oi) = self.state.holding(h) else { continue };
            for s in &self.surfaces {
                let occupied = self.state.objects.iter().any(|p| match p {
                    Some(ObjectPlace::Resting { at }) => {
                        dist2([at[0], at[2]], [s.at[0], s.at[2]]) < 0.05 * 0.05
                            && (at[1] - s.at[1]).abs() < 0.1
                    }
                    _ => false,
                });
                if occupied || dist2(self.state.pos, [s.at[0], s.at[2]]).sqrt() > HAND_REACH_M {
                    continue;
                }
                let mut next = self.state.clone();
                next.hands[slot(h)] = None;
                next.objects[oi] = Some(ObjectPlace::Resting { at: s.at });
                let text = fill(m.templates[0], &self.name(oi), hand_word(h), &s.support);
                out.push(self.opt(mi, Some(h), Some(oi), Some(s.at), text, next));
            }
        }
    }

    fn held_options(&self, mi: usize, m: &MotionType, aff: Affordance, out: &mut Vec<Opt>) {
        for h in [Hand::Left, Hand::Right] {
            let Some(oi) = self.state.holding(h) else { continue };
            let o = &self.ctx.spec.objects[oi];
            if !o.interactions.iter().any(|i| i.affordance == aff) {
                continue;
            }
            if m.hands == HandNeed::Both && self.state.holding(other(h)).is_some() {
                continue;
            }
            let text = if aff == Affordance::TurnOn && o.category == "remote" {
                let device = self
                    .ctx
                    .spec
                    .offering(Affordance::Watch)
                    .next()
                    .map(|d| display_name(&d.category))
                    .unwrap_or_else(|| "TV".to_string());
                format!("turn on the {device} with the remote in the {} hand", hand_word(h))
            } else {
                fill(m.templates[0], &self.name(oi), hand_word(h), "")
            };
            out.push(self.opt(mi, Some(h), Some(oi), None, text, self.state.clone()));
        }
    }

    fn static_options(&self, mi: usize, m: &MotionType, aff: Affordance, out: &mut Vec<Opt>) {
        let Location::Stand { spot } = self.state.location else { return };
        let s = self.ctx.spots[spot];
        let o = &self.ctx.spec.objects[s.object];
        if o.mobility != Mobility::Static || !o.interactions.iter().any(|i| i.affordance == aff) {
            return;
        }
        let name = self.name(s.object);
        if matches!(aff, Affordance::Sit | Affordance::Lie) {
            for a in self.ctx.seats_from(spot, aff) {
                let mut next = self.state.clone();
                next.posture = m.to.unwrap_or(next.posture);
                next.pos = [a[0], a[2]];
                next.heading_deg = a[3];
                next.location = Location::Seat {
                    object: s.object,
                    anchor: [a[0], a[1], a[2]],
                    from_spot: spot,
                };
                let text = fill(m.templates[0], &name, "", "");
                out.push(self.opt(mi, None, Some(s.object), Some([a[0], a[1], a[2]]), text, next));
            }
            return;
        }
        let goal = Some([s.pos[0], self.ctx.spec.floor_y, s.pos[1]]);
        let free = self.free_hands();
        let hands: Vec<Option<Hand>> = match m.hands {
            HandNeed::None => vec![None],
            HandNeed::One => free.into_iter().map(Some).collect(),
            HandNeed::Both if free.len() == 2 => vec![None],
            HandNeed::Both => vec![],
        };
        for h in hands {
            let text = fill(m.templates[0], &name, h.map(hand_word).unwrap_or(""), "");
            out.push(self.opt(mi, h, Some(s.object), goal, text, self.state.clone()));
        }
    }
}

/// The first hand anchor of an object's pick-up interaction.
fn hand_anchor(o: &lingo_scene::spec::SceneObject) -> Option<[f32; 3]> {
    o.anchors(Affordance::PickUp, lingo_scene::spec::AnchorKind::Hand).next().map(|a| a.position)
}

/// The name of the static object under world point `p` (smallest footprint holding it),
/// or "floor".
fn support_of(ctx: &PlanContext, p: [f32; 3]) -> String {
    ctx.spec
        .objects
        .iter()
        .filter(|o| {
            o.mobility == Mobility::Static
                && o.aabb.min[0] <= p[0]
                && p[0] <= o.aabb.max[0]
                && o.aabb.min[2] <= p[2]
                && p[2] <= o.aabb.max[2]
                && o.aabb.min[1] < p[1]
        })
        .min_by(|a, b| {
            let area = |o: &&lingo_scene::spec::SceneObject| {
                (o.aabb.max[0] - o.aabb.min[0]) * (o.aabb.max[2] - o.aabb.min[2])
            };
            area(a).total_cmp(&area(b))
        })
        .map(|o| display_name(&o.category))
        .unwrap_or_else(|| "floor".to_string())
}

impl Planner for MarkovPlanner {
    fn next_instruction(&mut self) -> Option<Instruction> {
        self.step().map(|s| s.instruction)
    }

    fn upcoming(&self, n: usize) -> Vec<Instruction> {
        let mut ahead = self.clone();
        ahead.plan(n).into_iter().map(|s| s.instruction).collect()
    }
}
