//! Gymnasium campaigns with a stepper written here: navfi's own Grid World behind the
//! stepper's interface (one-hot states, reward 1 at the goal, -1 in hell) against navfi's
//! native Grid World campaign of the same model, map, seed and faults, record by record.
//! The Python driver's half (a real Gymnasium environment) is python/tests/test_gymnasium.py.

use navfi_lab::experiment::{EpisodeStepper, GymnasiumTrial};
use navfi_lab::{Campaign, RunOptions, Silent, Store, run, run_stepped};
use navfi_rl::{GridMap, GridWorld, Outcome};
use std::collections::BTreeMap;
use std::sync::Arc;

fn model() -> Vec<u8> {
    let path = format!(
        "{}/../navfi-nn/tests/onnx/grid.onnx",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(path).unwrap()
}

/// The sweep both campaigns run: transient-M flips and stuck-at bits in the weights,
/// transient-1 flips in the weights (a fresh draw every step) and in an activation (injected
/// after each pass writes it: dynamic), and the fault-free point.
const SWEEPS: &str = "[[sweep]]\nmodel = \"none\"\n\n[[sweep]]\nmodel = [\"flip\", \"stuck0\", \"stuck1\"]\nber = [0.01, 0.05]\nsite = \"*.weight\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.02\nmode = \"transient-1\"\nsite = [\"*.weight\", \"relu1\"]\n";

fn gymnasium_campaign(system: &str, evaluation: &str) -> Result<Campaign, String> {
    let text = format!(
        "[campaign]\nname = \"grid behind gymnasium\"\nseed = 11\nrepetitions = 8\n\n[system]\nenv = \"gymnasium\"\nid = \"NavfiGrid-v0\"\npolicy = \"grid.onnx\"\nweight_format = \"q1.4.11\"\nactivation_format = \"q1.7.8\"\nobservation = {{ one_hot = true }}\nepisodes = 3\nstep_cap = 50\nsuccess = \"reward>0\"\nmetrics = [\"info:hell\"]\n{system}\n\n[evaluation]\n{evaluation}\n\n{SWEEPS}"
    );
    Campaign::parse(&text, "gym.toml", |_| Ok(model())).map_err(|e| e.to_string())
}

fn native_campaign() -> Campaign {
    let text = format!(
        "[campaign]\nname = \"grid native\"\nseed = 11\nrepetitions = 8\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\npolicy = \"grid.onnx\"\nformat = \"q1.4.11\"\nactivation_format = \"q1.7.8\"\neval_step_cap = 50\n\n[evaluation]\nstage = \"inference\"\nrollouts = 3\n\n{SWEEPS}"
    );
    Campaign::parse(&text, "native.toml", |_| Ok(model())).unwrap()
}

/// navfi's Grid World on the middle map behind the stepper's interface. Its reset seed is
/// unused (the world is deterministic) but must be asked for.
struct GridStepper {
    world: GridWorld,
}

impl GridStepper {
    fn new() -> Self {
        let text = navfi_rl::gridworld::SHIPPED_MAPS
            .iter()
            .find(|(name, _)| *name == "middle")
            .unwrap()
            .1;
        Self {
            world: GridWorld::new(GridMap::parse(text, "middle").unwrap()),
        }
    }
}

impl EpisodeStepper for GridStepper {
    fn run(&self, mut trial: GymnasiumTrial) -> Result<GymnasiumTrial, String> {
        let cells = self.world.map().len();
        for _ in 0..trial.episodes() {
            trial.start_episode()?;
            let mut state = self.world.start();
            let (mut total, mut terminated, mut hell) = (0.0, false, 0.0);
            for _ in 0..trial.step_cap() {
                let mut one_hot = vec![0.0f32; cells];
                one_hot[state] = 1.0;
                trial.decide(&one_hot)?;
                let action = trial.action().expect("argmax");
                let step = self.world.step(state, action);
                state = step.next as usize;
                match step.outcome {
                    Outcome::Goal => total += 1.0,
                    Outcome::Hell => {
                        total -= 1.0;
                        hell = 1.0;
                    }
                    Outcome::Continue => {}
                }
                if step.outcome != Outcome::Continue {
                    terminated = true;
                    break;
                }
            }
            let info = BTreeMap::from([("hell".to_string(), hell)]);
            trial.end_episode(total, terminated, false, info)?;
        }
        Ok(trial)
    }
}

fn options(threads: usize) -> RunOptions {
    RunOptions {
        threads,
        ..RunOptions::default()
    }
}

fn stepped(campaign: &Campaign, store: &mut Store, threads: usize) {
    let stepper: Arc<dyn EpisodeStepper> = Arc::new(GridStepper::new());
    run_stepped(
        campaign,
        store,
        &options(threads),
        &mut Silent,
        Some(stepper),
    )
    .unwrap();
}

/// The records without their wall times.
fn results(store: &Store) -> Vec<String> {
    store
        .records()
        .unwrap()
        .into_iter()
        .map(|mut r| {
            r.duration_us = 0;
            serde_json::to_string(&r).unwrap()
        })
        .collect()
}

#[test]
fn a_gymnasium_campaign_gives_the_native_grid_world_records_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let gym = gymnasium_campaign("", "").unwrap();
    let native = native_campaign();
    assert_eq!(gym.points.len(), native.points.len());
    let mut gym_store = Store::open(&dir.path().join("gym.sqlite"), &gym, false).unwrap();
    stepped(&gym, &mut gym_store, 2);
    let mut native_store = Store::open(&dir.path().join("native.sqlite"), &native, false).unwrap();
    run(&native, &mut native_store, &options(2), &mut Silent).unwrap();
    let (gym_records, native_records) = (
        gym_store.records().unwrap(),
        native_store.records().unwrap(),
    );
    assert_eq!(gym_records.len(), gym.points.len() * 8);
    let mut failures = 0;
    for (g, n) in gym_records.iter().zip(&native_records) {
        assert_eq!(
            (&g.point, g.repetition, g.seed),
            (&n.point, n.repetition, n.seed)
        );
        let same = (
            g.metrics.success,
            g.metrics.success_rate,
            g.metrics.steps_to_goal,
            g.metrics.steps,
            g.faults_applied,
            &g.faults_digest,
        );
        assert_eq!(
            same,
            (
                n.metrics.success,
                n.metrics.success_rate,
                n.metrics.steps_to_goal,
                n.metrics.steps,
                n.faults_applied,
                &n.faults_digest,
            ),
            "{} #{}",
            g.point,
            g.repetition
        );
        failures += (!g.metrics.success) as u32;
        // The return counts goals less hells; the info metric is the hells' fraction.
        let hells = g.metrics.info["hell"];
        let mean_return = g.metrics.mean_return.unwrap();
        assert!(
            (mean_return - (g.metrics.success_rate - hells)).abs() < 1e-12,
            "{g:?}"
        );
    }
    assert!(failures > 0, "BER 5% in the weights fails some trials");
    assert!(
        gym_records
            .iter()
            .filter(|r| r.point.contains("relu1"))
            .any(|r| r.faults_applied > 0),
        "dynamic flips in relu1 were injected"
    );
}

