//! The LINGO dataset release as its readme and loader lay it out, into takes and scenes:
//!
//! ```text
//! DIR/human_pose.npy (N, 63)  human_orient.npy (N, 3)  transl_aligned.npy (N, 3)
//! DIR/human_joints_aligned.npy (N, 28, 3), Y up     scene_name.pkl  N scene names
//! DIR/start_idx.npy, end_idx.npy   one [start, end) frame range per sequence
//! DIR/left_hand_inter_frame.npy, right_hand_inter_frame.npy   (N,), -1 for none
//! DIR/text_aug.pkl                 {text: [paraphrases]}
//! DIR/language_motion_dict/language_motion_dict__inter_and_loco__16.pkl   per-segment lists
//! DIR/Scene/<name>.npy   bool (300, 100, 400) over x -3..3, y 0..2, z -4..4 m
//! DIR/Scene_vis/<name>.npy   bool (400, 100, 600) over -4..4, 0..2, -6..6 (when Scene/ lacks it)
//! ```
//!
//! Each sequence is a take (`lingo-NNNNN`) in its scene; the joints are the release's own
//! (its 28 joints are the store's set). The release already holds mirrored sequences, so
//! the takes are marked `source_mirrored` and not mirrored again. Segments with the same text
//! and conditions that overlap are merged into one clip. Scenes become `scenes/<id>/
//! occupancy.grid`, which training voxelises like a mesh scene's grid. Pickles are read by
//! [`super::pickle`] (plain data only).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::mesh::Aabb;
use lingo_schemas::store::POSE_DIM;
use lingo_schemas::{ClipRow, FrameRow, GoalKind, Hand, Stage};
use serde_pickle::Value;

use super::motion::UNLABELLED;
use super::npy::{self, expect_shape};
use super::pickle;
use super::writer::{ImportSettings, ImportWriter, ImportedTake, Mirroring};
use super::{FailedFile, ImportError, ImportReport, ImportedFile, file_hash, sanitize_id};
use crate::frames::STORE_FPS;
use crate::store::{SCENE_GRID_FILE, TakeSource, write_atomic};

/// The segment dictionary's path under the release folder.
pub const LANGUAGE_DICT: &str = "language_motion_dict/language_motion_dict__inter_and_loco__16.pkl";

/// A scene grid layout of the release: folder, cells per axis, bounds.
struct GridLayout {
    folder: &'static str,
    dims: [u64; 3],
    min: [f32; 3],
    max: [f32; 3],
}

const GRIDS: [GridLayout; 2] = [
    GridLayout {
        folder: "Scene",
        dims: [300, 100, 400],
        min: [-3.0, 0.0, -4.0],
        max: [3.0, 2.0, 4.0],
    },
    GridLayout {
        folder: "Scene_vis",
        dims: [400, 100, 600],
        min: [-4.0, 0.0, -6.0],
        max: [4.0, 2.0, 6.0],
    },
];

/// The per-frame arrays of the release.
struct Frames {
    pose: Vec<f64>,
    orient: Vec<f64>,
    transl: Vec<f64>,
    joints: Vec<f64>,
    scene: Vec<String>,
    left: Vec<i64>,
    right: Vec<i64>,
}

/// One text segment of the language dictionary (frame indices are global).
#[derive(Debug, Clone, PartialEq)]
struct Segment {
    start: usize,
    end: usize,
    texts: Vec<String>,
    end_range: usize,
    need_scene: bool,
    need_pelvis_dir: bool,
    left: i64,
    right: i64,
}

