//! Buffers: named fault sites holding words of one format.
//!
//! A [`Buffer`] is the only copy of a piece of policy state (a Q-table, a layer's weights, an
//! activation map). It stores words and keeps beside them an `f32` view, always equal to the
//! decoded words except where a one-read fault is armed, so computation reads plain `f32`
//! slices. Three kinds of fault live here:
//!
//! - **memory** (transient-M): the stored word changes and stays changed until that word is
//!   next written;
//! - **permanent** (stuck-at-0/1): the bit is recorded sparsely and forced again on every
//!   write, so it survives any number of writes;
//! - **one-read** (transient-1): only what reads see changes, not the stored word, until
//!   [`Buffer::clear_read_faults`] ends the read (the scheduler calls it after the step or
//!   pass the fault targets) or the word is written.

use crate::error::{Error, Result};
use crate::fault::{AppliedFault, FaultModel, Persistence};
use crate::format::Format;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// Largest number of words a buffer may hold, so that word indices fit a fault record's `u32`.
pub const MAX_WORDS: usize = u32::MAX as usize;

/// The permanent faults of one word: the bits in `mask` always read as the bits of `value`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StuckWord {
    /// Word index in the buffer.
    pub index: u32,
    /// Which bits are stuck.
    pub mask: u32,
    /// The values they are stuck at (only bits inside `mask` are set).
    pub value: u32,
}

impl StuckWord {
    /// `word` with the stuck bits forced.
    #[inline]
    pub const fn apply(&self, word: u32) -> u32 {
        (word & !self.mask) | self.value
    }
}

/// A one-read fault: what reads of word `index` return until the read ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ReadFault {
    index: u32,
    word: u32,
}

/// A named fault site of `len` words in one format. See the [module docs](self).
///
/// Index arguments panic when out of range, as slice indexing does; the checked paths
/// (replay) return [`Error::WordOutOfRange`].
#[derive(Debug, Clone, PartialEq)]
pub struct Buffer {
    name: String,
    format: Format,
    words: Vec<u32>,
    values: Vec<f32>,
    /// Sorted by index, at most one entry per word.
    stuck: Vec<StuckWord>,
    /// One bit per word, set where `stuck` has an entry, so that single-word writes skip the
    /// binary search for the (many) words without stuck bits. Empty while `stuck` is.
    stuck_filter: Vec<u64>,
    /// Sorted by index, at most one entry per word.
    read_faults: Vec<ReadFault>,
    /// Reached only by a site pattern that names it (see [`Buffer::set_apart`]).
    apart: bool,
}

impl Buffer {
    /// A buffer of `len` words, all holding the encoding of 0.
    pub fn new(name: impl Into<String>, format: Format, len: usize) -> Result<Self> {
        let name = name.into();
        if len > MAX_WORDS {
            return Err(Error::BufferTooLarge {
                site: name,
                len,
                max: MAX_WORDS,
            });
        }
        let zero = format.encode(0.0);
        Ok(Self {
            name,
            format,
            words: vec![zero; len],
            values: vec![format.decode(zero); len],
            stuck: Vec::new(),
            stuck_filter: Vec::new(),
            read_faults: Vec::new(),
            apart: false,
        })
    }

    /// A buffer holding `values`, each rounded to the nearest value of `format`.
    pub fn from_values(name: impl Into<String>, format: Format, values: &[f32]) -> Result<Self> {
        let mut buffer = Self::new(name, format, values.len())?;
        buffer.write(0, values);
        Ok(buffer)
    }

    /// The site name that fault selectors match.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Renames the site (a copy of a network kept beside it, say: `target.fc1.weights`).
    pub fn set_name(&mut self, name: impl Into<String>) {
        self.name = name.into();
    }

    /// Makes the site one that only a pattern naming it reaches: an alternative that
    /// matches and spells out the name's first part (up to its first `.`) before any
    /// wildcard ([`SitePattern::names`]), so that `*` or `*.weights` leave it alone. For
    /// memory beside a policy (a learner's target network, its exploration rate) that
    /// campaigns written before it existed must not strike.
    pub fn set_apart(&mut self) {
        self.apart = true;
    }

    /// Whether only a pattern naming it reaches the site (see [`Buffer::set_apart`]).
    pub fn is_apart(&self) -> bool {
        self.apart
    }

