//! Everything a run needs before its first step: the store's windows, the config (the run's
//! own on resume), text embeddings, voxels, the split and the normalisation statistics.

use std::path::{Path, PathBuf};

use lingo_model::burn::tensor::Device;
use lingo_model::checkpoint::{files, write_atomic};
use lingo_model::config::TextEncoderKind;
use lingo_model::text::{TextCache, TextEncoder};
use lingo_model::{ModelConfig, Normalisation, Schedule};
use lingo_planner::rng::SplitMix64;
use lingo_postprocess::reader::Store;

use crate::batch::Dataset;
use crate::error::TrainError;
use crate::split::{SplitBy, split};
use crate::trainer::TrainOptions;
use crate::voxels::{SceneGrids, VoxelCache};
use crate::windows::{self, WindowSet};

/// Validation draws: (window, timestep, noise seed), fixed for the run.
pub type ValDraw = (usize, usize, u64);

/// A run ready to train.
pub struct Prepared {
    /// The config in force.
    pub cfg: ModelConfig,
    /// Run directory.
    pub out: PathBuf,
    /// Windows, voxels, texts.
    pub data: Dataset,
    /// Training window indices.
    pub train_idx: Vec<usize>,
    /// Validation window indices.
    pub val_idx: Vec<usize>,
    /// Fixed validation draws.
    pub val_draws: Vec<ValDraw>,
    /// The noise schedule.
    pub schedule: Schedule,
    /// Weight of the rare stage-end windows in the scheduler's loss.
    pub pos_weight: f32,
    /// Clips shorter than one window.
    pub short_clips: usize,
    /// Things the user should know.
    pub notes: Vec<String>,
}

fn run_err(dir: &Path, message: impl Into<String>) -> TrainError {
    TrainError::Run { dir: dir.display().to_string(), message: message.into() }
}

/// The config of a resumed run, refusing one given on the command line that differs.
fn resume_config(opts: &TrainOptions) -> Result<ModelConfig, TrainError> {
    let path = opts.out.join(files::CONFIG);
    if !path.is_file() {
        return Err(run_err(
            &opts.out,
            format!("--resume: no {} (nothing to resume)", files::CONFIG),
        ));
    }
    let saved = ModelConfig::load(&path)?;
    if opts.config_given && strip_text(&saved) != strip_text(&opts.config) {
        return Err(run_err(
            &opts.out,
            format!(
                "--resume with config '{}', but the run was trained with '{}' ({}); resume without --config or start a new run",
                opts.config.name,
                saved.name,
                path.display()
            ),
        ));
    }
    Ok(saved)
}

/// The config with the text encoder choice left out (a fallback may have changed it).
fn strip_text(c: &ModelConfig) -> ModelConfig {
    let mut c = c.clone();
    c.text.encoder = TextEncoderKind::Minilm;
    c
}

/// Opens the store and cuts its windows; an empty store is an error that says why.
fn store_windows(opts: &TrainOptions, cfg: &ModelConfig) -> Result<WindowSet, TrainError> {
    let label = opts.store.display().to_string();
    if !opts.store.join("manifest.json").is_file() {
        return Err(TrainError::EmptyStore {
            store: label,
            message: "no manifest.json: not a store written by `lingo postprocess`".into(),
        });
    }
    let mut store = Store::open(&opts.store).map_err(TrainError::Store)?;
    store.retain_sources(&opts.sources);
    let set = windows::build(&store, cfg)?;
    if set.windows.is_empty() {
        return Err(TrainError::EmptyStore {
            store: label,
            message: format!(
                "no window to learn from: {} clips, {} shorter than one window ({} frames at {} store frames each){}",
                set.clips,
                set.short_clips,
                cfg.motion.window,
                cfg.motion.stride,
                source_note(&opts.sources)
            ),
        });
    }
    Ok(set)
}

/// What the source filter kept, for the empty-store message.
fn source_note(sources: &[lingo_postprocess::store::TakeSource]) -> String {
    if sources.is_empty() {
        return String::new();
    }
    let names: Vec<&str> = sources.iter().map(|s| s.as_str()).collect();
    format!(" from the takes of source {}", names.join(" or "))
}

/// Encodes every distinct text once, falling back to the hashed encoder when allowed.
fn encode_texts(
    cfg: &mut ModelConfig,
    texts: &[String],
    device: &Device,
    fallback: bool,
    notes: &mut Vec<String>,
) -> Result<Vec<Vec<f32>>, TrainError> {
    let encoder = match TextEncoder::for_kind(cfg.text.encoder, device) {
        Ok(e) => e,
        Err(e) if fallback && cfg.text.encoder == TextEncoderKind::Minilm => {
            notes.push(format!(
                "{e}; using the hashed text encoder for this run (recorded in config.json)"
            ));
            cfg.text.encoder = TextEncoderKind::Hashed;
            TextEncoder::Hashed
        }
        Err(e) => return Err(e.into()),
    };
    let mut cache = TextCache::new(encoder);
    cache.warm(texts)?;
    texts.iter().map(|t| cache.get(t).map(<[f32]>::to_vec).map_err(TrainError::from)).collect()
}

