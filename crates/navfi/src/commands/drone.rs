//! `navfi drone`: look at what the policy sees (`render`, `map`), train and fine-tune it,
//! and fly it, with or without faults.

use crate::commands::campaign::lab_error;
use crate::commands::{parse_fault, parse_format};
use crate::exit::input;
use crate::output;
use crate::output::write_png;
use anyhow::Context;
use navfi_core::{FaultSpec, Format, Protection, TrialSeed};
use navfi_lab::experiment::{FlightRequest, FlyPolicy, fly_flights};
use navfi_lab::filters::{conv1_filters_picture, conv1_weights};
use navfi_lab::top_view::{self, TopView};
use navfi_nn::c3f2::C3f2;
use navfi_nn::guard::{GuardComparison, GuardMode, RangeProfile};
use navfi_nn::onnx::imported::{self, ImportedModel};
use navfi_rl::drone::Pose;
use navfi_rl::drone::agent::{
    DroneSettings, DroneTrainer, PolicyConfig, Trainable, initial_network, load_policy_and_profile,
    policy_bytes, stored_profile,
};
use navfi_rl::drone::camera::{RANGE, SIDE, render};
use navfi_rl::drone::maps::DroneMap;
use std::path::Path;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `navfi drone`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Render the camera image (and its depth) from a pose.
    Render(RenderArgs),
    /// Draw the map from above, with its spawn poses.
    Map(MapArgs),
    /// Fly episodes with a trained policy file, or a simple policy (straight ahead, or
    /// uniformly random actions), and report Mean Safe Flight with its interval.
    #[command(after_help = "Examples:
  navfi drone fly --map long --policy models/drone-long.navfi --episodes 20
  navfi drone fly --map long --policy models/drone-long.navfi --fault flip:ber=1e-4:site=*.weights --guard zero
  navfi drone fly --map vanleer --policy random --episodes 10   # a baseline without a policy")]
    Fly(FlyArgs),
    /// Train the C3F2 Double DQN policy offline, every layer, checkpointing as it goes and
    /// resuming from the checkpoint after an interruption.
    Train(TrainArgs),
    /// Fine-tune fc1 and fc2 of a policy online with conv1-conv3 frozen (their features of
    /// stored states cached), checkpointing and resuming as `train` does.
    Finetune(FinetuneArgs),
    /// Rewrite a policy file: its weights rounded (to nearest) into other formats, if given,
    /// and the range guard's profile stored (train and finetune store it already).
    Convert(ConvertArgs),
    /// What offline training did to a policy's layers: each parameter buffer's distance from
    /// the initialisation its run started from (and, with -o, conv1's filters as a PNG).
    Filters(FiltersArgs),
    /// Write a policy file's C3F2 network as an ONNX model (opset 13: Conv, Relu, MaxPool,
    /// Flatten, Gemm; its weights as they decode, in fp32), named as navfi's sites.
    ExportOnnx(ExportOnnxArgs),
}

