//! DQN on Grid World across parts: learning the shipped maps, and inference faults in its
//! parameters and inference buffers, with and without the range guard.

use navfi_core::{Moment, TrialSeed};
use navfi_nn::guard::{GuardMode, RangeGuard};
use navfi_rl::gridworld::shipped_map;
use navfi_rl::{
    Clock, DqnPolicy, DqnRun, DqnSettings, FaultSchedule, GridWorld, InjectionLog, Rollout,
    Safeguard, evaluate_dqn, greedy_rollout_dqn, train_dqn,
};
use std::sync::OnceLock;

fn world(name: &str) -> GridWorld {
    GridWorld::new(shipped_map(name).unwrap())
}

/// `settings` trained fault-free on `world` with seed 1, and the greedy rollout of the
/// result.
fn trained(world: &GridWorld, settings: &DqnSettings) -> (DqnRun, Rollout) {
    let mut run = train_dqn(
        world,
        settings,
        &FaultSchedule::default(),
        TrialSeed::from_value(1),
    )
    .unwrap();
    let rollout = greedy_rollout_dqn(world, &mut run.policy, settings.eval_cap(world));
    (run, rollout)
}

/// The default agent trained on `middle` with seed 1, once for the tests that need it.
fn trained_middle() -> &'static DqnPolicy {
    static POLICY: OnceLock<DqnPolicy> = OnceLock::new();
    POLICY.get_or_init(|| trained(&world("middle"), &DqnSettings::default()).0.policy)
}

fn schedule(specs: &[&str]) -> FaultSchedule {
    FaultSchedule::new(specs.iter().map(|s| s.parse().unwrap()).collect())
}

/// On the 5 x 5 maps the defaults meet the paper's premise: steady exploitation by about
/// episode 100 (medians over 200 seeds 54, 104 and 110 on low, middle and high;
/// campaigns/steady-dqn-*.toml), and every final greedy path of 200 a shortest one but one.
#[test]
fn dqn_learns_every_shipped_map_with_the_defaults() {
    let settings = DqnSettings {
        track_greedy: true,
        ..DqnSettings::default()
    };
    for name in ["low", "middle", "high"] {
        let world = world(name);
        let (run, rollout) = trained(&world, &settings);
        assert!(rollout.success, "{name}: {rollout:?}");
        assert_eq!(
            rollout.steps as usize,
            world.map().shortest_path_length().unwrap(),
            "{name}"
        );
        assert_eq!(run.episode_rewards.len(), 1000);
        assert_eq!(run.exploration_rates[0], 1.0);
        let steady = navfi_rl::SteadyCriterion::default()
            .steady_from(&run.greedy_success, 0)
            .unwrap();
        assert!(steady <= 250, "{name}: steady from {steady}");
    }
}

#[test]
fn evaluation_without_faults_is_the_greedy_rollout_guarded_or_not() {
    let world = world("middle");
    let settings = DqnSettings::default();
    let policy = trained_middle();
    let greedy = greedy_rollout_dqn(&world, &mut policy.clone(), settings.eval_cap(&world));
    assert!(greedy.success);
    for guard in [None, Some(GuardMode::Zero), Some(GuardMode::Clip)] {
        let evaluation = evaluate_dqn(
            &world,
            policy,
            &settings,
            &FaultSchedule::default(),
            TrialSeed::from_value(3),
            2,
            guard.map(|mode| Safeguard::Guard(RangeGuard::new(policy.profile(), mode))),
        )
        .unwrap();
        assert_eq!(evaluation.alarms, 0, "{guard:?}");
        for rollout in &evaluation.rollouts {
            assert_eq!(rollout, &greedy, "{guard:?}");
        }
    }
}

#[test]
fn dynamic_activation_faults_hit_every_pass() {
    let world = world("middle");
    let settings = DqnSettings::default();
    let policy = trained_middle();
    // One flip in the hidden activations after every pass: exactly one a step.
    let evaluation = evaluate_dqn(
        &world,
        policy,
        &settings,
        &schedule(&["flip:count=1:site=fc1.activation:mode=transient-1:step=every"]),
        TrialSeed::from_value(4),
        3,
        None,
    )
    .unwrap();
    let steps: u64 = evaluation.rollouts.iter().map(|r| r.steps as u64).sum();
    assert_eq!(evaluation.injections.applied, steps);
    let faults = &evaluation.injections.faults;
    assert!(
        faults
            .faults
            .iter()
            .all(|f| faults.site_name(f) == "fc1.activation" && f.index < 64)
    );
    // The policy evaluated is untouched.
    assert_eq!(policy.network().layers()[0].weights.stuck_bit_count(), 0);
}

