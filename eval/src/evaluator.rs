//! The contrastive text-motion evaluator whose features the distribution metrics compare
//! (FID, diversity, multimodality, R-precision, precision/recall): a small motion encoder
//! over a motion's 28 joints, canonicalised at its first frame and resampled to a fixed
//! number of frames, and a projection of the frozen sentence embedding (MiniLM, as the model
//! conditions on), both to unit vectors of one space, trained with a symmetric InfoNCE loss
//! (`evaluator_train`). Its directory holds `config.json` (sizes and the input
//! normalisation), `training.json` (what it was trained on) and `evaluator.safetensors`.

use std::path::{Path, PathBuf};

use lingo_model::burn;
use lingo_model::burn::module::Module;
use lingo_model::burn::nn::conv::{Conv1d, Conv1dConfig};
use lingo_model::burn::nn::{Linear, LinearConfig, PaddingConfig1d};
use lingo_model::burn::tensor::{Device, Tensor, TensorData, activation};
use lingo_model::canonical::Canonical;
use lingo_model::checkpoint::{load_weights, save_weights, write_atomic};
use lingo_model::config::TextEncoderKind;
use lingo_model::text::TEXT_DIM;
use lingo_synth::Frame;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// Joints per frame of the evaluator's input (the store's and the model's 28).
pub const JOINTS: usize = 28;
/// Values per input frame.
pub const FRAME_FEATURES: usize = JOINTS * 3;

/// File names of an evaluator directory.
pub mod files {
    /// Sizes and input normalisation.
    pub const CONFIG: &str = "config.json";
    /// What it was trained on.
    pub const TRAINING: &str = "training.json";
    /// The weights.
    pub const WEIGHTS: &str = "evaluator.safetensors";
    /// Loss per step, JSON lines.
    pub const METRICS: &str = "metrics.jsonl";
}

/// The evaluator's sizes, its text encoder and its input normalisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluatorConfig {
    /// Joints per frame (28).
    pub joints: usize,
    /// Frames a motion is resampled to.
    pub frames: usize,
    /// Width of the motion encoder.
    pub hidden: usize,
    /// Size of the shared feature space.
    pub dim: usize,
    /// Temporal kernel of the convolutions (odd).
    pub kernel: usize,
    /// InfoNCE temperature.
    pub temperature: f32,
    /// The frozen sentence encoder of the texts.
    pub text_encoder: TextEncoderKind,
    /// Per input value mean (`frames × joints × 3`, fitted on the training clips).
    pub mean: Vec<f32>,
    /// Per input value standard deviation (floored).
    pub std: Vec<f32>,
}

impl EvaluatorConfig {
    /// The default sizes, with an identity normalisation until one is fitted.
    pub fn new(text_encoder: TextEncoderKind) -> EvaluatorConfig {
        let frames = 32;
        EvaluatorConfig {
            joints: JOINTS,
            frames,
            hidden: 128,
            dim: 128,
            kernel: 5,
            temperature: 0.1,
            text_encoder,
            mean: vec![0.0; frames * FRAME_FEATURES],
            std: vec![1.0; frames * FRAME_FEATURES],
        }
    }

    /// Checks the sizes fit together and the layout is the store's.
    pub fn validate(&self, file: &str) -> Result<(), EvalError> {
        let bad = |reason: String| Err(EvalError::Checkpoint { file: file.into(), reason });
        if self.joints != JOINTS {
            return bad(format!(
                "the evaluator has {} joints a frame; the store and the model use the {JOINTS}-joint layout",
                self.joints
            ));
        }
        let n = self.frames * FRAME_FEATURES;
        if self.frames < 2 || self.mean.len() != n || self.std.len() != n {
            return bad(format!(
                "{} frames with {} means and {} deviations; expected {n} of each",
                self.frames,
                self.mean.len(),
                self.std.len()
            ));
        }
        if self.hidden == 0
            || self.dim == 0
            || self.kernel.is_multiple_of(2)
            || self.temperature <= 0.0
        {
            return bad("hidden and dim must be positive, kernel odd, temperature above 0".into());
        }
        Ok(())
    }
}

/// What an evaluator was trained on, for reports and for the interaction protocol's check
/// that none of its held-out clips was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Training {
    /// The store.
    pub store: PathBuf,
    /// The model config (or run) whose split was honoured.
    pub split_config: String,
    /// Clips trained on.
    pub clips: Vec<String>,
    /// Clips held out by that split.
    pub held_out: Vec<String>,
    /// Steps, batch size and seed.
    pub steps: usize,
    /// See `steps`.
    pub batch: usize,
    /// See `steps`.
    pub seed: u64,
    /// Mean loss of the first and the last tenth of the steps.
    pub loss_first: f32,
    /// See `loss_first`.
    pub loss_last: f32,
    /// Notes (text encoder fallback, ...).
    pub notes: Vec<String>,
}