    /// The format of every word.
    pub fn format(&self) -> Format {
        self.format
    }

    /// Number of words.
    pub fn len(&self) -> usize {
        self.words.len()
    }

    /// Whether the buffer holds no words.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// The values reads see, as `f32`: the decoded words, with any armed one-read fault.
    #[inline]
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The value a read of word `index` sees.
    #[inline]
    pub fn get(&self, index: usize) -> f32 {
        self.values[index]
    }

    /// The stored words (low `format.bits()` bits each).
    pub fn words(&self) -> &[u32] {
        &self.words
    }

    /// The stored word at `index`.
    #[inline]
    pub fn word(&self, index: usize) -> u32 {
        self.words[index]
    }

    /// The word a read of `index` sees: the armed one-read fault's word if any, else the
    /// stored word.
    pub fn visible_word(&self, index: usize) -> u32 {
        match self.read_fault_slot(index) {
            Ok(slot) => self.read_faults[slot].word,
            Err(_) => self.words[index],
        }
    }

    /// Writes `x` rounded to nearest (ties to even) at `index`; stuck bits are forced.
    #[inline]
    pub fn set(&mut self, index: usize, x: f32) {
        let word = self.format.encode(x);
        self.set_word(index, word);
    }

    /// Writes `x` with stochastic rounding from `rng` at `index`; stuck bits are forced.
    #[inline]
    pub fn set_stochastic<R: Rng + ?Sized>(&mut self, index: usize, x: f32, rng: &mut R) {
        let word = self.format.encode_stochastic(x, rng);
        self.set_word(index, word);
    }

    /// Writes `x` with stochastic rounding from the caller's uniform draw in [0, 1) at
    /// `index` (for callers that draw one number for several purposes); stuck bits are forced.
    #[inline]
    pub fn set_stochastic_with(&mut self, index: usize, x: f32, uniform: f64) {
        let word = self.format.encode_stochastic_with(x, uniform);
        self.set_word(index, word);
    }

    /// Writes a raw word (masked to the format's width) at `index`; stuck bits are forced.
    #[inline]
    pub fn set_word(&mut self, index: usize, word: u32) {
        let mut word = word & self.format.word_mask();
        if !self.stuck_filter.is_empty()
            && self.stuck_filter[index / 64] >> (index % 64) & 1 == 1
            && let Ok(slot) = self.stuck_slot(index)
        {
            word = self.stuck[slot].apply(word);
        }
        self.store(index, word);
    }

    /// Writes `values` at `start..start + values.len()`, each rounded to nearest; stuck bits
    /// in the range are forced again. Panics if the range is outside the buffer.
    pub fn write(&mut self, start: usize, values: &[f32]) {
        let end = start + values.len();
        self.format
            .encode_slice(values, &mut self.words[start..end]);
        self.after_bulk_write(start, end);
    }

    /// As [`write`](Self::write), with stochastic rounding: one `f64` drawn per value, in
    /// index order.
    pub fn write_stochastic<R: Rng + ?Sized>(&mut self, start: usize, values: &[f32], rng: &mut R) {
        let end = start + values.len();
        // One match on the format, not one a word: this loop is every optimizer step.
        match self.format {
            Format::Fixed(q) => {
                stochastic_chunks(values, &mut self.words[start..end], rng, |x, u| {
                    q.encode_stochastic_with(x, u)
                })
            }
            Format::Float(f) => {
                stochastic_chunks(values, &mut self.words[start..end], rng, |x, u| {
                    f.encode_stochastic_with(x, u)
                })
            }
        }
        self.after_bulk_write(start, end);
    }

    /// Writes `values[k]` at `indices[k]` for each `k` with stochastic rounding, one `f64`
    /// drawn a value in the order given, as that many [`set_stochastic`](Self::set_stochastic)
    /// calls would (same words, same draws) with the format matched once. Stuck bits are
    /// forced; a written word's one-read fault ends. Panics if the lengths differ or an index
    /// is out of range.
    pub fn write_stochastic_at<R: Rng + ?Sized>(
        &mut self,
        indices: &[u32],
        values: &[f32],
        rng: &mut R,
    ) {
        assert_eq!(indices.len(), values.len(), "a value for every index");
        if !self.stuck.is_empty() || !self.read_faults.is_empty() {
            for (&index, &x) in indices.iter().zip(values) {
                self.set_stochastic(index as usize, x, rng);
            }
            return;
        }
        // No stuck bits and no read faults: encode a chunk, then store and decode it, with
        // the format matched once.
        match self.format {
            Format::Fixed(q) => self.write_chunks_at(
                indices,
                values,
                rng,
                |x, u| q.encode_stochastic_with(x, u),
                |w| q.decode(w),
            ),
            Format::Float(f) => self.write_chunks_at(
                indices,
                values,
                rng,
                |x, u| f.encode_stochastic_with(x, u),
                |w| f.decode(w),
            ),
        }
    }

