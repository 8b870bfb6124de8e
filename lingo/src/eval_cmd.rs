//! `lingo eval`: the paper's locomotion, reaching and interaction protocols on a trained run
//! in the scenes of a store, each figure as mean ± 1.96 sd / sqrt(n) over replications,
//! written as report.md, report.json, metrics.png and the locomotion trajectories over each
//! scene's map.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lingo_body::BodyModel;
use lingo_eval::SceneSdf;
use lingo_eval::plots::{Bar, metric_bars, trajectories};
use lingo_eval::protocol::{
    Captured, Protocol, ProtocolScene, Trial, TrialScore, TrialTrack, locomotion_trials, mean_ci,
    reaching_trials, run_trial, score_captured,
};
use lingo_model::{Run, Sampler};
use lingo_planner::rng::SplitMix64;
use lingo_scene::Scene;
use lingo_scene::grid::DEFAULT_CELL;
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_synth::{SceneView, Synthesizer};
use serde::Serialize;

use crate::eval_interaction::{InteractionSummary, markdown, run_interaction};
use crate::machine::Machine;

/// Arguments of `lingo eval`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo eval --checkpoint out/demo/run --store out/demo/store --protocol all --n 20 --replications 2 --out out/eval\n  \
    lingo eval --checkpoint runs/paper --store corpus/store --protocol locomotion --n 100 --replications 5 --ddpm --out out/eval\n\n\
    Locomotion: N start-goal pairs on the walkable floor of the store's scenes, at least 2 m apart, whose \
    straight line crosses furniture; the walk ends within 1 m of the goal or at the stage limit, and succeeds \
    when the pelvis ends within --radius. Reaching: N hand goals (the scenes' pick-up and put-down anchors) \
    from starts 1.5-4 m away; a walk, then a reach, scored by the nearer index finger. Metrics (eval/src/metrics.rs): \
    Pene_%scene (vertex-frames inside the scene), Pene_mean, Pene_max, foot sliding (m/s), final error, \
    success rate and time. The trials are drawn once from --seed; each replication samples them again with \
    another noise seed. Interaction (needs --evaluator, from lingo train-evaluator): the store's held-out clips \
    (the run's own validation split) performed from their texts in their scenes, starting from each clip's first \
    two frames, compared with the held-out clips by FID, diversity, multimodality (over replications), R-precision \
    top 1/2/3 (pool 32) and precision/recall/F1 (k = 3) on the evaluator's features, beside the held-out clips \
    themselves and a retrieval baseline (the training clip whose text embedding is nearest). --protocol all \
    without --evaluator leaves interaction out and says so. --ablations trains the config's switches (no frame \
    embedding, flattened voxel, single voxel grid) at the checkpoint's size, steps, batch and seed and reports \
    them beside the full model, as the paper's Tables 2 and 3; --ablation NAME=RUN takes a trained one instead.")]
pub struct EvalArgs {
    /// The run directory written by `lingo train`.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The store whose scenes (STORE/scenes/<id>/) the trials are drawn in.
    #[arg(long)]
    pub store: PathBuf,
    /// locomotion, reaching, interaction or all.
    #[arg(long, default_value = "all", value_parser = ["locomotion", "reaching", "interaction", "all"])]
    pub protocol: String,
    /// Trials per protocol.
    #[arg(long, default_value_t = 100)]
    pub n: usize,
    /// Replications (noise seeds) of every trial.
    #[arg(long, default_value_t = 5)]
    pub replications: usize,
    /// Seed of the trials; replication r samples with seed SEED + r.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// DDIM steps of sampling.
    #[arg(long, default_value_t = 10, conflicts_with = "ddpm")]
    pub ddim: usize,
    /// Sample with the full DDPM chain instead of DDIM.
    #[arg(long)]
    pub ddpm: bool,
    /// Longest stage, seconds of motion.
    #[arg(long, default_value_t = 10.0)]
    pub stage_limit: f32,
    /// Success radius, metres.
    #[arg(long, default_value_t = 0.2)]
    pub radius: f64,
    /// Report directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The text-motion evaluator directory (lingo train-evaluator) for the interaction protocol.
    #[arg(long)]
    pub evaluator: Option<PathBuf>,
    /// Also train the model config's ablations (no_frame_embedding, flat_voxel, single_voxel)
    /// at the checkpoint's size, steps, batch and seed into REPORT/ablations/, and score them.
    #[arg(long)]
    pub ablations: bool,
    /// An ablation's run given instead of trained, as NAME=RUN (repeatable).
    #[arg(long, value_name = "NAME=RUN")]
    pub ablation: Vec<String>,
    /// Steps of the trained ablations [default: the checkpoint's].
    #[arg(long)]
    pub ablation_steps: Option<usize>,
}

