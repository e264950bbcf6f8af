//! [`TrainingFaults`]: the one training-fault sequence of the tabular, DQN and drone
//! trainers.
//!
//! A trainer asks it at four moments: [`start`](TrainingFaults::start) (static faults, before
//! the first episode), [`episode_start`](TrainingFaults::episode_start) (`episode=K`
//! faults), [`before_step`](TrainingFaults::before_step) (`step=K` and `step=every` faults)
//! and [`after_step`](TrainingFaults::after_step). A one-read (transient-1) fault lasts one
//! step: the reads of the step it was armed for (acting, and a learning step if the step
//! has one) see it, and it ends when that step ends, so neither the next step nor an
//! evaluation between episodes sees it. Faults come from the trial seed's `"faults"`
//! stream, apart from the agent's random numbers.

use super::{Clock, FAULT_LIST_CAP, FaultSchedule, InjectionLog, PreparedSchedule};
use crate::error::Result;
use navfi_core::{Buffer, Moment, TrialRng, TrialSeed};

/// A training run's faults: the prepared plan, its random stream and the log of what it
/// injected.
#[derive(Debug, Clone)]
pub struct TrainingFaults {
    schedule: PreparedSchedule,
    rng: TrialRng,
    log: InjectionLog,
}

impl TrainingFaults {
    /// The faults of `schedule` for a policy with `sites`, drawn from `seed`'s `"faults"`
    /// stream. Errors: a fault whose site pattern matches none of the sites, or that does
    /// not fit them.
    pub fn new(schedule: &FaultSchedule, sites: &[&Buffer], seed: TrialSeed) -> Result<Self> {
        Ok(Self {
            schedule: schedule.prepare(sites)?,
            rng: seed.stream("faults"),
            log: InjectionLog::new(FAULT_LIST_CAP),
        })
    }

    /// Static faults, before the first episode.
    pub fn start(&mut self, sites: &mut [&mut Buffer]) -> Result<()> {
        self.inject(Moment::Start, Clock::default(), sites)
    }

    /// Faults timed to the start of `clock.episode`.
    pub fn episode_start(&mut self, clock: Clock, sites: &mut [&mut Buffer]) -> Result<()> {
        self.inject(Moment::EpisodeStart(clock.episode), clock, sites)
    }

    /// Faults timed to step `clock.step` (of the run), before it reads anything. `sites`
    /// gathers the sites (an array or a list) only when the plan has step faults, so a run
    /// without them gathers nothing a step.
    pub fn before_step<'a, S: AsMut<[&'a mut Buffer]>>(
        &mut self,
        clock: Clock,
        sites: impl FnOnce() -> S,
    ) -> Result<()> {
        if !self.schedule.has_step_faults() {
            return Ok(());
        }
        self.inject(Moment::Step(clock.step), clock, sites().as_mut())
    }

    /// Ends the step: one-read faults end (`sites` is gathered only when the plan has them).
    pub fn after_step<'a, S: AsMut<[&'a mut Buffer]>>(&mut self, sites: impl FnOnce() -> S) {
        if self.schedule.has_one_read_faults() {
            self.schedule.end_step(sites().as_mut());
        }
    }

    /// What was injected.
    pub fn log(&self) -> &InjectionLog {
        &self.log
    }

    /// The log of what was injected, ending the run.
    pub fn finish(self) -> InjectionLog {
        self.log
    }

    fn inject(&mut self, moment: Moment, clock: Clock, sites: &mut [&mut Buffer]) -> Result<()> {
        self.schedule
            .inject_due(moment, clock, sites, &mut self.rng, &mut self.log)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::Format;

    #[test]
    fn each_moment_injects_its_faults_and_a_one_read_fault_ends_with_its_step() {
        let plan = FaultSchedule::new(vec![
            "stuck1:count=1".parse().unwrap(),
            "flip:count=2:episode=1".parse().unwrap(),
            "flip:count=3:mode=transient-1:step=4".parse().unwrap(),
        ]);
        let format = Format::fixed(1, 0, 7);
        let mut buffer = Buffer::new("qtable", format, 64).unwrap();
        let mut faults = TrainingFaults::new(&plan, &[&buffer], TrialSeed::from_value(9)).unwrap();
        faults.start(&mut [&mut buffer]).unwrap();
        assert_eq!(faults.log().applied, 1);
        let clock = |episode, step| Clock { episode, step };
        faults
            .episode_start(clock(0, 0), &mut [&mut buffer])
            .unwrap();
        assert_eq!(faults.log().applied, 1);
        faults
            .episode_start(clock(1, 0), &mut [&mut buffer])
            .unwrap();
        assert_eq!(faults.log().applied, 3);
        let words: Vec<u32> = buffer.words().to_vec();
        let view: Vec<f32> = buffer.values().to_vec();
        faults.before_step(clock(1, 4), || [&mut buffer]).unwrap();
        assert_eq!(faults.log().applied, 6);
        // Armed for step 4: its reads see the flips, the stored words do not change.
        assert_eq!(buffer.words(), &words[..]);
        let flipped: u32 = buffer
            .values()
            .iter()
            .zip(&words)
            .map(|(&value, &word)| (format.encode(value) ^ word).count_ones())
            .sum();
        assert_eq!(flipped, 3);
        faults.after_step(|| [&mut buffer]);
        assert_eq!(buffer.values(), &view[..]);
        // Later steps draw nothing new.
        faults
            .before_step(clock(1, 5), || vec![&mut buffer])
            .unwrap();
        assert_eq!(faults.finish().applied, 6);
    }
}
