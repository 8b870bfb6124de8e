//! The run directory: `config.json`, `normalisation.json`, the weights as safetensors (model,
//! EMA, scheduler), written atomically (temp file, fsync, rename, fsync of the directory), and
//! loading them back for synthesis with checks that the files fit the config.

use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::Device;

use crate::config::ModelConfig;
use crate::denoiser::Denoiser;
use crate::error::ModelError;
use crate::norm::Normalisation;
use crate::stage::StageScheduler;

/// File names inside a run directory.
pub mod files {
    /// The full config.
    pub const CONFIG: &str = "config.json";
    /// Feature statistics.
    pub const NORMALISATION: &str = "normalisation.json";
    /// Denoiser weights.
    pub const MODEL: &str = "model.safetensors";
    /// EMA of the denoiser weights (sampling uses these).
    pub const EMA: &str = "ema.safetensors";
    /// Stage scheduler weights.
    pub const SCHEDULER: &str = "scheduler.safetensors";
}

/// Writes `bytes` to `path` atomically: a temp file beside it, fsync, rename, fsync the dir.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let io = |source| ModelError::Io { file: path.display().to_string(), source };
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Ok(d) = std::fs::File::open(dir) {
        d.sync_all().map_err(io)?;
    }
    Ok(())
}

/// A module's parameters as safetensors bytes (names are the module paths). The same
/// parameters give the same bytes: the header is written with its keys sorted.
pub fn weights_bytes<M: Module>(m: &M) -> Result<Vec<u8>, ModelError> {
    let mut store = SafetensorsStore::from_bytes(None).metadata("format", "lingo-model");
    let err = |e: String| ModelError::Checkpoint { file: "safetensors".into(), message: e };
    m.save_into(&mut store).map_err(|e| err(e.to_string()))?;
    let bytes = store.get_bytes().map_err(|e| err(e.to_string()))?;
    sorted_header(bytes).map_err(err)
}

/// Safetensors bytes with the JSON header's keys (tensors and `__metadata__`) in sorted
/// order, padded with spaces to 8 bytes as the format does. burn-store writes the metadata
/// from a `HashMap`, so without this two saves of the same weights differ in their header.
fn sorted_header(bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    let bad = |why: &str| format!("the safetensors header {why}");
    let len_bytes: [u8; 8] = bytes.get(..8).and_then(|b| b.try_into().ok()).ok_or(bad("is cut"))?;
    let len = usize::try_from(u64::from_le_bytes(len_bytes)).map_err(|_| bad("is too long"))?;
    let header = bytes.get(8..8 + len).ok_or(bad("runs past the end"))?;
    let parsed: std::collections::BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| bad(&format!("is not JSON: {e}")))?;
    let sorted = |v: serde_json::Value| match v {
        serde_json::Value::Object(map) => {
            let m: std::collections::BTreeMap<String, serde_json::Value> =
                map.into_iter().collect();
            serde_json::to_value(m).unwrap_or(serde_json::Value::Null)
        }
        other => other,
    };
    let parsed: std::collections::BTreeMap<String, serde_json::Value> =
        parsed.into_iter().map(|(k, v)| (k, sorted(v))).collect();
    let mut out = serde_json::to_vec(&parsed).map_err(|e| bad(&e.to_string()))?;
    out.resize(out.len().div_ceil(8) * 8, b' ');
    let mut file = Vec::with_capacity(8 + out.len() + bytes.len() - 8 - len);
    file.extend_from_slice(&(out.len() as u64).to_le_bytes());
    file.extend_from_slice(&out);
    file.extend_from_slice(&bytes[8 + len..]);
    Ok(file)
}

/// Saves a module's parameters to a safetensors file, atomically.
pub fn save_weights<M: Module>(m: &M, path: &Path) -> Result<(), ModelError> {
    write_atomic(path, &weights_bytes(m)?)
}

/// Loads safetensors parameters into `m`; every parameter must be present with its shape.
pub fn load_weights<M: Module>(mut m: M, path: &Path) -> Result<M, ModelError> {
    let file = path.display().to_string();
    let bytes =
        std::fs::read(path).map_err(|source| ModelError::Io { file: file.clone(), source })?;
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let res = m
        .load_from(&mut store)
        .map_err(|e| ModelError::Checkpoint { file: file.clone(), message: e.to_string() })?;
    if !res.errors.is_empty() || !res.missing.is_empty() || !res.unused.is_empty() {
        let mut parts = Vec::new();
        if let Some(e) = res.errors.first() {
            parts.push(format!("{} mismatched (first: {e:?})", res.errors.len()));
        }
        if let Some((p, _)) = res.missing.first() {
            parts.push(format!("{} missing (first: {p})", res.missing.len()));
        }
        if let Some(p) = res.unused.first() {
            parts.push(format!("{} not in the model (first: {p})", res.unused.len()));
        }
        return Err(ModelError::Checkpoint {
            file,
            message: format!(
                "weights do not fit this config: {}; was it trained with another config?",
                parts.join(", ")
            ),
        });
    }
    Ok(m)
}

/// A trained run, loaded for sampling.
pub struct Run {
    /// Its directory.
    pub dir: PathBuf,
    /// The config it was trained with.
    pub config: ModelConfig,
    /// Feature statistics.
    pub norm: Normalisation,
    /// The EMA denoiser (or the raw weights when no EMA was saved).
    pub denoiser: Denoiser,
    /// The stage scheduler, when trained.
    pub scheduler: Option<StageScheduler>,
}

impl Run {
    /// Loads `dir` onto `device` for inference.
    pub fn load(dir: &Path, device: &Device) -> Result<Run, ModelError> {
        let cpath = dir.join(files::CONFIG);
        if !cpath.is_file() {
            return Err(ModelError::Checkpoint {
                file: dir.display().to_string(),
                message: format!(
                    "no {} here: not a run directory written by lingo train",
                    files::CONFIG
                ),
            });
        }
        let config = ModelConfig::load(&cpath)?;
        let norm = Normalisation::load(&dir.join(files::NORMALISATION))?;
        if norm.a.len() != config.features() {
            return Err(ModelError::Checkpoint {
                file: dir.join(files::NORMALISATION).display().to_string(),
                message: format!("{} features, the config has {}", norm.a.len(), config.features()),
            });
        }
        let ema = dir.join(files::EMA);
        let weights = if ema.is_file() { ema } else { dir.join(files::MODEL) };
        let denoiser = load_weights(Denoiser::new(&config, device), &weights)?;
        let spath = dir.join(files::SCHEDULER);
        let scheduler = if spath.is_file() {
            Some(load_weights(StageScheduler::new(&config, device), &spath)?)
        } else {
            None
        };
        Ok(Run { dir: dir.to_path_buf(), config, norm, denoiser, scheduler })
    }
}
