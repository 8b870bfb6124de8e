//! `lingo eval --protocol interaction`: the store's held-out clips (the run's own validation
//! split) performed from their texts in their scenes, and the distribution figures of those
//! motions, of the held-out clips themselves and of the retrieval baseline on the
//! evaluator's features, each as mean ± 1.96 sd / sqrt(n) over replications.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result, bail};
use lingo_eval::distribution::multimodality;
use lingo_eval::evaluator::EvaluatorRun;
use lingo_eval::interaction::{
    DIVERSITY_PAIRS, DistFigures, dist_figures, embed_texts, nearest_text, synthesize_clip,
};
use lingo_eval::protocol::mean_ci;
use lingo_eval::store_clips::{StoreClip, StoreClips, held_out_split, open_store};
use lingo_planner::rng::SplitMix64;
use lingo_synth::{Frame, SceneView, Synthesizer};
use serde::Serialize;

use crate::eval_cmd::{EvalArgs, Figure, Prepared};

/// One row of the interaction table: the figures of one set of motions.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What the motions are.
    pub name: String,
    /// (metric, figure), in the table's order.
    pub figures: Vec<(String, Figure)>,
}

/// The interaction protocol's summary.
#[derive(Debug, Clone, Serialize)]
pub struct InteractionSummary {
    /// Held-out clips compared.
    pub held_out: usize,
    /// Clips the evaluator and the retrieval baseline could draw from.
    pub training_clips: usize,
    /// Replications of the synthesis.
    pub replications: usize,
    /// The evaluator's directory.
    pub evaluator: String,
    /// Model, held-out clips, retrieval baseline.
    pub rows: Vec<Row>,
    /// Per replication, the model's figures.
    pub per_replication: Vec<DistFigures>,
    /// Things the reader should know (figures left out for a small set, ...).
    pub notes: Vec<String>,
}

/// The figures' names, in the table's order.
pub const METRICS: [&str; 9] = [
    "fid",
    "diversity",
    "multimodality",
    "r_precision_top1",
    "r_precision_top2",
    "r_precision_top3",
    "precision",
    "recall",
    "f1",
];

/// A metric's value in one replication's figures.
fn value(f: &DistFigures, metric: &str) -> Option<f64> {
    let r = f.r_precision;
    let p = f.precision_recall_f1;
    match metric {
        "fid" => f.fid,
        "diversity" => f.diversity,
        "r_precision_top1" => r.map(|v| v[0]),
        "r_precision_top2" => r.map(|v| v[1]),
        "r_precision_top3" => r.map(|v| v[2]),
        "precision" => p.map(|v| v[0]),
        "recall" => p.map(|v| v[1]),
        "f1" => p.map(|v| v[2]),
        _ => None,
    }
}

/// A row of figures over replications, with multimodality when given.
fn row(name: &str, reps: &[DistFigures], mm: Option<f64>) -> Row {
    let figures = METRICS
        .iter()
        .filter_map(|&m| {
            let v: Vec<f64> = if m == "multimodality" {
                mm.into_iter().collect()
            } else {
                reps.iter().filter_map(|f| value(f, m)).collect()
            };
            (!v.is_empty()).then(|| {
                let (mean, ci95) = mean_ci(&v);
                (m.to_string(), Figure { mean, ci95, n: v.len() })
            })
        })
        .collect();
    Row { name: name.into(), figures }
}

/// The evaluator, refusing one that was trained on any of the held-out clips.
fn evaluator(path: &Path, held: &BTreeSet<String>) -> Result<EvaluatorRun> {
    let ev = EvaluatorRun::load(path, &lingo_model::burn::tensor::Device::flex())
        .with_context(|| format!("loading the evaluator {}", path.display()))?;
    let seen: Vec<&String> = ev.training.clips.iter().filter(|c| held.contains(*c)).collect();
    if let Some(first) = seen.first() {
        bail!(
            "{}: the evaluator was trained on {} of the run's held-out clips (first: {first}); train it with `lingo train-evaluator --split RUN` so the held-out clips stay unseen",
            path.display(),
            seen.len()
        );
    }
    Ok(ev)
}

/// Motions of the held-out clips synthesized once per replication: `[rep][clip]`.
fn synthesize_all(
    args: &EvalArgs,
    scenes: &[Prepared],
    synth: &mut Synthesizer,
    held: &[&StoreClip],
) -> Result<Vec<Vec<Vec<Frame>>>> {
    let bar = indicatif::ProgressBar::new((held.len() * args.replications) as u64);
    bar.set_message("Interaction");
    let mut reps = Vec::new();
    for r in 0..args.replications {
        let mut motions = Vec::new();
        for (i, c) in held.iter().enumerate() {
            let Some(s) = scenes.iter().find(|s| s.scene.id == c.row.scene_id) else {
                bail!(
                    "held-out clip {}: its scene '{}' is not in the store",
                    c.row.clip_id,
                    c.row.scene_id
                );
            };
            let view = SceneView { id: &s.scene.id, grid: &s.grid, walkable: &s.walkable };
            let seed =
                args.seed.wrapping_add(r as u64).wrapping_mul(1_000_003).wrapping_add(i as u64);
            motions.push(synthesize_clip(synth, &view, c, seed)?);
            bar.inc(1);
        }
        reps.push(motions);
    }
    bar.finish_and_clear();
    Ok(reps)
}

