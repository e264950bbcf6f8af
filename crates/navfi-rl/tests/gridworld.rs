//! Grid World and tabular Q-learning across parts: shipped maps, learning, fault semantics.

use navfi_core::{FaultSpec, Persistence, TrialSeed};
use navfi_rl::{
    Cell, DqnSettings, FaultSchedule, GridMap, GridWorld, Outcome, Safeguard, TabularSettings,
    converged_from, evaluate, greedy_rollout, train, train_dqn,
};

/// Every shipped map: name, text, side, hell cells. The fault-semantics tests below run on
/// the 10 x 10 maps (their fault counts and pins were taken there).
const MAPS: [(&str, &str, usize, usize); 6] = [
    ("low", include_str!("../../../maps/low.txt"), 5, 2),
    ("middle", include_str!("../../../maps/middle.txt"), 5, 4),
    ("high", include_str!("../../../maps/high.txt"), 5, 6),
    ("low10", include_str!("../../../maps/low10.txt"), 10, 8),
    (
        "middle10",
        include_str!("../../../maps/middle10.txt"),
        10,
        15,
    ),
    ("high10", include_str!("../../../maps/high10.txt"), 10, 25),
];

fn world(name: &str) -> GridWorld {
    let (_, text, _, _) = MAPS.iter().find(|(n, _, _, _)| *n == name).unwrap();
    GridWorld::new(GridMap::parse(text, name).unwrap())
}

fn plan(specs: &[&str]) -> FaultSchedule {
    FaultSchedule::new(
        specs
            .iter()
            .map(|s| s.parse::<FaultSpec>().unwrap())
            .collect(),
    )
}

#[test]
fn shipped_maps_have_their_sizes_hell_counts_and_a_path() {
    for (name, text, side, hells) in MAPS {
        let map = GridMap::parse(text, &format!("maps/{name}.txt")).unwrap();
        assert_eq!((map.rows(), map.cols()), (side, side), "{name}");
        assert_eq!(map.hell_count(), hells, "{name}");
        assert_eq!(map.source(), 0, "{name}: source in the top-left corner");
        assert_eq!(
            map.goal(),
            side * side - 1,
            "{name}: goal in the opposite corner"
        );
        assert_eq!(map.shortest_path_length(), Some(2 * side - 2), "{name}");
        assert_eq!(navfi_rl::gridworld::shipped_map(name), Some(map), "{name}");
    }
}

/// Fault-free, the defaults (Q(1,0,7), stochastic rounding, alpha 0.3, gamma 0.9, 1000
/// episodes) learn every map. Over 200 seeds (measured) every 10 x 10 map was learned in at
/// least 197, and the greedy path was a shortest one in about 97% (low10, middle10) and 83%
/// (high10) of them; every 5 x 5 map in all 200, always by a shortest path. So six seeds
/// must all succeed and most be shortest. On the 5 x 5 maps the agent meets the paper's
/// premise: steady exploitation by about episode 100 (over 200 seeds: at the latest 100,
/// 124 and 138 on low, middle and high; campaigns/steady-tabular-*.toml).
#[test]
fn the_defaults_learn_every_shipped_map() {
    let settings = TabularSettings {
        track_greedy: true,
        ..TabularSettings::default()
    };
    for (name, _, side, _) in MAPS {
        let world = world(name);
        let shortest = world.map().shortest_path_length().unwrap() as u32;
        let mut shortest_runs = 0;
        for seed in 0..6 {
            let run = train(
                &world,
                &settings,
                &FaultSchedule::default(),
                TrialSeed::from_value(seed),
            )
            .unwrap();
            let rollout = greedy_rollout(&world, &run.table, settings.eval_cap(&world));
            assert!(rollout.success, "{name} seed {seed}: {rollout:?}");
            assert!(rollout.steps >= shortest);
            for [row, col] in &rollout.path {
                assert_ne!(world.map().cell(row * side + col), Cell::Hell);
            }
            shortest_runs += (rollout.steps == shortest) as u32;
            if side == 5 {
                let steady = navfi_rl::SteadyCriterion::default()
                    .steady_from(&run.greedy_success, 0)
                    .unwrap();
                assert!(steady <= 150, "{name} seed {seed}: steady from {steady}");
            }
            // Late in training the agent mostly reaches the goal (5% exploration).
            let late = &run.episode_rewards[900..];
            assert!(
                late.iter().filter(|&&r| r == 1.0).count() > 50,
                "{name} seed {seed}"
            );
        }
        let needed = match name {
            "high10" => 3,
            "low" | "middle" | "high" => 6,
            _ => 5,
        };
        assert!(
            shortest_runs >= needed,
            "{name}: {shortest_runs} of 6 shortest"
        );
    }
}

