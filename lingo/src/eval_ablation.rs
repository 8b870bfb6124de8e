//! `lingo eval --ablations` and `--ablation NAME=RUN`: the model config's switches (no frame
//! embedding, flattened voxel, single voxel grid) trained at the checkpoint's size, steps,
//! batch and seed on the same store (or taken as given runs), scored by the same protocols
//! and reported beside the full model, as the paper's Tables 2 and 3 do.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use lingo_model::config::SceneEncoderKind;
use lingo_model::{DeviceKind, ModelConfig};
use serde::Serialize;

use crate::eval_cmd::{EvalArgs, Evaluated, Figure, Prepared, Summary, evaluate};
use crate::eval_interaction::InteractionSummary;

/// The ablations of the paper, by name, and the switch each flips.
pub const SWITCHES: [(&str, &str); 3] = [
    ("no_frame_embedding", "text.frame_embedding = false"),
    ("flat_voxel", "scene.encoder = flat"),
    ("single_voxel", "scene.dual = false"),
];

/// `cfg` with the switch `name` flipped; `None` for a name that is no switch.
pub fn ablated(cfg: &ModelConfig, name: &str) -> Option<ModelConfig> {
    let mut c = cfg.clone();
    match name {
        "no_frame_embedding" => c.text.frame_embedding = false,
        "flat_voxel" => c.scene.encoder = SceneEncoderKind::Flat,
        "single_voxel" => c.scene.dual = false,
        _ => return None,
    }
    c.name = format!("{}-{name}", cfg.name);
    Some(c)
}

/// One ablation's run and scores.
#[derive(Debug, Clone, Serialize)]
pub struct Ablation {
    /// Its name.
    pub name: String,
    /// The run directory.
    pub run: PathBuf,
    /// Trained by this evaluation (rather than given).
    pub trained_here: bool,
    /// The scene protocols' summaries.
    pub summaries: Vec<Summary>,
    /// The interaction summary, when it ran.
    pub interaction: Option<InteractionSummary>,
}

/// The checkpoint's steps and seed (state.json) and batch (the last step of metrics.jsonl).
fn run_facts(dir: &Path, cfg: &ModelConfig) -> (usize, u64, usize) {
    let state: Option<serde_json::Value> = std::fs::read_to_string(dir.join("state.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let steps = state.as_ref().and_then(|s| s["step"].as_u64()).unwrap_or(cfg.train.steps as u64);
    let seed = state.as_ref().and_then(|s| s["seed"].as_u64()).unwrap_or(0);
    let batch = std::fs::read_to_string(dir.join("metrics.jsonl"))
        .ok()
        .and_then(|t| {
            t.lines().rev().find_map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).ok()?;
                let (w, s) = (v["windows_per_s"].as_f64()?, v["steps_per_s"].as_f64()?);
                (s > 0.0).then(|| (w / s).round() as usize)
            })
        })
        .unwrap_or(cfg.train.batch);
    (steps as usize, seed, batch.max(1))
}

/// Trains ablation `name` of the checkpoint into REPORT/ablations/NAME.
fn train_ablation(args: &EvalArgs, name: &str) -> Result<PathBuf> {
    let cpath = args.checkpoint.join(lingo_model::checkpoint::files::CONFIG);
    let cfg = ModelConfig::load(&cpath).with_context(|| format!("{}", cpath.display()))?;
    let Some(config) = ablated(&cfg, name) else { bail!("'{name}' is no ablation") };
    let (steps, seed, batch) = run_facts(&args.checkpoint, &cfg);
    let steps = args.ablation_steps.unwrap_or(steps);
    let out = args.out.join("ablations").join(name);
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("clearing {}", out.display()))?;
    }
    eprintln!("training ablation {name} ({steps} steps, batch {batch}, seed {seed})");
    let opts = lingo_train::TrainOptions {
        store: args.store.clone(),
        config,
        config_given: true,
        out: out.clone(),
        steps: Some(steps),
        batch: Some(batch),
        seed,
        device: DeviceKind::Cpu,
        resume: false,
        progress: true,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        stop: Arc::new(AtomicBool::new(false)),
        text_fallback: true,
        // The store as given: ablations compare against a checkpoint trained on the same store.
        sources: Vec::new(),
    };
    lingo_train::train(&opts).with_context(|| format!("training ablation {name}"))?;
    Ok(out)
}

