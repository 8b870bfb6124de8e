//! The actor's state as the planner tracks it: posture, what each hand holds, and where the
//! actor is (free on the floor, at an object's stand spot, or on a seat or bed).

use lingo_schemas::Hand;
use serde::Serialize;

use crate::catalogue::Posture;

/// Where the actor is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Location {
    /// Somewhere on the floor, at no object.
    Free,
    /// At stand spot `spot` of [`crate::context::PlanContext::spots`], next to its object.
    Stand {
        /// Index of the stand spot.
        spot: usize,
    },
    /// Sitting or lying at a pelvis anchor of `object`, reached from stand spot `from_spot`.
    Seat {
        /// Index of the object in the spec.
        object: usize,
        /// The pelvis anchor, world frame.
        anchor: [f32; 3],
        /// The stand spot the actor came from and returns to on standing up.
        from_spot: usize,
    },
}

/// Where a hand-held object is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ObjectPlace {
    /// Resting at this world point (its hand anchor).
    Resting {
        /// World position of its hand anchor.
        at: [f32; 3],
    },
    /// In this hand.
    Held {
        /// The holding hand.
        hand: Hand,
    },
}

/// The actor's state between two instructions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActorState {
    /// Body posture.
    pub posture: Posture,
    /// Object index held by the left and the right hand.
    pub hands: [Option<usize>; 2],
    /// Where the actor is.
    pub location: Location,
    /// Pelvis position over the floor (x, z); on a seat, the pelvis anchor's (x, z).
    pub pos: [f32; 2],
    /// Facing direction, degrees about +Y (0 = +Z, 90 = +X).
    pub heading_deg: f32,
    /// Where each spec object is; `None` for static objects.
    pub objects: Vec<Option<ObjectPlace>>,
}

/// Slot of a hand in [`ActorState::hands`].
pub fn slot(hand: Hand) -> usize {
    match hand {
        Hand::Left => 0,
        Hand::Right => 1,
    }
}

/// The other hand.
pub fn other(hand: Hand) -> Hand {
    match hand {
        Hand::Left => Hand::Right,
        Hand::Right => Hand::Left,
    }
}

/// `left` or `right`, as instructions say it.
pub fn hand_word(hand: Hand) -> &'static str {
    match hand {
        Hand::Left => "left",
        Hand::Right => "right",
    }
}

impl ActorState {
    /// What `hand` holds.
    pub fn holding(&self, hand: Hand) -> Option<usize> {
        self.hands[slot(hand)]
    }

    /// The hand holding object `oi`, if any.
    pub fn hand_of(&self, oi: usize) -> Option<Hand> {
        [Hand::Left, Hand::Right].into_iter().find(|h| self.holding(*h) == Some(oi))
    }
}
