//! Grid World: an n x n (or any rectangular) grid of source, goal, hell and free cells.
//!
//! The agent starts at the source and moves up, down, left or right. Entering the goal gives
//! reward +1 and ends the episode, entering hell gives -1 and ends it, a free (or the source)
//! cell gives 0. A move off the grid leaves the agent where it is, with reward 0. Episodes
//! also end at a step cap, which the agent's settings choose.

//!
//! Its agents live here too: [`tabular`] Q-learning on a Q-table buffer, [`dqn`] on a network
//! of buffers, and a user's own network ([`imported`], inference only), all evaluated
//! through the one loop of [`rollout`].

pub mod dqn;
pub mod imported;
mod map;
pub mod rollout;
pub mod tabular;

pub use map::{Cell, GridMap};

use serde::{Deserialize, Serialize};

/// The maps shipped in `maps/`, by name: `low`, `middle` (the paper's main layout) and
/// `high` obstacle density, 5 x 5 with 2, 4 and 6 hell cells (chosen so that both agents
/// reach steady exploitation by about episode 100, the paper's T; campaigns/README.md), and the larger setting
/// `low10`, `middle10`, `high10`, 10 x 10 with 8, 15 and 25. Source and goal lie in
/// opposite corners.
pub const SHIPPED_MAPS: [(&str, &str); 6] = [
    ("low", include_str!("../../../../maps/low.txt")),
    ("middle", include_str!("../../../../maps/middle.txt")),
    ("high", include_str!("../../../../maps/high.txt")),
    ("low10", include_str!("../../../../maps/low10.txt")),
    ("middle10", include_str!("../../../../maps/middle10.txt")),
    ("high10", include_str!("../../../../maps/high10.txt")),
];

/// The shipped map called `name`, parsed, or `None` for another name.
pub fn shipped_map(name: &str) -> Option<GridMap> {
    SHIPPED_MAPS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| {
            GridMap::parse(text, &format!("maps/{n}.txt")).expect("shipped maps parse")
        })
}

/// The step caps of episodes on a world; a cap left `None` is the default: 4 x cells in
/// training, 2 x cells in evaluation (4 n^2 and 2 n^2 on an n x n grid).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepCaps {
    /// Steps of a training episode.
    pub train: Option<u32>,
    /// Steps of an evaluation rollout.
    pub eval: Option<u32>,
}

impl StepCaps {
    /// The training cap on `world`.
    pub fn train(&self, world: &GridWorld) -> u32 {
        self.train.unwrap_or(4 * world.states() as u32)
    }

    /// The evaluation cap on `world`.
    pub fn eval(&self, world: &GridWorld) -> u32 {
        self.eval.unwrap_or(2 * world.states() as u32)
    }

