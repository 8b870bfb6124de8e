//! `lingo console`: placeholder until its issue lands; the owning work replaces this file.

/// Arguments of `lingo console` (not built yet: anything is accepted and reported).
#[derive(Debug, clap::Args)]
pub struct ConsoleArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

/// Runs `lingo console`.
pub fn run(_args: &ConsoleArgs) -> anyhow::Result<()> {
    crate::not_built("console")
}
