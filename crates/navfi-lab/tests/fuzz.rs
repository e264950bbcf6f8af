//! A stable-Rust fuzzer of every parser and file reader: the valid inputs navfi ships (fault
//! specs, format names, maps, campaign files, policy files, stores, ONNX models, Slurm job
//! settings), mutated byte by byte (ONNX models also field by field: sizes, pads and strides
//! set to hostile numbers), must give a value or an error, never a panic or a hang; what
//! is accepted must keep its promise (a spec prints back to itself, an accepted Slurm value
//! goes into its `#SBATCH` line as one word, an imported model runs a pass).
//!
//! `cargo test -p navfi-lab --test fuzz` runs a short pass (`NAVFI_FUZZ_CASES` inputs a
//! parser, default 2,000); `NAVFI_FUZZ_CASES=10000000 cargo test --release -p navfi-lab
//! --test fuzz -- --nocapture` is a long run, printing each parser's count and slowest input
//! (with `TMPDIR=/dev/shm` the store fuzzer's file per input is 1.7x faster; 10 million each
//! took 1 h 27 min at nice 19 on 2 shared cores; the figures of the last long run are in
//! tests/README.md).
//! Every input derives from `NAVFI_FUZZ_SEED` (default 1), so a failure reproduces; a parser
//! slower than 2 s on one input (or any, with `NAVFI_FUZZ_KEEP=1`) writes its slowest input
//! beside the test binary.

use navfi_core::{FaultSpec, Format, TrialRng, TrialSeed};
use navfi_lab::shipped::{CAMPAIGNS, POLICIES};
use navfi_lab::{Campaign, RunOptions, Silent, Store, run};
use navfi_nn::PolicyFile;
use rand::RngExt;
use std::time::{Duration, Instant};

