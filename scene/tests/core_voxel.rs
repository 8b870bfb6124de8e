//! Dual voxel grids: exact values against analytic boxes, heading rotation, where the
//! predictive grid goes.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::voxel::{PREDICTIVE_OFFSET, VOXEL_RES, predictive_center, voxel_grid};
use lingo_scene::{Aabb, TriMesh, VoxelStage, dual_voxels};

const H: f32 = 0.02;

fn inside(b: &Aabb, p: [f64; 3]) -> bool {
    (0..3).all(|i| p[i] > b.min[i] as f64 && p[i] < b.max[i] as f64)
}

/// Voxel centre computed independently (f64): lateral along the body's left.
fn centre(c: [f64; 2], heading_deg: f64, floor: f64, h: usize, f: usize, l: usize) -> [f64; 3] {
    let t = heading_deg.to_radians();
    let fw = [t.sin(), t.cos()];
    let left = [t.cos(), -t.sin()];
    let a = -0.6 + (f as f64 + 0.5) * 1.2 / 32.0;
    let b = -0.6 + (l as f64 + 0.5) * 1.2 / 32.0;
    let y = floor + 0.1 + (h as f64 + 0.5) * 1.1 / 32.0;
    [c[0] + a * fw[0] + b * left[0], y, c[1] + a * fw[1] + b * left[1]]
}

