//! `lingo plan`: Markov-chain instruction plans and task decomposition.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use lingo_planner::chat::{ChatConfig, Source, decompose_with};
use lingo_planner::context::PlanContext;
use lingo_planner::{MarkovPlanner, PlanConfig};
use serde::Serialize;

use crate::scene_cmd::resolve;

/// Arguments of `lingo plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Scene: a built-in room name or a scene file.
    #[arg(long, default_value = lingo_scene::builtin::DEFAULT)]
    scene: String,
    /// Number of instructions to plan.
    #[arg(long, default_value_t = 20)]
    count: usize,
    /// Seed of the plan (same seed, same plan).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Decompose this complex instruction into stages instead of planning a sequence
    /// (rules, or the chat endpoint of LINGO_CHAT_URL / LINGO_CHAT_MODEL / LINGO_CHAT_API_KEY).
    #[arg(long, value_name = "TEXT")]
    decompose: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write the JSON to this file (implies --json for the file; a summary is printed).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

#[derive(Serialize)]
struct PlanJson<'a> {
    scene: &'a str,
    seed: u64,
    steps: &'a [lingo_planner::PlanStep],
    stats: &'a lingo_planner::PlanStats,
}

/// Runs `lingo plan`.
pub fn run(args: &PlanArgs) -> Result<()> {
    let scene = resolve(&args.scene)?;
    if let Some(text) = &args.decompose {
        let chat = ChatConfig::from_env();
        let d = decompose_with(text, &scene, chat.as_ref())
            .with_context(|| format!("decomposing '{text}'"))?;
        let source = match &d.source {
            Source::Rules => "rules".to_string(),
            Source::Chat { model } => format!("chat endpoint ({model})"),
        };
        let json = serde_json::to_string_pretty(&d)?;
        if let Some(out) = &args.out {
            std::fs::write(out, &json).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} ({} stages)", out.display(), d.stages.len());
        } else if args.json {
            println!("{json}");
        }
        if !args.json || args.out.is_some() {
            println!("stages by {source}");
            if let Some(why) = &d.fallback_reason {
                println!("fell back to the rules: {why}");
            }
            for s in &d.stages {
                let cat = serde_json::to_value(s.category)?;
                let hand = s.hand.map(|h| format!(", {} hand", h.as_str())).unwrap_or_default();
                let obj = s.object.as_deref().map(|o| format!(", {o}")).unwrap_or_default();
                let goal = s
                    .goal
                    .map(|g| format!(" -> ({:.2}, {:.2}, {:.2})", g[0], g[1], g[2]))
                    .unwrap_or_default();
                println!(
                    "{:>2}. {} [{}{hand}{obj}]{goal}",
                    s.step_id,
                    s.step,
                    cat.as_str().unwrap_or("")
                );
            }
        } else if let Some(why) = &d.fallback_reason {
            eprintln!("fell back to the rules: {why}");
        }
        return Ok(());
    }
    let ctx = Arc::new(PlanContext::new(&scene).context("preparing the scene for planning")?);
    let mut planner = MarkovPlanner::new(ctx, &PlanConfig::with_seed(args.seed))?;
    let steps = planner.plan(args.count);
    let stats = planner.stats();
    let json = serde_json::to_string_pretty(&PlanJson {
        scene: &scene.spec.scene,
        seed: args.seed,
        steps: &steps,
        stats: &stats,
    })?;
    if let Some(out) = &args.out {
        std::fs::write(out, &json).with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {} ({} instructions)", out.display(), steps.len());
    } else if args.json {
        println!("{json}");
        return Ok(());
    }
    for s in &steps {
        let i = &s.instruction;
        let goal = i
            .goal
            .map(|g| format!(" -> ({:.2}, {:.2}, {:.2})", g[0], g[1], g[2]))
            .unwrap_or_default();
        println!("{:>4}. {} [{}]{goal}", i.index, i.text, i.motion_type);
    }
    println!(
        "{} steps; total variation from the target {:.3}, KL {:.3}; not in this scene: {}",
        stats.steps,
        stats.total_variation,
        stats.kl_divergence,
        if stats.infeasible.is_empty() { "-".to_string() } else { stats.infeasible.join(", ") }
    );
    Ok(())
}
