use super::*;
use crate::error::Error;
use navfi_core::FaultSpec;

fn parse(text: &str) -> Result<Campaign> {
    Campaign::parse(text, "c.toml", |path| Err(format!("no file {path}")))
}

const BASE: &str = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 10\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\n";

fn with(extra: &str) -> String {
    format!("{BASE}{extra}")
}

fn error_at(text: &str) -> (usize, String) {
    match parse(text) {
        Err(Error::Campaign { line, message, .. }) => (line, message),
        other => panic!("{other:?}"),
    }
}

#[test]
fn sweeps_are_products_of_their_axes() {
    let campaign = parse(&with(
        "\n[[sweep]]\nmodel = \"flip\"\nber = [0.001, 0.01]\nepisode = [100, 900]\n\n[[sweep]]\nmodel = [\"stuck0\", \"stuck1\"]\nber = 0.002\n\n[[sweep]]\nmodel = \"none\"\n",
    ))
    .unwrap();
    let keys: Vec<&str> = campaign.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "flip:ber=0.001:episode=100",
            "flip:ber=0.001:episode=900",
            "flip:ber=0.01:episode=100",
            "flip:ber=0.01:episode=900",
            "stuck0:ber=0.002",
            "stuck1:ber=0.002",
            "none"
        ]
    );
    assert_eq!(campaign.max_trials(), 70);
    assert_eq!(campaign.points[0].axes.episode, Some(100));
    let System::GridWorld(grid) = &campaign.system else {
        panic!("{:?}", campaign.system)
    };
    assert_eq!(grid.agent, GridAgent::Tabular(TabularSettings::default()));
    assert_eq!(grid.map_name, "middle");
}

#[test]
fn inference_modes_pick_their_timing() {
    let campaign = parse(&with(
        "\n[evaluation]\nstage = \"inference\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nmode = [\"transient-1\", \"transient-m\"]\n",
    ))
    .unwrap();
    let keys: Vec<&str> = campaign.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        ["flip:ber=0.01:mode=transient-1:step=every", "flip:ber=0.01"]
    );
}

#[test]
fn errors_name_line_and_key() {
    let (line, message) = error_at(&with("colour = 3\n[[sweep]]\nmodel = \"none\"\n"));
    assert_eq!(line, 9);
    assert!(message.contains("colour"), "{message}");
    let (line, message) = error_at(&with("episodes = \"many\"\n[[sweep]]\nmodel = \"none\"\n"));
    assert_eq!(line, 9);
    assert!(message.contains("invalid type"), "{message}");
    let (line, message) = error_at(&with(
        "[[sweep]]\nmodel = \"flip\"\nber = [0.1, 1.5]\nepisode = 3\n",
    ));
    assert_eq!(line, 11);
    assert!(message.contains("sweep.ber"), "{message}");
    let (line, message) = error_at(&with("[[sweep]]\nmodel = \"zap\"\nber = 0.1\n"));
    assert_eq!(line, 10);
    assert!(message.contains("sweep.model"), "{message}");
    let (line, message) = error_at(&with("format = \"q9\"\n[[sweep]]\nmodel = \"none\"\n"));
    assert_eq!(line, 9);
    assert!(message.contains("system.format"), "{message}");
    let (_, message) = error_at(&with("learning_rate = 3.0\n[[sweep]]\nmodel = \"none\"\n"));
    assert!(message.contains("learning_rate"), "{message}");

    let (_, message) = error_at(&with(
        "[[sweep]]\nmodel = \"stuck1\"\nber = 0.1\nbits = \"exponent\"\n",
    ));
    assert!(message.contains("exponent"), "{message}");
    let (_, message) = error_at(BASE);
    assert!(message.contains("sweep"), "{message}");
    let (line, message) = error_at(&BASE.replace("map = \"middle\"", "map = \"maps/x.txt\""));
    assert_eq!(line, 8);
    assert!(message.contains("no file maps/x.txt"), "{message}");
}