#[test]
fn a_run_is_a_pure_function_of_its_seed() {
    let world = world("middle10");
    let settings = TabularSettings {
        episodes: 300,
        ..TabularSettings::default()
    };
    let schedule = plan(&["flip:ber=0.01:episode=150"]);
    let a = train(&world, &settings, &schedule, TrialSeed::from_value(5)).unwrap();
    let b = train(&world, &settings, &schedule, TrialSeed::from_value(5)).unwrap();
    assert_eq!(a.table, b.table);
    assert_eq!(a.episode_rewards, b.episode_rewards);
    assert_eq!(a.injections, b.injections);
    let c = train(&world, &settings, &schedule, TrialSeed::from_value(6)).unwrap();
    assert_ne!(a.table, c.table);
}

#[test]
fn stuck_bits_stay_stuck_through_learning() {
    let world = world("middle10");
    let settings = TabularSettings {
        episodes: 400,
        ..TabularSettings::default()
    };
    for spec in ["stuck1:count=40", "stuck0:count=40:bits=sign"] {
        let run = train(&world, &settings, &plan(&[spec]), TrialSeed::from_value(2)).unwrap();
        let faults = &run.injections.faults.faults;
        assert_eq!(faults.len(), 40, "{spec}");
        assert_eq!(run.table.buffer().stuck_bit_count(), 40);
        let words = run.table.buffer().words();
        for fault in faults {
            assert_eq!(fault.persistence, Persistence::Permanent);
            let expected = (fault.model == navfi_core::FaultModel::StuckAt1) as u32;
            assert_eq!(
                words[fault.index as usize] >> fault.bit & 1,
                expected,
                "{spec}: {fault:?}"
            );
        }
        assert_eq!(run.injections.events[0].clock.episode, 0);
    }
}

#[test]
fn a_transient_flip_at_episode_k_lands_then_is_unlearned() {
    let world = world("middle10");
    let k = 500;
    // Flip the sign of 60 words at episode k: stop right after, and the flips are there.
    let schedule = plan(&["flip:count=60:bits=sign:episode=500"]);
    let short = TabularSettings {
        episodes: k + 1,
        ..TabularSettings::default()
    };
    let run = train(&world, &short, &schedule, TrialSeed::from_value(3)).unwrap();
    let event = run.injections.events[0];
    assert_eq!((event.clock.episode, event.count), (k as u64, 60));
    let faults = &run.injections.faults.faults;
    assert!(faults.iter().all(|f| f.before ^ f.after == 0x80));
    let unchanged = faults
        .iter()
        .filter(|f| run.table.buffer().word(f.index as usize) == f.after)
        .count();
    assert!(
        unchanged > 40,
        "only {unchanged} of 60 flips still in place one episode later"
    );
    // Trained on to 1000 episodes, the same seed unlearns them: the greedy policy converges
    // again after the fault.
    let long = TabularSettings {
        track_greedy: true,
        ..TabularSettings::default()
    };
    let run = train(&world, &long, &schedule, TrialSeed::from_value(3)).unwrap();
    assert!(greedy_rollout(&world, &run.table, long.eval_cap(&world)).success);
    let converged = converged_from(&run.greedy_success, k as usize).expect("converges again");
    assert!(converged < 1000);
    assert_eq!(run.greedy_success.len(), 1000);
}