/// The motion encoder: a per-frame linear layer, two residual temporal convolutions, mean
/// and max pooling over time, and a linear head.
#[derive(Module, Debug)]
pub struct MotionEncoder {
    /// Frame values to the hidden width.
    pub input: Linear,
    /// First temporal convolution.
    pub conv1: Conv1d,
    /// Second temporal convolution.
    pub conv2: Conv1d,
    /// Pooled (mean and max) to the feature space.
    pub head: Linear,
}

/// The projection of the frozen sentence embedding.
#[derive(Module, Debug)]
pub struct TextHead {
    /// Embedding to the hidden width.
    pub hidden: Linear,
    /// Hidden to the feature space.
    pub out: Linear,
}

/// Both towers.
#[derive(Module, Debug)]
pub struct Evaluator {
    /// Motions to features.
    pub motion: MotionEncoder,
    /// Texts to features.
    pub text: TextHead,
}

/// Rows scaled to unit length.
fn unit(x: Tensor<2>) -> Tensor<2> {
    let n = x.clone().powf_scalar(2.0).sum_dim(1).sqrt() + 1e-6;
    x / n
}

impl Evaluator {
    /// A randomly initialised evaluator of the config's sizes.
    pub fn new(cfg: &EvaluatorConfig, device: &Device) -> Evaluator {
        let (h, d) = (cfg.hidden, cfg.dim);
        let conv =
            || Conv1dConfig::new(h, h, cfg.kernel).with_padding(PaddingConfig1d::Same).init(device);
        Evaluator {
            motion: MotionEncoder {
                input: LinearConfig::new(FRAME_FEATURES, h).init(device),
                conv1: conv(),
                conv2: conv(),
                head: LinearConfig::new(2 * h, d).init(device),
            },
            text: TextHead {
                hidden: LinearConfig::new(TEXT_DIM, h).init(device),
                out: LinearConfig::new(h, d).init(device),
            },
        }
    }

    /// Unit motion features `[B, dim]` of normalised inputs `[B, frames, joints·3]`.
    pub fn encode_motion(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, _, _] = x.dims();
        let m = &self.motion;
        let h = activation::gelu(m.input.forward(x)).swap_dims(1, 2);
        let h = activation::gelu(m.conv1.forward(h.clone())) + h;
        let h = activation::gelu(m.conv2.forward(h.clone())) + h;
        let [_, c, _] = h.dims();
        let pooled = Tensor::cat(
            vec![h.clone().mean_dim(2).reshape([b, c]), h.max_dim(2).reshape([b, c])],
            1,
        );
        unit(m.head.forward(pooled))
    }

    /// Unit text features `[B, dim]` of sentence embeddings `[B, 384]`.
    pub fn encode_text(&self, e: Tensor<2>) -> Tensor<2> {
        let h = activation::gelu(self.text.hidden.forward(e));
        unit(self.text.out.forward(h))
    }
}

/// The symmetric InfoNCE loss of paired unit features (row i of each belongs together): the
/// mean of the cross-entropies of each motion over the texts and of each text over the
/// motions, on cosine similarities divided by `temperature`.
pub fn info_nce(motion: Tensor<2>, text: Tensor<2>, temperature: f32) -> Tensor<1> {
    let [b, _] = motion.dims();
    let device = motion.device();
    let logits = motion.matmul(text.transpose()) / temperature;
    let eye: Vec<f32> = (0..b * b).map(|k| f32::from(u8::from(k / b == k % b))).collect();
    let eye = Tensor::<2>::from_data(TensorData::new(eye, [b, b]), &device);
    let rows = activation::log_softmax(logits.clone(), 1) * eye.clone();
    let cols = activation::log_softmax(logits, 0) * eye;
    (rows.sum() + cols.sum()).neg() / (2 * b) as f32
}

/// A motion (28 joints per 10 fps frame, world frame) as the evaluator reads it, before
/// normalisation: each frame in the canonical frame of the first (pelvis at x = z = 0,
/// facing +Z), resampled linearly to `frames` frames spread evenly over the motion.
pub fn motion_input(motion: &[Frame], frames: usize, what: &str) -> Result<Vec<f32>, EvalError> {
    let n = motion.len();
    if n == 0 {
        return Err(EvalError::Empty { what: what.into() });
    }
    if let Some(bad) = motion.iter().position(|f| f.iter().flatten().any(|v| !v.is_finite())) {
        return Err(EvalError::Frame {
            what: what.into(),
            frame: bad,
            reason: "a joint is not finite".into(),
        });
    }
    let canon = Canonical::of_frame(&motion[0]);
    let mut out = Vec::with_capacity(frames * FRAME_FEATURES);
    for k in 0..frames {
        let t = if frames > 1 { k as f32 * (n - 1) as f32 / (frames - 1) as f32 } else { 0.0 };
        let i = (t.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let a = t - i as f32;
        for (p, q) in motion[i].iter().zip(&motion[j]) {
            let v = [0, 1, 2].map(|c| p[c] * (1.0 - a) + q[c] * a);
            out.extend(canon.to_local(v));
        }
    }
    Ok(out)
}

/// A trained evaluator with its config, ready to turn motions and texts into features.
pub struct EvaluatorRun {
    /// Its directory.
    pub dir: PathBuf,
    /// Sizes and normalisation.
    pub config: EvaluatorConfig,
    /// What it was trained on.
    pub training: Training,
    /// The weights (inference device).
    pub model: Evaluator,
    /// Where its tensors live.
    pub device: Device,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, EvalError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::Checkpoint {
        file: file.clone(),
        reason: format!("{e}: not an evaluator directory written by lingo train-evaluator"),
    })?;
    serde_json::from_str(&text).map_err(|e| EvalError::Checkpoint { file, reason: e.to_string() })
}

