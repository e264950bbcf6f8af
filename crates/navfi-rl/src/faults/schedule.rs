//! Fault scheduling: which faults of a plan are due when, applied to a policy's buffers, and
//! the log of what was injected at which episode and step.

use crate::error::{Error, Result};
use navfi_core::{
    Buffer, FaultList, FaultSpec, Moment, Persistence, PreparedFault, ProtectedMemory, Timing,
};
use navfi_nn::guard::{asks_for_profile, profile_part};
use rand::Rng;
use serde::Serialize;
use std::collections::BTreeMap;

/// Where a run is: episodes and steps count from 0; steps over the whole run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Clock {
    /// The current episode.
    pub episode: u64,
    /// Steps taken so far in the run.
    pub step: u64,
}

/// One injection: `count` faults from spec `spec` of the plan at `clock`, stored at
/// `first..first + count` of the log's fault list (when the list was kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct InjectionEvent {
    /// Index of the spec in the plan.
    pub spec: u32,
    /// When it happened.
    pub clock: Clock,
    /// Index of its first fault in [`InjectionLog::faults`].
    pub first: u64,
    /// How many faults it applied.
    pub count: u64,
}

/// What a run injected. The fault list is kept up to a cap (every-step one-read faults
/// over a long run can make millions); counts are always exact. Two logs are equal when
/// what they record is (the cap and scratch space aside).
#[derive(Debug, Clone, Default, Serialize)]
pub struct InjectionLog {
    /// The faults applied, in order, while fewer than the cap.
    pub faults: FaultList,
    /// The injections that applied at least one fault, while fewer than the cap.
    pub events: Vec<InjectionEvent>,
    /// Faults applied in all.
    pub applied: u64,
    /// Whether faults or events were left out because of the cap.
    pub truncated: bool,
    /// Faults that turned a finite word into NaN or an infinity (possible in the float
    /// formats only), counted by site name, cap or not. A word a later write recomputes
    /// (a stuck exponent bit under training updates, say) is counted when the fault struck,
    /// not again at each write.
    pub non_finite: BTreeMap<String, u64>,
    #[serde(skip)]
    keep: usize,
    /// Where injections past the cap go, reused so that they allocate nothing.
    #[serde(skip)]
    scratch: FaultList,
}

impl PartialEq for InjectionLog {
    fn eq(&self, other: &Self) -> bool {
        (
            &self.faults,
            &self.events,
            self.applied,
            self.truncated,
            &self.non_finite,
        ) == (
            &other.faults,
            &other.events,
            other.applied,
            other.truncated,
            &other.non_finite,
        )
    }
}

impl InjectionLog {
    /// A log keeping at most `keep` faults in its list.
    pub fn new(keep: usize) -> Self {
        Self {
            keep,
            ..Self::default()
        }
    }
}

/// A fault plan; [`prepare`](Self::prepare) resolves it for a run's sites.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSchedule {
    plan: Vec<FaultSpec>,
}

/// Whether a fault is injected before steps rather than at the start of an episode or run.
fn step_timed(spec: &FaultSpec) -> bool {
    matches!(spec.timing(), Timing::AtStep(_) | Timing::EveryStep)
}

impl FaultSchedule {
    /// The schedule of `plan` (an empty plan injects nothing).
    pub fn new(plan: Vec<FaultSpec>) -> Self {
        Self { plan }
    }

    /// The plan.
    pub fn plan(&self) -> &[FaultSpec] {
        &self.plan
    }

    /// Whether any fault is timed by steps.
    pub fn has_step_faults(&self) -> bool {
        self.plan.iter().any(step_timed)
    }

    /// Whether any fault is one-read.
    pub fn has_one_read_faults(&self) -> bool {
        self.plan
            .iter()
            .any(|f| f.persistence() == Persistence::OneRead)
    }