#[test]
fn stuck_bits_in_an_inference_buffer_survive_every_pass() {
    let policy = trained_middle();
    let mut copy = policy.clone();
    let mut log = InjectionLog::new(100);
    schedule(&["stuck1:count=16:site=output"])
        .prepare(&copy.network().sites())
        .unwrap()
        .inject_due(
            Moment::Start,
            Clock::default(),
            &mut copy.sites_mut(),
            &mut TrialSeed::from_value(5).stream("faults"),
            &mut log,
        )
        .unwrap();
    assert_eq!(log.applied, 16);
    // Passes from several states rewrite the output buffer; every stuck bit still reads 1.
    for state in [0, 1, 6, 18] {
        let _ = copy.greedy(state);
        let sites = copy.sites_mut();
        let output = sites.into_iter().find(|b| b.name() == "output").unwrap();
        assert_eq!(output.stuck_bit_count(), 16);
        for fault in &log.faults.faults {
            assert_eq!(output.words()[fault.index as usize] >> fault.bit & 1, 1);
        }
    }
}

#[test]
fn the_guard_recovers_success_lost_to_activation_upsets() {
    let world = world("middle");
    let settings = DqnSettings::default();
    let policy = trained_middle();
    // Flips of the sign and integer bits of the hidden activations, after every pass: 8-bit
    // weights span all of [-1, 1), so their flips stay in range; activations do not.
    let faults = schedule(&[
        "flip:count=2:site=fc1.activation:bits=12,13,14,15:mode=transient-1:step=every",
    ]);
    let run = |guard: Option<GuardMode>| {
        evaluate_dqn(
            &world,
            policy,
            &settings,
            &faults,
            TrialSeed::from_value(6),
            200,
            guard.map(|mode| Safeguard::Guard(RangeGuard::new(policy.profile(), mode))),
        )
        .unwrap()
    };
    let (plain, guarded) = (run(None), run(Some(GuardMode::Zero)));
    // The same fault stream; the rollouts differ in length, so the faults after that do.
    assert_eq!(
        plain.injections.faults.faults[..2],
        guarded.injections.faults.faults[..2]
    );
    assert!(guarded.alarms > 0);
    assert!(
        guarded.success_rate() > plain.success_rate(),
        "guarded {} vs plain {}",
        guarded.success_rate(),
        plain.success_rate()
    );
}

/// FNV-1a of every parameter word of `policy`, in site order.
fn parameter_digest(policy: &DqnPolicy) -> u64 {
    let mut bytes = Vec::new();
    for buffer in policy.network().parameters() {
        buffer
            .words()
            .iter()
            .for_each(|w| bytes.extend(w.to_le_bytes()));
    }
    navfi_core::seed::fnv1a_bytes(&bytes)
}

#[test]
fn each_optimizer_gives_its_pinned_run() {
    // Pinned: Adam's run is navfi's before LazyAdam became the default, LazyAdam's that of the falling step size (the
    // defaults on the 10 x 10 maps), and the last the present defaults'. A change of any
    // number is a change of results, to be said and re-run, not re-pinned quietly.
    let world =
        GridWorld::new(navfi_rl::GridMap::parse("S...\n.H..\n...H\nH..G\n", "small").unwrap());
    let falling = DqnSettings::falling_step_size();
    for (optimizer, base, steps, digest) in [
        (
            navfi_rl::OptimizerKind::Adam,
            &falling,
            9272u64,
            4993263592221546097u64,
        ),
        (
            navfi_rl::OptimizerKind::LazyAdam,
            &falling,
            9477,
            10403665696917734870,
        ),
        (
            navfi_rl::OptimizerKind::LazyAdam,
            &DqnSettings::default(),
            3727,
            12552286424782541453,
        ),
    ] {
        let settings = DqnSettings {
            episodes: 300,
            hidden: 16,
            warmup: 64,
            optimizer,
            ..base.clone()
        };
        let (run, rollout) = trained(&world, &settings);
        assert!(rollout.success, "{optimizer:?}");
        assert_eq!(
            (run.steps, parameter_digest(&run.policy)),
            (steps, digest),
            "{optimizer:?}"
        );
        // The default optimizer learns the shortest path, with its weights on the 8-bit
        // grid (this run was also the unit test of the default).
        if optimizer == DqnSettings::default().optimizer {
            assert_eq!(
                rollout.steps as usize,
                world.map().shortest_path_length().unwrap()
            );
            let weights = &run.policy.network().layers()[0].weights;
            assert!(
                weights
                    .words()
                    .iter()
                    .zip(weights.values())
                    .all(|(&w, &v)| navfi_core::Format::DEFAULT_8_BIT.decode(w) == v)
            );
        }
    }
}

