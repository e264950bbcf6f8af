//! Paired seeding and golden-prefix forking: a paired Grid World DQN training campaign runs
//! each repetition's fault-free training once and forks the points whose fault comes at an
//! episode from it; every record equals the trial run whole.

use navfi_lab::{Campaign, Experiment, RunOptions, Silent, Store, TrialRecord, run};

const PAIRED: &str = r#"
[campaign]
name = "paired"
seed = 11
repetitions = 3
seeding = "paired"

[system]
env = "gridworld"
map = "middle"
agent = "dqn"
episodes = 60
epsilon = { start = 1.0, end = 0.05, decay_episodes = 20 }

[evaluation]
stage = "training"
extra_episodes = 15
golden = true
mitigation = ["none", "adaptive-exploration"]

[[sweep]]
model = "flip"
ber = [0.02, 0.2]
episode = [10, 40, 74]
site = "fc*.weights|fc*.bias"

[[sweep]]
model = "flip"
ber = 0.05
episode = 30
site = "replay.*"

[[sweep]]
model = "flip"
count = 1
episode = 30
site = "epsilon"

[[sweep]]
model = "stuck1"
ber = 0.01
site = "fc*.weights|fc*.bias"

[[sweep]]
model = "none"
"#;

fn campaign(text: &str) -> Campaign {
    Campaign::parse(text, "paired.toml", |p| Err(format!("no {p}"))).unwrap()
}

/// The campaign of `text` with its sweeps replaced by `sweep` alone.
fn alone(sweep: &str) -> Campaign {
    let head = &PAIRED[..PAIRED.find("[[sweep]]").unwrap()];
    campaign(&format!("{head}[[sweep]]\n{sweep}\n"))
}

/// A record without its wall time.
fn comparable(mut record: TrialRecord) -> String {
    record.duration_us = 0;
    serde_json::to_string(&record).unwrap()
}

/// Asserts that `experiment`'s trials of `point`, repetitions 0 to 2, are the records of
/// the same point among `records` (those of another campaign's experiment).
fn assert_same_records(
    experiment: &Experiment,
    point: &navfi_lab::Point,
    records: &[(&navfi_lab::Point, u64, TrialRecord)],
) {
    for repetition in 0..3 {
        let trial = experiment.run(point, repetition).unwrap();
        let (_, _, other) = records
            .iter()
            .find(|(p, r, _)| p.key == point.key && *r == repetition)
            .unwrap();
        assert_eq!(
            comparable(trial),
            comparable(other.clone()),
            "{}",
            point.key
        );
    }
}

/// A store's records without wall times, sorted.
fn sorted_records(store: &Store) -> Vec<String> {
    let mut records: Vec<String> = store
        .records()
        .unwrap()
        .into_iter()
        .map(comparable)
        .collect();
    records.sort();
    records
}

#[test]
fn forked_trials_equal_the_trials_run_whole_and_paired_points_share_seeds() {
    let paired = campaign(PAIRED);
    let experiment = Experiment::new(&paired);
    // Repetition by repetition, as `navfi run` orders a paired campaign.
    let mut records = Vec::new();
    for repetition in 0..3 {
        for point in &paired.points {
            records.push((
                point,
                repetition,
                experiment.run(point, repetition).unwrap(),
            ));
        }
    }
    // Forked, a repetition: under each of the two mitigations the six episode-timed weight
    // points, the replay point and the fault-free point (not the stuck-at point, faulty
    // from the start, nor the exploration-rate point: a fault-free run keeps no stored
    // rate to fork from), and the golden twins of all 20 points (the fault-free run's end).
    let (forkable, points) = (2 * (6 + 1 + 1), paired.points.len() as u64);
    assert_eq!(points, 20);
    assert_eq!(experiment.forked_runs(), 3 * (forkable + points));
    // Every record is the trial of a campaign of that point alone (one point: nothing to
    // share, so it runs whole), the same seed.
    let sweeps = [
        "model = \"flip\"\nber = 0.2\nepisode = 40\nsite = \"fc*.weights|fc*.bias\"",
        "model = \"flip\"\nber = 0.02\nepisode = 74\nsite = \"fc*.weights|fc*.bias\"",
        "model = \"flip\"\nber = 0.05\nepisode = 30\nsite = \"replay.*\"",
        "model = \"flip\"\ncount = 1\nepisode = 30\nsite = \"epsilon\"",
        "model = \"none\"",
    ];
    for sweep in sweeps {
        let single = alone(sweep);
        let whole = Experiment::new(&single);
        for point in &single.points {
            assert_same_records(&whole, point, &records);
        }
        assert_eq!(whole.forked_runs(), 0);
    }
    // Without a fault-free point, the golden twins still fork from the run's end: two flip
    // points, three repetitions, each trial and its twin forked, the records the same.
    let two =
        alone("model = \"flip\"\nber = [0.02, 0.2]\nepisode = 40\nsite = \"fc*.weights|fc*.bias\"");
    let pair = Experiment::new(&two);
    for point in two
        .points
        .iter()
        .filter(|p| p.mitigation == navfi_lab::campaign::Mitigation::None)
    {
        assert_same_records(&pair, point, &records);
    }
    assert_eq!(pair.forked_runs(), 2 * 3 * 2);
    // Paired: repetition r of every point has one seed; per point (the default) they differ.
    for repetition in 0..3 {
        let seeds: std::collections::BTreeSet<u64> = records
            .iter()
            .filter(|(_, r, _)| *r == repetition)
            .map(|(_, _, record)| record.seed)
            .collect();
        assert_eq!(seeds.len(), 1);
    }
    let per_point = campaign(&PAIRED.replace("seeding = \"paired\"\n", ""));
    let unpaired = Experiment::new(&per_point);
    let seeds: std::collections::BTreeSet<u64> = per_point
        .points
        .iter()
        .map(|p| unpaired.seed(p, 0).value())
        .collect();
    assert!(seeds.len() > 5, "{seeds:?}");
    // The paired seed is the fault-free point's per-point seed: its trials stay the same.
    let fault_free = per_point.points.iter().find(|p| p.key == "none").unwrap();
    for (point, repetition, record) in &records {
        assert_eq!(
            record.seed,
            unpaired.seed(fault_free, *repetition).value(),
            "{}",
            point.key
        );
    }
}

