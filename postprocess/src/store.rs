//! The Parquet store (DESIGN.md §3; columns and units in `postprocess/STORE.md`):
//!
//! ```text
//! store/manifest.json                                   schema version, takes, stats
//! store/frames/scene=<scene>/take=<take>/original.parquet   30 fps body frames
//! store/frames/scene=<scene>/take=<take>/mirrored.parquet   their left/right mirror
//! store/clips/scene=<scene>/<take>.parquet              clips of the take (both copies)
//! store/scenes/<scene>/spec.json, scene.glb             the scene (built-in scenes)
//! store/_state/<take>.json                              input and settings hashes per take
//! ```
//!
//! Files are zstd(3) Parquet, floats BYTE_STREAM_SPLIT without dictionary. A take's output is
//! written in a staging folder (`_staging/<take>.<pid>/`) and renamed into place; its state
//! file is written last, so an interrupted take is simply done again on the next run, and
//! `manifest.json` is rewritten as each take finishes. A run starts by removing the staging
//! folders of dead pids ([`remove_stale_staging`]) and rewriting the manifest.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use lingo_schemas::{ClipRow, FrameRow, Record, SCHEMA_VERSION};
use parquet::arrow::{ArrowSchemaConverter, ArrowWriter};
use parquet::basic::{Compression, Encoding, Type as PhysicalType, ZstdLevel};
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

/// Version of the store's folder layout (independent of the record schema version).
pub const STORE_LAYOUT_VERSION: u32 = 1;
/// The store manifest's file name.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The scene id of motion without a scene (AMASS, BVH imports): training reads it as free
/// space with no scene token, and the store holds no `scenes/none/`.
pub const NO_SCENE: &str = "none";
/// The scene grid file of a scene given as occupancy (the LINGO release), in
/// `scenes/<scene>/`: `lingo_scene::grid::OccupancyGrid::save`'s format.
pub const SCENE_GRID_FILE: &str = "occupancy.grid";
/// Rows per Parquet row group for frames (about one minute at 30 fps).
pub const FRAME_ROW_GROUP: usize = 2048;

/// Why the store could not be written or read; names the file.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// An I/O error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// Parquet failed.
    #[error("{file}: parquet: {source}")]
    Parquet {
        /// The file.
        file: String,
        /// The error.
        source: parquet::errors::ParquetError,
    },
    /// Rows did not convert to or from the table schema.
    #[error("{file}: {source}")]
    Schema {
        /// The file.
        file: String,
        /// The error.
        source: Box<lingo_schemas::SchemaError>,
    },
    /// JSON failed.
    #[error("{file}: {source}")]
    Json {
        /// The file.
        file: String,
        /// The error.
        source: serde_json::Error,
    },
    /// An id cannot be a path component.
    #[error("{what} '{id}' cannot name a store folder (use letters, digits, '.', '_' or '-')")]
    BadId {
        /// Which id.
        what: &'static str,
        /// The id.
        id: String,
    },
    /// The store was written by an incompatible version.
    #[error("{file}: store schema version {found} cannot be read by this build ({SCHEMA_VERSION})")]
    Version {
        /// The manifest.
        file: String,
        /// Version found.
        found: String,
    },
}

pub(crate) fn io(path: &Path, source: std::io::Error) -> StoreError {
    StoreError::Io { file: path.display().to_string(), source }
}

/// Checks that an id is safe as one path component and as a Hive partition value.
pub fn check_id(what: &'static str, id: &str) -> Result<(), StoreError> {
    let ok = !id.is_empty()
        && id != "."
        && id != ".."
        && !id.starts_with(['.', '_'])
        && id.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok { Ok(()) } else { Err(StoreError::BadId { what, id: id.to_string() }) }
}

/// Paths inside a store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StorePaths {
    /// The store root.
    pub root: PathBuf,
}

