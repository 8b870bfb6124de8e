//! Training of the text-motion evaluator: batches of clips with distinct texts (a variant
//! drawn per clip, each clip cropped by up to a tenth at either end), the symmetric InfoNCE
//! loss, AdamW with a short warm-up, and the loss of each step for the caller's progress bar.

use lingo_model::burn::module::Module;
use lingo_model::burn::optim::{AdamWConfig, GradientsParams};
use lingo_model::burn::tensor::{Device, Tensor, TensorData};
use lingo_model::config::TextEncoderKind;
use lingo_model::text::TEXT_DIM;
use lingo_planner::rng::SplitMix64;
use lingo_synth::Frame;

use crate::error::EvalError;
use crate::evaluator::{
    Evaluator, EvaluatorConfig, FRAME_FEATURES, info_nce, motion_input, normalise,
};

/// One clip to learn from: its motion and the ids of its texts.
#[derive(Debug, Clone)]
pub struct EvalClip {
    /// Clip id, for messages.
    pub id: String,
    /// 28 joints per 10 fps frame, world frame.
    pub motion: Vec<Frame>,
    /// Indices into the set's text embeddings: the clip's text and its variants.
    pub texts: Vec<usize>,
}

/// How long and how to train.
#[derive(Debug, Clone)]
pub struct EvaluatorOptions {
    /// Optimisation steps.
    pub steps: usize,
    /// Clips per batch (fewer when the set has fewer distinct texts).
    pub batch: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Seed of initialisation, batches and crops.
    pub seed: u64,
}

impl Default for EvaluatorOptions {
    fn default() -> Self {
        EvaluatorOptions { steps: 400, batch: 32, lr: 1e-3, seed: 0 }
    }
}

/// A trained evaluator and its loss per step.
pub struct Trained {
    /// Sizes and the fitted normalisation.
    pub config: EvaluatorConfig,
    /// The weights (inference device).
    pub model: Evaluator,
    /// Loss of each step.
    pub losses: Vec<f32>,
}

/// Fits the per-value mean and deviation of the clips' uncropped inputs.
fn fit_normalisation(clips: &[EvalClip], cfg: &mut EvaluatorConfig) -> Result<(), EvalError> {
    let n = cfg.frames * FRAME_FEATURES;
    let (mut sum, mut sq) = (vec![0f64; n], vec![0f64; n]);
    for c in clips {
        let x = motion_input(&c.motion, cfg.frames, &format!("clip {}", c.id))?;
        for (k, v) in x.iter().enumerate() {
            sum[k] += f64::from(*v);
            sq[k] += f64::from(*v).powi(2);
        }
    }
    let m = clips.len() as f64;
    cfg.mean = sum.iter().map(|s| (s / m) as f32).collect();
    cfg.std = sum
        .iter()
        .zip(&sq)
        .map(|(s, q)| ((q / m - (s / m).powi(2)).max(0.0).sqrt().max(0.05)) as f32)
        .collect();
    Ok(())
}

/// Clip indices with pairwise distinct drawn texts, at most `batch`: (clip, text id).
fn draw_batch(clips: &[EvalClip], batch: usize, rng: &mut SplitMix64) -> Vec<(usize, usize)> {
    let mut order: Vec<usize> = (0..clips.len()).collect();
    for k in (1..order.len()).rev() {
        order.swap(k, rng.below(k + 1));
    }
    let mut out: Vec<(usize, usize)> = Vec::with_capacity(batch);
    for i in order {
        let texts = &clips[i].texts;
        let t = texts[rng.below(texts.len())];
        if !out.iter().any(|&(_, u)| u == t) {
            out.push((i, t));
        }
        if out.len() == batch {
            break;
        }
    }
    out
}

/// A random crop of up to a tenth of the motion at either end (at least two frames kept).
fn crop<'a>(m: &'a [Frame], rng: &mut SplitMix64) -> &'a [Frame] {
    let cut = m.len() / 10;
    if cut == 0 || m.len() < 4 {
        return m;
    }
    let (a, b) = (rng.below(cut + 1), rng.below(cut + 1));
    &m[a..m.len() - b]
}