    /// [`write_stochastic_at`](Self::write_stochastic_at) where nothing is stuck and no
    /// read is armed: a chunk of words encoded ([`stochastic_chunks`]), then stored.
    #[inline]
    fn write_chunks_at<R: Rng + ?Sized>(
        &mut self,
        indices: &[u32],
        values: &[f32],
        rng: &mut R,
        encode: impl Fn(f32, f64) -> u32,
        decode: impl Fn(u32) -> f32,
    ) {
        let mut words = [0u32; STOCHASTIC_CHUNK];
        for (indices, values) in indices
            .chunks(STOCHASTIC_CHUNK)
            .zip(values.chunks(STOCHASTIC_CHUNK))
        {
            let words = &mut words[..values.len()];
            stochastic_chunks(values, words, rng, &encode);
            for (&index, &word) in indices.iter().zip(words.iter()) {
                self.store_plain(index as usize, word, decode(word));
            }
        }
    }

    /// Re-applies stuck bits, refreshes the view and ends one-read faults in `start..end`
    /// after its words were overwritten.
    fn after_bulk_write(&mut self, start: usize, end: usize) {
        let first = self.stuck.partition_point(|s| (s.index as usize) < start);
        let last = self.stuck.partition_point(|s| (s.index as usize) < end);
        for stuck in &self.stuck[first..last] {
            let word = &mut self.words[stuck.index as usize];
            *word = stuck.apply(*word);
        }
        self.format
            .decode_slice(&self.words[start..end], &mut self.values[start..end]);
        if !self.read_faults.is_empty() {
            self.read_faults
                .retain(|r| (r.index as usize) < start || (r.index as usize) >= end);
        }
    }

    /// Stores `word` (already masked and stuck-applied) at `index`, refreshes its view and
    /// ends a one-read fault on it.
    #[inline]
    fn store(&mut self, index: usize, word: u32) {
        self.words[index] = word;
        self.values[index] = self.format.decode(word);
        if !self.read_faults.is_empty()
            && let Ok(slot) = self.read_fault_slot(index)
        {
            self.read_faults.remove(slot);
        }
    }

    /// A memory (transient-M) fault: applies `model` to `bit` of the stored word at `index`
    /// and returns the stored word (before, after). A stuck bit wins over a flip of it, so a
    /// flip of a stuck bit leaves the word as it was. Panics if `bit >= format.bits()`.
    pub fn fault_memory(&mut self, index: usize, bit: u32, model: FaultModel) -> (u32, u32) {
        self.check_bit(bit);
        let before = self.words[index];
        self.set_word(index, model.apply(before, bit));
        (before, self.words[index])
    }

    /// A permanent fault: `bit` of word `index` is stuck at the value `model` forces from now
    /// on, through every write, until [`clear_stuck`](Self::clear_stuck). Sticking a bit
    /// again replaces its stuck value. Returns the stored word (before, after). A bit flip
    /// is not a permanent fault and panics, as does `bit >= format.bits()`.
    pub fn fault_permanent(&mut self, index: usize, bit: u32, model: FaultModel) -> (u32, u32) {
        self.check_bit(bit);
        let value = match model {
            FaultModel::StuckAt0 => 0,
            FaultModel::StuckAt1 => 1 << bit,
            FaultModel::BitFlip => panic!("a bit flip is not a permanent fault"),
        };
        let mask = 1u32 << bit;
        let before = self.words[index];
        if self.stuck_filter.is_empty() {
            self.stuck_filter = vec![0; self.words.len().div_ceil(64)];
        }
        self.stuck_filter[index / 64] |= 1 << (index % 64);
        let slot = upsert_sorted(
            &mut self.stuck,
            index as u32,
            |s| s.index,
            || StuckWord {
                index: index as u32,
                mask: 0,
                value: 0,
            },
        );
        let stuck = &mut self.stuck[slot];
        stuck.mask |= mask;
        stuck.value = (stuck.value & !mask) | value;
        let after = stuck.apply(before);
        self.store(index, after);
        (before, after)
    }

