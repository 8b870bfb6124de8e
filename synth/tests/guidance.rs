//! Penetration guidance: a window that collides with the scene without it collides much less
//! with it (same model, same seed, same conditions), and the step itself moves a point inside
//! a box onto its surface.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_model::burn::tensor::Device;
use lingo_model::config::{NormKind, TextEncoderKind};
use lingo_model::{Denoiser, ModelConfig, Normalisation, Run, Sampler};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_scene::grid::DEFAULT_CELL;
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::guidance::{Guidance, GuidanceConfig};
use lingo_synth::{SceneView, StageGoal, Synthesizer, standing};

fn tiny_run(device: &Device) -> Run {
    let mut config = ModelConfig::preset("tiny").unwrap();
    config.text.encoder = TextEncoderKind::Hashed;
    device.seed(5);
    let f = config.features();
    // joints spread over 1.2 m around the pelvis: an untrained model's frames reach into the
    // sofa and below the floor
    let frames = [vec![-1.2f32; f], vec![1.2f32; f]];
    let refs: Vec<&[f32]> = frames.iter().map(|v| v.as_slice()).collect();
    Run {
        dir: "memory".into(),
        norm: Normalisation::fit(NormKind::Minmax, &refs, f, 1),
        denoiser: Denoiser::new(&config, device),
        scheduler: None,
        config,
    }
}

/// Total penetration of the frames a stage adds, with guidance of step `weight` (0: none).
fn penetration_with(weight: f32, sampler: Sampler) -> f32 {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    let view = SceneView { id: &scene.id, grid: &grid, walkable: &walkable };
    let sofa = scene.spec.objects.iter().find(|o| o.category == "sofa").unwrap();
    let c = sofa.aabb.center();
    let start = walkable.nearest_walkable(c[0], c[2], 3.0).unwrap();
    let device = Device::flex();
    let mut synth = Synthesizer::new(tiny_run(&device), device, sampler).unwrap();
    synth.stage_limit_s = 1.4;
    let measure =
        Guidance::new(grid.clone(), scene.static_query().unwrap(), GuidanceConfig::default());
    if weight > 0.0 {
        let cfg = GuidanceConfig { weight, last_steps: 10 };
        synth.guidance = Some(Guidance::new(grid.clone(), scene.static_query().unwrap(), cfg));
    }
    let first = standing(start[0], start[1], 0.0, grid.floor_y());
    let mut motion = vec![first, first];
    let stage = StageGoal {
        step_id: 1,
        text: "sit on the sofa".into(),
        category: StageCategory::Interaction,
        goal: Some(c),
    };
    synth.stage(&view, &mut motion, &stage, &mut SplitMix64(3)).unwrap();
    motion[2..].iter().map(|f| measure.penetration(f)).sum()
}

#[test]
fn guidance_lowers_the_penetration_of_a_colliding_window() {
    for sampler in [Sampler::Ddim(10), Sampler::Ddpm] {
        let without = penetration_with(0.0, sampler);
        let with = penetration_with(1.0, sampler);
        println!("{sampler:?}: penetration {without:.3} m without guidance, {with:.3} m with");
        assert!(without > 0.5, "{sampler:?}: the case must collide without guidance ({without} m)");
        assert!(with < 0.5 * without, "{sampler:?}: {with} m with guidance vs {without} m without");
    }
}

#[test]
fn a_step_of_weight_one_moves_a_lone_point_onto_the_surface() {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap();
    let grid = scene.static_occupancy_grid(DEFAULT_CELL).unwrap();
    let g = Guidance::new(
        grid.clone(),
        scene.static_query().unwrap(),
        GuidanceConfig { weight: 1.0, last_steps: 10 },
    );
    let c = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT).unwrap().spec.bounds.center();
    // a standing body in free space, with only the left wrist pushed 5 cm below the floor
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    let s = walkable.nearest_walkable(c[0], c[2], 3.0).unwrap();
    let mut f = standing(s[0], s[1], 0.0, grid.floor_y());
    assert_eq!(g.penetration(&f), 0.0, "a standing body is free");
    f[20][1] = grid.floor_y() - 0.05;
    let before = g.penetration(&f);
    assert!(before > 0.04, "{before}");
    g.step(&mut f);
    assert!(f[20][1] >= grid.floor_y() - 0.03, "wrist at {} (floor {})", f[20][1], grid.floor_y());
    assert!(g.penetration(&f) < 0.5 * before);
}
