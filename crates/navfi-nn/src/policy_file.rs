//! The policy file: a trained network's stored words, with what made it, in a versioned,
//! checksummed format that reading checks end to end.
//!
//! ```text
//! NAVFI-POLICY 1
//! network c3f2
//! site conv1.weights Q(1,4,11) 14112
//! site conv1.bias Q(1,4,11) 96
//! ...                               (one line a site, in the network's order)
//! site guard.conv1.activation Q(1,7,8) 2   (version 2: the range guard's profile, if stored)
//! config {"map":"long",...}         (one line of the caller's text: settings and seed)
//! checksum fnv1a64 0123456789abcdef (of the payload)
//! payload 5120100                   (bytes that follow)
//!
//! <payload: every site's words, in order, as little-endian u32>
//! ```
//!
//! The words are the network's only copy of its values, so a file restores a policy bit for
//! bit (stuck bits are faults, not state: they are not stored). Reading refuses a file that is
//! not one, of another version, whose header does not parse, whose payload is cut or corrupt;
//! loading refuses a file whose sites differ from the network's in name, format or length.
//!
//! Version 2 adds the range guard's profile (see [`crate::guard`]): sites named `guard.<site>`
//! of two words each, after the network's. A file without them is written as version 1,
//! byte for byte what earlier navfi wrote; both versions are read.
//!
//! Version 3 adds the network's graph (`graph BYTES` in the header, the bytes after the
//! words, under the same checksum): a model imported from ONNX (`navfi import`) keeps its
//! operators there, its initializers' values in the words (see [`crate::onnx::imported`]).

use crate::error::{Error, Result};
use crate::guard::{PROFILE_PREFIX, RangeProfile};
use navfi_core::seed::fnv1a_bytes;
use navfi_core::{Buffer, Format};

const MAGIC: &str = "NAVFI-POLICY";
/// Files without a profile.
const VERSION: &str = "1";
/// Files with the range guard's profile.
const VERSION_WITH_PROFILE: &str = "2";
/// Files with a graph (and perhaps a profile).
const VERSION_WITH_GRAPH: &str = "3";

/// A policy file's contents.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyFile {
    /// The network's kind (e.g. `c3f2`).
    pub network: String,
    /// The caller's one line of configuration (what produced the policy).
    pub config: String,
    /// Each site: name, format and stored words.
    pub sites: Vec<(String, Format, Vec<u32>)>,
    /// The network's graph, for networks the file's kind does not define (an imported
    /// ONNX model's operators); `None` for navfi's own networks (versions 1 and 2).
    pub graph: Option<Vec<u8>>,
}

impl PolicyFile {
    /// The file of `sites` (a network's parameters, in order).
    pub fn of(network: &str, config: &str, sites: &[&Buffer]) -> Self {
        Self {
            network: network.to_string(),
            config: config.replace('\n', " "),
            sites: sites
                .iter()
                .map(|b| (b.name().to_string(), b.format(), b.words().to_vec()))
                .collect(),
            graph: None,
        }
    }

    /// The file with `profile`'s bounds stored after the network's sites (replacing any).
    pub fn with_profile(mut self, profile: &RangeProfile) -> Self {
        self.sites
            .retain(|(name, _, _)| !name.starts_with(PROFILE_PREFIX));
        self.sites.extend(
            profile
                .buffers()
                .iter()
                .map(|b| (b.name().to_string(), b.format(), b.words().to_vec())),
        );
        self
    }

    /// The stored range-guard profile (`None` when the file has none).
    pub fn profile(&self) -> Result<Option<RangeProfile>> {
        let bounds = self
            .sites
            .iter()
            .filter(|(name, _, _)| name.starts_with(PROFILE_PREFIX))
            .map(|(name, format, words)| {
                let mut buffer = Buffer::new(name.clone(), *format, words.len())?;
                for (index, &word) in words.iter().enumerate() {
                    buffer.set_word(index, word);
                }
                Ok(buffer)
            })
            .collect::<Result<Vec<_>>>()?;
        if bounds.is_empty() {
            return Ok(None);
        }
        RangeProfile::from_buffers(bounds).map(Some)
    }