/// The given `--ablation NAME=RUN` pairs.
fn given(args: &EvalArgs) -> Result<Vec<(String, PathBuf)>> {
    args.ablation
        .iter()
        .map(|a| match a.split_once('=') {
            Some((n, r)) if !n.is_empty() && !r.is_empty() => Ok((n.to_string(), PathBuf::from(r))),
            _ => bail!("--ablation {a}: expected NAME=RUN (e.g. flat_voxel=runs/flat)"),
        })
        .collect()
}

/// Every ablation asked for, trained where not given, each scored like the full model.
pub fn run_ablations(args: &EvalArgs, scenes: &[Prepared]) -> Result<Vec<Ablation>> {
    let mut runs: Vec<(String, PathBuf, bool)> =
        given(args)?.into_iter().map(|(n, r)| (n, r, false)).collect();
    if args.ablations {
        for (name, _) in SWITCHES {
            if !runs.iter().any(|r| r.0 == name) {
                runs.push((name.to_string(), train_ablation(args, name)?, true));
            }
        }
    }
    runs.into_iter()
        .map(|(name, run, trained_here)| {
            let e = evaluate(args, scenes, &run)
                .with_context(|| format!("ablation {name} ({})", run.display()))?;
            Ok(Ablation {
                name,
                run,
                trained_here,
                summaries: e.summaries,
                interaction: e.interaction,
            })
        })
        .collect()
}

/// The cell of `metric` among `figures`, "-" when absent.
fn cell(figures: &[(String, Figure)], metric: &str) -> String {
    figures.iter().find(|f| f.0 == metric).map_or("-".into(), |f| f.1.cell())
}

/// A table of `rows` (name, figures) over `metrics`.
fn table(title: &str, metrics: &[&str], rows: &[(String, &[(String, Figure)])]) -> String {
    let mut md = format!("\n### {title}\n\n| variant | {} |\n|---|", metrics.join(" | "));
    md.push_str(&"---|".repeat(metrics.len()));
    md.push('\n');
    for (name, figures) in rows {
        let cells: Vec<String> = metrics.iter().map(|m| cell(figures, m)).collect();
        md.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
    md
}

/// The ablation section of report.md (empty without ablations).
pub fn markdown(ablations: &[Ablation], main: &Evaluated) -> String {
    if ablations.is_empty() {
        return String::new();
    }
    let mut md = String::from("\n## Ablations (as the paper's Tables 2 and 3)\n");
    for a in ablations {
        let how = if a.trained_here { "trained here" } else { "given" };
        md.push_str(&format!("\n- {}: `{}` ({how})", a.name, a.run.display()));
    }
    md.push('\n');
    let scene_metrics =
        ["pene_mean", "pene_max", "foot_sliding_m_s", "error_m", "success_pct", "time_s"];
    for s in &main.summaries {
        let mut rows = vec![("full model".to_string(), s.figures.as_slice())];
        for a in ablations {
            if let Some(t) = a.summaries.iter().find(|t| t.protocol == s.protocol) {
                rows.push((a.name.clone(), t.figures.as_slice()));
            }
        }
        md.push_str(&table(&format!("{:?}", s.protocol), &scene_metrics, &rows));
    }
    if let Some(i) = &main.interaction {
        let metrics =
            ["fid", "diversity", "multimodality", "r_precision_top1", "r_precision_top3", "f1"];
        let mut rows = vec![("full model".to_string(), i.rows[0].figures.as_slice())];
        for a in ablations {
            if let Some(t) = &a.interaction {
                rows.push((a.name.clone(), t.rows[0].figures.as_slice()));
            }
        }
        md.push_str(&table("Interaction", &metrics, &rows));
    }
    md
}
