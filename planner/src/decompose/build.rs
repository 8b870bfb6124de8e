//! Stages from clauses. The actor's state (where it stands or sits, its posture, what each hand
//! holds, what it has turned on) is carried from clause to clause, so that a walk is inserted
//! only when a target is out of reach and never twice to the same place, a held object is not
//! picked up again, and a seated or lying actor stands up before it walks.

use lingo_scene::spec::{Affordance, AnchorKind, InteractionSpec, Mobility, SceneObject};
use lingo_schemas::Hand;

use super::parse::{Act, Clause, HandSpec};
use super::{
    DecomposeError, Stage, StageCategory, affordance_name, both_hands, f64x3, facing_seat,
    hand_anchor, hdist, offers, phrase, stand_near, support,
};
use crate::catalogue::{CATALOGUE, Posture, Target, display_name};
use crate::context::HAND_REACH_M;
use crate::state::{hand_word, slot};

/// The stage list under construction and the actor's state after its last stage.
pub(crate) struct Builder<'a> {
    spec: &'a InteractionSpec,
    text: &'a str,
    stages: Vec<Stage>,
    /// `None` until a stage sets it (the start counts as standing).
    posture: Option<Posture>,
    /// The seat or bed and its pelvis anchor, while sitting or lying.
    seat: Option<(&'a SceneObject, [f32; 3])>,
    /// The object the actor stands at (or sits on).
    at: Option<&'a SceneObject>,
    /// The pelvis position (a stand anchor, a pelvis anchor), when known.
    pos: Option<[f32; 3]>,
    /// What the left and the right hand hold.
    held: [Option<&'a SceneObject>; 2],
    /// Index of the last stage when it is a walk the text asked for: a following stage that
    /// uses the place may move its goal to the stand spot it needs.
    explicit_walk: Option<usize>,
    /// Objects of the stages so far, oldest first (for "it").
    history: Vec<&'a SceneObject>,
    /// Ids of the devices turned on.
    on: Vec<String>,
}

/// What a stage is, besides its text.
struct StageKind<'a> {
    category: StageCategory,
    hand: Option<Hand>,
    object: Option<&'a SceneObject>,
    goal: Option<[f32; 3]>,
    affordance: Option<Affordance>,
}

impl<'a> StageKind<'a> {
    fn new(category: StageCategory, object: Option<&'a SceneObject>) -> Self {
        StageKind { category, hand: None, object, goal: None, affordance: None }
    }
    fn hand(mut self, hand: Option<Hand>) -> Self {
        self.hand = hand;
        self
    }
    fn goal(mut self, goal: Option<[f32; 3]>) -> Self {
        self.goal = goal;
        self
    }
    fn affordance(mut self, affordance: Affordance) -> Self {
        self.affordance = Some(affordance);
        self
    }
}

/// The rank of a category among the catalogue's typical objects for an affordance (sofa
/// before chair before bed for sitting), `usize::MAX` when the catalogue does not list it.
fn category_rank(category: &str, aff: Option<Affordance>) -> usize {
    let Some(aff) = aff else { return usize::MAX };
    CATALOGUE
        .iter()
        .filter(|m| match m.target {
            Target::Static(a) | Target::Held(a) => a == aff,
            Target::PickUp => aff == Affordance::PickUp,
            Target::PutDown => aff == Affordance::PutDown,
            _ => false,
        })
        .filter_map(|m| m.categories.iter().position(|c| *c == category))
        .min()
        .unwrap_or(usize::MAX)
}

impl<'a> Builder<'a> {
    /// An empty plan for `text` in `spec`, the actor standing somewhere, hands free.
    pub(crate) fn new(text: &'a str, spec: &'a InteractionSpec) -> Self {
        Builder {
            spec,
            text,
            stages: Vec::new(),
            posture: None,
            seat: None,
            at: None,
            pos: None,
            held: [None, None],
            explicit_walk: None,
            history: Vec::new(),
            on: Vec::new(),
        }
    }

    /// The stages so far.
    pub(crate) fn finish(self) -> Vec<Stage> {
        self.stages
    }

    fn push(&mut self, step: String, k: StageKind<'a>) {
        let step_id = self.stages.len() as u32 + 1;
        if let Some(o) = k.object {
            self.history.push(o);
        }
        self.explicit_walk = None;
        self.stages.push(Stage {
            step,
            step_id,
            category: k.category,
            hand: k.hand,
            object: k.object.map(|o| o.id.clone()),
            goal: k.goal.map(f64x3),
            affordance: k.affordance,
        });
    }