/// Inputs a parser, from the environment.
fn cases() -> u64 {
    std::env::var("NAVFI_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// The stream of one parser's inputs.
fn stream(parser: &str) -> TrialRng {
    let seed = std::env::var("NAVFI_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    TrialSeed::derive(seed, parser, 0).stream("fuzz")
}

/// Bytes a grammar cares about, tried more often than chance would.
const INTERESTING: &[u8] = b"\0\n\r\t =:;,.|*?[]{}()\"'#-+0123456789eEqQ\xff\x80";

/// `seed` changed by 1 to 8 random edits: bit flips, bytes replaced, inserted or deleted,
/// a run deleted or repeated, or a piece of `other` spliced in.
fn mutate(seed: &[u8], other: &[u8], rng: &mut TrialRng) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for _ in 0..rng.random_range(1..=8u32) {
        let len = bytes.len();
        let at = if len == 0 {
            0
        } else {
            rng.random_range(0..len)
        };
        match rng.random_range(0..7u32) {
            0 if len > 0 => bytes[at] ^= 1 << rng.random_range(0..8u32),
            1 if len > 0 => bytes[at] = INTERESTING[rng.random_range(0..INTERESTING.len())],
            2 => bytes.insert(at, INTERESTING[rng.random_range(0..INTERESTING.len())]),
            3 if len > 0 => {
                let end = (at + rng.random_range(1..=16usize)).min(len);
                bytes.drain(at..end);
            }
            4 if len > 0 => {
                let end = (at + rng.random_range(1..=16usize)).min(len);
                let run: Vec<u8> = bytes[at..end].to_vec();
                let times = rng.random_range(1..=4usize);
                for _ in 0..times {
                    bytes.splice(at..at, run.iter().copied());
                }
            }
            5 if !other.is_empty() => {
                let from = rng.random_range(0..other.len());
                let end = (from + rng.random_range(1..=32usize)).min(other.len());
                bytes.splice(at..at, other[from..end].iter().copied());
            }
            6 if len > 0 => bytes.truncate(at),
            _ => bytes.push(rng.random::<u8>()),
        }
    }
    bytes
}

/// Runs `parse` on `cases()` mutations of `seeds`; returns the slowest input's time. The
/// slowest input is kept, and written beside the test binary when it fails the time limit,
/// so that it can be read and run again.
fn fuzz(name: &str, seeds: &[Vec<u8>], mut parse: impl FnMut(&[u8])) -> Duration {
    let mut rng = stream(name);
    let (mut slowest, mut slowest_input, mut slowest_case) = (Duration::ZERO, Vec::new(), 0);
    let count = cases();
    for case in 0..count {
        let seed = &seeds[rng.random_range(0..seeds.len())];
        let other = &seeds[rng.random_range(0..seeds.len())];
        let input = mutate(seed, other, &mut rng);
        let start = Instant::now();
        parse(&input);
        let took = start.elapsed();
        if took > slowest {
            (slowest, slowest_case) = (took, case);
            slowest_input.clone_from(&input);
        }
    }
    eprintln!("fuzz {name}: {count} inputs, no panic, slowest {slowest:?} (input {slowest_case})");
    // A hang shows as an input far slower than any parse: a second is thousands of them.
    let too_slow = slowest >= Duration::from_secs(2);
    let kept = std::env::current_exe()
        .unwrap()
        .with_file_name(format!("fuzz-slowest-{}.bin", name.replace(' ', "-")));
    if too_slow || std::env::var_os("NAVFI_FUZZ_KEEP").is_some() {
        std::fs::write(&kept, &slowest_input).unwrap();
        eprintln!("fuzz {name}: the slowest input is in {}", kept.display());
    }
    assert!(
        !too_slow,
        "{name}: input {slowest_case} took {slowest:?}; it is in {}",
        kept.display()
    );
    slowest
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn fault_specs_and_format_names() {
    let mut specs: Vec<Vec<u8>> = navfi_core::fault::GRAMMAR_HELP
        .lines()
        .skip_while(|l| !l.starts_with("Examples:"))
        .skip(1)
        .map(|l| l.trim().as_bytes().to_vec())
        .filter(|l| !l.is_empty())
        .collect();
    specs.push(b"stuck0:count=3:bits=0,3,7:site=fc?.weights|guard.*:mode=t1:episode=2".to_vec());
    fuzz("fault spec", &specs, |bytes| {
        if let Ok(spec) = text(bytes).parse::<FaultSpec>() {
            // What parses displays as a spec that parses back to it.
            assert_eq!(spec.to_string().parse::<FaultSpec>().unwrap(), spec);
        }
    });
    let formats: Vec<Vec<u8>> = [
        "Q(1,4,11)",
        "q1.7.8",
        "Q(1,10,5)",
        "q0.0.8",
        "fp16",
        "bf16",
        "fp32",
    ]
    .iter()
    .map(|f| f.as_bytes().to_vec())
    .collect();
    fuzz("format name", &formats, |bytes| {
        if let Ok(format) = text(bytes).parse::<Format>() {
            assert_eq!(format.to_string().parse::<Format>().unwrap(), format);
        }
    });
}

#[test]
fn grid_maps() {
    let maps: Vec<Vec<u8>> = navfi_rl::gridworld::SHIPPED_MAPS
        .iter()
        .map(|(_, text)| text.as_bytes().to_vec())
        .collect();
    fuzz("grid map", &maps, |bytes| {
        if let Ok(map) = navfi_rl::GridMap::parse(&text(bytes), "fuzz.txt") {
            let _ = map.shortest_path_length();
        }
    });
}

#[test]
fn campaign_files() {
    let seeds: Vec<Vec<u8>> = CAMPAIGNS
        .iter()
        .map(|(_, t)| t.as_bytes().to_vec())
        .collect();
    let mut rng = stream("campaign policies");
    fuzz("campaign file", &seeds, |bytes| {
        // Most inputs read no policy (loading one, 0.2 s, is the slow part); a few the real one.
        let load = rng.random_range(0..1024u32) == 0;
        let _ = Campaign::parse(&text(bytes), "fuzz.toml", |path| {
            match POLICIES.iter().find(|(name, _)| load && *name == path) {
                Some((_, bytes)) => Ok(bytes.to_vec()),
                None => Err(format!("no file {path}")),
            }
        });
    });
}

#[test]
fn policy_files() {
    // A small policy file made here (a real one is 5 MB: its header is what a mutation
    // reaches; the payload is under the checksum), and the real header with its payload cut.
    let sites = [
        navfi_core::Buffer::from_values("fc1.weights", Format::fixed(1, 4, 11), &[0.5, -1.25, 3.0])
            .unwrap(),
        navfi_core::Buffer::from_values("fc1.bias", Format::fixed(1, 4, 11), &[0.125]).unwrap(),
    ];
    let small =
        PolicyFile::of("c3f2", "{\"seed\":1}", &sites.iter().collect::<Vec<_>>()).to_bytes();
    let real = POLICIES[0].1;
    let header_end = real.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    // An imported model's file (version 3: a graph after the words).
    let model = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../navfi-nn/tests/onnx/mlp.onnx"
    ))
    .unwrap();
    let imported = navfi_nn::OnnxNetwork::from_bytes(
        &model,
        navfi_nn::Formats::uniform(Format::fixed(1, 4, 11)),
    )
    .unwrap()
    .policy_file("mlp.onnx", None)
    .to_bytes();
    let seeds = vec![small, real[..header_end + 64].to_vec(), imported];
    fuzz("policy file", &seeds, |bytes| {
        if let Ok(file) = PolicyFile::from_bytes(bytes) {
            let _ = file.profile();
            let _ = navfi_rl::drone::agent::load_policy_and_profile(bytes);
            let _ = navfi_nn::onnx::imported::ImportedModel::read(
                bytes,
                navfi_nn::Formats::uniform(Format::fixed(1, 7, 8)),
            );
        }
    });
}

#[test]
fn stores() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = Campaign::parse(
        "[campaign]\nname = \"fuzz\"\nseed = 1\nrepetitions = 2\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 120\n[[sweep]]\nmodel = \"none\"\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nepisode = 60\n",
        "fuzz.toml",
        |path| Err(format!("no file {path}")),
    )
    .unwrap();
    let path = dir.path().join("seed.sqlite");
    let mut store = Store::open(&path, &campaign, false).unwrap();
    let options = RunOptions {
        threads: 1,
        ..RunOptions::default()
    };
    run(&campaign, &mut store, &options, &mut Silent).unwrap();
    drop(store);
    let seeds = vec![std::fs::read(&path).unwrap()];
    let target = dir.path().join("fuzzed.sqlite");
    fuzz("store", &seeds, |bytes| {
        std::fs::write(&target, bytes).unwrap();
        for suffix in ["-wal", "-shm"] {
            let _ = std::fs::remove_file(format!("{}{suffix}", target.display()));
        }
        if let Ok(store) = Store::open_read_only(&target) {
            let _ = store.records();
            let _ = store.campaign();
            let _ = store.count();
        }
    });
}

