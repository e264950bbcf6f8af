//! Imported models as policy files (`navfi import`): an [`OnnxNetwork`]'s parameter words,
//! its graph and, if taken, its range-guard profile in one versioned, checksummed file
//! (version 3 of [`crate::policy_file`]), so a user's model travels as a navfi policy: in
//! its formats, checked end to end, its profile beside it.
//!
//! The graph is the ONNX model with its float initializers' values removed (their names,
//! types and dimensions stay): the words are the values' only copy, as for navfi's own
//! networks, so a file loads bit for bit. The config line is JSON: the model's source, the
//! activation format (inference buffers are not stored) and the navfi that wrote it.

use super::{OnnxNetwork, bad, proto};
use crate::error::{Error, Result};
use crate::guard::RangeProfile;
use crate::{Formats, PolicyFile};
use navfi_core::Format;
use prost::Message;

/// The network kind an imported model's policy file names.
pub const NETWORK: &str = "onnx";

/// `model` without its float initializers' values.
pub(super) fn stripped(model: &proto::ModelProto) -> Vec<u8> {
    let mut model = model.clone();
    if let Some(graph) = model.graph.as_mut() {
        for tensor in graph.initializer.iter_mut().filter(|t| t.data_type == 1) {
            tensor.raw_data.clear();
            tensor.float_data.clear();
        }
    }
    model.encode_to_vec()
}

/// An imported model as navfi reads it: the network and the range-guard profile its file
/// stores (`None` for an ONNX model, or a file written without `--guard-profile`).
#[derive(Debug, Clone)]
pub struct ImportedModel {
    /// The network, in its formats.
    pub network: OnnxNetwork,
    /// The stored guard profile.
    pub profile: Option<RangeProfile>,
    /// Whether the bytes were a policy file (formats its own) rather than an ONNX model.
    pub from_policy_file: bool,
}

impl ImportedModel {
    /// The model in `bytes`: a policy file written by [`OnnxNetwork::policy_file`] (its own
    /// formats; `formats` is not used) or an ONNX model, imported in `formats`. Errors: as
    /// [`OnnxNetwork::from_bytes`] or [`OnnxNetwork::from_policy_file`], and a policy file
    /// of navfi's own networks (C3F2), named.
    pub fn read(bytes: &[u8], formats: Formats) -> Result<Self> {
        if bytes.starts_with(b"NAVFI-POLICY") {
            let file = PolicyFile::from_bytes(bytes)?;
            Ok(Self {
                network: OnnxNetwork::from_policy_file(&file)?,
                profile: file.profile()?,
                from_policy_file: true,
            })
        } else {
            Ok(Self {
                network: OnnxNetwork::from_bytes(bytes, formats)?,
                profile: None,
                from_policy_file: false,
            })
        }
    }
}

impl OnnxNetwork {
    /// The policy file of this network: its parameters' words, its graph, `source` (what it
    /// was imported from, e.g. the model's path) and `profile` if given.
    pub fn policy_file(&self, source: &str, profile: Option<&RangeProfile>) -> PolicyFile {
        let config = serde_json::json!({
            "source": source,
            "activation_format": self.formats().activations.to_string(),
            "navfi_version": env!("CARGO_PKG_VERSION"),
        });
        let mut file = PolicyFile::of(NETWORK, &config.to_string(), &self.parameters());
        if let Some(profile) = profile {
            file = file.with_profile(profile);
        }
        file.graph = Some(self.graph.to_vec());
        file
    }

