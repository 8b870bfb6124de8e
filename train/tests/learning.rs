//! The model learns: every parameter gets a gradient, and the tiny model overfits one window
//! until its loss is under 1% of the start and a 100-step DDPM sample from the window's
//! conditions comes back within 2 cm per joint.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_model::burn::module::Module;
use lingo_model::burn::optim::{AdamWConfig, GradientsParams};
use lingo_model::burn::tensor::{Device, Tensor, TensorData};
use lingo_model::config::NormKind;
use lingo_model::diffusion::{Sampler, Sampling, diffusion_loss, normal_noise, sample};
use lingo_model::{Conditions, Denoiser, ModelConfig, Normalisation, Schedule};
use lingo_planner::rng::SplitMix64;
use lingo_train::params::gradient_report;

/// A smooth made-up window (W × 28 joints, metres): a body walking forward and swaying.
fn window(cfg: &ModelConfig) -> Vec<f32> {
    let (w, j) = (cfg.motion.window, cfg.motion.joints);
    let mut v = Vec::with_capacity(w * j * 3);
    for t in 0..w {
        let s = t as f32 * 0.1;
        for k in 0..j {
            let kf = k as f32;
            v.push(0.15 * (kf * 0.7).sin() + 0.03 * (s * 6.0 + kf).sin());
            v.push(0.1 + 1.6 * kf / j as f32 + 0.02 * (s * 5.0 + kf).cos());
            v.push(0.9 * s + 0.1 * (kf * 1.3).cos());
        }
    }
    v
}

fn conditions(cfg: &ModelConfig, b: usize, device: &Device) -> Conditions {
    let (g, c) = (cfg.scene.grid, cfg.voxel_channels());
    let vox: Vec<f32> = (0..b * c * g * g).map(|i| ((i * 7919) % 5 == 0) as u8 as f32).collect();
    let text: Vec<f32> = (0..b * 384).map(|i| ((i % 384) as f32 * 0.37).sin() / 13.9).collect();
    let t2 = |v: Vec<f32>, n| Tensor::<2>::from_data(TensorData::new(v, [b, n]), device);
    Conditions {
        voxels: Tensor::from_data(TensorData::new(vox, [b, c, g, g]), device),
        scene_mask: t2(vec![1.0; b], 1),
        text: t2(text, 384),
        frames: vec![3.0; b],
        hand_goal: t2([0.2, 1.0, 0.5].repeat(b), 3),
        hand_mask: t2(vec![1.0; b], 1),
        pelvis_goal: t2([0.1, 0.7].repeat(b), 2),
        pelvis_mask: t2(vec![1.0; b], 1),
    }
}

fn normalised(cfg: &ModelConfig) -> (Vec<f32>, Normalisation) {
    let raw = window(cfg);
    let f = cfg.features();
    let frames: Vec<&[f32]> = raw.chunks(f).collect();
    let norm = Normalisation::fit(NormKind::Minmax, &frames, f, 1);
    let mut x = raw.clone();
    norm.normalise(&mut x);
    (x, norm)
}

#[test]
fn every_parameter_receives_a_nonzero_gradient() {
    let cfg = ModelConfig::preset("tiny").unwrap();
    let device = Device::flex().autodiff();
    device.seed(1);
    let model = Denoiser::new(&cfg, &device);
    let (x, _) = normalised(&cfg);
    let b = 4;
    let x0 = Tensor::<3>::from_data(
        TensorData::new(x.repeat(b), [b, cfg.motion.window, cfg.features()]),
        &device,
    );
    let schedule = Schedule::new(&cfg.diffusion);
    let mut rng = SplitMix64(2);
    let noise = normal_noise(&mut rng, [b, cfg.motion.window, cfg.features()], &device);
    let loss = diffusion_loss(
        &model,
        &cfg,
        &schedule,
        x0,
        noise,
        &[5, 30, 60, 95],
        &conditions(&cfg, b, &device),
    );
    let grads = loss.backward();
    let report = gradient_report(&model, &grads);
    assert!(report.len() > 20, "{} parameters visited", report.len());
    let missing: Vec<&String> = report.iter().filter(|(_, ok)| !ok).map(|(n, _)| n).collect();
    assert!(missing.is_empty(), "parameters without a gradient: {missing:?}");
}

#[test]
fn tiny_model_overfits_one_window_and_samples_it_back() {
    let cfg = ModelConfig::preset("tiny").unwrap();
    let device = Device::flex().autodiff();
    device.seed(3);
    let mut model = Denoiser::new(&cfg, &device);
    let (x, norm) = normalised(&cfg);
    let (b, w, f) = (32, cfg.motion.window, cfg.features());
    let x0 = Tensor::<3>::from_data(TensorData::new(x.repeat(b), [b, w, f]), &device);
    let cond = conditions(&cfg, b, &device);
    let schedule = Schedule::new(&cfg.diffusion);
    let mut optim = AdamWConfig::new().with_weight_decay(0.0).init();
    let mut rng = SplitMix64(4);
    let (mut first, mut recent) = (None, Vec::new());
    let steps = 2000;
    for step in 0..steps {
        let t: Vec<usize> = (0..b).map(|_| rng.below(schedule.steps())).collect();
        let noise = normal_noise(&mut rng, [b, w, f], &device);
        let loss = diffusion_loss(&model, &cfg, &schedule, x0.clone(), noise, &t, &cond);
        let v = loss.clone().into_scalar::<f32>();
        first.get_or_insert(v);
        recent.push(v);
        // cosine from 2e-3 down to 1e-5: the small timesteps need x0 to about 1e-3
        let k = step as f64 / steps as f64;
        let lr = 1e-5 + (2e-3 - 1e-5) * 0.5 * (1.0 + (std::f64::consts::PI * k).cos());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(lr, model, grads);
    }
    let first = first.unwrap();
    let last: f32 = recent[recent.len() - 50..].iter().sum::<f32>() / 50.0;
    assert!(last < 0.01 * first, "loss {first} -> {last} (mean of the last 50 steps)");

    let model = model.valid();
    let plain = Device::flex();
    let cond1 = conditions(&cfg, 1, &plain);
    let h = cfg.motion.history;
    let hist = Tensor::<3>::from_data(TensorData::new(x[..h * f].to_vec(), [1, h, f]), &plain);
    let mut rng = SplitMix64(9);
    let how = Sampling { sampler: Sampler::Ddpm, rng: &mut rng, guide: None };
    let out = sample(&model, &cfg, &schedule, &cond1, hist, how);
    let mut got: Vec<f32> = out.into_data().try_to_vec::<f32>().unwrap();
    norm.denormalise(&mut got);
    let truth = window(&cfg);
    // per joint: each of the 28 joints' mean error over the window's frames
    let j = cfg.motion.joints;
    let (mut per_joint, mut worst_single) = (vec![0f32; j], 0f32);
    for (k, (a, bb)) in got.chunks(3).zip(truth.chunks(3)).enumerate() {
        let d = ((a[0] - bb[0]).powi(2) + (a[1] - bb[1]).powi(2) + (a[2] - bb[2]).powi(2)).sqrt();
        per_joint[k % j] += d / cfg.motion.window as f32;
        worst_single = worst_single.max(d);
    }
    let worst = per_joint.iter().copied().fold(0.0, f32::max);
    assert!(
        worst < 0.02,
        "worst per-joint error of the DDPM sample {worst} m (worst single {worst_single} m)"
    );
    eprintln!(
        "DDPM sample: worst per-joint error {worst:.4} m, worst single joint-frame {worst_single:.4} m"
    );
    let _ = model.num_params();
}