impl StorePaths {
    /// Paths under `root`.
    pub fn new(root: impl Into<PathBuf>) -> StorePaths {
        StorePaths { root: root.into() }
    }
    /// `frames/scene=<scene>/take=<take>`.
    pub fn frames_dir(&self, scene: &str, take: &str) -> PathBuf {
        self.root.join("frames").join(format!("scene={scene}")).join(format!("take={take}"))
    }
    /// `clips/scene=<scene>/<take>.parquet`.
    pub fn clips_file(&self, scene: &str, take: &str) -> PathBuf {
        self.root.join("clips").join(format!("scene={scene}")).join(format!("{take}.parquet"))
    }
    /// `_state/<take>.json`.
    pub fn state_file(&self, take: &str) -> PathBuf {
        self.root.join("_state").join(format!("{take}.json"))
    }
    /// `manifest.json`.
    pub fn manifest(&self) -> PathBuf {
        self.root.join(MANIFEST_FILE)
    }
    /// `scenes/<scene>`.
    pub fn scene_dir(&self, scene: &str) -> PathBuf {
        self.root.join("scenes").join(scene)
    }
}

/// Writer settings for a table: zstd(3); every float leaf column BYTE_STREAM_SPLIT without
/// dictionary (leaf paths taken from the Parquet schema itself, so nested paths are right).
pub fn writer_properties(
    schema: &SchemaRef,
) -> Result<WriterProperties, parquet::errors::ParquetError> {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3)?))
        .set_max_row_group_row_count(Some(FRAME_ROW_GROUP));
    let descr = ArrowSchemaConverter::new().convert(schema)?;
    for col in descr.columns() {
        if matches!(col.physical_type(), PhysicalType::FLOAT | PhysicalType::DOUBLE) {
            b = b
                .set_column_dictionary_enabled(col.path().clone(), false)
                .set_column_encoding(col.path().clone(), Encoding::BYTE_STREAM_SPLIT);
        }
    }
    Ok(b.build())
}

/// Writes rows of one table as a Parquet file and fsyncs it.
pub fn write_parquet<T: Record>(path: &Path, rows: &[T]) -> Result<(), StoreError> {
    let file_name = path.display().to_string();
    let pq = |source| StoreError::Parquet { file: file_name.clone(), source };
    let schema = T::schema();
    let props = writer_properties(&schema).map_err(pq)?;
    let file = File::create(path).map_err(|e| io(path, e))?;
    let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
    for chunk in rows.chunks(FRAME_ROW_GROUP.max(1)) {
        let batch = T::to_record_batch(chunk)
            .map_err(|e| StoreError::Schema { file: file_name.clone(), source: Box::new(e) })?;
        w.write(&batch).map_err(pq)?;
    }
    let file = w.into_inner().map_err(pq)?;
    file.sync_all().map_err(|e| io(path, e))
}

/// Reads every row of a Parquet file of one table, re-attaching the stored schema (with its
/// version metadata) to each batch before decoding.
pub fn read_parquet<T: Record>(path: &Path) -> Result<Vec<T>, StoreError> {
    let file_name = path.display().to_string();
    let pq = |source| StoreError::Parquet { file: file_name.clone(), source };
    let file = File::open(path).map_err(|e| io(path, e))?;
    let builder =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(pq)?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch =
            batch.map_err(|e| pq(parquet::errors::ParquetError::ArrowError(e.to_string())))?;
        let batch: RecordBatch = batch
            .with_schema(Arc::clone(&schema))
            .map_err(|e| pq(parquet::errors::ParquetError::ArrowError(e.to_string())))?;
        rows.extend(
            T::from_record_batch(&batch)
                .map_err(|e| StoreError::Schema { file: file_name.clone(), source: Box::new(e) })?,
        );
    }
    Ok(rows)
}

/// What the store remembers about one processed take (`_state/<take>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TakeState {
    /// Take id.
    pub take_id: String,
    /// Scene id.
    pub scene_id: String,
    /// SHA-256 of the take's inputs.
    pub input_hash: String,
    /// Hash of the settings it was processed with.
    pub settings_hash: String,
    /// Store frames per copy (original, and mirrored when written).
    pub frames: usize,
    /// Clips (originals).
    pub clips: usize,
    /// Whether mirrored copies were written.
    pub mirrored: bool,
    /// Where the take's motion came from (`capture` for state files older than the field).
    #[serde(default)]
    pub source: TakeSource,
    /// The source data already holds mirrored copies as takes of their own (the LINGO
    /// release), so none was written here (`mirrored` is then false).
    #[serde(default)]
    pub source_mirrored: bool,
    /// The marker layout the take was fitted with (empty for imported motion).
    #[serde(default)]
    pub marker_layout: String,
    /// Its marker names: the order of the frames' `marker_flags` and `marker_residual_m`.
    #[serde(default)]
    pub marker_names: Vec<String>,
}