impl EvaluatorRun {
    /// Loads `dir` onto `device`, checking the config and that the weights fit it.
    pub fn load(dir: &Path, device: &Device) -> Result<EvaluatorRun, EvalError> {
        let cpath = dir.join(files::CONFIG);
        let config: EvaluatorConfig = read_json(&cpath)?;
        config.validate(&cpath.display().to_string())?;
        let training: Training = read_json(&dir.join(files::TRAINING))?;
        let model = load_weights(Evaluator::new(&config, device), &dir.join(files::WEIGHTS))
            .map_err(|e| EvalError::Checkpoint {
                file: dir.join(files::WEIGHTS).display().to_string(),
                reason: e.to_string(),
            })?;
        Ok(EvaluatorRun { dir: dir.to_path_buf(), config, training, model, device: device.clone() })
    }

    /// Writes the config, the training record and the weights into `dir` (atomically each).
    pub fn save(&self, dir: &Path) -> Result<(), EvalError> {
        let err = |e: lingo_model::ModelError| EvalError::Checkpoint {
            file: dir.display().to_string(),
            reason: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(|e| EvalError::Checkpoint {
            file: dir.display().to_string(),
            reason: e.to_string(),
        })?;
        write_atomic(&dir.join(files::CONFIG), pretty(&self.config).as_bytes()).map_err(err)?;
        write_atomic(&dir.join(files::TRAINING), pretty(&self.training).as_bytes()).map_err(err)?;
        save_weights(&self.model, &dir.join(files::WEIGHTS)).map_err(err)
    }

    /// Normalised inputs `[B, frames, joints·3]` of `motions`.
    fn inputs(&self, motions: &[&[Frame]]) -> Result<Tensor<3>, EvalError> {
        let f = self.config.frames;
        let mut v = Vec::with_capacity(motions.len() * f * FRAME_FEATURES);
        for (k, m) in motions.iter().enumerate() {
            let x = motion_input(m, f, &format!("motion {k}"))?;
            v.extend(normalise(&x, &self.config));
        }
        Ok(Tensor::from_data(TensorData::new(v, [motions.len(), f, FRAME_FEATURES]), &self.device))
    }

    /// Unit motion features of `motions` (28 joints per 10 fps frame, world frame).
    pub fn motion_features(&self, motions: &[&[Frame]]) -> Result<Vec<Vec<f64>>, EvalError> {
        let mut out = Vec::with_capacity(motions.len());
        for chunk in motions.chunks(64) {
            let y = self.model.encode_motion(self.inputs(chunk)?);
            out.extend(rows(y, self.config.dim));
        }
        Ok(out)
    }

    /// Unit text features of sentence embeddings (384 values each, from the config's
    /// encoder).
    pub fn text_features(&self, embeddings: &[Vec<f32>]) -> Vec<Vec<f64>> {
        let mut out = Vec::with_capacity(embeddings.len());
        for chunk in embeddings.chunks(64) {
            let flat: Vec<f32> = chunk.iter().flatten().copied().collect();
            let e = Tensor::<2>::from_data(
                TensorData::new(flat, [chunk.len(), TEXT_DIM]),
                &self.device,
            );
            out.extend(rows(self.model.encode_text(e), self.config.dim));
        }
        out
    }
}

/// `x` scaled by the config's mean and deviation.
pub fn normalise(x: &[f32], cfg: &EvaluatorConfig) -> Vec<f32> {
    x.iter().zip(&cfg.mean).zip(&cfg.std).map(|((v, m), s)| (v - m) / s).collect()
}

/// Rows of a `[B, dim]` tensor as f64 vectors.
fn rows(t: Tensor<2>, dim: usize) -> Vec<Vec<f64>> {
    let v: Vec<f32> = t.into_data().try_to_vec::<f32>().unwrap_or_default();
    v.chunks(dim).map(|r| r.iter().map(|&x| f64::from(x)).collect()).collect()
}

/// Pretty JSON of a record (these records always serialise).
fn pretty<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default()
}