/// Imports the release folder `dir` into `store`. A scene whose grid is missing or bad is
/// reported and its takes left out; a bad `text_aug.pkl` is reported and ignored.
pub fn import(
    dir: &Path,
    store: &Path,
    settings: ImportSettings,
) -> Result<ImportReport, ImportError> {
    let writer = ImportWriter::open(store, settings, "lingo-release")?;
    let mut failed = Vec::new();
    let mut fail =
        |file: PathBuf, e: ImportError| failed.push(FailedFile { file, error: e.to_string() });
    let frames = read_frames(dir)?;
    let ranges = read_ranges(dir, frames.scene.len())?;
    let segments = read_segments(&dir.join(LANGUAGE_DICT), frames.scene.len())?;
    let aug_file = dir.join("text_aug.pkl");
    let aug = if aug_file.is_file() {
        read_text_aug(&aug_file).unwrap_or_else(|e| {
            fail(aug_file.clone(), e);
            BTreeMap::new()
        })
    } else {
        BTreeMap::new()
    };
    let data_hash = dataset_hash(dir)?;
    let mut scene_hash: BTreeMap<String, Option<String>> = BTreeMap::new();
    let mut imported = Vec::new();
    for (t, &(s, e)) in ranges.iter().enumerate() {
        let name = frames.scene[s].clone();
        let grid = scene_hash.entry(name.clone()).or_insert_with(|| {
            match write_scene(&writer, dir, &name) {
                Ok(h) => Some(h),
                Err((file, err)) => {
                    failed.push(FailedFile { file, error: err.to_string() });
                    None
                }
            }
        });
        let Some(grid_hash) = grid.clone() else { continue };
        let take_id = format!("lingo-{t:05}");
        let input_hash = format!("{data_hash}+{grid_hash}");
        let scene_id = sanitize_id(&name);
        let mut report = ImportedFile {
            file: dir.to_path_buf(),
            takes: vec![take_id.clone()],
            frames: e - s,
            clips: 0,
            warnings: vec![],
        };
        if let Some(st) = writer.unchanged(&take_id, &scene_id, &input_hash) {
            report.clips = st.clips;
            imported.push(report);
            continue;
        }
        if frames.scene[s..e].iter().any(|n| *n != name) {
            report.warnings.push(format!(
                "frames {s}..{e} change scene within the sequence; all put in '{name}'"
            ));
        }
        let rows = take_frames(&frames, s..e, &scene_id, &take_id);
        let clips = take_clips(&segments, &aug, (s, e), &rows, &mut report.warnings);
        report.clips = clips.len();
        writer.write(ImportedTake {
            take_id,
            scene_id,
            source: TakeSource::LingoRelease,
            input_hash,
            frames: rows,
            clips,
            mirroring: Mirroring::InSource,
        })?;
        imported.push(report);
    }
    let store_stats = writer.finish()?;
    Ok(ImportReport { store: store.to_path_buf(), imported, failed, store_stats })
}

/// Reads and checks the per-frame arrays (same N everywhere).
fn read_frames(dir: &Path) -> Result<Frames, ImportError> {
    let arr = |name: &str, shape: &[Option<u64>], what: &str| {
        let p = dir.join(name);
        let a = npy::read_f64(&p)?;
        expect_shape(&p, &a.shape, shape, what)?;
        Ok::<_, ImportError>(a)
    };
    let pose = arr("human_pose.npy", &[None, Some(63)], "(N, 63)")?;
    let n = pose.shape[0];
    let orient =
        arr("human_orient.npy", &[Some(n), Some(3)], &format!("({n}, 3) like human_pose.npy"))?;
    let transl =
        arr("transl_aligned.npy", &[Some(n), Some(3)], &format!("({n}, 3) like human_pose.npy"))?;
    let joints =
        arr("human_joints_aligned.npy", &[Some(n), Some(28), Some(3)], &format!("({n}, 28, 3)"))?;
    let hand = |name: &str| {
        let p = dir.join(name);
        let a = npy::read_i64(&p)?;
        expect_shape(&p, &a.shape, &[Some(n)], &format!("({n},) like human_pose.npy"))?;
        Ok::<_, ImportError>(a.data)
    };
    let (left, right) = (hand("left_hand_inter_frame.npy")?, hand("right_hand_inter_frame.npy")?);
    let sp = dir.join("scene_name.pkl");
    let names = pickle::read(&sp)?;
    let scene = pickle::list(&sp, "scene names", &names)?
        .iter()
        .map(|v| pickle::string(&sp, "scene names", v))
        .collect::<Result<Vec<_>, _>>()?;
    if scene.len() as u64 != n {
        return Err(ImportError::data(
            &sp,
            "scene names",
            format!("{} names, expected {n} (one per frame)", scene.len()),
        ));
    }
    for (name, a) in [
        ("human_pose.npy", &pose.data),
        ("transl_aligned.npy", &transl.data),
        ("human_joints_aligned.npy", &joints.data),
    ] {
        if let Some(k) = a.iter().position(|v| !v.is_finite()) {
            return Err(ImportError::data(
                &dir.join(name),
                "data",
                format!("non-finite value at element {k}"),
            ));
        }
    }
    Ok(Frames {
        pose: pose.data,
        orient: orient.data,
        transl: transl.data,
        joints: joints.data,
        scene,
        left,
        right,
    })
}