/// A store scene with what the protocols need.
pub(crate) struct Prepared {
    pub(crate) scene: Scene,
    pub(crate) grid: lingo_scene::grid::OccupancyGrid,
    pub(crate) walkable: WalkableMap,
    sdf: SceneSdf,
}

/// The scenes of the store's takes, loaded from STORE/scenes/<id>/.
fn store_scenes(store: &Path) -> Result<Vec<Prepared>> {
    let mpath = store.join("manifest.json");
    let text = std::fs::read_to_string(&mpath).with_context(|| {
        format!("{}: not a store written by lingo postprocess", mpath.display())
    })?;
    let m: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}", mpath.display()))?;
    let mut ids: Vec<String> = m["takes"]
        .as_array()
        .map(|t| t.iter().filter_map(|t| t["scene_id"].as_str().map(str::to_string)).collect())
        .unwrap_or_default();
    ids.sort();
    ids.dedup();
    if ids.is_empty() {
        bail!("{}: the store has no takes, so no scenes to evaluate in", mpath.display());
    }
    ids.iter()
        .map(|id| {
            let dir = store.join("scenes").join(id);
            let scene = Scene::load(&dir.join("scene.glb"), &dir.join("spec.json"))
                .with_context(|| format!("scene '{id}' of the store ({})", dir.display()))?;
            let grid = scene.static_occupancy_grid(DEFAULT_CELL)?;
            let walkable = WalkableMap::from_grid(&grid, WalkableParams::default());
            let sdf = SceneSdf::new(grid.clone(), scene.static_query()?);
            Ok(Prepared { scene, grid, walkable, sdf })
        })
        .collect()
}

/// One protocol's trials, spread round-robin over the scenes: (scene index, trial).
fn trials(p: Protocol, scenes: &[Prepared], n: usize, seed: u64) -> Result<Vec<(usize, Trial)>> {
    let mut rng = SplitMix64(seed ^ 0x5eed);
    let mut out = Vec::new();
    for (k, s) in scenes.iter().enumerate() {
        let share = n / scenes.len() + usize::from(k < n % scenes.len());
        if share == 0 {
            continue;
        }
        let t = match p {
            Protocol::Locomotion => {
                locomotion_trials(&s.walkable, s.grid.floor_y(), share, &mut rng)
            }
            Protocol::Reaching => reaching_trials(&s.scene, &s.walkable, share, &mut rng),
        }
        .with_context(|| format!("{p:?} protocol in scene '{}'", s.scene.id))?;
        out.extend(t.into_iter().map(|t| (k, t)));
    }
    Ok(out)
}

/// A figure over replications: mean, 95% half-width and how many values it averages.
#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Figure {
    pub(crate) mean: f64,
    pub(crate) ci95: f64,
    pub(crate) n: usize,
}

impl Figure {
    /// The report's table cell: "mean ± half-width", or "-" when no value was averaged (a time
    /// when no trial succeeded, precision/recall on too few clips).
    pub(crate) fn cell(&self) -> String {
        if self.n == 0 || !self.mean.is_finite() {
            return "-".to_string();
        }
        format!("{:.3} ± {:.3}", self.mean, self.ci95)
    }
}

/// One protocol's summary.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Summary {
    pub(crate) protocol: Protocol,
    trials: usize,
    replications: usize,
    pub(crate) figures: Vec<(String, Figure)>,
    scores: Vec<Vec<TrialScore>>,
}

