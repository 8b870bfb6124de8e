//! The rollout with a freshly initialised tiny model in the built-in living room: windows of
//! 14 new frames, every frame finite, a stage that never ends stops at its limit, and the
//! walking sub-goal lies on the walkable floor at most 0.8 m ahead.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_model::burn::tensor::Device;
use lingo_model::config::{NormKind, TextEncoderKind};
use lingo_model::{Denoiser, ModelConfig, Normalisation, Run, Sampler};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_scene::grid::DEFAULT_CELL;
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::{Ending, SceneView, StageGoal, Synthesizer, standing, subgoal};

fn tiny_run(device: &Device) -> Run {
    let mut config = ModelConfig::preset("tiny").unwrap();
    config.text.encoder = TextEncoderKind::Hashed;
    device.seed(11);
    let f = config.features();
    let frames = [vec![-1.0f32; f], vec![1.0f32; f]];
    let refs: Vec<&[f32]> = frames.iter().map(|v| v.as_slice()).collect();
    Run {
        dir: "memory".into(),
        norm: Normalisation::fit(NormKind::Minmax, &refs, f, 1),
        denoiser: Denoiser::new(&config, device),
        scheduler: None,
        config,
    }
}

#[test]
fn a_stage_chains_windows_and_stops_at_its_limit() {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    let view = SceneView { id: &scene.id, grid: &grid, walkable: &walkable };
    let start = walkable.nearest_walkable(0.0, 0.0, 3.0).unwrap();
    let device = Device::flex();
    let mut synth = Synthesizer::new(tiny_run(&device), device, Sampler::Ddim(4)).unwrap();
    synth.stage_limit_s = 3.0;
    let first = standing(start[0], start[1], 0.0, grid.floor_y());
    let mut motion = vec![first, first];
    let stage = StageGoal {
        step_id: 1,
        text: "lie on the floor".into(),
        category: StageCategory::Interaction,
        goal: None,
    };
    let report = synth.stage(&view, &mut motion, &stage, &mut SplitMix64(1)).unwrap();
    assert_eq!(report.ending, Ending::Limit);
    // 3 s at 10 fps in whole windows of 14 new frames
    assert_eq!(report.frames, (2, 2 + 3 * 14));
    assert_eq!(report.windows, 3);
    assert!(motion.iter().flatten().flatten().all(|v| v.is_finite()));
}

#[test]
fn the_walking_subgoal_is_on_the_path_and_at_most_0_8_m_ahead() {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    // behind the sofa to in front of it: the straight line crosses it (see lingo scene path)
    let from = [-1.6f32, 0.9, 0.0];
    let to = [0.9f32, 0.9, 0.0];
    let g = subgoal(&walkable, from, to).expect("a path exists");
    let d = ((g[0] - from[0]).powi(2) + (g[2] - from[2]).powi(2)).sqrt();
    assert!(d <= 0.8 + 0.05, "sub-goal {d} m away");
    assert!(walkable.is_walkable(g[0], g[2]), "sub-goal {g:?} off the floor");
    // a target nearer than 0.8 m is its own sub-goal
    let near = [from[0] + 0.3, 0.9, from[2]];
    let g = subgoal(&walkable, from, near).unwrap();
    assert!(((g[0] - near[0]).powi(2) + (g[2] - near[2]).powi(2)).sqrt() < 0.1, "{g:?}");
}
