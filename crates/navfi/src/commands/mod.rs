//! One module per subcommand: parse arguments, call the libraries, print.

pub mod bench;
pub mod bits;
pub mod campaign;
pub mod drone;
pub mod faults;
pub mod formats;
pub mod gridworld;
pub mod reproduce;
pub mod sites;
pub mod slurm;

/// clap's parser of a number format argument.
pub fn parse_format(text: &str) -> Result<navfi_core::Format, String> {
    text.parse().map_err(|e: navfi_core::Error| e.to_string())
}

/// clap's parser of a `--fault` argument; its errors point to `navfi faults`.
pub fn parse_fault(text: &str) -> Result<navfi_core::FaultSpec, String> {
    text.parse()
        .map_err(|e: navfi_core::Error| format!("{e} (the grammar: navfi faults)"))
}
