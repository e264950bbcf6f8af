//! The replay memory as fault sites: five apart buffers (`replay.states`, `replay.actions`,
//! `replay.rewards`, `replay.next_states`, `replay.done`) holding a ring of transitions in
//! the widths the memory keeps them: a state is `width` words (the Grid World DQN's one
//! state index as an unsigned 32-bit integer, Q(0,32,0); the drone fine-tuning's 1,024
//! cached conv features, fp32), actions and the done flag are bytes (Q(0,8,0)), rewards
//! fp32 (or the format a campaign names, `replay_reward_format`). Every write goes through
//! the buffers, so a stuck bit stays stuck as a slot is rewritten, and a flip lasts until
//! its slot is.
//!
//! A read that is not a transition (an action past the learner's, a state its learner
//! refuses, such as a Grid World index past the map's states) is rejected: the learning step
//! gives that sample no gradient, as a bounds check on a corrupt sample would, and the
//! memory counts it ([`ReplayMemory::rejected`]). Any other value is learned from as read
//! (a reward of 2^30, a done flag of 4 is done, a feature of NaN).

use crate::error::Result;
use navfi_core::{Buffer, FixedPoint, FloatFormat, Format};
use std::sync::atomic::{AtomicU64, Ordering};

/// The replay memory's site names, in site order.
pub const REPLAY_SITES: [&str; 5] = [
    "replay.states",
    "replay.actions",
    "replay.rewards",
    "replay.next_states",
    "replay.done",
];

/// A state index's format (the Grid World DQN's states).
pub const INDEX_FORMAT: Format = match FixedPoint::new(0, 32, 0) {
    Some(q) => Format::Fixed(q),
    None => panic!("Q(0,32,0) is a format"),
};

/// An action's and the done flag's format.
pub const BYTE_FORMAT: Format = match FixedPoint::new(0, 8, 0) {
    Some(q) => Format::Fixed(q),
    None => panic!("Q(0,8,0) is a format"),
};

/// How a replay memory stores its transitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayFormats {
    /// Words a state (and a next state).
    pub state_width: usize,
    /// The states' format.
    pub states: Format,
    /// The rewards' format.
    pub rewards: Format,
}

impl ReplayFormats {
    /// The Grid World DQN's: one state index a state, rewards in `rewards` (`None`: fp32).
    pub fn indices(rewards: Option<Format>) -> Self {
        Self {
            state_width: 1,
            states: INDEX_FORMAT,
            rewards: rewards.unwrap_or(Format::Float(FloatFormat::Fp32)),
        }
    }

    /// Each of [`REPLAY_SITES`] with its format.
    pub fn sites(&self) -> [(&'static str, Format); 5] {
        let formats = [
            self.states,
            BYTE_FORMAT,
            self.rewards,
            self.states,
            BYTE_FORMAT,
        ];
        std::array::from_fn(|k| (REPLAY_SITES[k], formats[k]))
    }
}

/// One transition as the memory reads it back (faults included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplaySample<'a> {
    /// The state's words, as values.
    pub state: &'a [f32],
    /// The action, below the learner's action count.
    pub action: u8,
    /// The reward.
    pub reward: f32,
    /// The next state's words, as values.
    pub next: &'a [f32],
    /// The episode ended at the next state.
    pub terminal: bool,
}

/// The count of rejected reads: counted by reads through `&self`, and atomic so that a
/// memory can be shared between threads (a forked training's prefix is).
#[derive(Debug, Default)]
struct RejectedReads(AtomicU64);

impl Clone for RejectedReads {
    fn clone(&self) -> Self {
        Self(AtomicU64::new(self.0.load(Ordering::Relaxed)))
    }
}

/// A ring of `capacity` transitions in five buffers; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct ReplayMemory {
    fields: [Buffer; 5],
    width: usize,
    len: usize,
    next: usize,
    rejected: RejectedReads,
}