#[test]
fn inference_faults_act_on_a_copy_and_are_logged() {
    let world = world("middle10");
    let settings = TabularSettings::default();
    let trained = train(
        &world,
        &settings,
        &FaultSchedule::default(),
        TrialSeed::from_value(0),
    )
    .unwrap();
    let before = trained.table.clone();
    let clean = evaluate(
        &world,
        &trained.table,
        &settings,
        &FaultSchedule::default(),
        TrialSeed::from_value(1),
        3,
    )
    .unwrap();
    assert_eq!(clean.success_rate(), 1.0);
    assert_eq!(clean.injections.applied, 0);
    // Heavy transient-M faults in memory break most rollouts.
    let memory = evaluate(
        &world,
        &trained.table,
        &settings,
        &plan(&["flip:ber=0.05"]),
        TrialSeed::from_value(1),
        100,
    )
    .unwrap();
    assert!(memory.success_rate() < 0.9, "{}", memory.success_rate());
    assert!(
        memory.injections.applied > 100 * 100,
        "about 160 flips a rollout"
    );
    // Transient-1: a fault in what each step reads, nothing stored.
    let one_read = plan(&["flip:ber=0.02:mode=transient-1:step=every"]);
    let reads = evaluate(
        &world,
        &trained.table,
        &settings,
        &one_read,
        TrialSeed::from_value(1),
        100,
    )
    .unwrap();
    assert!(
        reads
            .injections
            .faults
            .faults
            .iter()
            .all(|f| f.persistence == Persistence::OneRead)
    );
    assert!(reads.injections.events.iter().any(|e| e.clock.step > 0));
    assert!(reads.success_rate() > memory.success_rate());
    assert_eq!(
        trained.table, before,
        "evaluation never touches the trained table"
    );
    for rollout in &memory.rollouts {
        assert_eq!(rollout.success, rollout.outcome == Outcome::Goal);
        assert_eq!(rollout.path.len() as u32, rollout.steps + 1);
    }
}

#[test]
fn one_read_faults_in_training_leave_no_trace_in_memory() {
    // With alpha = 1, gamma = 0 and nearest rounding, a visited entry holds exactly its last
    // reward, whatever the reads saw: every stored value is 0, -1 or the top of the range,
    // and what reads see is the stored table again after every step.
    let world = world("low10");
    let settings = TabularSettings {
        episodes: 50,
        learning_rate: 1.0,
        discount: 0.0,
        rounding: navfi_rl::Rounding::Nearest,
        ..TabularSettings::default()
    };
    let faulty = train(
        &world,
        &settings,
        &plan(&["flip:ber=0.05:mode=transient-1:step=every"]),
        TrialSeed::from_value(4),
    )
    .unwrap();
    assert!(faulty.injections.applied > 1000);
    assert_eq!(
        faulty.table.buffer().read_fault_count(),
        0,
        "reads ended after every step"
    );
    let stored = faulty.table.buffer().words();
    let values: Vec<f32> = faulty.table.buffer().values().to_vec();
    let format = faulty.table.buffer().format();
    for (word, value) in stored.iter().zip(values) {
        assert_eq!(format.decode(*word), value);
        assert!(
            value == 0.0 || value == 127.0 / 128.0 || value == -1.0,
            "{value}"
        );
    }
}

/// Pins one training trial: a change here changes every stored result, so it must be
/// deliberate (the stream layout of a step, the rounding, the schedule order).
#[test]
fn a_training_trial_is_pinned() {
    let world = world("middle10");
    let settings = TabularSettings {
        episodes: 200,
        ..TabularSettings::default()
    };
    let schedule = plan(&["flip:count=5:episode=100"]);
    let run = train(
        &world,
        &settings,
        &schedule,
        TrialSeed::derive(2026, "golden/tabular", 0),
    )
    .unwrap();
    let words: String = run
        .table
        .buffer()
        .words()
        .iter()
        .map(|w| format!("{w:02x}"))
        .collect();
    let digest = navfi_core::seed::fnv1a(&words);
    let faults: Vec<(u32, u8)> = run
        .injections
        .faults
        .faults
        .iter()
        .map(|f| (f.index, f.bit))
        .collect();
    assert_eq!(run.steps, 8964);
    assert_eq!(digest, 980650248900486422);
    assert_eq!(faults, [(59, 1), (159, 4), (245, 2), (256, 1), (392, 2)]);
}

/// The policy the guard tests share: a Q(1,7,8) table trained on middle10, seed 0 (what
/// fig12a trained while it ran on the 10 x 10 map).
fn guarded_policy() -> (GridWorld, TabularSettings, navfi_rl::TrainingRun) {
    let world = world("middle10");
    let settings = TabularSettings {
        format: navfi_core::Format::fixed(1, 7, 8),
        ..TabularSettings::default()
    };
    let trained = train(
        &world,
        &settings,
        &FaultSchedule::default(),
        TrialSeed::from_value(0),
    )
    .unwrap();
    (world, settings, trained)
}

