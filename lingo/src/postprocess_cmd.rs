//! `lingo postprocess`: raw takes → the Parquet store (see `postprocess/STORE.md`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lingo_body::MarkerLayout;
use lingo_postprocess::pipeline::{
    LayoutChoice, MarkerFitter, Pipeline, RunReport, Settings, Shard,
};
use lingo_postprocess::text::TextConfig;

/// Arguments of `lingo postprocess`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo postprocess --takes takes --out store\n  \
    lingo postprocess --takes /data/takes --out /data/store --jobs 2 --shard 0/4 --report shard0.json\n\n\
    Each take is written atomically; a rerun skips takes whose inputs (content hash) and settings \
    are unchanged, so an interrupted run is resumed by running it again. A bad take is reported \
    and skipped; the exit status is 1 when any take failed.\n\
    Paraphrases come from rules by default; with --chat they come from the OpenAI-compatible \
    endpoint in LINGO_CHAT_URL (LINGO_CHAT_MODEL, LINGO_CHAT_API_KEY), validated and cached in \
    STORE/_cache/paraphrases.json.")]
pub struct PostprocessArgs {
    /// Folder of takes (each a subfolder with take.json and Arrow IPC segments).
    #[arg(long)]
    pub takes: PathBuf,
    /// The store to write (created if missing; existing takes are kept or updated).
    #[arg(long)]
    pub out: PathBuf,
    /// Takes processed in parallel (threads).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Only shard I of N (0-based): take k of the sorted take list belongs to shard k mod N.
    #[arg(long, default_value = "0/1", value_name = "I/N")]
    pub shard: String,
    /// An official SMPL-X model file (.npz) to fit instead of the built-in body.
    #[arg(long, value_name = "FILE")]
    pub body_model: Option<PathBuf>,
    /// Where to write the JSON report [default: STORE/_reports/last-run.json].
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Paraphrases per instruction.
    #[arg(long, default_value_t = 4)]
    pub variants: usize,
    /// Ask the chat endpoint of LINGO_CHAT_URL for paraphrases (rules when it fails).
    #[arg(long)]
    pub chat: bool,
    /// Do not write mirrored copies.
    #[arg(long)]
    pub no_mirror: bool,
    /// Marker layout for every take: a shipped layout (builtin, plug-in-gait, mosh-53,
    /// qualisys-sports) or a layout JSON file [default: the layout each take's manifest
    /// names, the built-in one when that is not a shipped layout].
    #[arg(long, value_name = "NAME|FILE")]
    pub layout: Option<String>,
    /// Also write each processed take's fit sheet, STORE/_reports/sheets/TAKE.png.
    #[arg(long)]
    pub sheets: bool,
}

/// Runs `lingo postprocess`.
pub fn run(args: &PostprocessArgs) -> Result<()> {
    let report = process(args, true)?;
    print!("{}", report.table());
    anyhow::ensure!(
        report.failed == 0,
        "{} of {} takes failed (see the table above)",
        report.failed,
        report.takes.len()
    );
    Ok(())
}

/// Processes the takes and writes the JSON report; returns it (used by `lingo demo` too).
pub fn process(args: &PostprocessArgs, progress: bool) -> Result<RunReport> {
    let shard = Shard::parse(&args.shard).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(args.jobs >= 1, "--jobs must be at least 1");
    let chat = if args.chat {
        Some(lingo_planner::chat::ChatConfig::from_env().context("--chat needs LINGO_CHAT_URL")?)
    } else {
        None
    };
    let settings = Settings {
        mirror: !args.no_mirror,
        text: TextConfig {
            variants: args.variants,
            chat_model: chat.as_ref().map(|c| c.model.clone()),
            chat,
        },
        ..Settings::default()
    };
    let layouts = match &args.layout {
        Some(arg) => LayoutChoice::Given(
            MarkerLayout::from_arg(arg).with_context(|| format!("--layout {arg}"))?,
        ),
        None => LayoutChoice::TakeOwn(MarkerLayout::builtin().clone()),
    };
    let (LayoutChoice::Given(layout) | LayoutChoice::TakeOwn(layout)) = &layouts;
    let fitter = MarkerFitter::new(args.body_model.as_deref(), layout.clone(), Default::default())
        .context("loading the body model")?;
    if let LayoutChoice::Given(l) = &layouts {
        // a vertex layout made for another model is refused before any take is read
        l.for_model(fitter.body()).with_context(|| format!("--layout {}", l.name))?;
    }
    let pipeline =
        Pipeline::with_layouts(&args.out, settings, &fitter, layouts).with_sheets(args.sheets);
    let report = pipeline
        .run(&args.takes, shard, args.jobs, progress)
        .with_context(|| format!("post-processing {}", args.takes.display()))?;
    let path =
        args.report.clone().unwrap_or_else(|| args.out.join("_reports").join("last-run.json"));
    write_report(&path, &report)?;
    Ok(report)
}

fn write_report(path: &Path, report: &RunReport) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))
}
