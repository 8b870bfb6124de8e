//! The validation split: whole takes held out (so no take's motion is in both halves); a
//! store of one take is split by clip instead, mirrors following their source clip.

use std::collections::BTreeSet;

use crate::windows::Window;

/// How the windows were split.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SplitBy {
    /// Held-out takes.
    Take,
    /// Held-out clips (a store of a single take).
    Clip,
}

/// Indices of the training and validation windows.
pub fn split(windows: &[Window], fraction: f64) -> (Vec<usize>, Vec<usize>, SplitBy) {
    let takes: BTreeSet<&str> = windows.iter().map(|w| w.take_id.as_str()).collect();
    let by = if takes.len() >= 2 { SplitBy::Take } else { SplitBy::Clip };
    let key = |w: &Window| match by {
        SplitBy::Take => w.take_id.clone(),
        SplitBy::Clip => w.split_key.clone(),
    };
    let keys: BTreeSet<String> = windows.iter().map(key).collect();
    let keys: Vec<String> = keys.into_iter().collect();
    if keys.len() < 2 || fraction <= 0.0 {
        return ((0..windows.len()).collect(), Vec::new(), by);
    }
    // every k-th key (spread over the store's order), at least one, never all
    let n_val = ((keys.len() as f64 * fraction).round() as usize).clamp(1, keys.len() - 1);
    let step = keys.len() as f64 / n_val as f64;
    let held: BTreeSet<&String> =
        (0..n_val).map(|i| &keys[((i as f64 + 0.5) * step) as usize]).collect();
    let (mut tr, mut va) = (Vec::new(), Vec::new());
    for (i, w) in windows.iter().enumerate() {
        if held.contains(&key(w)) { va.push(i) } else { tr.push(i) }
    }
    (tr, va, by)
}

/// The store's clips on either side of a run's validation split, by clip id: the clips of
/// the held-out takes (or clips) and those trained on. Clips that gave no window (too short,
/// non-finite joints) are on neither side.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClipSplit {
    /// Clips whose windows were trained on.
    pub train: BTreeSet<String>,
    /// Clips whose windows were held out.
    pub held_out: BTreeSet<String>,
    /// Whether whole takes or single clips were held out.
    pub by: SplitBy,
}

/// The split `lingo train` makes of `store` under `cfg` (the same windows, the same
/// fraction), by clip: what evaluation uses so that its held-out clips were never trained on.
pub fn clip_split(
    store: &lingo_postprocess::reader::Store,
    cfg: &lingo_model::ModelConfig,
) -> Result<ClipSplit, crate::TrainError> {
    let set = crate::windows::build(store, cfg)?;
    let (tr, va, by) = split(&set.windows, cfg.train.val_fraction);
    let ids = |idx: &[usize]| -> BTreeSet<String> {
        idx.iter().map(|&i| set.windows[i].clip_id.clone()).collect()
    };
    Ok(ClipSplit { train: ids(&tr), held_out: ids(&va), by })
}
