//! The protocols' trials: locomotion pairs are on the floor, 2 m apart or more, and their
//! straight line crosses furniture; an empty room has none, which is an error that says so.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_eval::protocol::{locomotion_trials, mean_ci};
use lingo_planner::rng::SplitMix64;
use lingo_scene::grid::{DEFAULT_CELL, OccupancyGrid};
use lingo_scene::mesh::Aabb;
use lingo_scene::walkable::{WalkableMap, WalkableParams};

#[test]
fn locomotion_pairs_cross_furniture_and_an_empty_room_has_none() {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let w = WalkableMap::from_grid(&grid, WalkableParams::default());
    let trials = locomotion_trials(&w, grid.floor_y(), 10, &mut SplitMix64(3)).unwrap();
    assert_eq!(trials.len(), 10);
    for t in &trials {
        let (a, g) = (t.start.0, [t.goal[0], t.goal[2]]);
        assert!(w.is_walkable(a[0], a[1]) && w.is_walkable(g[0], g[1]));
        assert!(((a[0] - g[0]).powi(2) + (a[1] - g[1]).powi(2)).sqrt() >= 2.0);
        let blocked = (0..=100).any(|k| {
            let s = k as f32 / 100.0;
            !w.is_walkable(a[0] + s * (g[0] - a[0]), a[1] + s * (g[1] - a[1]))
        });
        assert!(blocked, "{t:?} has a clear straight line");
    }
    let empty = OccupancyGrid::empty(
        Aabb { min: [-2.0, 0.0, -2.0], max: [2.0, 2.5, 2.0] },
        0.0,
        DEFAULT_CELL,
    )
    .unwrap();
    let w = WalkableMap::from_grid(&empty, WalkableParams::default());
    let e = locomotion_trials(&w, 0.0, 5, &mut SplitMix64(3)).unwrap_err().to_string();
    assert!(e.contains("crosses furniture") && e.contains("0 of 5"), "{e}");
}

#[test]
fn the_interval_is_1_96_sd_over_root_n() {
    let (m, ci) = mean_ci(&[1.0, 2.0, 3.0, 4.0]);
    assert!((m - 2.5).abs() < 1e-12);
    let sd = (((1.5f64).powi(2) * 2.0 + 0.25 * 2.0) / 3.0).sqrt();
    assert!((ci - 1.96 * sd / 2.0).abs() < 1e-12, "{ci}");
    assert_eq!(mean_ci(&[7.0]), (7.0, 0.0));
}
