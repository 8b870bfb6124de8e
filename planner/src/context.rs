//! What the planner knows about a scene: its spec, the walkable map, the floor region
//! reachable from the start, and the stand spots of each object that lie in it.
//!
//! Reachability is the 4-connected component of walkable cells that holds the start cell.
//! A 4-connected path is also a path for the 8-connected A* of `lingo_scene::path`, so every
//! goal the planner emits on the floor is one `find_path` finds.

use std::collections::VecDeque;

use lingo_scene::scene::Scene;
use lingo_scene::spec::{Affordance, AnchorKind, InteractionSpec, Mobility};
use lingo_scene::walkable::{WalkableMap, WalkableParams};

use crate::catalogue::{CATALOGUE, MotionType, Target};

/// Cell edge of the occupancy grid the planner's walkable map is built from, metres.
pub const GRID_CELL_M: f32 = 0.02;
/// Largest distance a stand anchor is moved to reach a walkable cell, metres.
pub const SNAP_RADIUS_M: f32 = 0.5;
/// Horizontal reach from the pelvis to a hand target (grasp, put down), metres.
pub const HAND_REACH_M: f32 = 0.8;
/// Horizontal distance from a stand spot to a pelvis anchor it may sit or lie down on, metres.
pub const PELVIS_REACH_M: f32 = 1.2;
/// Free walks and crawls end on a lattice of this spacing (a finite set of goals), metres.
pub const LATTICE_M: f32 = 0.25;

/// Errors preparing a scene for planning.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    /// The occupancy grid could not be built.
    #[error("scene '{scene}': occupancy grid: {source}")]
    Grid {
        /// Scene id.
        scene: String,
        /// The scene error.
        source: lingo_scene::error::SceneError,
    },
    /// No walkable floor near the requested start.
    #[error("scene '{scene}': no walkable floor within 3 m of the start {start:?}")]
    NoStart {
        /// Scene id.
        scene: String,
        /// The start asked for, (x, z).
        start: [f32; 2],
    },
}

/// A reachable place to stand next to an object, facing it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandSpot {
    /// Index of the object in the spec.
    pub object: usize,
    /// Walkable floor point (x, z), the anchor snapped to the nearest walkable cell centre.
    pub pos: [f32; 2],
    /// Facing direction at the spot, degrees about +Y (0 = +Z).
    pub heading_deg: f32,
}

/// A scene prepared for planning; shared by the planners of many seeds.
#[derive(Debug, Clone)]
pub struct PlanContext {
    /// The interaction spec.
    pub spec: InteractionSpec,
    /// The walkable map (occupancy grid of [`GRID_CELL_M`], default body parameters).
    pub map: WalkableMap,
    /// Start point of every plan, (x, z), a walkable cell centre.
    pub start: [f32; 2],
    /// Stand spots inside the reachable region.
    pub spots: Vec<StandSpot>,
    reachable: Vec<bool>,
    feasible: Vec<bool>,
}

impl PlanContext {
    /// Builds the walkable map of `scene` and prepares it, starting near the centre of the
    /// scene bounds.
    pub fn new(scene: &Scene) -> Result<PlanContext, ContextError> {
        let grid = scene
            .static_occupancy_grid(GRID_CELL_M)
            .map_err(|source| ContextError::Grid { scene: scene.spec.scene.clone(), source })?;
        let map = WalkableMap::from_grid(&grid, WalkableParams::default());
        let b = scene.spec.bounds;
        let centre = [(b.min[0] + b.max[0]) / 2.0, (b.min[2] + b.max[2]) / 2.0];
        PlanContext::with_map(scene.spec.clone(), map, centre)
    }

    /// Prepares a spec with a walkable map built by the caller; the start is the walkable cell
    /// nearest to `start` (x, z) within 3 m.
    pub fn with_map(
        spec: InteractionSpec,
        map: WalkableMap,
        start: [f32; 2],
    ) -> Result<PlanContext, ContextError> {
        let s = map
            .nearest_walkable(start[0], start[1], 3.0)
            .ok_or_else(|| ContextError::NoStart { scene: spec.scene.clone(), start })?;
        let reachable = component(&map, s);
        let mut ctx =
            PlanContext { spec, map, start: s, spots: Vec::new(), reachable, feasible: Vec::new() };
        let mut spots: Vec<StandSpot> = Vec::new();
        for (oi, o) in ctx.spec.objects.iter().enumerate() {
            for a in o.interactions.iter().flat_map(|i| &i.anchors) {
                if a.kind != AnchorKind::Stand {
                    continue;
                }
                let Some(p) = ctx.map.nearest_walkable(a.position[0], a.position[2], SNAP_RADIUS_M)
                else {
                    continue;
                };
                let dup = spots.iter().any(|q| q.object == oi && dist2(q.pos, p) < 0.01);
                if ctx.is_reachable(p) && !dup {
                    spots.push(StandSpot {
                        object: oi,
                        pos: p,
                        heading_deg: a.heading_deg.unwrap_or(0.0),
                    });
                }
            }
        }
        ctx.spots = spots;
        ctx.feasible = CATALOGUE.iter().map(|m| ctx.type_is_feasible(m)).collect();
        Ok(ctx)
    }

