//! Writes imported takes with the store's own writer ([`crate::store::write_take`]): rule
//! paraphrases for clips without variants, the mirrored copy (unless the source already holds
//! mirrors), validation, the take's state with its source, and the manifest after each take.
//! A take whose input file and import settings are unchanged is skipped on a rerun.

use std::path::Path;
use std::sync::Mutex;

use lingo_schemas::{ClipRow, FrameRow, Record};
use serde::Serialize;
use sha2::{Digest, Sha256};

use super::ImportError;
use crate::frames::STORE_FPS;
use crate::mirror::{mirror_clip, mirror_frame};
use crate::pipeline::PIPELINE_VERSION;
use crate::store::{
    StorePaths, StoreStats, TakeOutput, TakeSource, TakeState, remove_stale_staging,
    write_manifest, write_take,
};
use crate::text::{Paraphraser, TextConfig};

/// Import settings that change the output (hashed into each take's state).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportSettings {
    /// Write mirrored copies (sources that hold their own mirrors never get one).
    pub mirror: bool,
    /// Text augmentation of clips that have no variants from the source.
    pub text: TextConfig,
}

impl Default for ImportSettings {
    fn default() -> Self {
        ImportSettings { mirror: true, text: TextConfig::default() }
    }
}

/// How an imported take is mirrored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mirroring {
    /// Mirror it about x = 0, the translation about this pelvis rest joint (`J0` at the
    /// take's betas, as [`mirror_frame`] wants).
    RestPelvis([f64; 3]),
    /// The source already holds mirrored copies as takes of their own: write none.
    InSource,
}

/// One take made by an importer: original rows only.
#[derive(Debug, Clone)]
pub struct ImportedTake {
    /// Take id.
    pub take_id: String,
    /// Scene id (`none` for motion without a scene).
    pub scene_id: String,
    /// Where it came from.
    pub source: TakeSource,
    /// Hash of the input it was made from.
    pub input_hash: String,
    /// Frames, in frame order.
    pub frames: Vec<FrameRow>,
    /// Clips (originals).
    pub clips: Vec<ClipRow>,
    /// How to mirror it.
    pub mirroring: Mirroring,
}

/// Writes imported takes into one store.
#[derive(Debug)]
pub struct ImportWriter {
    paths: StorePaths,
    settings: ImportSettings,
    settings_hash: String,
    paraphraser: Paraphraser,
    manifest_lock: Mutex<()>,
}

impl ImportWriter {
    /// Opens (or creates) the store for an importer; `importer` names it and anything else
    /// that changes its output (the body model), so that a change redoes the takes.
    pub fn open(
        store: &Path,
        settings: ImportSettings,
        importer: &str,
    ) -> Result<Self, ImportError> {
        std::fs::create_dir_all(store)
            .map_err(|e| ImportError::io(store, "creating the store", e))?;
        let paths = StorePaths::new(store);
        remove_stale_staging(&paths)?;
        let hash_input = serde_json::json!({
            "pipeline": PIPELINE_VERSION,
            "schema": lingo_schemas::SCHEMA_VERSION,
            "importer": importer,
            "settings": settings,
            "fps": STORE_FPS,
        });
        let settings_hash = hex::encode(Sha256::digest(hash_input.to_string()));
        let paraphraser = Paraphraser::new(settings.text.clone(), None);
        Ok(ImportWriter {
            paths,
            settings,
            settings_hash,
            paraphraser,
            manifest_lock: Mutex::new(()),
        })
    }

    /// The store's paths.
    pub fn paths(&self) -> &StorePaths {
        &self.paths
    }

    /// Whether the take is in the store from the same input and settings (nothing to do).
    pub fn unchanged(&self, take_id: &str, scene_id: &str, input_hash: &str) -> Option<TakeState> {
        let s = TakeState::load(&self.paths.state_file(take_id))?;
        (s.input_hash == input_hash
            && s.settings_hash == self.settings_hash
            && s.scene_id == scene_id
            && self.paths.frames_dir(scene_id, take_id).join("original.parquet").is_file()
            && self.paths.clips_file(scene_id, take_id).is_file())
        .then_some(s)
    }

    /// Paraphrases, mirrors, validates and writes one take, then rewrites the manifest.
    pub fn write(&self, mut take: ImportedTake) -> Result<TakeState, ImportError> {
        let label = format!("take {}", take.take_id);
        for c in &mut take.clips {
            if c.text_variants.is_empty() {
                c.text_variants = self.paraphraser.variants(&c.text).0;
            }
        }
        let mirror = match take.mirroring {
            Mirroring::RestPelvis(j0) if self.settings.mirror => Some(j0),
            _ => None,
        };
        let mirrored_frames: Vec<FrameRow> = match mirror {
            Some(j0) => take.frames.iter().map(|f| mirror_frame(f, &[], j0)).collect(),
            None => Vec::new(),
        };
        let mut clips = take.clips.clone();
        if mirror.is_some() {
            clips.extend(take.clips.iter().map(mirror_clip));
        }
        let invalid = |table: &str, e: lingo_schemas::SchemaError| ImportError::Data {
            file: label.clone(),
            key: table.into(),
            what: e.to_string(),
        };
        FrameRow::validate(&take.frames).map_err(|e| invalid("frames", e))?;
        ClipRow::validate(&clips).map_err(|e| invalid("clips", e))?;
        let state = TakeState {
            take_id: take.take_id,
            scene_id: take.scene_id,
            input_hash: take.input_hash,
            settings_hash: self.settings_hash.clone(),
            frames: take.frames.len(),
            clips: take.clips.len(),
            mirrored: mirror.is_some(),
            source: take.source,
            source_mirrored: take.mirroring == Mirroring::InSource,
            marker_layout: String::new(),
            marker_names: Vec::new(),
        };
        let out = TakeOutput { state: state.clone(), frames: take.frames, mirrored_frames, clips };
        write_take(&self.paths, &out)?;
        self.finish()?;
        Ok(state)
    }

    /// Rewrites `manifest.json` from the state files and returns the store's totals.
    pub fn finish(&self) -> Result<StoreStats, ImportError> {
        let _guard = self.manifest_lock.lock().unwrap_or_else(|p| p.into_inner());
        let _ = std::fs::remove_dir(self.paths.root.join("_staging"));
        Ok(write_manifest(&self.paths, STORE_FPS)?.stats)
    }
}
