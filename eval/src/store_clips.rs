//! The store's clips as the evaluator and the interaction protocol read them: each clip's 28
//! joints at the model's 10 fps (every third store frame), its texts as ids into one list of
//! distinct strings, and which side of the training split it is on.

use std::collections::BTreeMap;
use std::path::Path;

use lingo_model::ModelConfig;
use lingo_postprocess::reader::Store;
use lingo_schemas::ClipRow;
use lingo_synth::Frame;
use lingo_train::split::{ClipSplit, clip_split};

use crate::error::EvalError;
use crate::evaluator_train::EvalClip;

/// Store frames per 10 fps frame.
pub const STRIDE: usize = 3;

/// A store clip with its motion at 10 fps.
#[derive(Debug, Clone)]
pub struct StoreClip {
    /// The clip's row.
    pub row: ClipRow,
    /// 28 joints per 10 fps frame.
    pub motion: Vec<Frame>,
    /// Indices into [`StoreClips::texts`]: the clip's text first, then its variants.
    pub texts: Vec<usize>,
}

/// Every readable clip of a store (at least two 10 fps frames) and the distinct texts.
#[derive(Debug, Clone, Default)]
pub struct StoreClips {
    /// The clips.
    pub clips: Vec<StoreClip>,
    /// Distinct texts.
    pub texts: Vec<String>,
    /// Clips skipped (too short or non-finite), by id.
    pub skipped: Vec<String>,
}

impl StoreClips {
    /// Reads every clip of `store`.
    pub fn read(store: &Store, label: &Path) -> Result<StoreClips, EvalError> {
        let err = |e: lingo_postprocess::store::StoreError| {
            EvalError::Store(format!("{}: {e}", label.display()))
        };
        let rows = store.clips().map_err(err)?;
        let mut out = StoreClips::default();
        let mut ids: BTreeMap<String, usize> = BTreeMap::new();
        for row in rows {
            let frames = store.clip_frames(&row).map_err(err)?;
            let motion: Vec<Frame> = frames.iter().step_by(STRIDE).map(|f| f.joints).collect();
            if motion.len() < 2 || motion.iter().flatten().flatten().any(|v| !v.is_finite()) {
                out.skipped.push(row.clip_id.clone());
                continue;
            }
            let mut texts = Vec::new();
            for t in std::iter::once(&row.text).chain(&row.text_variants) {
                let t = t.trim();
                if t.is_empty() {
                    continue;
                }
                let id = *ids.entry(t.to_string()).or_insert_with(|| {
                    out.texts.push(t.to_string());
                    out.texts.len() - 1
                });
                if !texts.contains(&id) {
                    texts.push(id);
                }
            }
            if texts.is_empty() {
                out.skipped.push(row.clip_id.clone());
                continue;
            }
            out.clips.push(StoreClip { row, motion, texts });
        }
        Ok(out)
    }

    /// The clips whose ids are in `ids`, as the evaluator's training clips.
    pub fn eval_clips(&self, ids: &std::collections::BTreeSet<String>) -> Vec<EvalClip> {
        self.clips
            .iter()
            .filter(|c| ids.contains(&c.row.clip_id))
            .map(|c| EvalClip {
                id: c.row.clip_id.clone(),
                motion: c.motion.clone(),
                texts: c.texts.clone(),
            })
            .collect()
    }
}

/// Opens a store, naming it in the error.
pub fn open_store(path: &Path) -> Result<Store, EvalError> {
    if !path.join("manifest.json").is_file() {
        return Err(EvalError::Store(format!(
            "{}: no manifest.json: not a store written by lingo postprocess",
            path.display()
        )));
    }
    Store::open(path).map_err(|e| EvalError::Store(format!("{}: {e}", path.display())))
}

/// The training split of `store` under `cfg`; a split with nothing held out is an error that
/// says why (one take and one clip, or `train.val_fraction` 0).
pub fn held_out_split(
    store: &Store,
    cfg: &ModelConfig,
    label: &Path,
) -> Result<ClipSplit, EvalError> {
    let split = clip_split(store, cfg)
        .map_err(|e| EvalError::Store(format!("{}: {e}", label.display())))?;
    if split.held_out.is_empty() {
        return Err(EvalError::Protocol(format!(
            "{}: the store has no held-out split under config '{}' (val_fraction {}, {} clips trained on): the interaction protocol compares held-out clips, so it needs a store of at least two takes or clips and a val_fraction above 0",
            label.display(),
            cfg.name,
            cfg.train.val_fraction,
            split.train.len()
        )));
    }
    Ok(split)
}