    /// A one-read (transient-1) fault: applies `model` to `bit` of the word that reads of
    /// `index` see, leaving the stored word alone. Returns the visible word (before, after).
    /// Panics if `bit >= format.bits()`.
    pub fn fault_read(&mut self, index: usize, bit: u32, model: FaultModel) -> (u32, u32) {
        self.check_bit(bit);
        let stored = self.words[index];
        let slot = upsert_sorted(
            &mut self.read_faults,
            index as u32,
            |r| r.index,
            || ReadFault {
                index: index as u32,
                word: stored,
            },
        );
        let before = self.read_faults[slot].word;
        let after = model.apply(before, bit);
        self.read_faults[slot].word = after;
        self.values[index] = self.format.decode(after);
        (before, after)
    }

    /// Applies faults whose positions are drawn (site, index, bit, model, persistence) in
    /// order, filling in their before and after words: what the injector and replay share.
    /// Errors only for a permanent bit flip; faults before it stay applied.
    pub(crate) fn apply_faults(&mut self, faults: &mut [AppliedFault]) -> Result<()> {
        let plain_memory = self.stuck.is_empty()
            && self.read_faults.is_empty()
            && faults.iter().all(|f| f.persistence == Persistence::Memory);
        if plain_memory {
            // The common case (transient faults into a buffer without stuck bits or read
            // faults) as a tight loop, with the format matched once.
            match self.format {
                Format::Fixed(q) => self.apply_plain(faults, |w| q.decode(w)),
                Format::Float(f) => self.apply_plain(faults, |w| f.decode(w)),
            }
            return Ok(());
        }
        for fault in faults.iter_mut() {
            let (index, bit) = (fault.index as usize, fault.bit as u32);
            (fault.before, fault.after) = match fault.persistence {
                Persistence::Memory => self.fault_memory(index, bit, fault.model),
                Persistence::OneRead => self.fault_read(index, bit, fault.model),
                Persistence::Permanent if fault.model == FaultModel::BitFlip => {
                    return Err(Error::IncompatiblePersistence {
                        model: fault.model.to_string(),
                        persistence: fault.persistence.to_string(),
                    });
                }
                Persistence::Permanent => self.fault_permanent(index, bit, fault.model),
            };
        }
        Ok(())
    }

    /// Memory faults with nothing stuck and no read fault armed: what
    /// [`fault_memory`](Self::fault_memory) does, without its per-fault checks. Faults on
    /// the same word must be adjacent (the injector's positions are sorted).
    #[inline]
    fn apply_plain(&mut self, faults: &mut [AppliedFault], decode: impl Fn(u32) -> f32) {
        let bits = self.format.bits();
        debug_assert!(faults.windows(2).all(|w| w[0].index <= w[1].index));
        // Loads first, in a loop of nothing else, so that many of the (scattered, often
        // uncached) words are in flight at once; then the stores.
        for fault in faults.iter_mut() {
            fault.before = self.words[fault.index as usize];
        }
        // A word hit twice meets the first fault's word (the loads saw neither).
        let mut last = (usize::MAX, 0);
        for fault in faults.iter_mut() {
            let (index, bit) = (fault.index as usize, fault.bit as u32);
            assert!(bit < bits, "bit {bit} outside format {}", self.format);
            if index == last.0 {
                fault.before = last.1;
            }
            let after = fault.model.apply(fault.before, bit);
            self.store_plain(index, after, decode(after));
            fault.after = after;
            last = (index, after);
        }
    }