    /// Checks that every fault is timed within a run of `episodes` episodes and at most
    /// `steps` steps (either `None`: not known, not checked): `episode=K` needs K below
    /// `episodes`, `step=K` K below `steps`. A fault past the run would inject nothing.
    pub fn check_within(&self, episodes: Option<u64>, steps: Option<u64>) -> Result<()> {
        for spec in &self.plan {
            let (when, limit, unit) = match spec.timing() {
                Timing::AtEpisode(k) => (k, episodes, "episode"),
                Timing::AtStep(k) => (k, steps, "step"),
                // The last step it may draw.
                Timing::AtRandomStep { from, to } => {
                    let last = to.map_or(from, |t| t - 1);
                    (last, steps, "step")
                }
                Timing::Static | Timing::EveryStep => continue,
            };
            if let Some(limit) = limit
                && when >= limit
            {
                return Err(Error::PastTheRun {
                    spec: spec.to_string(),
                    when: format!("{unit} {when}"),
                    last: format!("{unit} {}", limit.saturating_sub(1)),
                });
            }
        }
        Ok(())
    }

    /// Checks the plan for an inference run whose rollouts (or flights) take at most `cap`
    /// steps each, where a step-timed fault counts the steps of each rollout: `step=K`
    /// needs K below `cap`, and an `episode=K` fault is refused (no inference run has
    /// episode moments, so it would inject nothing). [`Error::PastTheRun`] or
    /// [`Error::BadSetting`] naming the fault: a single run refuses what a campaign would.
    pub fn check_inference(&self, cap: u32) -> Result<()> {
        if let Some(spec) = self
            .plan
            .iter()
            .find(|spec| matches!(spec.timing(), Timing::AtEpisode(_)))
        {
            return Err(Error::BadSetting {
                name: "fault",
                value: spec.to_string(),
                reason: "an inference fault is static (before each rollout) or timed by the step of each rollout (step=K, step=every); episode=K times a training fault",
            });
        }
        self.check_within(None, Some(cap.into()))
    }

    /// The plan with each random-step fault's step drawn for a run of `steps` steps
    /// (uniform over its range: see [`Timing::drawn`]) from `rng`, in plan order, and the
    /// steps drawn, in that order. A plan without one is returned as it is and draws
    /// nothing from `rng`. [`Error::PastTheRun`] for a range that does not fit.
    pub fn drawn<R: Rng + ?Sized>(&self, steps: u64, rng: &mut R) -> Result<(Self, Vec<u64>)> {
        let mut drawn = Vec::new();
        let plan = self
            .plan
            .iter()
            .map(|spec| {
                let timing =
                    spec.timing()
                        .drawn(steps, rng)
                        .map_err(|reason| Error::PastTheRun {
                            spec: spec.to_string(),
                            when: reason,
                            last: format!("step {}", steps.saturating_sub(1)),
                        })?;
                if let (Timing::AtRandomStep { .. }, Timing::AtStep(k)) = (spec.timing(), timing) {
                    drawn.push(k);
                }
                Ok(spec.clone().with_timing(timing))
            })
            .collect::<Result<_>>()?;
        Ok((Self { plan }, drawn))
    }

    /// Checks that every fault's site pattern matches at least one of `sites` (names):
    /// a pattern that matches nothing is almost always a typo, and would inject nothing.
    /// Faults that ask for the range guard's profile (see
    /// [`navfi_nn::guard::asks_for_profile`]) are checked against it instead, where there is
    /// one ([`prepare_profile`](Self::prepare_profile)).
    pub fn check_sites(&self, sites: &[&str]) -> Result<()> {
        self.check_sites_of(sites, |spec| !asks_for_profile(spec.sites()))
    }

    fn check_sites_of(&self, sites: &[&str], checked: impl Fn(&FaultSpec) -> bool) -> Result<()> {
        for spec in self.plan.iter().filter(|spec| checked(spec)) {
            if !sites.iter().any(|name| spec.sites().matches(name)) {
                return Err(Error::NoSuchSite {
                    spec: spec.to_string(),
                    pattern: spec.sites().as_str().to_string(),
                    sites: sites.join(", "),
                });
            }
        }
        Ok(())
    }

