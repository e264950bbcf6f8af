//! Inference faults in a policy's sites, and the range guard on them: what the Q-table's and
//! the DQN's rollouts and the drone's flights share (a table is one parameter site and no
//! inference buffers).
//!
//! A network lists its sites parameters first, then its inference buffers in the order a pass
//! writes them (see `navfi_nn::mlp` and `navfi_nn::c3f2`). Of a fault plan:
//! - `Static` faults (transient-M flips, stuck-at bits; any site) hit a fresh copy of the
//!   network before an episode. Stuck bits in an inference buffer survive every write.
//! - step-timed faults in the parameters are injected before each step (one-read faults end
//!   with it); step-timed faults in an inference buffer are injected right after a pass writes
//!   it, before the next layer reads it (dynamic injection). An exact count is drawn within the
//!   parameters, or within one buffer.
//!
//! The guard (optional) checks every parameter after an injection (a copy no fault touched
//! holds the profiled policy's values, all inside its profile) and every inference buffer
//! after each write; values outside the fault-free profile (widened by 1.1; fixed point: sign
//! and integer bits only) are read as zero or the bound, and counted. Its profile is memory
//! too: faults whose site pattern asks for it (`guard.*`; see `navfi_nn::guard`) strike a
//! fresh copy of its bounds each episode (static ones) or before a step (step-timed ones).
//! Without a guard they have nothing to strike.
//!
//! A redundancy code (optional, instead of the guard or under it; see
//! [`InferenceFaults::with_code`]) puts every site (or the sites a pattern names, the others
//! plain memory) in a coded memory: each injection goes through
//! [`navfi_core::PreparedFault::inject_protected`], a fresh copy's memory starts clean, and a
//! written inference buffer is re-encoded (its raw errors gone). Its alarms are the reads
//! the code detected and could not correct; with the guard over it, the guard's are added.

use crate::error::{Error, Result};
use crate::faults::FAULT_LIST_CAP;
use crate::faults::{Clock, FaultSchedule, InjectionLog, PreparedSchedule};
use navfi_core::{Buffer, Moment, ProtectedMemory, Protection, SitePattern, TrialRng, TrialSeed};
use navfi_nn::guard::{RangeGuard, RangeProfile};

/// What stands between a policy's memory and its inference faults.
#[derive(Debug, Clone)]
pub enum Safeguard {
    /// The range guard (or clip) on every site.
    Guard(RangeGuard),
    /// The sites `sites` matches in a memory under a redundancy code (every site:
    /// [`SitePattern::any`]), the others plain memory.
    Code {
        /// The code.
        code: Protection,
        /// The sites it covers.
        sites: SitePattern,
    },
    /// Both: the guard on every site, over a memory under a code for the sites `sites`
    /// matches (what a read decodes is what the guard checks; alarms are both's).
    GuardedCode {
        /// The guard.
        guard: RangeGuard,
        /// The code.
        code: Protection,
        /// The sites it covers.
        sites: SitePattern,
    },
}

/// A fault plan prepared for one network's inference, with its guard and fault stream.
pub struct InferenceFaults {
    every: PreparedSchedule,
    parameters: PreparedSchedule,
    parameter_count: usize,
    dynamic: Vec<(String, PreparedSchedule)>,
    guard: Option<RangeGuard>,
    /// The guard's profile as stored, and its faults.
    profile: Option<(RangeProfile, PreparedSchedule)>,
    rng: TrialRng,
    /// The redundancy code's memory and the stream its own bits draw from.
    coded: Option<(ProtectedMemory, TrialRng)>,
    log: InjectionLog,
    failure: Option<Error>,
}

/// Injects `$faults` due at `$moment` into `$sites`, through the code when there is one. A
/// macro, not a method: the schedules are fields of `self`, borrowed beside its streams.
macro_rules! inject {
    ($self:ident, $faults:expr, $moment:expr, $clock:expr, $sites:expr) => {
        match $self.coded.as_mut() {
            None => $faults.inject_due($moment, $clock, $sites, &mut $self.rng, &mut $self.log),
            Some((memory, code_rng)) => $faults.inject_due_protected(
                $moment,
                $clock,
                $sites,
                memory,
                &mut $self.rng,
                code_rng,
                &mut $self.log,
            ),
        }
    };
}

impl InferenceFaults {
    /// `schedule` prepared for `sites` (the network's, parameters first: `parameter_count`
    /// of them), drawing from `rng`. Errors name a fault that does not fit the sites.
    pub fn new(
        schedule: &FaultSchedule,
        sites: &[&Buffer],
        parameter_count: usize,
        guard: Option<RangeGuard>,
        rng: TrialRng,
    ) -> Result<Self> {
        let mut dynamic = Vec::new();
        for buffer in &sites[parameter_count..] {
            let faults = schedule.prepare_step_faults(&[buffer])?;
            if !faults.is_empty() {
                dynamic.push((buffer.name().to_string(), faults));
            }
        }
        let profile = match &guard {
            Some(guard) => {
                let faults = schedule.prepare_profile(&guard.profile().buffers())?;
                (!faults.is_empty()).then(|| (guard.profile().clone(), faults))
            }
            None => None,
        };
        Ok(Self {
            profile,
            every: schedule.prepare(sites)?,
            parameters: schedule.prepare_step_faults(&sites[..parameter_count])?,
            parameter_count,
            dynamic,
            guard,
            rng,
            coded: None,
            log: InjectionLog::new(FAULT_LIST_CAP),
            failure: None,
        })
    }

