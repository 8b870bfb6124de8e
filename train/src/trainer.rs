//! The training loop: AdamW with warm-up and cosine decay, per-tensor gradient clipping, an
//! EMA of the weights, the stage scheduler trained on the same batches, validation loss,
//! metrics as JSON lines, checkpoints every N steps and on Ctrl-C, and exact `--resume`.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use lingo_model::burn::grad_clipping::GradientClippingConfig;
use lingo_model::burn::module::Module;
use lingo_model::burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use lingo_model::burn::tensor::Device;
use lingo_model::diffusion::{diffusion_loss, normal_noise};
use lingo_model::stage::bce_with_logits;
use lingo_model::{Denoiser, DeviceKind, ModelConfig, StageScheduler};
use lingo_planner::rng::SplitMix64;
use serde::Serialize;

use crate::checkpoint::{self, Snapshot};
use crate::error::TrainError;
use crate::prepare::{Prepared, prepare};
use crate::report;

/// What `lingo train` was asked.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Store root.
    pub store: PathBuf,
    /// The config (ignored on resume, where the run's own is used; a different one is refused).
    pub config: ModelConfig,
    /// Whether `config` was given explicitly (then it must match the run's on resume).
    pub config_given: bool,
    /// Run directory.
    pub out: PathBuf,
    /// Train until this many steps in all (default: the config's `train.steps`).
    pub steps: Option<usize>,
    /// Batch size (default: the config's).
    pub batch: Option<usize>,
    /// Seed of initialisation, batches and noise.
    pub seed: u64,
    /// CPU or GPU.
    pub device: DeviceKind,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Threads for the voxel cache.
    pub threads: usize,
    /// Set to stop after the current step with a checkpoint (Ctrl-C).
    pub stop: Arc<AtomicBool>,
    /// When MiniLM is not installed, use the hashed text encoder (with a note) instead of failing.
    pub text_fallback: bool,
    /// Train only on takes from these sources (`capture`, `amass`, ...); all when empty.
    pub sources: Vec<lingo_postprocess::store::TakeSource>,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    /// The run directory.
    pub run: PathBuf,
    /// Steps done in all.
    pub steps: usize,
    /// Steps done by this invocation.
    pub new_steps: usize,
    /// Training loss of the last step.
    pub last_loss: f32,
    /// Validation loss before this invocation's first step, and after its last.
    pub val_before: Option<f32>,
    /// See `val_before`.
    pub val_after: Option<f32>,
    /// Training and validation windows.
    pub train_windows: usize,
    /// See `train_windows`.
    pub val_windows: usize,
    /// Clips shorter than one window.
    pub short_clips: usize,
    /// Stopped early by Ctrl-C.
    pub interrupted: bool,
    /// Steps per second of this invocation.
    pub steps_per_s: f64,
    /// Notes for the user (text encoder fallback, split by clip, ...).
    pub notes: Vec<String>,
}

/// Modules and optimisers being trained.
struct State {
    model: Denoiser,
    ema: Denoiser,
    sched: StageScheduler,
    optim: ModuleOptimizer,
    sched_optim: ModuleOptimizer,
    rng: SplitMix64,
    step: usize,
}

fn optimisers(cfg: &ModelConfig) -> (ModuleOptimizer, ModuleOptimizer) {
    let clip = Some(GradientClippingConfig::Norm(cfg.train.grad_clip));
    let main = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(cfg.train.weight_decay)
        .with_grad_clipping(clip.clone())
        .init();
    let sched = AdamWConfig::new().with_weight_decay(0.0).with_grad_clipping(clip).init();
    (main, sched)
}

fn fresh_state(cfg: &ModelConfig, ad: &Device, seed: u64) -> State {
    ad.seed(seed);
    let model = Denoiser::new(cfg, ad);
    let ema = model.valid();
    let sched = StageScheduler::new(cfg, ad);
    let (optim, sched_optim) = optimisers(cfg);
    State {
        model,
        ema,
        sched,
        optim,
        sched_optim,
        rng: SplitMix64(seed ^ 0x6c69_6e67_6f5f_7472),
        step: 0,
    }
}

fn restored_state(p: &Prepared, ad: &Device) -> Result<State, TrainError> {
    let fresh = fresh_state(&p.cfg, ad, 0);
    let r = checkpoint::restore(
        &p.out,
        (fresh.model, fresh.ema, fresh.sched, fresh.optim, fresh.sched_optim),
    )?;
    Ok(State {
        model: r.model,
        ema: r.ema,
        sched: r.sched,
        optim: r.optim,
        sched_optim: r.sched_optim,
        rng: SplitMix64(r.state.rng),
        step: r.state.step,
    })
}

/// Learning rate at `step`: linear warm-up, then cosine down to a tenth over `train.steps`.
pub fn learning_rate(cfg: &ModelConfig, step: usize) -> f64 {
    let t = &cfg.train;
    if step < t.warmup_steps {
        return t.lr * (step + 1) as f64 / t.warmup_steps as f64;
    }
    let span = t.steps.saturating_sub(t.warmup_steps).max(1);
    let k = ((step - t.warmup_steps) as f64 / span as f64).min(1.0);
    t.lr * (0.1 + 0.9 * 0.5 * (1.0 + (std::f64::consts::PI * k).cos()))
}

