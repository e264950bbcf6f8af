//! The drone simulator (navfi-rl holds no NN code): a voxel world of boxes, a level camera by
//! ray casting, the 25 perception-based actions with their noise and 0.4 m step, collisions of
//! a 0.3 m sphere, the depth-window reward, and Mean Safe Flight's distance.
//! ../shared/spec/drone.md has the original's facts and our choices.

pub mod agent;
pub mod camera;
pub mod maps;
pub mod world;

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use world::VoxelWorld;

/// Where the drone is: metres, and yaw in radians (0 along +x, counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x, metres.
    pub x: f32,
    /// y, metres.
    pub y: f32,
    /// Height, metres.
    pub z: f32,
    /// Heading, radians.
    pub yaw: f32,
}

/// Number of actions: a 5 x 5 grid over the reduced field of view.
pub const ACTIONS: usize = 25;
/// Horizontal distance of a step, metres.
pub const STEP: f32 = 0.4;
/// Radius of the drone's body, metres.
pub const RADIUS: f32 = 0.3;
/// Horizontal span of the action grid, degrees (80 / 1.5).
const YAW_SPAN: f32 = 80.0 / 1.5;
/// Vertical span, degrees (45 / 1.5).
const CLIMB_SPAN: f32 = 45.0 / 1.5;

