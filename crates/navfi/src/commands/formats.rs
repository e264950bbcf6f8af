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
    if args.json {
        let infos: Vec<FormatInfo> = BUILTIN.iter().map(FormatInfo::of).collect();
        println!("{}", serde_json::to_string_pretty(&infos)?);
        return Ok(());
    }
    print!("{}", table());
    Ok(())
}

/// The table `navfi formats` prints (the user guide's formats page is generated from it).
pub fn table() -> String {
    let mut out = format!(
        "{:<13} {:>4}  {:<34} {:>14} {:>14} {:>14}\n",
        "format", "bits", "fields (high to low)", "min", "max", "resolution"
    );
    for info in BUILTIN.iter().map(FormatInfo::of) {
        let fields: Vec<String> = info
            .fields
            .iter()
            .map(|f| format!("{} {}", f.kind.name(), f.width))
            .collect();
        out += &format!(
            "{:<13} {:>4}  {:<34} {:>14} {:>14} {:>14}\n",
            info.format,
            info.bits,
            fields.join(", "),
            number(info.min),
            number(info.max),
            number(info.resolution),
        );
    }
    out += "Any Q(s,i,f) with s in 0..=1 and 2 to 32 bits parses too (e.g. q1.2.13), and any \
            sign-magnitude Q(1,i,f,sm) (e.g. sm1.2.13): sign bit, then the magnitude; writes \
            store +0 for zero, -0 reads as 0. The integer bits may be negative (down to -32) \
            for a range narrower than [-1, 1): Q(1,-2,9) (q1.-2.9) is 8 bits over [-0.25, \
            0.25) in steps of 2^-9, the quantization range chosen from a weight bound.\n";
    out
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
