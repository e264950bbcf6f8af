//! Faults in a memory under a redundancy code ([`Protection`]): the code's own bits take
//! strikes too, and what a read returns is what the code's decoder makes of the stored
//! (faulty) codeword.
//!
//! The model. A buffer's words hold what reads see; beside them [`ProtectedMemory`] keeps the
//! raw errors each unit of the code stores (a SEC-DED group of 64 data bits and its 8 check
//! bits, a word and its parity bit, a word's three copies). A strike updates the raw errors
//! of its unit, decodes them, and changes the visible word by the difference between the
//! decoded result before and after, as plain bit flips recorded in the [`FaultList`] (so undo
//! and replay work as for any flip). Because the codes are linear, a SEC-DED read depends
//! on the error pattern alone, not on the data; a parity read that sees an error returns a
//! zero word (a one-read fault: the word is read again and comes back clean).
//!
//! Pairing. The data bits are struck exactly as an unprotected memory is, drawing from the
//! same stream in the same order, so a protected point and its unprotected twin take the same
//! strikes on the data; the code's bits (check bits, the two extra copies) draw from a stream
//! of their own. Only when the selector is every bit: a selector of fields names bits of the
//! data words, which the code's bits are not.
//!
//! Coverage. A memory may code only some sites ([`ProtectedMemory::covering`], e.g. the one
//! layer a policy is weakest in): the others are plain memory, struck exactly as
//! [`PreparedFault::inject`] strikes them (the same draws, in the same order), with no code
//! bits and no alarms.
//!
//! Covered: bit flips at a bit error rate, transient-M (raw errors accumulate in a unit until
//! its site is written: call [`ProtectedMemory::written`]) and transient-1 (decoded on top of
//! what the unit stores, then gone). Refused with [`Error::Unprotectable`]: stuck-at faults
//! (a stuck check bit must be re-decoded at every write of its group, which the buffer does
//! not do), exact counts (a count over a coded memory is ambiguous: data bits alone, or every
//! stored bit?), and SEC-DED over words whose width does not divide 64.

use super::inject::Geometry;
use super::sample;
use super::{AppliedFault, BitSelector, FaultAmount, FaultList, FaultModel, FaultSpec};
use super::{Persistence, PreparedFault, SitePattern};
use crate::buffer::Buffer;
use crate::error::{Error, Result};
use crate::protection::{Protection, secded, tmr};
use rand::Rng;
use std::collections::HashMap;

/// The raw errors one unit of a code stores: `data` over its data bits (bit `k` of word `j`
/// of the unit at `j * width + k`), `extra` over the code's bits (SEC-DED: the 8 check bits;
/// parity: bit 0; TMR: copy 1 in the low `width` bits, copy 2 above).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Raw {
    data: u64,
    extra: u64,
}

impl std::ops::BitXor for Raw {
    type Output = Raw;
    fn bitxor(self, other: Raw) -> Raw {
        Raw {
            data: self.data ^ other.data,
            extra: self.extra ^ other.extra,
        }
    }
}

/// What a read of a unit returns: the error it sees in the data, and whether the code
/// raised an alarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Read {
    error: u64,
    detected: bool,
}

/// The code's side of a coded memory: the raw errors of every struck unit, by site, and the
/// counts a trial records. One per run of a policy; [`reset`](Self::reset) with each fresh
/// copy of it.
#[derive(Debug, Clone)]
pub struct ProtectedMemory {
    code: Protection,
    /// The sites the code covers; the others are plain memory.
    coverage: SitePattern,
    /// By site, each struck unit's raw errors and its fault-free data.
    units: HashMap<String, HashMap<u64, (Raw, u64)>>,
    strikes: Vec<(u64, Raw)>,
    detected: u64,
    data_strikes: u64,
    code_strikes: u64,
}

impl ProtectedMemory {
    /// A memory under `code`, every site coded, with nothing struck.
    pub fn new(code: Protection) -> Self {
        Self::covering(code, SitePattern::any())
    }

    /// A memory under `code` for the sites `coverage` matches (by name), the others plain
    /// memory (struck as an uncoded memory is), with nothing struck.
    pub fn covering(code: Protection, coverage: SitePattern) -> Self {
        Self {
            code,
            coverage,
            units: HashMap::new(),
            strikes: Vec::new(),
            detected: 0,
            data_strikes: 0,
            code_strikes: 0,
        }
    }

    /// The code.
    pub fn code(&self) -> Protection {
        self.code
    }

    /// Whether the code covers the site named `site`.
    pub fn covers(&self, site: &str) -> bool {
        self.coverage.matches(site)
    }

    /// Reads whose errors the code detected and could not correct (SEC-DED double errors,
    /// parity errors), counted once a unit when a transient-M strike makes it so and once a
    /// read for transient-1 strikes.
    pub fn detected(&self) -> u64 {
        self.detected
    }

