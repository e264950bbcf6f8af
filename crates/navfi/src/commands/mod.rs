//! One module per subcommand: parse arguments, call the libraries, print.

pub mod bench;
pub mod bits;
pub mod campaign;
pub mod drone;
pub mod faults;
pub mod formats;
pub mod gridworld;
pub mod import;
pub mod reproduce;
pub mod sites;
pub mod slurm;

/// A default output path in the current folder: `path`'s file stem (or `fallback` where it
/// has none readable) followed by `suffix` (`fig4a.toml`, `-report` -> `fig4a-report`).
pub fn named_after(path: &std::path::Path, fallback: &str, suffix: &str) -> std::path::PathBuf {
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(fallback);
    std::path::PathBuf::from(format!("{stem}{suffix}"))
}

/// clap's parser of a number format argument.
pub fn parse_format(text: &str) -> Result<navfi_core::Format, String> {
    text.parse().map_err(|e: navfi_core::Error| e.to_string())
}

/// clap's parser of a `--fault` argument; its errors point to `navfi faults`.
pub fn parse_fault(text: &str) -> Result<navfi_core::FaultSpec, String> {
    text.parse()
        .map_err(|e: navfi_core::Error| format!("{e} (the grammar: navfi faults)"))
}