/// The sequences' `[start, end)` ranges from `start_idx.npy` and `end_idx.npy`.
fn read_ranges(dir: &Path, n: usize) -> Result<Vec<(usize, usize)>, ImportError> {
    let (sp, ep) = (dir.join("start_idx.npy"), dir.join("end_idx.npy"));
    let (s, e) = (npy::read_i64(&sp)?, npy::read_i64(&ep)?);
    expect_shape(&sp, &s.shape, &[None], "(S,)")?;
    expect_shape(
        &ep,
        &e.shape,
        &[Some(s.shape[0])],
        &format!("({},) like start_idx.npy", s.shape[0]),
    )?;
    s.data
        .iter()
        .zip(&e.data)
        .enumerate()
        .map(|(i, (&a, &b))| {
            if 0 <= a && a < b && b as usize <= n {
                Ok((a as usize, b as usize))
            } else {
                Err(ImportError::data(
                    &ep,
                    "data",
                    format!("sequence {i}: range {a}..{b}, expected 0 <= start < end <= {n}"),
                ))
            }
        })
        .collect()
}

/// The language dictionary's segments (every list the same length, indices within N).
fn read_segments(path: &Path, n: usize) -> Result<Vec<Segment>, ImportError> {
    let dict = pickle::read(path)?;
    let col = |key: &str| pickle::list(path, key, pickle::get(path, &dict, key)?);
    let starts = col("start_idx")?;
    let m = starts.len();
    let cols: Vec<&[Value]> = [
        "end_idx",
        "text",
        "end_range",
        "need_scene",
        "need_pelvis_dir",
        "left_hand_inter_frame",
        "right_hand_inter_frame",
    ]
    .iter()
    .map(|k| {
        let c = col(k)?;
        if c.len() == m {
            Ok(c)
        } else {
            Err(ImportError::data(
                path,
                k,
                format!("{} entries, expected {m} like start_idx", c.len()),
            ))
        }
    })
    .collect::<Result<_, _>>()?;
    let index = |key: &str, v: &Value, i: usize| {
        let x = pickle::int(path, key, v)?;
        if (-1..=n as i64).contains(&x) {
            Ok(x)
        } else {
            Err(ImportError::data(path, key, format!("segment {i}: frame {x} outside -1..={n}")))
        }
    };
    (0..m)
        .map(|i| {
            let (start, end) =
                (index("start_idx", &starts[i], i)?, index("end_idx", &cols[0][i], i)?);
            if start < 0 || end <= start {
                return Err(ImportError::data(
                    path,
                    "end_idx",
                    format!("segment {i}: range {start}..{end}"),
                ));
            }
            let texts = pickle::texts(path, "text", &cols[1][i])?;
            if texts.is_empty() {
                return Err(ImportError::data(path, "text", format!("segment {i}: no text")));
            }
            Ok(Segment {
                start: start as usize,
                end: end as usize,
                texts,
                end_range: index("end_range", &cols[2][i], i)?.max(0) as usize,
                need_scene: pickle::truth(path, "need_scene", &cols[3][i])?,
                need_pelvis_dir: pickle::truth(path, "need_pelvis_dir", &cols[4][i])?,
                left: index("left_hand_inter_frame", &cols[5][i], i)?,
                right: index("right_hand_inter_frame", &cols[6][i], i)?,
            })
        })
        .collect()
}

/// `text_aug.pkl`: a dict from a text to its paraphrases (a string or a list of strings).
fn read_text_aug(path: &Path) -> Result<BTreeMap<String, Vec<String>>, ImportError> {
    let v = pickle::read(path)?;
    let map = match v {
        Value::Dict(map) => map,
        other => {
            let what = format!("{}, expected a dict text -> paraphrases", pickle::kind(&other));
            return Err(ImportError::data(path, "text_aug", what));
        }
    };
    let mut out = BTreeMap::new();
    for (k, v) in map {
        let key = match k.into_value() {
            Value::String(s) => s,
            other => {
                return Err(ImportError::data(
                    path,
                    "text_aug",
                    format!("a key that is {}, expected a string", pickle::kind(&other)),
                ));
            }
        };
        out.insert(key, pickle::texts(path, "text_aug", &v)?);
    }
    Ok(out)
}

