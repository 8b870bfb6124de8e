//! `lingo import`: datasets a lab already has into the store (`postprocess/STORE.md`): the
//! LINGO release, AMASS npz files (with HumanML3D texts) and BVH files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lingo_body::BodyModel;
use lingo_postprocess::import::writer::ImportSettings;
use lingo_postprocess::import::{ImportReport, amass, bvh, file_hash, lingo_release};
use lingo_postprocess::text::TextConfig;

/// The importers.
#[derive(Debug, clap::Subcommand)]
pub enum ImportCommand {
    /// The LINGO dataset release folder (human_pose.npy, ..., Scene/): takes in their scenes,
    /// already mirrored (no mirror is added), scenes as occupancy grids.
    LingoRelease(ReleaseArgs),
    /// An AMASS .npz file or a folder of them: resampled to 30 fps, Z up turned to Y up, scene
    /// `none`; with --texts, HumanML3D's texts/<id>.txt cut the clips.
    Amass(AmassArgs),
    /// A BVH file (CMU joint names) retargeted to the body, scene `none`, one clip.
    Bvh(BvhArgs),
}

/// Options every importer takes.
#[derive(Debug, clap::Args)]
pub struct CommonArgs {
    /// The store to write (created if missing; other takes are kept).
    #[arg(long)]
    pub out: PathBuf,
    /// Where to write the JSON report [default: STORE/_reports/last-import.json].
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Rule paraphrases per clip text that has none from the source.
    #[arg(long, default_value_t = 4)]
    pub variants: usize,
}

/// Arguments of `lingo import lingo-release`.
#[derive(Debug, clap::Args)]
pub struct ReleaseArgs {
    /// The release folder.
    pub dir: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
}

/// Arguments of `lingo import amass`.
#[derive(Debug, clap::Args)]
pub struct AmassArgs {
    /// An AMASS .npz file, or a folder searched for them.
    pub input: PathBuf,
    /// A HumanML3D folder (texts/<id>.txt, `sentence#tokens#start#end` lines).
    #[arg(long, value_name = "HUMANML3D_DIR")]
    pub texts: Option<PathBuf>,
    /// An official SMPL-X model file (.npz) for the joints instead of the built-in body.
    #[arg(long, value_name = "FILE")]
    pub body_model: Option<PathBuf>,
    /// Do not write mirrored copies.
    #[arg(long)]
    pub no_mirror: bool,
    #[command(flatten)]
    common: CommonArgs,
}

/// Arguments of `lingo import bvh`.
#[derive(Debug, clap::Args)]
pub struct BvhArgs {
    /// The BVH file.
    pub file: PathBuf,
    /// The clip's text [default: none].
    #[arg(long, default_value = "")]
    pub text: String,
    /// An official SMPL-X model file (.npz) to retarget to instead of the built-in body.
    #[arg(long, value_name = "FILE")]
    pub body_model: Option<PathBuf>,
    /// Do not write mirrored copies.
    #[arg(long)]
    pub no_mirror: bool,
    #[command(flatten)]
    common: CommonArgs,
}

/// Runs `lingo import ...`: prints the table, writes the report, and fails when any file
/// was refused (the others are imported).
pub fn run(cmd: ImportCommand) -> Result<()> {
    let (report, common) = match &cmd {
        ImportCommand::LingoRelease(a) => {
            let r = lingo_release::import(&a.dir, &a.common.out, settings(&a.common, true));
            (
                r.with_context(|| format!("importing the LINGO release {}", a.dir.display()))?,
                &a.common,
            )
        }
        ImportCommand::Amass(a) => {
            let (model, id) = body_model(a.body_model.as_deref())?;
            let opts =
                amass::AmassOptions { model: &model, model_id: &id, texts: a.texts.as_deref() };
            let r = amass::import(&a.input, &a.common.out, settings(&a.common, !a.no_mirror), opts);
            (r.with_context(|| format!("importing AMASS {}", a.input.display()))?, &a.common)
        }
        ImportCommand::Bvh(a) => {
            let (model, id) = body_model(a.body_model.as_deref())?;
            let s = settings(&a.common, !a.no_mirror);
            let r = bvh::import(&a.file, &a.common.out, s, &model, &id, &a.text);
            (r.with_context(|| format!("importing BVH {}", a.file.display()))?, &a.common)
        }
    };
    print!("{}", report.table());
    let path = common
        .report
        .clone()
        .unwrap_or_else(|| common.out.join("_reports").join("last-import.json"));
    write_report(&path, &report)?;
    anyhow::ensure!(
        report.failed.is_empty(),
        "{} file(s) could not be imported (see the table above); the others were",
        report.failed.len()
    );
    Ok(())
}

fn settings(common: &CommonArgs, mirror: bool) -> ImportSettings {
    ImportSettings {
        mirror,
        text: TextConfig { variants: common.variants, ..TextConfig::default() },
    }
}

/// The body model and an id of it (`builtin`, or the file's SHA-256).
fn body_model(path: Option<&Path>) -> Result<(BodyModel, String)> {
    let model = BodyModel::load_or_builtin(path).context("loading the body model")?.into_owned();
    let id = match path {
        Some(p) => file_hash(p)?,
        None => "builtin".into(),
    };
    Ok((model, id))
}

fn write_report(path: &Path, report: &ImportReport) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))
}
