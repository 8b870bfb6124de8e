//! The reader API for training: open a store, list its clips, read a clip's frames, and cut
//! a clip into windows of `W` frames at stride `S`.
//!
//! ```no_run
//! use lingo_postprocess::reader::Store;
//! let store = Store::open("store".as_ref()).unwrap();
//! for clip in store.clips().unwrap() {
//!     let frames = store.clip_frames(&clip).unwrap();
//!     for w in lingo_postprocess::reader::windows(frames.len(), 40, 10) {
//!         let _window = &frames[w];
//!     }
//! }
//! ```

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use lingo_schemas::{ClipRow, FrameRow, SchemaVersion};

use crate::store::{StoreError, StoreManifest, StorePaths, TakeSource, io, read_parquet};

/// Frames of one copy of a take, shared between callers.
type SharedFrames = std::sync::Arc<Vec<FrameRow>>;

/// An opened store.
#[derive(Debug)]
pub struct Store {
    paths: StorePaths,
    manifest: StoreManifest,
    cache: Mutex<HashMap<(String, bool), SharedFrames>>,
}

impl Store {
    /// Opens a store: reads and checks `manifest.json` (same schema major version).
    pub fn open(root: &Path) -> Result<Store, StoreError> {
        let paths = StorePaths::new(root);
        let mpath = paths.manifest();
        let text = std::fs::read_to_string(&mpath).map_err(|e| io(&mpath, e))?;
        let manifest: StoreManifest = serde_json::from_str(&text)
            .map_err(|source| StoreError::Json { file: mpath.display().to_string(), source })?;
        if !SchemaVersion::parse(&manifest.schema_version).is_some_and(|v| v.is_readable()) {
            return Err(StoreError::Version {
                file: mpath.display().to_string(),
                found: manifest.schema_version.clone(),
            });
        }
        Ok(Store { paths, manifest, cache: Mutex::new(HashMap::new()) })
    }

    /// Keeps only the takes whose source is one of `sources` (every take when it is empty);
    /// clips and frames are then read from those takes alone.
    pub fn retain_sources(&mut self, sources: &[TakeSource]) {
        if !sources.is_empty() {
            self.manifest.takes.retain(|t| sources.contains(&t.source));
        }
    }

    /// The manifest.
    pub fn manifest(&self) -> &StoreManifest {
        &self.manifest
    }

    /// Every clip of the store (originals and mirrored copies), in take order.
    pub fn clips(&self) -> Result<Vec<ClipRow>, StoreError> {
        let mut out = Vec::new();
        for t in &self.manifest.takes {
            out.extend(read_parquet::<ClipRow>(&self.paths.clips_file(&t.scene_id, &t.take_id))?);
        }
        Ok(out)
    }

    fn frames_file(&self, take: &str, mirrored: bool) -> Option<PathBuf> {
        let t = self.manifest.takes.iter().find(|t| t.take_id == take)?;
        let name = if mirrored { "mirrored.parquet" } else { "original.parquet" };
        Some(self.paths.frames_dir(&t.scene_id, take).join(name))
    }

    /// All frames of one copy of a take (cached after the first read).
    pub fn take_frames(
        &self,
        take: &str,
        mirrored: bool,
    ) -> Result<std::sync::Arc<Vec<FrameRow>>, StoreError> {
        let key = (take.to_string(), mirrored);
        if let Some(hit) = self.cache.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
            return Ok(hit.clone());
        }
        let path = self.frames_file(take, mirrored).ok_or_else(|| StoreError::Io {
            file: self.paths.manifest().display().to_string(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("no take '{take}' in the store"),
            ),
        })?;
        let rows = std::sync::Arc::new(read_parquet::<FrameRow>(&path)?);
        self.cache.lock().unwrap_or_else(|p| p.into_inner()).insert(key, rows.clone());
        Ok(rows)
    }

    /// The frames of a clip, `start_frame..end_frame` of its take's copy.
    pub fn clip_frames(&self, clip: &ClipRow) -> Result<Vec<FrameRow>, StoreError> {
        let frames = self.take_frames(&clip.take_id, clip.mirrored)?;
        let (s, e) = (clip.start_frame as usize, clip.end_frame as usize);
        // frames are stored in frame_index order from 0, so the range is an index range
        Ok(frames.iter().filter(|f| (s..e).contains(&(f.frame_index as usize))).cloned().collect())
    }

    /// Windows of `w` frames at stride `stride` over a clip, as frame rows.
    pub fn clip_windows(
        &self,
        clip: &ClipRow,
        w: usize,
        stride: usize,
    ) -> Result<Vec<Vec<FrameRow>>, StoreError> {
        let frames = self.clip_frames(clip)?;
        Ok(windows(frames.len(), w, stride).map(|r| frames[r].to_vec()).collect())
    }
}

/// Index ranges of the windows of `w` items at stride `stride` over `len` items: every start
/// `0, stride, 2·stride, …` with a whole window; none when `w` is 0, `stride` is 0 or `w > len`.
pub fn windows(len: usize, w: usize, stride: usize) -> impl Iterator<Item = Range<usize>> {
    let count = if w == 0 || stride == 0 || w > len { 0 } else { (len - w) / stride + 1 };
    (0..count).map(move |k| k * stride..k * stride + w)
}

#[cfg(test)]
mod tests {
    use super::windows;

    #[test]
    fn windows_cover_whole_windows_only() {
        let v: Vec<_> = windows(10, 4, 3).collect();
        assert_eq!(v, vec![0..4, 3..7, 6..10]);
        assert_eq!(windows(3, 4, 1).count(), 0);
        assert_eq!(windows(5, 5, 1).collect::<Vec<_>>(), vec![0..5]);
        assert_eq!(windows(5, 0, 1).count(), 0);
        assert_eq!(windows(5, 2, 0).count(), 0);
    }
}
