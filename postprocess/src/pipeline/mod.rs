//! The batch job: every take under a folder through clean-up, fitting, objects, clips, text
//! and mirroring into the store. Idempotent and resumable: each take's output is written
//! atomically, and a take whose inputs (content hash) and settings are unchanged is skipped.
//! A bad take is reported and skipped; the others go on. `shard` splits the takes across
//! machines (take `k` of the sorted list belongs to shard `k mod N`), `jobs` across threads.
//! One take's steps are in [`take`] (in the order of STORE.md), the body solver in
//! [`solver`], the errors in [`error`].

pub mod error;
pub mod solver;
mod take;

pub use error::PipelineError;
pub use solver::{BodySolver, BodyTrack, FittedFrame, MarkerFitter, SHEET_FRAMES};

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use lingo_body::MarkerLayout;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::cleanup::{CleanupConfig, CleanupStats};
use crate::fit::residuals::{MarkerResidual, ResidualOutlier};
use crate::frames::STORE_FPS;
use crate::store::{StorePaths, remove_stale_staging, write_manifest};
use crate::takes::list_takes;
use crate::text::{Paraphraser, TextConfig};

/// Bumped when the pipeline's output for the same input and settings changes.
pub const PIPELINE_VERSION: u32 = 2;

/// Which marker layout each take is fitted with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum LayoutChoice {
    /// This layout for every take (`lingo postprocess --layout`).
    Given(MarkerLayout),
    /// The shipped layout the take's manifest names (`lingo capture import --layout`); this
    /// one, with a warning, when the manifest names no shipped layout.
    TakeOwn(MarkerLayout),
}

/// Pipeline settings (everything that changes the output is hashed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    /// Marker clean-up.
    pub cleanup: CleanupConfig,
    /// Text augmentation.
    pub text: TextConfig,
    /// Write mirrored copies.
    pub mirror: bool,
    /// Frames either side of a marked grasp searched for the closest approach, seconds.
    pub grasp_window_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            cleanup: CleanupConfig::default(),
            text: TextConfig::default(),
            mirror: true,
            grasp_window_s: 0.5,
        }
    }
}

/// Which takes this run handles: shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Every take.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N` with `0 <= I < N`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| format!("shard '{text}': expected I/N, e.g. 0/4"))?;
        let index: usize =
            i.trim().parse().map_err(|_| format!("shard '{text}': I is not a number"))?;
        let count: usize =
            n.trim().parse().map_err(|_| format!("shard '{text}': N is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("shard '{text}': need 0 <= I < N"));
        }
        Ok(Shard { index, count })
    }
}

/// What happened to a take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TakeStatus {
    /// Processed and written.
    Processed,
    /// Inputs and settings unchanged: nothing done.
    Skipped,
    /// Could not be processed (see `error`).
    Failed,
}

/// Per-take report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TakeReport {
    /// Take folder.
    pub dir: PathBuf,
    /// Take id (folder name when the manifest could not be read).
    pub take_id: String,
    /// Outcome.
    pub status: TakeStatus,
    /// Why it failed.
    pub error: Option<String>,
    /// Scene.
    pub scene_id: Option<String>,
    /// VICON frames on the source grid.
    pub source_frames: usize,
    /// Store frames (30 fps, per copy).
    pub frames: usize,
    /// Clean-up counts.
    pub cleanup: CleanupStats,
    /// Mean per-frame marker RMS, millimetres.
    pub fit_rms_mm_mean: Option<f64>,
    /// 95th percentile of per-frame marker RMS, millimetres.
    pub fit_rms_mm_p95: Option<f64>,
    /// Per layout marker: frames seen, median, 95th percentile and RMS residual (mm).
    pub marker_residuals: Vec<MarkerResidual>,
    /// Markers fitted far worse than the others ([`crate::fit::residuals::OutlierRule`]); each is also a warning.
    pub residual_outliers: Vec<ResidualOutlier>,
    /// Clips (originals).
    pub clips: usize,
    /// Notes.
    pub warnings: Vec<String>,
    /// Wall time, seconds.
    pub seconds: f64,
}

impl TakeReport {
    fn new(dir: &Path) -> TakeReport {
        TakeReport {
            dir: dir.to_path_buf(),
            take_id: dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            status: TakeStatus::Failed,
            error: None,
            scene_id: None,
            source_frames: 0,
            frames: 0,
            cleanup: CleanupStats::default(),
            fit_rms_mm_mean: None,
            fit_rms_mm_p95: None,
            marker_residuals: vec![],
            residual_outliers: vec![],
            clips: 0,
            warnings: vec![],
            seconds: 0.0,
        }
    }
}

impl TakeReport {
    /// A take that failed before it was read.
    fn failed(dir: &Path, error: String) -> TakeReport {
        TakeReport { error: Some(error), ..TakeReport::new(dir) }
    }
}

