//! `lingo bench synth`: seconds of motion synthesized per second of wall time on the CPU, for
//! `tiny` and `paper` with the full 100-step DDPM chain and with DDIM 10 steps, penetration
//! guidance on (as `lingo synth` runs by default), in the built-in living room.

use anyhow::Result;
use lingo_model::burn::tensor::Device;
use lingo_model::config::{NormKind, TextEncoderKind};
use lingo_model::{Denoiser, ModelConfig, Normalisation, Run, Sampler};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_synth::guidance::{Guidance, GuidanceConfig};
use lingo_synth::{SceneView, StageGoal, Synthesizer, standing};

use crate::machine::Machine;

/// A freshly initialised run of `config` (the weights do not change the cost).
fn fresh_run(name: &str, device: &Device) -> Result<Run> {
    let mut config = ModelConfig::preset(name)?;
    config.text.encoder = TextEncoderKind::Hashed;
    let f = config.features();
    let frames = [vec![-1.0f32; f], vec![1.0f32; f]];
    let refs: Vec<&[f32]> = frames.iter().map(|v| v.as_slice()).collect();
    Ok(Run {
        dir: "memory".into(),
        norm: Normalisation::fit(NormKind::Minmax, &refs, f, 1),
        denoiser: Denoiser::new(&config, device),
        scheduler: None,
        config,
    })
}

/// Times `windows` windows of one stage; returns (seconds of motion, wall seconds).
fn time_windows(name: &str, sampler: Sampler, windows: usize) -> Result<(f64, f64)> {
    let prep = crate::synth_cmd::prepare(lingo_scene::builtin::DEFAULT)?;
    let device = Device::flex();
    let mut synth = Synthesizer::new(fresh_run(name, &device)?, device, sampler)?;
    let query = prep.scene.static_query()?;
    synth.guidance = Some(Guidance::new(prep.grid.clone(), query, GuidanceConfig::default()));
    let view = SceneView { id: &prep.scene.id, grid: &prep.grid, walkable: &prep.walkable };
    let c = prep.scene.spec.bounds.center();
    let s = prep.walkable.nearest_walkable(c[0], c[2], 5.0).unwrap_or([c[0], c[2]]);
    let first = standing(s[0], s[1], 0.0, prep.grid.floor_y());
    let stage = StageGoal {
        step_id: 1,
        text: "wave with the right hand".into(),
        category: StageCategory::Interaction,
        goal: None,
    };
    // one warm-up window, then the timed ones
    synth.stage_limit_s = 1.4;
    synth.stage(&view, &mut vec![first, first], &stage, &mut SplitMix64(0))?;
    synth.stage_limit_s = 1.4 * windows as f32;
    let mut motion = vec![first, first];
    let t = std::time::Instant::now();
    let r = synth.stage(&view, &mut motion, &stage, &mut SplitMix64(1))?;
    let wall = t.elapsed().as_secs_f64();
    Ok(((r.frames.1 - r.frames.0) as f64 / 10.0, wall))
}

/// Prints `synth.<config>.<sampler>` for each config in `configs`.
pub fn run(machine: &Machine, configs: &[&str]) -> Result<()> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    for name in configs {
        for (label, sampler, target) in
            [("ddpm100", Sampler::Ddpm, 0.5), ("ddim10", Sampler::Ddim(10), 1.0)]
        {
            let windows = match (*name, sampler) {
                ("paper", Sampler::Ddpm) => 2,
                ("paper", _) => 6,
                _ => 10,
            };
            let (motion_s, wall_s) = time_windows(name, sampler, windows)?;
            let value = motion_s / wall_s;
            let target = (*name == "paper").then_some(target);
            let fig = serde_json::json!({
                "bench": format!("synth.{name}.{label}"), "value": value, "unit": "x real time",
                "stat": "seconds of motion per second of wall time", "target": target,
                "met": target.map(|t| value >= t),
                "detail": {"windows": windows, "motion_s": motion_s, "wall_s": wall_s,
                    "ms_per_window": wall_s * 1e3 / windows as f64, "guidance": true,
                    "backend": "burn 0.22.1 flex", "threads": threads,
                    "note": "scene voxels and text encoded once per window; text by the hashed encoder (cached per stage)"},
                "machine": machine,
            });
            println!("{fig}");
        }
    }
    Ok(())
}