#[test]
fn sweeps_take_the_words_of_the_fault_grammar() {
    // The --fault grammar's spellings, in a sweep, make the points of its canonical words.
    let spelled = parse(&with(
        "[evaluation]\nstage = \"inference\"\n[[sweep]]\nmodel = [\"BitFlip\", \"stuck-at-1\"]\nber = 0.01\nmode = [\"t1\", \"TM\"]\nbits = \"7,0\"\n",
    ))
    .unwrap();
    let canonical = parse(&with(
        "[evaluation]\nstage = \"inference\"\n[[sweep]]\nmodel = [\"flip\", \"stuck1\"]\nber = 0.01\nmode = [\"transient-1\", \"transient-m\"]\nbits = \"0,7\"\n",
    ))
    .unwrap();
    assert_eq!(spelled.points, canonical.points);
    assert_eq!(spelled.digest(), canonical.digest());
    for point in &canonical.points {
        let spec = point.fault.as_ref().unwrap();
        // Each point's key is a --fault spec that parses back to its fault.
        assert_eq!(&point.key.parse::<FaultSpec>().unwrap(), spec);
        assert_eq!(point.axes.model, spec.model().name());
        assert_eq!(point.axes.mode, spec.persistence().name());
        assert_eq!(point.axes.bits, "0,7");
    }
    // A word neither accepts is refused with the grammar's own reason.
    for (key, sweep, word) in [
        ("model", "model = \"zap\"\nber = 0.1", "zap"),
        (
            "mode",
            "model = \"flip\"\nber = 0.1\nmode = \"forever\"",
            "forever",
        ),
        ("bits", "model = \"flip\"\nber = 0.1\nbits = \"top\"", "top"),
    ] {
        let (_, message) = error_at(&with(&format!(
            "[evaluation]\nstage = \"inference\"\n[[sweep]]\n{sweep}\n"
        )));
        let grammar = format!("flip:ber=0.1:{key}={word}")
            .replace("flip:ber=0.1:model=zap", "zap:ber=0.1")
            .parse::<FaultSpec>()
            .unwrap_err();
        let navfi_core::Error::BadFaultSpec { reason, .. } = grammar else {
            panic!("{grammar:?}")
        };
        assert!(
            message.starts_with(&format!("sweep.{key}: {reason}")),
            "{message} / {reason}"
        );
    }
}

#[test]
fn a_training_flip_without_a_time_strikes_before_training_as_its_spec_does() {
    let campaign = parse(&with("[[sweep]]\nmodel = \"flip\"\nber = 0.1\n")).unwrap();
    let fault = campaign.points[0].fault.as_ref().unwrap();
    assert_eq!(fault, &"flip:ber=0.1".parse::<FaultSpec>().unwrap());
    assert_eq!(fault.timing(), navfi_core::Timing::Static);
}

#[test]
fn a_value_of_the_wrong_type_is_named_by_its_key_in_words() {
    let (line, message) = error_at(&with(
        "[[sweep]]\nmodel = \"flip\"\nber = \"x\"\nepisode = 3\n",
    ));
    assert_eq!(line, 11);
    assert!(
        message.starts_with("sweep.ber: ") && !message.contains("untagged"),
        "{message}"
    );
    let (line, message) = error_at(&with("episodes = \"many\"\n[[sweep]]\nmodel = \"none\"\n"));
    assert_eq!(line, 9);
    assert!(message.starts_with("system.episodes: "), "{message}");
}