    /// [`crate::Error::BadSetting`] for a cap of 0.
    pub fn validate(&self) -> crate::Result<()> {
        if self.train == Some(0) || self.eval == Some(0) {
            return Err(crate::Error::BadSetting {
                name: "step_cap",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Number of actions.
pub const ACTIONS: usize = 4;

/// A move. The discriminant is the action's index in a policy's Q-values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// One row up (towards row 0).
    Up = 0,
    /// One row down.
    Down = 1,
    /// One column left (towards column 0).
    Left = 2,
    /// One column right.
    Right = 3,
}

impl Action {
    /// Every action, in index order.
    pub const ALL: [Action; ACTIONS] = [Self::Up, Self::Down, Self::Left, Self::Right];
}

/// How a step ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The episode goes on.
    Continue,
    /// The agent entered the goal.
    Goal,
    /// The agent entered hell.
    Hell,
}

impl Outcome {
    /// The reward of a move that ends so: +1 goal, -1 hell, 0 otherwise. An episode's reward
    /// is its last move's, as only the goal and hell pay.
    #[inline]
    pub const fn reward(self) -> f32 {
        match self {
            Self::Goal => 1.0,
            Self::Hell => -1.0,
            Self::Continue => 0.0,
        }
    }
}

/// The result of one move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The state after the move.
    pub next: u32,
    /// The reward: +1 goal, -1 hell, 0 otherwise.
    pub reward: f32,
    /// Whether the episode ends.
    pub outcome: Outcome,
}

/// A Grid World over a map, with every transition precomputed so a step is one lookup.
#[derive(Debug, Clone)]
pub struct GridWorld {
    map: GridMap,
    transitions: Vec<Transition>,
}

impl GridWorld {
    /// The world of `map`.
    pub fn new(map: GridMap) -> Self {
        let (rows, cols) = (map.rows(), map.cols());
        let mut transitions = Vec::with_capacity(map.len() * ACTIONS);
        for state in 0..map.len() {
            let (row, col) = map.position(state);
            for action in Action::ALL {
                let next = match action {
                    Action::Up if row > 0 => state - cols,
                    Action::Down if row + 1 < rows => state + cols,
                    Action::Left if col > 0 => state - 1,
                    Action::Right if col + 1 < cols => state + 1,
                    _ => state,
                };
                let outcome = match map.cell(next) {
                    Cell::Goal => Outcome::Goal,
                    Cell::Hell => Outcome::Hell,
                    Cell::Free | Cell::Source => Outcome::Continue,
                };
                transitions.push(Transition {
                    next: next as u32,
                    reward: outcome.reward(),
                    outcome,
                });
            }
        }
        Self { map, transitions }
    }

    /// The map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// Number of states (cells).
    pub fn states(&self) -> usize {
        self.map.len()
    }

    /// The state every episode starts in.
    pub fn start(&self) -> usize {
        self.map.source()
    }

    /// The move `action` (an index below [`ACTIONS`]) from `state`. Panics on an index out of
    /// range.
    #[inline]
    pub fn step(&self, state: usize, action: usize) -> Transition {
        self.transitions[state * ACTIONS + action]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> GridWorld {
        // S . H
        // . . .
        // H . G
        GridWorld::new(GridMap::parse("S.H\n...\nH.G\n", "t").unwrap())
    }

    #[test]
    fn moves_follow_the_grid() {
        let w = world();
        assert_eq!(w.step(0, Action::Right as usize).next, 1);
        assert_eq!(w.step(0, Action::Down as usize).next, 3);
        assert_eq!(w.step(4, Action::Up as usize).next, 1);
        assert_eq!(w.step(4, Action::Left as usize).next, 3);
    }

    #[test]
    fn moving_off_the_grid_stays_put_with_no_reward() {
        let w = world();
        for (state, action) in [
            (0, Action::Up),
            (0, Action::Left),
            (5, Action::Right),
            (7, Action::Down),
        ] {
            let t = w.step(state, action as usize);
            assert_eq!(t.next as usize, state);
            assert_eq!(t.reward, 0.0);
            assert_eq!(t.outcome, Outcome::Continue);
        }
    }

    #[test]
    fn goal_and_hell_end_the_episode_with_their_rewards() {
        let w = world();
        let goal = w.step(5, Action::Down as usize);
        assert_eq!(
            (goal.next, goal.reward, goal.outcome),
            (8, 1.0, Outcome::Goal)
        );
        let hell = w.step(1, Action::Right as usize);
        assert_eq!(
            (hell.next, hell.reward, hell.outcome),
            (2, -1.0, Outcome::Hell)
        );
        let hell = w.step(3, Action::Down as usize);
        assert_eq!(
            (hell.next, hell.reward, hell.outcome),
            (6, -1.0, Outcome::Hell)
        );
        // Back onto the source is an ordinary free cell.
        let back = w.step(1, Action::Left as usize);
        assert_eq!(
            (back.next, back.reward, back.outcome),
            (0, 0.0, Outcome::Continue)
        );
    }
}
