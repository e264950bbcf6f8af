//! The cores of the Gymnasium environments (python/navfi/envs.py wraps them): Grid World's
//! transitions and the drone simulator's step, exactly as the Rust agents see them.

use crate::value_error;
use navfi_core::{TrialRng, TrialSeed};
use navfi_rl::drone::{self, Pose, camera, maps::DroneMap, world::VoxelWorld};
use navfi_rl::gridworld::{GridMap, GridWorld, Outcome, shipped_map};
use numpy::{IntoPyArray, PyArray3, PyArrayMethods};
use pyo3::prelude::*;

/// A Grid World: `map` is a shipped map's name (low, middle, high, low10, middle10, high10), a map's text (S source,
/// G goal, H hell, F or . free; rows on lines) or a map file's path.
#[pyclass(module = "navfi._navfi", frozen)]
pub struct GridWorldCore {
    world: GridWorld,
}

#[pymethods]
impl GridWorldCore {
    #[new]
    fn new(map: &str) -> PyResult<Self> {
        let parsed = if let Some(map) = shipped_map(map) {
            map
        } else if map.contains('\n') {
            GridMap::parse(map, "map text").map_err(value_error)?
        } else {
            let text = std::fs::read_to_string(map).map_err(|e| {
                value_error(format!(
                    "map `{map}`: not a shipped map (low, middle, high, low10, middle10, high10), map text or a readable file ({e})"
                ))
            })?;
            GridMap::parse(&text, map).map_err(value_error)?
        };
        Ok(Self {
            world: GridWorld::new(parsed),
        })
    }

    /// Number of states (cells, row major).
    #[getter]
    fn states(&self) -> usize {
        self.world.states()
    }

    /// Rows and columns.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.world.map().rows(), self.world.map().cols())
    }

    /// The map's rows, one letter a cell (S source, G goal, H hell, F free).
    #[getter]
    fn rows(&self) -> Vec<String> {
        let map = self.world.map();
        (0..map.rows())
            .map(|r| {
                (0..map.cols())
                    .map(|c| map.cell(r * map.cols() + c).letter())
                    .collect()
            })
            .collect()
    }

    /// The state every episode starts in.
    #[getter]
    fn start(&self) -> usize {
        self.world.start()
    }

    /// Steps of an evaluation rollout the Rust agents allow on this map (twice the cells).
    #[getter]
    fn eval_cap(&self) -> u32 {
        navfi_rl::gridworld::StepCaps::default().eval(&self.world)
    }

    /// The move `action` (0 up, 1 down, 2 left, 3 right) from `state`: (next state, reward
    /// +1 goal / -1 hell / 0, whether the episode ends, "goal" | "hell" | "continue").
    fn step(&self, state: usize, action: usize) -> PyResult<(u32, f32, bool, &'static str)> {
        if state >= self.world.states() || action >= navfi_rl::gridworld::ACTIONS {
            return Err(value_error(format!(
                "state {state} or action {action} out of range ({} states, 4 actions)",
                self.world.states()
            )));
        }
        let t = self.world.step(state, action);
        let outcome = match t.outcome {
            Outcome::Continue => "continue",
            Outcome::Goal => "goal",
            Outcome::Hell => "hell",
        };
        Ok((t.next, t.reward, t.outcome != Outcome::Continue, outcome))
    }
}

/// What a drone step returns: frame, reward, collided, crashed, distance flown.
type DroneStep<'py> = (Bound<'py, PyArray3<u8>>, f32, bool, bool, f32);

/// The drone in an indoor map (`long` or `vanleer`): 103 x 103 RGB frames, 25 actions.
#[pyclass(module = "navfi._navfi")]
pub struct DroneCore {
    map: DroneMap,
    world: VoxelWorld,
    pose: Pose,
    rng: TrialRng,
    frame: camera::Frame,
}

/// A frame as uint8 height x width x channel (the network's input is channel major in
/// [0, 1]; images are this way up).
fn image<'py>(py: Python<'py>, frame: &camera::Frame) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let side = camera::SIDE;
    let mut pixels = vec![0u8; side * side * 3];
    for channel in 0..3 {
        for (pixel, &v) in frame.rgb[channel * side * side..(channel + 1) * side * side]
            .iter()
            .enumerate()
        {
            pixels[pixel * 3 + channel] = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    pixels
        .into_pyarray(py)
        .reshape([side, side, 3])
        .map_err(value_error)
}

#[pymethods]
impl DroneCore {
    #[new]
    fn new(map: &str) -> PyResult<Self> {
        let map = DroneMap::named(map)
            .ok_or_else(|| value_error(format!("drone map `{map}`: give long or vanleer")))?;
        let world = map.world();
        let pose = map.spawns[0];
        let frame = camera::render(&world, &pose);
        Ok(Self {
            map,
            world,
            pose,
            rng: TrialSeed::from_value(0).stream("flight"),
            frame,
        })
    }

    /// The map's spawn points.
    #[getter]
    fn spawns(&self) -> usize {
        self.map.spawns.len()
    }

    /// Starts a flight at spawn `spawn`, its action noise drawn from seed `seed`; returns
    /// the first frame.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        spawn: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let Some(&pose) = self.map.spawns.get(spawn) else {
            return Err(value_error(format!(
                "spawn {spawn}: the map has {}",
                self.map.spawns.len()
            )));
        };
        self.pose = pose;
        self.rng = TrialSeed::from_value(seed).stream("flight");
        let world = &self.world;
        self.frame = py.detach(|| camera::render(world, &pose));
        image(py, &self.frame)
    }

    /// One step with `action` (0..24): (frame, reward, collided, crashed, distance flown).
    fn step<'py>(&mut self, py: Python<'py>, action: usize) -> PyResult<DroneStep<'py>> {
        if action >= drone::ACTIONS {
            return Err(value_error(format!("action {action}: give 0 to 24")));
        }
        let (world, pose, rng) = (&self.world, self.pose, &mut self.rng);
        let next = py.detach(|| drone::transition(world, &pose, action, rng));
        self.pose = next.step.pose;
        self.frame = next.frame;
        Ok((
            image(py, &self.frame)?,
            next.reward,
            next.step.collided,
            next.crash,
            next.step.distance,
        ))
    }

    /// The pose: x, y, z (metres), yaw (radians).
    #[getter]
    fn pose(&self) -> (f32, f32, f32, f32) {
        (self.pose.x, self.pose.y, self.pose.z, self.pose.yaw)
    }
}
