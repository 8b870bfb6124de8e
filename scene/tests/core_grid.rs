//! The occupancy grid: exact cells for grid-aligned boxes, open and duplicated boxes still
//! solid, everything outside the bounds occupied, and a save/load round trip.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::{Aabb, TriMesh};

const H: f32 = 0.02;

fn bounds() -> Aabb {
    Aabb { min: [0.0; 3], max: [2.0, 1.6, 2.4] }
}

fn inside(b: &Aabb, p: [f32; 3]) -> bool {
    (0..3).all(|i| p[i] > b.min[i] && p[i] < b.max[i])
}

/// Checks every cell of the grid against `expected(cell centre)`.
fn assert_cells(g: &OccupancyGrid, expected: impl Fn([f32; 3]) -> bool) {
    let [nx, ny, nz] = g.dims();
    let mut wrong = Vec::new();
    for iy in 0..ny {
        for iz in 0..nz {
            for ix in 0..nx {
                let c = [(ix as f32 + 0.5) * H, (iy as f32 + 0.5) * H, (iz as f32 + 0.5) * H];
                if g.cell_occupied(ix as isize, iy as isize, iz as isize) != expected(c) {
                    wrong.push((ix, iy, iz));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "{} cells differ, first {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(5)]
    );
}

#[test]
fn grid_aligned_boxes_give_exact_cells() {
    let a = Aabb { min: [0.4, 0.0, 0.6], max: [1.2, 0.44, 1.0] };
    let b = Aabb { min: [1.5, 0.8, 0.2], max: [1.62, 1.4, 2.2] };
    let meshes = [TriMesh::cuboid("a", a.min, a.max), TriMesh::cuboid("b", b.min, b.max)];
    let g = OccupancyGrid::build(&meshes, bounds(), 0.0, H).unwrap();
    assert_eq!(g.dims(), [100, 80, 120]);
    assert_cells(&g, |c| inside(&a, c) || inside(&b, c));
    let expected = (40 * 22 * 20) + (6 * 30 * 100);
    assert_eq!(g.count_occupied(), expected);
}

#[test]
fn outside_the_bounds_reads_occupied() {
    let g = OccupancyGrid::build(&[], bounds(), 0.0, H).unwrap();
    assert_eq!(g.count_occupied(), 0);
    assert!(!g.occupied_at([1.0, 0.5, 1.0]));
    assert!(g.occupied_at([-0.01, 0.5, 1.0]));
    assert!(g.occupied_at([1.0, 1.61, 1.0]));
    assert!(g.occupied_at([1.0, 0.5, 2.5]));
    assert!(g.cell_occupied(-1, 0, 0));
    assert!(g.cell_occupied(0, 0, 120));
}

#[test]
fn open_box_is_solid_within_one_cell() {
    let b = Aabb { min: [0.4, 0.2, 0.6], max: [1.2, 0.9, 1.4] };
    let mut m = TriMesh::cuboid("open", b.min, b.max);
    let top = b.max[1];
    m.triangles.retain(|t| !t.iter().all(|&i| m.vertices[i as usize][1] == top));
    assert_eq!(m.triangles.len(), 10);
    let g = OccupancyGrid::build(&[m], bounds(), 0.0, H).unwrap();
    let [nx, ny, nz] = g.dims();
    for iy in 0..ny {
        for iz in 0..nz {
            for ix in 0..nx {
                let c = [(ix as f32 + 0.5) * H, (iy as f32 + 0.5) * H, (iz as f32 + 0.5) * H];
                let occ = g.cell_occupied(ix as isize, iy as isize, iz as isize);
                let grown = Aabb { min: b.min.map(|v| v - H), max: b.max.map(|v| v + H) };
                let shrunk = Aabb { min: b.min.map(|v| v + H), max: b.max.map(|v| v - H) };
                if inside(&shrunk, c) {
                    assert!(occ, "interior cell {ix},{iy},{iz} is free");
                }
                if !inside(&grown, c) {
                    assert!(!occ, "outside cell {ix},{iy},{iz} is occupied");
                }
            }
        }
    }
}

#[test]
fn duplicated_and_flipped_faces_stay_solid() {
    let b = Aabb { min: [0.4, 0.2, 0.6], max: [1.2, 0.9, 1.4] };
    let mut dup = TriMesh::cuboid("dup", b.min, b.max);
    let extra: Vec<[u32; 3]> = dup.triangles[..4].to_vec();
    dup.triangles.extend(extra);
    let g = OccupancyGrid::build(&[dup], bounds(), 0.0, H).unwrap();
    assert_cells(&g, |c| inside(&b, c));

    let mut flipped = TriMesh::cuboid("flip", b.min, b.max);
    for t in &mut flipped.triangles {
        t.swap(1, 2);
    }
    let g = OccupancyGrid::build(&[flipped], bounds(), 0.0, H).unwrap();
    assert_cells(&g, |c| inside(&b, c));
}

#[test]
fn thin_plate_off_the_grid_planes_is_kept_by_the_surface_pass() {
    // A zero-thickness square at y = 0.505 (inside one cell layer): only surface cells hold it.
    let y = 0.505;
    let plate = TriMesh::new(
        "plate",
        vec![[0.5, y, 0.5], [1.0, y, 0.5], [1.0, y, 1.0], [0.5, y, 1.0]],
        vec![[0, 1, 2], [0, 2, 3]],
    );
    let g = OccupancyGrid::build(&[plate], bounds(), 0.0, H).unwrap();
    // Cells with y-index 25 (0.50..0.52) and x, z centres within the square: 25 × 25.
    assert_cells(&g, |c| {
        (c[1] - 0.51).abs() < 1e-4 && c[0] > 0.5 && c[0] < 1.0 && c[2] > 0.5 && c[2] < 1.0
    });
    assert_eq!(g.count_occupied(), 25 * 25);
}

#[test]
fn rotated_box_matches_winding_classification_away_from_faces() {
    // A box rotated 30° about y: compare cells whose centre is more than one cell from the
    // surface with an independent point-in-rotated-box test.
    let (s, c) = 30f32.to_radians().sin_cos();
    let centre = [1.0, 0.6, 1.2];
    let half = [0.3, 0.25, 0.5];
    let rot = nalgebra::Matrix4::new(
        c, 0.0, s, centre[0], 0.0, 1.0, 0.0, centre[1], -s, 0.0, c, centre[2], 0.0, 0.0, 0.0, 1.0,
    );
    let m = TriMesh::cuboid("rot", half.map(|v| -v), half).transformed(&rot);
    let g = OccupancyGrid::build(&[m], bounds(), 0.0, H).unwrap();
    let [nx, ny, nz] = g.dims();
    let mut checked = 0;
    for iy in 0..ny {
        for iz in 0..nz {
            for ix in 0..nx {
                let p = [(ix as f32 + 0.5) * H, (iy as f32 + 0.5) * H, (iz as f32 + 0.5) * H];
                let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                // Inverse rotation into the box frame.
                let l = [c * d[0] - s * d[2], d[1], s * d[0] + c * d[2]];
                let margin = (0..3).map(|i| half[i] - l[i].abs()).fold(f32::INFINITY, f32::min);
                if margin.abs() < H {
                    continue;
                }
                checked += 1;
                assert_eq!(
                    g.cell_occupied(ix as isize, iy as isize, iz as isize),
                    margin > 0.0,
                    "cell {ix},{iy},{iz}"
                );
            }
        }
    }
    assert!(checked > 100_000);
}

#[test]
fn save_and_load_round_trip() {
    let b = Aabb { min: [0.4, 0.2, 0.6], max: [1.2, 0.9, 1.4] };
    let g = OccupancyGrid::build(&[TriMesh::cuboid("b", b.min, b.max)], bounds(), 0.1, H).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("occ.bin");
    g.save(&p).unwrap();
    let back = OccupancyGrid::load(&p).unwrap();
    assert_eq!(g, back);
    let mut bytes = g.to_bytes();
    bytes.truncate(bytes.len() - 3);
    let e = OccupancyGrid::from_bytes(&bytes, "cut.bin").unwrap_err().to_string();
    assert!(e.contains("cut.bin"), "{e}");
    let e = OccupancyGrid::from_bytes(b"nonsense", "junk.bin").unwrap_err().to_string();
    assert!(e.contains("junk.bin"), "{e}");
}

#[test]
fn non_finite_vertices_are_an_error_naming_the_mesh() {
    let mut m = TriMesh::cuboid("broken_box", [0.1; 3], [0.5; 3]);
    m.vertices[3][1] = f32::NAN;
    let e = OccupancyGrid::build(&[m.clone()], bounds(), 0.0, H).unwrap_err().to_string();
    assert!(e.contains("broken_box") && e.contains("vertex 3"), "{e}");
    let e = lingo_scene::query::SceneQuery::new(&[m], bounds()).err().unwrap().to_string();
    assert!(e.contains("broken_box"), "{e}");
    assert!(OccupancyGrid::build(&[], bounds(), 0.0, 0.0).is_err());
}

#[test]
fn a_room_shell_mesh_leaves_the_room_free() {
    // Floor, walls and ceiling as one closed, inward-facing box around the bounds, plus a
    // table: the room's interior stays free, the table is solid.
    let b = bounds();
    let mut shell = TriMesh::cuboid(
        "room",
        [-0.05, -0.05, -0.05],
        [b.max[0] + 0.05, b.max[1] + 0.05, b.max[2] + 0.05],
    );
    for t in &mut shell.triangles {
        t.swap(1, 2);
    }
    let table = Aabb { min: [0.4, 0.0, 0.6], max: [1.2, 0.44, 1.0] };
    let (g, stats) = OccupancyGrid::build_with_stats(
        &[shell, TriMesh::cuboid("table", table.min, table.max)],
        b,
        0.0,
        H,
    )
    .unwrap();
    assert_eq!(stats.shells, 1);
    assert_cells(&g, |c| inside(&table, c));
}
