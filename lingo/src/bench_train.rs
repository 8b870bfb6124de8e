//! `lingo bench train`: training steps per second of burn on the CPU for `tiny` and `paper`
//! at batch 32, and the same step in PyTorch (scripts/bench_torch.py, same architecture,
//! batch and threads) in the same run, as a ratio.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result};
use lingo_model::burn::grad_clipping::GradientClippingConfig;
use lingo_model::burn::module::Module;
use lingo_model::burn::optim::{AdamWConfig, GradientsParams};
use lingo_model::burn::tensor::{Device, Distribution, Tensor, TensorData};
use lingo_model::diffusion::{diffusion_loss, normal_noise};
use lingo_model::{Conditions, Denoiser, ModelConfig, Schedule};
use lingo_planner::rng::SplitMix64;

use crate::machine::Machine;

/// A random batch of the config's shapes on `device`.
fn random_batch(cfg: &ModelConfig, b: usize, device: &Device) -> (Tensor<3>, Conditions) {
    let (w, f, g, c) = (cfg.motion.window, cfg.features(), cfg.scene.grid, cfg.voxel_channels());
    let x0 = Tensor::random([b, w, f], Distribution::Uniform(-1.0, 1.0), device);
    let voxels = Tensor::random([b, c, g, g], Distribution::Bernoulli(0.3), device);
    let ones = |n| Tensor::<2>::ones([b, n], device);
    let text = Tensor::random([b, 384], Distribution::Normal(0.0, 0.05), device);
    let cond = Conditions {
        voxels,
        scene_mask: ones(1),
        text,
        frames: (0..b).map(|i| (i % 60) as f32).collect(),
        hand_goal: Tensor::from_data(TensorData::new(vec![0.3f32; b * 3], [b, 3]), device),
        hand_mask: ones(1),
        pelvis_goal: Tensor::from_data(TensorData::new(vec![0.4f32; b * 2], [b, 2]), device),
        pelvis_mask: ones(1),
    };
    (x0, cond)
}

/// Seconds per training step of the denoiser: forward, loss, backward, clip, AdamW.
fn burn_seconds_per_step(cfg: &ModelConfig, batch: usize, steps: usize) -> (f64, usize) {
    let device = Device::flex().autodiff();
    device.seed(0);
    let mut model = Denoiser::new(cfg, &device);
    let params = model.num_params();
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(cfg.train.weight_decay)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.train.grad_clip)))
        .init();
    let schedule = Schedule::new(&cfg.diffusion);
    let (x0, cond) = random_batch(cfg, batch, &device);
    let mut rng = SplitMix64(1);
    let mut step = || {
        let t: Vec<usize> = (0..batch).map(|_| rng.below(schedule.steps())).collect();
        let noise = normal_noise(&mut rng, [batch, cfg.motion.window, cfg.features()], &device);
        let loss = diffusion_loss(&model, cfg, &schedule, x0.clone(), noise, &t, &cond);
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(cfg.train.lr, model.clone(), grads);
    };
    step();
    let start = Instant::now();
    for _ in 0..steps {
        step();
    }
    (start.elapsed().as_secs_f64() / steps as f64, params)
}

/// Runs scripts/bench_torch.py for `config` (None when PyTorch is not set up here).
fn torch_figures(
    config: &Path,
    batch: usize,
    threads: usize,
    steps: usize,
    setup: bool,
) -> Option<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/bench_torch.py");
    // the script's own venv when it exists (scripts/bench_torch.py --ensure-venv makes it)
    let venv = std::env::var_os("LINGO_TORCH_VENV").map(std::path::PathBuf::from).or_else(|| {
        std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache/lingo/torch-venv"))
    });
    let venv_python = venv.map(|v| v.join("bin/python")).filter(|p| p.is_file());
    let mut cmd = Command::new(venv_python.as_deref().unwrap_or(Path::new("python3")));
    cmd.arg(&script)
        .arg("--config")
        .arg(config)
        .args(["--batch", &batch.to_string(), "--threads", &threads.to_string()])
        .args(["--warmup", "1", "--steps", &steps.to_string()]);
    if !setup {
        cmd.arg("--no-venv");
    }
    let out = cmd.output().ok()?;
    if !out.status.success() {
        eprintln!(
            "bench train: PyTorch reference failed: {}",
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
        );
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines().rev().find_map(|l| serde_json::from_str(l).ok())
}

/// Prints `train.<config>.burn_cpu_step`, `train.<config>.torch_cpu_step` and their ratio.
pub fn run(
    machine: &Machine,
    configs: &[&str],
    steps_paper: usize,
    setup_torch: bool,
) -> Result<()> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let batch = 32;
    for name in configs {
        let cfg = ModelConfig::preset(name)?;
        let steps = if *name == "paper" { steps_paper } else { 20 };
        let (sec, params) = burn_seconds_per_step(&cfg, batch, steps);
        let burn_sps = 1.0 / sec;
        print_line(
            machine,
            &format!("train.{name}.burn_cpu_step"),
            burn_sps,
            "steps/s",
            serde_json::json!({
                "windows_per_s": burn_sps * batch as f64, "ms_per_step": sec * 1e3, "batch": batch,
                "params": params, "steps": steps, "backend": "burn 0.22.1 flex", "threads": threads,
            }),
        )?;
        let config_path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../model/configs/{name}.json"));
        match torch_figures(&config_path, batch, threads, steps, setup_torch) {
            Some(t) => {
                let torch_sps =
                    t["steps_per_s"].as_f64().context("torch figure without steps_per_s")?;
                print_line(
                    machine,
                    &format!("train.{name}.torch_cpu_step"),
                    torch_sps,
                    "steps/s",
                    t.clone(),
                )?;
                let ratio = burn_sps / torch_sps;
                let fig = serde_json::json!({
                    "bench": format!("train.{name}.burn_over_torch"), "value": ratio, "unit": "ratio",
                    "stat": "burn steps/s over PyTorch steps/s", "target": 1.0, "met": ratio >= 1.0,
                    "detail": {"burn_params": params, "torch_params": t["params"]}, "machine": machine,
                });
                println!("{fig}");
            }
            None => eprintln!(
                "bench train: no PyTorch reference for {name} (run `python3 scripts/bench_torch.py --ensure-venv` once, or pass --torch-setup)"
            ),
        }
    }
    Ok(())
}

fn print_line(
    machine: &Machine,
    bench: &str,
    value: f64,
    unit: &str,
    detail: serde_json::Value,
) -> Result<()> {
    let fig = serde_json::json!({
        "bench": bench, "value": value, "unit": unit, "stat": "mean", "detail": detail, "machine": machine,
    });
    println!("{}", serde_json::to_string(&fig)?);
    Ok(())
}