/// Where a take's motion came from; training can filter by it (`lingo train --source`).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum TakeSource {
    /// A take of the simulated actor, post-processed like a capture.
    Sim,
    /// A VICON capture (or its replay), post-processed.
    #[default]
    Capture,
    /// Imported from the LINGO dataset release (`lingo import lingo-release`).
    LingoRelease,
    /// Imported from AMASS npz files (`lingo import amass`).
    Amass,
    /// Imported from a BVH file (`lingo import bvh`).
    Bvh,
}

impl TakeSource {
    /// Every source, in manifest spelling order.
    pub const ALL: [TakeSource; 5] = [
        TakeSource::Sim,
        TakeSource::Capture,
        TakeSource::LingoRelease,
        TakeSource::Amass,
        TakeSource::Bvh,
    ];

    /// The manifest spelling (`sim`, `capture`, `lingo-release`, `amass`, `bvh`).
    pub fn as_str(self) -> &'static str {
        match self {
            TakeSource::Sim => "sim",
            TakeSource::Capture => "capture",
            TakeSource::LingoRelease => "lingo-release",
            TakeSource::Amass => "amass",
            TakeSource::Bvh => "bvh",
        }
    }

    /// Parses the manifest spelling.
    pub fn parse(text: &str) -> Option<TakeSource> {
        TakeSource::ALL.into_iter().find(|s| s.as_str() == text.trim())
    }
}

impl std::fmt::Display for TakeSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl TakeState {
    /// Loads a state file; `None` when absent or unreadable (the take is then redone).
    pub fn load(path: &Path) -> Option<TakeState> {
        serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
    }
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| io(dir, e))
}

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename, fsync of the folder).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let unique = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}.{unique}", std::process::id()));
    let written = (|| {
        use std::io::Write;
        let mut f = File::create(&tmp).map_err(|e| io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| io(&tmp, e))?;
        f.sync_all().map_err(|e| io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| io(path, e))
    })();
    if written.is_err() {
        // A failed write (a full disk) leaves the old file; the partial copy goes too.
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    sync_dir(dir)
}

/// One take's output, ready to be written.
#[derive(Debug, Clone)]
pub struct TakeOutput {
    /// State to record.
    pub state: TakeState,
    /// Original frames.
    pub frames: Vec<FrameRow>,
    /// Mirrored frames (empty when mirroring is off).
    pub mirrored_frames: Vec<FrameRow>,
    /// Clips, original and mirrored.
    pub clips: Vec<ClipRow>,
}

/// Writes a take's output atomically per file: staged, then renamed into place, the state
/// file last. A previous output of the take (also under another scene) is replaced.
pub fn write_take(paths: &StorePaths, out: &TakeOutput) -> Result<(), StoreError> {
    let (scene, take) = (&out.state.scene_id, &out.state.take_id);
    check_id("scene id", scene)?;
    check_id("take id", take)?;
    let staging = paths.root.join("_staging").join(format!("{take}.{}", std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| io(&staging, e))?;
    }
    let staged_frames = staging.join("frames");
    std::fs::create_dir_all(&staged_frames).map_err(|e| io(&staged_frames, e))?;
    write_parquet(&staged_frames.join("original.parquet"), &out.frames)?;
    if !out.mirrored_frames.is_empty() {
        write_parquet(&staged_frames.join("mirrored.parquet"), &out.mirrored_frames)?;
    }
    let staged_clips = staging.join("clips.parquet");
    write_parquet(&staged_clips, &out.clips)?;
    sync_dir(&staged_frames)?;
    sync_dir(&staging)?;

    // From here the old output goes away; without a state file the take is redone.
    let state_path = paths.state_file(take);
    let old = TakeState::load(&state_path);
    if state_path.exists() {
        std::fs::remove_file(&state_path).map_err(|e| io(&state_path, e))?;
    }
    if let Some(old) = old.filter(|o| o.scene_id != *scene) {
        remove_take_output(paths, &old.scene_id, take)?;
    }
    let frames_dir = paths.frames_dir(scene, take);
    let parent = frames_dir.parent().unwrap_or(&paths.root).to_path_buf();
    std::fs::create_dir_all(&parent).map_err(|e| io(&parent, e))?;
    if frames_dir.exists() {
        let trash = staging.join("old-frames");
        std::fs::rename(&frames_dir, &trash).map_err(|e| io(&frames_dir, e))?;
    }
    std::fs::rename(&staged_frames, &frames_dir).map_err(|e| io(&frames_dir, e))?;
    sync_dir(&parent)?;
    let clips_file = paths.clips_file(scene, take);
    let clips_dir = clips_file.parent().unwrap_or(&paths.root).to_path_buf();
    std::fs::create_dir_all(&clips_dir).map_err(|e| io(&clips_dir, e))?;
    std::fs::rename(&staged_clips, &clips_file).map_err(|e| io(&clips_file, e))?;
    sync_dir(&clips_dir)?;
    let json = serde_json::to_vec_pretty(&out.state)
        .map_err(|source| StoreError::Json { file: state_path.display().to_string(), source })?;
    write_atomic(&state_path, &json)?;
    std::fs::remove_dir_all(&staging).map_err(|e| io(&staging, e))?;
    Ok(())
}