/// One optimisation step of the denoiser and (during its steps) the scheduler.
fn train_step(st: &mut State, p: &Prepared, ad: &Device, batch: usize) -> (f32, Option<f32>) {
    let cfg = &p.cfg;
    let idx: Vec<usize> =
        (0..batch).map(|_| p.train_idx[st.rng.below(p.train_idx.len())]).collect();
    let b = p.data.batch(&idx, cfg, ad, Some(&mut st.rng));
    let t: Vec<usize> = (0..batch).map(|_| st.rng.below(p.schedule.steps())).collect();
    let noise = normal_noise(&mut st.rng, [batch, cfg.motion.window, cfg.features()], ad);
    let loss = diffusion_loss(&st.model, cfg, &p.schedule, b.x0.clone(), noise, &t, &b.cond);
    let value = loss.clone().into_scalar::<f32>();
    let grads = GradientsParams::from_grads(loss.backward(), &st.model);
    let lr = learning_rate(cfg, st.step);
    st.model = st.optim.step(lr, st.model.clone(), grads);
    st.ema = crate::params::ema_update(st.ema.clone(), &st.model, cfg.train.ema_decay);
    let sched_loss = (st.step < cfg.train.scheduler_steps).then(|| {
        let logits = st.sched.logits(b.x0, &b.cond);
        let l = bce_with_logits(logits, b.ends, p.pos_weight);
        let v = l.clone().into_scalar::<f32>();
        let g = GradientsParams::from_grads(l.backward(), &st.sched);
        st.sched = st.sched_optim.step(cfg.train.scheduler_lr, st.sched.clone(), g);
        v
    });
    st.step += 1;
    (value, sched_loss)
}

/// Mean diffusion loss of the model on the fixed validation draws.
fn validation_loss(model: &Denoiser, p: &Prepared, device: &Device, batch: usize) -> Option<f32> {
    if p.val_draws.is_empty() {
        return None;
    }
    let model = model.valid();
    let (mut sum, mut n) = (0.0f64, 0usize);
    for chunk in p.val_draws.chunks(batch.max(1)) {
        let idx: Vec<usize> = chunk.iter().map(|d| d.0).collect();
        let t: Vec<usize> = chunk.iter().map(|d| d.1).collect();
        let b = p.data.batch(&idx, &p.cfg, device, None);
        let mut rng = SplitMix64(chunk[0].2);
        let noise =
            normal_noise(&mut rng, [idx.len(), p.cfg.motion.window, p.cfg.features()], device);
        let l = diffusion_loss(&model, &p.cfg, &p.schedule, b.x0, noise, &t, &b.cond);
        sum += l.into_scalar::<f32>() as f64 * idx.len() as f64;
        n += idx.len();
    }
    Some((sum / n as f64) as f32)
}

fn snapshot<'a>(st: &'a State, seed: u64) -> Snapshot<'a> {
    Snapshot {
        model: &st.model,
        ema: &st.ema,
        sched: &st.sched,
        optim: &st.optim,
        sched_optim: &st.sched_optim,
        step: st.step,
        rng: st.rng.0,
        seed,
    }
}

/// Trains (or resumes) a run; see [`TrainOptions`].
pub fn train(opts: &TrainOptions) -> Result<TrainSummary, TrainError> {
    let device = lingo_model::device(opts.device)
        .map_err(|m| TrainError::Run { dir: opts.out.display().to_string(), message: m })?;
    let ad = device.clone().autodiff();
    let p = prepare(opts, &device)?;
    let mut st =
        if opts.resume { restored_state(&p, &ad)? } else { fresh_state(&p.cfg, &ad, opts.seed) };
    let target = opts.steps.unwrap_or(p.cfg.train.steps);
    let batch = opts.batch.unwrap_or(p.cfg.train.batch).max(1);
    let mut metrics = report::Metrics::open(&p.out, opts.resume)?;
    let val_before = validation_loss(&st.model, &p, &device, batch);
    if !opts.resume {
        metrics.val(0, val_before)?;
    }
    let bar = report::progress(opts.progress, st.step, target);
    let (start_step, started) = (st.step, Instant::now());
    let (mut last_loss, mut interrupted) = (f32::NAN, false);
    while st.step < target {
        let (loss, sched_loss) = train_step(&mut st, &p, &ad, batch);
        last_loss = loss;
        let rate = (st.step - start_step) as f64 / started.elapsed().as_secs_f64().max(1e-9);
        metrics.step(st.step, loss, sched_loss, learning_rate(&p.cfg, st.step - 1), rate, batch)?;
        bar.set_position(st.step as u64);
        bar.set_message(format!("loss {loss:.4}  {rate:.2} steps/s"));
        if st.step % p.cfg.train.val_every.max(1) == 0 && st.step < target {
            metrics.val(st.step, validation_loss(&st.model, &p, &device, batch))?;
        }
        let stop = opts.stop.load(Ordering::SeqCst);
        if stop || (st.step % p.cfg.train.checkpoint_every.max(1) == 0 && st.step < target) {
            checkpoint::save(&p.out, &snapshot(&st, opts.seed))?;
        }
        if stop {
            interrupted = true;
            break;
        }
    }
    bar.finish_and_clear();
    let val_after = validation_loss(&st.model, &p, &device, batch);
    if st.step > start_step {
        metrics.val(st.step, val_after)?;
    }
    checkpoint::save(&p.out, &snapshot(&st, opts.seed))?;
    let plot = report::loss_plot(&p.out);
    let mut notes = p.notes.clone();
    if let Err(e) = plot {
        notes.push(format!("loss plot not written: {e}"));
    }
    let _ = std::io::stderr().flush();
    Ok(TrainSummary {
        run: p.out.clone(),
        steps: st.step,
        new_steps: st.step - start_step,
        last_loss,
        val_before,
        val_after,
        train_windows: p.train_idx.len(),
        val_windows: p.val_idx.len(),
        short_clips: p.short_clips,
        interrupted,
        steps_per_s: (st.step - start_step) as f64 / started.elapsed().as_secs_f64().max(1e-9),
        notes,
    })
}
