//! A BVH file (CMU naming, or any skeleton the body's retargeter maps) into one take with
//! scene [`NO_SCENE`]: retargeted to the body by bone directions
//! ([`lingo_body::retarget::retarget_bvh`]), resampled to 30 fps, one clip with the given text.

use std::path::Path;

use lingo_body::BodyModel;
use lingo_body::bvh::Bvh;
use lingo_body::retarget::retarget_bvh;

use super::motion::{frames_of, pelvis_clip, resample};
use super::writer::{ImportSettings, ImportWriter, ImportedTake, Mirroring};
use super::{FailedFile, ImportError, ImportReport, ImportedFile, file_hash, sanitize_id};
use crate::frames::STORE_FPS;
use crate::store::{NO_SCENE, TakeSource};

/// Imports `file` into `store` with `text` for its clip (empty: no text). A file that cannot
/// be read or retargeted is reported in [`ImportReport::failed`].
pub fn import(
    file: &Path,
    store: &Path,
    settings: ImportSettings,
    model: &BodyModel,
    model_id: &str,
    text: &str,
) -> Result<ImportReport, ImportError> {
    let writer = ImportWriter::open(store, settings, &format!("bvh model={model_id} text={text}"))?;
    let (mut imported, mut failed) = (Vec::new(), Vec::new());
    match import_file(&writer, file, model, text) {
        Ok(f) => imported.push(f),
        Err(e) => failed.push(FailedFile { file: file.to_path_buf(), error: e.to_string() }),
    }
    let store_stats = writer.finish()?;
    Ok(ImportReport { store: store.to_path_buf(), imported, failed, store_stats })
}

fn import_file(
    writer: &ImportWriter,
    file: &Path,
    model: &BodyModel,
    text: &str,
) -> Result<ImportedFile, ImportError> {
    let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let take_id = sanitize_id(&format!("bvh-{stem}"));
    let input_hash = file_hash(file)?;
    let mut report = ImportedFile {
        file: file.to_path_buf(),
        takes: vec![take_id.clone()],
        frames: 0,
        clips: 0,
        warnings: vec![],
    };
    if let Some(s) = writer.unchanged(&take_id, NO_SCENE, &input_hash) {
        (report.frames, report.clips) = (s.frames, s.clips);
        report.warnings.push("unchanged since the last import: skipped".into());
        return Ok(report);
    }
    let bvh = Bvh::load(file)?;
    let clip = resample(&retarget_bvh(&bvh, model)?, STORE_FPS);
    let frames = frames_of(&clip, model, &[], NO_SCENE, &take_id)?;
    let clips: Vec<_> =
        pelvis_clip(&frames, 1, 0..frames.len(), text.trim(), Vec::new()).into_iter().collect();
    (report.frames, report.clips) = (frames.len(), clips.len());
    let j0 = model.shaped_joints(&[])?[0];
    writer.write(ImportedTake {
        take_id,
        scene_id: NO_SCENE.into(),
        source: TakeSource::Bvh,
        input_hash,
        frames,
        clips,
        mirroring: Mirroring::RestPelvis(j0),
    })?;
    Ok(report)
}