    /// The plan resolved against the sites of a run (see [`navfi_core::PreparedFault`]):
    /// matching and bit selection are done once here, not at every step. Errors name the
    /// fault that does not fit (a selector outside a site's format, a count too large, a
    /// site pattern that matches none of `sites`: see [`check_sites`](Self::check_sites)).
    pub fn prepare(&self, sites: &[&Buffer]) -> Result<PreparedSchedule> {
        let names: Vec<&str> = sites.iter().map(|site| site.name()).collect();
        self.check_sites(&names)?;
        self.prepare_where(sites, |spec| {
            !asks_for_profile(spec.sites()) || names.iter().any(|name| spec.sites().matches(name))
        })
    }

    /// The faults that ask for the range guard's profile, prepared against its bounds'
    /// buffers (`profile`) with only their pattern's `guard.` alternatives (see
    /// [`navfi_nn::guard::profile_part`]); each must match one of them.
    pub fn prepare_profile(&self, profile: &[&Buffer]) -> Result<PreparedSchedule> {
        let names: Vec<&str> = profile.iter().map(|site| site.name()).collect();
        let part = FaultSchedule::new(
            self.plan
                .iter()
                .map(|spec| match profile_part(spec.sites()) {
                    Some(part) => spec.clone().with_sites(part),
                    None => spec.clone(),
                })
                .collect(),
        );
        let asks = |spec: &FaultSpec| asks_for_profile(spec.sites());
        part.check_sites_of(&names, asks)?;
        // The rewritten plan keeps every spec's place, so logs name the same plan indices.
        part.prepare_where(profile, asks)
    }

    /// The plan's step-timed faults (`AtStep`, `EveryStep`) whose pattern matches one of
    /// `sites`, prepared against `sites` alone: what a network injects into one of its
    /// inference buffers right after a pass writes it (dynamic faults), or into its
    /// parameters before a step. An exact count is drawn within `sites`. Logged injections
    /// name their fault by its index in the whole plan.
    pub fn prepare_step_faults(&self, sites: &[&Buffer]) -> Result<PreparedSchedule> {
        self.prepare_where(sites, |spec| {
            step_timed(spec) && sites.iter().any(|site| spec.sites().matches(site.name()))
        })
    }

    /// The faults `keep` accepts, prepared against `sites`, with their plan indices.
    fn prepare_where(
        &self,
        sites: &[&Buffer],
        keep: impl Fn(&FaultSpec) -> bool,
    ) -> Result<PreparedSchedule> {
        if let Some(spec) = self
            .plan
            .iter()
            .find(|spec| matches!(spec.timing(), Timing::AtRandomStep { .. }))
        {
            return Err(Error::UndrawnStep {
                spec: spec.to_string(),
            });
        }
        let faults: Vec<(u32, PreparedFault)> = self
            .plan
            .iter()
            .enumerate()
            .filter(|(_, spec)| keep(spec))
            .map(|(index, spec)| {
                spec.prepare(sites)
                    .map(|prepared| (index as u32, prepared))
                    .map_err(|source| Error::Fault {
                        spec: spec.to_string(),
                        source,
                    })
            })
            .collect::<Result<_>>()?;
        Ok(PreparedSchedule {
            step_faults: faults.iter().any(|(_, f)| step_timed(f.spec())),
            one_read_faults: faults
                .iter()
                .any(|(_, f)| f.spec().persistence() == Persistence::OneRead),
            faults,
        })
    }
}

/// A [`FaultSchedule`] (or part of it) prepared for the sites of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedSchedule {
    /// Each fault with its index in the plan, which logged injections name.
    faults: Vec<(u32, PreparedFault)>,
    step_faults: bool,
    one_read_faults: bool,
}