/// The per-replication means of each metric, then their mean and interval.
fn summarise(protocol: Protocol, scores: Vec<Vec<TrialScore>>) -> Summary {
    type Get = fn(&TrialScore) -> Option<f64>;
    let metrics: [(&str, Get); 8] = [
        ("pene_vertex_pct", |s| Some(s.pene_vertex_pct)),
        ("pene_frames_pct", |s| Some(s.pene_frames_pct)),
        ("pene_mean", |s| Some(s.pene_mean)),
        ("pene_max", |s| Some(s.pene_max)),
        ("foot_sliding_m_s", |s| Some(s.fs)),
        ("error_m", |s| Some(s.error_m)),
        ("success_pct", |s| Some(100.0 * f64::from(u8::from(s.success)))),
        ("time_s", |s| s.time_s),
    ];
    let figures = metrics
        .iter()
        .map(|(name, get)| {
            let per_rep: Vec<f64> = scores
                .iter()
                .filter_map(|rep| {
                    let v: Vec<f64> = rep.iter().filter_map(get).collect();
                    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
                })
                .collect();
            let (mean, ci95) = mean_ci(&per_rep);
            (name.to_string(), Figure { mean, ci95, n: per_rep.len() })
        })
        .collect();
    Summary {
        protocol,
        trials: scores.first().map_or(0, Vec::len),
        replications: scores.len(),
        figures,
        scores,
    }
}

/// Which protocols `--protocol` names: the scene protocols, and whether interaction runs.
fn chosen(args: &EvalArgs) -> (Vec<Protocol>, bool) {
    match args.protocol.as_str() {
        "locomotion" => (vec![Protocol::Locomotion], false),
        "reaching" => (vec![Protocol::Reaching], false),
        "interaction" => (vec![], true),
        _ => (vec![Protocol::Locomotion, Protocol::Reaching], args.evaluator.is_some()),
    }
}

/// What one checkpoint scored: per scene protocol its summary, the locomotion tracks of the
/// first replication, and the interaction summary when it ran.
pub(crate) struct Evaluated {
    pub(crate) summaries: Vec<Summary>,
    tracks: Vec<Tracked>,
    pub(crate) interaction: Option<InteractionSummary>,
}

/// Loads `checkpoint` (refusing another joint layout) and runs the chosen protocols on it.
pub(crate) fn evaluate(
    args: &EvalArgs,
    scenes: &[Prepared],
    checkpoint: &Path,
) -> Result<Evaluated> {
    let (protocols, interaction) = chosen(args);
    let device = lingo_model::burn::tensor::Device::flex();
    let run = Run::load(checkpoint, &device)
        .with_context(|| format!("loading the run {}", checkpoint.display()))?;
    if run.config.motion.joints != lingo_eval::evaluator::JOINTS {
        bail!(
            "{}: the run has {} joints a frame; the store and the metrics use the 28-joint layout",
            checkpoint.display(),
            run.config.motion.joints
        );
    }
    let sampler = if args.ddpm { Sampler::Ddpm } else { Sampler::Ddim(args.ddim.max(1)) };
    let mut synth = Synthesizer::new(run, device, sampler)?;
    synth.stage_limit_s = args.stage_limit;
    let body = BodyModel::builtin();
    let mut summaries = Vec::new();
    let mut tracks = Vec::new();
    for p in protocols {
        let (summary, t) = run_protocol(args, scenes, &mut synth, body, p)?;
        summaries.push(summary);
        if p == Protocol::Locomotion {
            tracks = t;
        }
    }
    let interaction =
        if interaction { Some(run_interaction(args, scenes, &mut synth)?) } else { None };
    Ok(Evaluated { summaries, tracks, interaction })
}

/// Runs `lingo eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    if args.protocol == "all" && args.evaluator.is_none() {
        eprintln!("note: --protocol all without --evaluator: the interaction protocol is left out");
    }
    if args.n == 0 || args.replications == 0 {
        bail!("--n {} --replications {}: both must be at least 1", args.n, args.replications);
    }
    let scenes = store_scenes(&args.store)?;
    let main = evaluate(args, &scenes, &args.checkpoint)?;
    let ablations = crate::eval_ablation::run_ablations(args, &scenes)?;
    let references = references(args, &scenes, &main.summaries)?;
    write_report(args, &scenes, &main, &references, &ablations)?;
    write_plots(args, &scenes, &main.summaries, &main.tracks, main.interaction.as_ref())
}

/// A trial's scene, the trial and where its body went (first replication).
type Tracked = (usize, Trial, TrialTrack);

