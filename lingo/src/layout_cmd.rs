//! `lingo layout fit`: an unknown marker set placed on the body automatically, written as a
//! layout JSON that `lingo postprocess --layout FILE` reads (`lingo_postprocess::fit::
//! layout_fit` does the work).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Subcommand;
use lingo_body::{BodyModel, MarkerLayout};
use lingo_postprocess::fit::layout_fit::{
    FittedLayout, LayoutFitConfig, Progress, fit_layout, take_markers,
};

/// Subcommands of `lingo layout`.
#[derive(Debug, Subcommand)]
pub enum LayoutCommand {
    /// Place a take's markers on the body and write the marker layout (JSON).
    ///
    /// Markers whose names a shipped layout knows (case-insensitive, `Subject:` prefix
    /// stripped) anchor a coarse fit of the body; every other marker is put on the body
    /// surface point that follows it best, then refined over rounds of the fitter's offset
    /// calibration with every marker and a new search on the refitted body.
    /// Anchors keep the start layout's places; placed markers are written as joint points
    /// (`joint` + `at`, body/README.md), so the layout fits any body model.
    ///
    /// Workflow: record or import a take of the new marker set (`lingo capture import`),
    /// run `lingo layout fit TAKE --out my-set.json`, check the residual table (a placed
    /// marker with a large residual sits where the body cannot follow it: look at it),
    /// edit the JSON if needed (names, offsets, `joint`/`at`), then fit every take of that
    /// set with `lingo postprocess --takes DIR --out STORE --layout my-set.json`.
    #[command(after_help = "Example:\n  \
        lingo capture import trial01.c3d --out takes\n  \
        lingo layout fit takes/<take-id> --out my-set.json\n  \
        lingo postprocess --takes takes --out store --layout my-set.json")]
    Fit(FitArgs),
}

/// Arguments of `lingo layout fit`.
#[derive(Debug, clap::Args)]
pub struct FitArgs {
    /// The take folder (take.json and its segments).
    pub take: PathBuf,
    /// The layout JSON to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The layout whose names anchor the coarse fit: a shipped layout (builtin, plug-in-gait,
    /// mosh-53, qualisys-sports) or a layout JSON [default: the shipped layout that names the
    /// most of the take's markers].
    #[arg(long, value_name = "NAME|FILE")]
    pub start: Option<String>,
    /// Name written into the layout [default: the file stem of --out].
    #[arg(long)]
    pub name: Option<String>,
    /// An official SMPL-X model file (.npz) to fit instead of the built-in body.
    #[arg(long, value_name = "FILE")]
    pub body_model: Option<PathBuf>,
    /// Frames of the take used (spread over it).
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Skin-to-marker distance of the placed markers, millimetres [default: the anchors'].
    #[arg(long, value_name = "MM")]
    pub offset_mm: Option<f64>,
}

/// Runs a `lingo layout` subcommand.
pub fn run(cmd: LayoutCommand) -> Result<()> {
    match cmd {
        LayoutCommand::Fit(args) => fit(&args),
    }
}

fn fit(args: &FitArgs) -> Result<()> {
    anyhow::ensure!(args.frames >= 1, "--frames must be at least 1");
    let start = match &args.start {
        Some(s) => Some(MarkerLayout::from_arg(s).with_context(|| format!("--start {s}"))?),
        None => None,
    };
    let body =
        BodyModel::load_or_builtin(args.body_model.as_deref()).context("loading the body model")?;
    eprintln!("reading {}", args.take.display());
    let take = take_markers(&args.take)?;
    for w in &take.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("{} markers, {} frames at {} Hz", take.names.len(), take.frames.len(), take.rate_hz);
    let name = args.name.clone().unwrap_or_else(|| {
        args.out.file_stem().map_or("fitted".into(), |s| s.to_string_lossy().into_owned())
    });
    let cfg = LayoutFitConfig {
        start,
        frames: args.frames,
        offset_m: args.offset_mm.map(|mm| mm / 1000.0),
        name,
        ..LayoutFitConfig::default()
    };
    let mut bar: Option<indicatif::ProgressBar> = None;
    let mut progress = |p: Progress| match p {
        Progress::Stage { name, total } => {
            if let Some(b) = bar.take() {
                b.finish();
            }
            bar = Some(stage_bar(total, &name));
        }
        Progress::Step => {
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
    };
    let fitted = fit_layout(&body, &take.take_id, &take.names, &take.frames, &cfg, &mut progress)?;
    if let Some(b) = bar.take() {
        b.finish();
    }
    for w in &fitted.warnings {
        eprintln!("warning: {w}");
    }
    print!("{}", table(&fitted));
    write_layout(&args.out, &fitted.layout)?;
    println!(
        "wrote {} (use it with `lingo postprocess --layout {}`)",
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

fn stage_bar(total: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total as u64);
    let template = format!("{{bar:30}} {{pos}}/{{len}} {what} {{elapsed}}");
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        b.set_style(style);
    }
    b
}

/// The residual table: one row per marker, then the summary.
fn table(f: &FittedLayout) -> String {
    let width = f.markers.iter().map(|m| m.name.len()).max().unwrap_or(4).max(6);
    let mut s =
        format!("{:<width$}  {:<6}  {:>11}  {:>6}\n", "marker", "role", "residual mm", "frames");
    for m in &f.markers {
        let r = m.residual_m.map_or("-".to_string(), |r| format!("{:.1}", r * 1e3));
        s.push_str(&format!(
            "{:<width$}  {:<6}  {r:>11}  {:>6}\n",
            m.name,
            m.role.as_str(),
            m.frames_seen
        ));
    }
    let anchors = f.markers.iter().filter(|m| m.role.as_str() == "anchor").count();
    s.push_str(&format!(
        "start layout '{}': {anchors} anchors, {} placed; {} frames, {} refinement rounds; \
         marker RMS {:.1} mm\n",
        f.start,
        f.markers.len() - anchors,
        f.frames_used,
        f.rounds,
        f.rms_m * 1e3
    ));
    s
}

/// Writes the layout atomically (temporary file, fsync, rename), so that a full disk or a
/// kill leaves either the old file or the whole new one, never a partial layout.
fn write_layout(path: &Path, layout: &MarkerLayout) -> Result<()> {
    // A bare file name lies in the current folder (the folder is synced after the rename).
    let path = match path.parent() {
        Some(d) if d.as_os_str().is_empty() => Path::new(".").join(path),
        _ => path.to_path_buf(),
    };
    lingo_postprocess::store::write_atomic(&path, (layout.to_json() + "\n").as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_layout_is_written_whole_over_an_old_one_with_no_temporary_file_left() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("new").join("layout.json");
        std::fs::create_dir_all(path.parent().expect("a parent")).expect("folder");
        std::fs::write(&path, "old").expect("old file");
        let layout = MarkerLayout::builtin();
        write_layout(&path, layout).expect("written");
        let back = MarkerLayout::load(&path).expect("reads back");
        assert_eq!(back.names(), layout.names());
        let entries = std::fs::read_dir(path.parent().expect("a parent")).expect("list").count();
        assert_eq!(entries, 1, "only layout.json is left");
    }
}
