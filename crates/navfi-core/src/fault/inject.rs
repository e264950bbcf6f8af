//! The injector: applies a [`FaultSpec`] to buffers and records what it did.

use super::sample;
use super::{FaultAmount, FaultModel, FaultSpec, Persistence};
use crate::buffer::Buffer;
use crate::error::{Error, Result};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// One fault as applied: enough to replay it and to see its effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AppliedFault {
    /// Index into [`FaultList::sites`].
    pub site: u32,
    /// Word index in the buffer.
    pub index: u32,
    /// Bit position (0 is the least significant).
    pub bit: u8,
    /// What was done to the bit.
    pub model: FaultModel,
    /// How long it lasts.
    pub persistence: Persistence,
    /// The word before: stored, or for a one-read fault the word a read saw.
    pub before: u32,
    /// The word after, in the same sense. Equal to `before` when the fault was masked (a
    /// flip of a stuck bit, a stuck-at bit that already held its value).
    pub after: u32,
}

/// The faults one or more injections applied, in the order applied, with the site names they
/// refer to. Lists from separate injections concatenate with [`FaultList::append`].
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultList {
    /// Site names; [`AppliedFault::site`] indexes this.
    pub sites: Vec<String>,
    /// The faults.
    pub faults: Vec<AppliedFault>,
}

impl FaultList {
    /// An empty list.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of faults.
    pub fn len(&self) -> usize {
        self.faults.len()
    }

    /// Whether no fault was applied.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Empties the list, keeping its allocations.
    pub fn clear(&mut self) {
        self.sites.clear();
        self.faults.clear();
    }

    /// The name of the site of `fault`.
    pub fn site_name(&self, fault: &AppliedFault) -> &str {
        &self.sites[fault.site as usize]
    }

    /// The index of `name` in `sites`, adding it if new.
    fn site_id(&mut self, name: &str) -> u32 {
        match self.sites.iter().position(|s| s == name) {
            Some(id) => id as u32,
            None => {
                self.sites.push(name.to_string());
                (self.sites.len() - 1) as u32
            }
        }
    }

    /// Appends the faults of `other` after those of `self`.
    pub fn append(&mut self, other: &FaultList) {
        let ids: Vec<u32> = other.sites.iter().map(|s| self.site_id(s)).collect();
        self.faults
            .extend(other.faults.iter().map(|f| AppliedFault {
                site: ids[f.site as usize],
                ..*f
            }));
    }

    /// Applies the recorded faults again, in order, to buffers found by name. Each fault
    /// first checks that the word it meets is the recorded `before` (stored word, or the
    /// visible word for one-read faults), so a list replayed on buffers in the state the
    /// injection met reproduces them bit for bit, and anything else is an error:
    /// [`Error::UnknownSite`], [`Error::WordOutOfRange`], [`Error::ReplayMismatch`].
    /// Faults before the failing one stay applied.
    pub fn replay<'a>(&self, sites: impl IntoIterator<Item = &'a mut Buffer>) -> Result<()> {
        let mut buffers: Vec<&mut Buffer> = sites.into_iter().collect();
        let slots = self
            .sites
            .iter()
            .map(|name| {
                buffers
                    .iter()
                    .position(|b| b.name() == name)
                    .ok_or_else(|| Error::UnknownSite { site: name.clone() })
            })
            .collect::<Result<Vec<usize>>>()?;
        for fault in &self.faults {
            let buffer = &mut *buffers[slots[fault.site as usize]];
            let index = fault.index as usize;
            buffer.check_index(index)?;
            let bit = fault.bit as u32;
            if bit >= buffer.format().bits() {
                return Err(Error::BitOutOfRange {
                    bit,
                    format: buffer.format().to_string(),
                    max: buffer.format().bits() - 1,
                });
            }
            let found = match fault.persistence {
                Persistence::OneRead => buffer.visible_word(index),
                Persistence::Memory | Persistence::Permanent => buffer.word(index),
            };
            if found != fault.before {
                return Err(Error::ReplayMismatch {
                    site: buffer.name().to_string(),
                    index,
                    bit: fault.bit,
                    expected: fault.before,
                    found,
                });
            }
            buffer.apply_faults(std::slice::from_mut(&mut fault.clone()))?;
        }
        Ok(())
    }
}