#[test]
fn a_gymnasium_store_is_the_same_on_any_worker_count_and_golden_twins_classify() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = gymnasium_campaign(
        "",
        "golden = true\nmitigation = [\"none\", \"range-guard\"]",
    )
    .unwrap();
    let mut one = Store::open(&dir.path().join("one.sqlite"), &campaign, false).unwrap();
    stepped(&campaign, &mut one, 1);
    let mut two = Store::open(&dir.path().join("two.sqlite"), &campaign, false).unwrap();
    stepped(&campaign, &mut two, 2);
    assert_eq!(results(&one), results(&two));
    let records = one.records().unwrap();
    for r in &records {
        let golden = r.metrics.golden.as_ref().unwrap();
        if r.point.starts_with("none") {
            assert_eq!(
                golden.class,
                navfi_lab::record::OutcomeClass::Masked,
                "{r:?}"
            );
            assert_eq!(golden.first_divergence, None);
            assert_eq!(r.metrics.steps_to_goal, Some(8));
        }
        if !r.metrics.success {
            assert!(
                matches!(
                    golden.class,
                    navfi_lab::record::OutcomeClass::Failed
                        | navfi_lab::record::OutcomeClass::Crashed
                ),
                "a failed trial parted from its twin: {r:?}"
            );
        }
        if r.point.contains("range-guard") {
            assert!(r.metrics.alarms.is_some(), "{r:?}");
        }
    }
    // The guard flags what the faults pushed out of the fault-free range.
    assert!(
        records
            .iter()
            .any(|r| r.metrics.alarms.is_some_and(|a| a > 0))
    );
    // Summaries: the return by bootstrap, the info metric by t; the report shows both.
    let summaries = one.summaries().unwrap();
    let none = summaries.iter().find(|s| s.key == "none").unwrap();
    let mean_return = none.mean_return.unwrap();
    assert_eq!(
        (mean_return.estimate, mean_return.low, mean_return.high),
        (1.0, 1.0, 1.0)
    );
    assert_eq!(none.info["hell"].estimate, 0.0);
    navfi_lab::report::write_report(&one, &dir.path().join("report")).unwrap();
    let html = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(
        html.contains("mean return / episode") && html.contains("info:hell / episode"),
        "{html}"
    );
    assert!(html.contains("Gymnasium NavfiGrid-v0"));
}

#[test]
fn a_gymnasium_campaign_without_a_stepper_says_to_run_it_from_python() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = gymnasium_campaign("", "").unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &campaign, false).unwrap();
    let error = run(&campaign, &mut store, &options(1), &mut Silent).unwrap_err();
    assert!(error.to_string().contains("python -m navfi run"), "{error}");
    assert!(error.is_input_error());
    assert_eq!(store.count().unwrap(), 0);
}

