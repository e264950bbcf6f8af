//! The runner: trials in parallel (a rayon pool's threads taking them from a queue), one
//! writer (this thread) claiming them in the store before they start and batching their
//! records into it. Finished trials are skipped, so running again resumes; claimed ones are
//! another live run's, so runs sharing a store compute each trial once; since a trial is a
//! pure function of (point, repetition), the final table does not depend on threads, order,
//! runs or interruptions.

use crate::campaign::{Campaign, Point, Repetitions, Seeding};
use crate::error::{Error, Result};
use crate::experiment::Experiment;
use crate::record::TrialRecord;
use crate::stats::wilson;
use crate::store::{ClaimState, Store};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads.
    pub threads: usize,
    /// Stop after writing this many trials (to test resumption; `None`: run to the end).
    pub stop_after: Option<u64>,
    /// Longest time a finished trial waits before its batch is committed.
    pub commit_interval: Duration,
    /// Run only this shard of the trials (for job arrays: one store per shard, merged).
    pub shard: Option<Shard>,
    /// How often the run asks again for the trials another live run on the same store has
    /// claimed (stored by then: skipped; that run gone: taken over).
    pub share_check: Duration,
}

/// Shard `index` of `count`: the trials whose key hashes to `index` modulo `count` (a
/// trial's key: its point's and its repetition; a paired campaign's, its repetition alone,
/// so that each repetition's points run in one shard and share its fault-free run: see
/// [`Shard::trial_key`]). Shards partition a campaign's trials whatever runs where, and
/// each shard's store merges with the others' (`Store::merge`) into exactly the store of a
/// single run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, from 0.
    pub index: u64,
    /// How many.
    pub count: u64,
}

impl Shard {
    /// Parses `K/N` (0 <= K < N).
    pub fn parse(text: &str) -> Option<Self> {
        let (index, count) = text.split_once('/')?;
        let (index, count) = (index.trim().parse().ok()?, count.trim().parse().ok()?);
        (count > 0 && index < count).then_some(Self { index, count })
    }

    /// Whether repetition `repetition` of the point keyed `key` is in this shard.
    pub fn contains(&self, key: &str, repetition: u64) -> bool {
        Self::of(key, repetition, self.count) == self.index
    }

    /// The index of the shard, of `count` (at least 1), that holds repetition `repetition`
    /// of the point keyed `key`.
    pub fn of(key: &str, repetition: u64, count: u64) -> u64 {
        navfi_core::seed::mix(navfi_core::seed::fnv1a(key) ^ repetition) % count
    }

    /// The key `point`'s trials are sharded by in a campaign seeded `seeding`: the point's
    /// own key per point, one key for every point when paired.
    pub fn trial_key(seeding: Seeding, point: &Point) -> &str {
        match seeding {
            Seeding::PerPoint => &point.key,
            Seeding::Paired => PAIRED_SHARD_KEY,
        }
    }
}

/// The shard key of every point of a paired campaign.
const PAIRED_SHARD_KEY: &str = "paired";

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            stop_after: None,
            commit_interval: Duration::from_millis(200),
            shard: None,
            share_check: Duration::from_secs(2),
        }
    }
}

/// Where a run reports how far it is.
pub trait Progress {
    /// A round of `total` trials starts, `done` of them already in the store.
    fn start(&mut self, total: u64, done: u64);
    /// `count` more trials are stored.
    fn advance(&mut self, count: u64);
    /// The run is over.
    fn finish(&mut self);
}

/// Progress that reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn start(&mut self, _: u64, _: u64) {}
    fn advance(&mut self, _: u64) {}
    fn finish(&mut self) {}
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Trials found in the store and skipped.
    pub skipped: u64,
    /// Trials run and stored now.
    pub ran: u64,
    /// Whether it stopped early (`stop_after`).
    pub stopped: bool,
    /// Wall time.
    pub seconds: f64,
    /// Runs that went on from their repetition's fault-free run instead of running whole
    /// (a paired Grid World DQN training campaign's; a golden twin counts as one).
    pub forked: u64,
}

/// How fast a run goes and when it will end, for progress lines: `12.5 trials/s, 3m 20s
/// left`, or `25.8 s/trial, 15m 28s left` when a trial takes more than a second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    /// Trials run so far in this run (not those the store already had).
    pub ran: u64,
    /// Seconds this run has taken so far.
    pub seconds: f64,
    /// Trials still to run.
    pub remaining: u64,
}