#[test]
fn the_range_guard_changes_nothing_without_faults_and_helps_under_them() {
    use navfi_nn::guard::{GuardMode, RangeGuard};
    let (world, settings, trained) = guarded_policy();
    let none = FaultSchedule::default();
    let plain = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &none,
        TrialSeed::from_value(1),
        3,
        None,
    )
    .unwrap();
    let guarded = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &none,
        TrialSeed::from_value(1),
        3,
        Some(Safeguard::Guard(RangeGuard::new(
            trained.table.profile(),
            GuardMode::Zero,
        ))),
    )
    .unwrap();
    assert_eq!(plain.rollouts, guarded.rollouts);
    assert_eq!(guarded.alarms, 0);
    // Flips in the table's integer bits: the guard reads the blown-up values as zero.
    let flips = plan(&["flip:ber=0.005"]);
    let faulty = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &flips,
        TrialSeed::from_value(2),
        300,
        None,
    )
    .unwrap();
    let rescued = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &flips,
        TrialSeed::from_value(2),
        300,
        Some(Safeguard::Guard(RangeGuard::new(
            trained.table.profile(),
            GuardMode::Zero,
        ))),
    )
    .unwrap();
    assert!(rescued.alarms > 0);
    assert_eq!(
        faulty.injections.applied, rescued.injections.applied,
        "the same faults"
    );
    assert!(
        rescued.success_rate() > faulty.success_rate() + 0.05,
        "{} vs {}",
        rescued.success_rate(),
        faulty.success_rate()
    );
}

#[test]
fn the_guard_profile_is_a_fault_site_only_when_a_pattern_names_it() {
    use navfi_nn::guard::{GuardMode, RangeGuard};
    let (world, settings, trained) = guarded_policy();
    let applied = |faults: &[&str], guarded: bool| {
        let guard = guarded
            .then(|| Safeguard::Guard(RangeGuard::new(trained.table.profile(), GuardMode::Zero)));
        navfi_rl::evaluate_guarded(
            &world,
            &trained.table,
            &settings,
            &plan(faults),
            TrialSeed::from_value(3),
            4,
            guard,
        )
        .unwrap()
        .injections
        .applied
    };
    // `*` reaches the table alone, guarded or not: 3 faults a rollout.
    assert_eq!(applied(&["flip:count=3:site=*"], false), 12);
    assert_eq!(applied(&["flip:count=3:site=*"], true), 12);
    // The profile is memory only where there is a guard.
    assert_eq!(applied(&["flip:count=1:site=guard.*"], false), 0);
    assert_eq!(applied(&["flip:count=1:site=guard.*"], true), 4);
    assert_eq!(
        applied(
            &["flip:count=3:site=*", "stuck1:count=2:site=guard.qtable"],
            true
        ),
        20
    );
    // A mixed pattern strikes the table through `*` and the profile through its `guard.`
    // alternatives alone: `*` does not reach the profile there either.
    assert_eq!(applied(&["flip:count=1:site=guard.qtable|*"], true), 8);
    assert_eq!(applied(&["flip:count=1:site=guard.nothing|*"], false), 4);
    // Its fault-free bounds come back each rollout: sign bits stuck at 1 in both bounds
    // (all of them, here) make the guard zero most of the table, every rollout alike.
    let broken = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &plan(&["stuck1:count=2:site=guard.qtable:bits=sign"]),
        TrialSeed::from_value(3),
        4,
        Some(Safeguard::Guard(RangeGuard::new(
            trained.table.profile(),
            GuardMode::Zero,
        ))),
    )
    .unwrap();
    assert_eq!(broken.injections.applied, 8);
    assert!(broken.alarms > 0);
    assert_eq!(broken.alarms % 4, 0, "{}", broken.alarms);
    // A pattern naming no bound of the profile is refused (`*` beside it does not count).
    let error = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &plan(&["flip:count=1:site=guard.nothing|*"]),
        TrialSeed::from_value(3),
        1,
        Some(Safeguard::Guard(RangeGuard::new(
            trained.table.profile(),
            GuardMode::Zero,
        ))),
    )
    .unwrap_err();
    assert!(error.to_string().contains("guard.nothing"), "{error}");
    let error = navfi_rl::evaluate_guarded(
        &world,
        &trained.table,
        &settings,
        &plan(&["flip:count=1:site=guard.fc1.*"]),
        TrialSeed::from_value(3),
        1,
        Some(Safeguard::Guard(RangeGuard::new(
            trained.table.profile(),
            GuardMode::Zero,
        ))),
    )
    .unwrap_err();
    assert!(error.to_string().contains("guard.qtable"), "{error}");
}

