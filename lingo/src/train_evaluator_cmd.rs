//! `lingo train-evaluator`: the contrastive text-motion evaluator whose features the
//! interaction protocol compares, learnt from a store's training clips (those a diffusion run
//! of the given config trains on, so that its held-out clips stay unseen).

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lingo_eval::evaluator::{EvaluatorRun, Training, files};
use lingo_eval::evaluator_train::{EvaluatorOptions, loss_ends, train_evaluator};
use lingo_eval::interaction::embed_texts;
use lingo_eval::store_clips::{StoreClips, open_store};
use lingo_model::ModelConfig;
use lingo_model::burn::tensor::Device;
use lingo_model::config::TextEncoderKind;
use lingo_train::split::clip_split;

/// Arguments of `lingo train-evaluator`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo train-evaluator --store out/demo/store --split out/demo/run --out out/demo/evaluator\n  \
    lingo train-evaluator --store corpus/store --split paper --steps 2000 --out runs/evaluator\n\n\
    A motion encoder (a per-frame layer, two residual temporal convolutions, mean and max pooling) over \
    each clip's 28 joints at 10 fps, canonicalised at its first frame and resampled to 32 frames, and a \
    projection of the frozen all-MiniLM-L6-v2 sentence embedding, trained with a symmetric InfoNCE loss on \
    batches of clips with distinct texts. Only the clips that a run of the --split config trains on are \
    used, so its held-out clips (lingo eval --protocol interaction) stay unseen. EVAL/ holds config.json, \
    training.json, evaluator.safetensors and metrics.jsonl.")]
pub struct TrainEvaluatorArgs {
    /// The store written by `lingo postprocess`.
    #[arg(long)]
    pub store: PathBuf,
    /// The evaluator directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Whose held-out split to honour: a run directory (its config.json), a preset (paper,
    /// tiny) or a config file.
    #[arg(long, default_value = "paper")]
    pub split: String,
    /// Optimisation steps.
    #[arg(long, default_value_t = 400)]
    pub steps: usize,
    /// Clips per batch.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Seed of initialisation, batches and crops.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Fail instead of falling back to the hashed text encoder when MiniLM is missing.
    #[arg(long)]
    pub require_minilm: bool,
}

/// The config whose split is honoured: a run directory's, a preset or a file.
pub fn split_config(name: &str) -> Result<ModelConfig> {
    let run_cfg = Path::new(name).join(lingo_model::checkpoint::files::CONFIG);
    if run_cfg.is_file() {
        return ModelConfig::load(&run_cfg).with_context(|| format!("{}", run_cfg.display()));
    }
    ModelConfig::resolve(name).with_context(|| format!("--split {name}"))
}

/// Embeddings by MiniLM, or the hashed encoder with a note when allowed.
fn texts(
    texts: &[String],
    require: bool,
    notes: &mut Vec<String>,
) -> Result<(TextEncoderKind, Vec<Vec<f32>>)> {
    let device = Device::flex();
    match embed_texts(TextEncoderKind::Minilm, texts, &device) {
        Ok(v) => Ok((TextEncoderKind::Minilm, v)),
        Err(e) if !require => {
            notes.push(format!("{e}; using the hashed text encoder (recorded in config.json)"));
            Ok((TextEncoderKind::Hashed, embed_texts(TextEncoderKind::Hashed, texts, &device)?))
        }
        Err(e) => Err(e.into()),
    }
}

/// Runs `lingo train-evaluator`.
pub fn run(args: &TrainEvaluatorArgs) -> Result<()> {
    if args.steps == 0 || args.batch < 2 {
        bail!(
            "--steps {} --batch {}: steps must be at least 1 and batch at least 2",
            args.steps,
            args.batch
        );
    }
    let store = open_store(&args.store)?;
    let cfg = split_config(&args.split)?;
    let split = clip_split(&store, &cfg)
        .with_context(|| format!("the training split of {}", args.store.display()))?;
    let all = StoreClips::read(&store, &args.store)?;
    let mut notes = Vec::new();
    if split.held_out.is_empty() {
        notes.push(format!(
            "config '{}' holds nothing out of this store: trained on every clip",
            cfg.name
        ));
    }
    let train_ids: BTreeSet<String> = if split.train.is_empty() {
        all.clips.iter().map(|c| c.row.clip_id.clone()).collect()
    } else {
        split.train.clone()
    };
    let clips = all.eval_clips(&train_ids);
    if clips.is_empty() {
        bail!("{}: no clip with motion and text to train the evaluator on", args.store.display());
    }
    let (kind, vecs) = texts(&all.texts, args.require_minilm, &mut notes)?;
    let opts = EvaluatorOptions {
        steps: args.steps,
        batch: args.batch,
        seed: args.seed,
        ..Default::default()
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mpath = args.out.join(files::METRICS);
    let mut metrics = std::io::BufWriter::new(
        std::fs::File::create(&mpath).with_context(|| format!("creating {}", mpath.display()))?,
    );
    let bar = indicatif::ProgressBar::new(args.steps as u64);
    let trained = train_evaluator(&clips, &vecs, kind, &opts, |step, loss| {
        let _ = writeln!(metrics, "{{\"step\":{step},\"loss\":{loss}}}");
        bar.set_position(step as u64);
        bar.set_message(format!("InfoNCE {loss:.3}"));
    })?;
    bar.finish_and_clear();
    metrics.flush().with_context(|| format!("writing {}", mpath.display()))?;
    let (loss_first, loss_last) = loss_ends(&trained.losses);
    let run = EvaluatorRun {
        dir: args.out.clone(),
        config: trained.config,
        training: Training {
            store: args.store.clone(),
            split_config: args.split.clone(),
            clips: clips.iter().map(|c| c.id.clone()).collect(),
            held_out: split.held_out.iter().cloned().collect(),
            steps: args.steps,
            batch: args.batch,
            seed: args.seed,
            loss_first,
            loss_last,
            notes: notes.clone(),
        },
        model: trained.model,
        device: Device::flex(),
    };
    run.save(&args.out)?;
    for n in &notes {
        eprintln!("note: {n}");
    }
    println!(
        "{}: {} steps on {} clips ({} texts, {} held out), InfoNCE {loss_first:.3} -> {loss_last:.3}",
        args.out.display(),
        args.steps,
        clips.len(),
        all.texts.len(),
        split.held_out.len()
    );
    Ok(())
}