    /// [`new`](Self::new) with `safeguard`: the faults from `seed`'s `"faults"` stream, a
    /// code's own bits from its `"faults/code"` stream.
    pub fn safeguarded(
        schedule: &FaultSchedule,
        sites: &[&Buffer],
        parameter_count: usize,
        safeguard: Option<Safeguard>,
        seed: TrialSeed,
    ) -> Result<Self> {
        let (guard, code) = match safeguard {
            None => (None, None),
            Some(Safeguard::Guard(guard)) => (Some(guard), None),
            Some(Safeguard::Code { code, sites }) => {
                (None, Some(ProtectedMemory::covering(code, sites)))
            }
            Some(Safeguard::GuardedCode { guard, code, sites }) => {
                (Some(guard), Some(ProtectedMemory::covering(code, sites)))
            }
        };
        let faults = Self::new(
            schedule,
            sites,
            parameter_count,
            guard,
            seed.stream("faults"),
        )?;
        Ok(match code {
            Some(memory) => faults.with_code(memory, seed.stream("faults/code")),
            None => faults,
        })
    }

    /// The sites `memory` covers under its code (the others plain memory), the code's own
    /// bits struck from `code_rng` (a stream apart from the faults', so that the data bits
    /// take the strikes an uncoded run takes). `memory` should be fresh: its counts are the
    /// trial's.
    pub fn with_code(mut self, memory: ProtectedMemory, code_rng: TrialRng) -> Self {
        self.coded = Some((memory, code_rng));
        self
    }

    /// Before episode `episode` on a fresh copy's `sites`: its static faults, then the guard
    /// on the parameters.
    pub fn start_episode(&mut self, sites: &mut [&mut Buffer], episode: u64) -> Result<()> {
        let clock = Clock { episode, step: 0 };
        let before = self.log.applied;
        if let Some((memory, _)) = self.coded.as_mut() {
            memory.reset();
        }
        inject!(self, self.every, Moment::Start, clock, sites)?;
        if let (Some((stored, faults)), Some(guard)) = (&self.profile, self.guard.as_mut()) {
            *guard.profile_mut() = stored.clone();
            faults.inject_due(
                Moment::Start,
                clock,
                &mut guard.profile_mut().buffers_mut(),
                &mut self.rng,
                &mut self.log,
            )?;
        }
        self.guard_parameters(sites, before);
        Ok(())
    }

    /// Whether any fault is step-timed, i.e. [`before_step`](Self::before_step) has work:
    /// callers skip gathering their sites every step when not.
    #[inline]
    pub fn has_step_faults(&self) -> bool {
        self.every.has_step_faults()
            || self
                .profile
                .as_ref()
                .is_some_and(|(_, faults)| faults.has_step_faults())
    }

    /// Before the step at `clock`: the last step's one-read faults end, the step's faults in
    /// the parameters are injected and the guard checks them.
    pub fn before_step(&mut self, sites: &mut [&mut Buffer], clock: Clock) -> Result<()> {
        if !self.has_step_faults() {
            return Ok(());
        }
        if self.every.has_one_read_faults() {
            // Ends the last step's one-read faults (and the guard's overlays on them).
            self.every.end_step(sites);
        }
        let before = self.log.applied;
        let parameters = &mut sites[..self.parameter_count];
        inject!(
            self,
            self.parameters,
            Moment::Step(clock.step),
            clock,
            parameters
        )?;
        if let (Some((_, faults)), Some(guard)) = (&self.profile, self.guard.as_mut())
            && faults.has_step_faults()
        {
            let bounds = &mut guard.profile_mut().buffers_mut();
            if faults.has_one_read_faults() {
                faults.end_step(bounds);
            }
            faults.inject_due(
                Moment::Step(clock.step),
                clock,
                bounds,
                &mut self.rng,
                &mut self.log,
            )?;
        }
        self.guard_parameters(sites, before);
        Ok(())
    }

    /// The hook of a pass at `clock`, for each inference buffer right after it is written:
    /// its dynamic faults, then the guard. An injection error is kept for
    /// [`take_failure`](Self::take_failure).
    pub fn on_write(&mut self, buffer: &mut Buffer, clock: Clock) {
        if let Some((memory, _)) = self.coded.as_mut() {
            memory.written(buffer.name());
        }
        if let Some((_, faults)) = self.dynamic.iter().find(|(name, _)| name == buffer.name())
            && let Err(error) =
                inject!(self, faults, Moment::Step(clock.step), clock, &mut [buffer])
        {
            self.failure.get_or_insert(error);
        }
        if let Some(guard) = self.guard.as_mut() {
            guard.check(buffer);
        }
    }

    /// The first error a hook met, if any.
    pub fn take_failure(&mut self) -> Result<()> {
        self.failure.take().map_or(Ok(()), Err)
    }

    /// What was injected, and the alarms: the guard's, or the code's detected reads (0
    /// without either).
    pub fn finish(self) -> (InjectionLog, u64) {
        let code_alarms = self.coded.map_or(0, |(memory, _)| memory.detected());
        (self.log, self.guard.map_or(0, |g| g.alarms) + code_alarms)
    }

    /// The guard over the parameters, unless nothing has struck them or the profile since
    /// `before` (the log's count then): the profile covers the fault-free policy's
    /// parameters, so an untouched copy has nothing to flag, and skipping the check keeps
    /// small policies' rollouts from paying for it.
    fn guard_parameters(&mut self, sites: &mut [&mut Buffer], before: u64) {
        if self.log.applied == before && self.profile.is_none() {
            return;
        }
        if let Some(guard) = self.guard.as_mut() {
            for parameters in &mut sites[..self.parameter_count] {
                guard.check(parameters);
            }
        }
    }
}