impl PreparedSchedule {
    /// Whether any fault is timed by steps (so the loop must ask before every step).
    #[inline]
    pub fn has_step_faults(&self) -> bool {
        self.step_faults
    }

    /// Whether any fault is one-read (so reads must be ended after every step).
    #[inline]
    pub fn has_one_read_faults(&self) -> bool {
        self.one_read_faults
    }

    /// Whether the schedule holds no fault at all.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Injects every fault due at `moment` into `sites` (the sites it was prepared for),
    /// drawing from `rng`, and logs it at `clock`. Returns the number of faults applied.
    pub fn inject_due<R: Rng + ?Sized>(
        &self,
        moment: Moment,
        clock: Clock,
        sites: &mut [&mut Buffer],
        rng: &mut R,
        log: &mut InjectionLog,
    ) -> Result<u64> {
        self.inject_due_with(moment, clock, sites, log, |fault, sites, out| {
            fault.inject(sites, rng, out)
        })
    }

    /// [`inject_due`](Self::inject_due) into a memory under a redundancy code: each fault
    /// through [`PreparedFault::inject_protected`], the code's bits drawn from `code_rng`.
    /// The log holds the flips reads see, after the code.
    #[allow(clippy::too_many_arguments)]
    pub fn inject_due_protected<R: Rng + ?Sized, C: Rng + ?Sized>(
        &self,
        moment: Moment,
        clock: Clock,
        sites: &mut [&mut Buffer],
        memory: &mut ProtectedMemory,
        rng: &mut R,
        code_rng: &mut C,
        log: &mut InjectionLog,
    ) -> Result<u64> {
        self.inject_due_with(moment, clock, sites, log, |fault, sites, out| {
            fault.inject_protected(sites, memory, rng, code_rng, out)
        })
    }

    fn inject_due_with(
        &self,
        moment: Moment,
        clock: Clock,
        sites: &mut [&mut Buffer],
        log: &mut InjectionLog,
        mut inject: impl FnMut(
            &PreparedFault,
            &mut [&mut Buffer],
            &mut FaultList,
        ) -> navfi_core::Result<usize>,
    ) -> Result<u64> {
        let mut applied = 0;
        for &(index, ref fault) in &self.faults {
            if !fault.spec().timing().is_due(moment) {
                continue;
            }
            let first = log.faults.len();
            let kept = log.faults.len() < log.keep;
            let count = if kept {
                inject(fault, sites, &mut log.faults)
            } else {
                // Past the cap: inject into a scratch list and keep only the count.
                log.scratch.clear();
                let count = inject(fault, sites, &mut log.scratch);
                log.truncated |= count.as_ref().is_ok_and(|&n| n > 0);
                count
            }
            .map_err(|source| Error::Fault {
                spec: fault.spec().to_string(),
                source,
            })? as u64;
            if sites.iter().any(|site| site.format().has_non_finite()) {
                let (list, from) = if kept {
                    (&log.faults, first)
                } else {
                    (&log.scratch, 0)
                };
                count_non_finite(list, from, sites, &mut log.non_finite);
            }
            if count > 0 && !log.truncated {
                log.events.push(InjectionEvent {
                    spec: index,
                    clock,
                    first: first as u64,
                    count,
                });
            }
            applied += count;
        }
        log.applied += applied;
        Ok(applied)
    }

    /// Ends the read of one-read faults on every site (call after each step when
    /// [`has_one_read_faults`](Self::has_one_read_faults)).
    #[inline]
    pub fn end_step(&self, sites: &mut [&mut Buffer]) {
        for site in sites {
            site.clear_read_faults();
        }
    }
}

