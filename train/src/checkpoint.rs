//! Writing and reading a run's checkpoint: the safetensors weights for synthesis, and for
//! `--resume` the burnpack records (which keep the parameter ids the optimiser state is keyed
//! by), the optimiser states, the step and the RNG state in `state.json` with the sha256 of
//! every file it belongs with. Each file is replaced atomically and `state.json` last, so a
//! crash mid-checkpoint is detected on resume rather than mixing two steps.

use std::io::Read;
use std::path::{Path, PathBuf};

use lingo_model::burn::module::Module;
use lingo_model::burn::optim::ModuleOptimizer;
use lingo_model::burn::store::ModuleRecord;
use lingo_model::checkpoint::{files, save_weights, write_atomic};
use lingo_model::{Denoiser, StageScheduler};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::TrainError;

/// Resume-only files.
const MODEL_REC: &str = "model.bpk";
const SCHED_REC: &str = "scheduler.bpk";
const OPTIM: &str = "optimizer.bpk";
const SCHED_OPTIM: &str = "scheduler_optimizer.bpk";
/// The step, RNG and file hashes.
pub const STATE: &str = "state.json";

/// `state.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// Steps done.
    pub step: usize,
    /// The host RNG's state after that step.
    pub rng: u64,
    /// The seed the run started from.
    pub seed: u64,
    /// sha256 of each checkpoint file, by name.
    pub files: Vec<(String, String)>,
}

/// What a checkpoint holds in memory.
pub struct Snapshot<'a> {
    /// Denoiser being trained (autodiff device).
    pub model: &'a Denoiser,
    /// Its EMA (plain device).
    pub ema: &'a Denoiser,
    /// Scheduler being trained.
    pub sched: &'a StageScheduler,
    /// Optimiser of the denoiser.
    pub optim: &'a ModuleOptimizer,
    /// Optimiser of the scheduler.
    pub sched_optim: &'a ModuleOptimizer,
    /// Steps done.
    pub step: usize,
    /// RNG state.
    pub rng: u64,
    /// Seed.
    pub seed: u64,
}

fn run_err(dir: &Path, message: String) -> TrainError {
    TrainError::Run { dir: dir.display().to_string(), message }
}

/// Saves a record-writing closure's output to `name` atomically (temp, fsync, rename).
fn save_via(
    dir: &Path,
    name: &str,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), TrainError> {
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    write(&tmp).map_err(|e| run_err(dir, format!("writing {name}: {e}")))?;
    let bytes = std::fs::read(&tmp).map_err(|e| run_err(dir, format!("{}: {e}", tmp.display())))?;
    let _ = std::fs::remove_file(&tmp);
    write_atomic(&dir.join(name), &bytes).map_err(TrainError::Model)
}

/// Writes the whole checkpoint into `dir`.
pub fn save(dir: &Path, s: &Snapshot) -> Result<(), TrainError> {
    save_via(dir, OPTIM, |p| s.optim.save(p).map_err(|e| e.to_string()))?;
    save_via(dir, SCHED_OPTIM, |p| s.sched_optim.save(p).map_err(|e| e.to_string()))?;
    save_via(dir, MODEL_REC, |p| s.model.clone().into_record().save(p).map_err(|e| e.to_string()))?;
    save_via(dir, SCHED_REC, |p| s.sched.clone().into_record().save(p).map_err(|e| e.to_string()))?;
    save_weights(&s.model.valid(), &dir.join(files::MODEL))?;
    save_weights(s.ema, &dir.join(files::EMA))?;
    save_weights(&s.sched.valid(), &dir.join(files::SCHEDULER))?;
    let mut hashes = Vec::new();
    for name in
        [OPTIM, SCHED_OPTIM, MODEL_REC, SCHED_REC, files::MODEL, files::EMA, files::SCHEDULER]
    {
        hashes.push((name.to_string(), sha256_file(&dir.join(name))?));
    }
    let state = TrainState { step: s.step, rng: s.rng, seed: s.seed, files: hashes };
    let json = serde_json::to_vec_pretty(&state).map_err(|e| run_err(dir, e.to_string()))?;
    write_atomic(&dir.join(STATE), &json).map_err(TrainError::Model)
}

fn sha256_file(path: &Path) -> Result<String, TrainError> {
    let mut f = std::fs::File::open(path)
        .map_err(|e| TrainError::Run { dir: path.display().to_string(), message: e.to_string() })?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| TrainError::Run {
            dir: path.display().to_string(),
            message: e.to_string(),
        })?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex::encode(h.finalize()))
}

/// A checkpoint read back for resuming.
pub struct Restored {
    /// Denoiser with its parameter ids (autodiff device).
    pub model: Denoiser,
    /// Its EMA.
    pub ema: Denoiser,
    /// Scheduler.
    pub sched: StageScheduler,
    /// Denoiser optimiser state.
    pub optim: ModuleOptimizer,
    /// Scheduler optimiser state.
    pub sched_optim: ModuleOptimizer,
    /// The state file.
    pub state: TrainState,
}

/// Reads `dir`'s checkpoint into freshly built modules and optimisers, checking every file
/// against the hashes in `state.json`.
pub fn restore(
    dir: &Path,
    fresh: (Denoiser, Denoiser, StageScheduler, ModuleOptimizer, ModuleOptimizer),
) -> Result<Restored, TrainError> {
    let spath = dir.join(STATE);
    let text = std::fs::read_to_string(&spath).map_err(|e| {
        run_err(
            dir,
            format!("cannot resume: {} ({e}); run without --resume to start anew", spath.display()),
        )
    })?;
    let state: TrainState =
        serde_json::from_str(&text).map_err(|e| run_err(dir, format!("{STATE}: {e}")))?;
    for (name, want) in &state.files {
        let got = sha256_file(&dir.join(name))?;
        if &got != want {
            return Err(run_err(
                dir,
                format!(
                    "{name} does not match {STATE} (a crash while checkpointing?); the run cannot be resumed exactly"
                ),
            ));
        }
    }
    let (model, ema, sched, optim, sched_optim) = fresh;
    let load_rec = |name: &str| -> Result<ModuleRecord, TrainError> {
        ModuleRecord::load(dir.join(name)).map_err(|e| run_err(dir, format!("{name}: {e}")))
    };
    let model = model
        .try_load_record(load_rec(MODEL_REC)?)
        .map_err(|e| run_err(dir, format!("{MODEL_REC}: {e}")))?;
    let sched = sched
        .try_load_record(load_rec(SCHED_REC)?)
        .map_err(|e| run_err(dir, format!("{SCHED_REC}: {e}")))?;
    let ema = lingo_model::checkpoint::load_weights(ema, &dir.join(files::EMA))?;
    let optim = optim.load(dir.join(OPTIM)).map_err(|e| run_err(dir, format!("{OPTIM}: {e}")))?;
    let sched_optim = sched_optim
        .load(dir.join(SCHED_OPTIM))
        .map_err(|e| run_err(dir, format!("{SCHED_OPTIM}: {e}")))?;
    Ok(Restored { model, ema, sched, optim, sched_optim, state })
}

/// The seed a run started from, from its `state.json` (for a resumed run's fixed draws).
pub fn saved_seed(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join(STATE)).ok()?;
    serde_json::from_str::<TrainState>(&text).ok().map(|s| s.seed)
}

/// Paths of a run's files, for reports.
pub fn listing(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        [files::CONFIG, files::NORMALISATION, files::MODEL, files::EMA, files::SCHEDULER, STATE]
            .iter()
            .map(|n| dir.join(n))
            .filter(|p| p.exists())
            .collect();
    v.sort();
    v
}
