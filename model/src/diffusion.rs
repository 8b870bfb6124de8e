//! DDPM (Ho et al. 2020) with T steps and linear betas, the Huber loss on the noise of the
//! predicted frames, and sampling by full DDPM or DDIM (eta 0) with the history frames clamped
//! to their noised known values at every step.

use burn::tensor::{Device, Tensor, TensorData};
use lingo_planner::rng::SplitMix64;

use crate::config::{DiffusionConfig, ModelConfig};
use crate::denoiser::{Conditions, Denoiser};

/// The noise schedule: betas and cumulative products of `1 - beta`.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// Beta per step, `t = 0..T`.
    pub betas: Vec<f64>,
    /// `alpha_bar_t = prod_{s <= t} (1 - beta_s)`.
    pub alpha_bar: Vec<f64>,
}

/// How to sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampler {
    /// Every one of the T ancestral steps.
    Ddpm,
    /// Deterministic DDIM with this many steps.
    Ddim(usize),
}

impl Schedule {
    /// Linear betas from `beta_start` to `beta_end` over `steps`.
    pub fn new(cfg: &DiffusionConfig) -> Schedule {
        let n = cfg.steps;
        let betas: Vec<f64> = (0..n)
            .map(|i| cfg.beta_start + (cfg.beta_end - cfg.beta_start) * i as f64 / (n - 1) as f64)
            .collect();
        let mut acc = 1.0;
        let alpha_bar = betas
            .iter()
            .map(|b| {
                acc *= 1.0 - b;
                acc
            })
            .collect();
        Schedule { betas, alpha_bar }
    }

    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// `sqrt(ab_t)·x0 + sqrt(1 - ab_t)·noise`, one `t` per batch row.
    pub fn q_sample(&self, x0: Tensor<3>, noise: Tensor<3>, t: &[usize]) -> Tensor<3> {
        let device = x0.device();
        let a: Vec<f32> = t.iter().map(|&t| self.alpha_bar[t].sqrt() as f32).collect();
        let s: Vec<f32> = t.iter().map(|&t| (1.0 - self.alpha_bar[t]).sqrt() as f32).collect();
        x0 * column(&a, &device) + noise * column(&s, &device)
    }
}

/// `[B, 1, 1]` from B values.
fn column(v: &[f32], device: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len(), 1, 1]), device)
}

/// Standard normal noise of a shape from a seeded generator (host side, so runs repeat).
pub fn normal_noise(rng: &mut SplitMix64, shape: [usize; 3], device: &Device) -> Tensor<3> {
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// Huber loss (delta) of `pred - target`, element-wise mean.
pub fn huber(pred: Tensor<3>, target: Tensor<3>, delta: f32) -> Tensor<1> {
    let r = (pred - target).abs();
    let q = r.clone().clamp_max(delta);
    (q.clone() * q.clone() * 0.5 + (r - q) * delta).mean()
}

/// Replaces the first `h` frames of `x` with those of `known`.
pub fn with_history(x: Tensor<3>, known: Tensor<3>, h: usize) -> Tensor<3> {
    let [b, w, f] = x.dims();
    Tensor::cat(vec![known.slice([0..b, 0..h, 0..f]), x.slice([0..b, h..w, 0..f])], 1)
}

/// The training loss of one batch: noise clean windows `x0` at steps `t` with `noise`,
/// predict it, and take the Huber loss over the frames after the history.
pub fn diffusion_loss(
    model: &Denoiser,
    cfg: &ModelConfig,
    schedule: &Schedule,
    x0: Tensor<3>,
    noise: Tensor<3>,
    t: &[usize],
    cond: &Conditions,
) -> Tensor<1> {
    let h = cfg.motion.history;
    let mut x_t = schedule.q_sample(x0.clone(), noise.clone(), t);
    if cfg.diffusion.clean_history {
        x_t = with_history(x_t, x0, h);
    }
    let tf: Vec<f32> = t.iter().map(|&t| t as f32).collect();
    let eps = model.forward(x_t, &tf, cond);
    let [b, w, f] = eps.dims();
    huber(eps.slice([0..b, h..w, 0..f]), noise.slice([0..b, h..w, 0..f]), cfg.diffusion.huber_delta)
}

/// A hook on the predicted clean frames at a denoising step (for guidance): gets the step
/// `t` and `x0_hat`, returns the corrected `x0_hat`.
pub type Guide<'a> = &'a mut dyn FnMut(usize, Tensor<3>) -> Tensor<3>;

/// How to draw one sample: the sampler, the noise generator and an optional guidance hook.
pub struct Sampling<'a> {
    /// DDPM or DDIM.
    pub sampler: Sampler,
    /// Noise source (seeded, so samples repeat).
    pub rng: &'a mut SplitMix64,
    /// Correction of the predicted clean frames at each step.
    pub guide: Option<Guide<'a>>,
}