impl std::fmt::Display for Pace {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.ran == 0 || self.seconds <= 0.0 {
            return out.write_str("timing the first trials");
        }
        let per_second = self.ran as f64 / self.seconds;
        if per_second >= 1.0 {
            write!(out, "{per_second:.1} trials/s")?;
        } else {
            write!(out, "{:.1} s/trial", 1.0 / per_second)?;
        }
        let left = (self.remaining as f64 / per_second).round() as u64;
        match left {
            0 => out.write_str(", done"),
            s if s < 60 => write!(out, ", {s} s left"),
            s if s < 3600 => write!(out, ", {}m {:02}s left", s / 60, s % 60),
            s => write!(out, ", {}h {:02}m left", s / 3600, s % 3600 / 60),
        }
    }
}

/// The most worker threads a run or benchmark takes: far past any machine's cores, and
/// below what makes thread creation itself the work.
pub const MAX_THREADS: usize = 1024;

/// Checks a thread count: 0 or more than [`MAX_THREADS`] is [`Error::Usage`].
pub fn check_threads(threads: usize) -> Result<()> {
    if threads == 0 || threads > MAX_THREADS {
        return Err(Error::Usage(format!(
            "--threads {threads}: give 1 to {MAX_THREADS} (the limit is navfi_lab::runner::MAX_THREADS)"
        )));
    }
    Ok(())
}

/// A pool of `threads` workers (checked by [`check_threads`]).
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    check_threads(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Usage(format!("--threads {threads}: {e}")))
}

/// Runs every trial of `campaign` not yet in `store`. A Gymnasium campaign needs
/// [`run_stepped`]: here its first trial is [`Error::NeedsPython`].
pub fn run(
    campaign: &Campaign,
    store: &mut Store,
    options: &RunOptions,
    progress: &mut dyn Progress,
) -> Result<RunSummary> {
    run_stepped(campaign, store, options, progress, None)
}

/// [`run`], a Gymnasium campaign's episodes stepped by `stepper` (the Python driver: one
/// process a worker, each a run of its own sharing the store's claims).
pub fn run_stepped(
    campaign: &Campaign,
    store: &mut Store,
    options: &RunOptions,
    progress: &mut dyn Progress,
    stepper: Option<std::sync::Arc<dyn crate::experiment::EpisodeStepper>>,
) -> Result<RunSummary> {
    let start = Instant::now();
    if options.shard.is_some() && matches!(campaign.repetitions, Repetitions::TargetMargin { .. }) {
        return Err(Error::Usage(
            "a target-margin campaign decides its repetitions from all its results, so it cannot be sharded; give it fixed repetitions".into(),
        ));
    }
    campaign.check_size()?;
    let pool = thread_pool(options.threads)?;
    // Registered before the long setup, so another run sees this one from the start.
    store.begin_run()?;
    let experiment = Experiment::with_stepper(campaign, stepper);
    let result = run_registered(&experiment, campaign, store, options, progress, &pool);
    store.end_run();
    let mut summary = result?;
    summary.seconds = start.elapsed().as_secs_f64();
    summary.forked = experiment.forked_runs();
    Ok(summary)
}

/// [`run`] once this run is registered in the store.
fn run_registered(
    experiment: &Experiment,
    campaign: &Campaign,
    store: &mut Store,
    options: &RunOptions,
    progress: &mut dyn Progress,
    pool: &rayon::ThreadPool,
) -> Result<RunSummary> {
    let mut summary = RunSummary::default();
    // Fixed repetitions: one round. Target margin: rounds that double the repetitions of the
    // points whose interval is still too wide.
    let mut wanted: HashMap<&str, u64> = campaign
        .points
        .iter()
        .map(|p| {
            (
                p.key.as_str(),
                match campaign.repetitions {
                    Repetitions::Fixed(n) => n,
                    Repetitions::TargetMargin { min, .. } => min,
                },
            )
        })
        .collect();
    loop {
        let finished = store.finished()?;
        let mut pending: Vec<(&Point, u64)> = Vec::new();
        let mut done = 0;
        for point in &campaign.points {
            let have = finished.get(&point.key);
            for repetition in 0..wanted[point.key.as_str()] {
                let key = Shard::trial_key(campaign.seeding, point);
                if options.shard.is_some_and(|s| !s.contains(key, repetition)) {
                    continue;
                }
                if have.is_some_and(|h| h.contains(&repetition)) {
                    done += 1;
                } else {
                    pending.push((point, repetition));
                }
            }
        }
        if campaign.seeding == Seeding::Paired {
            paired_order(&mut pending, pool.current_num_threads());
        }
        if summary.ran == 0 {
            summary.skipped = done;
        }
        if !pending.is_empty() && !store.is_writable() {
            return Err(Error::StoreReadOnly {
                store: store.path().to_string(),
                pending: pending.len() as u64,
            });
        }
        progress.start(done + pending.len() as u64, done);
        let budget = options
            .stop_after
            .map(|limit| limit.saturating_sub(summary.ran));
        let (ran, stopped) =
            run_round(experiment, &pending, store, pool, options, budget, progress)?;
        summary.ran += ran;
        if stopped {
            summary.stopped = true;
            break;
        }
        let Repetitions::TargetMargin {
            margin,
            confidence,
            max,
            ..
        } = campaign.repetitions
        else {
            break;
        };
        let successes = success_counts(store)?;
        let mut more = false;
        for point in &campaign.points {
            let n = wanted[point.key.as_str()];
            let (k, total) = successes.get(&point.key).copied().unwrap_or((0, 0));
            if n < max && wilson(k, total, confidence).half_width() > margin {
                wanted.insert(point.key.as_str(), (n * 2).min(max));
                more = true;
            }
        }
        if !more {
            break;
        }
    }
    progress.finish();
    Ok(summary)
}