/// Every trial of protocol `p`, replicated; the summary and the first replication's tracks.
fn run_protocol(
    args: &EvalArgs,
    scenes: &[Prepared],
    synth: &mut Synthesizer,
    body: &BodyModel,
    p: Protocol,
) -> Result<(Summary, Vec<Tracked>)> {
    let trials = trials(p, scenes, args.n, args.seed)?;
    let bar = indicatif::ProgressBar::new((trials.len() * args.replications) as u64);
    bar.set_message(format!("{p:?}"));
    let (mut reps, mut tracks) = (Vec::new(), Vec::new());
    for r in 0..args.replications {
        let mut scores = Vec::new();
        for (i, (k, t)) in trials.iter().enumerate() {
            let s = &scenes[*k];
            let view = SceneView { id: &s.scene.id, grid: &s.grid, walkable: &s.walkable };
            let ps = ProtocolScene { scene: &s.scene, view, sdf: &s.sdf };
            let seed =
                args.seed.wrapping_add(r as u64).wrapping_mul(1_000_003).wrapping_add(i as u64);
            let (score, track) = run_trial(synth, &ps, body, p, *t, args.radius, seed)?;
            scores.push(score);
            if r == 0 {
                tracks.push((*k, *t, track));
            }
            bar.inc(1);
        }
        reps.push(scores);
    }
    bar.finish_and_clear();
    Ok((summarise(p, reps), tracks))
}

