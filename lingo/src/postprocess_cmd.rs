//! `lingo postprocess`: placeholder until its issue lands; the owning work replaces this file.

/// Arguments of `lingo postprocess` (not built yet: anything is accepted and reported).
#[derive(Debug, clap::Args)]
pub struct PostprocessArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

/// Runs `lingo postprocess`.
pub fn run(_args: &PostprocessArgs) -> anyhow::Result<()> {
    crate::not_built("postprocess")
}
