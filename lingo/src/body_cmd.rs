//! `lingo body …`: inspect SMPL-X models and export the built-in default body.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Subcommand;
use lingo_body::{BodyInfo, BodyModel, MarkerLayout};

/// Subcommands of `lingo body`.
#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Summarise a body model: the built-in default, or an official SMPL-X .npz.
    ///
    /// Official SMPL-X files come from smpl-x.is.tue.mpg.de under their licence; use the .npz
    /// release (SMPLX_NEUTRAL.npz), not the .pkl one.
    Info {
        /// Path to an SMPL-X .npz; the built-in procedural body when left out.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write the built-in default body in the SMPL-X .npz layout (loadable with numpy.load).
    ExportDefault {
        /// Output .npz path.
        #[arg(long)]
        out: PathBuf,
        /// Also write the built-in marker layout (43 Plug-in-Gait-style markers) as JSON here.
        #[arg(long)]
        markers: Option<PathBuf>,
    },
}

/// Runs a `lingo body` subcommand.
pub fn run(cmd: BodyCommand) -> Result<()> {
    match cmd {
        BodyCommand::Info { model, json } => {
            let model = load(model.as_deref())?;
            let info = model.info();
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", info_text(&info));
            }
            Ok(())
        }
        BodyCommand::ExportDefault { out, markers } => {
            export_default(&out)?;
            println!("wrote {}", out.display());
            if let Some(path) = markers {
                write_markers(&path)?;
                println!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}

/// Loads `--model` or the built-in body, with the path in the error.
pub fn load(path: Option<&Path>) -> Result<std::borrow::Cow<'static, BodyModel>> {
    BodyModel::load_or_builtin(path).with_context(|| match path {
        Some(p) => format!("loading body model {}", p.display()),
        None => "building the built-in body".to_string(),
    })
}

/// Writes the built-in body as an SMPL-X-layout .npz.
pub fn export_default(out: &Path) -> Result<()> {
    create_parent(out)?;
    BodyModel::builtin().write_npz(out).with_context(|| format!("writing {}", out.display()))
}

/// Writes the built-in marker layout as JSON.
pub fn write_markers(out: &Path) -> Result<()> {
    create_parent(out)?;
    let json = MarkerLayout::builtin().to_json();
    std::fs::write(out, json).with_context(|| format!("writing {}", out.display()))
}

fn create_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

/// The human-readable form of `lingo body info`.
pub fn info_text(info: &BodyInfo) -> String {
    let yes = |b: bool| if b { "yes" } else { "no" };
    format!(
        "source:                {}\n\
         vertices:              {}\n\
         faces:                 {}\n\
         joints:                {}\n\
         betas:                 {} shape, {} expression (not used)\n\
         pose correctives:      {}\n\
         hand PCA:              {}\n\
         mirror correspondence: {}\n\
         standing height:       {:.3} m (rest pose, zero betas)\n",
        info.source,
        info.vertices,
        info.faces,
        info.joints,
        info.betas,
        info.expression,
        yes(info.has_pose_correctives),
        yes(info.has_hand_pca),
        yes(info.has_mirror_correspondence),
        info.standing_height_m
    )
}
