//! `lingo train`: learn the motion diffusion model and its stage scheduler from a store.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use lingo_model::{DeviceKind, ModelConfig};
use lingo_postprocess::store::TakeSource;
use lingo_train::{TrainOptions, TrainSummary};

/// Arguments of `lingo train`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo train --store out/demo/store --config tiny --out runs/tiny --steps 200\n  \
    lingo train --store out/demo/store --out runs/tiny --steps 400 --resume\n  \
    lingo train --store corpus/store --config paper --out runs/paper --device gpu   (vulkan build)\n\n\
    --config is `paper` (the paper's sizes), `tiny` (seconds on a CPU) or a JSON file; a file with \
    \"base\": \"tiny\" overrides only the fields it names (unknown fields are refused). \
    --steps counts all steps of the run, so --resume --steps 400 after 200 trains 200 more; the \
    learning-rate schedule spans the config's train.steps. RUN/ holds config.json, \
    normalisation.json, model.safetensors, ema.safetensors (used for sampling), \
    scheduler.safetensors, metrics.jsonl, loss.png and the resume state. Ctrl-C writes a \
    checkpoint and exits. Text is encoded by all-MiniLM-L6-v2 (scripts/fetch-test-data installs \
    it, or set LINGO_MINILM_DIR); without it the run says so and uses a hashed encoder unless \
    --require-minilm.")]
pub struct TrainArgs {
    /// The store written by `lingo postprocess`.
    #[arg(long)]
    pub store: PathBuf,
    /// paper, tiny, or a JSON config file [default: tiny; on --resume, the run's own].
    #[arg(long)]
    pub config: Option<String>,
    /// The run directory to write (or resume).
    #[arg(long)]
    pub out: PathBuf,
    /// Train until this many steps in all [default: the config's train.steps].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Windows per step [default: the config's train.batch].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Seed of initialisation, batches and noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// cpu (burn's flex backend) or gpu (Vulkan; needs a build with --features vulkan).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu"])]
    pub device: String,
    /// Continue the run in --out exactly where its last checkpoint left it.
    #[arg(long)]
    pub resume: bool,
    /// Fail instead of falling back to the hashed text encoder when MiniLM is missing.
    #[arg(long)]
    pub require_minilm: bool,
    /// Train only on takes from these sources (comma-separated or repeated): sim, capture,
    /// lingo-release, amass, bvh [default: all].
    #[arg(long, value_delimiter = ',', value_parser = parse_source)]
    pub source: Vec<TakeSource>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_source(text: &str) -> Result<TakeSource, String> {
    TakeSource::parse(text).ok_or_else(|| {
        let names: Vec<&str> = TakeSource::ALL.iter().map(|s| s.as_str()).collect();
        format!("unknown source '{text}', expected one of {}", names.join(", "))
    })
}

/// The options for a train run from the arguments.
pub fn options(args: &TrainArgs, progress: bool) -> Result<TrainOptions> {
    let config = ModelConfig::resolve(args.config.as_deref().unwrap_or("tiny"))?;
    let device = if args.device == "gpu" { DeviceKind::Gpu } else { DeviceKind::Cpu };
    Ok(TrainOptions {
        store: args.store.clone(),
        config,
        config_given: args.config.is_some(),
        out: args.out.clone(),
        steps: args.steps,
        batch: args.batch,
        seed: args.seed,
        device,
        resume: args.resume,
        progress,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        stop: Arc::new(AtomicBool::new(false)),
        text_fallback: !args.require_minilm,
        sources: args.source.clone(),
    })
}

/// Runs `lingo train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    let opts = options(args, !args.json)?;
    let stop = opts.stop.clone();
    ctrlc::set_handler(move || {
        if stop.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: writing a checkpoint after this step (Ctrl-C again to quit now)");
    })
    .context("installing the Ctrl-C handler")?;
    let summary = lingo_train::train(&opts)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}

/// A short human summary of a run.
pub fn print_summary(s: &TrainSummary) {
    for n in &s.notes {
        eprintln!("note: {n}");
    }
    let fmt = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    let loss = if s.new_steps == 0 { "-".to_string() } else { format!("{:.4}", s.last_loss) };
    println!(
        "{}: {} steps ({} new, {:.2} steps/s), loss {loss}, validation {} -> {}{}",
        s.run.display(),
        s.steps,
        s.new_steps,
        s.steps_per_s,
        fmt(s.val_before),
        fmt(s.val_after),
        if s.interrupted { " (interrupted; --resume continues)" } else { "" }
    );
    println!(
        "  {} training and {} validation windows{}",
        s.train_windows,
        s.val_windows,
        if s.short_clips > 0 {
            format!(", {} clips shorter than a window skipped", s.short_clips)
        } else {
            String::new()
        }
    );
    for f in lingo_train::checkpoint::listing(&s.run) {
        println!("  {}", f.display());
    }
}