#[test]
fn sweeps_refuse_what_would_inject_nothing() {
    for (sweep, line, why) in [
        ("model = []", 10, "sweep.model: an empty list"),
        (
            "model = \"flip\"\nber = []\nepisode = 5",
            11,
            "sweep.ber: an empty list",
        ),
        (
            "model = \"stuck1\"\ncount = 3\nsite = []",
            12,
            "sweep.site: an empty list",
        ),
        ("model = \"flip\"\nber = 0.0\nepisode = 5", 11, "a BER of 0"),
        (
            "model = \"flip\"\nber = 1e-400\nepisode = 5",
            11,
            "a BER of 0",
        ),
        // The shipped middle map with the default 1000 episodes: the last is 999.
        (
            "model = \"flip\"\nber = 0.01\nepisode = [500, 1000]",
            12,
            "episode 1000 is past",
        ),
    ] {
        let (at, message) = error_at(&with(&format!("[[sweep]]\n{sweep}\n")));
        assert_eq!(at, line, "{sweep}: {message}");
        assert!(message.contains(why), "{sweep}: {message}");
    }
    // Extra episodes lengthen the run.
    let longer = "[evaluation]\nextra_episodes = 1000\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nepisode = 1500\n";
    assert_eq!(parse(&with(longer)).unwrap().points.len(), 1);
}

#[test]
fn the_digest_follows_results_not_layout() {
    let a = parse(&with("[[sweep]]\nmodel = \"none\"\n")).unwrap();
    let b = parse(&with("# a comment\n[[sweep]]\nmodel   =   \"none\"\n")).unwrap();
    let c = parse(&with("[[sweep]]\nmodel = \"none\"\n").replace("seed = 1", "seed = 2")).unwrap();
    assert_eq!(a.digest(), b.digest());
    assert_ne!(a.digest(), c.digest());
    let more =
        parse(&with("[[sweep]]\nmodel = \"none\"\n").replace("repetitions = ", "repetitions = 1"))
            .unwrap();
    assert_ne!(a.repetitions, more.repetitions);
    assert_eq!(
        a.digest(),
        more.digest(),
        "repetitions are not in the digest"
    );
}