    /// Undoes the memory (transient-M) faults among `faults`, all of them this buffer's,
    /// last first: each word gets its recorded `before` back (stuck bits forced as in any
    /// write), provided it still holds its `after`. Other persistences are skipped. Errors:
    /// [`Error::WordOutOfRange`], or [`Error::ReplayMismatch`] with the word found; the faults
    /// after the failing one (in list order) are undone by then, the rest are not.
    pub(crate) fn undo_memory_faults(&mut self, faults: &[AppliedFault]) -> Result<()> {
        if !self.stuck.is_empty() || !self.read_faults.is_empty() {
            return self.undo_each(faults, Self::set_word);
        }
        // The common case (a campaign's inject, run, undo on a buffer with nothing stuck
        // and no read armed): what `set_word` does there, without its checks a word, and
        // the format matched once.
        let mask = self.format.word_mask();
        match self.format {
            Format::Fixed(q) => self.undo_each(faults, |buffer, index, word| {
                let word = word & mask;
                buffer.store_plain(index, word, q.decode(word))
            }),
            Format::Float(f) => self.undo_each(faults, |buffer, index, word| {
                let word = word & mask;
                buffer.store_plain(index, word, f.decode(word))
            }),
        }
    }

    /// Calls `store(self, index, before)` for each memory fault of `faults`, last first,
    /// after checking its word ([`checked_word`](Self::checked_word)).
    #[inline]
    fn undo_each(
        &mut self,
        faults: &[AppliedFault],
        mut store: impl FnMut(&mut Self, usize, u32),
    ) -> Result<()> {
        for fault in faults.iter().rev() {
            if fault.persistence == Persistence::Memory {
                let index = self.checked_word(fault)?;
                store(self, index, fault.before);
            }
        }
        Ok(())
    }

    /// Stores `word` and its decoded `value` at `index`, nothing else: for a buffer with
    /// nothing stuck and no read armed.
    #[inline]
    fn store_plain(&mut self, index: usize, word: u32, value: f32) {
        self.words[index] = word;
        self.values[index] = value;
    }

    /// The index of `fault`'s word, if it is in range and holds the fault's `after`.
    #[inline]
    fn checked_word(&self, fault: &AppliedFault) -> Result<usize> {
        let index = fault.index as usize;
        match self.words.get(index) {
            None => Err(Error::WordOutOfRange {
                site: self.name.clone(),
                index,
                len: self.words.len(),
            }),
            Some(&found) if found != fault.after => Err(Error::ReplayMismatch {
                site: self.name.clone(),
                index,
                bit: fault.bit,
                expected: fault.after,
                found,
            }),
            Some(_) => Ok(index),
        }
    }

    /// Makes reads of word `index` see `value` (encoded to the format, nearest) until the read
    /// ends or the word is written, leaving the stored word alone: how a mitigation that
    /// skips or clips a value acts on what the computation reads. Panics if out of range.
    pub fn override_read(&mut self, index: usize, value: f32) {
        let word = self.format.encode(value);
        let slot = upsert_sorted(
            &mut self.read_faults,
            index as u32,
            |r| r.index,
            || ReadFault {
                index: index as u32,
                word,
            },
        );
        self.read_faults[slot].word = word;
        self.values[index] = self.format.decode(word);
    }

    /// Ends the read that one-read faults target: reads see the stored words again. Returns
    /// how many words had a one-read fault.
    pub fn clear_read_faults(&mut self) -> usize {
        let count = self.read_faults.len();
        for fault in self.read_faults.drain(..) {
            let index = fault.index as usize;
            self.values[index] = self.format.decode(self.words[index]);
        }
        count
    }

    /// Number of words with an armed one-read fault.
    pub fn read_fault_count(&self) -> usize {
        self.read_faults.len()
    }

    /// The permanent faults, sorted by word index, one entry per word.
    pub fn stuck_words(&self) -> &[StuckWord] {
        &self.stuck
    }

    /// Total number of stuck bits.
    pub fn stuck_bit_count(&self) -> u64 {
        self.stuck.iter().map(|s| s.mask.count_ones() as u64).sum()
    }

    /// Removes every permanent fault (a repaired memory); the words keep what they hold now.
    pub fn clear_stuck(&mut self) {
        self.stuck.clear();
        self.stuck_filter = Vec::new();
    }

    /// Number of 0 bits and of 1 bits over all stored words (within the format's width).
    pub fn bit_counts(&self) -> (u64, u64) {
        let bits = self.format.bits() as u64;
        let ones: u64 = self.words.iter().map(|w| w.count_ones() as u64).sum();
        (bits * self.words.len() as u64 - ones, ones)
    }

    /// [`Error::WordOutOfRange`] unless `index < len`.
    #[inline]
    pub fn check_index(&self, index: usize) -> Result<()> {
        if index < self.words.len() {
            Ok(())
        } else {
            Err(Error::WordOutOfRange {
                site: self.name.clone(),
                index,
                len: self.words.len(),
            })
        }
    }

