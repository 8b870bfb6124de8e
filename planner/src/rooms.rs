//! Seeded random rooms for the simulated corpus: a layout drawn by
//! [`lingo_scene::compose_random`], composed from the furniture catalogue, and kept only
//! when it is walkable for the planner: every object that offers an interaction has a stand
//! spot reachable from the plan's start. An unwalkable draw is redrawn, a bounded number of
//! times.

use std::collections::BTreeMap;

use lingo_scene::compose::{ColouredMeshes, ComposeError, Layout, compose};
use lingo_scene::compose_random::random_layout;
use lingo_scene::furniture::{Catalog, CatalogError};
use lingo_scene::{InteractionSpec, Scene};

use crate::context::PlanContext;
use crate::rng::SplitMix64;

/// Why no random room could be made.
#[derive(Debug, thiserror::Error)]
pub enum RoomError {
    /// The catalogue lacks a model the rooms use, or a model did not load.
    #[error("room '{scene}': {source}")]
    Catalog {
        /// The room's id.
        scene: String,
        /// The catalogue's error.
        source: CatalogError,
    },
    /// Composing a drawn layout failed otherwise than by a refused placement (the catalogue,
    /// a model).
    #[error("room '{scene}': {source}")]
    Compose {
        /// The room's id.
        scene: String,
        /// The composer's error.
        source: ComposeError,
    },
    /// Every draw was unplaceable or unwalkable.
    #[error("room '{scene}': no walkable layout in {tries} draws (seed {seed}): {why}")]
    Unwalkable {
        /// The room's id.
        scene: String,
        /// The room's seed.
        seed: u64,
        /// Draws made.
        tries: usize,
        /// Why the draws were refused, each reason with its count.
        why: String,
    },
}

/// A composed, walkable random room.
#[derive(Debug, Clone)]
pub struct RandomRoom {
    /// The layout it was composed from (for `scene compose` and the record).
    pub layout: Layout,
    /// Its meshes with their colours.
    pub meshes: ColouredMeshes,
    /// Its interaction spec.
    pub spec: InteractionSpec,
    /// Draws it took (1: the first was kept).
    pub draws: usize,
}

/// Draws, composes and checks rooms named `scene` from `seed` until one is walkable, at most
/// `tries` times. The same catalogue, name and seed give the same room.
pub fn random_room(
    catalog: &Catalog,
    scene: &str,
    seed: u64,
    tries: usize,
) -> Result<RandomRoom, RoomError> {
    let mut rng = SplitMix64(seed);
    let mut refused: BTreeMap<String, usize> = BTreeMap::new();
    let mut refuse = |why: String| *refused.entry(why).or_default() += 1;
    for draw in 1..=tries {
        let drawn = random_layout(catalog, scene, &mut || rng.unit())
            .map_err(|source| RoomError::Catalog { scene: scene.into(), source })?;
        let Some(layout) = drawn else {
            refuse("a piece found no place".into());
            continue;
        };
        let (meshes, spec) = match compose(catalog, &layout, "the drawn layout") {
            Ok(room) => room,
            // A blocked anchor (a TV facing a wardrobe): a draw to refuse, not a failure.
            Err(ComposeError::Layout { field, what, .. }) => {
                refuse(format!("{field}: {what}"));
                continue;
            }
            Err(source) => return Err(RoomError::Compose { scene: scene.into(), source }),
        };
        match unwalkable_reason(&meshes, &spec) {
            None => return Ok(RandomRoom { layout, meshes, spec, draws: draw }),
            Some(why) => refuse(why),
        }
    }
    let why: Vec<String> = refused.iter().map(|(w, n)| format!("{n}x {w}")).collect();
    Err(RoomError::Unwalkable { scene: scene.into(), seed, tries, why: why.join("; ") })
}

/// Why a composed room is not walkable for the planner, or `None` when it is: every object
/// with an interaction has a stand spot reachable from the plan's start.
pub fn unwalkable_reason(meshes: &ColouredMeshes, spec: &InteractionSpec) -> Option<String> {
    let tris = meshes.iter().map(|(m, _)| m.clone()).collect();
    let scene = match Scene::from_parts(tris, spec.clone()) {
        Ok(s) => s,
        Err(e) => return Some(format!("the scene does not validate: {e}")),
    };
    let ctx = match PlanContext::new(&scene) {
        Ok(c) => c,
        Err(e) => return Some(format!("no plan start: {e}")),
    };
    let stranded: Vec<&str> = spec
        .objects
        .iter()
        .enumerate()
        .filter(|(oi, o)| !o.interactions.is_empty() && ctx.spots_of(*oi).next().is_none())
        .map(|(_, o)| o.id.as_str())
        .collect();
    if stranded.is_empty() {
        None
    } else {
        Some(format!("no reachable place to stand at {}", stranded.join(", ")))
    }
}
