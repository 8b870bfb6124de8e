//! `lingo synth`: from a text instruction in a scene to an SMPL-X animation, written as glTF,
//! BVH, AMASS npz, the store's Parquet frames, a preview and a report.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lingo_body::BodyModel;
use lingo_model::{DeviceKind, Run, Sampler};
use lingo_scene::Scene;
use lingo_scene::grid::{DEFAULT_CELL, OccupancyGrid};
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::guidance::{Guidance, GuidanceConfig};
use lingo_synth::job::{Request, Synthesis, synthesize};
use lingo_synth::{SceneView, Synthesizer};

/// Arguments of `lingo synth`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo synth --checkpoint out/demo/run --text \"walk to the sofa and sit down\" --out out/synth\n  \
    lingo synth --checkpoint runs/paper --scene bedroom --text \"grab the phone, then lie on the bed\" \\\n      \
    --start 0.5,1.0 --heading 90 --ddim 10 --samples 4 --out out/bed\n\n\
    The instruction is decomposed into stages (walk, grasp, interaction, release; `lingo plan` \
    shows the rules' decomposition), each rolled out window by window until the stage scheduler \
    ends it (walks end within 1 m of their target). DIR gets motion.glb (scene, skinned body, \
    moved objects; Blender and any glTF viewer open it), motion.bvh (SMPL-X skeleton, Y up), \
    motion.npz (AMASS layout: poses, trans, betas, gender, mocap_frame_rate; Y up like the scene), \
    motion.parquet (the store's frames columns), preview.png and report.json. With --samples S > 1 \
    each sample goes to DIR/sample_K with seed SEED+K.")]
pub struct SynthArgs {
    /// The run directory written by `lingo train`.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// A built-in scene (see `lingo scene list`) or a scene spec JSON beside its mesh.
    #[arg(long, default_value = lingo_scene::builtin::DEFAULT)]
    pub scene: String,
    /// The instruction.
    #[arg(long)]
    pub text: String,
    /// Start on the floor, "X,Z" in metres [default: the walkable spot nearest the room's middle].
    #[arg(long, value_parser = parse_xz, allow_hyphen_values = true)]
    pub start: Option<[f32; 2]>,
    /// Start heading, degrees about +Y (0 faces +Z).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub heading: f32,
    /// Hand goal "X,Y,Z" for grasp and release stages, overriding the object's anchor.
    #[arg(long, value_parser = parse_xyz, allow_hyphen_values = true)]
    pub goal: Option<[f32; 3]>,
    /// Object instance to use for the stages naming its category (e.g. sofa_1).
    #[arg(long)]
    pub object: Option<String>,
    /// Full DDPM sampling with this many steps (must equal the model's; default).
    #[arg(long, conflicts_with = "ddim")]
    pub steps: Option<usize>,
    /// DDIM sampling with N steps instead of the full DDPM chain.
    #[arg(long)]
    pub ddim: Option<usize>,
    /// Seed of the sampling noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// How many samples (seeds SEED, SEED+1, ...).
    #[arg(long, default_value_t = 1)]
    pub samples: usize,
    /// Body shape, comma-separated betas [default: zeros].
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub betas: Vec<f64>,
    /// Longest stage, seconds of motion, before it is ended with a warning.
    #[arg(long, default_value_t = 20.0)]
    pub stage_limit: f32,
    /// Step size of the penetration guidance (0: off).
    #[arg(long, default_value_t = GuidanceConfig::default().weight)]
    pub guidance: f32,
    /// BVH lengths in centimetres instead of metres.
    #[arg(long)]
    pub bvh_cm: bool,
    /// cpu (burn's flex backend) or gpu (Vulkan; needs a build with --features vulkan).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu"])]
    pub device: String,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().map_err(|e| format!("'{p}': {e}")))
        .collect::<Result<_, _>>()?;
    let arr: [f32; N] =
        v.try_into().map_err(|_| format!("expected {N} comma-separated numbers, got '{s}'"))?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Err(format!("'{s}' is not finite"));
    }
    Ok(arr)
}

fn parse_xz(s: &str) -> Result<[f32; 2], String> {
    parse_floats::<2>(s)
}

fn parse_xyz(s: &str) -> Result<[f32; 3], String> {
    parse_floats::<3>(s)
}

/// The scene geometry a synthesis needs, computed once for all samples.
pub struct Prepared {
    /// The scene.
    pub scene: Scene,
    /// Occupancy of its static part.
    pub grid: OccupancyGrid,
    /// Its walkable floor.
    pub walkable: WalkableMap,
}

/// Loads and prepares `scene`.
pub fn prepare(scene: &str) -> Result<Prepared> {
    let scene = crate::scene_cmd::resolve(scene)?;
    let grid = scene
        .static_occupancy_grid(DEFAULT_CELL)
        .with_context(|| format!("scene '{}': occupancy", scene.id))?;
    let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
    Ok(Prepared { scene, grid, walkable })
}