/// Removes a take's frames folder and clips file under `scene`.
pub fn remove_take_output(paths: &StorePaths, scene: &str, take: &str) -> Result<(), StoreError> {
    let dir = paths.frames_dir(scene, take);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| io(&dir, e))?;
    }
    let clips = paths.clips_file(scene, take);
    if clips.exists() {
        std::fs::remove_file(&clips).map_err(|e| io(&clips, e))?;
    }
    Ok(())
}

/// Removes the staging folders (`_staging/<take>.<pid>/`) left by writers that no longer run
/// (a killed `postprocess`), and returns them. A folder whose pid runs now (another shard
/// writing into the same store) is left alone, and so is everything when this system has no
/// `/proc` to tell (nothing is removed on a guess). Call it before this process writes a take.
pub fn remove_stale_staging(paths: &StorePaths) -> Result<Vec<PathBuf>, StoreError> {
    let staging = paths.root.join("_staging");
    let proc_root = Path::new("/proc");
    if !staging.is_dir() || !proc_root.join("self").exists() {
        return Ok(Vec::new());
    }
    let mine = std::process::id();
    let mut removed = Vec::new();
    for e in std::fs::read_dir(&staging).map_err(|e| io(&staging, e))? {
        let p = e.map_err(|e| io(&staging, e))?.path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let Some(pid) = name.rsplit_once('.').and_then(|(_, pid)| pid.parse::<u32>().ok()) else {
            continue;
        };
        // This process has written nothing yet, so a folder with its pid is a dead one's
        // (the pid reused).
        if pid != mine && proc_root.join(pid.to_string()).exists() {
            continue;
        }
        if p.is_dir() {
            std::fs::remove_dir_all(&p).map_err(|e| io(&p, e))?;
        } else {
            std::fs::remove_file(&p).map_err(|e| io(&p, e))?;
        }
        removed.push(p);
    }
    if !removed.is_empty() {
        sync_dir(&staging)?;
    }
    removed.sort();
    Ok(removed)
}

/// The store manifest (`manifest.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreManifest {
    /// Record schema version of the tables (`MAJOR.MINOR`).
    pub schema_version: String,
    /// Folder layout version.
    pub layout_version: u32,
    /// Store frame rate, frames per second.
    pub fps: f64,
    /// Where the tables are and how they are partitioned.
    pub tables: Vec<TableInfo>,
    /// Every take in the store, by id.
    pub takes: Vec<TakeState>,
    /// Totals.
    pub stats: StoreStats,
}

/// One table of the store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableInfo {
    /// Table name (`frames`, `clips`).
    pub name: String,
    /// Glob of its files, relative to the store root.
    pub files: String,
    /// Hive partition keys in path order.
    pub partitions: Vec<String>,
}

/// Store totals.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StoreStats {
    /// Takes.
    pub takes: usize,
    /// Scenes.
    pub scenes: usize,
    /// Frame rows (originals and mirrored copies).
    pub frame_rows: usize,
    /// Clip rows (originals and mirrored copies).
    pub clip_rows: usize,
    /// Total duration of the original frames, hours.
    pub hours: f64,
    /// Takes per source (`capture`, `amass`, ...), sources with no take left out.
    #[serde(default)]
    pub sources: std::collections::BTreeMap<String, usize>,
}

