//! The batch job: every take under a folder through clean-up, fitting, objects, clips, text
//! and mirroring into the store. Idempotent and resumable: each take's output is written
//! atomically, and a take whose inputs (content hash) and settings are unchanged is skipped.
//! A bad take is reported and skipped; the others go on. `shard` splits the takes across
//! machines (take `k` of the sorted list belongs to shard `k mod N`), `jobs` across threads.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use lingo_body::{BodyModel, MarkerLayout};
use lingo_scene::spec::Mobility;
use lingo_schemas::{ClipRow, FrameRow, Record};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::cleanup::{CleanupConfig, CleanupStats, clean};
use crate::clips::{Advance, Contact, cut_clips};
use crate::events::take_events;
use crate::fit::{FitConfig, Fitter, FrameFit, MarkerObs};
use crate::frames::{
    MarkerTrack, PosedJoints, STORE_FPS, WorldTransform, pose_joints, resample_markers,
    store_frame_of,
};
use crate::mirror::{marker_mirror_map, mirror_clip, mirror_frame};
use crate::objects::{Binding, ObjectInit, Pose, bind_objects};
use crate::store::{
    StorePaths, TakeOutput, TakeSource, TakeState, check_id, remove_stale_staging,
    write_builtin_scene, write_manifest, write_take,
};
use crate::takes::{RawTake, effective_input_hash, list_takes};
use crate::text::{Paraphraser, TextConfig};

/// Bumped when the pipeline's output for the same input and settings changes.
pub const PIPELINE_VERSION: u32 = 2;

/// One fitted store frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedFrame {
    /// AMASS pose (165).
    pub pose: Vec<f64>,
    /// Root translation, metres.
    pub trans: [f64; 3],
    /// Marker RMS residual, metres.
    pub marker_rms_m: f64,
    /// Per layout marker, its distance from the fitted body's marker (metres); `None` where
    /// it was not seen (empty when the solver does not report it).
    pub marker_residual_m: Vec<Option<f64>>,
}

/// A take's fitted body: shape and one frame per store frame.
#[derive(Debug, Clone)]
pub struct BodyTrack {
    /// Shape coefficients.
    pub betas: Vec<f64>,
    /// Frames, same count as the markers given.
    pub frames: Vec<FittedFrame>,
    /// A few full fits (frame index, fit) spread over the take, for the fit sheet; may be
    /// empty.
    pub sheet: Vec<(usize, FrameFit)>,
}

/// Frames shown on a take's fit sheet.
pub const SHEET_FRAMES: usize = 6;

/// Which marker layout each take is fitted with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum LayoutChoice {
    /// This layout for every take (`lingo postprocess --layout`).
    Given(MarkerLayout),
    /// The shipped layout the take's manifest names (`lingo capture import --layout`); this
    /// one, with a warning, when the manifest names no shipped layout.
    TakeOwn(MarkerLayout),
}

/// Turns a take's cleaned markers (store rate, canonical world) into body parameters. The
/// pipeline uses [`MarkerFitter`]; tests may substitute a solver with known answers.
pub trait BodySolver: Send + Sync {
    /// A string that changes whenever the solver's results would (part of the settings hash).
    fn id(&self) -> String;
    /// The body model the parameters are for (joints are derived with it).
    fn model(&self) -> &BodyModel;
    /// Fits one take whose markers are in `layout`'s order.
    fn solve(
        &self,
        take_id: &str,
        layout: &MarkerLayout,
        markers: &[MarkerObs],
    ) -> Result<BodyTrack, String>;
}

/// The real solver: per-actor calibration, then per-frame fitting ([`crate::fit`]).
#[derive(Debug)]
pub struct MarkerFitter {
    model: Cow<'static, BodyModel>,
    config: FitConfig,
    calibration_frames: usize,
    id: String,
}

impl MarkerFitter {
    /// A fitter for the built-in body or the model file at `body_model`; `layout` names the
    /// fitter in the settings hash (each take is fitted with the layout the pipeline picks
    /// for it, and a vertex layout made for another model fails that take).
    pub fn new(
        body_model: Option<&Path>,
        layout: MarkerLayout,
        config: FitConfig,
    ) -> Result<MarkerFitter, String> {
        let model = BodyModel::load_or_builtin(body_model).map_err(|e| e.to_string())?;
        let model_id = match body_model {
            Some(p) => {
                let bytes = std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?;
                hex::encode(Sha256::digest(bytes))
            }
            None => "builtin".into(),
        };
        let id = format!("marker-fitter model={model_id} layout={} config={config:?}", layout.name);
        Ok(MarkerFitter { model, config, calibration_frames: 24, id })
    }
}

impl MarkerFitter {
    /// The body model fitted.
    pub fn body(&self) -> &BodyModel {
        &self.model
    }
}

