//! Seeded random rooms (`lingo corpus`): the same seed gives the same room, other seeds other
//! rooms; no two pieces that are not grouped overlap; and every object that offers an
//! interaction can be walked to from the plan's start, checked by A* (not by the flood fill
//! the room check itself uses).
#![allow(clippy::unwrap_used)]

use lingo_planner::context::PlanContext;
use lingo_planner::rooms::random_room;
use lingo_scene::furniture::{Catalog, DEFAULT_LIBRARY};
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::{Mobility, Scene};

fn catalog() -> Option<Catalog> {
    let path = lingo_testdata::existing(DEFAULT_LIBRARY, lingo_testdata::SWEETHOME3D_FURNITURE)?;
    Some(Catalog::open(&path).unwrap())
}

#[test]
fn random_rooms_are_seeded_apart_and_walkable_by_a_star() {
    let Some(cat) = catalog() else { return };
    let a = random_room(&cat, "r", 11, 60).unwrap();
    let again = random_room(&cat, "r", 11, 60).unwrap();
    assert_eq!(a.layout, again.layout);
    assert_eq!(a.spec, again.spec);
    let b = random_room(&cat, "r", 12, 60).unwrap();
    assert_ne!(a.layout, b.layout);
    for room in [&a, &b] {
        // Floor-standing pieces of different groups keep apart (their composed boxes).
        let floor: Vec<_> = room
            .layout
            .items
            .iter()
            .filter(|i| i.mobility == Mobility::Static && i.on.is_none())
            .map(|i| {
                let o = room.spec.objects.iter().find(|o| o.id == i.id).unwrap();
                (i.with.clone().unwrap_or_else(|| i.id.clone()), o.aabb)
            })
            .collect();
        for (i, (ga, ba)) in floor.iter().enumerate() {
            for (gb, bb) in &floor[i + 1..] {
                let apart = ba.max[0] <= bb.min[0]
                    || bb.max[0] <= ba.min[0]
                    || ba.max[2] <= bb.min[2]
                    || bb.max[2] <= ba.min[2];
                assert!(ga == gb || apart, "{ga} and {gb} overlap in {:?}", room.layout);
            }
        }
        // Every interactive object has a stand anchor that A* reaches from the start.
        let tris = room.meshes.iter().map(|(m, _)| m.clone()).collect();
        let scene = Scene::from_parts(tris, room.spec.clone()).unwrap();
        let ctx = PlanContext::new(&scene).unwrap();
        let start = [ctx.start[0], 0.0, ctx.start[1]];
        for (oi, o) in room.spec.objects.iter().enumerate() {
            if o.interactions.is_empty() {
                continue;
            }
            let reached = ctx.spots_of(oi).any(|(_, s)| {
                let goal = [s.pos[0], 0.0, s.pos[1]];
                find_path(&ctx.map, start, goal, PathOptions { simplify: false }).is_some()
            });
            assert!(reached, "no A* path to '{}' in room of seed {:?}", o.id, room.layout.room);
        }
    }
}