/// Take folders whose `take.json` names a take id that another folder also names (copies,
/// or the same id from two capture machines), with the error each gets: the store is keyed
/// by take id, so processing both would let the last one overwrite the first.
fn id_collisions(dirs: &[PathBuf]) -> std::collections::HashMap<PathBuf, String> {
    let mut by_id: std::collections::BTreeMap<String, Vec<&PathBuf>> = Default::default();
    for d in dirs {
        let id = std::fs::read_to_string(d.join(crate::takes::MANIFEST_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v.get("take_id").and_then(|x| x.as_str()).map(str::to_string));
        if let Some(id) = id {
            by_id.entry(id).or_default().push(d);
        }
    }
    let mut out = std::collections::HashMap::new();
    for (id, ds) in by_id.into_iter().filter(|(_, ds)| ds.len() > 1) {
        let names: Vec<String> = ds.iter().map(|d| d.display().to_string()).collect();
        for d in &ds {
            out.insert(
                (*d).clone(),
                format!(
                    "the same take id '{id}' is in {}: rename one take's id in its take.json",
                    names.join(" and ")
                ),
            );
        }
    }
    out
}

/// The whole run's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// Store root.
    pub store: PathBuf,
    /// Shard handled.
    pub shard: Shard,
    /// Takes processed.
    pub processed: usize,
    /// Takes skipped (unchanged).
    pub skipped: usize,
    /// Takes failed.
    pub failed: usize,
    /// Per take, in take order.
    pub takes: Vec<TakeReport>,
    /// The store's totals after the run.
    pub store_stats: crate::store::StoreStats,
    /// Staging folders of killed runs (dead pids) removed at the start.
    pub stale_staging_removed: Vec<PathBuf>,
}

impl RunReport {
    /// A plain-text table, one row per take.
    pub fn table(&self) -> String {
        let mut s = String::new();
        for p in &self.stale_staging_removed {
            s.push_str(&format!("removed the staging folder of a killed run: {}\n", p.display()));
        }
        s += &format!(
            "{:<28} {:<9} {:>7} {:>7} {:>6} {:>7} {:>7} {:>5} {:>8}\n",
            "take", "status", "src fr", "frames", "gaps", "filled", "rms mm", "clips", "warnings"
        );
        for t in &self.takes {
            let rms = t.fit_rms_mm_mean.map_or("-".to_string(), |r| format!("{r:.2}"));
            let status = match t.status {
                TakeStatus::Processed => "processed",
                TakeStatus::Skipped => "skipped",
                TakeStatus::Failed => "FAILED",
            };
            s.push_str(&format!(
                "{:<28} {:<9} {:>7} {:>7} {:>6} {:>7} {:>7} {:>5} {:>8}\n",
                t.take_id,
                status,
                t.source_frames,
                t.frames,
                t.cleanup.gaps,
                t.cleanup.gaps_filled,
                rms,
                t.clips,
                t.warnings.len()
            ));
            if let Some(e) = &t.error {
                s.push_str(&format!("    error: {e}\n"));
            }
            for o in &t.residual_outliers {
                s.push_str(&format!("    warning: {}\n", o.message()));
            }
        }
        s.push_str(&format!(
            "{} processed, {} skipped, {} failed; store: {} takes, {} frame rows, {} clip rows\n",
            self.processed,
            self.skipped,
            self.failed,
            self.store_stats.takes,
            self.store_stats.frame_rows,
            self.store_stats.clip_rows
        ));
        s
    }
}

/// A configured pipeline.
pub struct Pipeline<'a> {
    paths: StorePaths,
    settings: Settings,
    settings_hash: String,
    solver: &'a dyn BodySolver,
    layouts: LayoutChoice,
    sheets: bool,
    paraphraser: Paraphraser,
    /// Serialises this process's rewrites of `manifest.json` (one per finished take).
    manifest_lock: Mutex<()>,
}

impl std::fmt::Debug for Pipeline<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline")
            .field("store", &self.paths.root)
            .field("settings", &self.settings)
            .finish()
    }
}

