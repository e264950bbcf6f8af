//! The injector: applies a [`FaultSpec`] to buffers and records what it did.

use super::sample::Positions;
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
            apply(buffer, index, bit, fault.model, fault.persistence)?;
        }
        Ok(())
    }
}

/// Applies one fault to one bit; the (before, after) words.
#[inline]
fn apply(
    buffer: &mut Buffer,
    index: usize,
    bit: u32,
    model: FaultModel,
    persistence: Persistence,
) -> Result<(u32, u32)> {
    Ok(match persistence {
        Persistence::OneRead => buffer.fault_read(index, bit, model),
        Persistence::Memory => buffer.fault_memory(index, bit, model),
        Persistence::Permanent if model == FaultModel::BitFlip => {
            return Err(Error::IncompatiblePersistence {
                model: model.to_string(),
                persistence: persistence.to_string(),
            });
        }
        Persistence::Permanent => buffer.fault_permanent(index, bit, model),
    })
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
        let mut positions = match self.amount() {
            FaultAmount::Ber(rate) => Positions::bernoulli(total, rate.value(), rng),
            FaultAmount::Count(count) if count > total => {
                return Err(Error::CountExceedsBits {
                    count,
                    available: total,
                });
            }
            FaultAmount::Count(count) => Positions::exact(total, count, rng),
        };
        for site in &mut selected {
            site.site = out.site_id(site.buffer.name());
        }
        out.faults.reserve(positions.expected());
        let (model, persistence) = (self.model(), self.persistence());
        let mut current = 0;
        let mut site_start = 0u64;
        let mut applied = 0;
        while let Some(position) = positions.next(rng) {
            while position >= site_start + selected[current].positions {
                site_start += selected[current].positions;
                current += 1;
            }
            let site = &mut selected[current];
            let local = position - site_start;
            let (index, slot) = match site.shift {
                Some(shift) => (local >> shift, local & (site.bits_per_word - 1)),
                None => (local / site.bits_per_word, local % site.bits_per_word),
            };
            let bit = site.bit_of[slot as usize];
            let (before, after) =
                apply(site.buffer, index as usize, bit as u32, model, persistence)?;
            out.faults.push(AppliedFault {
                site: site.site,
                index: index as u32,
                bit,
                model,
                persistence,
                before,
                after,
            });
            applied += 1;
        }
        Ok(applied)
    }
}
