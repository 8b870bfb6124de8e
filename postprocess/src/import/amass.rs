//! AMASS motion files (`.npz`: `poses` N x 156 (SMPL-H) or N x 165 (SMPL-X), `trans` N x 3,
//! `betas`, `gender`, `mocap_framerate` or `mocap_frame_rate`) into takes with scene
//! [`NO_SCENE`]: turned from Z up to Y up, resampled to 30 fps, joints by forward kinematics
//! of the body model. With a HumanML3D folder, each file's `texts/<id>.txt` cuts its clips;
//! without one (or without its file) a take is one clip with no text.

use std::path::{Path, PathBuf};

use lingo_body::BodyModel;
use lingo_body::clip::MotionClip;
use lingo_body::npz::NpzIn;

use super::motion::{frames_of, pelvis_clip, resample, rotate_world, z_up_to_y_up};
use super::writer::{ImportSettings, ImportWriter, ImportedTake, Mirroring};
use super::{
    FailedFile, ImportError, ImportReport, ImportedFile, file_hash, humanml3d, sanitize_id,
};
use crate::frames::STORE_FPS;
use crate::store::{NO_SCENE, TakeSource};

/// What an AMASS import reads besides the files.
#[derive(Debug, Clone, Copy)]
pub struct AmassOptions<'a> {
    /// The body model the joints are computed with.
    pub model: &'a BodyModel,
    /// An id of that model (changes redo the takes).
    pub model_id: &'a str,
    /// A HumanML3D folder whose `texts/<id>.txt` cut clips.
    pub texts: Option<&'a Path>,
}

/// One AMASS file's arrays, checked.
struct AmassFile {
    poses: Vec<Vec<f64>>,
    trans: Vec<[f64; 3]>,
    betas: Vec<f64>,
    fps: f64,
    warnings: Vec<String>,
}

/// Imports an AMASS `.npz` file, or every `.npz` under a folder, into `store`. A bad file is
/// reported in [`ImportReport::failed`] and the others are imported.
pub fn import(
    input: &Path,
    store: &Path,
    settings: ImportSettings,
    opts: AmassOptions<'_>,
) -> Result<ImportReport, ImportError> {
    let files = npz_files(input)?;
    let importer = format!("amass model={} texts={}", opts.model_id, opts.texts.is_some());
    let writer = ImportWriter::open(store, settings, &importer)?;
    let (mut imported, mut failed) = (Vec::new(), Vec::new());
    for (path, rel) in files {
        match import_file(&writer, &path, &rel, opts) {
            Ok(f) => imported.push(f),
            Err(e) => failed.push(FailedFile { file: path, error: e.to_string() }),
        }
    }
    let store_stats = writer.finish()?;
    Ok(ImportReport { store: store.to_path_buf(), imported, failed, store_stats })
}

/// The `.npz` files to import with their id stem: the file itself, or every one under the
/// folder (sorted, ids from the relative path).
fn npz_files(input: &Path) -> Result<Vec<(PathBuf, String)>, ImportError> {
    if input.is_file() {
        let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        return Ok(vec![(input.to_path_buf(), stem)]);
    }
    let mut out = Vec::new();
    let mut stack = vec![input.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| ImportError::io(&dir, "listing", e))?;
        for e in entries {
            let p = e.map_err(|e| ImportError::io(&dir, "listing", e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "npz") {
                let rel = p.strip_prefix(input).unwrap_or(&p).with_extension("");
                let id = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("-");
                out.push((p, id));
            }
        }
    }
    out.sort();
    Ok(out)
}