/// Arguments of `navfi drone filters`.
#[derive(clap::Args)]
pub struct FiltersArgs {
    /// The policy file.
    #[arg(long)]
    policy: PathBuf,
    /// Seed of the run whose initialisation to measure against: by default the policy's own
    /// (an offline `train` run); a fine-tuned policy's convolutions come from the offline
    /// policy it started from, so give that run's seed.
    #[arg(long)]
    init_seed: Option<u64>,
    /// Write conv1's filters here (PNG; 12 a row, each scaled to its largest magnitude,
    /// grey 0, red/green/blue the weight on that input plane).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Write what training changed in conv1's filters here (PNG of now - start, drawn as
    /// -o draws the filters): the learned part, which the start's noise hides.
    #[arg(long)]
    change: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Arguments of `navfi drone export-onnx`.
#[derive(clap::Args)]
pub struct ExportOnnxArgs {
    /// The policy file.
    #[arg(long)]
    policy: PathBuf,
    /// The ONNX file to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Arguments of `navfi drone convert`.
#[derive(clap::Args)]
pub struct ConvertArgs {
    /// The policy file.
    #[arg(long)]
    policy: PathBuf,
    /// Round the weights and biases into this format (default: keep the file's).
    #[arg(long, value_parser = parse_format)]
    weight_format: Option<Format>,
    /// Run the inference buffers in this format (default: keep the file's).
    #[arg(long, value_parser = parse_format)]
    activation_format: Option<Format>,
    /// Seed of the random flights whose frames the profile covers (50 steps from each
    /// spawn of the policy's map).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The policy file to write.
    #[arg(short, long)]
    output: PathBuf,
}

/// Arguments of `navfi drone train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// The map: long or vanleer.
    #[arg(long)]
    map: String,
    /// Environment steps (iterations) of the run.
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
    /// Directory of the run's checkpoint (`checkpoint.navfi`) and episode log
    /// (`episodes.csv`); a run finds its checkpoint there and resumes from it, with the same
    /// settings but for `--iterations`, which may extend the run or end it at the checkpoint.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Iterations between checkpoints.
    #[arg(long, default_value_t = 1000)]
    checkpoint_every: u64,
    /// Adam's step size.
    #[arg(long, default_value_t = 1e-4)]
    learning_rate: f32,
    /// Steps before learning starts.
    #[arg(long, default_value_t = 1000)]
    warmup: u64,
    /// The step by which the greedy probability reaches 1 - e^-2 (then capped at 0.95).
    #[arg(long, default_value_t = 15_000)]
    ramp_end: u64,
    /// Seed of the run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Format of the weights and biases (a starting policy's are rounded into it).
    #[arg(long, default_value = "q1.4.11", value_parser = parse_format)]
    weight_format: Format,
    /// Format of the inference buffers (input, activations, output).
    #[arg(long, default_value = "q1.7.8", value_parser = parse_format)]
    activation_format: Format,
    /// Train robustly: every learning step's pass on the learned layers' parameters with
    /// fresh bit flips at this BER, in (0, 0.5] (random bit error training, RandBET; the
    /// update on the clean parameters; the flips in every layer offline, in fc1 and fc2
    /// when fine-tuning).
    #[arg(long)]
    robust_ber: Option<f64>,
    /// With --robust-ber: keep every learned parameter in [-C, C] after each update
    /// (positive, at most the weight format's largest magnitude).
    #[arg(long, requires = "robust_ber")]
    robust_clip: Option<f32>,
    /// The policy file to write at the end.
    #[arg(short, long)]
    output: PathBuf,
    /// Threads of each learning step's convolutions (default: one per core); the run's
    /// numbers are the same whatever the count.
    #[arg(long)]
    threads: Option<usize>,
}

/// Arguments of `navfi drone finetune`.
#[derive(clap::Args)]
pub struct FinetuneArgs {
    /// The policy file to start from (e.g. from `navfi drone train`).
    #[arg(long)]
    policy: PathBuf,
    #[command(flatten)]
    train: TrainArgs,
}

/// What flies, where and under which faults: the arguments `fly` and `map` share.
#[derive(clap::Args)]
pub struct FlightArgs {
    /// The map: long or vanleer.
    #[arg(long)]
    map: String,
    /// The policy: a policy file, an ONNX model (.onnx: the observation, 1 x 3 x 103 x 103,
    /// to 25 action values), `straight` (action 12) or `random` (uniform actions). `fly`
    /// flies `random` without one; `map` draws no flights without one.
    #[arg(long)]
    policy: Option<String>,
    /// Format of an ONNX model's weights and biases.
    #[arg(long, value_parser = super::parse_format, default_value = "q1.4.11")]
    weight_format: navfi_core::Format,
    /// Format of an ONNX model's input and node outputs.
    #[arg(long, value_parser = super::parse_format, default_value = "q1.7.8")]
    activation_format: navfi_core::Format,
    /// Episodes, cycling through the map's spawn poses (default: 40 for `fly`, 6 for `map`).
    #[arg(long)]
    episodes: Option<u32>,
    /// Step cap of an episode.
    #[arg(long, default_value_t = 500)]
    cap: u32,
    /// Seed of the action noise (and the random policy, and the faults).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A fault to inject into a policy file's network (repeatable), e.g.
    /// `flip:ber=1e-4:site=*.weights` (see `navfi faults`); the episodes share one fault
    /// stream, each starting from a clean copy of the network.
    #[arg(long = "fault", value_parser = parse_fault)]
    faults: Vec<FaultSpec>,
    /// Run the range guard on a policy file's network, with the profile the file stores:
    /// flagged values read as zero (`zero`, the paper's) or as the bound (`clip`, Ranger's).
    #[arg(long, value_parser = ["zero", "clip"])]
    guard: Option<String>,
    /// What the guard compares of a fixed-point value: its sign and integer bits (the
    /// paper's) or the whole value (what a format without integer bits, like Q(1,0,15),
    /// needs to see a flip below the binary point).
    #[arg(long, value_parser = ["integer-bits", "whole-value"], default_value = "integer-bits", requires = "guard")]
    guard_compares: String,
    /// Put a policy file's network in a memory under a redundancy code instead (see the
    /// campaigns' `secded`, `parity`, `tmr` mitigations): the code's own bits take strikes
    /// at the faults' BER too, and alarms count the reads it detected. Bit flips at a BER
    /// only.
    #[arg(long, value_parser = ["secded", "parity", "tmr"])]
    code: Option<String>,
}

/// Arguments of `navfi drone fly`.
#[derive(clap::Args)]
pub struct FlyArgs {
    #[command(flatten)]
    flight: FlightArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Arguments of `navfi drone render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// The map: long or vanleer.
    #[arg(long)]
    map: String,
    /// The pose `x,y,z,yaw` (metres, degrees); default: the map's first spawn.
    #[arg(long, allow_hyphen_values = true)]
    pose: Option<String>,
    /// Or the map's spawn number K (from 0).
    #[arg(long, conflicts_with = "pose")]
    spawn: Option<usize>,
    /// The PNG to write (103 x 103 colour, scaled up by --scale).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write the depth image here (near is bright, 20 m and beyond black).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Pixel scale of the PNGs.
    #[arg(long, default_value_t = 4)]
    scale: u32,
}

/// Arguments of `navfi drone map`.
#[derive(clap::Args)]
pub struct MapArgs {
    #[command(flatten)]
    flight: FlightArgs,
    /// The PNG to write.
    #[arg(short, long)]
    output: PathBuf,
    /// The height of the slice drawn, metres (clutter lower than it shows).
    #[arg(long, default_value_t = 0.5)]
    height: f32,
}

/// Runs `navfi drone`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Render(a) => render_command(a),
        Command::Map(a) => map_command(a),
        Command::Fly(a) => fly_command(a),
        Command::Train(a) => train_command(a, None, Trainable::All),
        Command::Finetune(a) => train_command(&a.train, Some(&a.policy), Trainable::Head),
        Command::Convert(a) => convert_command(a),
        Command::ExportOnnx(a) => export_onnx_command(a),
        Command::Filters(a) => filters_command(a),
    }
}

fn filters_command(args: &FiltersArgs) -> anyhow::Result<()> {
    for (flag, path) in [("-o", &args.output), ("--change", &args.change)] {
        if let Some(path) = path {
            output::check_output_file(flag, path, &[("--policy", &args.policy)])?;
        }
    }
    let (network, config, _) = read_policy(&args.policy)?;
    let seed = match (args.init_seed, config.settings.trainable) {
        (Some(seed), _) => seed,
        (None, Trainable::All) => config.seed,
        (None, Trainable::Head) => {
            return Err(input(format!(
                "--init-seed: {} was fine-tuned (its convolutions are the policy it started from): give the seed of the offline run that made that one",
                args.policy.display()
            )));
        }
    };
    let initial = initial_network(&config.settings, TrialSeed::from_value(seed))
        .map_err(|e| input(format!("--policy {}: {e}", args.policy.display())))?;
    let changes = navfi_lab::filters::layer_changes(&network, &initial);
    let (now, start) = (conv1_weights(&network), conv1_weights(&initial));
    let change: Vec<f32> = now.iter().zip(&start).map(|(a, b)| a - b).collect();
    for (path, weights) in [(&args.output, &now), (&args.change, &change)] {
        if let Some(path) = path {
            let (width, height, rgb) = conv1_filters_picture(weights);
            write_png(path, width, height, &rgb)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    if args.json {
        let report = serde_json::json!({
            "policy": args.policy.display().to_string(),
            "init_seed": seed,
            "iterations": config.iterations,
            "layers": changes,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{} ({} iterations; against the initialisation of seed {seed}):",
        args.policy.display(),
        config.iterations
    );
    println!(
        "{:<14} {:>8} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "site", "words", "rms", "rms start", "rms move", "distance", "changed"
    );
    for c in &changes {
        let distance = c
            .relative_distance
            .map_or("-".to_string(), |d| format!("{d:.4}"));
        println!(
            "{:<14} {:>8} {:>9.5} {:>9.5} {:>9.5} {distance:>9} {:>7.1}%",
            c.site,
            c.words,
            c.rms,
            c.initial_rms,
            c.rms_change,
            100.0 * c.changed_fraction
        );
    }
    println!(
        "rms move: of now - start; distance: |now - start| / |start| (- where the start is 0); changed: words whose value moved"
    );
    Ok(())
}

/// Whether the policy file at `path` holds an imported model (`navfi import`) rather than a
/// C3F2 network; errors (exit 2) where it cannot be read.
fn is_imported(path: &str) -> anyhow::Result<bool> {
    let mut head = [0u8; 64];
    let read = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .map_err(|e| input(format!("--policy {path}: cannot read it: {e}")))?;
    let text = String::from_utf8_lossy(&head[..read]);
    Ok(text.starts_with("NAVFI-POLICY")
        && text
            .lines()
            .nth(1)
            .is_some_and(|line| line == format!("network {}", imported::NETWORK)))
}

/// Reads a policy file and the guard profile it stores, with the file named in errors
/// (exit 2: the user's input).
fn read_policy(path: &Path) -> anyhow::Result<(C3f2, PolicyConfig, Option<RangeProfile>)> {
    let bytes = std::fs::read(path)
        .map_err(|e| input(format!("--policy {}: cannot read it: {e}", path.display())))?;
    load_policy_and_profile(&bytes).map_err(|e| input(format!("--policy {}: {e}", path.display())))
}

fn export_onnx_command(args: &ExportOnnxArgs) -> anyhow::Result<()> {
    output::check_output_file("-o", &args.output, &[("--policy", &args.policy)])?;
    let (network, ..) = read_policy(&args.policy)?;
    let bytes = network.to_onnx();
    output::write_atomically(&args.output, &bytes)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: the C3F2 network of {} as ONNX ({} bytes)",
        args.output.display(),
        args.policy.display(),
        bytes.len()
    );
    Ok(())
}

fn convert_command(args: &ConvertArgs) -> anyhow::Result<()> {
    output::check_output_file("-o", &args.output, &[("--policy", &args.policy)])?;
    let (network, mut config, _) = read_policy(&args.policy)?;
    let map = load(&config.settings.map)?;
    config.settings.weight_format = args.weight_format.unwrap_or(config.settings.weight_format);
    config.settings.activation_format = args
        .activation_format
        .unwrap_or(config.settings.activation_format);
    let mut converted = C3f2::new(
        navfi_nn::Formats {
            weights: config.settings.weight_format,
            activations: config.settings.activation_format,
        },
        &mut TrialSeed::from_value(0).stream("init"),
    )
    .map_err(|e| input(format!("--weight-format / --activation-format: {e}")))?;
    converted.copy_parameters_from(&network, false);
    let profile = stored_profile(&converted, &map, args.seed);
    config.navfi_version = env!("CARGO_PKG_VERSION").to_string();
    output::write_atomically(
        &args.output,
        &policy_bytes(&converted, &config, Some(&profile)),
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "policy: weights {}, activations {}, guard profile of {} sites (seed {}): {}",
        config.settings.weight_format,
        config.settings.activation_format,
        profile.buffers().len(),
        args.seed,
        args.output.display()
    );
    Ok(())
}

fn train_command(
    args: &TrainArgs,
    start: Option<&Path>,
    trainable: Trainable,
) -> anyhow::Result<()> {
    // Before the training: its end must be able to write the policy.
    let inputs: Vec<(&str, &Path)> = start.map(|s| ("--policy", s)).into_iter().collect();
    output::check_output_file("-o", &args.output, &inputs)?;
    let map = load(&args.map)?;
    let settings = DroneSettings {
        map: map.name.to_string(),
        iterations: args.iterations,
        trainable,
        learning_rate: args.learning_rate,
        warmup: args.warmup,
        ramp_end: args.ramp_end,
        weight_format: args.weight_format,
        activation_format: args.activation_format,
        robust: super::robust_training(args.robust_ber, args.robust_clip),
        ..DroneSettings::default()
    };
    settings.validate().map_err(super::settings_error)?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    navfi_lab::runner::check_threads(threads).map_err(lab_error)?;
    if args.checkpoint_every == 0 {
        return Err(input("--checkpoint-every: must be at least 1"));
    }
    std::fs::create_dir_all(&args.checkpoint)
        .with_context(|| format!("creating {}", args.checkpoint.display()))?;
    let checkpoint = args.checkpoint.join("checkpoint.navfi");
    // The checkpoint folder's files are this run's: neither the policy it starts from nor
    // the policy it writes may be one of them.
    let log_file = args.checkpoint.join("episodes.csv");
    output::check_output_file("--checkpoint", &log_file, &inputs)?;
    if start.is_some_and(|s| navfi_lab::files::same_file(s, &checkpoint)) {
        return Err(input(format!(
            "--policy {}: that is the checkpoint this run writes; start from a copy",
            checkpoint.display()
        )));
    }
    output::check_output_file(
        "-o",
        &args.output,
        &[
            ("checkpoint", checkpoint.as_path()),
            ("episode log", log_file.as_path()),
        ],
    )?;
    let seed = TrialSeed::from_value(args.seed);
    let mut trainer = if checkpoint.exists() {
        let bytes = std::fs::read(&checkpoint)
            .with_context(|| format!("reading {}", checkpoint.display()))?;
        let trainer = DroneTrainer::from_checkpoint(&bytes)
            .map_err(|e| input(format!("{}: {e}", checkpoint.display())))?;
        // --iterations may differ: a run is extended, or ended where its checkpoint is.
        let same_run = DroneSettings {
            iterations: trainer.settings().iterations,
            ..settings.clone()
        };
        if trainer.settings() != &same_run || trainer.snapshot().seed != args.seed {
            return Err(input(format!(
                "{}: a checkpoint of another run (settings or seed differ); give another --checkpoint directory or remove it",
                checkpoint.display()
            )));
        }
        let mut trainer = trainer;
        trainer
            .set_iterations(settings.iterations)
            .map_err(|e| input(format!("--iterations: {e}")))?;
        eprintln!(
            "resuming from {} at iteration {}",
            checkpoint.display(),
            trainer.iteration()
        );
        trainer
    } else {
        let initial = start.map(read_policy).transpose()?;
        DroneTrainer::new(settings.clone(), seed, initial.as_ref().map(|(n, _, _)| n))
            .map_err(|e| input(e.to_string()))?
    };
    trainer.set_threads(threads);
    let began = Instant::now();
    let first = trainer.iteration();
    while trainer.iteration() < settings.iterations {
        let next = (trainer.iteration() / args.checkpoint_every + 1) * args.checkpoint_every;
        trainer.train_until(next)?;
        output::write_atomically(&checkpoint, &trainer.checkpoint_bytes())
            .with_context(|| format!("writing {}", checkpoint.display()))?;
        let mut log = String::from("episode,iteration,distance,steps,reward\n");
        for (k, e) in trainer.episodes().iter().enumerate() {
            log.push_str(&format!(
                "{k},{},{},{},{}\n",
                e.iteration, e.distance, e.steps, e.reward
            ));
        }
        output::write_atomically(&log_file, log.as_bytes())?;
        let recent = &trainer.episodes()[trainer.episodes().len().saturating_sub(20)..];
        let mean = recent.iter().map(|e| e.distance).sum::<f32>() / recent.len().max(1) as f32;
        let seconds = began.elapsed().as_secs_f64();
        eprintln!(
            "iteration {} of {}: {} episodes, last 20 flew {mean:.2} m on average; {:.1} iterations/s",
            trainer.iteration(),
            settings.iterations,
            trainer.episodes().len(),
            (trainer.iteration() - first) as f64 / seconds.max(1e-9)
        );
    }
    let config = PolicyConfig {
        settings: settings.clone(),
        seed: args.seed,
        iterations: trainer.iteration(),
        navfi_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    // The guard's profile, stored with the policy: frames of random flights from the spawns.
    let profile = stored_profile(trainer.network(), &map, args.seed);
    output::write_atomically(
        &args.output,
        &policy_bytes(trainer.network(), &config, Some(&profile)),
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("policy: {}", args.output.display());
    Ok(())
}

fn load(name: &str) -> anyhow::Result<DroneMap> {
    DroneMap::named(name)
        .ok_or_else(|| input(format!("--map {name}: not a drone map (long, vanleer)")))
}

fn parse_pose(text: &str) -> anyhow::Result<Pose> {
    let numbers: Vec<f32> = text
        .split(',')
        .map(|p| p.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            input(format!(
                "--pose {text}: expected x,y,z,yaw in metres and degrees"
            ))
        })?;
    let [x, y, z, yaw] = numbers[..] else {
        return Err(input(format!(
            "--pose {text}: expected four numbers x,y,z,yaw"
        )));
    };
    Ok(Pose {
        x,
        y,
        z,
        yaw: yaw.to_radians(),
    })
}

/// Nearest-neighbour scaling of an RGB image.
fn scale_up(rgb: &[u8], side: usize, scale: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(rgb.len() * scale * scale);
    for row in 0..side * scale {
        for col in 0..side * scale {
            let p = (row / scale) * side + col / scale;
            out.extend_from_slice(&rgb[3 * p..3 * p + 3]);
        }
    }
    out
}

fn render_command(args: &RenderArgs) -> anyhow::Result<()> {
    let map = load(&args.map)?;
    let pose = match (&args.pose, args.spawn) {
        (Some(text), _) => parse_pose(text)?,
        (None, Some(k)) => *map.spawns.get(k).ok_or_else(|| {
            input(format!(
                "--spawn {k}: the map has {} spawns",
                map.spawns.len()
            ))
        })?,
        (None, None) => map.spawns[0],
    };
    let world = map.world();
    if world.collides([pose.x, pose.y, pose.z], navfi_rl::drone::RADIUS) {
        return Err(input(format!(
            "--pose: the drone's body at ({}, {}, {}) is inside geometry",
            pose.x, pose.y, pose.z
        )));
    }
    let frame = render(&world, &pose);
    let plane = SIDE * SIDE;
    let rgb: Vec<u8> = (0..plane)
        .flat_map(|p| (0..3).map(move |c| (c, p)))
        .map(|(c, p)| (frame.rgb[c * plane + p] * 255.0).round() as u8)
        .collect();
    if !(1..=16).contains(&args.scale) {
        return Err(input(format!("--scale {}: give 1 to 16", args.scale)));
    }
    let scale = args.scale as usize;
    let side = (SIDE * scale) as u32;
    write_png(&args.output, side, side, &scale_up(&rgb, SIDE, scale))
        .with_context(|| format!("writing {}", args.output.display()))?;
    if let Some(path) = &args.depth {
        let grey: Vec<u8> = frame
            .depth
            .iter()
            .flat_map(|d| {
                let v = ((1.0 - d / RANGE).clamp(0.0, 1.0) * 255.0).round() as u8;
                [v, v, v]
            })
            .collect();
        write_png(path, side, side, &scale_up(&grey, SIDE, scale))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let measure = navfi_rl::drone::obstacle_measure(&frame.depth);
    eprintln!(
        "{}: pose ({:.2}, {:.2}, {:.2}, yaw {:.1} deg), obstacle measure {measure:.3}{}",
        map.name,
        pose.x,
        pose.y,
        pose.z,
        pose.yaw.to_degrees(),
        if measure < 0.07 { " (a crash)" } else { "" }
    );
    Ok(())
}

fn map_command(args: &MapArgs) -> anyhow::Result<()> {
    let map = load(&args.flight.map)?;
    let mut view = TopView::of(&map, args.height);
    if let Some(policy) = &args.flight.policy {
        output::check_output_file("-o", &args.output, &[("--policy", Path::new(policy))])?;
        let episodes = args.flight.episodes.unwrap_or(6);
        let faulty = flight_request(&args.flight, policy, episodes, true)?;
        let clean = FlightRequest {
            faults: Vec::new(),
            ..faulty.clone()
        };
        let has_faults = !faulty.faults.is_empty();
        // Fault-free paths wide, faulty ones narrow on top: where they coincide (the same
        // seed's noise, until a fault changes an action) the red runs inside the blue.
        let mut flown = vec![("fault-free", fly_flights(clean).map_err(lab_error)?)];
        if has_faults {
            flown.push(("faulty", fly_flights(faulty).map_err(lab_error)?));
        }
        for (name, result) in &flown {
            let (width, colour, mark) = match *name {
                "faulty" => (2.0, top_view::FAULTY, top_view::COLLISION),
                _ => (5.0, top_view::FAULT_FREE, top_view::FAULT_FREE_COLLISION),
            };
            view.draw_flights(&result.paths, &result.flights, width, colour, mark);
        }
        for (name, result) in &flown {
            eprintln!(
                "{name} ({}): {} flights, Mean Safe Flight {:.2} m [{:.2}, {:.2}], {} collided, {} capped{}",
                if *name == "faulty" { "red" } else { "blue" },
                result.flights.len(),
                result.msf.estimate,
                result.msf.low,
                result.msf.high,
                result.flights.iter().filter(|f| f.collided).count(),
                result.capped,
                if *name == "faulty" {
                    format!(", {} faults applied", result.faults_applied)
                } else {
                    String::new()
                }
            );
        }
    }
    view.draw_spawns(&map.spawns);
    write_png(
        &args.output,
        view.width() as u32,
        view.height() as u32,
        view.rgb(),
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {} x {} m, {} spawns (green), slice at {} m, collisions marked X (black: faulty, navy: fault-free)",
        map.name,
        map.size[0],
        map.size[1],
        map.spawns.len(),
        args.height
    );
    Ok(())
}

/// The flights `args` ask for, of `policy`, `episodes` of them, traced or not.
fn flight_request(
    args: &FlightArgs,
    policy: &str,
    episodes: u32,
    trace: bool,
) -> anyhow::Result<FlightRequest> {
    let map = load(&args.map)?;
    let policy = match policy {
        "random" => FlyPolicy::Random,
        "straight" => FlyPolicy::Straight,
        file if file.ends_with(".onnx") || is_imported(file)? => {
            let bytes = std::fs::read(file)
                .map_err(|e| input(format!("--policy {file}: cannot read it: {e}")))?;
            let formats = navfi_nn::Formats {
                weights: args.weight_format,
                activations: args.activation_format,
            };
            let model = ImportedModel::read(&bytes, formats)
                .map_err(|e| input(format!("--policy {file}: {e}")))?;
            FlyPolicy::Onnx {
                network: Box::new(model.network),
                profile: model.profile,
            }
        }
        file => {
            let (network, _, profile) = read_policy(Path::new(file))?;
            FlyPolicy::Network {
                network: Box::new(network),
                profile,
            }
        }
    };
    Ok(FlightRequest {
        map,
        policy,
        episodes,
        cap: args.cap,
        seed: args.seed,
        faults: args.faults.clone(),
        guard: args.guard.as_deref().map(|mode| match mode {
            "zero" => GuardMode::Zero,
            _ => GuardMode::Clip,
        }),
        guard_compares: match args.guard_compares.as_str() {
            "whole-value" => GuardComparison::WholeValue,
            _ => GuardComparison::IntegerBits,
        },
        code: args.code.as_deref().map(|code| match code {
            "secded" => Protection::Secded,
            "parity" => Protection::Parity,
            _ => Protection::Tmr,
        }),
        trace,
    })
}

fn fly_command(args: &FlyArgs) -> anyhow::Result<()> {
    let flight = &args.flight;
    let policy = flight.policy.as_deref().unwrap_or("random");
    let request = flight_request(flight, policy, flight.episodes.unwrap_or(40), false)?;
    let map = request.map.clone();
    let result = fly_flights(request).map_err(lab_error)?;
    let (flights, interval, capped) = (&result.flights, &result.msf, result.capped);
    let (applied, alarms) = (result.faults_applied, result.alarms);
    let report = serde_json::json!({
        "map": map.name,
        "policy": policy,
        "episodes": flights.len(),
        "cap": flight.cap,
        "seed": flight.seed,
        "faults": flight.faults.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
        "faults_applied": applied,
        "guard": flight.guard,
        "guard_compares": flight.guard.as_ref().map(|_| flight.guard_compares.as_str()),
        "code": flight.code,
        "alarms": alarms,
        "mean_safe_flight": navfi_rl::drone::mean_safe_flight(flights),
        "msf": interval.estimate,
        "msf_low": interval.low,
        "msf_high": interval.high,
        "interval_95": [interval.low, interval.high],
        "capped": capped,
        "capped_fraction": capped as f64 / flights.len() as f64,
        "flights": flights,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} ({} policy, {} episodes, cap {}, {applied} faults applied, {alarms} alarms): Mean Safe Flight {:.2} m [{:.2}, {:.2}], {capped} capped",
            map.name,
            policy,
            flights.len(),
            flight.cap,
            interval.estimate,
            interval.low,
            interval.high
        );
    }
    Ok(())
}