/// Orders a paired campaign's `pending` trials (point by point, as listed) so that one
/// repetition's points run together and share its fault-free prefix (forking), kept while
/// that repetition runs: blocks of `threads` repetitions, each point's repetitions of a
/// block side by side, so each worker starts on a repetition of its own and makes its
/// prefix while the others make theirs, instead of waiting for one. The order changes no
/// record.
fn paired_order(pending: &mut [(&Point, u64)], threads: usize) {
    let block = threads.max(1) as u64;
    // The listed order is the points' (each point's repetitions together, ascending), so
    // the position breaks ties by point and then by repetition.
    let mut keyed: Vec<(u64, usize)> = pending
        .iter()
        .enumerate()
        .map(|(position, &(_, repetition))| (repetition / block, position))
        .collect();
    keyed.sort_unstable();
    let listed = pending.to_vec();
    for (slot, (_, position)) in pending.iter_mut().zip(keyed) {
        *slot = listed[position];
    }
}

/// Successes and trials per point, from the store.
fn success_counts(store: &Store) -> Result<HashMap<String, (u64, u64)>> {
    let mut counts: HashMap<String, (u64, u64)> = HashMap::new();
    for record in store.records()? {
        let entry = counts.entry(record.point).or_default();
        entry.0 += record.metrics.success as u64;
        entry.1 += 1;
    }
    Ok(counts)
}

/// Where in `len` pending trials this run starts: apart from where another run started
/// (trials are pure functions of their keys, so the order changes no result).
fn start_offset(len: usize) -> usize {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos() as usize);
    (nanos ^ (std::process::id() as usize).wrapping_mul(7919)) % len.max(1)
}

/// The trials a round's workers take, in the order the writer claimed them: one producer
/// (the writer) publishes indices into preallocated slots, the workers take them by one
/// atomic step each (no lock, no allocation on the way).
struct WorkQueue {
    /// Indices into the round's pending trials (at most `MAX_TRIALS`, so 32 bits hold one).
    slots: Vec<AtomicU32>,
    published: AtomicUsize,
    taken: AtomicUsize,
    /// Nothing more will be published.
    closed: AtomicBool,
    /// Stop taking (the writer stopped early).
    aborted: AtomicBool,
}

impl WorkQueue {
    fn new(capacity: usize) -> Self {
        Self {
            slots: (0..capacity).map(|_| AtomicU32::new(0)).collect(),
            published: AtomicUsize::new(0),
            taken: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
            aborted: AtomicBool::new(false),
        }
    }

    /// Publishes `index` (the writer only; each pending index at most once).
    fn publish(&self, index: usize) {
        let at = self.published.load(Ordering::Relaxed);
        self.slots[at].store(index as u32, Ordering::Relaxed);
        self.published.store(at + 1, Ordering::Release);
    }

    /// Published trials no worker has taken yet.
    fn waiting(&self) -> usize {
        self.published.load(Ordering::Acquire) - self.taken.load(Ordering::Acquire)
    }