/// The learner's own memory: the target network's parameters (`target.*`) and the
/// exploration rate (`epsilon`) take faults only from patterns that name them.
#[test]
fn the_target_network_and_epsilon_are_sites_only_patterns_naming_them_reach() {
    let world = world("low");
    let settings = DqnSettings {
        episodes: 60,
        ..DqnSettings::default()
    };
    let train = |specs: &[&str]| {
        train_dqn(
            &world,
            &settings,
            &schedule(specs),
            TrialSeed::from_value(4),
        )
        .unwrap()
    };
    let sites_struck = |run: &DqnRun| -> Vec<String> {
        let mut names: Vec<String> = run
            .injections
            .faults
            .fault_sites()
            .map(String::from)
            .collect();
        names.dedup();
        names
    };
    // `*` is the online network's alone, as before these sites existed.
    let everywhere = train(&["flip:count=40"]);
    assert_eq!(everywhere.injections.applied, 40);
    assert!(
        sites_struck(&everywhere)
            .iter()
            .all(|s| !s.starts_with("target.") && !s.starts_with("replay.") && s != "epsilon")
    );
    // Stuck bits in the target network stay through every sync (writes force them).
    let target = train(&["stuck1:count=6:bits=sign:site=target.fc2.weights"]);
    assert_eq!(target.injections.applied, 6);
    assert_eq!(sites_struck(&target), ["target.fc2.weights"]);
    assert_ne!(
        target.episode_rewards,
        train(&[]).episode_rewards,
        "negative target Q-values change the learning"
    );
    // The exploration rate's top exponent bit stuck at 1: every episode's stored rate (written
    // afresh each episode) reads above 1, so every action is random.
    let epsilon = train(&["stuck1:count=1:bits=30:site=epsilon"]);
    assert_eq!(sites_struck(&epsilon), ["epsilon"]);
    assert!(
        epsilon.exploration_rates.iter().all(|&rate| rate > 1.0),
        "{:?}",
        &epsilon.exploration_rates[..5]
    );
    // A transient flip of the rate at one episode lasts until the next write.
    let once = train(&["flip:count=1:bits=30:episode=20:site=epsilon"]);
    let rates = &once.exploration_rates;
    assert!(
        rates[20] > 1.0 && rates[19] <= 1.0 && rates[21] <= 1.0,
        "{:?}",
        &rates[18..23]
    );
}