/// Adds to `counts` the faults of `list` from `from` on whose word went from finite to NaN
/// or an infinity in its site's format (sites found by name among `sites`).
fn count_non_finite(
    list: &FaultList,
    from: usize,
    sites: &[&mut Buffer],
    counts: &mut BTreeMap<String, u64>,
) {
    for fault in &list.faults[from..] {
        let name = list.site_name(fault);
        let Some(site) = sites.iter().find(|site| site.name() == name) else {
            continue;
        };
        let format = site.format();
        if format.is_finite_word(fault.before) && !format.is_finite_word(fault.after) {
            *counts.entry(name.to_string()).or_default() += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::{Format, TrialSeed};

    #[test]
    fn faults_that_make_a_word_nan_or_infinite_are_counted_once_by_site() {
        // fp16 1.0 is 0x3c00 (exponent 01111): setting bit 14 makes exponent 11111, an
        // infinity. A fixed-point site next to it never counts (15.0 with bit 14 set is
        // still a number).
        let mut half = Buffer::from_values(
            "half",
            Format::Float(navfi_core::FloatFormat::Fp16),
            &[1.0, 1.0, 0.5],
        )
        .unwrap();
        let mut fixed = Buffer::from_values("fixed", Format::fixed(1, 4, 11), &[15.0; 3]).unwrap();
        let plan = FaultSchedule::new(vec!["stuck1:ber=1:bits=14".parse().unwrap()]);
        let schedule = plan.prepare(&[&half, &fixed]).unwrap();
        let mut rng = TrialSeed::from_value(1).stream("faults");
        let mut log = InjectionLog::new(1);
        let sites = &mut [&mut half, &mut fixed];
        let applied = schedule
            .inject_due(Moment::Start, Clock::default(), sites, &mut rng, &mut log)
            .unwrap();
        assert_eq!(applied, 6);
        // 0.5 (0x3800, exponent 01110) becomes 0x7800 = 32768: finite.
        assert_eq!(log.non_finite, BTreeMap::from([("half".to_string(), 2)]));
        assert!(sites[0].values()[..2].iter().all(|v| v.is_infinite()));
        // Past the log's cap (1 fault kept), the count still holds; a word already
        // infinite is not counted again.
        schedule
            .inject_due(Moment::Start, Clock::default(), sites, &mut rng, &mut log)
            .unwrap();
        assert!(log.truncated);
        assert_eq!(log.non_finite, BTreeMap::from([("half".to_string(), 2)]));
    }

    #[test]
    fn only_due_faults_are_injected_and_logged_with_their_time() {
        let plan = FaultSchedule::new(vec![
            "flip:count=2:episode=3".parse().unwrap(),
            "stuck1:count=1".parse().unwrap(),
            "flip:count=1:mode=transient-1:step=every".parse().unwrap(),
        ]);
        assert!(plan.has_step_faults());
        assert!(plan.has_one_read_faults());
        let mut table = Buffer::new("qtable", Format::fixed(1, 0, 7), 16).unwrap();
        let schedule = plan.prepare(&[&table]).unwrap();
        let mut rng = TrialSeed::from_value(1).stream("faults");
        let mut log = InjectionLog::new(usize::MAX);
        let clock = Clock::default();
        let sites = &mut [&mut table];
        let mut due = |moment, clock| {
            schedule
                .inject_due(moment, clock, sites, &mut rng, &mut log)
                .unwrap()
        };
        assert_eq!(due(Moment::Start, clock), 1);
        let at = Clock {
            episode: 3,
            step: 40,
        };
        assert_eq!(due(Moment::EpisodeStart(2), at), 0);
        assert_eq!(due(Moment::EpisodeStart(3), at), 2);
        assert_eq!(due(Moment::Step(40), at), 1);
        assert_eq!(table.read_fault_count(), 1);
        schedule.end_step(&mut [&mut table]);
        assert_eq!(table.read_fault_count(), 0);
        assert_eq!(log.applied, 4);
        let specs: Vec<u32> = log.events.iter().map(|e| e.spec).collect();
        assert_eq!(specs, [1, 0, 2]);
        assert_eq!(log.events[1].clock, at);
        assert_eq!(log.events[2].first, 3);
    }

    #[test]
    fn a_site_pattern_that_matches_no_site_is_refused_when_prepared() {
        let table = Buffer::new("qtable", Format::fixed(1, 0, 7), 16).unwrap();
        let plan = FaultSchedule::new(vec![
            "flip:count=1".parse().unwrap(),
            "flip:count=1:site=fc1.*".parse().unwrap(),
        ]);
        let error = plan.prepare(&[&table]).unwrap_err();
        assert!(
            matches!(&error, Error::NoSuchSite { pattern, sites, .. } if pattern == "fc1.*" && sites == "qtable"),
            "{error}"
        );
        let fits = FaultSchedule::new(vec!["flip:count=1:site=q*".parse().unwrap()]);
        assert!(fits.prepare(&[&table]).is_ok());
    }

    #[test]
    fn a_part_of_the_plan_logs_its_faults_by_their_index_in_the_whole_plan() {
        let plan = FaultSchedule::new(vec![
            "stuck1:count=1".parse().unwrap(),
            "flip:count=1:site=activation:mode=transient-1:step=every"
                .parse()
                .unwrap(),
        ]);
        let mut activation = Buffer::new("activation", Format::fixed(1, 3, 12), 8).unwrap();
        let part = plan.prepare_step_faults(&[&activation]).unwrap();
        assert!(part.has_step_faults() && part.has_one_read_faults());
        let mut log = InjectionLog::new(10);
        let mut rng = TrialSeed::from_value(4).stream("faults");
        part.inject_due(
            Moment::Step(0),
            Clock::default(),
            &mut [&mut activation],
            &mut rng,
            &mut log,
        )
        .unwrap();
        assert_eq!(log.events.len(), 1);
        assert_eq!(log.events[0].spec, 1);
    }

    #[test]
    fn the_cap_keeps_counts_exact() {
        let mut table = Buffer::new("qtable", Format::fixed(1, 0, 7), 16).unwrap();
        let schedule = FaultSchedule::new(vec!["flip:count=3".parse().unwrap()])
            .prepare(&[&table])
            .unwrap();
        let mut rng = TrialSeed::from_value(2).stream("faults");
        let mut log = InjectionLog::new(4);
        for _ in 0..3 {
            schedule
                .inject_due(
                    Moment::Start,
                    Clock::default(),
                    &mut [&mut table],
                    &mut rng,
                    &mut log,
                )
                .unwrap();
        }
        assert_eq!(log.applied, 9);
        assert_eq!(log.faults.len(), 6); // two injections fit under the cap of 4
        assert!(log.truncated);
    }

    #[test]
    fn a_fault_that_does_not_fit_names_its_spec() {
        let plan = FaultSchedule::new(vec!["flip:count=1:bits=exponent".parse().unwrap()]);
        let table = Buffer::new("qtable", Format::fixed(1, 0, 7), 4).unwrap();
        let error = plan.prepare(&[&table]).unwrap_err();
        assert!(
            error.to_string().contains("flip:count=1:bits=exponent"),
            "{error}"
        );
    }

    #[test]
    fn a_prepared_schedule_refuses_other_sites() {
        let table = Buffer::new("qtable", Format::fixed(1, 0, 7), 4).unwrap();
        let schedule = FaultSchedule::new(vec!["flip:count=1".parse().unwrap()])
            .prepare(&[&table])
            .unwrap();
        let mut other = Buffer::new("other", Format::fixed(1, 0, 7), 4).unwrap();
        let mut rng = TrialSeed::from_value(3).stream("faults");
        let result = schedule.inject_due(
            Moment::Start,
            Clock::default(),
            &mut [&mut other],
            &mut rng,
            &mut InjectionLog::new(10),
        );
        assert!(result.is_err());
    }
}