    /// The next trial to run, waiting for the writer to publish one; `None` once the queue
    /// is closed and empty, or aborted.
    fn next(&self) -> Option<usize> {
        loop {
            if self.aborted.load(Ordering::Acquire) {
                return None;
            }
            let taken = self.taken.load(Ordering::Acquire);
            let closed = self.closed.load(Ordering::Acquire);
            if taken < self.published.load(Ordering::Acquire) {
                if self
                    .taken
                    .compare_exchange_weak(taken, taken + 1, Ordering::AcqRel, Ordering::Acquire)
                    .is_ok()
                {
                    return Some(self.slots[taken].load(Ordering::Relaxed) as usize);
                }
                continue;
            }
            if closed {
                return None;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// The writer's side of a round's claims: which pending trials it has yet to claim, which
/// another live run holds, and how far ahead of the workers to claim.
struct Claimer<'p, 'c> {
    pending: &'p [(&'c Point, u64)],
    /// The pending trials' indices in the order this run claims them.
    order: Vec<u32>,
    /// Position in `order` of the next trial to claim.
    next: usize,
    /// Trials another live run held when asked, to ask again.
    held: Vec<usize>,
    last_held_check: Instant,
}

impl Claimer<'_, '_> {
    /// Claims up to `want` more trials and publishes those this run got; returns how many
    /// trials turned out stored by another run. Trials held by another run are asked again
    /// (every `share_check`) once the rest are claimed.
    fn claim(
        &mut self,
        store: &mut Store,
        queue: &WorkQueue,
        want: usize,
        share_check: Duration,
    ) -> Result<u64> {
        let mut others_stored = 0;
        let mut chosen: Vec<usize> = Vec::new();
        if self.next < self.order.len() {
            let end = (self.next + want.max(1)).min(self.order.len());
            chosen.extend(self.order[self.next..end].iter().map(|&i| i as usize));
            self.next = end;
        } else if !self.held.is_empty() && self.last_held_check.elapsed() >= share_check {
            chosen = std::mem::take(&mut self.held);
            self.last_held_check = Instant::now();
        }
        if chosen.is_empty() {
            return Ok(0);
        }
        let keys: Vec<(&str, u64)> = chosen
            .iter()
            .map(|&i| (self.pending[i].0.key.as_str(), self.pending[i].1))
            .collect();
        for (&index, state) in chosen.iter().zip(store.claim(&keys)?) {
            match state {
                ClaimState::Claimed => queue.publish(index),
                ClaimState::Stored => others_stored += 1,
                ClaimState::Held => self.held.push(index),
            }
        }
        Ok(others_stored)
    }

    /// Whether every trial is claimed or found stored.
    fn done(&self) -> bool {
        self.next >= self.order.len() && self.held.is_empty()
    }
}

/// Why the workers stopped early.
enum Stop {
    /// The writer hung up (it has written its budget).
    Hung,
    /// A trial failed.
    Failed(Error),
}

/// Runs `pending` on the pool, writing from this thread; `(trials written, stopped early)`.
///
/// Another run on the same store shares the work: this run claims each trial in the store
/// before a worker starts it (a little ahead of the workers, about half a second of trials),
/// skips what another live run has claimed or stored, and waits for that run's claims to be
/// stored or to go stale (then takes them over), so two runs together compute each trial
/// once and each ends with the store complete.
fn run_round(
    experiment: &Experiment,
    pending: &[(&Point, u64)],
    store: &mut Store,
    pool: &rayon::ThreadPool,
    options: &RunOptions,
    budget: Option<u64>,
    progress: &mut dyn Progress,
) -> Result<(u64, bool)> {
    if pending.is_empty() || budget == Some(0) {
        return Ok((0, budget == Some(0) && !pending.is_empty()));
    }
    // Each run starts at its own place in the list, so two runs claim apart.
    let offset = start_offset(pending.len());
    let mut claimer = Claimer {
        pending,
        order: (0..pending.len())
            .map(|k| ((k + offset) % pending.len()) as u32)
            .collect(),
        next: 0,
        held: Vec::new(),
        last_held_check: Instant::now(),
    };
    let queue = WorkQueue::new(pending.len());
    let threads = pool.current_num_threads();
    let started = Instant::now();
    let poll = options.commit_interval.min(Duration::from_millis(10));
    let (sender, receiver) = mpsc::sync_channel::<TrialRecord>(4096);
    std::thread::scope(|scope| {
        let queue = &queue;
        let workers = scope.spawn(move || {
            let outcomes = pool.broadcast(|_| {
                let sender = sender.clone();
                while let Some(index) = queue.next() {
                    let (point, repetition) = pending[index];
                    let record = experiment.run(point, repetition).map_err(|e| {
                        // The other workers stop too: the run ends with this error.
                        queue.aborted.store(true, Ordering::Release);
                        Stop::Failed(e)
                    })?;
                    sender.send(record).map_err(|_| Stop::Hung)?;
                }
                Ok(())
            });
            drop(sender);
            outcomes
                .into_iter()
                .collect::<std::result::Result<(), Stop>>()
        });
        let mut received = 0u64;
        let mut written = 0u64;
        let mut batch: Vec<TrialRecord> = Vec::with_capacity(1024);
        let mut last_commit = Instant::now();
        let mut stopped = false;
        let mut write_error = None;
        loop {
            // Claimed ahead: at least two trials a worker, or half a second of trials.
            if !claimer.done() {
                let pace = received as f64 / started.elapsed().as_secs_f64().max(1e-3);
                let ahead = (2 * threads).max((pace * 0.5) as usize).min(4096);
                let waiting = queue.waiting();
                if waiting * 2 <= ahead {
                    match claimer.claim(store, queue, ahead - waiting, options.share_check) {
                        Ok(others) => progress.advance(others),
                        Err(e) => {
                            write_error = Some(e);
                            break;
                        }
                    }
                }
                if claimer.done() {
                    queue.closed.store(true, Ordering::Release);
                }
            }
            let message = receiver.recv_timeout(poll);
            let closed = matches!(message, Err(mpsc::RecvTimeoutError::Disconnected));
            if let Ok(record) = message {
                received += 1;
                batch.push(record);
                if budget.is_some_and(|b| written + batch.len() as u64 >= b) {
                    stopped = true;
                }
            }
            if !batch.is_empty()
                && (stopped
                    || closed
                    || batch.len() >= 1024
                    || last_commit.elapsed() >= options.commit_interval)
            {
                if let Err(e) = store.insert(&batch) {
                    write_error = Some(e);
                    break;
                }
                written += batch.len() as u64;
                progress.advance(batch.len() as u64);
                batch.clear();
                last_commit = Instant::now();
            }
            if stopped || closed {
                break;
            }
        }
        queue.aborted.store(true, Ordering::Release);
        drop(receiver);
        let outcome = workers.join().expect("workers do not panic");
        if let Some(e) = write_error {
            return Err(e);
        }
        match outcome {
            Ok(()) => Ok((written, stopped)),
            Err(Stop::Hung) => Ok((written, true)),
            Err(Stop::Failed(e)) => Err(e),
        }
    })
}

#[cfg(test)]
mod pace_tests {
    use super::*;

    #[test]
    fn the_pace_says_the_larger_unit_and_the_time_left() {
        let pace = |ran, seconds, remaining| {
            Pace {
                ran,
                seconds,
                remaining,
            }
            .to_string()
        };
        assert_eq!(pace(0, 0.0, 10), "timing the first trials");
        assert_eq!(pace(100, 8.0, 250), "12.5 trials/s, 20 s left");
        assert_eq!(pace(4, 103.2, 36), "25.8 s/trial, 15m 29s left");
        assert_eq!(pace(1, 1.0, 7200), "1.0 trials/s, 2h 00m left");
        assert_eq!(pace(5, 1.0, 0), "5.0 trials/s, done");
    }
}

#[cfg(test)]
mod order_tests {
    use super::*;

    #[test]
    fn a_paired_campaigns_trials_run_in_blocks_of_a_repetition_a_thread() {
        let text = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 5\nseeding = \"paired\"\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 20\n[[sweep]]\nmodel = \"flip\"\nber = [0.01, 0.02]\n";
        let campaign = Campaign::parse(text, "t.toml", |p| Err(format!("no {p}"))).unwrap();
        let (a, b) = (&campaign.points[0], &campaign.points[1]);
        let mut pending: Vec<(&Point, u64)> = [a, b]
            .into_iter()
            .flat_map(|p| (0..5).map(move |r| (p, r)))
            .collect();
        paired_order(&mut pending, 2);
        let order: Vec<(&str, u64)> = pending.iter().map(|(p, r)| (p.key.as_str(), *r)).collect();
        let (a, b) = (a.key.as_str(), b.key.as_str());
        assert_eq!(
            order,
            [
                (a, 0),
                (a, 1),
                (b, 0),
                (b, 1),
                (a, 2),
                (a, 3),
                (b, 2),
                (b, 3),
                (a, 4),
                (b, 4)
            ]
        );
    }
}