/// The replay memory's five fields are sites: stuck bits stay as slots are rewritten, flips
/// last until their slot is, and a read that is no transition is rejected and counted.
#[test]
fn stuck_bits_in_the_replay_memory_survive_its_writes() {
    let world = world("low");
    let settings = DqnSettings {
        episodes: 80,
        replay_capacity: 500,
        ..DqnSettings::default()
    };
    let train = |specs: &[&str]| {
        train_dqn(
            &world,
            &settings,
            &schedule(specs),
            TrialSeed::from_value(9),
        )
        .unwrap()
    };
    let clean = train(&[]);
    assert_eq!(clean.replay_rejected, 0);
    // Bit 31 of 5 state slots: those slots read a state past the map whatever is written.
    let stuck = train(&["stuck1:count=5:bits=31:site=replay.states"]);
    assert_eq!(stuck.injections.applied, 5);
    assert!(
        stuck
            .injections
            .faults
            .fault_sites()
            .all(|s| s == "replay.states")
    );
    // Reads: a batch every learn_every steps once the memory holds the warm-up; 5 of 500
    // slots always rejected. Were the bits overwritten at the slots' first rewrite (after
    // 500 steps), the count would stop far below this.
    let learning_steps =
        (stuck.steps - settings.warmup.max(settings.batch) as u64) / settings.learn_every as u64;
    let expected = learning_steps as f64 * settings.batch as f64 * 5.0 / 500.0;
    assert!(
        stuck.steps > 1_500,
        "the memory is rewritten three times: {}",
        stuck.steps
    );
    let rejected = stuck.replay_rejected as f64;
    assert!(
        rejected > 0.7 * expected && rejected < 1.3 * expected,
        "{rejected} rejected reads, about {expected} expected"
    );
    // A flip of a reward's exponent at episode 30: those slots read 2.0 (or more) until
    // rewritten; learning changes, nothing is rejected.
    let flipped = train(&["flip:count=20:bits=30:episode=30:site=replay.rewards"]);
    assert_eq!(flipped.injections.applied, 20);
    assert_eq!(flipped.replay_rejected, 0);
    assert_eq!(flipped.episode_rewards[..30], clean.episode_rewards[..30]);
    assert_ne!(flipped.episode_rewards, clean.episode_rewards);
    // Rewards stored in Q(1,0,7), which holds +1 as 127/128: another learner.
    let narrow = DqnSettings {
        replay_reward_format: Some(navfi_core::Format::fixed(1, 0, 7)),
        ..settings.clone()
    };
    let run = train_dqn(&world, &narrow, &schedule(&[]), TrialSeed::from_value(9)).unwrap();
    assert_ne!(run.episode_rewards, clean.episode_rewards);
}

/// The optimizer's moments are sites: a stuck top exponent bit in every first moment of the
/// output weights survives every update. A moment of 1 or more then reads NaN (exponent all
/// ones), every step's update of those weights is NaN, which fixed point stores as 0: the
/// output layer ends all zeros. Were the bits lost at the first update, it would learn.
#[test]
fn stuck_bits_in_adams_moments_survive_every_update() {
    let world = world("low");
    let settings = DqnSettings {
        episodes: 60,
        ..DqnSettings::default()
    };
    let train = |specs: &[&str]| {
        train_dqn(
            &world,
            &settings,
            &schedule(specs),
            TrialSeed::from_value(3),
        )
        .unwrap()
    };
    let zeros = |run: &DqnRun| {
        let fc2 = &run.policy.network().layers()[1].weights;
        fc2.values().iter().filter(|&&v| v == 0.0).count()
    };
    let clean = train(&[]);
    // 256 words of fc2.weights: count 256 on bit 30 strikes each word's bit 30 once.
    let stuck = train(&["stuck1:count=256:bits=30:site=adam.m.fc2.weights"]);
    assert!(
        stuck
            .injections
            .faults
            .fault_sites()
            .all(|s| s == "adam.m.fc2.weights")
    );
    assert_eq!(stuck.injections.applied, 256);
    assert_eq!(zeros(&stuck), 256);
    assert!(zeros(&clean) < 128, "{} of 256", zeros(&clean));
    assert_eq!(
        stuck.episode_rewards[0], clean.episode_rewards[0],
        "before any update"
    );
    // `*` is the online network's alone; SGD keeps no moments, so has no such sites.
    let everywhere = train(&["flip:count=40"]);
    assert!(
        everywhere
            .injections
            .faults
            .fault_sites()
            .all(|s| !s.starts_with("adam."))
    );
    let names = |settings: &DqnSettings| -> Vec<String> {
        navfi_rl::DqnPolicy::learner_site_formats(settings)
            .unwrap()
            .into_iter()
            .map(|(n, _)| n)
            .collect()
    };
    let sgd = DqnSettings {
        optimizer: navfi_rl::OptimizerKind::Sgd,
        ..settings.clone()
    };
    assert!(names(&sgd).iter().all(|n| !n.starts_with("adam.")));
    assert!(names(&settings).contains(&"adam.v.fc1.weights".to_string()));
}

