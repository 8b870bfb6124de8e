//! The model on its own: a randomly initialised `tiny` denoiser samples one window with DDIM
//! from made-up conditions (no store, no training). Run with
//! `cargo run --release -p lingo-model --example denoise`.

use lingo_model::burn::tensor::{Device, Tensor, TensorData};
use lingo_model::diffusion::{Sampler, Sampling, sample};
use lingo_model::text::{TextCache, TextEncoder};
use lingo_model::{Conditions, Denoiser, ModelConfig, Schedule};
use lingo_planner::rng::SplitMix64;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = ModelConfig::preset("tiny")?;
    let device = Device::flex();
    let model = Denoiser::new(&cfg, &device);
    // MiniLM when installed (scripts/fetch-test-data), else the hashed stand-in
    let encoder = TextEncoder::for_kind(cfg.text.encoder, &device).unwrap_or(TextEncoder::Hashed);
    let mut texts = TextCache::new(encoder);
    let text = texts.get("walk to the sofa and sit down")?.to_vec();
    let (g, c) = (cfg.scene.grid, cfg.voxel_channels());
    let cond = Conditions {
        voxels: Tensor::zeros([1, c, g, g], &device),
        scene_mask: Tensor::ones([1, 1], &device),
        text: Tensor::from_data(TensorData::new(text, [1, 384]), &device),
        frames: vec![0.0],
        hand_goal: Tensor::zeros([1, 3], &device),
        hand_mask: Tensor::zeros([1, 1], &device),
        pelvis_goal: Tensor::from_data(TensorData::new(vec![0.0f32, 0.8], [1, 2]), &device),
        pelvis_mask: Tensor::ones([1, 1], &device),
    };
    let history = Tensor::zeros([1, cfg.motion.history, cfg.features()], &device);
    let schedule = Schedule::new(&cfg.diffusion);
    let mut rng = SplitMix64(7);
    let how = Sampling { sampler: Sampler::Ddim(10), rng: &mut rng, guide: None };
    let out = sample(&model, &cfg, &schedule, &cond, history, how);
    println!("sampled a window of shape {:?} (normalised features; untrained weights)", out.dims());
    println!("parameters: {}", lingo_model::burn::module::Module::num_params(&model));
    Ok(())
}