/// Hash of the release's arrays and pickles (the input of every take).
fn dataset_hash(dir: &Path) -> Result<String, ImportError> {
    let mut parts = Vec::new();
    for f in [
        "human_pose.npy",
        "human_orient.npy",
        "transl_aligned.npy",
        "human_joints_aligned.npy",
        "scene_name.pkl",
        "start_idx.npy",
        "end_idx.npy",
        "left_hand_inter_frame.npy",
        "right_hand_inter_frame.npy",
        LANGUAGE_DICT,
    ] {
        parts.push(file_hash(&dir.join(f))?);
    }
    let aug = dir.join("text_aug.pkl");
    if aug.is_file() {
        parts.push(file_hash(&aug)?);
    }
    use sha2::{Digest, Sha256};
    Ok(hex::encode(Sha256::digest(parts.join(","))))
}

/// Converts the scene's grid (`Scene/<name>.npy`, else `Scene_vis/`) and writes it into the
/// store; returns its file hash, or the file and error that stopped it.
// Once per scene, on the error path only: the error's size does not matter.
#[allow(clippy::result_large_err)]
fn write_scene(
    writer: &ImportWriter,
    dir: &Path,
    name: &str,
) -> Result<String, (PathBuf, ImportError)> {
    let Some((layout, path)) = GRIDS
        .iter()
        .map(|g| (g, dir.join(g.folder).join(format!("{name}.npy"))))
        .find(|(_, p)| p.is_file())
    else {
        let p = dir.join("Scene").join(format!("{name}.npy"));
        return Err((
            p.clone(),
            ImportError::data(
                &p,
                "scene",
                format!("no grid for scene '{name}' in Scene/ or Scene_vis/"),
            ),
        ));
    };
    let fail = |e: ImportError| (path.clone(), e);
    let a = npy::read_bool(&path).map_err(fail)?;
    let d = layout.dims;
    expect_shape(
        &path,
        &a.shape,
        &[Some(d[0]), Some(d[1]), Some(d[2])],
        &format!("({}, {}, {}) for {}/", d[0], d[1], d[2], layout.folder),
    )
    .map_err(fail)?;
    let grid = grid_of(layout, &a.data)
        .map_err(|e| fail(ImportError::data(&path, "grid", e.to_string())))?;
    let out = writer.paths().scene_dir(&sanitize_id(name)).join(SCENE_GRID_FILE);
    write_atomic(&out, &grid.to_bytes()).map_err(|e| fail(e.into()))?;
    file_hash(&path).map_err(fail)
}

/// The occupancy grid of a release grid: cell `[ix, iy, iz]` is `data[(ix·ny + iy)·nz + iz]`.
fn grid_of(layout: &GridLayout, data: &[bool]) -> Result<OccupancyGrid, lingo_scene::SceneError> {
    let cell = (layout.max[0] - layout.min[0]) / layout.dims[0] as f32;
    let mut grid = OccupancyGrid::empty(Aabb { min: layout.min, max: layout.max }, 0.0, cell)?;
    let [nx, ny, nz] = layout.dims.map(|v| v as usize);
    if grid.dims() != [nx, ny, nz] {
        return Err(lingo_scene::SceneError::InvalidParameter {
            name: "cell",
            what: format!("grid dims {:?}, expected {:?}", grid.dims(), [nx, ny, nz]),
        });
    }
    for (k, _) in data.iter().enumerate().filter(|(_, v)| **v) {
        grid.set_cell([k / (ny * nz), (k / nz) % ny, k % nz], true);
    }
    Ok(grid)
}

/// The store frames of one sequence.
fn take_frames(
    f: &Frames,
    range: std::ops::Range<usize>,
    scene: &str,
    take: &str,
) -> Vec<FrameRow> {
    let s = range.start;
    range
        .map(|g| {
            let mut poses = [0.0f32; POSE_DIM];
            for (i, v) in
                f.orient[3 * g..3 * g + 3].iter().chain(&f.pose[63 * g..63 * g + 63]).enumerate()
            {
                poses[i] = *v as f32;
            }
            let mut joints = [[0.0f32; 3]; 28];
            for (j, p) in joints.iter_mut().enumerate() {
                *p = [0, 1, 2].map(|c| f.joints[(g * 28 + j) * 3 + c] as f32);
            }
            FrameRow {
                scene_id: scene.into(),
                take_id: take.into(),
                frame_index: (g - s) as u32,
                time_s: (g - s) as f64 / STORE_FPS,
                poses,
                trans: [0, 1, 2].map(|c| f.transl[3 * g + c] as f32),
                betas: vec![0.0; 10],
                joints,
                objects: Vec::new(),
                contact_left: f.left[g] != -1,
                contact_right: f.right[g] != -1,
                mirrored: false,
                marker_rms_m: f32::NAN,
                marker_flags: Vec::new(),
                marker_residual_m: Vec::new(),
            }
        })
        .collect()
}