impl ReplayMemory {
    /// An empty memory of `capacity` transitions stored as `formats` says.
    /// [`crate::Error::BadSetting`] for a capacity or state width of 0, or states past the
    /// largest buffer ([`navfi_core::buffer::MAX_WORDS`] words).
    pub fn new(capacity: usize, formats: ReplayFormats) -> Result<Self> {
        let width = formats.state_width;
        let state_words = capacity.checked_mul(width);
        if capacity == 0
            || width == 0
            || state_words.is_none_or(|w| w > navfi_core::buffer::MAX_WORDS)
        {
            return crate::error::bad_setting(
                "replay_capacity",
                format!("{capacity} transitions of {width} words"),
                "a replay memory holds at least one transition of at least one word, \
                 its states in one buffer",
            );
        }
        let sites = formats.sites();
        let mut fields = Vec::with_capacity(5);
        for (k, (name, format)) in sites.into_iter().enumerate() {
            let words = if k == 0 || k == 3 {
                capacity * width
            } else {
                capacity
            };
            let mut buffer = Buffer::new(name, format, words).expect("sizes checked above");
            buffer.set_apart();
            fields.push(buffer);
        }
        Ok(Self {
            fields: fields.try_into().expect("five fields"),
            width,
            len: 0,
            next: 0,
            rejected: RejectedReads::default(),
        })
    }

    /// Transitions stored (up to the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The transitions it holds when full.
    pub fn capacity(&self) -> usize {
        self.fields[1].len()
    }

    /// Stores a transition in the next slot, overwriting the oldest once full. `state` and
    /// `next` are the state width's words (panics otherwise: the learner's own bug).
    pub fn push(&mut self, state: &[f32], action: u8, reward: f32, next: &[f32], terminal: bool) {
        assert!(state.len() == self.width && next.len() == self.width);
        let slot = self.next;
        let at = slot * self.width;
        let [states, actions, rewards, next_states, done] = &mut self.fields;
        states.write(at, state);
        actions.write(slot, &[f32::from(action)]);
        rewards.write(slot, &[reward]);
        next_states.write(at, next);
        done.write(slot, &[f32::from(u8::from(terminal))]);
        self.len = (self.len + 1).min(self.capacity());
        self.next = (slot + 1) % self.capacity();
    }