    #[inline]
    fn check_bit(&self, bit: u32) {
        assert!(
            bit < self.format.bits(),
            "bit {bit} outside format {} of buffer `{}`",
            self.format,
            self.name
        );
    }

    fn stuck_slot(&self, index: usize) -> Result<usize, usize> {
        self.stuck
            .binary_search_by_key(&(index as u32), |s| s.index)
    }

    fn read_fault_slot(&self, index: usize) -> Result<usize, usize> {
        self.read_faults
            .binary_search_by_key(&(index as u32), |r| r.index)
    }
}

/// The slot of the entry with key `index` in `entries` (sorted by key), inserting `fresh()`
/// there if there is none. Appending in key order, as an injection does, costs O(1).
fn upsert_sorted<T>(
    entries: &mut Vec<T>,
    index: u32,
    key: impl Fn(&T) -> u32,
    fresh: impl FnOnce() -> T,
) -> usize {
    match entries.last().map(&key) {
        Some(last) if last == index => entries.len() - 1,
        Some(last) if last > index => match entries.binary_search_by_key(&index, key) {
            Ok(slot) => slot,
            Err(slot) => {
                entries.insert(slot, fresh());
                slot
            }
        },
        _ => {
            entries.push(fresh());
            entries.len() - 1
        }
    }
}

/// Values a bulk stochastic write encodes at a time: their uniforms drawn first, in order,
/// then the rounding in a loop free of the generator, which vectorises.
const STOCHASTIC_CHUNK: usize = 64;