/// The clips of one sequence `[s, e)`: its segments merged where the same text and
/// conditions overlap, in start order.
fn take_clips(
    segments: &[Segment],
    aug: &BTreeMap<String, Vec<String>>,
    (s, e): (usize, usize),
    rows: &[FrameRow],
    warnings: &mut Vec<String>,
) -> Vec<ClipRow> {
    let mut mine: Vec<Segment> =
        segments.iter().filter(|g| g.start >= s && g.start < e).cloned().collect();
    for g in mine.iter_mut().filter(|g| g.end > e) {
        warnings.push(format!(
            "segment {}..{} runs past its sequence's end {e}: cut there",
            g.start, g.end
        ));
        g.end = e;
    }
    mine.sort_by_key(|g| (g.start, g.end));
    let mut merged: Vec<Segment> = Vec::new();
    for g in mine {
        let same = |m: &Segment| {
            m.texts == g.texts
                && m.need_scene == g.need_scene
                && m.need_pelvis_dir == g.need_pelvis_dir
                && m.left == g.left
                && m.right == g.right
                && g.start <= m.end
        };
        match merged.iter_mut().rev().find(|m| same(m)) {
            Some(m) => {
                m.end = m.end.max(g.end);
                m.end_range = m.end_range.max(g.end_range);
            }
            None => merged.push(g),
        }
    }
    merged.sort_by_key(|g| (g.start, g.end));
    merged.iter().enumerate().map(|(i, g)| segment_clip(g, aug, s, rows, i + 1)).collect()
}

/// One clip from a merged segment: a hand interaction frame makes it a grasp with the index
/// finger's goal; a pelvis direction a locomotion goal (or sit/lie goal at `end_range`); a
/// scene need an interaction at the last pelvis; else a hand-held interaction.
fn segment_clip(
    g: &Segment,
    aug: &BTreeMap<String, Vec<String>>,
    s: usize,
    rows: &[FrameRow],
    index: usize,
) -> ClipRow {
    // a frame of the take (hand contact frames may lie outside the segment)
    let local = |global: usize| global.clamp(s, s + rows.len() - 1) - s;
    let joint = |global: usize, j: usize| rows[local(global)].joints[j];
    let text = g.texts[0].clone();
    let mut variants: Vec<String> = g.texts[1..].to_vec();
    for v in aug.get(&text).into_iter().flatten() {
        if *v != text && !variants.contains(v) {
            variants.push(v.clone());
        }
    }
    let hand = [(g.left, Hand::Left, 24), (g.right, Hand::Right, 26)]
        .into_iter()
        .find(|(fr, _, _)| *fr >= 0);
    let seated = text.contains("sit down") || text.contains("lie down");
    let (stage, goal_kind, goal, hand_contact) = match hand {
        Some((fr, h, j)) => {
            (Stage::Grasp, GoalKind::Hand, Some(joint(fr as usize, j)), Some((h, fr as usize)))
        }
        None if g.need_pelvis_dir && seated => {
            (Stage::Interaction, GoalKind::Pelvis, Some(joint(g.end_range, 0)), None)
        }
        None if g.need_pelvis_dir => {
            (Stage::Locomotion, GoalKind::Pelvis, Some(joint(g.end.saturating_sub(3), 0)), None)
        }
        None if g.need_scene => {
            (Stage::Interaction, GoalKind::Pelvis, Some(joint(g.end - 1, 0)), None)
        }
        None => (Stage::Interaction, GoalKind::None, None, None),
    };
    ClipRow {
        clip_id: format!("{}-{index:03}", rows[0].take_id),
        scene_id: rows[0].scene_id.clone(),
        take_id: rows[0].take_id.clone(),
        start_frame: (g.start - s) as u32,
        end_frame: (g.end - s) as u32,
        motion_type: UNLABELLED.into(),
        stage,
        text,
        text_variants: variants,
        goal,
        goal_kind,
        object_id: None,
        hand: hand_contact.map(|(h, _)| h),
        hand_contact_frame: hand_contact
            .filter(|(_, fr)| (g.start..g.end).contains(fr))
            .map(|(_, fr)| (fr - s) as u32),
        mirrored: false,
        source_clip_id: None,
    }
}