/// The batch's normalised inputs and text embeddings as tensors.
fn batch_tensors(
    clips: &[EvalClip],
    text_vecs: &[Vec<f32>],
    picked: &[(usize, usize)],
    cfg: &EvaluatorConfig,
    device: &Device,
    rng: &mut SplitMix64,
) -> Result<(Tensor<3>, Tensor<2>), EvalError> {
    let b = picked.len();
    let (mut x, mut e) = (Vec::new(), Vec::new());
    for &(i, t) in picked {
        let c = &clips[i];
        let input = motion_input(crop(&c.motion, rng), cfg.frames, &format!("clip {}", c.id))?;
        x.extend(normalise(&input, cfg));
        e.extend_from_slice(&text_vecs[t]);
    }
    Ok((
        Tensor::from_data(TensorData::new(x, [b, cfg.frames, FRAME_FEATURES]), device),
        Tensor::from_data(TensorData::new(e, [b, TEXT_DIM]), device),
    ))
}

/// Checks the set can be learnt from: clips with texts, embeddings of the right size, and at
/// least two distinct texts (InfoNCE needs a negative).
fn check_set(clips: &[EvalClip], text_vecs: &[Vec<f32>]) -> Result<(), EvalError> {
    if let Some(c) = clips.iter().find(|c| c.texts.iter().any(|&t| t >= text_vecs.len())) {
        return Err(EvalError::Protocol(format!("clip {}: a text id has no embedding", c.id)));
    }
    if text_vecs.iter().any(|v| v.len() != TEXT_DIM) {
        return Err(EvalError::Protocol(format!("text embeddings must have {TEXT_DIM} values")));
    }
    let mut used: Vec<usize> = clips.iter().flat_map(|c| c.texts.iter().copied()).collect();
    used.sort_unstable();
    used.dedup();
    if clips.iter().any(|c| c.texts.is_empty()) || used.len() < 2 {
        return Err(EvalError::Protocol(format!(
            "the evaluator needs clips that each have a text, with at least two distinct texts; got {} clips and {} texts",
            clips.len(),
            used.len()
        )));
    }
    Ok(())
}

/// Trains an evaluator on `clips` whose texts were embedded by `encoder` into `text_vecs`.
/// `on_step` sees each step's number and loss (for a progress bar or a metrics file).
pub fn train_evaluator(
    clips: &[EvalClip],
    text_vecs: &[Vec<f32>],
    encoder: TextEncoderKind,
    opts: &EvaluatorOptions,
    mut on_step: impl FnMut(usize, f32),
) -> Result<Trained, EvalError> {
    check_set(clips, text_vecs)?;
    let mut cfg = EvaluatorConfig::new(encoder);
    fit_normalisation(clips, &mut cfg)?;
    let device = Device::flex().autodiff();
    device.seed(opts.seed);
    let mut model = Evaluator::new(&cfg, &device);
    let mut optim = AdamWConfig::new().with_weight_decay(1e-4).init();
    let mut rng = SplitMix64(opts.seed ^ 0x6576_616c);
    let warmup = (opts.steps / 10).max(1);
    let mut losses = Vec::with_capacity(opts.steps);
    for step in 0..opts.steps {
        let picked = draw_batch(clips, opts.batch.max(2), &mut rng);
        let (x, e) = batch_tensors(clips, text_vecs, &picked, &cfg, &device, &mut rng)?;
        let loss = info_nce(model.encode_motion(x), model.encode_text(e), cfg.temperature);
        let value = loss.clone().into_scalar::<f32>();
        if !value.is_finite() {
            return Err(EvalError::Protocol(format!(
                "the evaluator's loss is not finite at step {step}"
            )));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let lr = opts.lr * ((step + 1) as f64 / warmup as f64).min(1.0);
        model = optim.step(lr, model, grads);
        losses.push(value);
        on_step(step + 1, value);
    }
    Ok(Trained { config: cfg, model: model.valid(), losses })
}

/// The mean of the first and of the last tenth of `losses` (at least one value each; NaN
/// for no losses).
pub fn loss_ends(losses: &[f32]) -> (f32, f32) {
    let k = (losses.len() / 10).clamp(1, losses.len().max(1)).min(losses.len());
    let mean = |s: &[f32]| s.iter().sum::<f32>() / s.len() as f32;
    (mean(&losses[..k]), mean(&losses[losses.len() - k..]))
}