    /// True when floor point (x, z) lies in the region reachable from the start.
    pub fn is_reachable(&self, p: [f32; 2]) -> bool {
        self.map.cell_of(p[0], p[1]).is_some_and(|(ix, iz)| self.reachable[iz * self.map.nx + ix])
    }

    /// Whether catalogue entry `i` can ever be performed in this scene (its object exists and
    /// can be reached).
    pub fn is_feasible(&self, i: usize) -> bool {
        self.feasible.get(i).copied().unwrap_or(false)
    }

    /// Ids of the catalogue entries this scene cannot offer.
    pub fn infeasible_ids(&self) -> Vec<&'static str> {
        CATALOGUE
            .iter()
            .enumerate()
            .filter(|(i, _)| !self.is_feasible(*i))
            .map(|(_, m)| m.id)
            .collect()
    }

    /// Stand spots of object `oi`.
    pub fn spots_of(&self, oi: usize) -> impl Iterator<Item = (usize, &StandSpot)> {
        self.spots.iter().enumerate().filter(move |(_, s)| s.object == oi)
    }

    /// Pelvis anchors of `aff` on object `oi` within [`PELVIS_REACH_M`] of spot `si`.
    pub fn seats_from(&self, si: usize, aff: Affordance) -> Vec<[f32; 4]> {
        let s = &self.spots[si];
        let o = &self.spec.objects[s.object];
        o.anchors(aff, AnchorKind::Pelvis)
            .filter(|a| dist2(s.pos, [a.position[0], a.position[2]]).sqrt() <= PELVIS_REACH_M)
            .map(|a| [a.position[0], a.position[1], a.position[2], a.heading_deg.unwrap_or(0.0)])
            .collect()
    }

    /// Floor points (x, z) the actor may be at: every stand spot and every seat reached from one.
    fn standing_and_seated_points(&self) -> Vec<[f32; 2]> {
        let mut pts: Vec<[f32; 2]> = self.spots.iter().map(|s| s.pos).collect();
        for si in 0..self.spots.len() {
            for aff in [Affordance::Sit, Affordance::Lie] {
                pts.extend(self.seats_from(si, aff).iter().map(|a| [a[0], a[2]]));
            }
        }
        pts
    }

    fn type_is_feasible(&self, m: &MotionType) -> bool {
        let objs = &self.spec.objects;
        let graspable = |oi: usize| {
            let o = &objs[oi];
            o.mobility == Mobility::HandHeld
                && o.anchors(Affordance::PickUp, AnchorKind::Hand).any(|a| {
                    self.standing_and_seated_points()
                        .iter()
                        .any(|p| dist2(*p, [a.position[0], a.position[2]]).sqrt() <= HAND_REACH_M)
                })
        };
        let seat_feasible = |aff: Affordance| {
            (0..self.spots.len()).any(|si| {
                objs[self.spots[si].object].interactions.iter().any(|i| i.affordance == aff)
                    && !self.seats_from(si, aff).is_empty()
            })
        };
        match m.target {
            Target::Walk { .. } | Target::Turn { .. } | Target::Crawl => true,
            Target::Body => match m.from {
                [crate::catalogue::Posture::Lying] => seat_feasible(Affordance::Lie),
                [crate::catalogue::Posture::Sitting] => seat_feasible(Affordance::Sit),
                _ => true,
            },
            Target::PickUp | Target::PutDown => (0..objs.len()).any(graspable),
            Target::Held(aff) => (0..objs.len()).any(|oi| {
                graspable(oi) && objs[oi].interactions.iter().any(|i| i.affordance == aff)
            }),
            Target::Static(aff @ (Affordance::Sit | Affordance::Lie)) => seat_feasible(aff),
            Target::Static(aff) => self.spots.iter().any(|s| {
                let o = &objs[s.object];
                o.mobility == Mobility::Static && o.interactions.iter().any(|i| i.affordance == aff)
            }),
        }
    }
}

/// Squared horizontal distance of two (x, z) points.
pub(crate) fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// The 4-connected component of walkable cells holding `start` (x, z), `[iz * nx + ix]`.
fn component(map: &WalkableMap, start: [f32; 2]) -> Vec<bool> {
    let mut seen = vec![false; map.nx * map.nz];
    let Some((sx, sz)) = map.cell_of(start[0], start[1]) else {
        return seen;
    };
    let mut queue = VecDeque::from([(sx, sz)]);
    seen[sz * map.nx + sx] = true;
    while let Some((x, z)) = queue.pop_front() {
        let (x, z) = (x as isize, z as isize);
        for (nx, nz) in [(x + 1, z), (x - 1, z), (x, z + 1), (x, z - 1)] {
            if map.is_walkable_cell(nx, nz) {
                let i = nz as usize * map.nx + nx as usize;
                if !seen[i] {
                    seen[i] = true;
                    queue.push_back((nx as usize, nz as usize));
                }
            }
        }
    }
    seen
}