/// REPORT/metrics.png (bars with intervals) and, for locomotion, one
/// REPORT/trajectories_<scene>.png per scene.
fn write_plots(
    args: &EvalArgs,
    scenes: &[Prepared],
    summaries: &[Summary],
    tracks: &[Tracked],
    interaction: Option<&InteractionSummary>,
) -> Result<()> {
    let names: Vec<String> = summaries
        .first()
        .map(|s| s.figures.iter().map(|f| f.0.clone()).collect())
        .unwrap_or_default();
    let mut metrics: Vec<(String, Vec<Bar>)> = names
        .iter()
        .map(|n| {
            let bars = summaries
                .iter()
                .filter_map(|s| {
                    s.figures
                        .iter()
                        .find(|f| &f.0 == n)
                        .map(|f| (format!("{:?}", s.protocol), f.1.mean, f.1.ci95))
                })
                .collect();
            (n.clone(), bars)
        })
        .collect();
    if let Some(i) = interaction {
        metrics.extend(crate::eval_interaction::bars(i));
    }
    let path = args.out.join("metrics.png");
    metric_bars(&path, &metrics)?;
    println!("wrote {}", path.display());
    for (k, s) in scenes.iter().enumerate() {
        let mine: Vec<(Trial, TrialTrack)> =
            tracks.iter().filter(|t| t.0 == k).map(|t| (t.1, t.2.clone())).collect();
        if mine.is_empty() {
            continue;
        }
        let path = args.out.join(format!("trajectories_{}.png", s.scene.id));
        trajectories(&path, &s.grid, &s.walkable, &mine)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Per protocol, the store's own captured clips of that stage (walks for locomotion, grasps
/// for reaching; originals, not mirrors; at most N) scored against their own goals, each
/// clip one value of the interval; `None` when the store has none.
fn references(
    args: &EvalArgs,
    scenes: &[Prepared],
    summaries: &[Summary],
) -> Result<Vec<Option<Summary>>> {
    let store = lingo_postprocess::reader::Store::open(&args.store)
        .with_context(|| format!("opening the store {}", args.store.display()))?;
    let clips =
        store.clips().with_context(|| format!("reading the clips of {}", args.store.display()))?;
    let body = BodyModel::builtin();
    let mut out = Vec::new();
    for s in summaries {
        let stage = match s.protocol {
            Protocol::Locomotion => lingo_schemas::Stage::Locomotion,
            Protocol::Reaching => lingo_schemas::Stage::Grasp,
        };
        let mut scores = Vec::new();
        for c in clips
            .iter()
            .filter(|c| c.stage == stage && !c.mirrored && c.goal.is_some())
            .take(args.n)
        {
            let Some(scene) = scenes.iter().find(|p| p.scene.id == c.scene_id) else { continue };
            let frames =
                store.clip_frames(c).with_context(|| format!("frames of clip {}", c.clip_id))?;
            let captured = Captured {
                id: c.clip_id.clone(),
                betas: frames
                    .first()
                    .map(|f| f.betas.iter().map(|&b| f64::from(b)).collect())
                    .unwrap_or_default(),
                poses: frames
                    .iter()
                    .map(|f| f.poses.iter().map(|&v| f64::from(v)).collect())
                    .collect(),
                trans: frames.iter().map(|f| f.trans.map(f64::from)).collect(),
                goal: c.goal.unwrap_or_default().map(f64::from),
                floor_y: f64::from(scene.grid.floor_y()),
            };
            if captured.poses.len() >= 2 {
                scores.push(vec![score_captured(
                    &scene.sdf,
                    body,
                    s.protocol,
                    &captured,
                    args.radius,
                )?]);
            }
        }
        out.push((!scores.is_empty()).then(|| summarise(s.protocol, scores)));
    }
    Ok(out)
}

/// The paper's figures for the same metrics (LINGO, Tables 1 and 2), for the report.
fn paper_value(p: Protocol, metric: &str) -> Option<f64> {
    match (p, metric) {
        (Protocol::Locomotion, "pene_mean") => Some(0.402),
        (Protocol::Locomotion, "foot_sliding_m_s") => Some(0.432),
        (Protocol::Reaching, "error_m") => Some(0.061),
        (Protocol::Reaching, "time_s") => Some(3.07),
        _ => None,
    }
}

/// Writes REPORT/report.json and REPORT/report.md.
fn write_report(
    args: &EvalArgs,
    scenes: &[Prepared],
    main: &Evaluated,
    references: &[Option<Summary>],
    ablations: &[crate::eval_ablation::Ablation],
) -> Result<()> {
    let (summaries, interaction) = (&main.summaries, main.interaction.as_ref());
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let machine = Machine::detect();
    let scene_ids: Vec<&str> = scenes.iter().map(|s| s.scene.id.as_str()).collect();
    let json = serde_json::json!({
        "checkpoint": args.checkpoint, "store": args.store, "scenes": scene_ids, "seed": args.seed,
        "sampler": if args.ddpm { "ddpm".to_string() } else { format!("ddim{}", args.ddim) },
        "radius_m": args.radius, "stage_limit_s": args.stage_limit, "machine": machine,
        "protocols": summaries, "captured_references": references,
        "interaction": interaction, "ablations": ablations,
    });
    let jpath = args.out.join("report.json");
    std::fs::write(&jpath, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", jpath.display()))?;
    let mut md = format!(
        "# lingo eval\n\ncheckpoint `{}`, store `{}` (scenes: {}), seed {}, {}, radius {} m, stage limit {} s\n\nmachine: {}\n",
        args.checkpoint.display(),
        args.store.display(),
        scene_ids.join(", "),
        args.seed,
        json["sampler"].as_str().unwrap_or(""),
        args.radius,
        args.stage_limit,
        serde_json::to_string(&machine)?,
    );
    for (s, reference) in summaries.iter().zip(references) {
        md.push_str(&format!(
            "\n## {:?} ({} trials x {} replications)\n\n| metric | this run (mean ± 95% CI) | captured clips of the store (reference) | paper (LINGO; other data) |\n|---|---|---|---|\n",
            s.protocol, s.trials, s.replications
        ));
        for (name, f) in &s.figures {
            let paper = paper_value(s.protocol, name).map_or("-".to_string(), |v| format!("{v}"));
            let captured = reference
                .as_ref()
                .and_then(|r| r.figures.iter().find(|g| &g.0 == name))
                .filter(|g| g.1.n > 0 && g.1.mean.is_finite())
                .map_or("-".to_string(), |g| format!("{} (n = {})", g.1.cell(), g.1.n));
            md.push_str(&format!("| {name} | {} | {captured} | {paper} |\n", f.cell()));
        }
    }
    if let Some(i) = interaction {
        md.push_str(&markdown(i));
    } else {
        md.push_str("\n## Interaction\n\nNot run: it needs --evaluator (lingo train-evaluator) and --protocol interaction or all.\n");
    }
    md.push_str(&crate::eval_ablation::markdown(ablations, main));
    md.push_str("\nThe paper's figures come from its own dataset and scenes; only the definitions are shared.\n");
    let mpath = args.out.join("report.md");
    std::fs::write(&mpath, &md).with_context(|| format!("writing {}", mpath.display()))?;
    println!("{md}");
    println!("wrote {} and {}", mpath.display(), jpath.display());
    Ok(())
}