/// The yaw change and climb angle of action `a` (row a / 5 from the top, column a % 5 from
/// the left), degrees, before noise: yaw `(53.3 / 5)(col - 2)`, climb `6 (2 - row)` (row 0
/// climbs: the spec writes `6 (row - 2)` with row 0 "up"; we read it as up).
pub fn action_angles(action: usize) -> (f32, f32) {
    let (row, col) = ((action / 5) as f32, (action % 5) as f32);
    // Yaw positive is counter-clockwise, so the image's right (col > 2) turns clockwise.
    (
        -(YAW_SPAN / 5.0) * (col - 2.0),
        (CLIMB_SPAN / 5.0) * (2.0 - row),
    )
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Step {
    /// The pose after the step (where it stopped, on a collision).
    pub pose: Pose,
    /// Horizontal distance flown.
    pub distance: f32,
    /// The body met geometry, the floor or the ceiling.
    pub collided: bool,
}

/// Moves the drone by `action`, with uniform noise of +-1/6 of a cell on both angles drawn
/// from `rng`, in substeps of at most 0.1 m so that thin walls are not jumped.
pub fn step<R: Rng + ?Sized>(world: &VoxelWorld, pose: &Pose, action: usize, rng: &mut R) -> Step {
    let (yaw_change, climb) = action_angles(action);
    let yaw_noise = rng.random_range(-1.0..1.0) * (YAW_SPAN / 5.0) / 6.0;
    let climb_noise = rng.random_range(-1.0..1.0) * (CLIMB_SPAN / 5.0) / 6.0;
    let yaw = pose.yaw + (yaw_change + yaw_noise).to_radians();
    let climb = (climb + climb_noise).to_radians();
    let (dx, dy, dz) = (STEP * yaw.cos(), STEP * yaw.sin(), STEP * climb.sin());
    let substeps = 4;
    let mut current = Pose { yaw, ..*pose };
    for k in 1..=substeps {
        let f = k as f32 / substeps as f32;
        let next = Pose {
            x: pose.x + dx * f,
            y: pose.y + dy * f,
            z: pose.z + dz * f,
            yaw,
        };
        if world.collides([next.x, next.y, next.z], RADIUS) {
            let distance = ((current.x - pose.x).powi(2) + (current.y - pose.y).powi(2)).sqrt();
            return Step {
                pose: current,
                distance,
                collided: true,
            };
        }
        current = next;
    }
    Step {
        pose: current,
        distance: STEP,
        collided: false,
    }
}

/// The obstacle measure of a depth image (metres, 103 x 103): depths clipped at 20 m and
/// scaled to [0, 1]; a window slightly above the image centre, smaller the farther the scene
/// (side from 61 px at mean depth 0 down to 15 px), and the mean of its lowest 5% of values.
/// Our scale is the camera's 20 m range where AirSim's was 50 units, so the crash threshold
/// 0.07 means 1.4 m.
pub fn obstacle_measure(depth: &[f32]) -> f32 {
    let side = camera::SIDE;
    let scaled: Vec<f32> = depth
        .iter()
        .map(|d| d.min(camera::RANGE) / camera::RANGE)
        .collect();
    let mean = scaled.iter().sum::<f32>() / scaled.len() as f32;
    let window = (61.0 - 46.0 * mean).round().clamp(15.0, 61.0) as usize;
    let (centre_row, centre_col) = (side / 2 - side / 10, side / 2);
    let mut values = Vec::with_capacity(window * window);
    for r in centre_row - window / 2..centre_row - window / 2 + window {
        for c in centre_col - window / 2..centre_col - window / 2 + window {
            values.push(scaled[r * side + c]);
        }
    }
    values.sort_by(f32::total_cmp);
    let lowest = (values.len() / 20).max(1);
    values[..lowest].iter().sum::<f32>() / lowest as f32
}

/// The reward of a step: -1 on a collision or when the obstacle measure falls below 0.07
/// (a crash: the episode ends), else the measure itself.
pub fn reward(collided: bool, measure: f32) -> (f32, bool) {
    if collided || measure < 0.07 {
        (-1.0, true)
    } else {
        (measure, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::TrialSeed;
    use world::test_room;

    #[test]
    fn the_25_actions_span_the_grid() {
        assert_eq!(action_angles(12), (0.0, 0.0));
        let (yaw, climb) = action_angles(0);
        assert!(
            (yaw - 21.333).abs() < 1e-3 && (climb - 12.0).abs() < 1e-4,
            "{yaw} {climb}"
        );
        let (yaw, climb) = action_angles(24);
        assert!((yaw + 21.333).abs() < 1e-3 && (climb + 12.0).abs() < 1e-4);
    }

    #[test]
    fn a_step_flies_0_4_m_and_stops_at_walls() {
        let world = test_room(10.0);
        let mut rng = TrialSeed::from_value(1).stream("flight");
        let mut pose = Pose {
            x: 1.0,
            y: 3.0,
            z: 1.5,
            yaw: 0.0,
        };
        let mut flown = 0.0;
        loop {
            let s = step(&world, &pose, 12, &mut rng);
            flown += s.distance;
            pose = s.pose;
            if s.collided {
                break;
            }
            assert!((s.distance - 0.4).abs() < 1e-6);
        }
        // Stopped with its body short of the block at x = 6.
        assert!(pose.x < 6.0 - RADIUS + 0.01 && pose.x > 4.8, "{pose:?}");
        assert!((flown - (pose.x - 1.0)).abs() < 0.3);
    }

    #[test]
    fn a_near_wall_is_a_crash_and_open_space_is_rewarded() {
        let world = test_room(30.0);
        let near = camera::render(
            &world,
            &Pose {
                x: 5.2,
                y: 3.0,
                z: 1.5,
                yaw: 0.0,
            },
        );
        assert!(
            reward(false, obstacle_measure(&near.depth)).1,
            "0.8 m from the block"
        );
        let open = camera::render(
            &world,
            &Pose {
                x: 8.0,
                y: 3.0,
                z: 1.5,
                yaw: 0.0,
            },
        );
        let (r, crashed) = reward(false, obstacle_measure(&open.depth));
        assert!(!crashed && r > 0.07, "{r}");
    }
}

/// How one flight went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Flight {
    /// Horizontal distance flown before the episode ended, metres.
    pub distance: f32,
    /// Steps taken.
    pub steps: u32,
    /// It ended on the depth-window crash rule.
    pub crashed: bool,
    /// It ended on a body collision.
    pub collided: bool,
    /// It reached the step cap (the maps have loops).
    pub capped: bool,
    /// Sum of rewards.
    pub reward: f32,
}

/// One step of a flight: the move, the frame seen after it, and its reward.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// The move.
    pub step: Step,
    /// What the camera sees from the new pose.
    pub frame: camera::Frame,
    /// The step's reward (see [`reward`]).
    pub reward: f32,
    /// The depth-window crash rule fired (or the body collided).
    pub crash: bool,
}

/// Moves by `action` (clamped to the 25 actions) from `pose` (see [`step`]), renders the new
/// view and scores it: what every flight, and the Gymnasium environment, does each step.
pub fn transition<R: Rng + ?Sized>(
    world: &VoxelWorld,
    pose: &Pose,
    action: usize,
    rng: &mut R,
) -> Transition {
    let step = step(world, pose, action.min(ACTIONS - 1), rng);
    let frame = camera::render(world, &step.pose);
    let (reward, crash) = reward(step.collided, obstacle_measure(&frame.depth));
    Transition {
        step,
        frame,
        reward,
        crash,
    }
}

/// Flies one episode from `spawn` choosing actions with `policy(frame)`, until a collision or
/// crash, or `cap` steps. With `stop_on_crash` false (evaluation: "stop only on collision"),
/// the crash rule only scores.
pub fn fly<R: Rng + ?Sized>(
    world: &VoxelWorld,
    spawn: Pose,
    cap: u32,
    stop_on_crash: bool,
    rng: &mut R,
    policy: impl FnMut(&camera::Frame) -> usize,
) -> Flight {
    fly_traced(world, spawn, cap, stop_on_crash, rng, None, policy)
}

/// [`fly`], also pushing onto `path`, if given, the spawn and the pose after every step (so
/// a flight of n steps adds n + 1 poses; the last is where it ended). The flight is the same
/// with or without a path.
pub fn fly_traced<R: Rng + ?Sized>(
    world: &VoxelWorld,
    spawn: Pose,
    cap: u32,
    stop_on_crash: bool,
    rng: &mut R,
    mut path: Option<&mut Vec<Pose>>,
    mut policy: impl FnMut(&camera::Frame) -> usize,
) -> Flight {
    let mut pose = spawn;
    if let Some(path) = path.as_deref_mut() {
        path.push(pose);
    }
    let mut flight = Flight {
        distance: 0.0,
        steps: 0,
        crashed: false,
        collided: false,
        capped: false,
        reward: 0.0,
    };
    let mut frame = camera::render(world, &pose);
    while flight.steps < cap {
        let next = transition(world, &pose, policy(&frame), rng);
        let (s, crash) = (next.step, next.crash);
        pose = s.pose;
        if let Some(path) = path.as_deref_mut() {
            path.push(pose);
        }
        frame = next.frame;
        flight.distance += s.distance;
        flight.steps += 1;
        flight.reward += next.reward;
        if s.collided {
            flight.collided = true;
            return flight;
        }
        if crash {
            flight.crashed = true;
            if stop_on_crash {
                return flight;
            }
        }
    }
    flight.capped = true;
    flight
}

/// Mean Safe Flight: the mean distance per flight, metres.
pub fn mean_safe_flight(flights: &[Flight]) -> f32 {
    flights.iter().map(|f| f.distance).sum::<f32>() / flights.len().max(1) as f32
}

#[cfg(test)]
mod flight_tests {
    use super::*;
    use navfi_core::TrialSeed;

    #[test]
    fn a_straight_flight_down_the_corridor_ends_at_the_far_wall() {
        let map = maps::indoor_long();
        let world = map.world();
        let mut rng = TrialSeed::from_value(3).stream("flight");
        // Spawn 0 flies along +x down the corridor at 1.5 m, over the low clutter.
        let flight = fly(&world, map.spawns[0], 500, false, &mut rng, |_| 12);
        assert!(flight.collided && !flight.capped, "{flight:?}");
        assert!(flight.distance > 8.0, "{flight:?}");
        assert!((flight.distance - 0.4 * (flight.steps - 1) as f32).abs() <= 0.41);
        assert_eq!(mean_safe_flight(&[flight, flight]), flight.distance);
    }

    #[test]
    fn flights_are_deterministic_given_the_stream() {
        let map = maps::indoor_vanleer();
        let world = map.world();
        let run = |seed| {
            let mut rng = TrialSeed::from_value(seed).stream("flight");
            let mut choices = TrialSeed::from_value(seed).stream("policy");
            fly(&world, map.spawns[0], 60, true, &mut rng, |_| {
                choices.random_range(0..ACTIONS)
            })
        };
        assert_eq!(run(5), run(5));
    }

    #[test]
    fn a_traced_flight_is_the_flight_with_its_poses() {
        let map = maps::indoor_long();
        let world = map.world();
        let plain = fly(
            &world,
            map.spawns[0],
            500,
            false,
            &mut TrialSeed::from_value(3).stream("flight"),
            |_| 12,
        );
        let mut path = Vec::new();
        let traced = fly_traced(
            &world,
            map.spawns[0],
            500,
            false,
            &mut TrialSeed::from_value(3).stream("flight"),
            Some(&mut path),
            |_| 12,
        );
        assert_eq!(plain, traced);
        assert_eq!(path.len(), traced.steps as usize + 1);
        assert_eq!(path[0], map.spawns[0]);
        let horizontal: f32 = path
            .windows(2)
            .map(|w| ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt())
            .sum();
        assert!((horizontal - traced.distance).abs() < 1e-3, "{horizontal}");
    }
}