/// A transient fault leaves the run before it alone: with the same seed, a run with flips at
/// episode 500 equals the fault-free run in every episode before it (rewards, greedy
/// evaluations, exploration) and departs after; scheduling a fault draws nothing from the
/// agent's streams ahead of it. It is also what a campaign would need to fork transient
/// points from one fault-free run, were their seeds shared.
#[test]
fn a_transient_fault_leaves_the_episodes_before_it_as_the_fault_free_run() {
    let world = world("middle");
    let settings = DqnSettings {
        track_greedy: true,
        episodes: 600,
        ..DqnSettings::default()
    };
    let seed = TrialSeed::from_value(7);
    let clean = train_dqn(&world, &settings, &FaultSchedule::default(), seed).unwrap();
    let faulty = train_dqn(
        &world,
        &settings,
        &schedule(&["flip:ber=0.2:episode=500:site=fc*.weights|fc*.bias"]),
        seed,
    )
    .unwrap();
    assert!(faulty.injections.applied > 0);
    assert_eq!(clean.episode_rewards[..500], faulty.episode_rewards[..500]);
    assert_eq!(clean.greedy_success[..500], faulty.greedy_success[..500]);
    assert_eq!(
        clean.exploration_rates[..500],
        faulty.exploration_rates[..500]
    );
    assert_ne!(clean.episode_rewards[500..], faulty.episode_rewards[500..]);
}

/// A weight format narrowed to a bound (negative integer bits: Stutz et al.'s quantization
/// range chosen from the weights' bound): the DQN still learns the shortest path, every
/// weight on Q(1,-2,9)'s grid and within [-0.25, 0.25) (the format saturates, so it clips),
/// and a flip of a weight's sign bit moves it by exactly 0.25, a quarter of Q(1,0,7)'s.
#[test]
fn a_dqn_learns_in_a_narrowed_weight_format_whose_flips_move_weights_less() {
    use navfi_core::Format;
    let narrow = Format::fixed(1, -2, 9);
    let world = world("low");
    let settings = DqnSettings {
        weight_format: narrow,
        ..DqnSettings::default()
    };
    let (run, rollout) = trained(&world, &settings);
    assert!(rollout.success, "{rollout:?}");
    assert_eq!(
        rollout.steps as usize,
        world.map().shortest_path_length().unwrap()
    );
    for buffer in run.policy.network().parameters() {
        assert_eq!(buffer.format(), narrow, "{}", buffer.name());
        for (&word, &value) in buffer.words().iter().zip(buffer.values()) {
            assert_eq!(narrow.decode(word), value, "{}", buffer.name());
            assert!((-0.25..0.25).contains(&value), "{}: {value}", buffer.name());
            assert_eq!((narrow.decode(word ^ 0x80) - value).abs(), 0.25);
        }
    }
    let wide = Format::DEFAULT_8_BIT;
    assert_eq!((wide.decode(0x80) - wide.decode(0)).abs(), 1.0);
}

/// Random bit error training: the same seed gives the same policy, another from plain
/// training's (its learning passes saw flips), every weight inside the clip bound, and the
/// policy still solves the map fault-free.
#[test]
fn robust_training_learns_through_fresh_flips_within_its_clip_bound() {
    use navfi_rl::gridworld::dqn::RobustTraining;
    let world = world("low");
    let plain = trained(&world, &DqnSettings::default()).0.policy;
    let settings = DqnSettings {
        robust: Some(RobustTraining {
            ber: 0.01,
            clip: Some(0.5),
        }),
        ..DqnSettings::default()
    };
    let (run, rollout) = trained(&world, &settings);
    assert!(rollout.success, "{rollout:?}");
    let again = trained(&world, &settings).0.policy;
    assert_eq!(parameter_digest(&run.policy), parameter_digest(&again));
    assert_ne!(parameter_digest(&run.policy), parameter_digest(&plain));
    for buffer in run.policy.network().parameters() {
        assert!(
            buffer.values().iter().all(|v| v.abs() <= 0.5),
            "{} leaves the clip bound",
            buffer.name()
        );
    }
    // Out of range: refused, naming the key and the range.
    for (ber, clip) in [
        (0.0, None),
        (0.6, None),
        (0.01, Some(0.0)),
        (0.01, Some(2.0)),
    ] {
        let bad = DqnSettings {
            robust: Some(RobustTraining { ber, clip }),
            ..DqnSettings::default()
        };
        let error = bad.validate().unwrap_err().to_string();
        assert!(error.contains("robust."), "{error}");
    }
}