    /// The network's sites: all but the profile's.
    fn network_sites(&self) -> impl Iterator<Item = &(String, Format, Vec<u32>)> {
        self.sites
            .iter()
            .filter(|(name, _, _)| !name.starts_with(PROFILE_PREFIX))
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut payload = Vec::new();
        for (_, _, words) in &self.sites {
            for word in words {
                payload.extend_from_slice(&word.to_le_bytes());
            }
        }
        let version = if self.graph.is_some() {
            VERSION_WITH_GRAPH
        } else if self.network_sites().count() < self.sites.len() {
            VERSION_WITH_PROFILE
        } else {
            VERSION
        };
        let mut text = format!("{MAGIC} {version}\nnetwork {}\n", self.network);
        for (name, format, words) in &self.sites {
            text.push_str(&format!("site {name} {format} {}\n", words.len()));
        }
        if let Some(graph) = &self.graph {
            text.push_str(&format!("graph {}\n", graph.len()));
            payload.extend_from_slice(graph);
        }
        text.push_str(&format!(
            "config {}\nchecksum fnv1a64 {:016x}\npayload {}\n\n",
            self.config,
            fnv1a_bytes(&payload),
            payload.len()
        ));
        let mut bytes = text.into_bytes();
        bytes.extend_from_slice(&payload);
        bytes
    }

