//! The core pipeline on the committed built-in room: load, occupancy grid, agreement of the
//! grid with the winding-number query, dual voxels, walkable map and a path between anchors.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use std::path::PathBuf;
use std::time::Instant;

use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::query::winding_number;
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_scene::{AnchorKind, Mobility, Scene, VoxelStage, dual_voxels};

/// The built-in room from its committed files (part of the repository, so never skipped).
fn room() -> Scene {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/rooms");
    Scene::load(&dir.join("living_room.glb"), &dir.join("living_room.spec.json")).unwrap()
}

/// Deterministic pseudo-random numbers in [0, 1) (xorshift), so the sample is reproducible.
fn rng(state: &mut u64) -> f32 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

#[test]
fn built_in_room_grid_agrees_with_winding_query() {
    let scene = room();
    let tris: usize = scene.meshes.iter().map(|m| m.triangles.len()).sum();
    let t0 = Instant::now();
    let (grid, stats) = lingo_scene::OccupancyGrid::build_with_stats(
        &scene.meshes,
        scene.bounds(),
        scene.spec.floor_y,
        0.02,
    )
    .unwrap();
    println!(
        "grid {:?} cells, {tris} triangles, {stats:?}, built in {:?}",
        grid.dims(),
        t0.elapsed()
    );
    let q = scene.query().unwrap();
    let b = scene.bounds();
    // Independent reference: the exact winding number of every mesh whose box holds p.
    let exact = |p: [f32; 3]| {
        !b.contains(p)
            || scene
                .meshes
                .iter()
                .any(|m| m.aabb().contains(p) && winding_number(m, p).abs() >= 0.5)
    };
    let boxes: Vec<_> = scene.spec.objects.iter().map(|o| o.aabb).collect();
    let mut s = 0x9e3779b97f4a7c15u64;
    let (mut checked, mut disagree, mut occupied) = (0, 0, 0);
    while checked < 800 {
        // Half the samples anywhere in the room, half inside some object's box.
        let r = if checked % 2 == 0 {
            b
        } else {
            boxes[(rng(&mut s) * boxes.len() as f32) as usize % boxes.len()]
        };
        let p = [0, 1, 2].map(|i| r.min[i] + rng(&mut s) * (r.max[i] - r.min[i]));
        // Away from surfaces (more than two cells) the grid must agree with the reference.
        if q.distance(p) < 0.04 {
            continue;
        }
        checked += 1;
        let (g, w) = (grid.occupied_at(p), exact(p));
        occupied += w as usize;
        if g != w {
            disagree += 1;
            println!("disagree at {p:?}: grid {g}, exact winding {w}");
        }
    }
    println!("{occupied} of {checked} samples occupied");
    assert!(disagree <= 8, "{disagree} of {checked} samples disagree");
    assert!(occupied > 50);
}

#[test]
fn built_in_room_voxels_walkable_and_paths() {
    let scene = room();
    let grid = scene.occupancy_grid(0.02).unwrap();
    // Every static object shows in the grid somewhere inside its box.
    for o in scene.spec.objects.iter().filter(|o| o.mobility == Mobility::Static) {
        let c = o.aabb.center();
        let gc = grid.cell_of(c);
        let mut any = false;
        for m in scene.object_meshes(&o.id).unwrap() {
            for v in m.vertices.iter().step_by(7) {
                any |= grid.occupied_at(*v);
            }
        }
        assert!(
            any,
            "object {} ({:?}, cell {gc:?}) has no occupied cell at its vertices",
            o.id, o.aabb
        );
    }
    let walk = WalkableMap::from_grid(&grid, WalkableParams::default());
    println!("walkable fraction {}", walk.walkable_fraction());
    assert!(walk.walkable_fraction() > 0.2);
    // Stand anchors: the nearest walkable spot within 0.3 m; all of them connect.
    let stands: Vec<[f32; 3]> = scene
        .spec
        .objects
        .iter()
        .flat_map(|o| o.interactions.iter().flat_map(|i| i.anchors.iter()))
        .filter(|a| a.kind == AnchorKind::Stand)
        .map(|a| a.position)
        .collect();
    assert!(!stands.is_empty());
    let snapped: Vec<[f32; 3]> = stands
        .iter()
        .filter_map(|p| walk.nearest_walkable(p[0], p[2], 0.3).map(|c| [c[0], 0.0, c[1]]))
        .collect();
    println!("{} of {} stand anchors walkable within 0.3 m", snapped.len(), stands.len());
    assert!(snapped.len() * 2 >= stands.len());
    for w in snapped.windows(2) {
        let p = find_path(&walk, w[0], w[1], PathOptions { simplify: true });
        assert!(p.is_some(), "no path from {:?} to {:?}", w[0], w[1]);
    }
    let pelvis = [snapped[0][0], scene.spec.floor_y + 0.9, snapped[0][2]];
    let t0 = Instant::now();
    let d = dual_voxels(
        &grid,
        pelvis,
        45.0,
        VoxelStage::Locomotion { goal: snapped[snapped.len() - 1] },
    );
    println!("dual voxels in {:?}", t0.elapsed());
    assert_eq!(d.current.data.len(), 32 * 32 * 32);
}
