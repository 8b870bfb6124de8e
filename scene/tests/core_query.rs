//! Point queries: analytic signed distance of a unit cube, the bounds closing the scene, and
//! winding-number inside tests on meshes that are not watertight.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use lingo_scene::query::{SceneQuery, winding_number};
use lingo_scene::{Aabb, TriMesh};

fn big_bounds() -> Aabb {
    Aabb { min: [-5.0; 3], max: [5.0; 3] }
}

/// Analytic signed distance of the box [0,1]³.
fn box_sdf(p: [f32; 3]) -> f32 {
    let q: Vec<f32> = (0..3).map(|i| (p[i] - 0.5).abs() - 0.5).collect();
    let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f32>().sqrt();
    let inside = q.iter().cloned().fold(f32::NEG_INFINITY, f32::max).min(0.0);
    outside + inside
}

#[test]
fn signed_distance_of_unit_cube_matches_analytic() {
    let q = SceneQuery::new(&[TriMesh::cuboid("cube", [0.0; 3], [1.0; 3])], big_bounds()).unwrap();
    let pts = [
        [1.5, 0.5, 0.5],
        [1.3, 1.4, 0.5],
        [1.3, 1.4, 1.2],
        [-0.25, 0.5, 0.9],
        [0.5, 0.5, 0.8],
        [0.1, 0.5, 0.5],
        [0.5, 0.97, 0.4],
        [0.5, -2.0, 0.5],
    ];
    for p in pts {
        let got = q.signed_distance(p);
        let want = box_sdf(p);
        assert!((got - want).abs() < 1e-5, "sdf at {p:?}: got {got}, want {want}");
    }
}

#[test]
fn outside_bounds_is_occupied() {
    let q = SceneQuery::new(&[TriMesh::cuboid("cube", [0.0; 3], [1.0; 3])], big_bounds()).unwrap();
    assert!(q.is_occupied([6.0, 0.0, 0.0]));
    assert!(q.is_occupied([0.0, -5.5, 0.0]));
    assert!(!q.is_occupied([3.0, 0.0, 0.0]));
    // The complement of the bounds is solid: 1 m outside the +x face, depth 1.
    assert!((q.signed_distance([6.0, 0.0, 0.0]) + 1.0).abs() < 1e-5);
    // Inside the bounds, far from the cube, the nearest solid is the bounds' face.
    assert!((q.signed_distance([4.0, 3.0, 3.0]) - 1.0).abs() < 1e-5);
}

/// The cube [0,1]³ without its +y face (the last two triangles of TriMesh::cuboid's +y pair).
fn open_box() -> TriMesh {
    let mut m = TriMesh::cuboid("open", [0.0; 3], [1.0; 3]);
    m.triangles.retain(|t| !t.iter().all(|&i| m.vertices[i as usize][1] == 1.0));
    assert_eq!(m.triangles.len(), 10);
    m
}

#[test]
fn winding_number_of_open_box_still_separates_inside() {
    let m = open_box();
    // Deep inside: the missing face subtends less than half of the sphere.
    for p in [[0.5, 0.5, 0.5], [0.2, 0.3, 0.8], [0.5, 0.1, 0.5], [0.9, 0.7, 0.1]] {
        let w = winding_number(&m, p);
        assert!((0.5..1.0).contains(&w), "w({p:?}) = {w}");
    }
    for p in [[1.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.5, 1.6, 0.5]] {
        let w = winding_number(&m, p);
        assert!(w.abs() < 0.5, "w({p:?}) = {w}");
    }
    let q = SceneQuery::new(&[m], big_bounds()).unwrap();
    assert!(q.is_occupied([0.5, 0.5, 0.5]));
    assert!(!q.is_occupied([0.5, 1.5, 0.5]));
    assert!(q.signed_distance([0.5, 0.4, 0.5]) < 0.0);
}

