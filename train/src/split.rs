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
