//! The files of a synthesis that are not model exports: `motion.parquet` with the store's
//! `frames` columns (so evaluation reads synthesized and captured motion alike),
//! `report.json` and `preview.png` (a top-down map with the pelvis path, goals and a few
//! skeletons, above a side view of the same frames).

use std::path::Path;

use lingo_body::BodyModel;
use lingo_postprocess::store::{write_atomic, write_parquet};
use lingo_scene::Scene;
use lingo_scene::grid::OccupancyGrid;
use lingo_scene::preview::{Image, TopDownOverlay, top_down};
use lingo_scene::walkable::WalkableMap;
use lingo_schemas::Hand;
use lingo_schemas::store::{FrameRow, ObjectPose};
use nalgebra::{UnitQuaternion, Vector3};

use crate::error::SynthError;
use crate::guidance::MOTION_PARENTS;
use crate::job::Synthesis;
use crate::smplx::motion_joints;
use crate::start::Frame;

fn write_err(file: &Path, e: impl std::fmt::Display) -> SynthError {
    SynthError::Write { file: file.to_path_buf(), message: e.to_string() }
}

/// The store's frame rows of `syn` (30 fps), as take `take` of `scene`.
pub fn frame_rows(
    syn: &Synthesis,
    body: &BodyModel,
    scene: &Scene,
    take: &str,
) -> Result<Vec<FrameRow>, SynthError> {
    let m = &syn.motion;
    let held = held_ranges(syn);
    (0..m.len())
        .map(|i| {
            let joints = motion_joints(body, m, i)?;
            let objects =
                syn.objects.iter().map(|t| object_pose(scene, &t.id, t.placement[i])).collect();
            let holding =
                |hand: Hand| held.iter().any(|(_, h, a, b)| *h == hand && (*a..*b).contains(&i));
            Ok(FrameRow {
                scene_id: scene.id.clone(),
                take_id: take.into(),
                frame_index: i as u32,
                time_s: i as f64 / m.fps,
                poses: m.poses[i].map(|v| v as f32),
                trans: m.trans[i].map(|v| v as f32),
                betas: m.betas.iter().map(|&b| b as f32).collect(),
                joints,
                objects,
                contact_left: holding(Hand::Left),
                contact_right: holding(Hand::Right),
                mirrored: false,
                marker_rms_m: f32::NAN,
                marker_flags: Vec::new(),
                marker_residual_m: Vec::new(),
            })
        })
        .collect()
}

/// The store's pose of an object placed by `(q, t)`: its box centre moved, and the rotation.
fn object_pose(scene: &Scene, id: &str, (q, t): ([f64; 4], [f64; 3])) -> ObjectPose {
    let c = scene.spec.object(id).map_or([0.0; 3], |o| o.aabb.center().map(f64::from));
    let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let p = rot * Vector3::from(c) + Vector3::from(t);
    ObjectPose {
        object_id: id.into(),
        translation: [p.x as f32, p.y as f32, p.z as f32],
        rotation_xyzw: q.map(|v| v as f32),
    }
}

/// Per contact: (object, hand, first frame held, frame after the last).
fn held_ranges(syn: &Synthesis) -> Vec<(&str, Hand, usize, usize)> {
    let n = syn.motion.len();
    syn.contacts
        .iter()
        .map(|c| (c.object.as_str(), c.hand, c.attach_frame, c.release_frame.unwrap_or(n)))
        .collect()
}

/// Writes `motion.parquet` (the store's `frames` table) into `dir`.
pub fn write_motion_parquet(
    dir: &Path,
    syn: &Synthesis,
    body: &BodyModel,
    scene: &Scene,
) -> Result<(), SynthError> {
    let path = dir.join("motion.parquet");
    let rows = frame_rows(syn, body, scene, "synth")?;
    write_parquet(&path, &rows).map_err(|e| write_err(&path, e))
}

/// Writes `report.json` into `dir`: the synthesis summary plus `extra` fields.
pub fn write_report(
    dir: &Path,
    syn: &Synthesis,
    extra: serde_json::Value,
) -> Result<(), SynthError> {
    let path = dir.join("report.json");
    let mut v = serde_json::to_value(syn).map_err(|e| write_err(&path, e))?;
    if let (Some(obj), serde_json::Value::Object(more)) = (v.as_object_mut(), extra) {
        obj.extend(more);
    }
    let text = serde_json::to_string_pretty(&v).map_err(|e| write_err(&path, e))?;
    write_atomic(&path, text.as_bytes()).map_err(|e| write_err(&path, e))
}

/// Writes `preview.png` into `dir`.
pub fn write_preview(
    dir: &Path,
    syn: &Synthesis,
    grid: &OccupancyGrid,
    walkable: &WalkableMap,
) -> Result<(), SynthError> {
    let path = dir.join("preview.png");
    let img = preview(syn, grid, walkable);
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| write_err(&path, e))?;
        w.write_image_data(&img.rgb).map_err(|e| write_err(&path, e))?;
    }
    write_atomic(&path, &bytes).map_err(|e| write_err(&path, e))
}

/// Frames drawn on the preview: about six, evenly spread, always the first and last.
fn shown_frames(n: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let k = 6.min(n);
    (0..k).map(|i| if k == 1 { 0 } else { i * (n - 1) / (k - 1) }).collect()
}

/// The contact sheet: top-down map over a side view.
pub fn preview(syn: &Synthesis, grid: &OccupancyGrid, walkable: &WalkableMap) -> Image {
    let path: Vec<[f32; 3]> = syn.joints.iter().map(|f| f[0]).collect();
    let goal = syn.stages.iter().rev().find_map(|s| s.goal).map(|g| g.map(|v| v as f32));
    let overlay = TopDownOverlay { path: &path, goal, ..Default::default() };
    let s = 2;
    let top = top_down(grid, Some(walkable), &overlay, s);
    let (o, cell) = (grid.origin(), grid.cell());
    let px_m = s as f32 / cell;
    let side_h = (2.2 * px_m) as usize;
    let mut img = Image::new(top.width, top.height + side_h, [245, 245, 240]);
    img.rgb[..top.rgb.len()].copy_from_slice(&top.rgb);
    let floor_y = grid.floor_y();
    let base = (top.height + side_h) as f32 - 0.1 * px_m;
    img.line([0.0, base], [img.width as f32, base], 2, [120, 120, 120]);
    let frames = shown_frames(syn.joints.len());
    for (k, &i) in frames.iter().enumerate() {
        let c = lingo_scene::preview::height_color(k as f32 / frames.len().max(1) as f32);
        let f: &Frame = &syn.joints[i];
        let to_top = |p: [f32; 3]| [(p[0] - o[0]) * px_m, (p[2] - o[2]) * px_m];
        let to_side = |p: [f32; 3]| [(p[0] - o[0]) * px_m, base - (p[1] - floor_y) * px_m];
        for (j, p) in MOTION_PARENTS.iter().enumerate() {
            if let Some(p) = *p {
                img.line(to_top(f[j]), to_top(f[p]), 2, c);
                img.line(to_side(f[j]), to_side(f[p]), 2, c);
            }
        }
    }
    img
}