#[test]
fn winding_number_of_closed_cube_is_one_and_flipped_cube_counts_inside() {
    let m = TriMesh::cuboid("cube", [0.0; 3], [1.0; 3]);
    assert!((winding_number(&m, [0.3, 0.6, 0.2]) - 1.0).abs() < 1e-9);
    assert!(winding_number(&m, [2.0, 0.6, 0.2]).abs() < 1e-9);
    let mut flipped = m.clone();
    for t in &mut flipped.triangles {
        t.swap(1, 2);
    }
    assert!((winding_number(&flipped, [0.3, 0.6, 0.2]) + 1.0).abs() < 1e-9);
    // Duplicated faces double the winding number, which still reads inside.
    let mut dup = m.clone();
    let extra: Vec<[u32; 3]> = dup.triangles[..2].to_vec();
    dup.triangles.extend(extra);
    let q = SceneQuery::new(&[flipped, dup], big_bounds()).unwrap();
    assert!(q.is_occupied([0.3, 0.6, 0.2]));
}

#[test]
fn ray_cast_hits_the_near_face() {
    let q = SceneQuery::new(&[TriMesh::cuboid("cube", [0.0; 3], [1.0; 3])], big_bounds()).unwrap();
    let (t, mesh) = q.cast_ray([-2.0, 0.5, 0.5], [1.0, 0.0, 0.0], 10.0).unwrap();
    assert!((t - 2.0).abs() < 1e-5);
    assert_eq!(q.mesh_name(mesh), Some("cube"));
    assert!(q.cast_ray([-2.0, 2.5, 0.5], [1.0, 0.0, 0.0], 10.0).is_none());
}

/// A UV sphere of radius `r` at `c`, outward-facing, `n` segments around and n/2 rings.
fn sphere(c: [f32; 3], r: f32, n: u32) -> TriMesh {
    let rings = n / 2;
    let mut v = Vec::new();
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..n {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / n as f32;
            v.push([
                c[0] + r * th.sin() * ph.cos(),
                c[1] + r * th.cos(),
                c[2] + r * th.sin() * ph.sin(),
            ]);
        }
    }
    let mut t = Vec::new();
    for i in 0..rings {
        for j in 0..n {
            let a = i * n + j;
            let b = i * n + (j + 1) % n;
            let c2 = (i + 1) * n + j;
            let d = (i + 1) * n + (j + 1) % n;
            t.push([a, b, d]);
            t.push([a, d, c2]);
        }
    }
    TriMesh::new("sphere", v, t)
}

#[test]
fn fast_winding_matches_exact_sum_away_from_the_surface() {
    let m = sphere([0.0; 3], 1.0, 64);
    assert!(m.triangles.len() > 2000);
    // Open it: drop the triangles of the top cap (y > 0.8): a non-watertight shell.
    let mut open = m.clone();
    open.triangles.retain(|t| !t.iter().all(|&i| open.vertices[i as usize][1] > 0.8));
    let q = SceneQuery::new(std::slice::from_ref(&open), big_bounds()).unwrap();
    let mut n = 0;
    for k in 0..400 {
        let f = k as f32;
        let p = [(f * 0.37).sin() * 0.99, (f * 0.53).cos() * 0.99, (f * 0.71).sin() * 0.99];
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if (r - 1.0).abs() < 0.05 || p[1] > 0.75 {
            continue;
        }
        n += 1;
        let exact = winding_number(&open, p);
        let fast = q.winding_number(p);
        assert!((fast - exact.abs()).abs() < 0.01, "at {p:?}: fast {fast}, exact {exact}");
        assert_eq!(q.inside_meshes(p), r < 1.0, "at {p:?}: w = {exact}");
    }
    assert!(n > 200);
}

#[test]
fn a_room_shell_counts_for_distance_but_not_inside() {
    let b = Aabb { min: [0.0; 3], max: [4.0, 2.5, 4.0] };
    let mut shell = TriMesh::cuboid("room", [-0.01, -0.01, -0.01], [4.01, 2.51, 4.01]);
    for t in &mut shell.triangles {
        t.swap(1, 2);
    }
    assert!(lingo_scene::query::is_room_shell(&shell.aabb(), &b, 0.02));
    let q = SceneQuery::new(&[shell, TriMesh::cuboid("cube", [1.0; 3], [2.0; 3])], b).unwrap();
    assert!(!q.is_occupied([3.0, 1.0, 3.0]));
    assert!(q.is_occupied([1.5, 1.5, 1.5]));
    // Nearest surface to a point 0.3 m above the floor is the shell's floor, 0.31 m below.
    assert!((q.distance([3.0, 0.3, 3.0]) - 0.31).abs() < 1e-5);
}