#[test]
fn a_mitigation_axis_pairs_points_on_seeds() {
    let campaign = parse(&with("\n[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.001\n")).unwrap();
    let keys: Vec<(&str, &str)> = campaign
        .points
        .iter()
        .map(|p| (p.key.as_str(), p.seed_key.as_str()))
        .collect();
    assert_eq!(
        keys,
        [
            ("stuck1:ber=0.001", "stuck1:ber=0.001"),
            ("stuck1:ber=0.001|adaptive-exploration", "stuck1:ber=0.001")
        ]
    );
    assert_eq!(
        campaign.points[1].mitigation,
        Mitigation::AdaptiveExploration
    );
    let (_, message) = error_at(&with(
        "\n[evaluation]\nmitigation = \"range-guard\"\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert!(message.contains("range-guard"), "{message}");
}

#[test]
fn target_margin_mode_is_checked() {
    let text = BASE.replace(
        "repetitions = 10",
        "target_margin = 0.02\nmax_repetitions = 2000",
    );
    let campaign = parse(&format!("{text}[[sweep]]\nmodel = \"none\"\n")).unwrap();
    assert_eq!(
        campaign.repetitions,
        Repetitions::TargetMargin {
            margin: 0.02,
            confidence: 0.95,
            min: 100,
            max: 2000
        }
    );
    let bad = BASE.replace("repetitions = 10", "target_margin = 0.7");
    assert!(
        error_at(&format!("{bad}[[sweep]]\nmodel = \"none\"\n"))
            .1
            .contains("target_margin")
    );
}

#[test]
fn adaptive_settings_are_checked_and_applied_over_the_agents_defaults() {
    let sweep = "\n[[sweep]]\nmodel = \"none\"\n";
    let campaign = parse(&with(&format!(
        "[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = {{ steady_episodes = 104, alpha = 0.5 }}\n{sweep}"
    )))
    .unwrap();
    let adaptive = campaign
        .evaluation
        .adaptive
        .over(navfi_rl::AdaptiveSettings::default());
    assert_eq!((adaptive.steady_episodes, adaptive.alpha), (104, 0.5));
    assert_eq!(
        adaptive.window, 50,
        "the paper's y where the file is silent"
    );
    // The reference reading is stored with every adaptive campaign: the default (every
    // block since the last detection) and the older reading are two campaigns; a stored
    // campaign from before the key ran the block before.
    assert_eq!(campaign.evaluation.adaptive.reference_blocks, Some(0));
    assert_eq!(adaptive.reference_blocks, 0);
    let older = parse(&with(&format!(
        "[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = {{ steady_episodes = 104, alpha = 0.5, reference_blocks = 1 }}\n{sweep}"
    )))
    .unwrap();
    assert_ne!(older.digest(), campaign.digest());
    let before_the_key = crate::campaign::AdaptiveOverrides {
        reference_blocks: None,
        ..campaign.evaluation.adaptive
    };
    assert_eq!(
        before_the_key
            .over(navfi_rl::AdaptiveSettings::default())
            .reference_blocks,
        1
    );
    // The permanent test's own T: absent, steady_episodes serves (and the stored campaign
    // is as before the key); given, it is applied and in the digest.
    assert_eq!(adaptive.permanent_steady_episodes, None);
    let json = serde_json::to_string(&campaign.evaluation).unwrap();
    assert!(!json.contains("permanent_steady_episodes"), "{json}");
    let later = parse(&with(&format!(
        "[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = {{ steady_episodes = 104, alpha = 0.5, permanent_steady_episodes = 137 }}\n{sweep}"
    )))
    .unwrap();
    assert_ne!(later.digest(), campaign.digest());
    let settings = later
        .evaluation
        .adaptive
        .over(navfi_rl::AdaptiveSettings::default());
    assert_eq!(
        (settings.steady_episodes, settings.permanent_steady_episodes),
        (104, Some(137))
    );
    // The permanent test's reward: absent, the training episodes' (not stored); "greedy"
    // applied and in the digest; another word refused by name.
    assert_eq!(
        adaptive.permanent_reward,
        navfi_rl::PermanentReward::Training
    );
    assert!(!json.contains("permanent_reward"), "{json}");
    let greedy = parse(&with(&format!(
        "[evaluation]\nmitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = {{ steady_episodes = 104, alpha = 0.5, permanent_reward = \"greedy\" }}\n{sweep}"
    )))
    .unwrap();
    assert_ne!(greedy.digest(), campaign.digest());
    assert_eq!(
        greedy
            .evaluation
            .adaptive
            .over(navfi_rl::AdaptiveSettings::neural())
            .permanent_reward,
        navfi_rl::PermanentReward::Greedy
    );
    // Stored without the table when it is empty, as campaigns were before it existed.
    let plain = parse(&with(sweep)).unwrap();
    let json = serde_json::to_string(&plain.evaluation).unwrap();
    assert!(!json.contains("adaptive"), "{json}");
    for (table, needle) in [
        (
            "mitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = { window = 0 }",
            "window must be at least 1",
        ),
        (
            "mitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = { alpha = 1.5 }",
            "alpha = 1.5 must be in (0, 1]",
        ),
        (
            "mitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = { smoothing = 10 }",
            "smoothing",
        ),
        (
            "adaptive = { steady_episodes = 100 }",
            "the mitigation axis does not have it",
        ),
        (
            "mitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = { permanent_steady_episodes = 0 }",
            "permanent_steady_episodes must be at least 1",
        ),
        (
            "mitigation = [\"none\", \"adaptive-exploration\"]\nadaptive = { permanent_reward = \"policy\" }",
            "policy",
        ),
    ] {
        let (line, message) = error_at(&with(&format!("[evaluation]\n{table}\n{sweep}")));
        assert!(line >= 10, "{table}: line {line}");
        assert!(message.contains(needle), "{table}: {message}");
    }
}

#[test]
fn dqn_keys_are_refused_for_the_tabular_agent() {
    let (line, message) = error_at(&with(
        "final_tie_tolerance = 0.1\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert_eq!(line, 9);
    assert!(message.contains("final_tie_tolerance"), "{message}");
    assert!(message.contains("a DQN setting"), "{message}");
    let dqn = parse(&with(
        "agent = \"dqn\"\nfinal_tie_tolerance = 0.2\nbatch = 16\n[[sweep]]\nmodel = \"none\"\n",
    ))
    .unwrap();
    let System::GridWorld(grid) = &dqn.system else {
        panic!("a Grid World")
    };
    let GridAgent::Dqn(settings) = &grid.agent else {
        panic!("a DQN")
    };
    assert_eq!((settings.final_tie_tolerance, settings.batch), (0.2, 16));
    let (_, message) = error_at(&with(
        "agent = \"dqn\"\nfinal_tie_tolerance = -1.0\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert!(message.contains("final_tie_tolerance"), "{message}");
}

#[test]
fn the_replay_memory_stores_rewards_in_the_format_a_campaign_names() {
    let sweep = "[[sweep]]\nmodel = \"flip\"\nber = 0.01\nepisode = 5\nsite = \"replay.rewards\"\n";
    let reward_format = |extra: &str| {
        let c = parse(&with(&format!("agent = \"dqn\"\n{extra}\n{sweep}"))).unwrap();
        let sites = c.system.learner_sites(Stage::Training);
        let format = sites
            .iter()
            .find(|(name, _)| name == "replay.rewards")
            .map(|(_, f)| *f)
            .unwrap();
        (format, c.digest())
    };
    let (default, plain) = reward_format("");
    assert_eq!(default, Format::Float(navfi_core::FloatFormat::Fp32));
    let (named, digest) = reward_format("replay_reward_format = \"q1.3.4\"");
    assert_eq!(named, Format::fixed(1, 3, 4));
    assert_ne!(digest, plain, "another memory, another campaign");
    let (line, message) = error_at(&with(&format!(
        "replay_reward_format = \"q1.3.4\"\n{sweep}"
    )));
    assert_eq!(line, 9);
    assert!(message.contains("a DQN setting"), "{message}");
    let (_, message) = error_at(&with(&format!(
        "agent = \"dqn\"\nreplay_reward_format = \"q9\"\n{sweep}"
    )));
    assert!(message.contains("system.replay_reward_format"), "{message}");
}

#[test]
fn redundancy_codes_are_inference_mitigations_over_bit_flips_at_a_rate() {
    let campaign = parse(&with(
        "\n[evaluation]\nstage = \"inference\"\nmitigation = [\"none\", \"secded\", \"parity\", \"tmr\"]\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\n",
    ))
    .unwrap();
    let codes: Vec<_> = campaign
        .points
        .iter()
        .map(|p| p.mitigation.code())
        .collect();
    assert_eq!(
        codes,
        [
            None,
            Some(navfi_core::Protection::Secded),
            Some(navfi_core::Protection::Parity),
            Some(navfi_core::Protection::Tmr)
        ]
    );
    // Paired: every code point seeds from the unprotected point.
    assert!(
        campaign
            .points
            .iter()
            .all(|p| p.seed_key == "flip:ber=0.01")
    );
    let (line, message) = error_at(&with(
        "\n[evaluation]\nmitigation = [\"tmr\"]\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\n",
    ));
    assert_eq!(line, 11);
    assert!(message.contains("tmr acts in inference"), "{message}");
    // Stuck-at faults and exact counts are outside the codes' model: refused at the sweep.
    for (sweep, needle) in [
        (
            "model = \"stuck1\"\nber = 0.01",
            "stuck-at faults under a code",
        ),
        ("model = \"flip\"\ncount = 3", "an exact count"),
    ] {
        let (line, message) = error_at(&with(&format!(
            "\n[evaluation]\nstage = \"inference\"\nmitigation = [\"none\", \"secded\"]\n\n[[sweep]]\n{sweep}\n"
        )));
        assert_eq!(line, 14, "{message}");
        assert!(message.contains(needle), "{message}");
        assert!(
            message.contains("under evaluation.mitigation secded"),
            "{message}"
        );
    }
}

#[test]
fn golden_runs_stay_out_of_the_digest_when_off() {
    let inference =
        "\n[evaluation]\nstage = \"inference\"\nGOLDEN\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\n";
    let on = parse(&with(&inference.replace("GOLDEN", "golden = true"))).unwrap();
    assert!(on.evaluation.golden);
    let off = parse(&with(&inference.replace("GOLDEN", "golden = false"))).unwrap();
    let absent = parse(&with(&inference.replace("GOLDEN", ""))).unwrap();
    let json = |c: &Campaign| serde_json::to_string(c).unwrap();
    assert_eq!(
        json(&off),
        json(&absent),
        "off is as before golden runs existed"
    );
    assert_ne!(json(&on), json(&absent));
    // Training trials have golden runs too (the same training without faults).
    let training = parse(&with(
        "\n[evaluation]\ngolden = true\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nepisode = 5\n",
    ))
    .unwrap();
    assert!(training.evaluation.golden);
}

#[test]
fn sizes_a_file_can_name_are_refused_at_their_key_before_any_work() {
    // Training episodes past the limit (plan would run them), and zero.
    for episodes in ["4294967295", "0"] {
        let (line, message) = error_at(&with(&format!(
            "episodes = {episodes}\n\n[[sweep]]\nmodel = \"none\"\n"
        )));
        assert_eq!(line, 9, "{message}");
        assert!(
            message.contains("system.") && message.contains("episodes"),
            "{message}"
        );
    }
    // Extra episodes that take a trial's training past the limit.
    let (line, message) = error_at(&with(
        "\n[evaluation]\nextra_episodes = 4294967295\n\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert!(
        line == 11 && message.contains("MAX_EPISODES"),
        "{line} {message}"
    );
    // Rollouts past the limit.
    let (line, message) = error_at(&with(
        "\n[evaluation]\nstage = \"inference\"\nrollouts = 4294967295\n\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert!(
        line == 12 && message.contains("MAX_ROLLOUTS"),
        "{line} {message}"
    );
    // A DQN whose networks on a 100 x 100 map would need gigabytes: the memory, not the
    // width alone (65,536 is within MAX_HIDDEN).
    let map: String = std::iter::once(format!("S{}\n", ".".repeat(99)))
        .chain((1..99).map(|_| format!("{}\n", ".".repeat(100))))
        .chain(std::iter::once(format!("{}G\n", ".".repeat(99))))
        .collect();
    let text = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 1\n\n[system]\nenv = \"gridworld\"\nmap = \"big.txt\"\nagent = \"dqn\"\nhidden = 65536\n\n[[sweep]]\nmodel = \"none\"\n";
    let error = Campaign::parse(text, "c.toml", |_| Ok(map.clone().into_bytes())).unwrap_err();
    let Error::Campaign { line, message, .. } = error else {
        panic!("{error:?}")
    };
    assert!(
        line == 10 && message.contains("hidden") && message.contains("MAX_TRIAL_BYTES"),
        "{line} {message}"
    );
    assert!(
        Campaign::parse(&text.replace("65536", "64"), "c.toml", |_| Ok(map
            .clone()
            .into_bytes()))
        .is_ok()
    );
    // A sweep whose axes multiply past the points a campaign may have, refused before its
    // points are made; and a setting left at its default is named as one.
    let bers: Vec<String> = (1..=400).map(|k| format!("{}e-6", k)).collect();
    let episodes: Vec<String> = (0..300).map(|k| k.to_string()).collect();
    let (line, message) = error_at(&with(&format!(
        "\n[[sweep]]\nmodel = \"flip\"\nber = [{}]\nepisode = [{}]\n",
        bers.join(", "),
        episodes.join(", ")
    )));
    assert!(
        line == 10 && message.contains("MAX_POINTS"),
        "{line} {message}"
    );
    let (line, message) = error_at(&with(
        "agent = \"dqn\"\ntarget_sync = 0\n\n[[sweep]]\nmodel = \"none\"\n",
    ));
    assert!(
        line == 10 && message.contains("target_sync"),
        "{line} {message}"
    );
}

#[test]
fn points_two_sweeps_make_are_kept_once_in_the_order_first_made() {
    // Many points, as a large campaign has: parsed in linear time (each key looked up once).
    let bers: Vec<String> = (1..=20_000).map(|k| format!("{k}e-7")).collect();
    let sweep = format!(
        "\n[[sweep]]\nmodel = \"flip\"\nber = [{}]\n",
        bers.join(", ")
    );
    let campaign = parse(&with(&format!(
        "{sweep}{sweep}\n[[sweep]]\nmodel = \"none\"\n"
    )))
    .unwrap();
    assert_eq!(campaign.points.len(), 20_001);
    assert_eq!(campaign.points[0].key, "flip:ber=0.0000001");
    assert_eq!(campaign.points[20_000].key, "none");
}

#[test]
fn an_exact_count_past_the_selected_bits_is_refused_when_parsed() {
    // middle: 25 states x 4 actions, 8-bit words: 800 bits.
    let tabular = |count: u64| {
        parse(&with(&format!(
            "\n[[sweep]]\nmodel = \"flip\"\ncount = {count}\n"
        )))
    };
    assert!(tabular(800).is_ok());
    let (line, message) = match tabular(801) {
        Err(Error::Campaign { line, message, .. }) => (line, message),
        other => panic!("{other:?}"),
    };
    assert!(
        line == 12 && message.contains("offers 800 bits"),
        "{line} {message}"
    );
    // A DQN's output buffer: 4 words, one sign bit each, whatever the map.
    let dqn = |count: u64| {
        parse(&with(&format!(
            "agent = \"dqn\"\nepisodes = 20\n\n[evaluation]\nstage = \"inference\"\n\n[[sweep]]\nmodel = \"flip\"\ncount = {count}\nsite = \"output\"\nbits = \"sign\"\n"
        )))
    };
    assert!(dqn(4).is_ok());
    let error = dqn(5).unwrap_err().to_string();
    assert!(error.contains("offers 4 bits"), "{error}");
    // The learner's memory is sized by the trial: left to its own check.
    assert!(
        parse(&with(
            "agent = \"dqn\"\nepisodes = 20\n\n[[sweep]]\nmodel = \"flip\"\ncount = 100000000\nsite = \"target.*\"\n"
        ))
        .is_ok()
    );
}

#[test]
fn a_dqn_learns_robustly_when_asked_and_out_of_range_settings_are_refused() {
    let dqn = "agent = \"dqn\"\n";
    let sweep = "\n[[sweep]]\nmodel = \"none\"\n";
    let plain = parse(&with(&format!("{dqn}{sweep}"))).unwrap();
    let robust = parse(&with(&format!(
        "{dqn}robust = {{ ber = 0.01, clip = 0.5 }}\n{sweep}"
    )))
    .unwrap();
    let settings = |c: &Campaign| match &c.system {
        System::GridWorld(GridWorldSystem {
            agent: GridAgent::Dqn(settings),
            ..
        }) => settings.clone(),
        _ => panic!("a DQN campaign"),
    };
    assert_eq!(settings(&plain).robust, None);
    assert_eq!(
        settings(&robust).robust,
        Some(navfi_rl::gridworld::dqn::RobustTraining {
            ber: 0.01,
            clip: Some(0.5)
        })
    );
    // Another learning, another digest; without the key the stored settings are as before.
    assert_ne!(plain.digest(), robust.digest());
    assert!(!serde_json::to_string(&plain).unwrap().contains("robust"));
    for (given, said) in [
        (
            "{ ber = 0.7 }",
            "system.robust.ber = 0.7: must be in (0, 0.5]",
        ),
        (
            "{ ber = 0.0 }",
            "system.robust.ber = 0: must be in (0, 0.5]",
        ),
        (
            "{ ber = 0.01, clip = 0.0 }",
            "system.robust.clip = 0: must be positive",
        ),
        ("{ ber = 0.01, clip = 2.0 }", "largest magnitude (Q(1,0,7))"),
    ] {
        let (line, message) = error_at(&with(&format!("{dqn}robust = {given}\n{sweep}")));
        assert_eq!(line, 10, "{message}");
        assert!(message.contains(said), "{message}");
    }
    // A narrowed format's range bounds the clip: Q(1,-2,9) holds at most 0.248 in magnitude.
    let narrow = "agent = \"dqn\"\nformat = \"q1.-2.9\"\n";
    assert!(
        parse(&with(&format!(
            "{narrow}robust = {{ ber = 0.01, clip = 0.2 }}\n{sweep}"
        )))
        .is_ok()
    );
    let (line, message) = error_at(&with(&format!(
        "{narrow}robust = {{ ber = 0.01, clip = 0.25 }}\n{sweep}"
    )));
    assert_eq!(line, 11, "{message}");
    assert!(
        message.contains("largest magnitude (Q(1,-2,9))"),
        "{message}"
    );
    let (_, message) = error_at(&with(&format!(
        "agent = \"tabular\"\nrobust = {{ ber = 0.01 }}\n{sweep}"
    )));
    assert!(
        message.contains("system.robust: a DQN setting"),
        "{message}"
    );
}

#[test]
fn a_voltage_sweep_refuses_what_the_voltage_model_and_weak_cells_cannot_be() {
    let dqn = "agent = \"dqn\"\n\n[evaluation]\nstage = \"inference\"\n";
    let sweep = |body: &str| with(&format!("{dqn}\n[[sweep]]\n{body}\n"));
    let ok = parse(&sweep(
        "model = [\"stuck0\", \"stuck1\"]\nvoltage = [0.5, 0.6]\nchips = 2",
    ))
    .unwrap();
    let keys: Vec<&str> = ok.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "stuck0:voltage=0.5:chip=1",
            "stuck0:voltage=0.5:chip=2",
            "stuck0:voltage=0.6:chip=1",
            "stuck0:voltage=0.6:chip=2",
            "stuck1:voltage=0.5:chip=1",
            "stuck1:voltage=0.5:chip=2",
            "stuck1:voltage=0.6:chip=1",
            "stuck1:voltage=0.6:chip=2"
        ]
    );
    assert_eq!(ok.points[1].axes.chip, Some(2));
    for (body, said) in [
        (
            "model = \"stuck1\"\nvoltage = 0.45",
            "sweep.voltage: voltage 0.45 V is outside the voltage model's range [0.5, 1] V",
        ),
        (
            "model = \"stuck1\"\nvoltage = 1.1",
            "sweep.voltage: voltage 1.1 V is outside",
        ),
        (
            "model = \"stuck1\"\nvoltage = 0.6\nchips = 0",
            "sweep.chips: a chip count of 0 makes no points",
        ),
        (
            "model = \"stuck1\"\nvoltage = 0.6\nchip = [0, 1]",
            "sweep.chip: chips are numbered from 1",
        ),
        (
            "model = \"stuck1\"\nvoltage = 0.6\nchip = [1]\nchips = 2",
            "sweep.chips: give either chip",
        ),
        (
            "model = \"stuck1\"\nvoltage = []",
            "sweep.voltage: an empty list makes no points",
        ),
        (
            "model = \"stuck1\"\nber = 0.01\nvoltage = 0.6",
            "sweep.voltage: give one of ber, count and voltage",
        ),
        (
            "model = \"stuck1\"\nber = 0.01\nchips = 3",
            "sweep.chip: chips have weak cells at a supply voltage",
        ),
        (
            "model = \"flip\"\nvoltage = 0.6",
            "sweep.model: a chip's weak cells at low voltage are stuck",
        ),
        (
            "model = \"stuck0\"\nvoltage = 0.6\nmode = \"transient-m\"",
            "sweep.mode: a chip's weak cells fail on every read",
        ),
    ] {
        let (line, message) = error_at(&sweep(body));
        assert!(line >= 14, "{body}: line {line}: {message}");
        assert!(message.contains(said), "{body}: {message}");
    }
}