    /// Strikes on data bits and on the code's own bits so far.
    pub fn strikes(&self) -> (u64, u64) {
        (self.data_strikes, self.code_strikes)
    }

    /// `site` was written: every word re-encoded, its raw errors gone.
    pub fn written(&mut self, site: &str) {
        if let Some(units) = self.units.get_mut(site) {
            units.clear();
        }
    }

    /// Forgets every raw error (a fresh copy of the memory); the counts stay.
    pub fn reset(&mut self) {
        self.units.values_mut().for_each(HashMap::clear);
    }

    /// Why no code's model covers `spec` whatever its site (see the module docs), or `None`
    /// when the codes cover it: what a campaign checks before it runs.
    pub fn uncovered(spec: &FaultSpec) -> Option<&'static str> {
        if spec.model() != FaultModel::BitFlip {
            return Some(
                "stuck-at faults under a code are not modelled (a stuck check bit must be decoded again at every write); bit flips are",
            );
        }
        if !matches!(spec.amount(), FaultAmount::Ber(_)) {
            return Some("give a bit error rate: an exact count over a coded memory is ambiguous");
        }
        if spec.persistence() == Persistence::Permanent {
            return Some("permanent flips do not exist");
        }
        None
    }

    /// Checks that the code's model covers `spec` on `buffer` (see the module docs).
    pub fn check(&self, spec: &FaultSpec, buffer: &Buffer) -> Result<()> {
        let refuse = |reason| Error::Unprotectable {
            code: self.code.name(),
            what: format!("`{spec}` on {}", buffer.name()),
            reason,
        };
        if let Some(reason) = Self::uncovered(spec) {
            return Err(refuse(reason));
        }
        let width = buffer.format().bits();
        if self.code == Protection::Secded && 64 % width != 0 {
            return Err(refuse("SEC-DED (72, 64) groups words of 8, 16 or 32 bits"));
        }
        Ok(())
    }

    /// A unit's read for raw errors `raw`, given the unit's fault-free data `original`
    /// (which a parity alarm zeroes).
    fn read(&self, raw: Raw, original: u64, width: u32) -> Read {
        match self.code {
            Protection::Secded => match secded::decode(raw.data, raw.extra as u8) {
                secded::Decoded::Detected(error) => Read {
                    error,
                    detected: true,
                },
                decoded => Read {
                    error: decoded.data(),
                    detected: false,
                },
            },
            Protection::Parity => {
                if (raw.data.count_ones() + raw.extra as u32) & 1 == 1 {
                    Read {
                        error: original,
                        detected: true,
                    }
                } else {
                    Read {
                        error: raw.data,
                        detected: false,
                    }
                }
            }
            Protection::Tmr => {
                let mask = (1u64 << width) - 1;
                let copies = [raw.data, raw.extra & mask, raw.extra >> width & mask];
                Read {
                    error: tmr::vote(copies[0] as u32, copies[1] as u32, copies[2] as u32) as u64,
                    detected: false,
                }
            }
        }
    }

    /// Words a unit spans and bits of the code a unit stores, for words of `width` bits.
    fn unit_shape(&self, width: u32) -> (usize, u64) {
        match self.code {
            Protection::Secded => ((64 / width) as usize, 8),
            Protection::Parity => (1, 1),
            Protection::Tmr => (1, 2 * width as u64),
        }
    }

    /// Applies `strikes` (unit, raw errors struck; sorted by unit) to `buffer` (site `site`
    /// of `out`) with `persistence`: each unit's visible words change by what its read
    /// changes, appended to `out` as flips. Returns the flips applied.
    fn strike(
        &mut self,
        buffer: &mut Buffer,
        site: u32,
        strikes: &[(u64, Raw)],
        persistence: Persistence,
        out: &mut FaultList,
    ) -> Result<usize> {
        let width = buffer.format().bits();
        let (unit_words, _) = self.unit_shape(width);
        let word_mask = if width == 32 {
            u32::MAX as u64
        } else {
            (1u64 << width) - 1
        };
        let start = out.faults.len();
        let mut units = self.units.remove(buffer.name()).unwrap_or_default();
        let mut rest = strikes;
        while let Some(&(unit, _)) = rest.first() {
            let here = rest.partition_point(|&(u, _)| u == unit);
            let struck = rest[..here].iter().fold(Raw::default(), |a, &(_, r)| a ^ r);
            rest = &rest[here..];
            let first_word = unit as usize * unit_words;
            let words = unit_words.min(buffer.len() - first_word);
            // A unit not struck before reads clean: its stored words are its data.
            let (stored, original) = units.get(&unit).copied().unwrap_or_else(|| {
                let data = (0..words).fold(0u64, |acc, j| {
                    acc | (buffer.word(first_word + j) as u64 & word_mask) << (j as u32 * width)
                });
                (Raw::default(), data)
            });
            let before = self.read(stored, original, width);
            let raw = stored ^ struck;
            let mut after = self.read(raw, original, width);
            match persistence {
                Persistence::Memory => {
                    if raw == Raw::default() {
                        units.remove(&unit);
                    } else {
                        units.insert(unit, (raw, original));
                    }
                    self.detected += u64::from(after.detected && !before.detected);
                }
                _ => {
                    self.detected += u64::from(after.detected);
                    if self.code == Protection::Parity && after.detected {
                        // Read again: the one-read error is gone.
                        after = before;
                    }
                }
            }
            let mut change = before.error ^ after.error;
            while change != 0 {
                let position = change.trailing_zeros();
                change &= change - 1;
                let (j, bit) = ((position / width) as usize, position % width);
                if j < words {
                    out.faults.push(AppliedFault {
                        site,
                        index: (first_word + j) as u32,
                        bit: bit as u8,
                        model: FaultModel::BitFlip,
                        persistence,
                        before: 0,
                        after: 0,
                    });
                }
            }
        }
        self.units.insert(buffer.name().to_string(), units);
        buffer.apply_faults(&mut out.faults[start..])?;
        Ok(out.faults.len() - start)
    }
}

