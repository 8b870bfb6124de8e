//! `lingo vicon-emu`: placeholder until its issue lands; the owning work replaces this file.

/// Arguments of `lingo vicon-emu` (not built yet: anything is accepted and reported).
#[derive(Debug, clap::Args)]
pub struct ViconEmuArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

/// Runs `lingo vicon-emu`.
pub fn run(_args: &ViconEmuArgs) -> anyhow::Result<()> {
    crate::not_built("vicon-emu")
}
