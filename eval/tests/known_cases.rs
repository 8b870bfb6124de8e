//! The metrics on cases whose answer is known: a body standing in a box has the penetration
//! the box's geometry gives its vertices; a foot planted while it slides at 0.3 m/s gives
//! FS 0.3; a walk that stops 0.5 m short of its goal fails at 0.2 m and succeeds at 0.6 m.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_body::{BodyModel, BodyParams, POSE_LEN};
use lingo_eval::metrics::{SceneSdf, foot_sliding, locomotion, penetration, reaching};
use lingo_scene::grid::OccupancyGrid;
use lingo_scene::mesh::{Aabb, TriMesh};
use lingo_scene::query::SceneQuery;

/// Box from the floor (and below) to 0.4 m, 1 m wide, centred on the origin.
const BOX_MIN: [f64; 3] = [-0.5, -1.0, -0.5];
const BOX_MAX: [f64; 3] = [0.5, 0.4, 0.5];

/// Depth of `p` inside the box, by its geometry: the distance to the nearest face.
fn box_depth(p: [f64; 3]) -> f64 {
    let inside = (0..3).all(|k| p[k] > BOX_MIN[k] && p[k] < BOX_MAX[k]);
    if !inside {
        return 0.0;
    }
    (0..3).map(|k| (p[k] - BOX_MIN[k]).min(BOX_MAX[k] - p[k])).fold(f64::INFINITY, f64::min)
}

#[test]
fn a_body_standing_in_a_box_has_the_penetration_of_the_geometry() {
    let body = BodyModel::builtin();
    let pose = vec![0.0; POSE_LEN];
    // stand with the lowest vertex 1 cm above the floor at y = 0
    let rest = body.skin(&BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] }).unwrap();
    let low = rest.vertices.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
    let trans = [0.0, 0.01 - low, 0.0];
    let verts = body.skin(&BodyParams { betas: &[], pose: &pose, trans }).unwrap().vertices;
    let f = |a: [f64; 3]| a.map(|v| v as f32);
    let cube = TriMesh::cuboid("box", f(BOX_MIN), f(BOX_MAX));
    let bounds = Aabb { min: [-3.0, -2.0, -3.0], max: [3.0, 3.0, 3.0] };
    let grid = OccupancyGrid::build(std::slice::from_ref(&cube), bounds, 0.0, 0.02).unwrap();
    let sdf = SceneSdf::new(grid, SceneQuery::new(&[cube], bounds).unwrap());
    let p = penetration(&sdf, body, &[], &[pose.clone(), pose.clone()], &[trans, trans]).unwrap();

    let depths: Vec<f64> = verts.iter().map(|&v| box_depth(v)).collect();
    let want_sum: f64 = depths.iter().sum();
    let want_inside = depths.iter().filter(|&&d| d > 0.0).count();
    println!(
        "box: {} of {} vertices inside, summed depth {:.4} m (metric {:.4} m, {:.2}% vertices)",
        want_inside,
        verts.len(),
        want_sum,
        p.pene_mean,
        p.pene_vertex_pct
    );
    assert!(want_inside > 100, "the legs are in the box");
    assert!((p.pene_mean - want_sum).abs() < 1e-3 * want_sum, "{} vs {want_sum}", p.pene_mean);
    assert!((p.pene_max - want_sum).abs() < 1e-3 * want_sum);
    assert_eq!(p.pene_frames_pct, 100.0);
    let pct = 100.0 * want_inside as f64 / verts.len() as f64;
    assert!((p.pene_vertex_pct - pct).abs() < 0.05, "{} vs {pct}", p.pene_vertex_pct);

    // lifted 0.5 m clear of the box, nothing penetrates
    let up = [trans[0], trans[1] + 0.5, trans[2]];
    let p = penetration(&sdf, body, &[], std::slice::from_ref(&pose), &[up]).unwrap();
    assert_eq!((p.pene_mean, p.pene_frames_pct), (0.0, 0.0));
}

/// 55 joints at rest with the feet at `foot` (height, x offset).
fn frame(feet: [[f64; 3]; 4]) -> Vec<[f64; 3]> {
    let mut j = vec![[0.0, 1.0, 0.0]; 55];
    for (k, &i) in [7usize, 8, 10, 11].iter().enumerate() {
        j[i] = feet[k];
    }
    j
}

#[test]
fn a_planted_foot_sliding_at_0_3_m_s_gives_fs_0_3() {
    let fps = 30.0;
    let n = 60;
    // all four foot joints on the floor, gliding along x at 0.3 m/s
    let frames: Vec<_> = (0..n)
        .map(|t| {
            let x = 0.3 * t as f64 / fps;
            frame([[x, 0.0, 0.1], [x, 0.0, -0.1], [x + 0.1, 0.0, 0.1], [x + 0.1, 0.0, -0.1]])
        })
        .collect();
    let fs = foot_sliding(&frames, fps, 0.0).unwrap();
    assert!((fs.fs - 0.3).abs() < 1e-9, "{fs:?}");
    assert_eq!(fs.contact_pairs, (n - 1) * 4);
    // the same glide 10 cm above the floor is not contact; at 2.5 cm it counts at weight
    // 2 - sqrt(2)
    let lifted: Vec<_> =
        frames.iter().map(|f| f.iter().map(|p| [p[0], p[1] + 0.1, p[2]]).collect()).collect();
    assert_eq!(foot_sliding(&lifted, fps, 0.0).unwrap().fs, 0.0);
    let half: Vec<_> =
        frames.iter().map(|f| f.iter().map(|p| [p[0], p[1] + 0.025, p[2]]).collect()).collect();
    let fs = foot_sliding(&half, fps, 0.0).unwrap().fs;
    assert!((fs - 0.3 * (2.0 - 2f64.sqrt())).abs() < 1e-9, "{fs}");
    // a standing body does not slide
    let still: Vec<_> = (0..n).map(|_| frames[0].clone()).collect();
    assert_eq!(foot_sliding(&still, fps, 0.0).unwrap().fs, 0.0);
}

#[test]
fn a_walk_that_stops_half_a_metre_short_fails_at_0_2_and_succeeds_at_0_6() {
    let fps = 10.0;
    // 3 m along x at 1 m/s, stopping at x = 3 with the goal at x = 3.5 (and 0.9 m up: the
    // pelvis height does not count)
    let track: Vec<[f64; 3]> = (0..=30).map(|t| [t as f64 * 0.1, 0.9, 0.0]).collect();
    let goal = [3.5, 0.0, 0.0];
    let near = locomotion(&track, goal, 0.2, fps).unwrap();
    assert!(!near.success && near.time_s.is_none());
    assert!((near.final_error_m - 0.5).abs() < 1e-9);
    let far = locomotion(&track, goal, 0.6, fps).unwrap();
    assert!(far.success);
    // first within 0.6 m at x = 2.9 (frame 29)
    assert!((far.time_s.unwrap() - 2.9).abs() < 1e-9, "{:?}", far.time_s);
    // reaching counts height: a hand 0.5 m below its goal is 0.5 m away
    let hand: Vec<[f64; 3]> = vec![[1.0, 0.5, 1.0]; 5];
    let r = reaching(&hand, [1.0, 1.0, 1.0], 0.2, fps).unwrap();
    assert!(!r.success && (r.final_error_m - 0.5).abs() < 1e-12);
    assert!(locomotion(&[], goal, 0.2, fps).is_err());
    assert!(locomotion(&track, goal, -1.0, fps).is_err());
}