impl PreparedFault {
    /// [`inject`](Self::inject) into a coded memory: the data bits struck from `rng` exactly
    /// as `inject` strikes them, the code's bits from `code_rng`, and each struck unit read
    /// through the code (see the module docs). Appends the flips reads now see to `out` and
    /// returns their number. Errors: what [`ProtectedMemory::check`] refuses, and what
    /// `inject` refuses; no buffer changes when it errs.
    pub fn inject_protected<R: Rng + ?Sized, C: Rng + ?Sized>(
        &self,
        sites: &mut [&mut Buffer],
        memory: &mut ProtectedMemory,
        rng: &mut R,
        code_rng: &mut C,
        out: &mut FaultList,
    ) -> Result<usize> {
        self.check_sites(sites)?;
        for (name, geometry) in &self.sites {
            if memory.covers(name) {
                memory.check(&self.spec, sites[geometry.slot])?;
            }
        }
        let FaultAmount::Ber(rate) = self.spec.amount() else {
            unreachable!("checked: a bit error rate")
        };
        let p = rate.value();
        let persistence = self.spec.persistence();
        let every_bit = *self.spec.bits() == BitSelector::All;
        let mut applied = 0;
        let mut strikes = std::mem::take(&mut memory.strikes);
        for (name, geometry) in &self.sites {
            let site = out.site_id(name);
            let buffer = &mut *sites[geometry.slot];
            if !memory.covers(name) {
                // Plain memory: the strikes `inject` draws, applied as they fall.
                let start = out.faults.len();
                if p > 0.0 {
                    sample::bernoulli(geometry.positions, p, rng, |local| {
                        out.faults.push(geometry.fault_at(
                            site,
                            local,
                            FaultModel::BitFlip,
                            persistence,
                        ));
                    });
                }
                memory.data_strikes += (out.faults.len() - start) as u64;
                buffer.apply_faults(&mut out.faults[start..])?;
                applied += out.faults.len() - start;
                continue;
            }
            let width = buffer.format().bits();
            let (unit_words, code_bits) = memory.unit_shape(width);
            strikes.clear();
            draw_strikes(geometry, p, unit_words, width, rng, &mut strikes);
            memory.data_strikes += strikes.len() as u64;
            if every_bit {
                let units = geometry.words.div_ceil(unit_words) as u64;
                let before = strikes.len();
                sample::bernoulli(units * code_bits, p, code_rng, |local| {
                    let extra = 1u64 << (local % code_bits);
                    strikes.push((local / code_bits, Raw { data: 0, extra }));
                });
                memory.code_strikes += (strikes.len() - before) as u64;
                // Both runs are sorted by unit: merge them.
                strikes.sort_by_key(|&(unit, _)| unit);
            }
            applied += memory.strike(buffer, site, &strikes, persistence, out)?;
        }
        memory.strikes = strikes;
        Ok(applied)
    }
}

/// The data strikes of one site at rate `p`, as the unprotected injector draws them, as
/// (unit, raw error) pairs sorted by unit.
fn draw_strikes<R: Rng + ?Sized>(
    geometry: &Geometry,
    p: f64,
    unit_words: usize,
    width: u32,
    rng: &mut R,
    strikes: &mut Vec<(u64, Raw)>,
) {
    if p <= 0.0 {
        return;
    }
    sample::bernoulli(geometry.positions, p, rng, |local| {
        let fault = geometry.fault_at(0, local, FaultModel::BitFlip, Persistence::Memory);
        let (unit, j) = (
            fault.index as u64 / unit_words as u64,
            fault.index as u64 % unit_words as u64,
        );
        let data = 1u64 << (j as u32 * width + fault.bit as u32);
        strikes.push((unit, Raw { data, extra: 0 }));
    });
}

#[cfg(test)]
mod tests;
