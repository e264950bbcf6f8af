//! `navfi faults`: the fault grammar, with examples.

/// Arguments of `navfi faults`.
#[derive(clap::Args)]
pub struct Args {}

/// Prints the grammar every `--fault` and campaign sweep takes.
pub fn run(_: &Args) -> anyhow::Result<()> {
    crate::output::write_stdout(navfi_core::fault::GRAMMAR_HELP.as_bytes())?;
    Ok(())
}
