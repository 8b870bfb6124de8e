//! `lingo demo`: every step that exists so far, on built-in defaults, with its outputs listed.
//!
//! Today that is the body (summary, SMPL-X-layout export, a seated pose placed in the room),
//! the scene (summary, occupancy precompute, dual voxel grids for a walk and for sitting, a walk
//! planned with A*), a Markov-chain plan, and a short simulated capture session (the
//! simulated actor performing the planned instructions in the room) that is then validated
//! and post-processed into a Parquet store, on which a tiny model is trained for a few
//! seconds. Synthesis joins when it is built.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use lingo_body::{BodyModel, BodyParams};
use lingo_scene::walkable::WalkableParams;
use lingo_scene::{Affordance, AnchorKind, Scene, TriMesh, VoxelStage, WalkableMap, builtin};

use crate::scene_cmd;

/// Arguments of `lingo demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Directory for the outputs (created; files in it are overwritten).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Built-in room or scene path to run in.
    #[arg(long, default_value = builtin::DEFAULT)]
    pub scene: String,
    /// Instead of the batch demo: start the daemon with the simulated actor and open the
    /// actor, controller and assistant consoles (same as `lingo console session`).
    #[arg(long)]
    pub with_consoles: bool,
}

/// Runs the demo and prints each step and where its outputs are.
pub fn run(args: &DemoArgs) -> Result<()> {
    if args.with_consoles {
        return crate::console_cmd::run_session(&crate::console_cmd::SessionArgs {
            scene: args.scene.clone(),
            takes: args.out.join("takes"),
            seed: 0,
        });
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut written: Written = Vec::new();
    let model = body_step(out, &mut written)?;
    let (scene, grid) = scene_step(&args.scene)?;
    let (seat, seat_heading) = walk_step(out, &scene, &grid, &mut written)?;
    seated_step(out, model, &scene, seat, seat_heading, &mut written)?;
    plan_step(out, &scene, &mut written)?;
    let takes = out.join("takes");
    capture_step(&takes, &args.scene, &mut written)?;

    // 7. Post-processing: the recorded takes into the Parquet store, then a summary of it.
    let store = out.join("store");
    postprocess_demo(&takes, &store)?;
    written.push((
        store.join("manifest.json"),
        "the Parquet store's manifest (frames/ and clips/ beside it; postprocess/STORE.md)",
    ));

    // 8. Training: the tiny model for a few seconds on the demo's own store.
    let run = out.join("run");
    train_demo(&store, &run)?;
    written.push((
        run.join("ema.safetensors"),
        "a tiny model trained on that store (lingo train; config, metrics, loss.png beside it)",
    ));

    // 9. Synthesis: the trained tiny model performs an instruction in the same room.
    let synth_dir = out.join("synth");
    synth_demo(&run, &synth_dir, &args.scene, walk_start(&scene))?;
    written.push((
        synth_dir.join("motion.glb"),
        "\"walk to the sofa and sit down\" synthesized by that model (bvh, npz, parquet, png, json beside it)",
    ));

    println!("\nOutputs in {}:", out.display());
    for (path, what) in &written {
        println!("  {:<40} {what}", display_rel(path, out));
    }
    println!(
        "\nNext: `lingo console session` runs the daemon with the simulated actor and the three \
         consoles; `lingo vicon-emu` serves a VICON DataStream; `lingo train --store STORE --config paper` \
         trains the paper's model; `lingo synth --checkpoint RUN --text ...` performs any instruction."
    );
    Ok(())
}

/// What the demo wrote: each file and a line on what it is.
type Written = Vec<(PathBuf, &'static str)>;

/// Step 1: the built-in body, its npz and its marker layout.
fn body_step(out: &Path, written: &mut Written) -> Result<&'static BodyModel> {
    let t = Instant::now();
    let model = BodyModel::builtin();
    println!("[body] built-in body ready in {:.0} ms", t.elapsed().as_secs_f64() * 1e3);
    print!("{}", crate::body_cmd::info_text(&model.info()));
    let npz = out.join("default_body.npz");
    crate::body_cmd::export_default(&npz)?;
    written.push((npz, "built-in body, SMPL-X npz layout (numpy.load)"));
    let markers = out.join("default_markers.json");
    crate::body_cmd::write_markers(&markers)?;
    written.push((markers, "its 43-marker Plug-in-Gait-style layout"));
    Ok(model)
}

/// Step 2: the scene and its occupancy grid.
fn scene_step(name: &str) -> Result<(Scene, lingo_scene::grid::OccupancyGrid)> {
    let scene = scene_cmd::resolve(name)?;
    println!(
        "\n[scene] '{}': {} meshes, {} objects",
        scene.id,
        scene.meshes.len(),
        scene.spec.objects.len()
    );
    let t = Instant::now();
    let grid = scene_cmd::precompute(&scene)?;
    let [nx, ny, nz] = grid.dims();
    println!(
        "[scene] occupancy grid {nx}×{ny}×{nz} at {:.0} cm in {:.2} s",
        grid.cell() * 100.0,
        t.elapsed().as_secs_f64()
    );
    Ok((scene, grid))
}

/// Step 3: a walk from the bed to the sofa (map and path PNG), and the dual voxels of walking and
/// of sitting down; returns the sofa seat and its heading.
fn walk_step(
    out: &Path,
    scene: &Scene,
    grid: &lingo_scene::grid::OccupancyGrid,
    written: &mut Written,
) -> Result<([f32; 3], f32)> {
    let walkable = WalkableMap::from_grid(grid, WalkableParams::default());
    let (seat, seat_heading, approach) = sofa_seat(scene)?;
    let start = walk_start(scene);
    let walk = scene_cmd::plan_walk(&walkable, start, [approach[0], approach[2]])?;
    for note in &walk.notes {
        println!("[walk] note: {note}");
    }
    println!(
        "[walk] A* from the bed ({:.2}, {:.2}) to the sofa: {} waypoints, {:.2} m",
        start[0],
        start[1],
        walk.path.waypoints.len(),
        walk.path.length
    );
    let path_png = out.join("walk_top.png");
    let overlay = lingo_scene::preview::TopDownOverlay {
        path: &walk.path.waypoints,
        goal: walk.path.waypoints.last().copied(),
        ..Default::default()
    };
    let img = lingo_scene::preview::top_down(grid, Some(&walkable), &overlay, 2);
    crate::files::write_png_rgb(&path_png, img.width as u32, img.height as u32, &img.rgb)?;
    written.push((path_png, "top-down map: walkable floor and the planned walk"));

    // Dual voxels for the first walking segment: pelvis at the start, heading to the next waypoint.
    let w = &walk.path.waypoints;
    let first = w.first().copied().unwrap_or([start[0], 0.0, start[1]]);
    let next = w.get(1).copied().unwrap_or(approach);
    let heading = (next[0] - first[0]).atan2(next[2] - first[2]).to_degrees();
    let pelvis = [first[0], 0.93, first[2]];
    let stage = VoxelStage::Locomotion { goal: approach };
    let walk_vox = scene_cmd::voxelize(grid, pelvis, heading, stage, &out.join("walk_voxels.npy"))?;
    report_voxels("walk", &walk_vox, written);

    // Dual voxels for sitting down: pelvis at the approach anchor, predictive grid on the sofa.
    let stage = VoxelStage::SceneInteraction { object_center: sofa_center(scene)? };
    let pelvis = [approach[0], 0.93, approach[2]];
    let sit_vox =
        scene_cmd::voxelize(grid, pelvis, seat_heading, stage, &out.join("sit_voxels.npy"))?;
    report_voxels("sit", &sit_vox, written);
    Ok((seat, seat_heading))
}

/// Step 4: the room and the body seated on the sofa, in the room's frame, as GLBs.
fn seated_step(
    out: &Path,
    model: &BodyModel,
    scene: &Scene,
    seat: [f32; 3],
    seat_heading: f32,
    written: &mut Written,
) -> Result<()> {
    let room_glb = out.join(format!("{}.glb", scene.id));
    if let Ok(bytes) = builtin::glb_bytes(&scene.id) {
        std::fs::write(&room_glb, bytes)
            .with_context(|| format!("writing {}", room_glb.display()))?;
        written.push((room_glb, "the room (glTF binary)"));
    }
    let body_glb = out.join("seated_body.glb");
    write_seated_body(model, seat, scene.spec.floor_y, seat_heading, &body_glb)?;
    written.push((body_glb, "the built-in body seated on the sofa, in room coordinates"));
    Ok(())
}

/// Step 5: a plan of instructions for the room (Markov chain, balanced motion types).
fn plan_step(out: &Path, scene: &Scene, written: &mut Written) -> Result<()> {
    let ctx = std::sync::Arc::new(
        lingo_planner::context::PlanContext::new(scene).context("preparing the planner")?,
    );
    let mut planner =
        lingo_planner::MarkovPlanner::new(ctx, &lingo_planner::PlanConfig::with_seed(7))
            .context("starting the planner")?;
    let steps = planner.plan(12);
    let instructions: Vec<lingo_schemas::Instruction> =
        steps.iter().map(|s| s.instruction.clone()).collect();
    println!("\n[plan] {} instructions (seed 7), first three:", instructions.len());
    for i in instructions.iter().take(3) {
        println!("  {}. {}", i.index + 1, i.text);
    }
    let plan_json = out.join("plan.json");
    std::fs::write(&plan_json, serde_json::to_string_pretty(&instructions)?)
        .with_context(|| format!("writing {}", plan_json.display()))?;
    written.push((plan_json, "the planned instructions (JSON, a scripted plan)"));
    Ok(())
}

/// Step 6, capture: the daemon records a short simulated session through the real recorder and
/// control server (the simulated actor performs the seed-7 plan, a prefix of the plan above,
/// and the controller advances through it); then the take is validated.
fn capture_step(takes: &Path, scene: &str, written: &mut Written) -> Result<()> {
    let (take, shown) = record_demo_take(takes, scene)?;
    let report = lingo_capture::validate::validate_take(&take)
        .with_context(|| format!("validating {}", take.display()))?;
    let rows: Vec<String> =
        report.streams.iter().map(|s| format!("{} {:?} rows", s.rows, s.stream)).collect();
    println!(
        "\n[capture] recorded {} ({}; {shown} instructions performed); validation: {}",
        report.take_id,
        rows.join(", "),
        if report.ok { "ok" } else { "FAILED" }
    );
    anyhow::ensure!(report.ok, "the demo take did not validate: {report:?}");
    written.push((
        take,
        "a simulated 10 s session of the planned instructions (Arrow IPC segments + take.json)",
    ));
    Ok(())
}

/// Trains the tiny model on the demo store for a few seconds (a fresh run each time).
fn train_demo(store: &Path, run: &Path) -> Result<()> {
    if run.exists() {
        std::fs::remove_dir_all(run).with_context(|| format!("clearing {}", run.display()))?;
    }
    let args = crate::train_cmd::TrainArgs {
        store: store.to_path_buf(),
        config: Some("tiny".into()),
        out: run.to_path_buf(),
        steps: Some(DEMO_TRAIN_STEPS),
        batch: Some(16),
        seed: 0,
        device: "cpu".into(),
        resume: false,
        require_minilm: false,
        source: Vec::new(),
        json: false,
    };
    let t = Instant::now();
    let summary = lingo_train::train(&crate::train_cmd::options(&args, false)?)?;
    println!(
        "\n[train] tiny model, {DEMO_TRAIN_STEPS} steps in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    crate::train_cmd::print_summary(&summary);
    Ok(())
}

/// The demo's instruction for synthesis.
const DEMO_SYNTH_TEXT: &str = "walk to the sofa and sit down";

/// Synthesizes [`DEMO_SYNTH_TEXT`] with the demo's run in `scene`, starting where the demo's
/// walk starts (DDIM 10 steps, 10 s per stage at most: a model trained for seconds rarely ends
/// a stage by itself).
fn synth_demo(run: &Path, dir: &Path, scene: &str, start: [f32; 2]) -> Result<()> {
    use clap::Parser;
    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        args: crate::synth_cmd::SynthArgs,
    }
    let run_s = run.display().to_string();
    let dir_s = dir.display().to_string();
    let start_s = format!("{},{}", start[0], start[1]);
    let argv = [
        "synth",
        "--checkpoint",
        &run_s,
        "--scene",
        scene,
        "--text",
        DEMO_SYNTH_TEXT,
        "--start",
        &start_s,
        "--ddim",
        "10",
        "--stage-limit",
        "10",
        "--out",
        &dir_s,
    ];
    let args = Wrap::try_parse_from(argv).context("demo synth arguments")?.args;
    let t = Instant::now();
    println!("\n[synth] \"{DEMO_SYNTH_TEXT}\" with the tiny model (DDIM 10)");
    crate::synth_cmd::run(&args)?;
    println!("  in {:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}

/// Steps of the demo's training run.
const DEMO_TRAIN_STEPS: usize = 60;

/// Post-processes every take under `takes` into `store` and prints what the store holds.
fn postprocess_demo(takes: &Path, store: &Path) -> Result<()> {
    let args = crate::postprocess_cmd::PostprocessArgs {
        takes: takes.to_path_buf(),
        out: store.to_path_buf(),
        jobs: 1,
        shard: "0/1".into(),
        body_model: None,
        report: None,
        variants: 4,
        chat: false,
        no_mirror: false,
        layout: None,
        sheets: false,
    };
    let t = Instant::now();
    let report = crate::postprocess_cmd::process(&args, false)?;
    println!(
        "\n[postprocess] {} takes in {:.1} s: {} processed, {} unchanged (skipped), {} failed",
        report.takes.len(),
        t.elapsed().as_secs_f64(),
        report.processed,
        report.skipped,
        report.failed
    );
    print!("{}", report.table());
    for take in &report.takes {
        for w in take.warnings.iter().take(4) {
            println!("[postprocess] {}: {w}", take.take_id);
        }
    }
    let opened = lingo_postprocess::reader::Store::open(store)
        .with_context(|| format!("opening the store {}", store.display()))?;
    let stats = &opened.manifest().stats;
    println!(
        "[store] {}: {} takes, {} scenes, {} frame rows and {} clip rows (with mirrored copies), {:.1} min of motion at 30 fps",
        store.display(),
        stats.takes,
        stats.scenes,
        stats.frame_rows,
        stats.clip_rows,
        stats.hours * 60.0
    );
    let clips = opened.clips().context("reading the store's clips")?;
    for c in clips.iter().filter(|c| !c.mirrored).take(6) {
        println!(
            "  {} frames {:>4}..{:<4} {:<11} goal {:<6} '{}' (e.g. '{}')",
            c.clip_id,
            c.start_frame,
            c.end_frame,
            c.stage.as_str(),
            c.goal_kind.as_str(),
            c.text,
            c.text_variants.first().map_or("-", String::as_str)
        );
    }
    anyhow::ensure!(report.failed == 0, "{} demo takes failed to post-process", report.failed);
    Ok(())
}

fn report_voxels(
    label: &str,
    v: &scene_cmd::Voxelized,
    written: &mut Vec<(PathBuf, &'static str)>,
) {
    println!(
        "[voxels] {label}: current grid {} occupied, predictive grid {} occupied (of 32768)",
        v.dual.current.count(),
        v.dual.predictive.count()
    );
    written.push((v.npy.clone(), "dual voxel grids, uint8 (2, 32, 32, 32)"));
    written.push((v.slices_png.clone(), "their height slices"));
    written.push((v.top_png.clone(), "top-down map with both grid boxes"));
}

fn display_rel(path: &Path, base: &Path) -> String {
    path.strip_prefix(base).unwrap_or(path).display().to_string()
}

/// Where the demo walk starts: in front of the bed, else near the middle of one wall.
fn walk_start(scene: &Scene) -> [f32; 2] {
    let bed_stand = scene
        .spec
        .objects
        .iter()
        .filter(|o| o.category == "bed")
        .flat_map(|o| o.interactions.iter().flat_map(|i| i.anchors.iter()))
        .find(|a| a.kind == AnchorKind::Stand);
    match bed_stand {
        Some(a) => [a.position[0], a.position[2]],
        None => {
            let b = scene.bounds();
            [0.5 * (b.min[0] + b.max[0]), b.max[2] - 0.6]
        }
    }
}

/// The object to sit on: the first sofa, else the first object that offers sitting.
fn seat_object(scene: &Scene) -> Result<&lingo_scene::SceneObject> {
    let sits = |o: &&lingo_scene::SceneObject| {
        o.interactions.iter().any(|i| i.affordance == Affordance::Sit)
    };
    let objects = &scene.spec.objects;
    objects
        .iter()
        .filter(sits)
        .find(|o| o.category == "sofa")
        .or_else(|| objects.iter().find(sits))
        .context("the demo scene has no sofa or other object to sit on")
}

/// The first seat: pelvis anchor, its heading, and a point 0.6 m in front of it to walk to.
fn sofa_seat(scene: &Scene) -> Result<([f32; 3], f32, [f32; 3])> {
    let sofa = seat_object(scene)?;
    let seat = sofa
        .anchors(Affordance::Sit, AnchorKind::Pelvis)
        .next()
        .with_context(|| format!("object '{}' offers sitting but has no pelvis anchor", sofa.id))?;
    let heading = seat.heading_deg.unwrap_or(0.0);
    let (s, c) = heading.to_radians().sin_cos();
    let approach = [seat.position[0] + 0.6 * s, 0.0, seat.position[2] + 0.6 * c];
    Ok((seat.position, heading, approach))
}

fn sofa_center(scene: &Scene) -> Result<[f32; 3]> {
    Ok(seat_object(scene)?.aabb.center())
}

/// Poses the body seated (hips and knees bent 90°) with its pelvis on `seat`, facing
/// `heading_deg`, and writes it as a GLB in the scene's world frame.
fn write_seated_body(
    model: &BodyModel,
    seat: [f32; 3],
    floor_y: f32,
    heading_deg: f32,
    out: &Path,
) -> Result<()> {
    let mut pose = vec![0.0f64; lingo_body::POSE_LEN];
    let half_pi = std::f64::consts::FRAC_PI_2;
    pose[1] = f64::from(heading_deg).to_radians(); // root yaw about +Y
    for hip in [1, 2] {
        pose[3 * hip] = -half_pi; // thighs forward
    }
    for knee in [4, 5] {
        pose[3 * knee] = half_pi; // shins down again
    }
    for (shoulder, sign) in [(16, -1.0), (17, 1.0)] {
        pose[3 * shoulder + 2] = sign * 1.2; // arms down from the T-pose
    }
    let pelvis_rest = model.rest_joints()[0];
    let trans = [
        f64::from(seat[0]) - pelvis_rest[0],
        f64::from(seat[1]) - pelvis_rest[1],
        f64::from(seat[2]) - pelvis_rest[2],
    ];
    let posed = model
        .skin(&BodyParams { betas: &[], pose: &pose, trans })
        .context("posing the built-in body")?;
    // Seat heights and leg lengths differ: lift the body so that no foot goes through the floor.
    let lowest = posed.vertices.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
    let lift = (f64::from(floor_y) - lowest).max(0.0);
    let body = TriMesh::new(
        "body",
        posed.vertices.iter().map(|v| [v[0] as f32, (v[1] + lift) as f32, v[2] as f32]).collect(),
        model.faces().to_vec(),
    );
    lingo_scene::glb::write_glb(out, &[(body, [0.85, 0.55, 0.4, 1.0])])
        .with_context(|| format!("writing {}", out.display()))
}

/// Runs the capture daemon on the simulated actor (markers and headset, unpaced) for ten
/// seconds of the seed-7 plan in `scene`, with one automatic take in which the simulated
/// controller advances each instruction when the actor starts it; returns the take's
/// directory and how many instructions were shown.
fn record_demo_take(takes: &Path, scene: &str) -> Result<(PathBuf, usize)> {
    let cfg = lingo_capture::daemon::DaemonConfig {
        takes_dir: takes.to_path_buf(),
        markers: format!("sim:{scene}"),
        headset: "sim".into(),
        synthetic_seconds: Some(10.0),
        replay_speed: "max".into(),
        sim_seed: 7,
        auto_take: Some("demo".into()),
        exit_when_sources_end: true,
        sim_auto_advance: true,
        ..Default::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let report = runtime.block_on(async {
        let daemon = lingo_capture::daemon::Daemon::start(cfg).await?;
        daemon.run(std::future::pending::<()>()).await
    })?;
    let take = report
        .takes
        .last()
        .map(|t| t.dir.clone())
        .context("the capture daemon finished without recording a take")?;
    let events = lingo_capture::take::TakeReader::open(&take)
        .and_then(|r| r.events())
        .with_context(|| format!("reading the events of {}", take.display()))?;
    let shown = events
        .iter()
        .filter(|e| matches!(e.kind, lingo_schemas::EventKind::InstructionShown(_)))
        .count();
    Ok((take, shown))
}