#[test]
fn a_paired_campaign_runs_to_the_same_records_on_any_thread_count_and_resumed() {
    let text = PAIRED.replace("golden = true\n", "");
    let paired = campaign(&text);
    let dir = tempfile::tempdir().unwrap();
    let mut stores = Vec::new();
    for (name, threads, stop_after) in [("one", 1, None), ("two", 2, Some(17)), ("three", 3, None)]
    {
        let path = dir.path().join(format!("{name}.sqlite"));
        let mut store = Store::open(&path, &paired, false).unwrap();
        let options = RunOptions {
            threads,
            stop_after,
            ..RunOptions::default()
        };
        let summary = run(&paired, &mut store, &options, &mut Silent).unwrap();
        if stop_after.is_none() {
            // Each repetition: six weight flips, the replay flip and the fault-free point
            // under each of the two mitigations (no golden twins here).
            assert_eq!(summary.forked, 3 * 2 * 8, "{name}");
        }
        if stop_after.is_some() {
            let options = RunOptions {
                threads,
                ..RunOptions::default()
            };
            run(&paired, &mut store, &options, &mut Silent).unwrap();
        }
        let records = sorted_records(&store);
        assert_eq!(records.len(), paired.points.len() * 3);
        stores.push(records);
    }
    assert_eq!(stores[0], stores[1]);
    assert_eq!(stores[0], stores[2]);
    // Sharded, a paired campaign's shards hold whole repetitions (every point of one
    // repetition in one shard, so they share its fault-free run), and merge into the same.
    let mut shards = Vec::new();
    for index in 0..2 {
        let path = dir.path().join(format!("shard{index}.sqlite"));
        let mut store = Store::open(&path, &paired, false).unwrap();
        let options = RunOptions {
            shard: Some(navfi_lab::Shard { index, count: 2 }),
            ..RunOptions::default()
        };
        run(&paired, &mut store, &options, &mut Silent).unwrap();
        let repetitions: std::collections::BTreeSet<u64> = store
            .records()
            .unwrap()
            .iter()
            .map(|r| r.repetition)
            .collect();
        assert_eq!(
            store.count().unwrap(),
            repetitions.len() as u64 * paired.points.len() as u64
        );
        shards.push(path);
    }
    let merged = dir.path().join("merged.sqlite");
    let inputs: Vec<&std::path::Path> = shards.iter().map(|p| p.as_path()).collect();
    Store::merge(&merged, &inputs).unwrap();
    let merged = Store::open(&merged, &paired, false).unwrap();
    assert_eq!(sorted_records(&merged), stores[0]);
}

#[test]
fn seeding_takes_paired_or_per_point_and_names_the_key_otherwise() {
    let bad = PAIRED.replace("seeding = \"paired\"", "seeding = \"shared\"");
    let error = Campaign::parse(&bad, "paired.toml", |p| Err(format!("no {p}")))
        .unwrap_err()
        .to_string();
    assert!(error.contains("paired.toml:6:11"), "{error}");
    assert!(error.contains("campaign.seeding"), "{error}");
    assert!(error.contains("per-point, paired"), "{error}");
    let per_point =
        campaign(&PAIRED.replace("\"paired\"\n\n[system]", "\"per-point\"\n\n[system]"));
    let default = campaign(&PAIRED.replace("seeding = \"paired\"\n", ""));
    // The default leaves the stored campaign (and its digest) as before the key.
    assert_eq!(per_point.digest(), default.digest());
    assert_ne!(campaign(PAIRED).digest(), default.digest());
}