/// A synthesizer for `args`, its sampler and guidance set.
pub fn synthesizer(args: &SynthArgs, prep: &Prepared) -> Result<Synthesizer> {
    let kind = if args.device == "gpu" { DeviceKind::Gpu } else { DeviceKind::Cpu };
    let device = lingo_model::device(kind).map_err(anyhow::Error::msg)?;
    let run = Run::load(&args.checkpoint, &device)
        .with_context(|| format!("loading the run {}", args.checkpoint.display()))?;
    let steps = run.config.diffusion.steps;
    let sampler = match (args.ddim, args.steps) {
        (Some(0), _) => bail!("--ddim needs at least 1 step"),
        (Some(n), _) => Sampler::Ddim(n),
        (None, Some(s)) if s != steps => bail!(
            "--steps {s}: the model was trained with {steps} diffusion steps; use --steps {steps}, or --ddim {s} for fewer"
        ),
        (None, _) => Sampler::Ddpm,
    };
    let mut synth = Synthesizer::new(run, device, sampler)?;
    synth.stage_limit_s = args.stage_limit;
    if !(args.guidance.is_finite() && args.guidance >= 0.0) {
        bail!("--guidance {}: expected a step size of 0 or more", args.guidance);
    }
    if args.guidance > 0.0 {
        let query = prep
            .scene
            .static_query()
            .with_context(|| format!("scene '{}': queries", prep.scene.id))?;
        let cfg = GuidanceConfig { weight: args.guidance, ..GuidanceConfig::default() };
        synth.guidance = Some(Guidance::new(prep.grid.clone(), query, cfg));
    }
    Ok(synth)
}

/// Runs `lingo synth`.
pub fn run(args: &SynthArgs) -> Result<()> {
    if args.samples == 0 {
        bail!("--samples 0: nothing to synthesize");
    }
    let prep = prepare(&args.scene)?;
    let mut synth = synthesizer(args, &prep)?;
    let body = BodyModel::builtin();
    for k in 0..args.samples {
        let dir =
            if args.samples == 1 { args.out.clone() } else { args.out.join(format!("sample_{k}")) };
        let seed = args.seed + k as u64;
        let started = std::time::Instant::now();
        let syn = one(args, &prep, &mut synth, body, seed, &dir)?;
        print_summary(&syn, &dir, started.elapsed().as_secs_f64());
    }
    Ok(())
}

/// One sample with `seed` into `dir`.
fn one(
    args: &SynthArgs,
    prep: &Prepared,
    synth: &mut Synthesizer,
    body: &BodyModel,
    seed: u64,
    dir: &Path,
) -> Result<Synthesis> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let req = Request {
        text: args.text.clone(),
        start: args.start,
        heading_deg: args.heading,
        goal: args.goal,
        object: args.object.clone(),
        seed,
        betas: args.betas.clone(),
    };
    let view = SceneView { id: &prep.scene.id, grid: &prep.grid, walkable: &prep.walkable };
    let started = std::time::Instant::now();
    let syn = synthesize(synth, &prep.scene, &view, body, &req)?;
    let wall = started.elapsed().as_secs_f64();
    write_outputs(args, prep, body, &syn, dir, seed, wall)?;
    Ok(syn)
}

/// Writes the six files of one sample.
fn write_outputs(
    args: &SynthArgs,
    prep: &Prepared,
    body: &BodyModel,
    syn: &Synthesis,
    dir: &Path,
    seed: u64,
    wall: f64,
) -> Result<()> {
    use lingo_synth::export;
    let unit =
        if args.bvh_cm { export::bvh::BvhUnit::Centimetres } else { export::bvh::BvhUnit::Metres };
    export::gltf::write_motion_glb(
        dir.join("motion.glb"),
        &prep.scene,
        body,
        &syn.motion,
        &syn.objects,
    )?;
    export::bvh::write_bvh(dir.join("motion.bvh"), &syn.motion, body, unit)?;
    export::npz::write_amass_npz(dir.join("motion.npz"), &syn.motion)?;
    lingo_synth::output::write_motion_parquet(dir, syn, body, &prep.scene)?;
    lingo_synth::output::write_preview(dir, syn, &prep.grid, &prep.walkable)?;
    let extra = serde_json::json!({
        "text": args.text,
        "scene": prep.scene.id,
        "checkpoint": args.checkpoint,
        "seed": seed,
        "sampler": match (args.ddim, args.steps) { (Some(n), _) => format!("ddim{n}"), _ => "ddpm".into() },
        "guidance": args.guidance,
        "motion_s": syn.joints.len() as f64 / lingo_synth::smplx::MODEL_FPS,
        "wall_s": wall,
    });
    lingo_synth::output::write_report(dir, syn, extra)?;
    Ok(())
}

/// A short summary of a sample on stdout, warnings on stderr.
fn print_summary(syn: &Synthesis, dir: &Path, wall: f64) {
    for w in &syn.warnings {
        eprintln!("warning: {w}");
    }
    let secs = syn.joints.len() as f64 / lingo_synth::smplx::MODEL_FPS;
    println!(
        "{}: {secs:.1} s of motion in {wall:.1} s, SMPL-X fit {:.1} mm",
        dir.display(),
        syn.fit_error_m * 1e3
    );
    for (s, r) in syn.stages.iter().zip(&syn.reports) {
        let goal = r.goal_error_m.map_or(String::new(), |e| format!(", {e:.2} m from its goal"));
        println!(
            "  {} {:<12} {:<40} frames {:>4}..{:<4} {:?}{goal}",
            s.step_id,
            format!("{:?}", s.category).to_lowercase(),
            s.step,
            r.frames.0,
            r.frames.1,
            r.ending
        );
    }
    for f in
        ["motion.glb", "motion.bvh", "motion.npz", "motion.parquet", "preview.png", "report.json"]
    {
        println!("  {}", dir.join(f).display());
    }
}