    /// Reads a file's bytes, checking magic, version, header, payload length and checksum.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let end = bytes
            .windows(2)
            .position(|w| w == b"\n\n")
            .ok_or(Error::NotAPolicyFile)?;
        let header = std::str::from_utf8(&bytes[..end]).map_err(|_| Error::NotAPolicyFile)?;
        let payload = &bytes[end + 2..];
        let mut lines = header.lines().enumerate().map(|(i, l)| (i + 1, l));
        let bad = |line: usize, reason: &str| Error::MalformedHeader {
            line,
            reason: reason.to_string(),
        };
        let (_, first) = lines.next().ok_or(Error::NotAPolicyFile)?;
        let version = first
            .strip_prefix(MAGIC)
            .ok_or(Error::NotAPolicyFile)?
            .trim();
        if ![VERSION, VERSION_WITH_PROFILE, VERSION_WITH_GRAPH].contains(&version) {
            return Err(Error::UnsupportedVersion {
                version: version.to_string(),
            });
        }
        let (mut network, mut config, mut checksum, mut length) = (None, None, None, None);
        let mut graph_length: Option<usize> = None;
        let mut declared = Vec::new();
        for (number, line) in lines {
            let (key, rest) = line.split_once(' ').unwrap_or((line, ""));
            match key {
                "network" => network = Some(rest.to_string()),
                "config" => config = Some(rest.to_string()),
                "site" => {
                    let parts: Vec<&str> = rest.split(' ').collect();
                    let [name, format, words] = parts[..] else {
                        return Err(bad(number, "a site line is `site NAME FORMAT WORDS`"));
                    };
                    let format: Format = format
                        .parse()
                        .map_err(|e| bad(number, &format!("format: {e}")))?;
                    let words: usize = words
                        .parse()
                        .map_err(|_| bad(number, "the word count is not a number"))?;
                    declared.push((name.to_string(), format, words));
                }
                "graph" if version == VERSION_WITH_GRAPH => {
                    graph_length = Some(
                        rest.parse::<usize>()
                            .map_err(|_| bad(number, "the graph length is not a number"))?,
                    )
                }
                "checksum" => {
                    let hex = rest
                        .strip_prefix("fnv1a64 ")
                        .ok_or_else(|| bad(number, "the checksum is `fnv1a64 HEX`"))?;
                    checksum = Some(hex.to_string());
                }
                "payload" => {
                    length = Some(
                        rest.parse::<usize>()
                            .map_err(|_| bad(number, "the payload length is not a number"))?,
                    )
                }
                other => return Err(bad(number, &format!("unknown key `{other}`"))),
            }
        }
        let missing = |key: &str| bad(0, &format!("no `{key}` line"));
        let network = network.ok_or_else(|| missing("network"))?;
        let checksum = checksum.ok_or_else(|| missing("checksum"))?;
        let length = length.ok_or_else(|| missing("payload"))?;
        // Checked: the header is not under the checksum, so its counts may be anything.
        let bytes = declared
            .iter()
            .try_fold(graph_length.unwrap_or(0), |sum, (_, _, n)| {
                sum.checked_add(n.checked_mul(4)?)
            });
        if bytes != Some(length) {
            return Err(Error::HeaderDisagrees {
                from_sites: bytes.map_or("more than a machine holds".into(), |b| b.to_string()),
                payload_line: length,
            });
        }
        let bytes = length;
        if bytes != payload.len() {
            return Err(Error::PayloadLength {
                expected: bytes,
                found: payload.len(),
            });
        }
        debug_assert_eq!(bytes, payload.len());
        let found = format!("{:016x}", fnv1a_bytes(payload));
        if found != checksum {
            return Err(Error::ChecksumMismatch {
                expected: checksum,
                found,
            });
        }
        let mut offset = 0;
        let sites = declared
            .into_iter()
            .map(|(name, format, count)| {
                let words = payload[offset..offset + 4 * count]
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                offset += 4 * count;
                (name, format, words)
            })
            .collect();
        let graph = graph_length.map(|_| payload[offset..].to_vec());
        Ok(Self {
            network,
            config: config.unwrap_or_default(),
            sites,
            graph,
        })
    }

    /// Writes the stored words into `sites` (a network's parameters, in order), which must
    /// match the file's in number, names, formats and lengths; nothing is written otherwise.
    pub fn load_into(&self, network: &str, sites: &mut [&mut Buffer]) -> Result<()> {
        if self.network != network {
            return Err(Error::WrongShape {
                reason: format!("the file holds a {} network, not {network}", self.network),
            });
        }
        let count = self.network_sites().count();
        if count != sites.len() {
            return Err(Error::WrongShape {
                reason: format!("{count} sites in the file, {} in the network", sites.len()),
            });
        }
        for ((name, format, words), buffer) in self.network_sites().zip(sites.iter()) {
            if name != buffer.name() || *format != buffer.format() || words.len() != buffer.len() {
                return Err(Error::WrongShape {
                    reason: format!(
                        "the file's site {name} {format} x {} where the network has {} {} x {}",
                        words.len(),
                        buffer.name(),
                        buffer.format(),
                        buffer.len()
                    ),
                });
            }
        }
        for ((_, _, words), buffer) in self.network_sites().zip(sites.iter_mut()) {
            for (index, &word) in words.iter().enumerate() {
                buffer.set_word(index, word);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sites() -> Vec<Buffer> {
        vec![
            Buffer::from_values("fc1.weights", Format::fixed(1, 4, 11), &[0.5, -1.25, 3.0])
                .unwrap(),
            Buffer::from_values("fc1.bias", Format::fixed(1, 4, 11), &[0.125]).unwrap(),
        ]
    }

    fn bytes() -> Vec<u8> {
        let sites = sites();
        PolicyFile::of("test", "{\"seed\":1}", &sites.iter().collect::<Vec<_>>()).to_bytes()
    }

    #[test]
    fn a_file_round_trips_bit_for_bit() {
        let file = PolicyFile::from_bytes(&bytes()).unwrap();
        assert_eq!(file.config, "{\"seed\":1}");
        let mut fresh = [
            Buffer::new("fc1.weights", Format::fixed(1, 4, 11), 3).unwrap(),
            Buffer::new("fc1.bias", Format::fixed(1, 4, 11), 1).unwrap(),
        ];
        file.load_into("test", &mut fresh.iter_mut().collect::<Vec<_>>())
            .unwrap();
        for (a, b) in fresh.iter().zip(&sites()) {
            assert_eq!(a.words(), b.words());
            assert_eq!(a.values(), b.values());
        }
    }

    #[test]
    fn a_sign_magnitude_site_round_trips_and_refuses_its_twos_complement_twin() {
        let sm = Format::sign_magnitude(4, 11);
        let site = Buffer::from_values("fc1.weights", sm, &[-0.5, 0.0, -15.5]).unwrap();
        let bytes = PolicyFile::of("test", "{}", &[&site]).to_bytes();
        assert!(String::from_utf8_lossy(&bytes).contains("site fc1.weights Q(1,4,11,sm) 3"));
        let file = PolicyFile::from_bytes(&bytes).unwrap();
        let mut fresh = [Buffer::new("fc1.weights", sm, 3).unwrap()];
        file.load_into("test", &mut fresh.iter_mut().collect::<Vec<_>>())
            .unwrap();
        assert_eq!(fresh[0].words(), [0x8400, 0, 0xFC00]);
        assert_eq!(fresh[0].values(), [-0.5, 0.0, -15.5]);
        let mut twin = [Buffer::new("fc1.weights", Format::fixed(1, 4, 11), 3).unwrap()];
        assert!(
            file.load_into("test", &mut twin.iter_mut().collect::<Vec<_>>())
                .is_err(),
            "words of one encoding never load as the other's"
        );
    }

    #[test]
    fn corrupt_cut_foreign_and_future_files_are_refused() {
        let good = bytes();
        let mut corrupt = good.clone();
        *corrupt.last_mut().unwrap() ^= 0x10;
        assert!(matches!(
            PolicyFile::from_bytes(&corrupt),
            Err(Error::ChecksumMismatch { .. })
        ));
        assert!(matches!(
            PolicyFile::from_bytes(&good[..good.len() - 3]),
            Err(Error::PayloadLength { .. })
        ));
        assert!(matches!(
            PolicyFile::from_bytes(b"PNG\n\nxxxx"),
            Err(Error::NotAPolicyFile)
        ));
        // A crafted header (not under the checksum) whose word counts wrap when summed.
        let end = good.windows(2).position(|w| w == b"\n\n").unwrap();
        let header = std::str::from_utf8(&good[..end]).unwrap();
        // Each count's bytes fit a usize; their sum does not.
        let huge = (usize::MAX / 8 + 1).to_string();
        let crafted = header
            .replacen(") 3\n", &format!(") {huge}\n"), 1)
            .replacen(") 1\n", &format!(") {huge}\n"), 1);
        assert_ne!(crafted, header);
        let mut bytes = crafted.into_bytes();
        bytes.extend_from_slice(&good[end..]);
        let error = PolicyFile::from_bytes(&bytes).unwrap_err();
        assert!(
            matches!(&error, Error::HeaderDisagrees { .. })
                && error.to_string().contains("more than a machine holds"),
            "{error}"
        );
        // One site's word count changed: the header disagrees with itself, and says so
        // with two different numbers.
        let edited = header.replacen(") 3\n", ") 4\n", 1);
        assert_ne!(edited, header);
        let mut bytes = edited.into_bytes();
        bytes.extend_from_slice(&good[end..]);
        let error = PolicyFile::from_bytes(&bytes).unwrap_err().to_string();
        let payload = good.len() - end - 2;
        assert!(
            error.contains(&format!("come to {} bytes", payload + 4))
                && error.contains(&format!("payload line says {payload}")),
            "{error}"
        );
        let text = String::from_utf8_lossy(&good).replace("NAVFI-POLICY 1", "NAVFI-POLICY 4");
        assert!(matches!(
            PolicyFile::from_bytes(text.as_bytes()),
            Err(Error::UnsupportedVersion { .. })
        ));
    }

    #[test]
    fn a_file_of_another_shape_is_refused_and_nothing_is_written() {
        let file = PolicyFile::from_bytes(&bytes()).unwrap();
        let mut other = [
            Buffer::new("fc1.weights", Format::fixed(1, 4, 11), 4).unwrap(),
            Buffer::new("fc1.bias", Format::fixed(1, 4, 11), 1).unwrap(),
        ];
        let error = file
            .load_into("test", &mut other.iter_mut().collect::<Vec<_>>())
            .unwrap_err();
        assert!(error.to_string().contains("fc1.weights"), "{error}");
        assert!(other.iter().all(|b| b.words().iter().all(|&w| w == 0)));
        let error = file
            .load_into("c3f2", &mut other.iter_mut().collect::<Vec<_>>())
            .unwrap_err();
        assert!(error.to_string().contains("c3f2"), "{error}");
    }

    #[test]
    fn a_stored_profile_round_trips_and_leaves_the_network_alone() {
        let plain = bytes();
        assert!(
            plain.starts_with(b"NAVFI-POLICY 1\n"),
            "no profile: version 1"
        );
        let sites = sites();
        let mut profile = RangeProfile::default();
        let activation =
            Buffer::from_values("fc1.activation", Format::fixed(1, 7, 8), &[-0.5, 3.25]).unwrap();
        profile.observe(&activation);
        let file =
            PolicyFile::of("test", "{}", &sites.iter().collect::<Vec<_>>()).with_profile(&profile);
        let with = file.to_bytes();
        assert!(with.starts_with(b"NAVFI-POLICY 2\n"));
        let read = PolicyFile::from_bytes(&with).unwrap();
        assert_eq!(read.profile().unwrap(), Some(profile.clone()));
        assert_eq!(
            read.profile().unwrap().unwrap().range("fc1.activation"),
            Some((-0.5, 3.25))
        );
        assert_eq!(
            PolicyFile::from_bytes(&plain).unwrap().profile().unwrap(),
            None
        );
        let mut fresh = [
            Buffer::new("fc1.weights", Format::fixed(1, 4, 11), 3).unwrap(),
            Buffer::new("fc1.bias", Format::fixed(1, 4, 11), 1).unwrap(),
        ];
        read.load_into("test", &mut fresh.iter_mut().collect::<Vec<_>>())
            .unwrap();
        assert_eq!(fresh[0].words(), sites[0].words());
    }
}