/// The ONNX fixtures navfi's import tests use.
fn onnx_fixtures() -> Vec<Vec<u8>> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../navfi-nn/tests/onnx/");
    ["mlp", "cnn", "matmul", "grid", "grid_coordinates", "drone"]
        .iter()
        .map(|name| std::fs::read(format!("{dir}{name}.onnx")).unwrap())
        .collect()
}

/// A number a crafted model might hold where a size goes.
fn hostile_number(rng: &mut TrialRng) -> i64 {
    const NUMBERS: [i64; 12] = [
        0,
        1,
        -1,
        2,
        3,
        7,
        1 << 16,
        1 << 31,
        4_000_000_000,
        1 << 32,
        1 << 62,
        i64::MAX,
    ];
    match rng.random_range(0..3u32) {
        0 => rng.random_range(-4..64),
        1 => -NUMBERS[rng.random_range(0..NUMBERS.len())],
        _ => NUMBERS[rng.random_range(0..NUMBERS.len())],
    }
}

/// `model` with one of its sizes set to a hostile number: an initializer's or the input's
/// dimension, or an integer attribute of a node (pads, strides, kernel_shape, axis).
fn with_hostile_size(model: &[u8], rng: &mut TrialRng) -> Vec<u8> {
    use navfi_nn::onnx::proto;
    use prost::Message;
    let mut decoded = proto::ModelProto::decode(model).expect("fixtures decode");
    let graph = decoded.graph.as_mut().expect("fixtures have a graph");
    let value = hostile_number(rng);
    match rng.random_range(0..3u32) {
        0 if !graph.initializer.is_empty() => {
            let k = rng.random_range(0..graph.initializer.len());
            let dims = &mut graph.initializer[k].dims;
            if dims.is_empty() {
                dims.push(value);
            } else {
                let d = rng.random_range(0..dims.len());
                dims[d] = value;
            }
        }
        1 => {
            let input = &mut graph.input[0];
            if let Some(proto::type_proto::Value::TensorType(tensor)) =
                input.r#type.as_mut().and_then(|t| t.value.as_mut())
                && let Some(shape) = tensor.shape.as_mut()
                && !shape.dim.is_empty()
            {
                let d = rng.random_range(0..shape.dim.len());
                shape.dim[d].value =
                    Some(proto::tensor_shape_proto::dimension::Value::DimValue(value));
            }
        }
        _ if !graph.node.is_empty() => {
            let k = rng.random_range(0..graph.node.len());
            let node = &mut graph.node[k];
            let names = ["pads", "strides", "kernel_shape", "axis", "transB"];
            let name = names[rng.random_range(0..names.len())];
            node.attribute.retain(|a| a.name != name);
            let width = if name == "pads" { 4 } else { 2 };
            node.attribute.push(proto::AttributeProto {
                name: name.into(),
                i: value,
                ints: (0..width).map(|_| hostile_number(rng)).collect(),
                r#type: if matches!(name, "axis" | "transB") {
                    2
                } else {
                    7
                },
                ..Default::default()
            });
        }
        _ => {}
    }
    decoded.encode_to_vec()
}

