//! `lingo`: the one command line for the lingo pipeline.
//!
//! Each job of the pipeline is a subcommand. Jobs that later work fills are listed, say so in
//! their help, and exit with an error when run, so that nothing pretends to work.

mod bench;
mod bench_corpus;
mod bench_synth;
mod bench_train;
#[cfg(feature = "vicon")]
mod bench_vicon;
mod body_cmd;
mod capture_cmd;
mod console_cmd;
mod corpus_cmd;
mod demo;
mod eval_ablation;
mod eval_cmd;
mod eval_interaction;
mod files;
mod import_cmd;
mod layout_cmd;
mod machine;
mod plan_cmd;
mod postprocess_cmd;
mod scene_cmd;
mod synth_cmd;
mod train_cmd;
mod train_evaluator_cmd;
mod vicon_emu_cmd;

use std::process::ExitCode;

/// mimalloc: the model's per-step tensors are reused instead of page-faulted in anew.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use clap::{Parser, Subcommand};

/// lingo: VR-assisted VICON capture, an SMPL-X dataset with language, and LINGO motion synthesis.
///
/// Scenes are given as SCENE: the name of a built-in room (see `lingo scene list`) or a path
/// to a .glb/.gltf/.obj file with its interaction spec beside it as `<stem>.spec.json`.
/// World frame everywhere: right-handed, Y up, metres; headings in degrees about +Y, 0 = +Z.
#[derive(Debug, Parser)]
#[command(name = "lingo", version, propagate_version = true, max_term_width = 100)]
struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run every step that exists so far on built-in defaults and print where the outputs are.
    Demo(demo::DemoArgs),
    /// The SMPL-X body: inspect a model, export the built-in default body.
    #[command(subcommand)]
    Body(body_cmd::BodyCommand),
    /// Scenes: list built-in rooms, inspect one, voxelize around a body, plan a walk, compose rooms.
    #[command(subcommand)]
    Scene(scene_cmd::SceneCommand),
    /// Benchmarks: print one JSON line per figure (value, unit, target, machine).
    Bench(bench::BenchArgs),
    /// The capture daemon (sources + recorder + console server) and the tools around takes:
    /// serve, repair, replay, validate.
    #[command(subcommand)]
    Capture(capture_cmd::CaptureCommand),
    /// Serve a VICON DataStream emulator (the real SDK connects to it) from a take, a C3D or
    /// CSM file or the synthetic stream, with injected occlusions, drops, latency, disconnects.
    ViconEmu(vicon_emu_cmd::ViconEmuArgs),
    /// Plan instruction sequences (Markov chain, balanced motion types) or decompose a complex
    /// instruction into stages.
    Plan(plan_cmd::PlanArgs),
    /// The actor, controller and assistant consoles (windows), their screenshots, and a
    /// whole simulated session with the three consoles on one machine.
    Console(console_cmd::ConsoleArgs),
    /// Marker layouts: place an unknown marker set on the body from a take (`layout fit`),
    /// for `lingo postprocess --layout FILE`.
    #[command(subcommand)]
    Layout(layout_cmd::LayoutCommand),
    /// Turn raw takes into the Parquet store: marker clean-up, body fit, objects, clips,
    /// paraphrases, mirroring (idempotent, resumable, sharded).
    Postprocess(postprocess_cmd::PostprocessArgs),
    /// A simulated training corpus: the built-in rooms plus K random composed rooms, the
    /// simulated actor's seeded plans recorded through the daemon, post-processed into a store.
    Corpus(corpus_cmd::CorpusArgs),
    /// Import datasets into the store: the LINGO release, AMASS npz (with HumanML3D texts),
    /// BVH files; a bad file is reported and the others imported.
    #[command(subcommand)]
    Import(import_cmd::ImportCommand),
    /// Train the motion diffusion model and its stage scheduler from a store (CPU, or GPU
    /// with the `vulkan` feature): checkpoints, metrics, loss plot, exact --resume.
    Train(train_cmd::TrainArgs),
    /// Train the contrastive text-motion evaluator (motion encoder against the frozen MiniLM
    /// text embedding, InfoNCE) whose features `lingo eval --protocol interaction` compares.
    TrainEvaluator(train_evaluator_cmd::TrainEvaluatorArgs),
    /// Synthesize multi-stage motion in a scene from a text instruction with a trained run:
    /// glTF, BVH, AMASS npz, Parquet, preview and report.
    Synth(synth_cmd::SynthArgs),
    /// Score a trained run by the paper's locomotion, reaching and interaction protocols in a
    /// store's scenes: penetration, foot sliding, goal error, success and time, and the
    /// distribution metrics (FID, R-precision, ...) on held-out clips, with intervals.
    Eval(eval_cmd::EvalArgs),
}

fn init_tracing(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(cli.verbose);
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Body(cmd) => body_cmd::run(cmd),
        Command::Scene(cmd) => scene_cmd::run(cmd),
        Command::Bench(args) => bench::run(&args),
        Command::Capture(cmd) => capture_cmd::run(cmd),
        Command::ViconEmu(args) => vicon_emu_cmd::run(&args),
        Command::Plan(args) => plan_cmd::run(&args),
        Command::Console(args) => console_cmd::run(&args),
        Command::Layout(cmd) => layout_cmd::run(cmd),
        Command::Postprocess(args) => postprocess_cmd::run(&args),
        Command::Corpus(args) => corpus_cmd::run(&args),
        Command::Import(cmd) => import_cmd::run(cmd),
        Command::Train(args) => train_cmd::run(&args),
        Command::TrainEvaluator(args) => train_evaluator_cmd::run(&args),
        Command::Synth(args) => synth_cmd::run(&args),
        Command::Eval(args) => eval_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