/// Rebuilds `manifest.json` from the state files; the file is only rewritten when its
/// content changes (so that a rerun with nothing to do leaves the store untouched).
pub fn write_manifest(paths: &StorePaths, fps: f64) -> Result<StoreManifest, StoreError> {
    let dir = paths.root.join("_state");
    let mut takes = Vec::new();
    if dir.exists() {
        for e in std::fs::read_dir(&dir).map_err(|e| io(&dir, e))? {
            let p = e.map_err(|e| io(&dir, e))?.path();
            if p.extension().is_some_and(|x| x == "json")
                && let Some(s) = TakeState::load(&p)
            {
                takes.push(s);
            }
        }
    }
    takes.sort_by(|a, b| a.take_id.cmp(&b.take_id));
    let mut scenes: Vec<&str> = takes.iter().map(|t| t.scene_id.as_str()).collect();
    scenes.sort_unstable();
    scenes.dedup();
    let copies = |t: &TakeState| if t.mirrored { 2 } else { 1 };
    let stats = StoreStats {
        takes: takes.len(),
        scenes: scenes.len(),
        frame_rows: takes.iter().map(|t| t.frames * copies(t)).sum(),
        clip_rows: takes.iter().map(|t| t.clips * copies(t)).sum(),
        hours: takes.iter().map(|t| t.frames as f64 / fps).sum::<f64>() / 3600.0,
        sources: takes.iter().fold(Default::default(), |mut m, t| {
            *m.entry(t.source.to_string()).or_insert(0) += 1;
            m
        }),
    };
    let manifest = StoreManifest {
        schema_version: SCHEMA_VERSION.to_string(),
        layout_version: STORE_LAYOUT_VERSION,
        fps,
        tables: vec![
            TableInfo {
                name: lingo_schemas::FRAMES_TABLE.into(),
                files: "frames/scene=*/take=*/*.parquet".into(),
                partitions: vec!["scene".into(), "take".into()],
            },
            TableInfo {
                name: lingo_schemas::CLIPS_TABLE.into(),
                files: "clips/scene=*/*.parquet".into(),
                partitions: vec!["scene".into()],
            },
        ],
        takes,
        stats,
    };
    let path = paths.manifest();
    let mut json = serde_json::to_vec_pretty(&manifest)
        .map_err(|source| StoreError::Json { file: path.display().to_string(), source })?;
    json.push(b'\n');
    if std::fs::read(&path).ok().as_deref() != Some(json.as_slice()) {
        write_atomic(&path, &json)?;
    }
    Ok(manifest)
}

/// Writes the scene's interaction spec and mesh under `scenes/<id>/` for a built-in scene
/// (once; an existing folder is kept). Returns whether the scene is built in.
pub fn write_builtin_scene(paths: &StorePaths, scene: &str) -> Result<bool, StoreError> {
    check_id("scene id", scene)?;
    let (Ok(spec), Ok(glb)) =
        (lingo_scene::builtin::spec(scene), lingo_scene::builtin::glb_bytes(scene))
    else {
        return Ok(false);
    };
    let dir = paths.scene_dir(scene);
    if dir.join("spec.json").exists() && dir.join("scene.glb").exists() {
        return Ok(true);
    }
    write_scene(paths, scene, &spec, glb)?;
    Ok(true)
}

/// Writes a scene's interaction spec and GLB under `scenes/<id>/` (a composed room of the
/// simulated corpus, say), replacing what is there when it differs.
pub fn write_scene(
    paths: &StorePaths,
    scene: &str,
    spec: &lingo_scene::InteractionSpec,
    glb: &[u8],
) -> Result<(), StoreError> {
    check_id("scene id", scene)?;
    let dir = paths.scene_dir(scene);
    let json = serde_json::to_vec_pretty(spec).map_err(|source| StoreError::Json {
        file: dir.join("spec.json").display().to_string(),
        source,
    })?;
    for (name, bytes) in [("spec.json", json.as_slice()), ("scene.glb", glb)] {
        let path = dir.join(name);
        if std::fs::read(&path).ok().as_deref() != Some(bytes) {
            write_atomic(&path, bytes)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    /// A write that fails (here the rename, onto a folder that is in the way) names the path
    /// and leaves neither a changed target nor its temporary copy behind.
    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let target = dir.path().join("busy");
        std::fs::create_dir(&target).expect("folder");
        std::fs::write(target.join("inside"), "kept").expect("file");
        let err = write_atomic(&target, b"new").expect_err("a folder is in the way");
        assert!(err.to_string().contains("busy"), "{err}");
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["busy"]);
        assert_eq!(std::fs::read_to_string(target.join("inside")).expect("kept"), "kept");
    }
}