/// Features of a list of motions.
fn features(ev: &EvaluatorRun, motions: &[&[Frame]]) -> Result<Vec<Vec<f64>>> {
    Ok(ev.motion_features(motions)?)
}

/// Runs the interaction protocol with `synth`'s run on the store's held-out clips.
pub fn run_interaction(
    args: &EvalArgs,
    scenes: &[Prepared],
    synth: &mut Synthesizer,
) -> Result<InteractionSummary> {
    let Some(eval_dir) = &args.evaluator else {
        bail!("--protocol interaction needs --evaluator EVAL (written by lingo train-evaluator)");
    };
    let store = open_store(&args.store)?;
    let split = held_out_split(&store, &synth.run().config, &args.store)?;
    let ev = evaluator(eval_dir, &split.held_out)?;
    let all = StoreClips::read(&store, &args.store)?;
    let held: Vec<&StoreClip> =
        all.clips.iter().filter(|c| split.held_out.contains(&c.row.clip_id)).take(args.n).collect();
    let train: Vec<&StoreClip> =
        all.clips.iter().filter(|c| split.train.contains(&c.row.clip_id)).collect();
    if held.len() < 2 {
        bail!(
            "{}: the interaction protocol has no valid pairs: {} held-out clip(s) with motion and text, and FID needs at least 2",
            args.store.display(),
            held.len()
        );
    }
    let vecs = embed_texts(ev.config.text_encoder, &all.texts, &ev.device)?;
    let first = |c: &StoreClip| vecs[c.texts[0]].clone();
    let texts = ev.text_features(&held.iter().map(|&c| first(c)).collect::<Vec<_>>());
    let real = features(&ev, &held.iter().map(|c| c.motion.as_slice()).collect::<Vec<_>>())?;
    let mut rng = SplitMix64(args.seed ^ 0x1a7e);
    let generated = synthesize_all(args, scenes, synth, &held)?;
    let mut per_rep = Vec::new();
    let mut by_clip: Vec<Vec<Vec<f64>>> = vec![Vec::new(); held.len()];
    for motions in &generated {
        let g = features(&ev, &motions.iter().map(Vec::as_slice).collect::<Vec<_>>())?;
        per_rep.push(dist_figures(&real, &g, &texts, &mut rng));
        for (k, v) in g.into_iter().enumerate() {
            by_clip[k].push(v);
        }
    }
    let mm = (args.replications >= 2)
        .then(|| multimodality(&by_clip, DIVERSITY_PAIRS, &mut rng).ok())
        .flatten();
    let truth = dist_figures(&real, &real, &texts, &mut rng);
    let mut rows =
        vec![row("this run", &per_rep, mm), row("held-out clips (ground truth)", &[truth], None)];
    let train_texts: Vec<Vec<f32>> = train.iter().map(|&c| first(c)).collect();
    if let Some(pick) =
        nearest_text(&held.iter().map(|&c| first(c)).collect::<Vec<_>>(), &train_texts)
    {
        let m: Vec<&[Frame]> = pick.iter().map(|&i| train[i].motion.as_slice()).collect();
        let r = dist_figures(&real, &features(&ev, &m)?, &texts, &mut rng);
        rows.push(row("retrieval (training clip of the nearest text)", &[r], None));
    }
    let mut notes = Vec::new();
    if held.len() <= lingo_eval::interaction::PR_K {
        notes.push(format!(
            "precision/recall need more than {} held-out clips; {} here",
            lingo_eval::interaction::PR_K,
            held.len()
        ));
    }
    if args.replications < 2 {
        notes.push("multimodality needs at least 2 replications".into());
    }
    Ok(InteractionSummary {
        held_out: held.len(),
        training_clips: train.len(),
        replications: args.replications,
        evaluator: eval_dir.display().to_string(),
        rows,
        per_replication: per_rep,
        notes,
    })
}

/// The interaction section of report.md.
pub fn markdown(s: &InteractionSummary) -> String {
    let mut md = format!(
        "\n## Interaction ({} held-out clips x {} replications; evaluator `{}`)\n\n| metric |",
        s.held_out, s.replications, s.evaluator
    );
    for r in &s.rows {
        md.push_str(&format!(" {} |", r.name));
    }
    md.push_str(" paper (LINGO; other data) |\n|---|");
    md.push_str(&"---|".repeat(s.rows.len() + 1));
    md.push('\n');
    for m in METRICS {
        md.push_str(&format!("| {m} |"));
        for r in &s.rows {
            let cell = r.figures.iter().find(|f| f.0 == m).map_or("-".to_string(), |f| f.1.cell());
            md.push_str(&format!(" {cell} |"));
        }
        md.push_str(if m == "fid" { " 2.048 |\n" } else { " - |\n" });
    }
    for n in &s.notes {
        md.push_str(&format!("\nNote: {n}.\n"));
    }
    md
}

/// Bars of the interaction figures for metrics.png: per metric, one bar per row.
pub fn bars(s: &InteractionSummary) -> Vec<(String, Vec<lingo_eval::plots::Bar>)> {
    let short = ["run", "truth", "retrieval"];
    METRICS
        .iter()
        .map(|&m| {
            let b = s
                .rows
                .iter()
                .zip(short)
                .filter_map(|(r, label)| {
                    r.figures
                        .iter()
                        .find(|f| f.0 == m)
                        .map(|f| (label.to_string(), f.1.mean, f.1.ci95))
                })
                .collect();
            (format!("interaction {m}"), b)
        })
        .collect()
}
