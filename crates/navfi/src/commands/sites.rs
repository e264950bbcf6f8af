//! `navfi sites`: the fault sites of a model or policy file, with shapes, formats and words.

use super::parse_format;
use crate::exit::input;
use navfi_core::Format;
use navfi_nn::{Formats, OnnxNetwork, PolicyFile};
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `navfi sites`.
#[derive(clap::Args)]
pub struct Args {
    /// An ONNX model (.onnx) or a navfi policy file (.navfi).
    file: PathBuf,
    /// Format of an ONNX model's weights and biases.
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

/// Runs `navfi sites`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let bytes = std::fs::read(&args.file)
        .map_err(|e| input(format!("{}: cannot read it: {e}", args.file.display())))?;
    let shown = args.file.display();
    let sites: Vec<Site> = if bytes.starts_with(b"NAVFI-POLICY") {
        let file = PolicyFile::from_bytes(&bytes).map_err(|e| input(format!("{shown}: {e}")))?;
        file.sites
            .iter()
            .map(|(name, format, words)| Site {
                name: name.clone(),
                kind: if name.starts_with("guard.") {
                    "guard"
                } else {
                    "parameter"
                },
                shape: None,
                format: format.to_string(),
                words: words.len(),
            })
            .collect()
    } else {
        let formats = Formats {
            weights: args.weight_format,
            activations: args.activation_format,
        };
        let network =
            OnnxNetwork::from_bytes(&bytes, formats).map_err(|e| input(format!("{shown}: {e}")))?;
        let parameters = network.parameters().len();
        network
            .site_shapes()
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
            .collect()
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
