//! The DQN's replay memory as fault sites: five apart buffers of one word a transition
//! (`replay.states`, `replay.actions`, `replay.rewards`, `replay.next_states`,
//! `replay.done`), in the widths the memory held before it was a site: state indices as
//! unsigned 32-bit integers (Q(0,32,0)), actions and the done flag as bytes (Q(0,8,0)),
//! rewards as fp32 (or the format a campaign names, `replay_reward_format`). Every write
//! goes through the buffers, so a stuck bit stays stuck as a
//! slot is rewritten, and a flip lasts until its slot is.
//!
//! A read that is not a transition (a state index past the map's states, an action past
//! the four) is rejected: the learning step gives that sample no gradient, as a bounds check
//! on a corrupt sample would, and the run counts it ([`ReplayMemory::rejected`]). Any other
//! value is learned from as read (a reward of 2^30, a done flag of 4 is done).

use navfi_core::{Buffer, FloatFormat, Format};

/// The replay memory's site names, in site order.
pub const REPLAY_SITES: [&str; 5] = [
    "replay.states",
    "replay.actions",
    "replay.rewards",
    "replay.next_states",
    "replay.done",
];

/// The stored format of each of [`REPLAY_SITES`].
pub const REPLAY_FORMATS: [Format; 5] = {
    let index = match navfi_core::FixedPoint::new(0, 32, 0) {
        Some(q) => Format::Fixed(q),
        None => panic!("Q(0,32,0) is a format"),
    };
    let byte = match navfi_core::FixedPoint::new(0, 8, 0) {
        Some(q) => Format::Fixed(q),
        None => panic!("Q(0,8,0) is a format"),
    };
    [index, byte, Format::Float(FloatFormat::Fp32), index, byte]
};

/// One transition, as the learner stores and reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Transition {
    pub state: u32,
    pub action: u8,
    pub reward: f32,
    pub next: u32,
    pub terminal: bool,
}

/// A ring of `capacity` transitions in five buffers; see the [module docs](self).
#[derive(Debug, Clone)]
pub(super) struct ReplayMemory {
    fields: [Buffer; 5],
    len: usize,
    next: usize,
    rejected: u64,
}

impl ReplayMemory {
    /// An empty memory of `capacity` transitions (at least 1; checked by the settings),
    /// its rewards in `reward_format` (`None`: fp32).
    pub fn new(capacity: usize, reward_format: Option<Format>) -> Self {
        let mut formats = REPLAY_FORMATS;
        formats[2] = reward_format.unwrap_or(formats[2]);
        let fields = std::array::from_fn(|k| {
            let mut buffer = Buffer::new(REPLAY_SITES[k], formats[k], capacity)
                .expect("the settings bound the replay capacity");
            buffer.set_apart();
            buffer
        });
        Self {
            fields,
            len: 0,
            next: 0,
            rejected: 0,
        }
    }

    /// Transitions stored (up to the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Stores `t` in the next slot, overwriting the oldest once full.
    pub fn push(&mut self, t: Transition) {
        let slot = self.next;
        let values = [
            t.state as f32,
            f32::from(t.action),
            t.reward,
            t.next as f32,
            f32::from(u8::from(t.terminal)),
        ];
        for (field, value) in self.fields.iter_mut().zip(values) {
            field.write(slot, &[value]);
        }
        self.len = (self.len + 1).min(self.fields[0].len());
        self.next = (slot + 1) % self.fields[0].len();
    }

    /// The transition in `slot` as the memory reads it, or `None` (counted) where a read is
    /// not one of a world of `states` states.
    pub fn read(&mut self, slot: usize, states: usize) -> Option<Transition> {
        let [state, action, reward, next, done] = std::array::from_fn(|k| self.fields[k].get(slot));
        let index = |v: f32, count: usize| (v >= 0.0 && v < count as f32).then_some(v as u32);
        let read = (|| {
            Some(Transition {
                state: index(state, states)?,
                action: index(action, super::ACTIONS)? as u8,
                reward,
                next: index(next, states)?,
                terminal: done != 0.0,
            })
        })();
        if read.is_none() {
            self.rejected += 1;
        }
        read
    }

    /// Reads rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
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

    fn transition(k: u32) -> Transition {
        Transition {
            state: k,
            action: (k % 4) as u8,
            reward: k as f32 * -0.5,
            next: k + 1,
            terminal: k.is_multiple_of(3),
        }
    }

    #[test]
    fn transitions_read_back_exactly_and_the_ring_overwrites_the_oldest() {
        let mut memory = ReplayMemory::new(4, None);
        for k in 0..6 {
            memory.push(transition(k));
        }
        assert_eq!(memory.len(), 4);
        // Slots 0 and 1 hold transitions 4 and 5; 2 and 3 still hold 2 and 3.
        for (slot, k) in [(0, 4), (1, 5), (2, 2), (3, 3)] {
            assert_eq!(memory.read(slot, 100), Some(transition(k)));
        }
        assert_eq!(memory.rejected(), 0);
        assert!(memory.sites().all(|b| b.is_apart()));
    }

    #[test]
    fn a_read_past_the_states_or_actions_is_rejected_and_counted() {
        let mut memory = ReplayMemory::new(2, None);
        memory.push(transition(7));
        assert!(memory.read(0, 8).is_none(), "next state 8 of 8 states");
        assert_eq!(memory.read(0, 9), Some(transition(7)));
        // Bit 31 of the state index: 2^31 + 7, far past any map.
        memory.sites_mut().next().unwrap().set_word(0, 7 | 1 << 31);
        assert!(memory.read(0, 9).is_none());
        memory.sites_mut().next().unwrap().set_word(0, 7);
        memory.sites_mut().nth(1).unwrap().set_word(0, 4);
        assert!(memory.read(0, 9).is_none(), "action 4 of 4");
        assert_eq!(memory.rejected(), 3);
    }

    #[test]
    fn rewards_are_stored_in_the_named_format() {
        let mut memory = ReplayMemory::new(1, Some(Format::fixed(1, 0, 7)));
        memory.push(transition(2));
        memory.push(Transition {
            reward: 1.0,
            ..transition(2)
        });
        let read = memory.read(0, 10).unwrap();
        assert_eq!(read.reward, 127.0 / 128.0, "+1 saturates in Q(1,0,7)");
        assert_eq!(
            memory.sites().nth(2).unwrap().format(),
            Format::fixed(1, 0, 7)
        );
    }
}
