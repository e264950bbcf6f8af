//! The `navfi` binary as a user runs it: output, JSON shape, exit codes.

use serde_json::Value;
use std::process::{Command, Output};

fn navfi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_navfi"))
        .args(args)
        .output()
        .expect("run navfi")
}

/// Runs navfi, asserting it succeeded (its stderr in the failure message).
fn succeeds(args: &[&str]) -> Output {
    let out = navfi(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn json(args: &[&str]) -> Value {
    serde_json::from_slice(&succeeds(args).stdout).expect("JSON on stdout")
}

#[test]
fn formats_json_lists_every_builtin_with_range_and_resolution() {
    let list = json(&["formats", "--json"]);
    let list = list.as_array().unwrap();
    let names: Vec<&str> = list.iter().map(|f| f["format"].as_str().unwrap()).collect();
    for name in [
        "Q(1,0,7)",
        "Q(1,4,11)",
        "Q(1,7,8)",
        "Q(1,10,5)",
        "fp32",
        "fp16",
        "bf16",
    ] {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    let q = list.iter().find(|f| f["format"] == "Q(1,7,8)").unwrap();
    assert_eq!(q["bits"], 16);
    assert_eq!(q["min"], -128.0);
    assert_eq!(q["max"], 128.0 - 1.0 / 256.0);
    assert_eq!(q["resolution"], 1.0 / 256.0);
}

#[test]
fn bits_json_gives_word_fields_and_decoded_value() {
    let rows = json(&["bits", "q1.4.11", "0.7", "-3.25", "100", "--json"]);
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["format"], "Q(1,4,11)");
    assert_eq!(rows[0]["value"], 0.7);
    assert_eq!(rows[0]["word"], "0x059A"); // round(0.7 * 2048) = 1434
    assert_eq!(rows[0]["decoded"], 1434.0 / 2048.0);
    assert_eq!(rows[1]["word"], "0xE600");
    assert_eq!(rows[1]["fields"]["sign"], "1");
    assert_eq!(rows[1]["fields"]["integer"], "1100");
    assert_eq!(rows[1]["binary"], "1_1100_11000000000");
    assert_eq!(rows[2]["saturated"], true);
    assert_eq!(rows[2]["word"], "0x7FFF");
}

#[test]
fn bits_keeps_float_specials_and_decodes_words() {
    let rows = json(&["bits", "fp16", "--json", "--", "nan", "-inf"]);
    assert_eq!(rows[0]["decoded"], "nan");
    assert_eq!(rows[1]["word"], "0xFC00");
    assert_eq!(rows[1]["decoded"], "-inf");
    let rows = json(&[
        "bits",
        "Q(1,0,7)",
        "--words",
        "0x80",
        "0b01000000",
        "--json",
    ]);
    assert_eq!(rows[0]["decoded"], -1.0);
    assert_eq!(rows[1]["decoded"], 0.5);
}

#[test]
fn text_output_is_one_line_per_value() {
    let out = navfi(&["bits", "bf16", "1", "-2.5"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 2);
    assert!(text.contains("0x3F80"), "{text}");
    assert!(text.contains("0xC020"), "{text}");
}

#[test]
fn usage_and_input_errors_exit_2_naming_the_argument() {
    for (args, needle) in [
        (&["bits", "q9.9", "1"][..], "q9.9"),
        (&["bits", "fp8", "1"][..], "fp8"),
        (&["bits", "q1.0.7", "abc"][..], "abc"),
        (&["bits", "q1.0.7", "--words", "0x100"][..], "0x100"),
        (&["bits", "q1.0.7"][..], "VALUES"),
        (&["formats", "--colour"][..], "--colour"),
        (&["frobnicate"][..], "frobnicate"),
    ] {
        let out = navfi(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} wrote to stdout");
    }
}

#[test]
fn gridworld_train_json_reports_the_run_and_its_settings() {
    let report = json(&[
        "gridworld",
        "train",
        "--map",
        "middle",
        "--seed",
        "0",
        "--json",
    ]);
    assert_eq!(report["success"], true);
    assert_eq!(report["steps_to_goal"], 8);
    let path = report["path"].as_array().unwrap();
    assert_eq!(path.first().unwrap(), &serde_json::json!([0, 0]));
    assert_eq!(path.last().unwrap(), &serde_json::json!([4, 4]));
    assert_eq!(path.len(), 9);
    // Steady exploitation (the paper's T) starts no later than the policy converges for good.
    let steady = report["training"]["steady_from_episode"].as_u64().unwrap();
    assert!(steady <= report["training"]["converged_at_episode"].as_u64().unwrap());
    assert_eq!(report["faults_applied"], 0);
    let settings = &report["settings"];
    assert_eq!(settings["format"], "Q(1,0,7)");
    assert_eq!(settings["rounding"], "stochastic");
    assert_eq!(settings["episodes"], 1000);
    assert_eq!(settings["hell_cells"], 4);
    assert!(
        report["bit_statistics"]["zero_to_one_ratio"]
            .as_f64()
            .unwrap()
            > 1.0
    );
}

#[test]
fn gridworld_train_with_faults_is_reproducible_and_counts_them() {
    let args = [
        "gridworld",
        "train",
        "--map",
        "middle",
        "--seed",
        "7",
        "--json",
        "--fault",
        "flip:ber=0.01:episode=900",
        "--fault",
        "stuck1:count=3",
    ];
    let first = json(&args);
    assert_eq!(first, json(&args));
    let faults = first["faults_applied"].as_u64().unwrap();
    assert!((3..100).contains(&faults), "{faults}");
    assert_eq!(first["training"]["first_fault_episode"], 0);
    assert_eq!(first["settings"]["faults"][0], "flip:ber=0.01:episode=900");
}

#[test]
fn gridworld_curve_is_written_whole() {
    let dir = std::env::temp_dir().join(format!("navfi-curve-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let curve = dir.join("curve.csv");
    succeeds(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--episodes",
        "200",
        "--curve",
        curve.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&curve).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "episode,cumulative_reward,greedy_success");
    assert_eq!(lines.len(), 201);
    assert!(lines[200].starts_with("199,"));
    let leftovers = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(leftovers, 1, "no temporary file left behind");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gridworld_bad_input_exits_2_naming_the_place() {
    let dir = std::env::temp_dir().join(format!("navfi-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "S..\n.Q.\n..G\n").unwrap();
    let bad = bad.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["gridworld", "train", "--map", bad],
            format!("{bad}:2:2"),
        ),
        (
            vec!["gridworld", "train", "--map", "nowhere.txt"],
            "nowhere.txt".to_string(),
        ),
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "low",
                "--fault",
                "flip:ber=0.1:when=now",
            ],
            "when".to_string(),
        ),
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "low",
                "--fault",
                "flip:count=1:bits=exponent",
            ],
            "exponent".to_string(),
        ),
        (
            vec!["gridworld", "train", "--map", "low", "--learning-rate", "2"],
            "learning_rate".to_string(),
        ),
    ] {
        let out = navfi(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(&needle), "{args:?}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_gridworld_gives_the_same_results_on_one_and_two_threads() {
    let one = json(&[
        "bench",
        "gridworld",
        "--trials",
        "24",
        "--threads",
        "1",
        "--json",
    ]);
    let two = json(&[
        "bench",
        "gridworld",
        "--trials",
        "24",
        "--threads",
        "2",
        "--json",
    ]);
    assert_eq!(one["results_digest"], two["results_digest"]);
    assert_eq!(one["success_rate"], two["success_rate"]);
    assert!(one["trials_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(two["threads"], 2);
}

const SMALL_CAMPAIGN: &str = r#"
[campaign]
name = "cli-test"
seed = 3
repetitions = 4

[system]
env = "gridworld"
map = "low"
episodes = 200

[[sweep]]
model = "flip"
ber = 0.02
episode = 100

[[sweep]]
model = "none"
"#;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("navfi-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn plan_sizes_a_campaign_by_leveugle() {
    let out = navfi(&["plan", "--margin", "0.01"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("9604 trials"));
    let out = navfi(&["plan", "--margin", "0.01", "--population", "1600"]);
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("1372 trials"));
    assert_eq!(navfi(&["plan", "--margin", "2"]).status.code(), Some(2));
}

#[test]
fn run_export_and_report_a_campaign() {
    let dir = scratch("campaign");
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL_CAMPAIGN).unwrap();
    let store = dir.join("small.sqlite");
    let report = dir.join("report");
    let (file_s, store_s, report_s) = (
        file.to_str().unwrap(),
        store.to_str().unwrap(),
        report.to_str().unwrap(),
    );
    let out = succeeds(&["plan", file_s]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("trials: 8"));
    // The estimate for another repetition count, as `run --repetitions` would run it.
    let out = succeeds(&["plan", file_s, "--repetitions", "5"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("trials: 10 (5"));
    assert_eq!(
        navfi(&["plan", file_s, "--repetitions", "0"]).status.code(),
        Some(2)
    );
    succeeds(&[
        "run",
        file_s,
        "--store",
        store_s,
        "--threads",
        "2",
        "--report",
        report_s,
    ]);
    let trials = json(&["export", store_s, "--json"]);
    assert_eq!(trials.as_array().unwrap().len(), 8);
    assert_eq!(trials[0]["point"], "flip:ber=0.02:episode=100");
    let csv = navfi(&["export", store_s, "--csv"]);
    assert_eq!(String::from_utf8_lossy(&csv.stdout).lines().count(), 9);
    // CSV is the default.
    assert_eq!(navfi(&["export", store_s]).stdout, csv.stdout);
    assert!(report.join("index.html").exists());
    // Running again resumes: nothing to do, nothing duplicated.
    let out = navfi(&["run", file_s, "--store", store_s]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("0 trials run, 8 already"));
    // Another campaign into the same store is refused with exit 2, naming the trials it
    // holds and the flag that deletes them; the old --new-store deletes nothing.
    std::fs::write(&file, SMALL_CAMPAIGN.replace("seed = 3", "seed = 4")).unwrap();
    let out = navfi(&["run", file_s, "--store", store_s]);
    assert_eq!(out.status.code(), Some(2));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("--delete-store") && said.contains("its 8 trials"),
        "{said}"
    );
    let out = navfi(&["run", file_s, "--store", store_s, "--new-store"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--delete-store"));
    assert_eq!(
        json(&["export", store_s, "--json"])
            .as_array()
            .unwrap()
            .len(),
        8
    );
    assert!(
        navfi(&["run", file_s, "--store", store_s, "--delete-store"])
            .status
            .success()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_command_overwrites_its_input_or_a_file_that_is_not_a_store() {
    let dir = scratch("overwrite");
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL_CAMPAIGN).unwrap();
    let notes = dir.join("notes.txt");
    std::fs::write(&notes, "my notes\n").unwrap();
    let store = dir.join("small.sqlite");
    let (file_s, notes_s, store_s) = (
        file.to_str().unwrap(),
        notes.to_str().unwrap(),
        store.to_str().unwrap(),
    );
    // The campaign file as its own store, with or without --new-store, by another spelling.
    let dotted = dir.join(".").join("small.toml");
    for extra in [&[][..], &["--delete-store"][..]] {
        let mut run = vec!["run", file_s, "--store", dotted.to_str().unwrap()];
        run.extend_from_slice(extra);
        let out = navfi(&run);
        assert_eq!(out.status.code(), Some(2), "{run:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("campaign file this command reads"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(std::fs::read_to_string(&file).unwrap(), SMALL_CAMPAIGN);
    }
    // --delete-store deletes a navfi store only: another file is refused and left whole.
    let out = navfi(&["run", file_s, "--store", notes_s, "--delete-store"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a navfi store"));
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes\n");
    // An export over its own store is refused; the store stays.
    assert!(navfi(&["run", file_s, "--store", store_s]).status.success());
    let before = json(&["export", store_s, "--json"]);
    let out = navfi(&["export", store_s, "--csv", "-o", store_s]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("store file this command reads"));
    assert_eq!(json(&["export", store_s, "--json"]), before);
    // A merge into one of its inputs is refused.
    let out = navfi(&["merge", store_s, store_s]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(json(&["export", store_s, "--json"]), before);
    // An output that is an input by another name: a hard link, a symbolic link, `..`.
    let linked = dir.join("linked.sqlite");
    std::fs::hard_link(&store, &linked).unwrap();
    let out = navfi(&["export", store_s, "--json", "-o", linked.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    // A report into the folder that holds the store, as index.html, a figure's name or any
    // other: refused, and the store is whole.
    let report = dir.join("report");
    std::fs::create_dir(&report).unwrap();
    std::fs::hard_link(&store, report.join("index.html")).unwrap();
    for (given, folder) in [
        (report.join("index.html"), report.clone()),
        (store.clone(), report.clone()),
        (store.clone(), report.join("..").join("report")),
        (store.clone(), store.clone()),
    ] {
        let out = navfi(&[
            "report",
            given.to_str().unwrap(),
            "-o",
            folder.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{given:?} -o {folder:?}");
        assert_eq!(json(&["export", store_s, "--json"]), before);
    }
    let symlinked = dir.join("symlinked");
    std::fs::create_dir(&symlinked).unwrap();
    std::os::unix::fs::symlink(&file, symlinked.join("settings.csv")).unwrap();
    let out = navfi(&[
        "report",
        store_s,
        "--campaign",
        file_s,
        "-o",
        symlinked.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), SMALL_CAMPAIGN);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bits_says_what_nan_becomes_in_fixed_point() {
    let rows = json(&["bits", "q1.4.11", "--json", "--", "nan", "inf", "0.5"]);
    assert_eq!(rows[0]["word"], "0x0000");
    assert!(
        rows[0]["note"]
            .as_str()
            .unwrap()
            .contains("NaN has no fixed-point word")
    );
    assert_eq!(
        (rows[1]["saturated"].clone(), rows[1]["word"].clone()),
        (true.into(), "0x7FFF".into())
    );
    assert!(rows[2].get("note").is_none());
}

#[test]
fn the_fault_grammar_is_one_command_away_and_errors_point_to_it() {
    let out = navfi(&["faults"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for key in [
        "MODEL",
        "ber=P",
        "count=N",
        "bits=",
        "site=",
        "mode=",
        "episode=K",
        "step=every",
    ] {
        assert!(text.contains(key), "{key}: {text}");
    }
    let out = navfi(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--fault",
        "zap:ber=0.1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("navfi faults"));
}

#[test]
fn what_would_do_nothing_or_too_much_is_refused_before_any_work() {
    let dir = scratch("limits");
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL_CAMPAIGN).unwrap();
    let store = dir.join("small.sqlite");
    let (file_s, store_s) = (file.to_str().unwrap(), store.to_str().unwrap());
    for (args, why) in [
        (
            vec!["run", file_s, "--store", store_s, "--threads", "0"],
            "--threads 0",
        ),
        (
            vec!["run", file_s, "--store", store_s, "--threads", "100000"],
            "MAX_THREADS",
        ),
        (
            vec![
                "run",
                file_s,
                "--store",
                store_s,
                "--repetitions",
                "10000000000",
            ],
            "MAX_TRIALS",
        ),
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "middle",
                "--episodes",
                "100",
                "--fault",
                "flip:ber=0.01:episode=5000",
            ],
            "episode 5000 is past the run",
        ),
        (
            vec!["gridworld", "train", "--map", "low", "--rollouts", "0"],
            "rollouts",
        ),
        (
            vec!["drone", "fly", "--map", "long", "--episodes", "0"],
            "--episodes",
        ),
        // Counts that would allocate up front, refused before any work.
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "low",
                "--rollouts",
                "4294967295",
            ],
            "MAX_ROLLOUTS",
        ),
        (
            vec!["drone", "fly", "--map", "long", "--episodes", "4294967295"],
            "MAX_ROLLOUTS",
        ),
        (
            vec!["gridworld", "train", "--map", "low", "--episodes", "0"],
            "MAX_EPISODES",
        ),
        // Faults timed where no run of these settings reaches: refused, not dropped.
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "middle",
                "--eval-fault",
                "flip:ber=0.05:step=100000",
            ],
            "step 100000 is past the run",
        ),
        (
            vec![
                "gridworld",
                "train",
                "--map",
                "middle",
                "--eval-fault",
                "flip:ber=0.05:episode=3",
            ],
            "episode=K times a training fault",
        ),
        (
            vec![
                "drone",
                "fly",
                "--map",
                "long",
                "--policy",
                concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/drone-long.navfi"),
                "--cap",
                "5",
                "--fault",
                "flip:ber=0.001:step=100",
            ],
            "step 100 is past the run",
        ),
        (vec!["bench", "render", "--threads", "0"], "--threads 0"),
        (
            vec![
                "plan",
                concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/../../campaigns/quickstart.toml"
                ),
                "--threads",
                "100000",
            ],
            "--threads 100000",
        ),
        // An output that cannot be written is found before the training, not after it.
        (
            vec![
                "drone",
                "train",
                "--map",
                "long",
                "--checkpoint",
                "/tmp/navfi-never-made",
                "-o",
                "/nonexistent-folder/p.navfi",
            ],
            "does not exist",
        ),
        (
            vec![
                "drone",
                "train",
                "--map",
                "long",
                "--threads",
                "0",
                "--checkpoint",
                "/tmp/navfi-never",
                "-o",
                "/tmp/navfi-never.navfi",
            ],
            "--threads 0",
        ),
        (
            vec![
                "drone",
                "render",
                "--map",
                "long",
                "--scale",
                "0",
                "-o",
                "/tmp/navfi-never.png",
            ],
            "--scale 0",
        ),
    ] {
        let out = navfi(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(why), "{args:?}: {stderr}");
        assert!(!store.exists(), "{args:?} left a store");
        assert!(
            !std::path::Path::new("/tmp/navfi-never-made").exists(),
            "{args:?} made its checkpoint folder"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_campaign_exits_2_naming_file_line_and_key_and_creates_no_store() {
    let dir = scratch("bad-campaign");
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        SMALL_CAMPAIGN.replace("episodes = 200", "episodes = 200\ncolour = \"red\""),
    )
    .unwrap();
    let store = dir.join("bad.sqlite");
    let out = navfi(&[
        "run",
        file.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{}:11:", file.display())),
        "{stderr}"
    );
    assert!(stderr.contains("colour"), "{stderr}");
    assert!(!store.exists());
    assert_eq!(
        navfi(&["report", store.to_str().unwrap()]).status.code(),
        Some(2)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn drone_render_and_map_write_pngs_and_refuse_bad_poses() {
    let dir = scratch("drone");
    let (frame, depth, map) = (
        dir.join("frame.png"),
        dir.join("depth.png"),
        dir.join("map.png"),
    );
    succeeds(&[
        "drone",
        "render",
        "--map",
        "vanleer",
        "--spawn",
        "1",
        "--scale",
        "1",
        "-o",
        frame.to_str().unwrap(),
        "--depth",
        depth.to_str().unwrap(),
    ]);
    for path in [&frame, &depth] {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // IHDR width and height: 103 x 103 at scale 1.
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 103);
    }
    assert!(
        navfi(&["drone", "map", "--map", "long", "-o", map.to_str().unwrap()])
            .status
            .success()
    );
    assert_eq!(
        u32::from_be_bytes(std::fs::read(&map).unwrap()[16..20].try_into().unwrap()),
        800,
        "40 m at 20 pixels a metre"
    );
    for (args, needle) in [
        (
            vec!["drone", "render", "--map", "mars", "-o", "x.png"],
            "mars",
        ),
        (
            vec![
                "drone",
                "render",
                "--map",
                "long",
                "--pose",
                "10,5,1.5,0",
                "-o",
                "x.png",
            ],
            "inside geometry",
        ),
        (
            vec![
                "drone", "render", "--map", "long", "--pose", "1,2", "-o", "x.png",
            ],
            "four numbers",
        ),
    ] {
        let out = navfi(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(needle),
            "{args:?}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn drone_train_resumes_from_its_checkpoint_and_fly_reads_the_policy() {
    let dir = scratch("drone-train");
    let (checkpoint, policy) = (dir.join("run"), dir.join("policy.navfi"));
    let train_in = |checkpoint: &std::path::Path, iterations: &str, policy: &std::path::Path| {
        navfi(&[
            "drone",
            "finetune",
            "--policy",
            dir.join("start.navfi").to_str().unwrap(),
            "--map",
            "vanleer",
            "--iterations",
            iterations,
            "--checkpoint-every",
            "20",
            "--warmup",
            "10",
            "--ramp-end",
            "30",
            "--checkpoint",
            checkpoint.to_str().unwrap(),
            "-o",
            policy.to_str().unwrap(),
        ])
    };
    let train = |policy: &std::path::Path| train_in(&checkpoint, "40", policy);
    // Offline runs: the starting policy (12 iterations, no learning step: fewer transitions
    // than a batch of 32), and 40 iterations (9 learning steps) on one thread and on three,
    // which must write the same bits.
    let offline = |iterations: &str, threads: &str, name: &str| {
        succeeds(&[
            "drone",
            "train",
            "--map",
            "vanleer",
            "--iterations",
            iterations,
            "--warmup",
            "8",
            "--ramp-end",
            "20",
            "--threads",
            threads,
            "--checkpoint",
            dir.join(format!("offline-{name}")).to_str().unwrap(),
            "-o",
            dir.join(name).to_str().unwrap(),
        ]);
        std::fs::read(dir.join(name)).unwrap()
    };
    offline("12", "1", "start.navfi");
    assert_eq!(
        offline("40", "1", "learned.navfi"),
        offline("40", "3", "threaded.navfi")
    );
    let first = train(&policy);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(checkpoint.join("checkpoint.navfi").exists());
    assert!(
        std::fs::read(&policy)
            .unwrap()
            .starts_with(b"NAVFI-POLICY 2\n"),
        "a trained policy stores its guard profile"
    );
    assert!(checkpoint.join("episodes.csv").exists());
    // Run again: it finds the finished checkpoint and writes the same policy.
    let again = dir.join("again.navfi");
    let second = train(&again);
    assert!(
        String::from_utf8_lossy(&second.stderr).contains("resuming from"),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    assert_eq!(
        std::fs::read(&policy).unwrap(),
        std::fs::read(&again).unwrap()
    );
    // `filters` measures the offline run against its own initialisation, and the
    // fine-tuned policy's frozen convolutions against the same one, given its seed.
    let start = dir.join("start.navfi");
    let filters = |policy: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "drone",
            "filters",
            "--policy",
            policy.to_str().unwrap(),
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&args)
    };
    let offline = filters(&start, &[]);
    let layer = |report: &Value, site: &str| {
        report["layers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["site"] == site)
            .unwrap()
            .clone()
    };
    let distance = |report: &Value| {
        layer(report, "conv1.weights")["relative_distance"]
            .as_f64()
            .unwrap()
    };
    // 12 iterations make no learning step (fewer transitions than a batch): the policy is
    // its initialisation, and another seed's draws are about sqrt(2) away.
    assert_eq!(distance(&offline), 0.0);
    let other = distance(&filters(&start, &["--init-seed", "1"]));
    assert!((other - 2f64.sqrt()).abs() < 0.05, "{other}");
    let pictures = (dir.join("conv1.png"), dir.join("change.png"));
    let tuned = filters(
        &policy,
        &[
            "--init-seed",
            "0",
            "-o",
            pictures.0.to_str().unwrap(),
            "--change",
            pictures.1.to_str().unwrap(),
        ],
    );
    assert_eq!(
        layer(&tuned, "conv2.weights"),
        layer(&offline, "conv2.weights"),
        "frozen"
    );
    assert_ne!(
        layer(&tuned, "fc1.weights"),
        layer(&offline, "fc1.weights"),
        "fine-tuned"
    );
    for png in [&pictures.0, &pictures.1] {
        assert_eq!(&std::fs::read(png).unwrap()[1..4], b"PNG");
    }
    let refused = navfi(&["drone", "filters", "--policy", policy.to_str().unwrap()]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--init-seed"));
    let p = policy.to_str().unwrap();
    for args in [
        vec![
            "drone",
            "filters",
            "--policy",
            p,
            "--init-seed",
            "0",
            "-o",
            p,
        ],
        vec!["drone", "map", "--map", "vanleer", "--policy", p, "-o", p],
    ] {
        let out = navfi(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("write elsewhere"));
    }
    assert!(
        std::fs::read(&policy).unwrap().starts_with(b"NAVFI-POLICY"),
        "intact"
    );
    // A run of 20 iterations extended to 40 is the run of 40; a length below the
    // checkpoint's is refused.
    let (short, extended) = (dir.join("short"), dir.join("extended.navfi"));
    assert!(
        train_in(&short, "20", &dir.join("twenty.navfi"))
            .status
            .success()
    );
    let longer = train_in(&short, "40", &extended);
    assert!(
        longer.status.success(),
        "{}",
        String::from_utf8_lossy(&longer.stderr)
    );
    assert_eq!(
        std::fs::read(&policy).unwrap(),
        std::fs::read(&extended).unwrap()
    );
    let below = train_in(&short, "30", &dir.join("thirty.navfi"));
    assert_eq!(below.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&below.stderr).contains("below the iterations already done"),
        "{}",
        String::from_utf8_lossy(&below.stderr)
    );
    // Two short flights of the policy, with `extra` arguments.
    let fly = |extra: &[&str]| {
        let mut args = vec![
            "drone",
            "fly",
            "--map",
            "vanleer",
            "--policy",
            policy.to_str().unwrap(),
            "--episodes",
            "2",
            "--cap",
            "30",
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&args)
    };
    let report = fly(&[]);
    for key in ["msf", "msf_low", "msf_high", "capped_fraction"] {
        assert!(report[key].is_number(), "{key}: {report}");
    }
    assert_eq!(report["faults_applied"], 0);
    // Static faults strike a fresh copy of the network before each flight.
    let faulty = fly(&["--fault", "stuck1:count=7:site=fc2.weights"]);
    assert_eq!(faulty["faults_applied"], 14, "{faulty}");
    // The guard reads the stored profile and flags integer-bit flips in small weights.
    let guarded = fly(&[
        "--fault",
        "flip:count=50:bits=integer:site=fc2.weights",
        "--guard",
        "zero",
    ]);
    assert!(guarded["alarms"].as_u64().unwrap() > 0, "{guarded}");
    assert_eq!(guarded["guard_compares"], "integer-bits");
    // Flips below the binary point leave every integer part as it was: the whole-value
    // guard sees them, the paper's only through what they do downstream.
    let below = |compares: &str| {
        fly(&[
            "--fault",
            "flip:count=50:bits=fraction:site=fc2.weights",
            "--guard",
            "zero",
            "--guard-compares",
            compares,
        ])
    };
    let (integer_bits, whole) = (below("integer-bits"), below("whole-value"));
    assert_eq!(whole["guard_compares"], "whole-value");
    assert!(
        whole["alarms"].as_u64().unwrap() > integer_bits["alarms"].as_u64().unwrap(),
        "{whole} {integer_bits}"
    );
    for (fault, policy, why) in [
        (
            "flip:count=1:site=fc3.*",
            policy.to_str().unwrap(),
            "matches none",
        ),
        ("flip:count=1", "random", "no memory"),
    ] {
        let out = navfi(&[
            "drone", "fly", "--map", "vanleer", "--policy", policy, "--fault", fault,
        ]);
        assert_eq!(out.status.code(), Some(2), "{fault}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(why), "{stderr}");
    }
    // A corrupt policy file is an input error naming the file.
    let mut bytes = std::fs::read(&policy).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    let corrupt = dir.join("corrupt.navfi");
    std::fs::write(&corrupt, &bytes).unwrap();
    let out = navfi(&[
        "drone",
        "fly",
        "--map",
        "vanleer",
        "--policy",
        corrupt.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("corrupt.navfi") && stderr.contains("checksum"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn slurm_writes_the_jobs_of_a_sharded_campaign_and_status_reads_them() {
    let dir = scratch("slurm");
    let campaign = dir.join("c.toml");
    std::fs::write(
        &campaign,
        "[campaign]\nname = \"c\"\nseed = 1\nrepetitions = 10\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 50\n[[sweep]]\nmodel = \"flip\"\nber = [0.01, 0.02]\n",
    )
    .unwrap();
    let campaign = campaign.to_str().unwrap();
    let folder = dir.join("jobs");
    let folder_text = folder.to_str().unwrap();
    let args = |extra: &[&str]| -> Vec<String> {
        let mut all = vec!["slurm", campaign, "--dir", folder_text];
        all.extend_from_slice(extra);
        if !extra.iter().any(|a| a.starts_with("--time")) {
            all.extend_from_slice(&["--time", "00:20:00"]);
        }
        all.into_iter().map(String::from).collect()
    };
    let run = |args: Vec<String>| navfi(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let out = run(args(&["--shards", "3"]));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("20 trials in 3 shards (0 complete, 3 to run)"),
        "{text}"
    );
    assert!(text.contains("sbatch --parsable"), "{text}");
    let array = std::fs::read_to_string(folder.join("array.sh")).unwrap();
    assert!(array.contains("#SBATCH --array=0-2\n") && array.contains("#SBATCH --time=00:20:00\n"));
    assert!(folder.join("merge.sh").exists() && folder.join("logs").is_dir());
    // Status from the stores alone: nothing run yet.
    let status = navfi(&["status", folder_text, "--json"]);
    let status: Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(status["trials"], 20);
    assert_eq!(status["stored"], 0);
    assert_eq!(status["shards"][1]["progress"], "missing");
    // Shard 1 run by hand: it is complete, and the scripts then hold shards 0 and 2 only.
    let store = folder.join("shard-1.sqlite");
    succeeds(&[
        "run",
        campaign,
        "--shard",
        "1/3",
        "--store",
        store.to_str().unwrap(),
    ]);
    let status: Value =
        serde_json::from_slice(&navfi(&["status", folder_text, "--json"]).stdout).unwrap();
    assert_eq!(status["shards"][1]["progress"], "complete");
    assert_eq!(status["stored"], status["shards"][1]["expected"]);
    let out = run(args(&["--shards", "3"]));
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("(1 complete, 2 to run)"));
    let array = std::fs::read_to_string(folder.join("array.sh")).unwrap();
    assert!(array.contains("#SBATCH --array=0,2\n"), "{array}");
    // Input errors exit 2, naming what is wrong: another sharding of the folder, a bad time,
    // a folder #SBATCH cannot hold, no shards.
    for (extra, says) in [
        (vec!["--shards", "4"], "in 3 shards"),
        (
            vec!["--shards", "3", "--mem", "1G", "--time=2h"],
            "--time 2h",
        ),
        (vec!["--shards", "0"], "--shards 0"),
    ] {
        let out = run(args(&extra));
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let error = String::from_utf8_lossy(&out.stderr);
        assert!(error.contains(says), "{extra:?}: {error}");
    }
    let spaced = dir.join("a b");
    let out = navfi(&[
        "slurm",
        campaign,
        "--shards",
        "2",
        "--dir",
        spaced.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!spaced.exists());
    let out = navfi(&["status", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("navfi-slurm.json"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sites_lists_a_drone_policys_parameters_inference_buffers_and_guard() {
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/drone-long.navfi");
    let sites = json(&["sites", policy, "--json"]);
    let sites = sites.as_array().unwrap();
    let kind = |k: &str| sites.iter().filter(|s| s["kind"] == k).count();
    // conv1..3 and fc1..2, weights and bias; input, three activations, two pools, fc1, output.
    assert_eq!((kind("parameter"), kind("inference")), (10, 8));
    assert_eq!(kind("guard"), 18, "a profile buffer a site");
    assert_eq!(sites[0]["name"], "conv1.weights");
    assert_eq!(sites[0]["shape"], serde_json::json!([96, 3, 7, 7]));
    let pool = sites.iter().find(|s| s["name"] == "pool1.output").unwrap();
    assert_eq!(pool["shape"], serde_json::json!([96, 12, 12]));
    assert_eq!(pool["words"], 96 * 12 * 12);
    assert_eq!(pool["format"], "Q(1,7,8)");
}

#[test]
fn sites_lists_an_onnx_models_tensors_and_refuses_unknown_operators() {
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/../navfi-nn/tests/onnx/");
    let sites = json(&["sites", &format!("{fixtures}mlp.onnx"), "--json"]);
    let sites = sites.as_array().unwrap();
    let names: Vec<&str> = sites.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "fc1.weight",
            "fc1.bias",
            "fc2.weight",
            "fc2.bias",
            "obs",
            "fc1",
            "relu1",
            "q"
        ]
    );
    assert_eq!(sites[0]["shape"], serde_json::json!([16, 6]));
    assert_eq!(sites[0]["words"], 96);
    assert_eq!(sites[0]["format"], "Q(1,4,11)");
    assert_eq!(sites[4]["kind"], "inference");
    assert_eq!(sites[4]["format"], "Q(1,7,8)");
    let out = navfi(&["sites", &format!("{fixtures}unsupported.onnx")]);
    assert_eq!(out.status.code(), Some(2));
    let error = String::from_utf8_lossy(&out.stderr);
    assert!(error.contains("\"Erf\", \"Selu\""), "{error}");
}

#[test]
fn an_onnx_policy_built_outside_navfi_flies_the_drone_under_faults() {
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../navfi-nn/tests/onnx/drone.onnx"
    );
    let fly = |extra: &[&str]| {
        let mut args = vec![
            "drone",
            "fly",
            "--map",
            "vanleer",
            "--policy",
            model,
            "--episodes",
            "2",
            "--cap",
            "60",
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&args)
    };
    let clean = fly(&[]);
    assert_eq!(clean["faults_applied"], 0);
    assert!(clean["mean_safe_flight"].as_f64().unwrap() > 0.0);
    let faulted = fly(&["--fault", "flip:ber=1e-3:site=*.weight"]);
    assert!(
        faulted["faults_applied"].as_u64().unwrap() > 100,
        "{faulted}"
    );
    assert_eq!(fly(&["--fault", "flip:ber=1e-3:site=*.weight"]), faulted);
    // The formats pass through to the sites.
    let wide = fly(&[
        "--weight-format",
        "q1.10.5",
        "--fault",
        "stuck1:count=5:site=fc2.weight",
    ]);
    assert_eq!(wide["faults_applied"], 10); // 5 into each episode's fresh copy
    // The guard runs on a profile of the model's own fault-free passes and flags the values
    // that stuck high integer bits push out of range.
    let guarded = fly(&[
        "--guard",
        "zero",
        "--fault",
        "stuck1:ber=1e-2:bits=14:site=*.weight",
    ]);
    assert!(guarded["alarms"].as_u64().unwrap() > 0, "{guarded}");
    // A model of another shape does not fly.
    let mlp = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../navfi-nn/tests/onnx/mlp.onnx"
    );
    let out = navfi(&["drone", "fly", "--map", "long", "--policy", mlp]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 x 3 x 103 x 103"));
}

/// An .npy file of float32 values in `shape` (version 1, as NumPy writes it).
fn npy_f32(shape: &[usize], values: &[f32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let tuple = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
    bytes
}

#[test]
fn an_imported_model_is_a_policy_file_that_flies_as_its_model_with_its_profile() {
    let dir = scratch("import");
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../navfi-nn/tests/onnx/drone.onnx"
    );
    let size = 3 * 103 * 103;
    let observations: Vec<f32> = (0..2 * size).map(|k| (k as f32 * 0.013).sin()).collect();
    let inputs = dir.join("observations.npy");
    std::fs::write(&inputs, npy_f32(&[2, 1, 3, 103, 103], &observations)).unwrap();
    let policy = dir.join("drone.navfi");
    let out = succeeds(&[
        "import",
        model,
        "--weight-format",
        "q1.4.11",
        "--activation-format",
        "q1.7.8",
        "--guard-profile",
        inputs.to_str().unwrap(),
        "-o",
        policy.to_str().unwrap(),
    ]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("guard profile of 14 sites over 2 inputs"),
        "{said}"
    );
    // Its sites: the model's, with shapes and formats, and the profile's.
    let sites = json(&["sites", policy.to_str().unwrap(), "--json"]);
    let sites = sites.as_array().unwrap();
    assert_eq!(sites[0]["name"], "conv1.weight");
    assert_eq!(sites[0]["shape"], serde_json::json!([4, 3, 7, 7]));
    assert!(
        sites
            .iter()
            .any(|s| s["name"] == "relu2" && s["kind"] == "inference" && s["format"] == "Q(1,7,8)")
    );
    assert_eq!(sites.iter().filter(|s| s["kind"] == "guard").count(), 14);
    // It flies as the model does, faults and all.
    let fly = |policy: &str, extra: &[&str]| {
        let mut args = vec![
            "drone",
            "fly",
            "--map",
            "vanleer",
            "--policy",
            policy,
            "--episodes",
            "2",
            "--cap",
            "60",
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&args)
    };
    let file = policy.to_str().unwrap();
    for faults in [&[][..], &["--fault", "flip:ber=1e-3:site=*.weight"][..]] {
        let (mut from_file, mut from_model) = (fly(file, faults), fly(model, faults));
        from_file["policy"] = Value::Null;
        from_model["policy"] = Value::Null;
        assert_eq!(from_file, from_model, "{faults:?}");
    }
    // The guard reads the stored profile: it flags the stuck high bits.
    let guarded = fly(
        file,
        &[
            "--guard",
            "zero",
            "--fault",
            "stuck1:ber=1e-2:bits=14:site=*.weight",
        ],
    );
    assert!(guarded["alarms"].as_u64().unwrap() > 0, "{guarded}");
    // Refusals exit 2 and write nothing: inputs of another size, not an .npy, a model with
    // operators navfi lacks.
    let wrong = dir.join("wrong.npy");
    std::fs::write(&wrong, npy_f32(&[2, 5], &[0.0; 10])).unwrap();
    let unsupported = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../navfi-nn/tests/onnx/unsupported.onnx"
    );
    let output = dir.join("never.navfi");
    for (args, says) in [
        (
            vec![model, "--guard-profile", wrong.to_str().unwrap()],
            "N x 1 x 3 x 103 x 103",
        ),
        (
            vec![model, "--guard-profile", model],
            "not a NumPy .npy file",
        ),
        (vec![unsupported], "Erf"),
    ] {
        let mut all = vec!["import"];
        all.extend(args);
        all.extend(["-o", output.to_str().unwrap()]);
        let out = navfi(&all);
        assert_eq!(out.status.code(), Some(2), "{all:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains(says), "{said}");
        assert!(!output.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_drone_policy_exports_to_onnx_and_flies_the_same() {
    let dir = scratch("export-onnx");
    let model = dir.join("c3f2.onnx");
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/drone-long.navfi");
    succeeds(&[
        "drone",
        "export-onnx",
        "--policy",
        policy,
        "-o",
        model.to_str().unwrap(),
    ]);
    // In the policy's own formats the imported model flies exactly the same flights.
    let fly = |p: &str| {
        let mut v = json(&[
            "drone",
            "fly",
            "--map",
            "long",
            "--policy",
            p,
            "--episodes",
            "2",
            "--cap",
            "40",
            "--json",
        ]);
        v.as_object_mut().unwrap().remove("policy");
        v
    };
    assert_eq!(fly(policy), fly(model.to_str().unwrap()));
    let out = navfi(&["drone", "export-onnx", "--policy", policy, "-o", policy]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn flights_are_drawn_from_above_by_drone_map_and_in_a_drone_report() {
    let dir = scratch("flights-from-above");
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/drone-long.navfi");
    let (plain, paths) = (dir.join("plain.png"), dir.join("paths.png"));
    succeeds(&[
        "drone",
        "map",
        "--map",
        "long",
        "-o",
        plain.to_str().unwrap(),
    ]);
    let drawn = succeeds(&[
        "drone",
        "map",
        "--map",
        "long",
        "--policy",
        policy,
        "--fault",
        "flip:count=40:site=conv1.weights:bits=14",
        "--episodes",
        "2",
        "--cap",
        "60",
        "-o",
        paths.to_str().unwrap(),
    ]);
    let said = String::from_utf8_lossy(&drawn.stderr);
    assert!(said.contains("fault-free (blue): 2 flights"), "{said}");
    assert!(said.contains("faulty (red): 2 flights"), "{said}");
    assert!(said.contains("80 faults applied"), "{said}");
    let (plain, paths) = (
        std::fs::read(&plain).unwrap(),
        std::fs::read(&paths).unwrap(),
    );
    assert_eq!(plain[16..24], paths[16..24], "the same size");
    assert_ne!(plain, paths, "paths drawn");
    // A drone campaign's report, given its campaign, pictures each fault location once.
    let campaign = dir.join("c.toml");
    std::fs::write(
        &campaign,
        format!(
            "[campaign]\nname = \"pictured\"\nseed = 3\nrepetitions = 1\n\n[system]\nenv = \"drone\"\nmap = \"long\"\npolicy = \"{policy}\"\neval_step_cap = 40\n\n[evaluation]\nstage = \"inference\"\nrollouts = 2\n\n[[sweep]]\nmodel = \"flip\"\nber = [0.0001, 0.001]\nmode = \"transient-1\"\nsite = [\"input\", \"fc1.activation\"]\n\n[[sweep]]\nmodel = \"none\"\n"
        ),
    )
    .unwrap();
    let (store, report) = (dir.join("c.sqlite"), dir.join("report"));
    let ran = succeeds(&[
        "run",
        campaign.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8_lossy(&ran.stderr).contains("2 pictures of flights"),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    for location in ["site=input", "site=fc1.activation"] {
        assert!(
            html.contains(&format!("Flights from above: flip transient-1 {location}")),
            "{location}"
        );
    }
    // The re-flown trial is the stored one.
    assert_eq!(html.matches("the stored trial's, as it must be").count(), 2);
    for k in 0..2 {
        let png = std::fs::read(report.join(format!("flights-{k}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
    // Without the campaign the report has no pictures; with another campaign it is refused.
    let bare = dir.join("bare");
    succeeds(&[
        "report",
        store.to_str().unwrap(),
        "-o",
        bare.to_str().unwrap(),
    ]);
    assert!(!bare.join("flights-0.png").exists());
    let other = dir.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&campaign)
            .unwrap()
            .replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    let refused = navfi(&[
        "report",
        store.to_str().unwrap(),
        "--campaign",
        other.to_str().unwrap(),
        "-o",
        dir.join("refused").to_str().unwrap(),
    ]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("is not the store's"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_trained_dqn_written_as_onnx_walks_the_same_path_when_imported() {
    let dir = scratch("dqn-onnx");
    let model = dir.join("low-dqn.onnx");
    let trained = json(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--agent",
        "dqn",
        "--onnx",
        model.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(trained["success"], true, "{trained}");
    let (weights, activations) = (
        trained["settings"]["weight_format"].as_str().unwrap(),
        trained["settings"]["activation_format"].as_str().unwrap(),
    );
    // The same network, read back by navfi's ONNX import in the DQN's own formats and
    // evaluated as a user's policy: the same greedy rollout, fault-free.
    let campaign = dir.join("imported.toml");
    std::fs::write(
        &campaign,
        format!(
            "[campaign]\nname = \"imported\"\nseed = 1\nrepetitions = 1\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nagent = \"onnx\"\npolicy = \"low-dqn.onnx\"\nformat = \"{weights}\"\nactivation_format = \"{activations}\"\n[evaluation]\nstage = \"inference\"\n[[sweep]]\nmodel = \"none\"\n"
        ),
    )
    .unwrap();
    let store = dir.join("imported.sqlite");
    succeeds(&[
        "run",
        campaign.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
    ]);
    let records = json(&["export", store.to_str().unwrap(), "--json"]);
    let metrics = &records[0]["metrics"];
    assert_eq!(metrics["success"], true, "{records}");
    assert_eq!(metrics["steps"], trained["steps_to_goal"], "{records}");
    // A report into a folder that holds the policy the campaign reads (here by a hard
    // link, under another name): refused, naming it.
    let folder = dir.join("report");
    std::fs::create_dir(&folder).unwrap();
    std::fs::hard_link(&model, folder.join("index.html")).unwrap();
    let out = navfi(&[
        "report",
        store.to_str().unwrap(),
        "--campaign",
        campaign.to_str().unwrap(),
        "-o",
        folder.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("file the campaign reads") && said.contains("low-dqn.onnx"),
        "{said}"
    );
    succeeds(&["sites", model.to_str().unwrap()]);
    // A tabular agent has no network to write: refused before training.
    let out = navfi(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--onnx",
        model.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_store_another_process_is_running_into_is_not_deleted() {
    let dir = scratch("in-use");
    // A DQN campaign of 30 trials on one thread: long enough to be caught running.
    let running = dir.join("dqn.toml");
    std::fs::write(
        &running,
        "[campaign]\nname = \"dqn-running\"\nseed = 1\nrepetitions = 30\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nagent = \"dqn\"\nepisodes = 300\n[[sweep]]\nmodel = \"none\"\n",
    )
    .unwrap();
    let other = dir.join("small.toml");
    std::fs::write(&other, SMALL_CAMPAIGN).unwrap();
    let store = dir.join("s.sqlite");
    let (running_s, other_s, store_s) = (
        running.to_str().unwrap(),
        other.to_str().unwrap(),
        store.to_str().unwrap(),
    );
    let first = Command::new(env!("CARGO_BIN_EXE_navfi"))
        .args(["run", running_s, "--store", store_s, "--threads", "1"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Once it has stored a trial it is registered: deleting its store is refused.
    let mut refused = false;
    for _ in 0..400 {
        std::thread::sleep(std::time::Duration::from_millis(25));
        let started = navfi(&["export", store_s, "--json"]);
        let stored = serde_json::from_slice::<Value>(&started.stdout)
            .ok()
            .and_then(|v| v.as_array().map(Vec::len))
            .unwrap_or(0);
        if stored == 0 {
            continue;
        }
        let out = navfi(&["run", other_s, "--store", store_s, "--delete-store"]);
        if stored < 30 {
            assert_eq!(out.status.code(), Some(2));
            let said = String::from_utf8_lossy(&out.stderr);
            assert!(said.contains("in use by another run"), "{said}");
            assert!(said.contains(&first.id().to_string()), "{said}");
            refused = true;
        }
        break;
    }
    let finished = first.wait_with_output().unwrap();
    assert!(finished.status.success(), "{finished:?}");
    assert!(
        refused,
        "the first run ended before it could be caught running"
    );
    let trials = json(&["export", store_s, "--json"]);
    assert_eq!(trials.as_array().unwrap().len(), 30);
    // It has ended: now the store may be deleted, by name.
    succeeds(&["run", other_s, "--store", store_s, "--delete-store"]);
    assert_eq!(
        json(&["export", store_s, "--json"])
            .as_array()
            .unwrap()
            .len(),
        8
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_finished_store_in_a_read_only_folder_runs_again_from_the_command_line() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("read-only-cli");
    let folder = dir.join("read-only");
    std::fs::create_dir(&folder).unwrap();
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL_CAMPAIGN).unwrap();
    let store = folder.join("s.sqlite");
    let (file_s, store_s) = (file.to_str().unwrap(), store.to_str().unwrap());
    succeeds(&["run", file_s, "--store", store_s]);
    let mode = |m| std::fs::set_permissions(&folder, std::fs::Permissions::from_mode(m));
    mode(0o555).unwrap();
    if std::fs::write(folder.join("probe"), b"").is_ok() {
        // Root writes through permissions (CI runs this once more as an unprivileged user).
        eprintln!("skipped: this user may write a read-only folder");
        mode(0o755).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        return;
    }
    // Its store is only read: the run finds every trial there and succeeds.
    let out = succeeds(&["run", file_s, "--store", store_s]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("0 trials run, 8 already"));
    // A file the command would write there is refused before any work.
    let out = navfi(&[
        "export",
        store_s,
        "--csv",
        "-o",
        folder.join("t.csv").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot write into"));
    mode(0o755).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reproduce_judges_each_claim_by_its_rules_and_states_the_files_repetitions() {
    let dir = scratch("reproduce");
    let out = dir.to_str().unwrap();
    succeeds(&["reproduce", "--quick", "--only", "fig4b,fig7a", "-o", out]);
    let page = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(page.contains("<th>verdict, by rule</th>"), "{page}");
    // The banner says what the files ask for, not a number typed in.
    assert!(
        page.contains("(the campaign files ask for 1000 a point for fig4b, fig7a)"),
        "{page}"
    );
    let rows: Vec<&str> = page.split("<tr><td>").skip(1).collect();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        assert!(!row.contains("<ul></ul>"), "an empty cell: {row}");
        let verdict = ["holds", "partly", "differs", "not measured"]
            .iter()
            .any(|v| row.contains(&format!("<b>{v}</b>")));
        assert!(verdict, "{row}");
    }
    // fig4b's table stores more 0 bits than 1 bits, at any repetitions.
    assert!(rows[0].contains("the trained table stores more 0 bits than 1 bits: holds"));
    // fig7a has no fault-free point: its cell says what its points compare with.
    assert!(
        rows[1].contains("no fault-free point in this campaign"),
        "{}",
        rows[1]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gridworld_train_learns_robustly_and_refuses_a_training_ber_out_of_range() {
    let trained = json(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--agent",
        "dqn",
        "--robust-ber",
        "0.01",
        "--robust-clip",
        "0.5",
        "--json",
    ]);
    assert_eq!(trained["success"], true, "{trained}");
    assert_eq!(trained["settings"]["robust"]["ber"], 0.01);
    assert_eq!(trained["settings"]["robust"]["clip"], 0.5);
    let plain = json(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--agent",
        "dqn",
        "--json",
    ]);
    assert!(plain["settings"].get("robust").is_none(), "{plain}");
    let out = navfi(&[
        "gridworld",
        "train",
        "--map",
        "low",
        "--agent",
        "dqn",
        "--robust-ber",
        "0.7",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("--robust-ber") && said.contains("(0, 0.5]"),
        "{said}"
    );
}

#[test]
fn drone_fine_tuning_refuses_a_robust_setting_out_of_range_before_any_work() {
    let dir = scratch("robust-finetune");
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/drone-long.navfi");
    let checkpoint = dir.join("ft");
    let output = dir.join("ft.navfi");
    for (flags, said) in [
        (&["--robust-ber", "0.7"][..], "--robust-ber"),
        (
            &["--robust-ber", "0.01", "--robust-clip", "40"][..],
            "--robust-clip",
        ),
    ] {
        let mut args = vec![
            "drone",
            "finetune",
            "--policy",
            policy,
            "--map",
            "long",
            "--checkpoint",
            checkpoint.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ];
        args.extend_from_slice(flags);
        let out = navfi(&args);
        assert_eq!(out.status.code(), Some(2), "{flags:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(said), "{stderr}");
        assert!(!checkpoint.join("checkpoint.navfi").exists());
    }
}