/// Adaptive exploration as the shipped tabular campaigns set it (T = 100, the permanent
/// test from 124), with the permanent test reading `permanent_reward`.
fn adaptive(permanent_reward: navfi_rl::PermanentReward) -> TabularSettings {
    TabularSettings {
        adaptive: Some(navfi_rl::AdaptiveSettings {
            permanent_steady_episodes: Some(124),
            permanent_reward,
            ..navfi_rl::AdaptiveSettings::default()
        }),
        ..TabularSettings::default()
    }
}

#[test]
fn the_permanent_test_reads_the_greedy_policy_when_asked() {
    use navfi_rl::{DetectedFault, PermanentReward};
    let world = world("middle");
    let none = FaultSchedule::new(Vec::new());
    let permanent = |run: &navfi_rl::TrainingRun| -> Vec<u64> {
        run.exploration_events
            .iter()
            .filter(|e| e.fault == DetectedFault::Permanent)
            .map(|e| e.episode)
            .collect()
    };
    // Seed 1, fault-free: a converged agent whose training episodes ended in hell 13 times
    // in 50 by exploration alone is taken for a permanent fault on the training reward...
    let seed = TrialSeed::from_value(1);
    let training = train(&world, &adaptive(PermanentReward::Training), &none, seed).unwrap();
    assert_eq!(permanent(&training), [646]);
    // ...and not on the greedy one, computed even where the run does not track it: no
    // detection, so the run is the plain schedule's, bit for bit.
    let greedy = train(&world, &adaptive(PermanentReward::Greedy), &none, seed).unwrap();
    assert!(
        greedy.exploration_events.is_empty(),
        "{:?}",
        greedy.exploration_events
    );
    assert!(greedy.greedy_success.is_empty());
    let plain = train(&world, &TabularSettings::default(), &none, seed).unwrap();
    assert_eq!(greedy.episode_rewards, plain.episode_rewards);
    assert_eq!(greedy.table.buffer().words(), plain.table.buffer().words());
    // A stuck-at-1 fault that keeps the greedy policy from the goal is detected on the
    // greedy reward as on the training one, as soon as the steady window is full.
    let stuck = plan(&["stuck1:ber=0.005"]);
    let seed = TrialSeed::from_value(2);
    for reading in [PermanentReward::Training, PermanentReward::Greedy] {
        let run = train(&world, &adaptive(reading), &stuck, seed).unwrap();
        assert_eq!(permanent(&run)[0], 124 + 50 - 1, "{reading:?}");
    }
}

/// The high layout chosen in session 18 (campaigns/README.md): the first four trials of
/// `campaigns/steady-tabular-high.toml` and `steady-dqn-high.toml` (their seeds as the stores
/// record them; the campaigns share them) reach steady exploitation where they measured.
#[test]
fn the_high_layout_gives_the_steady_campaigns_first_trials() {
    let world = world("high");
    let tabular = TabularSettings {
        track_greedy: true,
        ..TabularSettings::default()
    };
    let dqn = DqnSettings {
        track_greedy: true,
        ..DqnSettings::default()
    };
    let steady = |greedy: &[bool]| navfi_rl::SteadyCriterion::default().steady_from(greedy, 0);
    // Seed, then (episodes to steady, environment steps) of the tabular and the DQN agent.
    for (seed, table, network) in [
        (4176701253706728826u64, (108, 9701), (105, 15795)),
        (8496544083175147774, (100, 9085), (75, 15382)),
        (698958976581342223, (111, 9387), (103, 16276)),
        (1098653778726846645, (105, 9352), (79, 14931)),
    ] {
        let (none, seed_of) = (FaultSchedule::default(), TrialSeed::from_value(seed));
        let run = train(&world, &tabular, &none, seed_of).unwrap();
        let measured = (steady(&run.greedy_success), run.steps);
        assert_eq!(measured, (Some(table.0), table.1), "tabular, seed {seed}");
        let run = train_dqn(&world, &dqn, &none, seed_of).unwrap();
        let measured = (steady(&run.greedy_success), run.steps);
        assert_eq!(measured, (Some(network.0), network.1), "DQN, seed {seed}");
    }
}
