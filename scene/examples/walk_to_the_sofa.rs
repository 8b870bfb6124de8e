//! The scene crate on its own: load the built-in living room, build its occupancy grid and
//! walkable map, find a path from the room's centre to a seat of the sofa, ask the signed
//! distance of a few points, and cut the dual 32³ voxel grids the motion model sees there.
//! Run with `cargo run --release -p lingo-scene --example walk_to_the_sofa`.

use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::spec::{Affordance, AnchorKind};
use lingo_scene::voxel::{VoxelStage, dual_voxels};
use lingo_scene::walkable::{WalkableMap, WalkableParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = lingo_scene::builtin::load("living_room")?;
    let b = scene.bounds();
    println!(
        "room {}: {:?} .. {:?} m, {} objects",
        scene.spec.scene,
        b.min,
        b.max,
        scene.spec.objects.len()
    );

    // occupancy on a 2 cm grid, then the floor cells a body of the default radius can stand on
    let grid = scene.occupancy_grid(0.02)?;
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    println!("walkable floor: {:.0} %", 100.0 * walkable.walkable_fraction());

    // where to stand before sitting on the sofa
    let sofa = scene.spec.objects.iter().find(|o| o.category == "sofa").ok_or("no sofa")?;
    let stand = sofa
        .interactions
        .iter()
        .filter(|i| i.affordance == Affordance::Sit)
        .flat_map(|i| &i.anchors)
        .find(|a| a.kind == AnchorKind::Stand)
        .ok_or("the sofa has no stand anchor")?;
    let seat = (sofa.id.clone(), stand.position);
    let centre = [(b.min[0] + b.max[0]) / 2.0, 0.0, (b.min[2] + b.max[2]) / 2.0];
    let start = walkable
        .nearest_walkable(centre[0], centre[2], 1.0)
        .map(|[x, z]| [x, 0.0, z])
        .ok_or("no walkable cell near the centre")?;
    let path = find_path(&walkable, start, seat.1, PathOptions { simplify: true })
        .ok_or("no path to the seat")?;
    println!("path to {}: {:.2} m through {} waypoints", seat.0, path.length, path.waypoints.len());

    // exact geometry: negative inside furniture, positive in free space
    let query = scene.query()?;
    // 25 cm below where the pelvis rests when seated: inside the seat
    let sit =
        sofa.interactions.iter().flat_map(|i| &i.anchors).find(|a| a.kind == AnchorKind::Pelvis);
    let inside = sit.map_or(start, |a| [a.position[0], a.position[1] - 0.25, a.position[2]]);
    for p in [[start[0], 0.9, start[2]], inside] {
        println!("signed distance at {p:?}: {:+.3} m", query.signed_distance(p));
    }

    // the model's scene input at the start, facing the seat
    let heading = (seat.1[0] - start[0]).atan2(seat.1[2] - start[2]).to_degrees();
    let pelvis = [start[0], 0.9, start[2]];
    let voxels = dual_voxels(&grid, pelvis, heading, VoxelStage::Locomotion { goal: seat.1 });
    println!(
        "dual voxels: {} occupied now, {} occupied ahead (of 32768 each)",
        voxels.current.count(),
        voxels.predictive.count()
    );
    Ok(())
}
