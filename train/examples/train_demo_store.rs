//! Training on its own, without the CLI: a few steps of the tiny model on a store (the demo's
//! by default). `cargo run --release -p lingo-train --example train_demo_store -- STORE`.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let store = std::env::args().nth(1).unwrap_or_else(|| "out/demo/store".into());
    let out = std::env::temp_dir().join("lingo-train-example");
    let opts = lingo_train::TrainOptions {
        store: store.into(),
        config: lingo_model::ModelConfig::preset("tiny")?,
        config_given: true,
        out: out.clone(),
        steps: Some(30),
        batch: Some(8),
        seed: 0,
        device: lingo_model::DeviceKind::Cpu,
        resume: false,
        progress: true,
        threads: 2,
        stop: Arc::new(AtomicBool::new(false)),
        text_fallback: true,
        sources: Vec::new(),
    };
    let s = lingo_train::train(&opts)?;
    println!(
        "{} steps into {}: validation loss {:?} -> {:?}",
        s.steps,
        out.display(),
        s.val_before,
        s.val_after
    );
    Ok(())
}
