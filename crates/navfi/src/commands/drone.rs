//! `navfi drone render` and `navfi drone map`: look at what the policy sees.

use crate::exit::input;
use crate::output::write_png;
use anyhow::Context;
use navfi_rl::drone::Pose;
use navfi_rl::drone::camera::{RANGE, SIDE, render};
use navfi_rl::drone::maps::DroneMap;
use navfi_rl::drone::world::material;
use std::path::PathBuf;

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
    /// Fly episodes with a simple policy (straight ahead, or random actions) and report Mean
    /// Safe Flight: the floor a learned policy must beat.
    Fly(FlyArgs),
}

/// Arguments of `navfi drone fly`.
#[derive(clap::Args)]
pub struct FlyArgs {
    /// The map: long or vanleer.
    #[arg(long)]
    map: String,
    /// The policy: straight (action 12) or random.
    #[arg(long, default_value = "random", value_parser = ["straight", "random"])]
    policy: String,
    /// Episodes, cycling through the map's spawn poses.
    #[arg(long, default_value_t = 40)]
    episodes: u32,
    /// Step cap of an episode.
    #[arg(long, default_value_t = 500)]
    cap: u32,
    /// Seed of the action noise (and the random policy).
    #[arg(long, default_value_t = 0)]
    seed: u64,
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
    /// The map: long or vanleer.
    #[arg(long)]
    map: String,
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
    }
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
    let scale = args.scale.clamp(1, 16) as usize;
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
    let map = load(&args.map)?;
    let world = map.world();
    let cell = 0.1f32;
    let (w, h) = ((map.size[0] / cell) as usize, (map.size[1] / cell) as usize);
    let mut rgb = vec![0u8; w * h * 3];
    for py in 0..h {
        for px in 0..w {
            // Image rows run north (high y) to south.
            let (x, y) = (
                (px as f32 + 0.5) * cell,
                (h - 1 - py) as f32 * cell + 0.5 * cell,
            );
            let colour = match world.material_at([x, y, args.height]) {
                material::EMPTY => [235, 235, 230],
                material::WALL => [60, 60, 60],
                material::BLOCK => [90, 110, 150],
                material::CLUTTER => [190, 120, 60],
                _ => [0, 0, 0],
            };
            rgb[3 * (py * w + px)..3 * (py * w + px) + 3].copy_from_slice(&colour);
        }
    }
    for pose in &map.spawns {
        // A red disc at the spawn and a short line along its heading.
        let (cx, cy) = (pose.x / cell, (map.size[1] - pose.y) / cell);
        for py in 0..h {
            for px in 0..w {
                let (dx, dy) = (px as f32 - cx, py as f32 - cy);
                let along = dx * pose.yaw.cos() - dy * pose.yaw.sin();
                let across = (dx * pose.yaw.sin() + dy * pose.yaw.cos()).abs();
                if dx * dx + dy * dy <= 16.0 || (along > 0.0 && along < 14.0 && across < 1.0) {
                    rgb[3 * (py * w + px)..3 * (py * w + px) + 3].copy_from_slice(&[220, 30, 30]);
                }
            }
        }
    }
    write_png(&args.output, w as u32, h as u32, &rgb)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {} x {} m, {} spawns, slice at {} m",
        map.name,
        map.size[0],
        map.size[1],
        map.spawns.len(),
        args.height
    );
    Ok(())
}

fn fly_command(args: &FlyArgs) -> anyhow::Result<()> {
    use navfi_core::TrialSeed;
    use navfi_rl::drone::{ACTIONS, fly, mean_safe_flight};
    use rand::RngExt;
    let map = load(&args.map)?;
    let world = map.world();
    let flights: Vec<_> = (0..args.episodes.max(1))
        .map(|episode| {
            let seed = TrialSeed::derive(args.seed, "drone/fly", episode as u64);
            let (mut noise, mut choices) = (seed.stream("flight"), seed.stream("policy"));
            let spawn = map.spawns[episode as usize % map.spawns.len()];
            let random = args.policy == "random";
            // Evaluation: stop only on collision, with the cap.
            fly(&world, spawn, args.cap, false, &mut noise, |_| {
                if random {
                    choices.random_range(0..ACTIONS)
                } else {
                    12
                }
            })
        })
        .collect();
    let distances: Vec<f64> = flights.iter().map(|f| f.distance as f64).collect();
    let interval = navfi_lab::stats::mean_interval(&distances, 0.95);
    let capped = flights.iter().filter(|f| f.capped).count();
    let report = serde_json::json!({
        "map": map.name,
        "policy": args.policy,
        "episodes": flights.len(),
        "cap": args.cap,
        "seed": args.seed,
        "mean_safe_flight": mean_safe_flight(&flights),
        "interval_95": [interval.low, interval.high],
        "capped": capped,
        "flights": flights,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} ({} policy, {} episodes, cap {}): Mean Safe Flight {:.2} m [{:.2}, {:.2}], {capped} capped",
            map.name,
            args.policy,
            flights.len(),
            args.cap,
            interval.estimate,
            interval.low,
            interval.high
        );
    }
    Ok(())
}
