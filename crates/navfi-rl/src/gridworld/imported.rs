//! A user's own network as a Grid World policy: an imported ONNX model ([`OnnxNetwork`])
//! whose 4 outputs are the Q-values of [`Action`](super::Action)'s order (up, down, left,
//! right), fed the state in one of two ways, chosen from the model's input width:
//! - one-hot: as many inputs as the map has cells, 1 at the state's index (`row * cols +
//!   col`) and 0 elsewhere, as navfi's own DQN is fed;
//! - coordinates: 2 inputs, the state's row and column as numbers (0-based, row 0 the top).
//!
//! Inference only: navfi does not train an imported model.

use super::GridWorld;
use super::rollout::NetworkPolicy;
use crate::error::{Error, Result};
use crate::greedy::{Decision, decide, greedy_lowest_ties};
use crate::gridworld::ACTIONS;
use crate::metrics::BitStatistics;
use navfi_core::Buffer;
use navfi_nn::OnnxNetwork;
use navfi_nn::guard::RangeProfile;
use serde::{Deserialize, Serialize};

/// How a state is fed to an imported network (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GridInput {
    /// One input a cell.
    OneHot,
    /// Two inputs: row and column.
    Coordinates,
}

impl GridInput {
    /// Its name: `one-hot` or `coordinates`.
    pub fn name(self) -> &'static str {
        match self {
            Self::OneHot => "one-hot",
            Self::Coordinates => "coordinates",
        }
    }
}

/// An imported network acting in one Grid World; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct ImportedGridPolicy {
    network: OnnxNetwork,
    input: GridInput,
    cols: usize,
    states: usize,
    encoded: Vec<f32>,
}

impl ImportedGridPolicy {
    /// `network` as a policy of `world`. Errors: a network without 4 outputs, or whose input
    /// is neither one value a cell nor 2 wide (both widths named).
    pub fn new(network: OnnxNetwork, world: &GridWorld) -> Result<Self> {
        let cells = world.states();
        let input = match network.inputs() {
            n if n == cells => GridInput::OneHot,
            2 => GridInput::Coordinates,
            n => {
                return Err(Error::BadSetting {
                    name: "policy",
                    value: format!("a model of {n} inputs"),
                    reason: if cells == 2 {
                        "a Grid World model takes the state one-hot (one input a cell)"
                    } else {
                        "a Grid World model takes the state one-hot (one input a cell of the map) or as (row, col): 2 inputs"
                    },
                });
            }
        };
        if network.outputs() != ACTIONS {
            return Err(Error::BadSetting {
                name: "policy",
                value: format!("a model of {} outputs", network.outputs()),
                reason: "a Grid World model gives the 4 actions' Q-values (up, down, left, right)",
            });
        }
        Ok(Self {
            encoded: vec![0.0; network.inputs()],
            network,
            input,
            cols: world.map().cols(),
            states: cells,
        })
    }

    /// How states are fed to it.
    pub fn input(&self) -> GridInput {
        self.input
    }

    /// The network.
    pub fn network(&self) -> &OnnxNetwork {
        &self.network
    }

    /// The Q-values of `state` through the fault sites.
    fn q_values(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> [f32; ACTIONS] {
        match self.input {
            GridInput::OneHot => {
                self.encoded.iter_mut().for_each(|v| *v = 0.0);
                self.encoded[state] = 1.0;
            }
            GridInput::Coordinates => {
                self.encoded[0] = (state / self.cols) as f32;
                self.encoded[1] = (state % self.cols) as f32;
            }
        }
        let q = self.network.forward(&self.encoded, hook);
        [q[0], q[1], q[2], q[3]]
    }

    /// The greedy action of `state`, no faults injected (ties to the lowest index).
    pub fn greedy(&mut self, state: usize) -> usize {
        greedy_lowest_ties(&self.q_values(state, &mut |_| {}))
    }

    /// The fault-free value range of every site, for the range guard: the parameters as
    /// stored, and each inference buffer over a pass from every state.
    pub fn profile(&self) -> RangeProfile {
        let mut clean = self.clone();
        let mut profile = RangeProfile::default();
        for parameters in clean.network.parameters() {
            profile.observe(parameters);
        }
        for state in 0..clean.states {
            clean.q_values(state, &mut |buffer| profile.observe(buffer));
        }
        profile
    }

    /// Bit statistics of the stored weights and biases (Fig. 4d), `bins` histogram bins.
    pub fn bit_statistics(&self, bins: usize) -> BitStatistics {
        BitStatistics::of_all(&self.network.parameters(), bins)
    }
}

impl NetworkPolicy for ImportedGridPolicy {
    fn sites(&self) -> Vec<&Buffer> {
        self.network.sites()
    }
    fn sites_mut(&mut self) -> Vec<&mut Buffer> {
        self.network.sites_mut()
    }
    fn parameter_count(&self) -> usize {
        self.network.parameters().len()
    }
    fn decide_with(&mut self, state: usize, hook: &mut dyn FnMut(&mut Buffer)) -> Decision {
        decide(&self.q_values(state, hook))
    }
}