/// Voxels from the cache file when it matches the store and windows, else computed.
fn voxels(opts: &TrainOptions, set: &WindowSet) -> Result<VoxelCache, TrainError> {
    let manifest = std::fs::read(opts.store.join("manifest.json")).unwrap_or_default();
    let sources: Vec<&str> = opts.sources.iter().map(|s| s.as_str()).collect();
    let key = format!(
        "lingo-voxels 1 {:016x} {} {}",
        fnv(&manifest),
        set.windows.len(),
        sources.join(",")
    );
    let path = opts.out.join("voxels.cache");
    if let Some(c) = VoxelCache::load(&path, &key, set.windows.len()) {
        return Ok(c);
    }
    let grids = SceneGrids::load(&opts.store, &set.windows)?;
    let cache = VoxelCache::compute(&grids, &set.windows, opts.threads)?;
    cache.save(&path, &key)?;
    Ok(cache)
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x1000_0000_01b3))
}

/// Normalisation: fitted on the training windows (and written), or the run's own on resume.
fn normalisation(
    opts: &TrainOptions,
    cfg: &ModelConfig,
    set: &WindowSet,
    train_idx: &[usize],
) -> Result<Normalisation, TrainError> {
    let path = opts.out.join(files::NORMALISATION);
    if opts.resume {
        return Ok(Normalisation::load(&path)?);
    }
    let f = cfg.features();
    let frames: Vec<&[f32]> =
        train_idx.iter().flat_map(|&i| set.windows[i].motion.chunks(f)).collect();
    let n = Normalisation::fit(cfg.train.normalisation, &frames, f, train_idx.len());
    let json = serde_json::to_vec_pretty(&n).map_err(|e| run_err(&opts.out, e.to_string()))?;
    write_atomic(&path, &json)?;
    Ok(n)
}

/// Builds everything for `opts` on `device`.
pub fn prepare(opts: &TrainOptions, device: &Device) -> Result<Prepared, TrainError> {
    std::fs::create_dir_all(&opts.out).map_err(|e| run_err(&opts.out, e.to_string()))?;
    let mut cfg = if opts.resume { resume_config(opts)? } else { opts.config.clone() };
    let mut notes = Vec::new();
    let set = store_windows(opts, &cfg)?;
    let text_vecs =
        encode_texts(&mut cfg, &set.texts, device, opts.text_fallback && !opts.resume, &mut notes)?;
    if !opts.resume {
        write_atomic(&opts.out.join(files::CONFIG), cfg.to_json().as_bytes())?;
    }
    let (train_idx, val_idx, by) = split(&set.windows, cfg.train.val_fraction);
    if by == SplitBy::Clip {
        notes.push("the store holds one take: validation holds out clips of it, not takes".into());
    }
    if !set.bad_clips.is_empty() {
        notes.push(format!(
            "{} clips with non-finite joints skipped (first: {})",
            set.bad_clips.len(),
            set.bad_clips[0]
        ));
    }
    let norm = normalisation(opts, &cfg, &set, &train_idx)?;
    let vox = voxels(opts, &set)?;
    let ends = train_idx.iter().filter(|&&i| set.windows[i].stage_ends).count();
    let pos_weight = ((train_idx.len() - ends) as f32 / ends.max(1) as f32).clamp(1.0, 100.0);
    let schedule = Schedule::new(&cfg.diffusion);
    // the run's own seed on resume, so the validation draws stay those of its first part
    let seed = if opts.resume {
        crate::checkpoint::saved_seed(&opts.out).unwrap_or(opts.seed)
    } else {
        opts.seed
    };
    let mut vr = SplitMix64(seed ^ 0x76616c);
    let val_draws = (0..val_idx.len().min(256))
        .map(|k| {
            (
                val_idx[(k * val_idx.len()) / val_idx.len().min(256)],
                vr.below(schedule.steps()),
                vr.next_u64(),
            )
        })
        .collect();
    let short_clips = set.short_clips;
    Ok(Prepared {
        data: Dataset::new(set.windows, vox, text_vecs, &norm),
        cfg,
        out: opts.out.clone(),
        train_idx,
        val_idx,
        val_draws,
        schedule,
        pos_weight,
        short_clips,
        notes,
    })
}
