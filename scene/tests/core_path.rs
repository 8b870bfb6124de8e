//! Walkable map and A*: dilation by the body radius, obstacles avoided, walls respected.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::path::{PathOptions, find_path, line_of_sight};
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_scene::{Aabb, TriMesh};

const H: f32 = 0.02;

fn bounds() -> Aabb {
    Aabb { min: [0.0; 3], max: [4.0, 2.4, 4.0] }
}

/// Horizontal distance from (x, z) to the rectangle of `b`.
fn rect_dist(b: &Aabb, x: f32, z: f32) -> f32 {
    let dx = (b.min[0] - x).max(x - b.max[0]).max(0.0);
    let dz = (b.min[2] - z).max(z - b.max[2]).max(0.0);
    (dx * dx + dz * dz).sqrt()
}

#[test]
fn walkable_map_dilates_obstacles_and_ignores_the_floor_band() {
    let table = Aabb { min: [1.6, 0.0, 1.6], max: [2.4, 0.74, 2.4] };
    let rug = Aabb { min: [0.4, 0.0, 0.4], max: [1.2, 0.02, 1.2] };
    let lamp = Aabb { min: [3.0, 2.0, 3.0], max: [3.2, 2.4, 3.2] }; // above body height
    let meshes = [table, rug, lamp].map(|b| TriMesh::cuboid("m", b.min, b.max));
    let g = OccupancyGrid::build(&meshes, bounds(), 0.0, H).unwrap();
    let p = WalkableParams::default();
    let w = WalkableMap::from_grid(&g, p);
    for iz in 0..w.nz {
        for ix in 0..w.nx {
            let [x, z] = w.cell_center(ix, iz);
            let edge = x.min(4.0 - x).min(z).min(4.0 - z);
            let d = rect_dist(&table, x, z);
            let walk = w.is_walkable(x, z);
            if d < p.body_radius - H || edge < p.body_radius - 1e-4 {
                assert!(!walk, "({x}, {z}) within the body radius of an obstacle or wall");
            }
            if d > p.body_radius + 0.75 * H && edge > p.body_radius + 1e-4 {
                assert!(walk, "({x}, {z}) is clear of everything (rug and lamp do not block)");
            }
        }
    }
    assert!(!w.is_walkable(-0.1, 2.0));
}

#[test]
fn a_star_goes_around_an_obstacle() {
    let block = Aabb { min: [1.6, 0.0, 0.8], max: [2.4, 1.0, 3.2] };
    let g = OccupancyGrid::build(&[TriMesh::cuboid("b", block.min, block.max)], bounds(), 0.0, H)
        .unwrap();
    let w = WalkableMap::from_grid(&g, WalkableParams::default());
    let (s, e) = ([0.8, 0.0, 2.0], [3.2, 0.0, 2.0]);
    for simplify in [false, true] {
        let path =
            find_path(&w, s, e, PathOptions { simplify }).expect("a path exists around the block");
        let straight = 2.4;
        assert!(path.length > straight + 0.5, "length {}", path.length);
        assert_eq!(path.waypoints.first().copied(), Some(s));
        assert_eq!(path.waypoints.last().copied(), Some(e));
        for p in &path.waypoints {
            assert!(w.is_walkable(p[0], p[2]), "waypoint {p:?} is blocked");
            assert!(rect_dist(&block, p[0], p[2]) >= 0.25 - H);
        }
        for seg in path.waypoints.windows(2) {
            assert!(line_of_sight(&w, seg[0], seg[1]), "segment {seg:?} crosses a blocked cell");
        }
        // Recomputing the length from the waypoints gives the reported length.
        let len: f32 = path
            .waypoints
            .windows(2)
            .map(|s| ((s[1][0] - s[0][0]).powi(2) + (s[1][2] - s[0][2]).powi(2)).sqrt())
            .sum();
        assert!((len - path.length).abs() < 1e-4);
        if simplify {
            // Around the rounded (dilated) corners a few waypoints remain, far fewer than cells.
            assert!(path.waypoints.len() <= 12, "{:?} after simplification", path.waypoints);
            let raw = find_path(&w, s, e, PathOptions { simplify: false }).unwrap();
            assert!(raw.waypoints.len() > 100);
            assert!(path.length <= raw.length + 1e-4);
        }
    }
    // Around the block the shortest route passes one of its short ends, at least
    // 2·sqrt(0.8² + 1.45²) ≈ 3.3 m.
    let p = find_path(&w, s, e, PathOptions { simplify: true }).unwrap();
    assert!(p.length >= 2.0 * (0.8f32.powi(2) + 1.45f32.powi(2)).sqrt() - 0.05, "{}", p.length);
}

#[test]
fn no_path_through_a_closed_wall() {
    let wall = Aabb { min: [1.9, 0.0, 0.0], max: [2.1, 2.4, 4.0] };
    let g = OccupancyGrid::build(&[TriMesh::cuboid("w", wall.min, wall.max)], bounds(), 0.0, H)
        .unwrap();
    let w = WalkableMap::from_grid(&g, WalkableParams::default());
    assert!(find_path(&w, [0.8, 0.0, 2.0], [3.2, 0.0, 2.0], PathOptions::default()).is_none());
    // On one side, paths still exist.
    assert!(find_path(&w, [0.8, 0.0, 1.0], [0.8, 0.0, 3.0], PathOptions::default()).is_some());
    // Blocked or outside endpoints give None.
    assert!(find_path(&w, [2.0, 0.0, 2.0], [0.8, 0.0, 2.0], PathOptions::default()).is_none());
    assert!(find_path(&w, [-1.0, 0.0, 2.0], [0.8, 0.0, 2.0], PathOptions::default()).is_none());
}

#[test]
fn no_corner_cutting_between_diagonal_blocks() {
    // Two cells blocked diagonally: a diagonal step between them is refused.
    let g = OccupancyGrid::empty(Aabb { min: [0.0; 3], max: [0.1, 2.0, 0.1] }, 0.0, H).unwrap();
    let mut g = g;
    for iy in 5..50 {
        g.set_cell([1, iy, 2], true);
        g.set_cell([2, iy, 1], true);
    }
    let w = WalkableMap::from_grid(&g, WalkableParams { body_radius: 0.0, ..Default::default() });
    // From cell (1,1) to (2,2): the direct diagonal is cut by the corner; a path must not exist
    // via a diagonal squeeze, but it may go around through (0..5) cells.
    let p = find_path(&w, [0.03, 0.0, 0.03], [0.05, 0.0, 0.05], PathOptions::default()).unwrap();
    assert!(p.waypoints.len() > 2, "path {:?} squeezed through a corner", p.waypoints);
    assert!(!line_of_sight(&w, [0.03, 0.0, 0.03], [0.05, 0.0, 0.05]));
}
