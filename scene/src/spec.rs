//! The scene interaction spec: which objects a scene holds, what each affords, and where.
//!
//! Stored as JSON beside the scene mesh (`<scene>.spec.json`). The planner picks instructions
//! from it, the consoles list its objects, post-processing binds hand-held objects by id, and
//! synthesis takes goals from its anchors. All positions are in the scene's world frame
//! (Y up, metres); headings are degrees about +Y, 0 facing +Z, 90 facing +X.

use serde::{Deserialize, Serialize};

use crate::mesh::Aabb;

/// Version of the spec format written by this build.
pub const SPEC_VERSION: u32 = 1;

/// The whole spec of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InteractionSpec {
    /// Format version, [`SPEC_VERSION`] when written by this build.
    pub version: u32,
    /// Scene id, used in store partitions (`scene=<id>`).
    pub scene: String,
    /// The region the actor may occupy; everything outside it counts as occupied.
    pub bounds: Aabb,
    /// Floor height, metres.
    #[serde(default)]
    pub floor_y: f32,
    /// Objects of the scene.
    pub objects: Vec<SceneObject>,
}

/// Whether an object stays put or travels with a hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mobility {
    /// Furniture and fixtures: sofa, bed, table, TV.
    Static,
    /// Small objects that can be picked up: cup, phone.
    HandHeld,
}

/// One object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Unique id within the scene, e.g. `sofa_0`.
    pub id: String,
    /// Category, e.g. `sofa`, `cup`; matched by the planner's catalogue.
    pub category: String,
    /// Names of the meshes (glTF nodes) that make up this object.
    pub meshes: Vec<String>,
    /// Static or hand-held.
    pub mobility: Mobility,
    /// World-frame bounding box of the object's meshes.
    pub aabb: Aabb,
    /// What the object affords, with anchors for each.
    pub interactions: Vec<Interaction>,
}

/// What an object affords. Names follow the motion types of the LINGO paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Affordance {
    /// Sit on it (pelvis anchor).
    Sit,
    /// Lie on it (pelvis anchor).
    Lie,
    /// Pick it up (hand anchor on the object).
    PickUp,
    /// Put a hand-held object down on it (hand anchor on a surface).
    PutDown,
    /// Watch it (stand or sit facing it), e.g. a TV.
    Watch,
    /// Type on it (keyboard, laptop on a table).
    Type,
    /// Play it (piano, drums, guitar, game pad).
    Play,
    /// Kick it.
    Kick,
    /// Punch it.
    Punch,
    /// Wash at it (washbasin).
    Wash,
    /// Take a shower in it.
    Shower,
    /// Rotate it (a knob, a wheel).
    Rotate,
    /// Drink from it (hand-held).
    Drink,
    /// Eat from it (hand-held).
    Eat,
    /// Talk on it (phone).
    TalkOn,
    /// Take a photo with it (phone, camera).
    TakePhoto,
    /// Turn it on (phone, lamp, TV).
    TurnOn,
    /// Read it (book, phone).
    Read,
    /// Write with or on it.
    Write,
    /// Listen to music with it (headphones, phone).
    ListenToMusic,
    /// Brush teeth with it.
    BrushTeeth,
    /// Toss it.
    Toss,
    /// Swing it.
    Swing,
    /// Wave it.
    Wave,
}

/// One affordance of an object and where it happens.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    /// What is done.
    pub affordance: Affordance,
    /// Where: one or more alternative anchors (e.g. the three seats of a sofa).
    pub anchors: Vec<Anchor>,
}

/// Which body part an anchor places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnchorKind {
    /// Pelvis position during the interaction (sitting, lying): the scene-interaction goal.
    Pelvis,
    /// Index-finger target of a reach (grasp or put down): the hand goal.
    Hand,
    /// Where to stand (pelvis over the floor) before or during the interaction.
    Stand,
}

/// A goal location on an object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchor {
    /// Which body part the anchor places.
    pub kind: AnchorKind,
    /// World-frame position, metres.
    pub position: [f32; 3],
    /// Facing direction of the body at the anchor, degrees about +Y (0 = +Z), if it matters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f32>,
}

impl InteractionSpec {
    /// The object with this id.
    pub fn object(&self, id: &str) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Objects that offer `affordance`.
    pub fn offering(&self, affordance: Affordance) -> impl Iterator<Item = &SceneObject> {
        self.objects
            .iter()
            .filter(move |o| o.interactions.iter().any(|i| i.affordance == affordance))
    }
}

impl SceneObject {
    /// Anchors of `kind` for `affordance`, in spec order.
    pub fn anchors(
        &self,
        affordance: Affordance,
        kind: AnchorKind,
    ) -> impl Iterator<Item = &Anchor> {
        self.interactions
            .iter()
            .filter(move |i| i.affordance == affordance)
            .flat_map(|i| i.anchors.iter())
            .filter(move |a| a.kind == kind)
    }
}