fn import_file(
    writer: &ImportWriter,
    path: &Path,
    rel: &str,
    opts: AmassOptions<'_>,
) -> Result<ImportedFile, ImportError> {
    let take_id = sanitize_id(&format!("amass-{rel}"));
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let text_file = opts.texts.and_then(|d| humanml3d::text_file(d, &stem));
    let mut input_hash = file_hash(path)?;
    if let Some(t) = &text_file {
        input_hash = format!("{input_hash}+{}", file_hash(t)?);
    }
    let mut report = ImportedFile {
        file: path.to_path_buf(),
        takes: vec![take_id.clone()],
        frames: 0,
        clips: 0,
        warnings: Vec::new(),
    };
    if let Some(s) = writer.unchanged(&take_id, NO_SCENE, &input_hash) {
        (report.frames, report.clips) = (s.frames, s.clips);
        report.warnings.push("unchanged since the last import: skipped".into());
        return Ok(report);
    }
    let lines = match &text_file {
        Some(t) => Some(humanml3d::read_texts(t)?),
        None => None,
    };
    let mut data = read_amass(path)?;
    report.warnings.append(&mut data.warnings);
    let model = opts.model;
    let betas: Vec<f64> = data.betas.iter().copied().take(model.num_betas()).collect();
    let j0 = model.shaped_joints(&betas)?[0];
    let mut clip =
        MotionClip { name: rel.to_string(), fps: data.fps, poses: data.poses, trans: data.trans };
    rotate_world(&mut clip, &z_up_to_y_up(), j0);
    let clip = resample(&clip, STORE_FPS);
    let frames = frames_of(&clip, model, &betas, NO_SCENE, &take_id)?;
    let clips = match &lines {
        Some(lines) => {
            let (c, mut w) = humanml3d::clips_from_texts(&frames, lines);
            report.warnings.append(&mut w);
            c
        }
        None => {
            if opts.texts.is_some() {
                report
                    .warnings
                    .push(format!("no HumanML3D text for '{stem}': one clip without text"));
            }
            pelvis_clip(&frames, 1, 0..frames.len(), "", Vec::new()).into_iter().collect()
        }
    };
    (report.frames, report.clips) = (frames.len(), clips.len());
    writer.write(ImportedTake {
        take_id,
        scene_id: NO_SCENE.into(),
        source: TakeSource::Amass,
        input_hash,
        frames,
        clips,
        mirroring: Mirroring::RestPelvis(j0),
    })?;
    Ok(report)
}

/// Reads and checks the arrays of one AMASS file; poses of SMPL-H files (156) get zero jaw
/// and eyes and their hands at 75..165.
fn read_amass(path: &Path) -> Result<AmassFile, ImportError> {
    let mut npz = NpzIn::open(path)?;
    let bad = |key: &str, what: String| ImportError::data(path, key, what);
    let poses = npz.require_f64("poses", "(N, 156) or (N, 165)")?;
    let cols = match poses.shape[..] {
        [n, c] if n > 0 && (c == 156 || c == 165) => c as usize,
        _ => {
            return Err(bad(
                "poses",
                format!("shape {:?}, expected (N, 156) or (N, 165) with N > 0", poses.shape),
            ));
        }
    };
    let n = poses.shape[0] as usize;
    let trans = npz.require_f64("trans", "(N, 3)")?;
    if trans.shape[..] != [n as u64, 3] {
        return Err(bad("trans", format!("shape {:?}, expected ({n}, 3) like poses", trans.shape)));
    }
    let betas = npz.require_f64("betas", "(B,)")?;
    let fps_key = ["mocap_framerate", "mocap_frame_rate"]
        .into_iter()
        .find(|k| npz.has(k))
        .ok_or_else(|| {
            bad(
                "mocap_framerate",
                "missing (neither mocap_framerate nor mocap_frame_rate is in the file)".into(),
            )
        })?;
    let fps = npz.require_f64(fps_key, "a scalar")?;
    let fps = match fps.data[..] {
        [f] if f.is_finite() && f > 0.0 => f,
        _ => return Err(bad(fps_key, format!("{:?}, expected one positive frame rate", fps.data))),
    };
    let mut warnings = Vec::new();
    if !npz.has("gender") {
        warnings.push("no `gender` array".into());
    }
    let mut all = poses.data.iter().chain(&trans.data).chain(&betas.data);
    if let Some(k) = all.position(|v| !v.is_finite()) {
        return Err(bad("poses", format!("non-finite value (element {k} of poses, trans, betas)")));
    }
    let to165 = |row: &[f64]| -> Vec<f64> {
        if cols == 165 {
            return row.to_vec();
        }
        let mut p = vec![0.0; 165];
        p[..66].copy_from_slice(&row[..66]);
        p[75..].copy_from_slice(&row[66..156]);
        p
    };
    Ok(AmassFile {
        poses: poses.data.chunks(cols).map(to165).collect(),
        trans: trans.data.chunks(3).map(|c| [c[0], c[1], c[2]]).collect(),
        betas: betas.data,
        fps,
        warnings,
    })
}