/// `words[k] = encode(values[k], u_k)` with `u_k` the k-th `f64` drawn from `rng`: the
/// draws and words of one `encode_stochastic` a value in order, a chunk at a time.
#[inline]
fn stochastic_chunks<R: Rng + ?Sized>(
    values: &[f32],
    words: &mut [u32],
    rng: &mut R,
    encode: impl Fn(f32, f64) -> u32,
) {
    let mut uniforms = [0f64; STOCHASTIC_CHUNK];
    for (values, words) in values
        .chunks(STOCHASTIC_CHUNK)
        .zip(words.chunks_mut(STOCHASTIC_CHUNK))
    {
        let uniforms = &mut uniforms[..values.len()];
        uniforms.iter_mut().for_each(|u| *u = rng.random::<f64>());
        for ((word, &x), &u) in words.iter_mut().zip(values).zip(uniforms.iter()) {
            *word = encode(x, u);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn q8(values: &[f32]) -> Buffer {
        Buffer::from_values("q", Format::fixed(1, 0, 7), values).unwrap()
    }

    #[test]
    fn writes_round_to_the_grid_and_the_view_follows() {
        let mut b = q8(&[0.0; 4]);
        b.set(1, 0.3);
        assert_eq!(b.word(1), 38); // 0.3 * 128 = 38.4
        assert_eq!(b.get(1), 38.0 / 128.0);
        b.write(2, &[-1.0, 2.0]);
        assert_eq!(&b.words()[2..], &[0x80, 0x7F]);
        assert_eq!(&b.values()[2..], &[-1.0, 127.0 / 128.0]);
    }

    #[test]
    fn a_memory_flip_lasts_until_the_word_is_written() {
        let mut b = q8(&[0.5, 0.25]);
        let (before, after) = b.fault_memory(0, 6, FaultModel::BitFlip);
        assert_eq!((before, after), (0x40, 0x00));
        assert_eq!(b.get(0), 0.0);
        assert_eq!(b.get(1), 0.25);
        b.set(1, 0.125); // another word: the fault stays
        assert_eq!(b.word(0), 0x00);
        b.set(0, 0.5);
        assert_eq!(b.word(0), 0x40);
    }

    #[test]
    fn stuck_bits_survive_single_and_bulk_writes_until_cleared() {
        let mut b = q8(&[0.0; 8]);
        b.fault_permanent(3, 7, FaultModel::StuckAt1);
        b.fault_permanent(3, 0, FaultModel::StuckAt0);
        b.fault_permanent(5, 2, FaultModel::StuckAt0);
        assert_eq!(b.stuck_bit_count(), 3);
        b.set(3, 0.5); // 0x40 with bit 7 forced high
        assert_eq!(b.word(3), 0xC0);
        b.set_word(3, 0x01);
        assert_eq!(b.word(3), 0x80);
        b.write(0, &[1.0; 8]); // 0x7F everywhere
        assert_eq!(b.word(3), 0xFE);
        assert_eq!(b.word(5), 0x7B);
        assert_eq!(b.word(4), 0x7F);
        assert_eq!(b.get(3), b.format().decode(0xFE));
        // Sticking a bit again replaces its value.
        b.fault_permanent(3, 7, FaultModel::StuckAt0);
        assert_eq!(b.word(3), 0x7E);
        b.clear_stuck();
        b.set_word(3, 0xFF);
        assert_eq!(b.word(3), 0xFF);
    }

    #[test]
    fn a_flip_of_a_stuck_bit_changes_nothing() {
        let mut b = q8(&[0.0; 2]);
        b.fault_permanent(0, 4, FaultModel::StuckAt0);
        assert_eq!(b.fault_memory(0, 4, FaultModel::BitFlip), (0, 0));
    }

    #[test]
    fn a_one_read_fault_leaves_memory_alone_and_ends_with_the_read() {
        let mut b = q8(&[0.5, 0.25]);
        assert_eq!(b.fault_read(1, 7, FaultModel::BitFlip), (0x20, 0xA0));
        assert_eq!(b.word(1), 0x20);
        assert_eq!(b.visible_word(1), 0xA0);
        assert_eq!(b.get(1), b.format().decode(0xA0));
        // A second fault in the same read builds on the first.
        assert_eq!(b.fault_read(1, 0, FaultModel::StuckAt1), (0xA0, 0xA1));
        assert_eq!(b.clear_read_faults(), 1);
        assert_eq!(b.get(1), 0.25);
        // A write ends the read fault on that word.
        b.fault_read(0, 0, FaultModel::BitFlip);
        b.set(0, 0.5);
        assert_eq!(b.read_fault_count(), 0);
        assert_eq!(b.get(0), 0.5);
    }

    #[test]
    fn out_of_order_faults_keep_the_sparse_lists_sorted() {
        let mut b = q8(&[0.0; 16]);
        for index in [9, 2, 9, 14, 0, 5] {
            b.fault_permanent(index, 1, FaultModel::StuckAt1);
            b.fault_read(index, 1, FaultModel::BitFlip);
        }
        let indices: Vec<u32> = b.stuck_words().iter().map(|s| s.index).collect();
        assert_eq!(indices, [0, 2, 5, 9, 14]);
        assert_eq!(b.read_fault_count(), 5);
    }

    #[test]
    fn stochastic_writes_land_on_a_neighbour() {
        let mut b = q8(&[0.0]);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        for _ in 0..100 {
            b.set_stochastic(0, 0.3, &mut rng);
            assert!(b.word(0) == 38 || b.word(0) == 39);
        }
    }

    #[test]
    fn scattered_stochastic_writes_are_single_writes_in_order() {
        let values = [0.3, -0.71, 0.05, 0.9, -0.2];
        let indices = [4u32, 0, 2, 1, 3];
        for stuck in [false, true] {
            let (mut scattered, mut single) = (q8(&[0.0; 5]), q8(&[0.0; 5]));
            if stuck {
                for b in [&mut scattered, &mut single] {
                    b.fault_permanent(2, 6, FaultModel::StuckAt1);
                    b.fault_read(4, 7, FaultModel::BitFlip);
                }
            }
            let (mut a, mut b) = (
                Xoshiro256PlusPlus::seed_from_u64(3),
                Xoshiro256PlusPlus::seed_from_u64(3),
            );
            for _ in 0..50 {
                scattered.write_stochastic_at(&indices, &values, &mut a);
                for (&i, &x) in indices.iter().zip(&values) {
                    single.set_stochastic(i as usize, x, &mut b);
                }
                assert_eq!(scattered, single);
            }
            assert_eq!(scattered.read_fault_count(), 0);
            assert_eq!(scattered.word(2) >> 6 & 1, stuck as u32);
        }
    }

    #[test]
    fn bit_counts_cover_every_bit() {
        let b = q8(&[-1.0, 0.0, 127.0 / 128.0]); // 0x80, 0x00, 0x7F
        assert_eq!(b.bit_counts(), (16, 8));
    }
}
