//! `navfi import`: a user's ONNX model as a navfi policy file, in chosen formats, with its
//! range-guard profile taken over given inputs.

use super::parse_format;
use crate::exit::input;
use crate::{npy, output};
use anyhow::Context;
use navfi_core::Format;
use navfi_nn::guard::RangeProfile;
use navfi_nn::{Formats, OnnxNetwork};
use std::path::PathBuf;

/// Arguments of `navfi import`.
#[derive(clap::Args)]
pub struct Args {
    /// The ONNX model (opset 13 or later; `navfi sites` lists what it holds).
    model: PathBuf,
    /// Format of the weights and biases (every value rounded to it, nearest even).
    #[arg(long, value_parser = parse_format, default_value = "q1.4.11")]
    weight_format: Format,
    /// Format of the input and node outputs.
    #[arg(long, value_parser = parse_format, default_value = "q1.7.8")]
    activation_format: Format,
    /// Inputs to take the range guard's profile over: a NumPy .npy array of float32 or
    /// float64, its first dimension the samples and the rest one model input each (e.g.
    /// N x 1 x 3 x 103 x 103). Without it the file stores no profile, and the guard takes
    /// one from the environment where the policy is used.
    #[arg(long, value_name = "INPUTS.npy")]
    guard_profile: Option<PathBuf>,
    /// The policy file to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs `navfi import`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("model", &args.model)];
    if let Some(path) = &args.guard_profile {
        inputs.push(("--guard-profile", path));
    }
    output::check_output_file("-o", &args.output, &inputs)?;
    let shown = args.model.display();
    let bytes =
        std::fs::read(&args.model).map_err(|e| input(format!("{shown}: cannot read it: {e}")))?;
    let formats = Formats {
        weights: args.weight_format,
        activations: args.activation_format,
    };
    let network =
        OnnxNetwork::from_bytes(&bytes, formats).map_err(|e| input(format!("{shown}: {e}")))?;
    let profile = args
        .guard_profile
        .as_ref()
        .map(|path| profile_over(&network, path))
        .transpose()?;
    let source = args
        .model
        .file_name()
        .map_or_else(|| shown.to_string(), |n| n.to_string_lossy().into_owned());
    let file = network.policy_file(&source, profile.as_ref().map(|(p, _)| p));
    let written = file.to_bytes();
    output::write_atomically(&args.output, &written)
        .with_context(|| format!("writing {}", args.output.display()))?;
    let words: usize = network.parameters().iter().map(|b| b.len()).sum();
    eprintln!(
        "{}: {} as a policy ({} parameters in {}, inference in {}; {} bytes){}",
        args.output.display(),
        source,
        words,
        formats.weights,
        formats.activations,
        written.len(),
        profile.map_or(String::new(), |(p, samples)| format!(
            "; guard profile of {} sites over {samples} inputs",
            p.buffers().len()
        ))
    );
    Ok(())
}

/// The guard profile of `network` over the samples of the .npy array at `path`, with the
/// number of samples. Errors (exit 2) name the file: unreadable, not a float array, or
/// samples not of the model's input size.
fn profile_over(
    network: &OnnxNetwork,
    path: &std::path::Path,
) -> anyhow::Result<(RangeProfile, usize)> {
    let shown = path.display();
    let bytes = std::fs::read(path)
        .map_err(|e| input(format!("--guard-profile {shown}: cannot read it: {e}")))?;
    let array = npy::read(&bytes).map_err(|e| input(format!("--guard-profile {shown}: {e}")))?;
    let samples = array.shape.first().copied().unwrap_or(0);
    let each: usize = array.shape.iter().skip(1).product();
    if samples == 0 || each != network.inputs() {
        let shape: Vec<String> = network.input_shape().iter().map(usize::to_string).collect();
        return Err(input(format!(
            "--guard-profile {shown}: an array of shape {:?}; the model takes {} values a sample, so give an N x {} array (N at least 1)",
            array.shape,
            network.inputs(),
            shape.join(" x ")
        )));
    }
    let profile = RangeProfile::of_passes(network, array.values.chunks_exact(each));
    Ok((profile, samples))
}