    /// The network a policy file of [`policy_file`](Self::policy_file) holds, every
    /// parameter word as stored. Errors: a file of another network kind, without a graph,
    /// whose config or graph does not parse, or whose sites are not the graph's.
    pub fn from_policy_file(file: &PolicyFile) -> Result<Self> {
        if file.network != NETWORK {
            return Err(bad(format!(
                "a policy file of a {} network, not of an imported model (navfi import)",
                file.network
            )));
        }
        let graph = file
            .graph
            .as_ref()
            .ok_or_else(|| bad("an imported model's policy file without its graph"))?;
        let config: serde_json::Value = serde_json::from_str(&file.config)
            .map_err(|e| bad(format!("the config line does not parse: {e}")))?;
        let activations: Format = config
            .get("activation_format")
            .and_then(|f| f.as_str())
            .ok_or_else(|| bad("the config line has no activation_format"))?
            .parse()
            .map_err(|e| bad(format!("the config's activation_format: {e}")))?;
        let weights = file
            .sites
            .iter()
            .find(|(name, _, _)| !name.starts_with(crate::guard::PROFILE_PREFIX))
            .map_or(activations, |(_, format, _)| *format);
        let mut model = proto::ModelProto::decode(graph.as_slice())
            .map_err(|e| bad(format!("the stored graph is not an ONNX model ({e})")))?;
        // Values on the grid round to themselves; the words are then loaded as stored, so
        // the network is the file's to the bit either way.
        let stored: std::collections::HashMap<&str, (&Format, &Vec<u32>)> = file
            .sites
            .iter()
            .map(|(name, format, words)| (name.as_str(), (format, words)))
            .collect();
        if let Some(graph) = model.graph.as_mut() {
            for tensor in graph.initializer.iter_mut().filter(|t| t.data_type == 1) {
                let (format, words) =
                    stored
                        .get(tensor.name.as_str())
                        .ok_or_else(|| Error::WrongShape {
                            reason: format!(
                                "the graph's initializer `{}` has no site",
                                tensor.name
                            ),
                        })?;
                tensor.float_data = words.iter().map(|&w| format.decode(w)).collect();
            }
        }
        let mut network = Self::from_model(
            model,
            Formats {
                weights,
                activations,
            },
        )?;
        file.load_into(NETWORK, &mut network.parameters_mut())?;
        Ok(network)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> Vec<u8> {
        std::fs::read(format!(
            "{}/tests/onnx/{name}.onnx",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    #[test]
    fn an_imported_policy_file_is_the_model_to_the_bit_and_keeps_its_profile() {
        for (name, formats) in [
            ("mlp", Formats::uniform(Format::fixed(1, 4, 11))),
            (
                "cnn",
                Formats {
                    weights: Format::sign_magnitude(4, 11),
                    activations: Format::fixed(1, 7, 8),
                },
            ),
            (
                "matmul",
                Formats::uniform(Format::Float(navfi_core::FloatFormat::Fp32)),
            ),
        ] {
            let mut network = OnnxNetwork::from_bytes(&fixture(name), formats).unwrap();
            let inputs = network.inputs();
            let input: Vec<f32> = (0..inputs).map(|k| (k as f32 * 0.37).sin()).collect();
            let profile = RangeProfile::of_passes(&network, [input.as_slice()]);
            let bytes = network.policy_file("x.onnx", Some(&profile)).to_bytes();
            assert!(bytes.starts_with(b"NAVFI-POLICY 3\n"), "{name}");
            let read =
                ImportedModel::read(&bytes, Formats::uniform(Format::fixed(1, 0, 7))).unwrap();
            assert!(read.from_policy_file);
            assert_eq!(read.profile.as_ref(), Some(&profile), "{name}");
            let mut loaded = read.network;
            assert_eq!(
                loaded.formats(),
                formats,
                "{name}: the file's formats, not the caller's"
            );
            for (a, b) in loaded.sites().iter().zip(network.sites()) {
                assert_eq!(
                    (a.name(), a.format(), a.words()),
                    (b.name(), b.format(), b.words())
                );
            }
            let expected = network.forward(&input, &mut |_| {}).to_vec();
            assert_eq!(
                loaded.forward(&input, &mut |_| {}),
                expected.as_slice(),
                "{name}"
            );
            // The graph holds no copy of the values: the file is about the words' size.
            let words: usize = network.parameters().iter().map(|b| 4 * b.len()).sum();
            assert!(
                bytes.len() < words + fixture(name).len() / 4 + 4096,
                "{name}: {}",
                bytes.len()
            );
        }
    }

    #[test]
    fn files_that_are_not_an_imported_model_are_refused() {
        let network =
            OnnxNetwork::from_bytes(&fixture("mlp"), Formats::uniform(Format::fixed(1, 4, 11)))
                .unwrap();
        let mut file = network.policy_file("mlp.onnx", None);
        file.network = "c3f2".into();
        let error = OnnxNetwork::from_policy_file(&file)
            .unwrap_err()
            .to_string();
        assert!(error.contains("c3f2"), "{error}");
        let mut file = network.policy_file("mlp.onnx", None);
        file.graph = None;
        assert!(OnnxNetwork::from_policy_file(&file).is_err());
        let mut file = network.policy_file("mlp.onnx", None);
        file.sites.pop();
        let error = OnnxNetwork::from_policy_file(&file)
            .unwrap_err()
            .to_string();
        assert!(error.contains("fc2.bias"), "{error}");
        let mut bytes = network.policy_file("mlp.onnx", None).to_bytes();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        assert!(matches!(
            ImportedModel::read(&bytes, network.formats()),
            Err(Error::ChecksumMismatch { .. })
        ));
    }
}