    /// The transition in `slot` as the memory reads it, or `None` (counted) where its
    /// action is not below `actions` or `valid_state` refuses its state or next state.
    pub fn read(
        &self,
        slot: usize,
        actions: usize,
        valid_state: impl Fn(&[f32]) -> bool,
    ) -> Option<ReplaySample<'_>> {
        let words = slot * self.width..(slot + 1) * self.width;
        let [states, action, reward, next_states, done] = &self.fields;
        let action = action.get(slot);
        let sample = ReplaySample {
            state: &states.values()[words.clone()],
            action: action as u8,
            reward: reward.get(slot),
            next: &next_states.values()[words],
            terminal: done.get(slot) != 0.0,
        };
        let valid = action >= 0.0
            && action < actions as f32
            && valid_state(sample.state)
            && valid_state(sample.next);
        if !valid {
            self.rejected.0.fetch_add(1, Ordering::Relaxed);
        }
        valid.then_some(sample)
    }

    /// Reads rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.0.load(Ordering::Relaxed)
    }

    /// The five buffers, in site order.
    pub fn sites(&self) -> impl Iterator<Item = &Buffer> {
        self.fields.iter()
    }

    /// The five buffers, to inject into.
    pub fn sites_mut(&mut self) -> impl Iterator<Item = &mut Buffer> {
        self.fields.iter_mut()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Transition `k` of a Grid World memory: state k, action k mod 4, next k + 1.
    fn push(memory: &mut ReplayMemory, k: u32) {
        let terminal = k.is_multiple_of(3);
        memory.push(
            &[k as f32],
            (k % 4) as u8,
            k as f32 * -0.5,
            &[(k + 1) as f32],
            terminal,
        );
    }

    fn below(states: usize) -> impl Fn(&[f32]) -> bool {
        move |s: &[f32]| s[0] >= 0.0 && s[0] < states as f32
    }

    fn is_transition(sample: Option<ReplaySample<'_>>, k: u32) -> bool {
        sample.is_some_and(|s| {
            s.state == [k as f32]
                && s.action == (k % 4) as u8
                && s.reward == k as f32 * -0.5
                && s.next == [(k + 1) as f32]
                && s.terminal == k.is_multiple_of(3)
        })
    }

    #[test]
    fn transitions_read_back_exactly_and_the_ring_overwrites_the_oldest() {
        let mut memory = ReplayMemory::new(4, ReplayFormats::indices(None)).unwrap();
        for k in 0..6 {
            push(&mut memory, k);
        }
        assert_eq!(memory.len(), 4);
        // Slots 0 and 1 hold transitions 4 and 5; 2 and 3 still hold 2 and 3.
        for (slot, k) in [(0, 4), (1, 5), (2, 2), (3, 3)] {
            assert!(is_transition(memory.read(slot, 4, below(100)), k));
        }
        assert_eq!(memory.rejected(), 0);
        assert!(memory.sites().all(|b| b.is_apart()));
    }

    #[test]
    fn a_read_past_the_states_or_actions_is_rejected_and_counted() {
        let mut memory = ReplayMemory::new(2, ReplayFormats::indices(None)).unwrap();
        push(&mut memory, 7);
        assert!(
            memory.read(0, 4, below(8)).is_none(),
            "next state 8 of 8 states"
        );
        assert!(is_transition(memory.read(0, 4, below(9)), 7));
        // Bit 31 of the state index: 2^31 + 7, far past any map.
        memory.sites_mut().next().unwrap().set_word(0, 7 | 1 << 31);
        assert!(memory.read(0, 4, below(9)).is_none());
        memory.sites_mut().next().unwrap().set_word(0, 7);
        memory.sites_mut().nth(1).unwrap().set_word(0, 4);
        assert!(memory.read(0, 4, below(9)).is_none(), "action 4 of 4");
        assert_eq!(memory.rejected(), 3);
    }

    #[test]
    fn rewards_are_stored_in_the_named_format() {
        let formats = ReplayFormats::indices(Some(Format::fixed(1, 0, 7)));
        let mut memory = ReplayMemory::new(1, formats).unwrap();
        push(&mut memory, 2);
        memory.push(&[2.0], 2, 1.0, &[3.0], false);
        let read = memory.read(0, 4, below(10)).unwrap();
        assert_eq!(read.reward, 127.0 / 128.0, "+1 saturates in Q(1,0,7)");
        assert_eq!(
            memory.sites().nth(2).unwrap().format(),
            Format::fixed(1, 0, 7)
        );
    }

    #[test]
    fn wide_states_take_their_own_words_and_stuck_bits_survive_every_rewrite() {
        let formats = ReplayFormats {
            state_width: 3,
            states: Format::Float(FloatFormat::Fp32),
            rewards: Format::Float(FloatFormat::Fp32),
        };
        let mut memory = ReplayMemory::new(2, formats).unwrap();
        assert_eq!(memory.sites().next().unwrap().len(), 6);
        assert_eq!(memory.sites().nth(1).unwrap().len(), 2);
        // Slot 1's second state word: its sign bit stuck at 1.
        memory
            .sites_mut()
            .next()
            .unwrap()
            .fault_permanent(4, 31, navfi_core::FaultModel::StuckAt1);
        for k in 0..5 {
            let base = k as f32;
            memory.push(&[base, base + 0.5, base + 0.25], 1, 0.0, &[0.0; 3], false);
        }
        // Slot 0 holds transition 4, slot 1 transition 3 with its stuck sign.
        let any = |_: &[f32]| true;
        assert_eq!(memory.read(0, 25, any).unwrap().state, [4.0, 4.5, 4.25]);
        assert_eq!(memory.read(1, 25, any).unwrap().state, [3.0, -3.5, 3.25]);
    }
}