fn dist_to_faces(b: &Aabb, p: [f64; 3]) -> f64 {
    (0..3)
        .map(|i| (p[i] - b.min[i] as f64).abs().min((p[i] - b.max[i] as f64).abs()))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn voxels_match_analytic_boxes_and_bounds() {
    let bounds = Aabb { min: [0.0, 0.0, 0.0], max: [3.0, 2.4, 3.0] };
    let boxes = [
        Aabb { min: [0.6, 0.0, 1.2], max: [1.0, 0.46, 2.0] },
        Aabb { min: [0.2, 0.8, 1.9], max: [0.9, 0.84, 2.3] },
    ];
    let meshes: Vec<TriMesh> = boxes.iter().map(|b| TriMesh::cuboid("b", b.min, b.max)).collect();
    let g = OccupancyGrid::build(&meshes, bounds, 0.0, H).unwrap();
    for (pelvis, heading) in
        [([0.4f32, 0.9, 1.6], 0.0f32), ([0.44, 0.9, 1.62], 35.0), ([0.7, 0.9, 1.5], -120.0)]
    {
        let v = voxel_grid(&g, [pelvis[0], pelvis[2]], heading);
        let mut skipped = 0;
        let mut ones = 0;
        for h in 0..VOXEL_RES {
            for f in 0..VOXEL_RES {
                for l in 0..VOXEL_RES {
                    let p =
                        centre([pelvis[0] as f64, pelvis[2] as f64], heading as f64, 0.0, h, f, l);
                    let near = boxes
                        .iter()
                        .map(|b| dist_to_faces(b, p))
                        .fold(f64::INFINITY, f64::min)
                        .min(dist_to_faces(&bounds, p));
                    if near < 1e-5 {
                        skipped += 1;
                        continue;
                    }
                    let want = !inside(&bounds, p) || boxes.iter().any(|b| inside(b, p));
                    assert_eq!(
                        v.get(h, f, l) == 1,
                        want,
                        "heading {heading} voxel ({h},{f},{l}) at {p:?}"
                    );
                    ones += want as usize;
                }
            }
        }
        assert!(skipped < 30, "{skipped} voxels on a face");
        assert!(
            ones > 1000 && ones < 30000,
            "the case should mix free and occupied voxels: {ones}"
        );
        if heading == 0.0 {
            assert_eq!(skipped, 0);
        }
    }
}

/// The scene's boxes rotated about `pivot` by −90° about +Y: (dx, dz) -> (−dz, dx).
fn rotate_box(b: &Aabb, pivot: [f32; 2]) -> Aabb {
    let map = |x: f32, z: f32| [pivot[0] - (z - pivot[1]), pivot[1] + (x - pivot[0])];
    let p = map(b.min[0], b.min[2]);
    let q = map(b.max[0], b.max[2]);
    Aabb {
        min: [p[0].min(q[0]), b.min[1], p[1].min(q[1])],
        max: [p[0].max(q[0]), b.max[1], p[1].max(q[1])],
    }
}

#[test]
fn heading_90_equals_heading_0_in_the_scene_rotated_by_minus_90() {
    let pivot = [1.5f32, 1.5];
    let bounds = Aabb { min: [0.5, 0.0, 0.5], max: [2.5, 2.0, 2.5] };
    let boxes = [
        Aabb { min: [1.6, 0.0, 1.2], max: [1.9, 0.5, 1.4] },
        Aabb { min: [1.0, 0.3, 1.7], max: [1.4, 1.0, 2.04] },
        Aabb { min: [1.2, 0.0, 0.9], max: [1.3, 1.2, 1.1] },
    ];
    let g = OccupancyGrid::build(
        &boxes.iter().map(|b| TriMesh::cuboid("b", b.min, b.max)).collect::<Vec<_>>(),
        bounds,
        0.0,
        H,
    )
    .unwrap();
    let rb: Vec<TriMesh> = boxes
        .iter()
        .map(|b| rotate_box(b, pivot))
        .map(|b| TriMesh::cuboid("r", b.min, b.max))
        .collect();
    let g_rot = OccupancyGrid::build(&rb, rotate_box(&bounds, pivot), 0.0, H).unwrap();
    let a = voxel_grid(&g, pivot, 90.0);
    let b = voxel_grid(&g_rot, pivot, 0.0);
    assert!(a.count() > 500, "the boxes must show in the grid: {}", a.count());
    assert_eq!(a.data, b.data);
    // Heading 180 is heading 0 with forward and lateral both reversed.
    let z = voxel_grid(&g, pivot, 0.0);
    let r = voxel_grid(&g, pivot, 180.0);
    let n = VOXEL_RES;
    let mut same = 0;
    for h in 0..n {
        for f in 0..n {
            for l in 0..n {
                same += (r.get(h, f, l) == z.get(h, n - 1 - f, n - 1 - l)) as usize;
            }
        }
    }
    assert_eq!(same, n * n * n);
}

#[test]
fn lateral_index_grows_to_the_left() {
    // A box at +X of the pelvis at heading 0 is on the body's left (SMPL-X faces +Z): it must
    // fill the high lateral indices only.
    let bounds = Aabb { min: [0.0; 3], max: [3.0, 2.0, 3.0] };
    let b = Aabb { min: [1.8, 0.0, 1.2], max: [2.2, 1.4, 1.8] };
    let g = OccupancyGrid::build(&[TriMesh::cuboid("b", b.min, b.max)], bounds, 0.0, H).unwrap();
    let v = voxel_grid(&g, [1.5, 1.5], 0.0);
    let low: usize =
        (0..16).map(|l| (0..32).map(|f| v.get(10, f, l) as usize).sum::<usize>()).sum();
    let high: usize =
        (16..32).map(|l| (0..32).map(|f| v.get(10, f, l) as usize).sum::<usize>()).sum();
    assert_eq!(low, 0);
    assert!(high > 100);
}

#[test]
fn predictive_grid_placement_by_stage() {
    let pelvis = [1.0, 0.9, 1.0];
    let goal = [4.0, 0.0, 5.0]; // 5 m away along (0.6, 0.8)
    let c = predictive_center(pelvis, VoxelStage::Locomotion { goal });
    assert!((c[0] - (1.0 + 0.6 * PREDICTIVE_OFFSET)).abs() < 1e-5);
    assert!((c[1] - (1.0 + 0.8 * PREDICTIVE_OFFSET)).abs() < 1e-5);
    let near = [1.3, 0.0, 1.4];
    assert_eq!(predictive_center(pelvis, VoxelStage::Locomotion { goal: near }), [1.3, 1.4]);
    assert_eq!(
        predictive_center(pelvis, VoxelStage::Locomotion { goal: [1.0, 2.0, 1.0] }),
        [1.0, 1.0]
    );
    assert_eq!(
        predictive_center(pelvis, VoxelStage::SceneInteraction { object_center: [2.0, 0.5, 3.0] }),
        [2.0, 3.0]
    );

    let bounds = Aabb { min: [0.0; 3], max: [3.0, 2.0, 3.0] };
    let g = OccupancyGrid::build(
        &[TriMesh::cuboid("b", [1.6, 0.0, 1.0], [2.0, 0.5, 1.4])],
        bounds,
        0.0,
        H,
    )
    .unwrap();
    let d = dual_voxels(&g, pelvis, 20.0, VoxelStage::HandHeld);
    assert_eq!(d.current, d.predictive);
    let d = dual_voxels(
        &g,
        pelvis,
        20.0,
        VoxelStage::SceneInteraction { object_center: [1.8, 0.2, 1.2] },
    );
    assert_eq!(d.predictive.center_xz, [1.8, 1.2]);
    assert_eq!(d.predictive.heading_deg, d.current.heading_deg);
    assert_ne!(d.current.data, d.predictive.data);
}