    /// Adds the stages of one clause.
    pub(crate) fn clause(&mut self, c: &Clause<'a>) -> Result<(), DecomposeError> {
        match c.act {
            Act::Walk | Act::Stand => {
                let o = self.target(c, |_| true, None, "place to walk to")?;
                self.walk_to(o);
            }
            Act::StandUp => self.stand_up(),
            Act::Move(text) => {
                self.leave_seat();
                self.push(text.to_string(), StageKind::new(StageCategory::Locomotion, None));
                (self.at, self.pos) = (None, None);
            }
            Act::Do(Affordance::PickUp) => {
                let pick = |o: &SceneObject| is_held_kind(o) && offers(o, Affordance::PickUp);
                let what = "hand-held object to pick up";
                let o = self.target(c, pick, Some(Affordance::PickUp), what)?;
                self.grasp(o, c.hand)?;
            }
            Act::Do(Affordance::PutDown) => self.release(c)?,
            Act::Do(aff @ (Affordance::Sit | Affordance::Lie)) => {
                let what =
                    if aff == Affordance::Sit { "object to sit on" } else { "object to lie on" };
                let seat = |o: &SceneObject| o.mobility == Mobility::Static && offers(o, aff);
                let o = self.target(c, seat, Some(aff), what)?;
                self.settle(o, aff, None);
            }
            Act::Do(Affordance::Watch) => self.watch(c)?,
            Act::Do(Affordance::TurnOn) => self.turn_on(c)?,
            Act::Do(aff) => {
                let what = format!("object to {}", affordance_name(aff).replace('_', " "));
                let o = self.target(c, |o| offers(o, aff), Some(aff), &what)?;
                if is_held_kind(o) {
                    self.use_held(o, aff, c.hand)?;
                } else {
                    self.use_static(o, aff, c.hand);
                }
            }
        }
        Ok(())
    }

