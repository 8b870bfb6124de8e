//! Synthesis on its own: a run written by `lingo train` (the demo's `out/demo/run` by default)
//! rolled out for one 2 s walking stage in the built-in living room.
//! `cargo run --release -p lingo-synth --example walk_untrained -- RUN_DIR`.

use lingo_model::burn::tensor::Device;
use lingo_model::{Run, Sampler};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_scene::grid::DEFAULT_CELL;
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::{SceneView, StageGoal, Synthesizer, standing};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let device = Device::flex();
    let dir = std::env::args().nth(1).unwrap_or_else(|| "out/demo/run".into());
    let run = Run::load(dir.as_ref(), &device)?;
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT)?;
    let grid = scene.static_occupancy_grid(DEFAULT_CELL)?;
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    let view = SceneView { id: &scene.id, grid: &grid, walkable: &walkable };
    let mut synth = Synthesizer::new(run, device, Sampler::Ddim(10))?;
    synth.stage_limit_s = 2.0;
    let first = standing(-1.6, 0.0, 90.0, grid.floor_y());
    let mut motion = vec![first, first];
    let stage = StageGoal {
        step_id: 1,
        text: "walk to the sofa".into(),
        category: StageCategory::Locomotion,
        goal: Some([0.9, 0.0, 0.0]),
    };
    let report = synth.stage(&view, &mut motion, &stage, &mut SplitMix64(0))?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    println!("pelvis at the end: {:?}", motion.last().map(|f| f[0]));
    Ok(())
}