/// Samples windows `[B, W, F]` (normalised features) whose first `h` frames are `history`
/// (`[B, h, F]`, normalised), for conditions `cond`.
pub fn sample(
    model: &Denoiser,
    cfg: &ModelConfig,
    schedule: &Schedule,
    cond: &Conditions,
    history: Tensor<3>,
    how: Sampling,
) -> Tensor<3> {
    let Sampling { sampler, rng, mut guide } = how;
    let [b, h, f] = history.dims();
    let w = cfg.motion.window;
    let device = history.device();
    // history padded to a whole window, for q_sample
    let known = Tensor::cat(vec![history.clone(), Tensor::zeros([b, w - h, f], &device)], 1);
    let cond_tokens = model.encode_conditions(cond);
    let clamp = |x: Tensor<3>, t: Option<usize>, rng: &mut SplitMix64| -> Tensor<3> {
        let k = match t {
            Some(t) if !cfg.diffusion.clean_history => {
                schedule.q_sample(known.clone(), normal_noise(rng, [b, w, f], &device), &vec![t; b])
            }
            _ => known.clone(),
        };
        with_history(x, k, h)
    };
    let steps = schedule.steps();
    let ts: Vec<usize> = match sampler {
        Sampler::Ddpm => (0..steps).rev().collect(),
        Sampler::Ddim(n) => {
            let n = n.clamp(1, steps);
            let mut v: Vec<usize> = (0..n).map(|i| i * steps / n).collect();
            v.dedup();
            v.into_iter().rev().collect()
        }
    };
    let mut x = clamp(normal_noise(rng, [b, w, f], &device), Some(ts[0]), rng);
    for (k, &t) in ts.iter().enumerate() {
        let eps = model.forward_with(x.clone(), &vec![t as f32; b], cond_tokens.clone());
        let ab = schedule.alpha_bar[t];
        let mut x0 = (x.clone() - eps.clone() * (1.0 - ab).sqrt()) / ab.sqrt();
        if let Some(g) = guide.as_mut() {
            x0 = g(t, x0);
        }
        let prev = ts.get(k + 1).copied();
        x = match sampler {
            Sampler::Ddpm => ddpm_step(schedule, x, x0, t, rng, [b, w, f], &device),
            Sampler::Ddim(_) => {
                let ab_prev = prev.map_or(1.0, |p| schedule.alpha_bar[p]);
                // eps consistent with the (possibly guided) x0
                let eps = (x - x0.clone() * ab.sqrt()) / (1.0 - ab).sqrt();
                x0 * ab_prev.sqrt() + eps * (1.0 - ab_prev).sqrt()
            }
        };
        x = clamp(x, prev, rng);
    }
    x
}

/// One ancestral step from `x_t` given the predicted `x0`.
fn ddpm_step(
    s: &Schedule,
    x: Tensor<3>,
    x0: Tensor<3>,
    t: usize,
    rng: &mut SplitMix64,
    shape: [usize; 3],
    device: &Device,
) -> Tensor<3> {
    let ab = s.alpha_bar[t];
    let ab_prev = if t == 0 { 1.0 } else { s.alpha_bar[t - 1] };
    let beta = s.betas[t];
    let c0 = beta * ab_prev.sqrt() / (1.0 - ab);
    let ct = (1.0 - ab_prev) * (1.0 - beta).sqrt() / (1.0 - ab);
    let mean = x0 * c0 + x * ct;
    if t == 0 {
        return mean;
    }
    let var = beta * (1.0 - ab_prev) / (1.0 - ab);
    mean + normal_noise(rng, shape, device) * var.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_schedule_matches_the_paper() {
        let cfg = crate::config::ModelConfig::preset("paper").unwrap();
        let s = Schedule::new(&cfg.diffusion);
        assert_eq!(s.steps(), 100);
        assert!((s.betas[0] - 1e-4).abs() < 1e-12 && (s.betas[99] - 0.02).abs() < 1e-12);
        // alpha_bar falls monotonically; at T it is prod(1 - beta) (about 0.364 here)
        assert!(s.alpha_bar.windows(2).all(|w| w[1] < w[0]));
        let direct: f64 = s.betas.iter().map(|b| 1.0 - b).product();
        assert!((s.alpha_bar[99] - direct).abs() < 1e-12);
        assert!((s.alpha_bar[99] - 0.3638).abs() < 1e-3, "{}", s.alpha_bar[99]);
    }
}
