//! The metrics on their own: the built-in body standing in the built-in living room, at the
//! free floor and then inside the sofa, and a foot gliding over the floor.
//! `cargo run --release -p lingo-eval --example standing_in_the_room`.

use lingo_body::{BodyModel, BodyParams, POSE_LEN};
use lingo_eval::{SceneSdf, foot_sliding, penetration};
use lingo_scene::grid::DEFAULT_CELL;
use lingo_scene::walkable::{WalkableMap, WalkableParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT)?;
    let sdf = SceneSdf::new(scene.static_occupancy_grid(DEFAULT_CELL)?, scene.static_query()?);
    let body = BodyModel::builtin();
    let pose = vec![0.0; POSE_LEN];
    let rest = body.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] })?;
    let low = rest.vertices.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
    let floor = f64::from(scene.spec.floor_y);
    let sofa = scene.spec.objects.iter().find(|o| o.category == "sofa").ok_or("no sofa")?;
    let grid = scene.static_occupancy_grid(DEFAULT_CELL)?;
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    let c = scene.spec.bounds.center();
    let free = walkable.nearest_walkable(c[0], c[2], 5.0).ok_or("no walkable floor")?;
    let s = sofa.aabb.center();
    for (what, x, z) in [("on the free floor", free[0], free[1]), ("inside the sofa", s[0], s[2])] {
        let trans = [f64::from(x), floor + 0.01 - low, f64::from(z)];
        let p = penetration(&sdf, body, &[], std::slice::from_ref(&pose), &[trans])?;
        println!(
            "standing {what}: {:.1}% of the vertices inside, summed depth {:.3} m",
            p.pene_vertex_pct, p.pene_mean
        );
    }
    // a foot planted on the floor that glides 0.3 m/s: FS 0.3 m/s
    let frames: Vec<Vec<[f64; 3]>> =
        (0..30).map(|t| vec![[0.01 * t as f64, floor, 0.0]; 55]).collect();
    println!("gliding foot: FS {:.3} m/s", foot_sliding(&frames, 30.0, floor)?.fs);
    Ok(())
}
