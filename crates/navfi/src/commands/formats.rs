//! `navfi formats`: the built-in formats.

use navfi_core::format::BUILTIN;
use navfi_core::{BitField, Format};
use serde::Serialize;

/// Arguments of `navfi formats`.
#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON array instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct FormatInfo {
    format: String,
    bits: u32,
    fields: Vec<BitField>,
    min: f64,
    max: f64,
    resolution: f64,
}

impl FormatInfo {
    fn of(format: &Format) -> Self {
        Self {
            format: format.to_string(),
            bits: format.bits(),
            fields: format.fields(),
            min: format.min_value(),
            max: format.max_value(),
            resolution: format.resolution(),
        }
    }
}

/// Prints every built-in format.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let infos: Vec<FormatInfo> = BUILTIN.iter().map(FormatInfo::of).collect();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&infos)?);
        return Ok(());
    }
    println!(
        "{:<13} {:>4}  {:<34} {:>14} {:>14} {:>14}",
        "format", "bits", "fields (high to low)", "min", "max", "resolution"
    );
    for info in &infos {
        let fields: Vec<String> = info
            .fields
            .iter()
            .map(|f| format!("{} {}", f.kind.name(), f.width))
            .collect();
        println!(
            "{:<13} {:>4}  {:<34} {:>14} {:>14} {:>14}",
            info.format,
            info.bits,
            fields.join(", "),
            number(info.min),
            number(info.max),
            number(info.resolution),
        );
    }
    println!(
        "Any Q(s,i,f) with s in 0..=1 and 2 to 32 bits parses too (e.g. q1.2.13), and any \
         sign-magnitude Q(1,i,f,sm) (e.g. sm1.2.13): sign bit, then the magnitude; writes \
         store +0 for zero, -0 reads as 0."
    );
    Ok(())
}

/// Plain decimals where they are short, scientific notation where they are not.
fn number(x: f64) -> String {
    let plain = format!("{x}");
    if plain.len() <= 14 {
        plain
    } else {
        format!("{x:.6e}")
    }
}