#[test]
fn onnx_models() {
    let seeds = onnx_fixtures();
    let formats = navfi_nn::Formats::uniform(Format::fixed(1, 7, 8));
    let mut rng = stream("onnx structure");
    fuzz("onnx model", &seeds, |bytes| {
        // Half the inputs byte-mutated (the protobuf reader), half a fixture with one size
        // made hostile (the checks on shapes, pads, strides and sizes).
        let input = if rng.random_range(0..2u32) == 0 {
            bytes.to_vec()
        } else {
            let seed = &seeds[rng.random_range(0..seeds.len())];
            with_hostile_size(seed, &mut rng)
        };
        if let Ok(mut network) = navfi_nn::OnnxNetwork::from_bytes(&input, formats) {
            // What imports runs: a pass of zeros gives one value an output.
            let zeros = vec![0.0; network.inputs()];
            let outputs = network.outputs();
            assert_eq!(network.forward(&zeros, &mut |_| {}).len(), outputs);
        }
    });
}

#[test]
fn slurm_job_settings() {
    use navfi_lab::slurm::{JobSettings, Manifest};
    let campaign = Campaign::parse(
        "[campaign]\nname = \"fuzz\"\nseed = 1\nrepetitions = 4\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 20\n[[sweep]]\nmodel = \"none\"\n",
        "fuzz.toml",
        |path| Err(format!("no file {path}")),
    )
    .unwrap();
    let folder = std::path::Path::new("/scratch/run");
    let manifest = Manifest::new(
        &campaign,
        std::path::Path::new("/home/me/c.toml"),
        2,
        std::path::Path::new("/opt/navfi"),
        folder,
    )
    .unwrap();
    let seeds: Vec<Vec<u8>> = [
        "short",
        "gpu,long.q",
        "proj-42_a",
        "4G",
        "500M",
        "1-02:00:00",
        "30",
        "10:00",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    let mut rng = stream("slurm option");
    fuzz("slurm option", &seeds, |bytes| {
        let value = text(bytes);
        let plain = JobSettings {
            partition: Some("short".into()),
            account: Some("me".into()),
            time: "01:00:00".into(),
            cpus_per_task: 1,
            mem: Some("1G".into()),
        };
        let (option, settings) = match rng.random_range(0..4u32) {
            0 => (
                "partition",
                JobSettings {
                    partition: Some(value.clone()),
                    ..plain
                },
            ),
            1 => (
                "account",
                JobSettings {
                    account: Some(value.clone()),
                    ..plain
                },
            ),
            2 => (
                "mem",
                JobSettings {
                    mem: Some(value.clone()),
                    ..plain
                },
            ),
            _ => (
                "time",
                JobSettings {
                    time: value.clone(),
                    ..plain
                },
            ),
        };
        let Ok(script) = manifest.array_script(folder, &settings, &[0, 1]) else {
            return;
        };
        // Accepted: the value is one word of the script's own line, and every other line
        // is a comment, an #SBATCH line or a command navfi writes.
        let line = format!("#SBATCH --{option}={value}\n");
        assert!(script.contains(&line), "{value:?}");
        assert!(
            !value.is_empty()
                && value
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"_-.,:".contains(&b)),
            "{option} {value:?} accepted"
        );
        for line in script.lines() {
            assert!(
                line.starts_with('#')
                    || line.starts_with("set -euo pipefail")
                    || line.starts_with("shard=")
                    || line.starts_with("exec '"),
                "{line:?}"
            );
        }
    });
}