#[test]
fn a_stepper_that_skips_an_episode_fails_the_run_and_stores_nothing_of_it() {
    struct Lazy;
    impl EpisodeStepper for Lazy {
        fn run(&self, trial: GymnasiumTrial) -> Result<GymnasiumTrial, String> {
            Ok(trial)
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let campaign = gymnasium_campaign("", "").unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &campaign, false).unwrap();
    let error = run_stepped(
        &campaign,
        &mut store,
        &options(1),
        &mut Silent,
        Some(Arc::new(Lazy)),
    )
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("ended 0 of the trial's 3 episodes"),
        "{error}"
    );
    assert_eq!(store.count().unwrap(), 0);
}

#[test]
fn a_gymnasium_system_refuses_what_it_cannot_honour_naming_the_key() {
    let cases = [
        ("map = \"middle\"", "", "system.map"),
        ("agent = \"dqn\"", "", "system.agent"),
        ("learning_rate = 0.1", "", "system.learning_rate"),
        ("action = \"sample\"", "", "system.action: `sample`"),
        ("wrappers = [\"ImgObsWrapper\"]", "", "system.wrappers"),
        ("module = \"mini grid\"", "", "system.module"),
        ("kwargs = { when = 1979-05-27 }", "", "system.kwargs"),
        ("", "stage = \"training\"", "evaluation.stage"),
        ("", "rollouts = 5", "evaluation.rollouts"),
        (
            "",
            "mitigation = \"adaptive-exploration\"",
            "evaluation.mitigation",
        ),
    ];
    for (system, evaluation, expected) in cases {
        let error = gymnasium_campaign(system, evaluation).unwrap_err();
        assert!(error.contains(expected), "{system} {evaluation}: {error}");
        assert!(error.starts_with("gym.toml:"), "{error}");
    }
    // Rules with a bad value, and keys every Gymnasium campaign needs.
    let text = |success: &str, more: &str| {
        format!(
            "[campaign]\nname = \"g\"\nseed = 1\nrepetitions = 1\n\n[system]\nenv = \"gymnasium\"\nid = \"X-v0\"\npolicy = \"grid.onnx\"\n{success}\n{more}\n\n[[sweep]]\nmodel = \"none\"\n"
        )
    };
    let parse = |t: String| {
        Campaign::parse(&t, "g.toml", |_| Ok(model()))
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    for (success, more, expected) in [
        (
            "success = \"reward>zero\"",
            "step_cap = 5",
            "not a finite number",
        ),
        ("success = \"won\"", "step_cap = 5", "is not a success rule"),
        ("success = \"reward>0\"", "", "system.step_cap"),
        ("", "step_cap = 5", "system.success"),
        (
            "success = \"terminated\"",
            "step_cap = 0",
            "system.step_cap: 0",
        ),
        (
            "success = \"terminated\"",
            "step_cap = 5\nmetrics = [\"crashed\"]",
            "system.metrics",
        ),
        (
            "success = \"terminated\"",
            "step_cap = 5\nobservation = { transpose = \"chw-hwc\" }",
            "system.observation.transpose",
        ),
        (
            "success = \"terminated\"",
            "step_cap = 5\nobservation = { std = [1.0, 0.0] }",
            "system.observation.std",
        ),
    ] {
        let error = parse(text(success, more)).unwrap_err();
        assert!(error.contains(expected), "{success} {more}: {error}");
    }
    assert!(parse(text("success = \"not info:crashed\"", "step_cap = 5")).is_ok());
}

#[test]
fn success_rules_read_back_as_written() {
    use navfi_lab::campaign::gymnasium::{EpisodeEnd, SuccessRule};
    let end = |episode_return: f64, terminated: bool, crashed: Option<f64>| EpisodeEnd {
        episode_return,
        length: 3,
        terminated,
        truncated: !terminated,
        info: crashed
            .map(|c| ("crashed".to_string(), c))
            .into_iter()
            .collect(),
    };
    let rule = |text: &str| text.parse::<SuccessRule>().unwrap();
    assert!(rule("reward>0").holds(&end(0.5, true, None)));
    assert!(!rule("reward>0").holds(&end(0.0, true, None)));
    assert!(rule("return>=0").holds(&end(0.0, true, None)));
    assert!(rule("reward <= -1").holds(&end(-1.0, true, None)));
    assert!(rule("terminated").holds(&end(0.0, true, None)));
    assert!(rule("truncated").holds(&end(0.0, false, None)));
    assert!(rule("not info:crashed").holds(&end(0.0, false, Some(0.0))));
    assert!(rule("not info:crashed").holds(&end(0.0, false, None)));
    assert!(!rule("not info:crashed").holds(&end(0.0, false, Some(1.0))));
    assert!(rule("info:crashed").holds(&end(0.0, false, Some(1.0))));
    for text in [
        "reward>0",
        "reward>=-1.5",
        "terminated",
        "not info:crashed",
        "info:is_success",
    ] {
        assert_eq!(rule(text).to_string(), text);
    }
    assert_eq!(rule("return < 2").to_string(), "reward<2");
}
