//! `navfi sites`: the fault sites of a model or policy file, with shapes, formats and words.

use super::parse_format;
use crate::exit::input;
use navfi_core::Format;
use navfi_nn::guard::RangeProfile;
use navfi_nn::onnx::imported::{self, ImportedModel};
use navfi_nn::{Formats, PolicyFile};
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `navfi sites`.
#[derive(clap::Args)]
pub struct Args {
    /// An ONNX model (.onnx) or a navfi policy file (.navfi).
    file: PathBuf,
    /// Format of an ONNX model's weights and biases (a policy file has its own).
    #[arg(long, value_parser = parse_format, default_value = "q1.4.11")]
    weight_format: Format,
    /// Format of an ONNX model's input and node outputs.
    #[arg(long, value_parser = parse_format, default_value = "q1.7.8")]
    activation_format: Format,
    /// Print one JSON array instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Site {
    name: String,
    kind: &'static str,
    shape: Option<Vec<usize>>,
    format: String,
    words: usize,
}

/// A network's sites (parameters first, then inference buffers) with their shapes, then
/// the guard profile's buffers.
fn listed(
    shapes: Vec<(&navfi_core::Buffer, Vec<usize>)>,
    parameters: usize,
    profile: Option<&RangeProfile>,
) -> Vec<Site> {
    let mut sites: Vec<Site> = shapes
        .into_iter()
        .enumerate()
        .map(|(k, (buffer, shape))| Site {
            name: buffer.name().to_string(),
            kind: if k < parameters {
                "parameter"
            } else {
                "inference"
            },
            shape: Some(shape),
            format: buffer.format().to_string(),
            words: buffer.len(),
        })
        .collect();
    for bounds in profile.iter().flat_map(|p| p.buffers()) {
        sites.push(Site {
            name: bounds.name().to_string(),
            kind: "guard",
            shape: None,
            format: bounds.format().to_string(),
            words: bounds.len(),
        });
    }
    sites
}

/// Runs `navfi sites`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let bytes = std::fs::read(&args.file)
        .map_err(|e| input(format!("{}: cannot read it: {e}", args.file.display())))?;
    let shown = args.file.display();
    let formats = Formats {
        weights: args.weight_format,
        activations: args.activation_format,
    };
    let file = bytes
        .starts_with(b"NAVFI-POLICY")
        .then(|| PolicyFile::from_bytes(&bytes))
        .transpose()
        .map_err(|e| input(format!("{shown}: {e}")))?;
    let sites: Vec<Site> = match file {
        // navfi's C3F2 drone policy: its sites as drone campaigns name them.
        Some(file) if file.network != imported::NETWORK => {
            let (network, _, profile) = navfi_rl::drone::agent::load_policy_and_profile(&bytes)
                .map_err(|e| input(format!("{shown}: {e}")))?;
            listed(
                network.site_shapes(),
                network.parameters().len(),
                profile.as_ref(),
            )
        }
        // An ONNX model, or a policy file imported from one; an imported file's stored
        // profile follows.
        _ => {
            let model =
                ImportedModel::read(&bytes, formats).map_err(|e| input(format!("{shown}: {e}")))?;
            listed(
                model.network.site_shapes(),
                model.network.parameters().len(),
                model.profile.as_ref(),
            )
        }
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&sites)?);
        return Ok(());
    }
    let width = sites.iter().map(|s| s.name.len()).max().unwrap_or(4).max(4);
    println!(
        "{:width$}  {:9}  {:16}  {:10}  words",
        "site", "kind", "shape", "format"
    );
    for site in &sites {
        let shape = site
            .shape
            .as_ref()
            .map_or("-".to_string(), |s| format!("{s:?}"));
        println!(
            "{:width$}  {:9}  {:16}  {:10}  {}",
            site.name, site.kind, shape, site.format, site.words
        );
    }
    let words: usize = sites.iter().map(|s| s.words).sum();
    println!("{} sites, {words} words", sites.len());
    Ok(())
}