impl BodySolver for MarkerFitter {
    fn id(&self) -> String {
        self.id.clone()
    }
    fn model(&self) -> &BodyModel {
        &self.model
    }
    fn solve(
        &self,
        _take_id: &str,
        layout: &MarkerLayout,
        markers: &[MarkerObs],
    ) -> Result<BodyTrack, String> {
        let mut fitter =
            Fitter::new(&self.model, layout, self.config.clone()).map_err(|e| e.to_string())?;
        // calibration frames: evenly spread over the frames that see most markers
        let visible = |f: &MarkerObs| f.iter().filter(|m| m.is_some()).count();
        let best = markers.iter().map(visible).max().unwrap_or(0);
        let good: Vec<&MarkerObs> =
            markers.iter().filter(|f| visible(f) * 10 >= best * 9).collect();
        let step = (good.len() / self.calibration_frames.max(1)).max(1);
        let calib: Vec<MarkerObs> =
            good.iter().step_by(step).take(self.calibration_frames).map(|f| (*f).clone()).collect();
        let actor = fitter.calibrate(&calib).map_err(|e| format!("calibration: {e}"))?;
        let fits = fitter.fit_sequence(markers).map_err(|e| format!("fitting: {e}"))?;
        let step = fits.len().div_ceil(SHEET_FRAMES).max(1);
        let sheet = (step / 2..fits.len()).step_by(step).map(|k| (k, fits[k].clone())).collect();
        Ok(BodyTrack {
            betas: actor.betas,
            frames: fits
                .into_iter()
                .map(|f| FittedFrame {
                    pose: f.pose,
                    trans: f.trans,
                    marker_rms_m: f.marker_rms_m,
                    marker_residual_m: f.marker_residual_m,
                })
                .collect(),
            sheet,
        })
    }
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

/// A frame's per-marker residuals as stored: one per layout marker, NaN where not seen;
/// empty when the solver reported none (or not one per marker).
fn residual_row(residuals: &[Option<f64>], markers: usize) -> Vec<f32> {
    if residuals.len() != markers {
        return Vec::new();
    }
    residuals.iter().map(|r| r.map_or(f32::NAN, |v| v as f32)).collect()
}

/// `sim` for a take whose markers came from the simulated actor, else `capture`.
fn take_source(m: &lingo_schemas::TakeManifest) -> TakeSource {
    if m.sources.iter().any(|s| s.kind == lingo_schemas::SourceKind::Simulated) {
        TakeSource::Sim
    } else {
        TakeSource::Capture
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
    ) -> Result<RunReport, String> {
        let all = list_takes(takes_root).map_err(|e| e.to_string())?;
        let collisions = id_collisions(&all);
        let mine: Vec<PathBuf> = all
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % shard.count == shard.index)
            .map(|(_, p)| p)
            .collect();
        std::fs::create_dir_all(&self.paths.root)
            .map_err(|e| format!("{}: {e}", self.paths.root.display()))?;
        // A killed run leaves its staging folders, and may have left finished takes with no
        // manifest: clean the first and write the second before anything else.
        let stale_staging_removed = remove_stale_staging(&self.paths).map_err(|e| e.to_string())?;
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

    /// Draws the fit sheet of a processed take from the solver's sample fits.
    fn write_sheet(
        &self,
        take_id: &str,
        markers: &[MarkerObs],
        body: &BodyTrack,
        warnings: &mut Vec<String>,
    ) -> Result<(), String> {
        if body.sheet.is_empty() {
            warnings.push("the solver gave no frames for a fit sheet; none written".into());
            return Ok(());
        }
        let frames: Vec<(&MarkerObs, &FrameFit)> = body
            .sheet
            .iter()
            .filter_map(|(k, fit)| markers.get(*k).map(|obs| (obs, fit)))
            .collect();
        let img = crate::fit::sheet::draw(&frames, self.solver.model().parents());
        let path = self.sheet_path(take_id);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        crate::fit::sheet::write_png(&path, &img).map_err(|e| e.to_string())
    }

    /// Rewrites `manifest.json` from the state files (only when it changes).
    fn rewrite_manifest(&self) -> Result<crate::store::StoreManifest, String> {
        let _guard = self.manifest_lock.lock().unwrap_or_else(|p| p.into_inner());
        write_manifest(&self.paths, STORE_FPS).map_err(|e| e.to_string())
    }

    /// Processes (or skips) one take; never panics on bad input, reports it instead.
    pub fn take(&self, dir: &Path) -> TakeReport {
        let t0 = Instant::now();
        let mut report = TakeReport::new(dir);
        match self.take_inner(dir, &mut report) {
            Ok(status) => report.status = status,
            Err(e) => {
                report.status = TakeStatus::Failed;
                report.error = Some(e);
            }
        }
        report.seconds = t0.elapsed().as_secs_f64();
        report
    }

    fn take_inner(&self, dir: &Path, report: &mut TakeReport) -> Result<TakeStatus, String> {
        let take = RawTake::read(dir).map_err(|e| e.to_string())?;
        let m = &take.manifest;
        report.take_id = m.take_id.clone();
        report.scene_id = Some(m.scene_id.clone());
        check_id("take id", &m.take_id).map_err(|e| e.to_string())?;
        check_id("scene id", &m.scene_id).map_err(|e| e.to_string())?;
        // The markers on their source grid and the events: what the hash of the inputs is
        // taken over (the events at their times on the take's timeline, not the host clock).
        let world = WorldTransform::new(m.calibration.as_ref());
        let (layout, layout_note) = self.take_layout(&m.marker_layout);
        let mut track =
            MarkerTrack::from_frames(&take.frames, &layout, &world).map_err(|e| e.to_string())?;
        let ev = take_events(&take.events);
        let input_hash = effective_input_hash(&take, &ev, |t| track.time_of_host_ns(t))
            .map_err(|e| format!("hashing the take's inputs: {e}"))?;
        let state_path = self.paths.state_file(&m.take_id);
        // the take's layout is part of its settings (it may differ from take to take)
        let settings_hash =
            hex::encode(Sha256::digest(format!("{}{}", self.settings_hash, layout.to_json())));
        if let Some(s) = TakeState::load(&state_path)
            && s.input_hash == input_hash
            && s.settings_hash == settings_hash
            && self.paths.frames_dir(&s.scene_id, &s.take_id).join("original.parquet").is_file()
            && self.paths.clips_file(&s.scene_id, &s.take_id).is_file()
            && (!self.sheets || self.sheet_path(&s.take_id).is_file())
        {
            report.frames = s.frames;
            report.clips = s.clips;
            return Ok(TakeStatus::Skipped);
        }
        let warn = &mut report.warnings;
        warn.extend(layout_note);
        // Markers: clean-up, store rate.
        warn.append(&mut track.warnings);
        report.source_frames = track.frames.len();
        let (flags, stats) = clean(&mut track.frames, track.rate_hz, &self.settings.cleanup);
        report.cleanup = stats;
        let (markers, frame_flags) =
            resample_markers(&track.frames, &flags, track.rate_hz, STORE_FPS);
        let n = markers.len();
        report.frames = n;

        // Body.
        let body = self.solver.solve(&m.take_id, &layout, &markers)?;
        if body.frames.len() != n {
            return Err(format!("the fitter returned {} frames for {n}", body.frames.len()));
        }
        let model = self.solver.model();
        let mut ws = model.workspace();
        let mut posed: Vec<PosedJoints> = Vec::with_capacity(n);
        for (k, f) in body.frames.iter().enumerate() {
            if f.pose.len() != lingo_body::POSE_LEN
                || !f.pose.iter().chain(&f.trans).all(|v| v.is_finite())
            {
                return Err(format!(
                    "fitted frame {k}: pose of {} values or non-finite numbers",
                    f.pose.len()
                ));
            }
            posed.push(
                pose_joints(model, &mut ws, &body.betas, &f.pose, f.trans)
                    .map_err(|e| format!("frame {k}: {e}"))?,
            );
        }
        let mut rms: Vec<f64> =
            body.frames.iter().map(|f| f.marker_rms_m * 1000.0).filter(|v| v.is_finite()).collect();
        if !rms.is_empty() {
            report.fit_rms_mm_mean = Some(rms.iter().sum::<f64>() / rms.len() as f64);
            rms.sort_by(f64::total_cmp);
            report.fit_rms_mm_p95 = Some(rms[((rms.len() - 1) as f64 * 0.95).round() as usize]);
        }

        // Events on the frame grid.
        warn.extend(ev.warnings.iter().cloned());
        let frame_of = |host_ns: i64| store_frame_of(track.time_of_host_ns(host_ns), STORE_FPS, n);
        let advances: Vec<Advance> = ev
            .advances
            .iter()
            .map(|(t, i)| Advance { frame: frame_of(*t), instruction: i.clone() })
            .collect();
        if advances.is_empty() {
            warn.push("no instruction advances: the take has no clips".into());
        }
        let mut bindings: Vec<Binding> = Vec::new();
        for mark in &ev.marks {
            let f = frame_of(mark.host_ns);
            if mark.grasp {
                bindings.push(Binding {
                    hand: mark.hand,
                    object_id: mark.object_id.clone(),
                    grasp_frame: f,
                    release_frame: None,
                });
            } else if let Some(b) = bindings.iter_mut().rev().find(|b| {
                b.release_frame.is_none() && b.hand == mark.hand && b.object_id == mark.object_id
            }) {
                b.release_frame = Some(f.max(b.grasp_frame + 1));
            } else {
                warn.push(format!(
                    "release of '{}' by the {} hand without a grasp; ignored",
                    mark.object_id,
                    mark.hand.as_str()
                ));
            }
        }

        // Objects: hand-held objects of the scene at their scene pose.
        let mut objects: Vec<ObjectInit> = Vec::new();
        match lingo_scene::builtin::spec(&m.scene_id) {
            Ok(spec) => {
                for o in spec.objects.iter().filter(|o| o.mobility == Mobility::HandHeld) {
                    let c = o.aabb.center();
                    objects.push(ObjectInit {
                        id: o.id.clone(),
                        pose: Pose {
                            rotation: nalgebra::UnitQuaternion::identity(),
                            translation: nalgebra::Vector3::new(
                                f64::from(c[0]),
                                f64::from(c[1]),
                                f64::from(c[2]),
                            ),
                        },
                    });
                }
                write_builtin_scene(&self.paths, &m.scene_id).map_err(|e| e.to_string())?;
            }
            Err(_) => warn.push(format!(
                "scene '{}' is not built in: object poses unknown, none stored",
                m.scene_id
            )),
        }
        let window = (self.settings.grasp_window_s * STORE_FPS).round() as usize;
        let tracks = bind_objects(&objects, &bindings, &posed, window);
        warn.extend(tracks.warnings.iter().cloned());

        // Rows.
        let betas: Vec<f32> = body.betas.iter().map(|&b| b as f32).collect();
        let mut frames: Vec<FrameRow> = Vec::with_capacity(n);
        for k in 0..n {
            let f = &body.frames[k];
            let mut poses = [0.0f32; lingo_schemas::store::POSE_DIM];
            for (p, v) in poses.iter_mut().zip(&f.pose) {
                *p = *v as f32;
            }
            frames.push(FrameRow {
                scene_id: m.scene_id.clone(),
                take_id: m.take_id.clone(),
                frame_index: k as u32,
                time_s: k as f64 / STORE_FPS,
                poses,
                trans: f.trans.map(|v| v as f32),
                betas: betas.clone(),
                joints: posed[k].motion_joints(),
                objects: tracks.poses[k].clone(),
                contact_left: tracks.contact[k][0],
                contact_right: tracks.contact[k][1],
                mirrored: false,
                marker_rms_m: f.marker_rms_m as f32,
                marker_flags: frame_flags[k].clone(),
                marker_residual_m: residual_row(&f.marker_residual_m, track.names.len()),
            });
        }
        let contacts: Vec<Contact> = bindings
            .iter()
            .zip(&tracks.contact_frames)
            .map(|(b, c)| Contact { binding: b.clone(), contact_frame: *c })
            .collect();
        let (mut clips, clip_warnings) =
            cut_clips(&m.scene_id, &m.take_id, &advances, &contacts, &posed);
        warn.extend(clip_warnings);
        for c in &mut clips {
            let (v, w) = self.paraphraser.variants(&c.text);
            c.text_variants = v;
            warn.extend(w);
        }
        report.clips = clips.len();
        let mut mirrored_frames = Vec::new();
        let mut all_clips: Vec<ClipRow> = clips.clone();
        if self.settings.mirror {
            let map = marker_mirror_map(&track.names);
            // The translation mirrors about the take's body's own pelvis (the fitted betas).
            let rest_pelvis = model
                .shaped_joints(&body.betas)
                .map_err(|e| format!("pelvis rest joint for mirroring: {e}"))?[0];
            mirrored_frames = frames.iter().map(|f| mirror_frame(f, &map, rest_pelvis)).collect();
            all_clips.extend(clips.iter().map(mirror_clip));
        }
        FrameRow::validate(&frames).map_err(|e| format!("frames: {e}"))?;
        ClipRow::validate(&all_clips).map_err(|e| format!("clips: {e}"))?;
        let out = TakeOutput {
            state: TakeState {
                take_id: m.take_id.clone(),
                scene_id: m.scene_id.clone(),
                input_hash,
                settings_hash,
                frames: n,
                clips: clips.len(),
                mirrored: self.settings.mirror,
                source: take_source(m),
                source_mirrored: false,
                marker_layout: layout.name.clone(),
                marker_names: track.names.clone(),
            },
            frames,
            mirrored_frames,
            clips: all_clips,
        };
        write_take(&self.paths, &out).map_err(|e| e.to_string())?;
        if self.sheets {
            self.write_sheet(&m.take_id, &markers, &body, &mut report.warnings)?;
        }
        // The manifest names every finished take as soon as it is written, so a run killed
        // later leaves a store whose manifest matches its Parquet files.
        self.rewrite_manifest()?;
        Ok(TakeStatus::Processed)
    }
}