    /// The object a clause acts on: the first it names that fits; else (when it names none
    /// that fits, and none the scene lacks) a held object, the one the actor is at, the last
    /// one for "it", and finally the best of the scene (see [`Builder::best`]).
    fn target(
        &self,
        c: &Clause<'a>,
        fits: impl Fn(&SceneObject) -> bool,
        aff: Option<Affordance>,
        what: &str,
    ) -> Result<&'a SceneObject, DecomposeError> {
        for m in &c.mentions {
            let ok: Vec<&SceneObject> = m.objects.iter().copied().filter(|o| fits(o)).collect();
            if let Some(o) = self.best(ok, aff) {
                return Ok(o);
            }
        }
        if let Some(o) = c.mentions.iter().find_map(|m| m.objects.first())
            && let Some(a) = aff
        {
            return Err(self.not_afforded(o, a));
        }
        if let Some(m) = c.mentions.iter().find(|m| m.objects.is_empty()) {
            return Err(self.no_object(&m.name));
        }
        let held = self.held.iter().flatten().copied().find(|o| fits(o));
        let here = self.at.filter(|o| fits(o));
        let before = || self.history.iter().rev().copied().find(|o| fits(o));
        let back = if c.pronoun { before() } else { None };
        if let Some(o) = held.or(here).or(back) {
            return Ok(o);
        }
        let all = self.spec.objects.iter().filter(|o| fits(o)).collect();
        self.best(all, aff).ok_or_else(|| self.no_object(what))
    }

    /// The candidate to prefer: held, then at hand where the actor stands, then the nearest,
    /// then by the catalogue's order of categories, then by spec order.
    fn best(
        &self,
        cands: Vec<&'a SceneObject>,
        aff: Option<Affordance>,
    ) -> Option<&'a SceneObject> {
        if let Some(o) = cands.iter().find(|o| self.hand_of(o).is_some()) {
            return Some(o);
        }
        if let Some(at) = self.at
            && let Some(o) = cands
                .iter()
                .find(|o| o.id == at.id || support(self.spec, o).is_some_and(|s| s.id == at.id))
        {
            return Some(o);
        }
        match self.pos {
            Some(p) => cands
                .into_iter()
                .min_by(|a, b| hdist(a.aabb.center(), p).total_cmp(&hdist(b.aabb.center(), p))),
            None => cands.into_iter().min_by_key(|o| category_rank(&o.category, aff)),
        }
    }

    fn no_object(&self, what: &str) -> DecomposeError {
        DecomposeError::NoObject {
            text: self.text.into(),
            scene: self.spec.scene.clone(),
            what: what.into(),
        }
    }

    fn not_afforded(&self, o: &SceneObject, aff: Affordance) -> DecomposeError {
        DecomposeError::NotAfforded {
            text: self.text.into(),
            object: o.id.clone(),
            affordance: affordance_name(aff),
        }
    }

    fn seated(&self) -> bool {
        matches!(self.posture, Some(Posture::Sitting | Posture::Lying))
    }

    /// Whether the actor stands at `o` (or at the object `o` rests on).
    fn standing_at(&self, o: &SceneObject) -> bool {
        !self.seated()
            && self.at.is_some_and(|at| {
                at.id == o.id || support(self.spec, o).is_some_and(|s| s.id == at.id)
            })
    }

    fn hand_of(&self, o: &SceneObject) -> Option<Hand> {
        [Hand::Left, Hand::Right]
            .into_iter()
            .find(|h| self.held[slot(*h)].is_some_and(|x| x.id == o.id))
    }

    /// Stands up from a seat or gets up from a bed, if on one.
    fn leave_seat(&mut self) {
        let Some((o, pelvis)) = self.seat.take() else { return };
        let name = display_name(&o.category);
        let verb = if self.posture == Some(Posture::Lying) { "get up" } else { "stand up" };
        let goal = stand_near(o, pelvis);
        let k = StageKind::new(StageCategory::Interaction, Some(o)).goal(goal);
        self.push(format!("{verb} from the {name}"), k);
        self.posture = Some(Posture::Standing);
        self.pos = goal.or(self.pos);
        self.at = Some(o);
    }

    fn stand_up(&mut self) {
        if self.seated() {
            self.leave_seat();
        } else if self.posture.is_none() {
            self.push("stand up".into(), StageKind::new(StageCategory::Interaction, None));
            self.posture = Some(Posture::Standing);
        }
    }

    /// A walk stage to `o` ending at `goal`.
    fn walk(&mut self, o: &'a SceneObject, text: String, goal: Option<[f32; 3]>) {
        self.leave_seat();
        self.push(text, StageKind::new(StageCategory::Locomotion, Some(o)).goal(goal));
        self.posture = Some(Posture::Standing);
        self.at = Some(o);
        self.pos = goal.or(Some(o.aabb.center()));
    }

    /// A walk the text asks for; none when the actor already stands there.
    fn walk_to(&mut self, o: &'a SceneObject) {
        if !self.seated() && self.at.is_some_and(|at| at.id == o.id) {
            return;
        }
        let goal = if is_held_kind(o) {
            self.stand_for(o)
        } else {
            stand_near(o, self.pos.unwrap_or(o.aabb.center()))
        };
        self.walk(o, format!("walk to the {}", display_name(&o.category)), goal);
        self.explicit_walk = Some(self.stages.len() - 1);
    }

    /// Makes sure the actor stands at `o`: moves the goal of a walk the text asked for to
    /// `stand`, or walks there.
    fn approach(&mut self, o: &'a SceneObject, stand: Option<[f32; 3]>, text: String) {
        if self.standing_at(o) {
            self.refine(stand);
        } else {
            self.walk(o, text, stand);
        }
    }

    fn refine(&mut self, stand: Option<[f32; 3]>) {
        if let (Some(i), Some(g)) = (self.explicit_walk, stand) {
            self.stages[i].goal = Some(f64x3(g));
            self.pos = Some(g);
        }
    }

    /// Where to stand to reach hand-held `o`: its pick-up stand anchor (or its support's)
    /// nearest its hand anchor.
    fn stand_for(&self, o: &SceneObject) -> Option<[f32; 3]> {
        let at = hand_anchor(o);
        o.anchors(Affordance::PickUp, AnchorKind::Stand)
            .map(|a| a.position)
            .min_by(|a, b| hdist(*a, at).total_cmp(&hdist(*b, at)))
            .or_else(|| support(self.spec, o).and_then(|p| stand_near(p, at)))
    }

    /// The hand for grasping `o`: the stated one, else a free one (left first).
    fn free_hand(&self, o: &SceneObject, want: Option<HandSpec>) -> Result<Hand, DecomposeError> {
        let free = |h: Hand| self.held[slot(h)].is_none();
        let hand = match want {
            Some(HandSpec::One(h)) => Some(h).filter(|h| free(*h)),
            _ => [Hand::Left, Hand::Right].into_iter().find(|h| free(*h)),
        };
        hand.ok_or_else(|| DecomposeError::NoFreeHand {
            text: self.text.into(),
            object: o.id.clone(),
            hand: match want {
                Some(HandSpec::One(h)) => hand_word(h).to_string(),
                _ => "either".into(),
            },
        })
    }

    /// Picks up hand-held `o` (walking to it first when out of reach), unless it is held;
    /// returns the hand that holds it.
    fn grasp(
        &mut self,
        o: &'a SceneObject,
        want: Option<HandSpec>,
    ) -> Result<Hand, DecomposeError> {
        if let Some(h) = self.hand_of(o) {
            return Ok(h);
        }
        let hand = self.free_hand(o, want)?;
        let at = hand_anchor(o);
        let reach = self.pos.is_some_and(|p| hdist(p, at) <= HAND_REACH_M);
        if self.standing_at(o) {
            self.refine(self.stand_for(o));
        } else if !reach {
            let place = support(self.spec, o).unwrap_or(o);
            let text = format!("walk to the {}", display_name(&place.category));
            self.walk(place, text, self.stand_for(o));
        }
        let text = format!("pick up {} with {} hand", display_name(&o.category), hand_word(hand));
        let k = StageKind::new(StageCategory::Grasp, Some(o))
            .hand(Some(hand))
            .goal(Some(at))
            .affordance(Affordance::PickUp);
        self.push(text, k);
        self.held[slot(hand)] = Some(o);
        Ok(hand)
    }

    /// Sits or lies down on `o` at its pelvis anchor nearest `near` (else nearest the actor),
    /// standing up from another seat and walking there first when needed.
    fn settle(&mut self, o: &'a SceneObject, aff: Affordance, near: Option<[f32; 3]>) {
        let posture = if aff == Affordance::Lie { Posture::Lying } else { Posture::Sitting };
        let on_it = self.seat.is_some_and(|(s, _)| s.id == o.id);
        if on_it && self.posture == Some(posture) {
            return;
        }
        let mut seats: Vec<[f32; 3]> =
            o.anchors(aff, AnchorKind::Pelvis).map(|a| a.position).collect();
        if let Some(n) = near.or(self.pos) {
            seats.sort_by(|a, b| hdist(*a, n).total_cmp(&hdist(*b, n)));
        }
        let seat = seats.first().copied();
        let name = display_name(&o.category);
        if !on_it {
            self.leave_seat();
            self.approach(o, seat.and_then(|s| stand_near(o, s)), format!("walk to the {name}"));
        }
        let k = StageKind::new(StageCategory::Interaction, Some(o)).goal(seat).affordance(aff);
        self.push(phrase(aff, &name), k);
        self.posture = Some(posture);
        self.seat = Some((o, seat.unwrap_or(o.aabb.center())));
        self.pos = seat.or(self.pos);
        self.at = Some(o);
    }

    /// Uses hand-held `o` (picking it up first unless held).
    fn use_held(
        &mut self,
        o: &'a SceneObject,
        aff: Affordance,
        want: Option<HandSpec>,
    ) -> Result<(), DecomposeError> {
        let hand = self.grasp(o, want)?;
        let p = phrase(aff, &display_name(&o.category));
        let k = StageKind::new(StageCategory::Interaction, Some(o)).affordance(aff);
        if both_hands(aff) {
            self.push(format!("{p} with both hands"), k);
        } else {
            self.push(format!("{p} with {} hand", hand_word(hand)), k.hand(Some(hand)));
        }
        Ok(())
    }

    /// Uses static `o` from its stand anchor (walking there unless at it).
    fn use_static(&mut self, o: &'a SceneObject, aff: Affordance, want: Option<HandSpec>) {
        let name = display_name(&o.category);
        self.approach(o, stand_near(o, o.aabb.center()), format!("walk to the {name}"));
        let p = phrase(aff, &name);
        let k = StageKind::new(StageCategory::Interaction, Some(o)).affordance(aff);
        if matches!(aff, Affordance::Rotate | Affordance::Punch) {
            let hand = match want {
                Some(HandSpec::One(h)) => h,
                _ => Hand::Left,
            };
            self.push(format!("{p} with {} hand", hand_word(hand)), k.hand(Some(hand)));
        } else {
            self.push(p, k);
        }
    }

    /// The hand-held object a clause turns on with (held, named, or the scene's), and the
    /// device it turns on (a static object it names, else the tool itself).
    fn turn_on(&mut self, c: &Clause<'a>) -> Result<(), DecomposeError> {
        let fits = |o: &SceneObject| is_held_kind(o) && offers(o, Affordance::TurnOn);
        let named = |f: &dyn Fn(&SceneObject) -> bool| {
            c.mentions.iter().flat_map(|m| m.objects.iter().copied()).find(|o| f(o))
        };
        if let Some(m) = c.mentions.iter().find(|m| m.objects.is_empty()) {
            return Err(self.no_object(&m.name));
        }
        let tool = named(&fits)
            .or_else(|| self.held.iter().flatten().copied().find(|o| fits(o)))
            .or_else(|| self.best(self.spec.objects.iter().filter(|o| fits(o)).collect(), None))
            .ok_or_else(|| {
                self.no_object("hand-held object to turn on (a 'turn_on' affordance)")
            })?;
        let device = named(&|o: &SceneObject| o.mobility == Mobility::Static).unwrap_or(tool);
        let hand = self.grasp(tool, c.hand)?;
        self.switch_on(device, hand);
        Ok(())
    }

    fn switch_on(&mut self, device: &'a SceneObject, hand: Hand) {
        let name = display_name(&device.category);
        let k = StageKind::new(StageCategory::Interaction, Some(device))
            .hand(Some(hand))
            .affordance(Affordance::TurnOn);
        self.push(format!("turn on {name} with {} hand", hand_word(hand)), k);
        self.on.push(device.id.clone());
    }

    /// Watching, as the paper's example has it: sit down on a seat facing the device (unless
    /// told to stand), pick up its remote (before sitting when the seat is out of its reach),
    /// turn the device on, and watch.
    fn watch(&mut self, c: &Clause<'a>) -> Result<(), DecomposeError> {
        let what = "object to watch (a 'watch' affordance)";
        let device =
            self.target(c, |o| offers(o, Affordance::Watch), Some(Affordance::Watch), what)?;
        let remote = self.held.iter().flatten().copied().find(|o| offers(o, Affordance::TurnOn));
        let remote = remote.or_else(|| {
            self.spec.objects.iter().find(|o| {
                is_held_kind(o) && offers(o, Affordance::TurnOn) && o.category == "remote"
            })
        });
        let sits = |o: &SceneObject| o.mobility == Mobility::Static && offers(o, Affordance::Sit);
        let named_seat =
            c.mentions.iter().flat_map(|m| m.objects.iter().copied()).find(|o| sits(o));
        // Stay on the seat the actor sits on (not on a bed it lies on).
        let current = self.seat.filter(|(s, _)| self.posture == Some(Posture::Sitting) && sits(s));
        let current = current.map(|(s, _)| s);
        let seat = named_seat
            .or(current)
            .or_else(|| facing_seat(self.spec, device, remote.map(hand_anchor)))
            .filter(|_| !c.standing);
        match seat {
            Some(seat) => self.watch_seated(seat, remote, c.hand)?,
            None => {
                if let Some(r) = remote {
                    self.grasp(r, c.hand)?;
                }
                let stand = device.anchors(Affordance::Watch, AnchorKind::Stand).next();
                let name = display_name(&device.category);
                let text = format!("walk to the front of the {name}");
                self.approach(device, stand.map(|a| a.position), text);
            }
        }
        if let Some(h) = remote.and_then(|r| self.hand_of(r))
            && !self.on.contains(&device.id)
        {
            self.switch_on(device, h);
        }
        let name = display_name(&device.category);
        let k =
            StageKind::new(StageCategory::Interaction, Some(device)).affordance(Affordance::Watch);
        self.push(phrase(Affordance::Watch, &name), k);
        Ok(())
    }

    fn watch_seated(
        &mut self,
        seat: &'a SceneObject,
        remote: Option<&'a SceneObject>,
        want: Option<HandSpec>,
    ) -> Result<(), DecomposeError> {
        let near = remote.filter(|r| self.hand_of(r).is_none()).map(hand_anchor);
        let on_it = self.seat.filter(|(s, _)| s.id == seat.id).map(|(_, p)| p);
        let seat_pos = on_it.or_else(|| {
            let n = near?;
            seat.anchors(Affordance::Sit, AnchorKind::Pelvis)
                .map(|a| a.position)
                .min_by(|a, b| hdist(*a, n).total_cmp(&hdist(*b, n)))
        });
        let reachable = match (near, seat_pos) {
            (Some(n), Some(s)) => hdist(n, s) <= HAND_REACH_M,
            (Some(_), None) => false,
            (None, _) => true,
        };
        if let (Some(r), false) = (remote, reachable) {
            self.grasp(r, want)?;
        }
        self.settle(seat, Affordance::Sit, near);
        if let Some(r) = remote {
            self.grasp(r, want)?;
        }
        Ok(())
    }

    /// Puts a held object down on a surface (picking it up first when it is not held).
    fn release(&mut self, c: &Clause<'a>) -> Result<(), DecomposeError> {
        let o = self.released_object(c)?;
        let home = support(self.spec, o);
        let hand = self.grasp(o, c.hand)?;
        let surface = self.surface(c)?;
        let pos = self.pos;
        let spot = if home.is_some_and(|h| h.id == surface.id) {
            Some(hand_anchor(o))
        } else {
            let spots = surface.anchors(Affordance::PutDown, AnchorKind::Hand).map(|a| a.position);
            match pos {
                Some(p) => spots.min_by(|a, b| hdist(*a, p).total_cmp(&hdist(*b, p))),
                None => surface
                    .anchors(Affordance::PutDown, AnchorKind::Hand)
                    .next()
                    .map(|a| a.position),
            }
        };
        let reach = match (pos, spot) {
            (Some(p), Some(s)) => hdist(p, s) <= HAND_REACH_M,
            _ => false,
        };
        let sname = display_name(&surface.category);
        if self.standing_at(surface) || !reach {
            let stand = spot.and_then(|s| stand_near(surface, s));
            self.approach(surface, stand, format!("walk to the {sname}"));
        }
        let oname = display_name(&o.category);
        let text = format!("put down {oname} on the {sname} with {} hand", hand_word(hand));
        let k = StageKind::new(StageCategory::Release, Some(o))
            .hand(Some(hand))
            .goal(spot)
            .affordance(Affordance::PutDown);
        self.push(text, k);
        self.held[slot(hand)] = None;
        Ok(())
    }

    /// What a put-down clause puts down: a hand-held object it names, else the one held (in
    /// the stated hand), else the last one for "it", else the scene's.
    fn released_object(&self, c: &Clause<'a>) -> Result<&'a SceneObject, DecomposeError> {
        let pick = |o: &SceneObject| is_held_kind(o) && offers(o, Affordance::PickUp);
        for m in &c.mentions {
            let ok = m.objects.iter().copied().filter(|o| pick(o)).collect();
            if let Some(o) = self.best(ok, None) {
                return Ok(o);
            }
        }
        if let Some(o) = c.mentions.iter().flat_map(|m| &m.objects).find(|o| is_held_kind(o)) {
            return Err(self.not_afforded(o, Affordance::PickUp));
        }
        let stated = match c.hand {
            Some(HandSpec::One(h)) => self.held[slot(h)],
            _ => None,
        };
        let held = stated.or_else(|| self.held.iter().flatten().copied().next());
        let back = || self.history.iter().rev().copied().find(|o| pick(o));
        let all = || self.best(self.spec.objects.iter().filter(|o| pick(o)).collect(), None);
        held.or_else(back)
            .or_else(all)
            .ok_or_else(|| self.no_object("hand-held object to put down"))
    }

    /// Where a put-down clause puts things: a static object it names, else the surface
    /// nearest the actor.
    fn surface(&self, c: &Clause<'a>) -> Result<&'a SceneObject, DecomposeError> {
        let fits =
            |o: &SceneObject| o.mobility == Mobility::Static && offers(o, Affordance::PutDown);
        let statics = c.mentions.iter().flat_map(|m| &m.objects).copied();
        if let Some(o) = statics.clone().find(|o| fits(o)) {
            return Ok(o);
        }
        if let Some(o) = statics.clone().find(|o| o.mobility == Mobility::Static) {
            return Err(self.not_afforded(o, Affordance::PutDown));
        }
        if let Some(m) = c.mentions.iter().find(|m| m.objects.is_empty()) {
            return Err(self.no_object(&m.name));
        }
        let all = self.spec.objects.iter().filter(|o| fits(o)).collect();
        self.best(all, Some(Affordance::PutDown))
            .ok_or_else(|| self.no_object("surface to put things down on"))
    }
}

fn is_held_kind(o: &SceneObject) -> bool {
    o.mobility == Mobility::HandHeld
}