/// A matching site with its selected bits, seen as `words * bits_per_word` positions.
struct Selected<'a> {
    buffer: &'a mut Buffer,
    /// Bit positions of the selected bits, lowest first.
    bit_of: [u8; 32],
    bits_per_word: u64,
    /// `log2(bits_per_word)` when it is a power of two, so the hot loop shifts.
    shift: Option<u32>,
    positions: u64,
    site: u32,
}

impl FaultSpec {
    /// Injects this fault into the matching sites among `sites`, drawing from `rng`, and
    /// appends what it applied to `out`. Returns the number of faults applied.
    ///
    /// Positions run over the selected bits of the matching sites in the order given, word
    /// by word; they are drawn in O(faults) (see [`FaultAmount`] and the module docs). The
    /// timing is the scheduler's business: this injects now. Errors: a selector that does
    /// not fit a matching site's format, or an exact count larger than the selected bits.
    /// No buffer changes when it errs. Sites that match nothing inject nothing.
    pub fn inject<'a, R: Rng + ?Sized>(
        &self,
        sites: impl IntoIterator<Item = &'a mut Buffer>,
        rng: &mut R,
        out: &mut FaultList,
    ) -> Result<usize> {
        let mut selected = Vec::new();
        let mut total: u64 = 0;
        for buffer in sites {
            if !self.sites().matches(buffer.name()) {
                continue;
            }
            let mask = self.bits().mask(buffer.format())?;
            let mut bit_of = [0u8; 32];
            let mut bits_per_word = 0u64;
            for bit in (0..32).filter(|b| mask >> b & 1 == 1) {
                bit_of[bits_per_word as usize] = bit as u8;
                bits_per_word += 1;
            }
            let positions = buffer.len() as u64 * bits_per_word;
            total += positions;
            selected.push(Selected {
                bit_of,
                bits_per_word,
                shift: bits_per_word
                    .is_power_of_two()
                    .then(|| bits_per_word.trailing_zeros()),
                positions,
                site: 0,
                buffer,
            });
        }
        if let FaultAmount::Count(count) = self.amount()
            && count > total
        {
            return Err(Error::CountExceedsBits {
                count,
                available: total,
            });
        }
        for site in &mut selected {
            site.site = out.site_id(site.buffer.name());
        }
        // Two passes: draw every position into the list first, then apply them site by site,
        // each pass a tight loop of its own.
        let first = out.faults.len();
        out.faults.reserve(match self.amount() {
            FaultAmount::Ber(rate) => sample::bernoulli_capacity(total, rate.value()),
            FaultAmount::Count(count) => count as usize,
        });
        let (model, persistence) = (self.model(), self.persistence());
        let mut current = 0;
        let mut site_start = 0u64;
        let mut site_end = selected.first().map_or(0, |s| s.positions);
        let mut runs = vec![first; selected.len() + 1];
        let faults = &mut out.faults;
        let mut record = |position: u64| {
            while position >= site_end {
                current += 1;
                runs[current] = faults.len();
                site_start = site_end;
                site_end += selected[current].positions;
            }
            let site = &selected[current];
            let local = position - site_start;
            let (index, slot) = match site.shift {
                Some(shift) => (local >> shift, local & (site.bits_per_word - 1)),
                None => (local / site.bits_per_word, local % site.bits_per_word),
            };
            faults.push(AppliedFault {
                site: site.site,
                index: index as u32,
                bit: site.bit_of[slot as usize],
                model,
                persistence,
                before: 0,
                after: 0,
            });
        };
        match self.amount() {
            FaultAmount::Ber(rate) => {
                let mut positions = sample::Bernoulli::new(total, rate.value());
                while let Some(position) = positions.next(rng) {
                    record(position);
                }
            }
            FaultAmount::Count(count) => {
                sample::exact(total, count, rng)
                    .into_iter()
                    .for_each(record);
            }
        }
        let end = out.faults.len();
        runs[current + 1..].fill(end);
        for (site, run) in selected.iter_mut().zip(runs.windows(2)) {
            site.buffer.apply_faults(&mut out.faults[run[0]..run[1]])?;
        }
        Ok(out.faults.len() - first)
    }
}