impl<'a> Pipeline<'a> {
    /// A pipeline writing into `store` with `solver` and the marker `layout` for every take.
    pub fn new(
        store: &Path,
        settings: Settings,
        solver: &'a dyn BodySolver,
        layout: MarkerLayout,
    ) -> Pipeline<'a> {
        Self::with_layouts(store, settings, solver, LayoutChoice::Given(layout))
    }

    /// A pipeline whose takes are fitted with the layouts `layouts` picks.
    pub fn with_layouts(
        store: &Path,
        settings: Settings,
        solver: &'a dyn BodySolver,
        layouts: LayoutChoice,
    ) -> Pipeline<'a> {
        let hash_input = serde_json::json!({
            "pipeline": PIPELINE_VERSION,
            "schema": lingo_schemas::SCHEMA_VERSION,
            "settings": settings,
            "solver": solver.id(),
            "layouts": layouts,
            "fps": STORE_FPS,
        });
        let settings_hash = hex::encode(Sha256::digest(hash_input.to_string()));
        let cache = store.join("_cache").join("paraphrases.json");
        if settings.text.chat.is_some() {
            let _ = std::fs::create_dir_all(store.join("_cache"));
        }
        let paraphraser = Paraphraser::new(settings.text.clone(), Some(&cache));
        Pipeline {
            paths: StorePaths::new(store),
            settings,
            settings_hash,
            solver,
            layouts,
            sheets: false,
            paraphraser,
            manifest_lock: Mutex::new(()),
        }
    }

    /// Also writes each processed take's fit sheet, `STORE/_reports/sheets/TAKE.png`
    /// ([`crate::fit::sheet`]); a take without one is processed again even when unchanged.
    pub fn with_sheets(mut self, on: bool) -> Pipeline<'a> {
        self.sheets = on;
        self
    }

    /// Where a take's fit sheet goes.
    pub fn sheet_path(&self, take_id: &str) -> PathBuf {
        self.paths.root.join("_reports").join("sheets").join(format!("{take_id}.png"))
    }

    /// The layout a take is fitted with, and a note when it is not the one it names.
    fn take_layout(&self, named: &str) -> (Cow<'_, MarkerLayout>, Option<String>) {
        match &self.layouts {
            LayoutChoice::Given(l) => {
                let note = (named != l.name).then(|| {
                    format!(
                        "manifest names marker layout '{named}'; markers matched by name \
                         against '{}'",
                        l.name
                    )
                });
                (Cow::Borrowed(l), note)
            }
            LayoutChoice::TakeOwn(fallback) => match MarkerLayout::named(named) {
                Some(l) => (Cow::Owned(l), None),
                None => (
                    Cow::Borrowed(fallback),
                    Some(format!(
                        "manifest names marker layout '{named}', which is not a shipped layout \
                         ({}); markers matched by name against '{}' (give --layout FILE)",
                        MarkerLayout::shipped_names().join(", "),
                        fallback.name
                    )),
                ),
            },
        }
    }

    /// Runs every take of `takes_root` in `shard` on `jobs` threads; `progress` shows a bar.
    pub fn run(
        &self,
        takes_root: &Path,
        shard: Shard,
        jobs: usize,
        progress: bool,
    ) -> Result<RunReport, PipelineError> {
        let all = list_takes(takes_root)?;
        let collisions = id_collisions(&all);
        let mine: Vec<PathBuf> = all
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % shard.count == shard.index)
            .map(|(_, p)| p)
            .collect();
        std::fs::create_dir_all(&self.paths.root).map_err(|source| PipelineError::Io {
            file: self.paths.root.display().to_string(),
            source,
        })?;
        // A killed run leaves its staging folders, and may have left finished takes with no
        // manifest: clean the first and write the second before anything else.
        let stale_staging_removed = remove_stale_staging(&self.paths)?;
        self.rewrite_manifest()?;
        let bar = if progress {
            let b = indicatif::ProgressBar::new(mine.len() as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} takes {elapsed} {msg}",
            ) {
                b.set_style(style);
            }
            b
        } else {
            indicatif::ProgressBar::hidden()
        };
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<Option<TakeReport>>> = Mutex::new(vec![None; mine.len()]);
        std::thread::scope(|s| {
            for _ in 0..jobs.clamp(1, mine.len().max(1)) {
                s.spawn(|| {
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        let Some(dir) = mine.get(k) else { break };
                        bar.set_message(
                            dir.file_name()
                                .map(|n| n.to_string_lossy().into_owned())
                                .unwrap_or_default(),
                        );
                        let r = match collisions.get(dir) {
                            Some(err) => TakeReport::failed(dir, err.clone()),
                            None => self.take(dir),
                        };
                        results.lock().unwrap_or_else(|p| p.into_inner())[k] = Some(r);
                        bar.inc(1);
                    }
                });
            }
        });
        bar.finish_and_clear();
        // the staging folder is empty unless a write failed midway
        let _ = std::fs::remove_dir(self.paths.root.join("_staging"));
        let takes: Vec<TakeReport> =
            results.into_inner().unwrap_or_else(|p| p.into_inner()).into_iter().flatten().collect();
        let manifest = self.rewrite_manifest()?;
        let count = |s: TakeStatus| takes.iter().filter(|t| t.status == s).count();
        Ok(RunReport {
            store: self.paths.root.clone(),
            shard,
            processed: count(TakeStatus::Processed),
            skipped: count(TakeStatus::Skipped),
            failed: count(TakeStatus::Failed),
            takes,
            store_stats: manifest.stats,
            stale_staging_removed,
        })
    }

    /// Rewrites `manifest.json` from the state files (only when it changes).
    fn rewrite_manifest(&self) -> Result<crate::store::StoreManifest, PipelineError> {
        let _guard = self.manifest_lock.lock().unwrap_or_else(|p| p.into_inner());
        Ok(write_manifest(&self.paths, STORE_FPS)?)
    }

    /// Processes (or skips) one take; never panics on bad input, reports it instead.
    pub fn take(&self, dir: &Path) -> TakeReport {
        let t0 = Instant::now();
        let mut report = TakeReport::new(dir);
        match self.take_inner(dir, &mut report) {
            Ok(status) => report.status = status,
            Err(e) => {
                report.status = TakeStatus::Failed;
                report.error = Some(e.to_string());
            }
        }
        report.seconds = t0.elapsed().as_secs_f64();
        report
    }
}
