//! Campaigns end to end: resumption, thread independence, store identity, reports.

use navfi_lab::{Campaign, RunOptions, Silent, Store, report, run};
use std::path::Path;

const CAMPAIGN: &str = r#"
[campaign]
name = "test"
seed = 7
repetitions = 6

[system]
env = "gridworld"
map = "low"
episodes = 300

[evaluation]
reward_curve = true
bit_statistics = true

[[sweep]]
model = "flip"
ber = [0.01, 0.05]
episode = [100, 250]

[[sweep]]
model = ["stuck0", "stuck1"]
ber = 0.01

[[sweep]]
model = "none"
"#;

fn campaign(text: &str) -> Campaign {
    Campaign::parse(text, "test.toml", |p| Err(format!("no {p}"))).unwrap()
}

/// The records without their wall times (which differ run to run).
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

fn options(threads: usize) -> RunOptions {
    RunOptions {
        threads,
        ..RunOptions::default()
    }
}

#[test]
fn a_stopped_run_resumed_equals_an_uninterrupted_one_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(CAMPAIGN);
    assert_eq!(c.points.len(), 7);
    let mut whole = Store::open(&dir.path().join("whole.sqlite"), &c, false).unwrap();
    let summary = run(&c, &mut whole, &options(1), &mut Silent).unwrap();
    assert_eq!((summary.ran, summary.stopped), (42, false));

    let path = dir.path().join("resumed.sqlite");
    let mut store = Store::open(&path, &c, false).unwrap();
    let stop = RunOptions {
        stop_after: Some(10),
        ..options(2)
    };
    let first = run(&c, &mut store, &stop, &mut Silent).unwrap();
    assert!(first.stopped);
    assert_eq!(store.count().unwrap(), 10);
    drop(store);
    let mut store = Store::open(&path, &c, false).unwrap();
    let rest = run(&c, &mut store, &options(2), &mut Silent).unwrap();
    assert_eq!((rest.skipped, rest.ran), (10, 32));
    assert_eq!(results(&store), results(&whole));
    // Running again does nothing.
    let again = run(&c, &mut store, &options(2), &mut Silent).unwrap();
    assert_eq!((again.skipped, again.ran), (42, 0));
    assert_eq!(store.count().unwrap(), 42);
}

#[test]
fn opening_a_store_names_the_real_cause() {
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(CAMPAIGN);
    let reason = |path: &Path| {
        let read = Store::open_read_only(path).err().unwrap().to_string();
        let write = Store::open(path, &c, false).err().unwrap().to_string();
        (read, write)
    };
    // Text is not a database; it is left as it was.
    let text = dir.path().join("notes.txt");
    std::fs::write(
        &text,
        "a long enough line of notes, not a database at all\n",
    )
    .unwrap();
    let (read, write) = reason(&text);
    assert!(read.contains("not an SQLite database"), "{read}");
    assert!(write.contains("not an SQLite database"), "{write}");
    assert!(
        std::fs::read_to_string(&text)
            .unwrap()
            .starts_with("a long enough")
    );
    // Another program's SQLite database is not a navfi store.
    let other = dir.path().join("other.sqlite");
    rusqlite::Connection::open(&other)
        .unwrap()
        .execute_batch("CREATE TABLE t (x INTEGER); INSERT INTO t VALUES (1);")
        .unwrap();
    let (read, write) = reason(&other);
    assert!(read.contains("without navfi's tables"), "{read}");
    assert!(write.contains("without navfi's tables"), "{write}");
    // A store cut short: its pages past the cut are gone.
    let store = dir.path().join("cut.sqlite");
    let mut full = Store::open(&store, &c, false).unwrap();
    run(&c, &mut full, &options(1), &mut Silent).unwrap();
    drop(full);
    let bytes = std::fs::read(&store).unwrap();
    std::fs::write(&store, &bytes[..bytes.len() / 2]).unwrap();
    let error = Store::open_read_only(&store)
        .and_then(|s| s.records())
        .err()
        .unwrap()
        .to_string();
    assert!(
        error.contains("corrupt") || error.contains("malformed"),
        "{error}"
    );
    // A closed store SQLite cannot make its WAL index beside (a folder stands where the
    // index file would go, as in a read-only place) is still read.
    let archived = dir.path().join("archived.sqlite");
    let mut store = Store::open(&archived, &c, false).unwrap();
    run(&c, &mut store, &options(1), &mut Silent).unwrap();
    let expected = results(&store);
    drop(store);
    assert!(!dir.path().join("archived.sqlite-shm").exists());
    std::fs::create_dir(dir.path().join("archived.sqlite-shm")).unwrap();
    let read = Store::open_read_only(&archived).unwrap();
    assert_eq!(results(&read), expected);
    // A folder that is not there.
    let nowhere = dir.path().join("no/such/folder/s.sqlite");
    let error = Store::open(&nowhere, &c, false).err().unwrap();
    assert!(error.is_input_error(), "{error}");
    assert!(error.to_string().contains("cannot open it here"), "{error}");
}

#[test]
fn a_store_refuses_another_campaign_unless_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.sqlite");
    let c = campaign(CAMPAIGN);
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    drop(store);
    // A comment or layout change is the same campaign.
    let same = campaign(&CAMPAIGN.replace("[campaign]", "# notes\n[campaign]"));
    assert!(Store::open(&path, &same, false).is_ok());
    // Another seed is not.
    let other = campaign(&CAMPAIGN.replace("seed = 7", "seed = 8"));
    let error = Store::open(&path, &other, false).err().unwrap();
    assert!(error.is_input_error());
    let total = c.max_trials();
    assert!(
        error.to_string().contains("--delete-store")
            && error.to_string().contains(&format!("its {total} trials")),
        "{error}"
    );
    // Fewer repetitions of the same campaign keep every trial (they only run fewer).
    let few = c.clone().with_repetitions(1).unwrap();
    let mut store = Store::open(&path, &few, false).unwrap();
    run(&few, &mut store, &options(1), &mut Silent).unwrap();
    assert_eq!(store.count().unwrap(), total);
    drop(store);
    // Deleting is asked for by name, and then holds.
    let store = Store::open(&path, &other, true).unwrap();
    assert_eq!(store.count().unwrap(), 0);
    drop(store);
    assert!(Store::open(&path, &other, false).is_ok());
    assert!(Store::open(&path, &c, false).is_err());
}

#[test]
fn a_store_another_run_is_writing_is_never_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.sqlite");
    let c = campaign(CAMPAIGN);
    let mut writing = Store::open(&path, &c, false).unwrap();
    run(&c, &mut writing, &options(1), &mut Silent).unwrap();
    // A run registered in the store, as `run` is while it runs.
    writing.begin_run().unwrap();
    let other = campaign(&CAMPAIGN.replace("seed = 7", "seed = 8"));
    for campaign in [&c, &other] {
        let error = Store::open(&path, campaign, true).err().unwrap();
        assert!(
            matches!(error, navfi_lab::Error::StoreInUse { .. }) && error.is_input_error(),
            "{error}"
        );
        assert!(
            error.to_string().contains(&std::process::id().to_string()),
            "{error}"
        );
    }
    assert_eq!(
        Store::open_read_only(&path).unwrap().count().unwrap(),
        c.max_trials()
    );
    // Once that run ends, the store may be deleted; a run still holding it then finds
    // another campaign there and writes nothing into it.
    writing.end_run();
    let mut replaced = Store::open(&path, &other, true).unwrap();
    let records = Store::open_read_only(&path).unwrap().records().unwrap();
    assert!(records.is_empty());
    let one = {
        let scratch = dir.path().join("scratch.sqlite");
        let mut store = Store::open(&scratch, &c, false).unwrap();
        run(&c, &mut store, &options(1), &mut Silent).unwrap();
        store.records().unwrap()
    };
    let error = writing.insert(&one).unwrap_err();
    assert!(
        matches!(error, navfi_lab::Error::StoreReplaced { .. }),
        "{error}"
    );
    assert_eq!(replaced.count().unwrap(), 0);
    run(&other, &mut replaced, &options(1), &mut Silent).unwrap();
}

#[test]
fn a_run_killed_mid_way_leaves_claims_the_next_run_takes_over() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.sqlite");
    let c = campaign(CAMPAIGN);
    {
        let mut store = Store::open(&path, &c, false).unwrap();
        let stop = RunOptions {
            stop_after: Some(3),
            ..options(1)
        };
        run(&c, &mut store, &stop, &mut Silent).unwrap();
    }
    // A dead run's row and claims, as a kill -9 leaves them: another host's, whose
    // heartbeat is older than the limit, and this host's, whose process is gone.
    let raw = rusqlite::Connection::open(&path).unwrap();
    raw.execute_batch(
        "CREATE TABLE IF NOT EXISTS runs (id TEXT PRIMARY KEY, host TEXT NOT NULL, pid INTEGER NOT NULL, started INTEGER NOT NULL, heartbeat INTEGER NOT NULL) WITHOUT ROWID;
         INSERT INTO runs VALUES ('gone', 'another-host', 1, 1, 0);
         INSERT INTO claims SELECT key, 0, 'gone' FROM points;
         INSERT INTO claims SELECT key, 1, 'ghost' FROM points;",
    )
    .unwrap();
    raw.execute(
        "INSERT INTO runs VALUES ('ghost', ?1, 4000000, 1, strftime('%s','now'))",
        [std::fs::read_to_string("/proc/sys/kernel/hostname")
            .unwrap()
            .trim()],
    )
    .unwrap();
    drop(raw);
    let mut store = Store::open(&path, &c, false).unwrap();
    let summary = run(&c, &mut store, &options(2), &mut Silent).unwrap();
    assert_eq!(summary.ran + summary.skipped, c.max_trials());
    assert_eq!(store.count().unwrap(), c.max_trials());
    let raw = rusqlite::Connection::open(&path).unwrap();
    let left: i64 = raw
        .query_row("SELECT COUNT(*) FROM claims", [], |r| r.get(0))
        .unwrap();
    assert_eq!(left, 0, "the dead runs' claims are gone");
}

#[test]
fn more_repetitions_extend_a_store_with_only_the_new_trials() {
    let dir = tempfile::tempdir().unwrap();
    let few = campaign(&CAMPAIGN.replace("repetitions = 6", "repetitions = 2"));
    let all = campaign(CAMPAIGN);
    let mut grown = Store::open(&dir.path().join("grown.sqlite"), &few, false).unwrap();
    run(&few, &mut grown, &options(2), &mut Silent).unwrap();
    assert_eq!(grown.records().unwrap().len(), 2 * few.points.len());
    drop(grown);
    let mut grown = Store::open(&dir.path().join("grown.sqlite"), &all, false).unwrap();
    let summary = run(&all, &mut grown, &options(2), &mut Silent).unwrap();
    assert_eq!(
        summary.ran,
        4 * all.points.len() as u64,
        "only the new repetitions run"
    );
    let mut fresh = Store::open(&dir.path().join("fresh.sqlite"), &all, false).unwrap();
    run(&all, &mut fresh, &options(1), &mut Silent).unwrap();
    assert_eq!(results(&grown), results(&fresh));
    let stored: serde_json::Value = serde_json::from_str(&grown.meta("campaign").unwrap()).unwrap();
    assert_eq!(
        stored["repetitions"]["fixed"], 6,
        "the store records what was last asked"
    );
}

#[test]
fn the_trials_measure_what_the_faults_do() {
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(CAMPAIGN);
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    for r in &records {
        match r.point.as_str() {
            "none" => assert_eq!(r.faults_applied, 0),
            // BER 0.01 of a 5 x 5 table's 800 bits: 8 faults expected.
            "stuck1:ber=0.01" | "stuck0:ber=0.01" => {
                assert!((1..=40).contains(&r.faults_applied), "{r:?}")
            }
            _ => {}
        }
        assert_eq!(r.metrics.reward_curve.as_ref().map(Vec::len), Some(300));
        let (zeros, ones) = r.metrics.bits.unwrap();
        assert_eq!(zeros + ones, 25 * 4 * 8, "a 5 x 5 table of 8-bit words");
        assert_eq!(r.metrics.success, r.metrics.steps_to_goal.is_some());
    }
    // Seeds are the documented hash of (campaign seed, point key, repetition).
    let r = &records[0];
    assert_eq!(
        r.seed,
        navfi_core::TrialSeed::derive(7, &r.point, r.repetition).value()
    );
    // Fault-free, every trial reaches the steady state (the paper's T) within 300 episodes,
    // and the report's findings say when, with the stored bits' ratio.
    let clean: Vec<_> = records.iter().filter(|r| r.point == "none").collect();
    assert!(
        clean
            .iter()
            .all(|r| r.metrics.episodes_to_steady.is_some_and(|t| t < 250))
    );
    let files = report::write_report(&store, &dir.path().join("r")).unwrap();
    let fault_free = files
        .findings
        .iter()
        .find(|f| f.starts_with("fault-free: success"))
        .unwrap();
    assert!(
        fault_free.contains("steady exploitation from episode"),
        "{fault_free}"
    );
    assert!(fault_free.contains("stored bits 0:1 = "), "{fault_free}");
    assert!(fault_free.ends_with("(6 trials)"), "{fault_free}");
}

#[test]
fn a_finished_store_in_a_read_only_folder_resumes_reports_and_exports() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("read-only");
    std::fs::create_dir(&folder).unwrap();
    let path = folder.join("s.sqlite");
    let mut c = campaign(CAMPAIGN);
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let stored = results(&store);
    drop(store);
    let mode = |m| std::fs::set_permissions(&folder, std::fs::Permissions::from_mode(m));
    mode(0o555).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
    if std::fs::write(folder.join("probe"), b"").is_ok() {
        // Root writes through permissions: nothing here is read-only (CI runs as root).
        eprintln!("skipped: this user may write a read-only folder");
        mode(0o755).unwrap();
        return;
    }
    // Resuming the finished run writes nothing: it opens, finds every trial, and succeeds.
    let mut store = Store::open(&path, &c, false).unwrap();
    assert!(!store.is_writable());
    let summary = run(&c, &mut store, &options(2), &mut Silent).unwrap();
    assert_eq!((summary.ran, summary.skipped), (0, 42));
    assert_eq!(results(&store), stored);
    drop(store);
    // Reports and exports read it.
    let store = Store::open_read_only(&path).unwrap();
    assert_eq!(results(&store), stored);
    report::write_report(&store, &dir.path().join("report")).unwrap();
    drop(store);
    // More repetitions need writing: refused before any trial runs.
    c.repetitions = navfi_lab::Repetitions::Fixed(7);
    let mut store = Store::open(&path, &c, false).unwrap();
    let error = run(&c, &mut store, &options(2), &mut Silent).unwrap_err();
    assert!(
        error.to_string().contains("7 trials still to run"),
        "{error}"
    );
    assert!(error.is_input_error());
    mode(0o755).unwrap();
}

#[test]
fn faults_that_make_nan_or_infinite_words_are_recorded_and_reported() {
    // Every exponent bit of every fp16 Q-table word stuck at 1: each of the 100 words turns
    // NaN or infinite, counted once (by the last of its five faults), and the greedy
    // rollouts act on rows of NaN without choosing one (action 0, as documented).
    let text = r#"
[campaign]
name = "non-finite"
seed = 3
repetitions = 2

[system]
env = "gridworld"
map = "low"
episodes = 150
format = "fp16"

[[sweep]]
model = "stuck1"
ber = 1.0
bits = "exponent"

[[sweep]]
model = "none"
"#;
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(text);
    let path = dir.path().join("s.sqlite");
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(1), &mut Silent).unwrap();
    for r in store.records().unwrap() {
        if r.point == "none" {
            assert!(r.metrics.non_finite.is_empty(), "{r:?}");
            assert!(
                !serde_json::to_string(&r.metrics)
                    .unwrap()
                    .contains("non_finite")
            );
            continue;
        }
        assert_eq!(r.faults_applied, 100 * 5, "{r:?}");
        assert_eq!(r.metrics.non_finite_faults(), 100, "{r:?}");
        assert_eq!(r.metrics.non_finite.keys().collect::<Vec<_>>(), ["qtable"]);
        // non_finite_faults, then episodes_to_steady (never steady: empty), injection_step
        // (no random step: empty) and the five golden-run columns (none asked for: empty).
        assert!(navfi_lab::record::csv_row(&r).ends_with(",100,,,,,,,\n"));
        assert!(!r.metrics.success);
    }
    drop(store);
    let store = Store::open_read_only(&path).unwrap();
    let out = dir.path().join("report");
    report::write_report(&store, &out).unwrap();
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("faults making NaN/inf words"), "{html}");
    assert!(html.contains("2 of 2, 200 (qtable 200)"), "{html}");
}

#[test]
fn the_report_has_every_figure_with_its_csv() {
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(CAMPAIGN);
    let path = dir.path().join("s.sqlite");
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    drop(store);
    let store = Store::open_read_only(&path).unwrap();
    let out = dir.path().join("report");
    let files = report::write_report(&store, &out).unwrap();
    let titles: Vec<&str> = files.figures.iter().map(|f| f.0.as_str()).collect();
    assert!(
        titles.iter().any(|t| t.contains("flip transient-m")),
        "{titles:?}"
    );
    assert!(
        titles.iter().any(|t| t.contains("against bit error rate")),
        "{titles:?}"
    );
    assert!(
        titles.iter().any(|t| t.contains("Cumulative reward")),
        "{titles:?}"
    );
    assert!(
        titles.iter().any(|t| t.contains("Stored values")),
        "{titles:?}"
    );
    for (_, svg, csv) in &files.figures {
        let svg_text = std::fs::read_to_string(svg).unwrap();
        assert!(svg_text.starts_with("<svg"), "{}", svg.display());
        // Every figure parses as XML, with a title and text in it.
        let document = roxmltree::Document::parse(&svg_text)
            .unwrap_or_else(|e| panic!("{}: {e}", svg.display()));
        let texts = document
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .count();
        assert!(texts >= 3, "{}: {texts} text elements", svg.display());
        let csv_text = std::fs::read_to_string(csv).unwrap();
        assert!(csv_text.lines().count() > 1, "{}", csv.display());
    }
    // The success chart: a tick at every BER, rates from 0 to 1, the fault-free line named,
    // text at least 12 px.
    let success = files
        .figures
        .iter()
        .find(|f| f.0.starts_with("Success rate against"))
        .unwrap();
    let svg = std::fs::read_to_string(&success.1).unwrap();
    // Text elements: their content and font size.
    let texts: Vec<(f64, &str)> = svg
        .split("<text ")
        .skip(1)
        .map(|t| {
            let size = t
                .split("font-size=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            let content = t
                .split('>')
                .nth(1)
                .unwrap()
                .split('<')
                .next()
                .unwrap()
                .trim();
            (size.parse().unwrap(), content)
        })
        .collect();
    // Every BER of the chart's data has its tick.
    let csv = std::fs::read_to_string(&success.2).unwrap();
    let mut bers: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    bers.dedup();
    assert!(!bers.is_empty());
    for tick in bers.iter().copied().chain(["0.0", "1.0", "fault-free"]) {
        assert!(
            texts.iter().any(|t| t.1 == tick),
            "{tick} missing: {texts:?}"
        );
    }
    assert!(texts.iter().all(|t| t.0 >= 12.0), "small text: {texts:?}");
    // Heatmaps carry their colour bar, a rate's over its whole domain, 0 to 1.
    let heatmap = files
        .figures
        .iter()
        .find(|f| f.0.contains("flip transient-m"))
        .unwrap();
    let svg = std::fs::read_to_string(&heatmap.1).unwrap();
    assert!(svg.contains("a rate&apos;s") && svg.contains("range, 0 to 1"));
    assert!(svg.contains("\n0.00\n") && svg.contains("\n1.00\n"));
    // Every figure also as a PNG at print resolution, its pixels those of the SVG.
    for (title, svg, _) in &files.figures {
        let png = svg.with_extension("png");
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let info = decoder.read_info().unwrap();
        let width: u32 = std::fs::read_to_string(svg)
            .unwrap()
            .split("width=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let expected = (width as f32 * navfi_lab::plot::PNG_SCALE).round() as u32;
        assert!(
            info.info().width.abs_diff(expected) <= 1,
            "{title}: {} px",
            info.info().width
        );
    }
    // Every cell has its interval as a tooltip.
    let cells = std::fs::read_to_string(&heatmap.2).unwrap().lines().count() - 1;
    assert_eq!(svg.matches("<title>").count(), cells);
    assert!(svg.contains("success ") && svg.contains(" trials</title>"));
    let html = std::fs::read_to_string(&files.index).unwrap();
    // The largest effects lead the page, each with its interval and the fault-free one.
    let effects = &html
        [html.find("<h2>Largest effects</h2>").unwrap()..html.find("<h2>Settings</h2>").unwrap()];
    assert!(
        effects.matches("<li>").count() >= 1 && effects.contains("fault-free"),
        "{effects}"
    );
    // Only the columns that apply: a Grid World campaign has no Mean Safe Flight.
    let points = &html[html.find("<h2>Points</h2>").unwrap()..];
    assert!(!points.contains("Mean Safe Flight") && points.contains("episodes to converge"));
    let settings = std::fs::read_to_string(out.join("settings.csv")).unwrap();
    assert!(settings.starts_with("setting,value\n") && settings.contains("seed,\"7\""));
    for needle in [
        "map low",
        "Q(1,0,7)",
        "stochastic",
        "seed</th><td>7",
        "repetitions per point</th><td>6",
    ] {
        assert!(html.contains(needle), "report lacks {needle}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    assert!(Path::new(&files.index).exists());
}

#[test]
fn target_margin_adds_repetitions_until_narrow_enough() {
    let dir = tempfile::tempdir().unwrap();
    let text = CAMPAIGN
        .replace("repetitions = 6", "target_margin = 0.2\nmin_repetitions = 4\nmax_repetitions = 32")
        .replace("[[sweep]]\nmodel = \"flip\"\nber = [0.01, 0.05]\nepisode = [100, 250]\n\n[[sweep]]\nmodel = [\"stuck0\", \"stuck1\"]\nber = 0.01\n\n", "");
    let c = campaign(&text);
    assert_eq!(c.points.len(), 1);
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let n = store.count().unwrap();
    // 4, 8, 16 or 32 repetitions: stops at the first whose Wilson half-width is <= 0.2.
    assert!([4, 8, 16, 32].contains(&n), "{n}");
    let records = store.records().unwrap();
    let k = records.iter().filter(|r| r.metrics.success).count() as u64;
    let width = navfi_lab::stats::wilson(k, n, 0.95).half_width();
    assert!(width <= 0.2 || n == 32, "{n} trials, half-width {width}");
    if n > 4 {
        let k_half = records
            .iter()
            .take((n / 2) as usize)
            .filter(|r| r.metrics.success)
            .count() as u64;
        assert!(navfi_lab::stats::wilson(k_half, n / 2, 0.95).half_width() > 0.2);
    }
}

#[test]
fn a_mitigation_axis_runs_both_arms_on_the_same_faults_and_reports_the_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
[campaign]
name = "mitigation"
seed = 11
repetitions = 8

[system]
env = "gridworld"
map = "middle"
episodes = 400

[evaluation]
mitigation = ["none", "adaptive-exploration"]

[[sweep]]
model = "stuck1"
ber = 0.001

[[sweep]]
model = "flip"
ber = 0.3
episode = 300
"#;
    let c = campaign(text);
    assert_eq!(c.points.len(), 4);
    let path = dir.path().join("m.sqlite");
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    for base in records.iter().filter(|r| !r.point.contains('|')) {
        let twin = records
            .iter()
            .find(|r| {
                r.point == format!("{}|adaptive-exploration", base.point)
                    && r.repetition == base.repetition
            })
            .unwrap();
        assert_eq!(twin.seed, base.seed, "paired trials share their seed");
        // The fault stream is the trial's own: the same positions in both arms (the words
        // they hit differ once the arms' tables differ, so compare digests of static faults).
        assert_eq!(twin.faults_applied, base.faults_applied);
        if base.point.starts_with("stuck1") {
            assert_eq!(
                twin.faults_digest, base.faults_digest,
                "identical fault lists"
            );
        }
        assert!(twin.metrics.detections.is_some());
        assert!(base.metrics.detections.is_none());
    }
    // The big transient at episode 300 is detected in most mitigated trials.
    let detected = records
        .iter()
        .filter(|r| r.point.starts_with("flip") && r.point.ends_with("adaptive-exploration"))
        .filter(|r| r.metrics.detections.unwrap() > 0)
        .count();
    assert!(detected >= 4, "{detected} of 8");
    drop(store);
    let store = Store::open_read_only(&path).unwrap();
    let files = report::write_report(&store, &dir.path().join("r")).unwrap();
    // The findings (the "paper vs navfi" page's right column) pair the arms.
    assert!(
        files
            .findings
            .iter()
            .any(|f| f.contains("|adaptive-exploration: success") && f.contains("McNemar p")),
        "{:?}",
        files.findings
    );
    let html = std::fs::read_to_string(files.index).unwrap();
    assert!(html.contains("paired on seeds"));
    assert!(html.contains("McNemar"));
    assert!(html.contains("stuck1:ber=0.001|adaptive-exploration"));
    // Detections a trial, with their interval, in the points table: the mitigated rows
    // have a value, the baseline rows a dash.
    assert!(html.contains("<th>adaptive exploration's detections / trial [95%]</th>"));
    let row = |key: &str| {
        let start = html.find(&format!("<tr><td><code>{key}</code>")).unwrap();
        html[start..start + html[start..].find("</tr>").unwrap()].to_string()
    };
    let mitigated = row("flip:ber=0.3:episode=300|adaptive-exploration");
    let mean = records
        .iter()
        .filter(|r| r.point == "flip:ber=0.3:episode=300|adaptive-exploration")
        .map(|r| f64::from(r.metrics.detections.unwrap()))
        .sum::<f64>()
        / 8.0;
    assert!(
        mitigated.contains(&format!("<td>{mean:.3} [")),
        "{mitigated}"
    );
    assert_eq!(
        row("flip:ber=0.3:episode=300").matches("&ndash;").count(),
        1
    );
}

#[test]
fn two_runs_on_one_store_share_the_work_and_store_each_trial_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = CAMPAIGN.replace("repetitions = 6", "repetitions = 60");
    let c = campaign(&text);
    let path = dir.path().join("shared.sqlite");
    let sharing = RunOptions {
        threads: 1,
        share_check: std::time::Duration::from_millis(20),
        commit_interval: std::time::Duration::from_millis(20),
        ..RunOptions::default()
    };
    // Both open (one creates, the other finds it) and run at once.
    let barrier = std::sync::Barrier::new(2);
    let ran: Vec<u64> = std::thread::scope(|scope| {
        let runs: Vec<_> = (0..2)
            .map(|_| {
                scope.spawn(|| {
                    barrier.wait();
                    let mut store = Store::open(&path, &c, false).unwrap();
                    run(&c, &mut store, &sharing, &mut Silent).unwrap().ran
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    let total = c.max_trials();
    let store = Store::open_read_only(&path).unwrap();
    assert_eq!(store.count().unwrap(), total);
    // Each trial computed once: by one run or the other.
    assert_eq!(ran[0] + ran[1], total, "{ran:?} of {total}");
    let alone_path = dir.path().join("alone.sqlite");
    let mut alone = Store::open(&alone_path, &c, false).unwrap();
    run(&c, &mut alone, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&store), results(&alone));
}

#[test]
fn shards_merge_into_exactly_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(CAMPAIGN);
    let mut whole = Store::open(&dir.path().join("whole.sqlite"), &c, false).unwrap();
    run(&c, &mut whole, &options(2), &mut Silent).unwrap();
    let mut shard_paths = Vec::new();
    let mut counts = Vec::new();
    for index in 0..3 {
        let path = dir.path().join(format!("shard{index}.sqlite"));
        let mut store = Store::open(&path, &c, false).unwrap();
        let shard = RunOptions {
            shard: Some(navfi_lab::Shard { index, count: 3 }),
            ..options(1)
        };
        counts.push(run(&c, &mut store, &shard, &mut Silent).unwrap().ran);
        shard_paths.push(path);
    }
    assert_eq!(
        counts.iter().sum::<u64>(),
        42,
        "shards partition the trials: {counts:?}"
    );
    assert!(counts.iter().all(|&n| n > 0));
    let merged_path = dir.path().join("merged.sqlite");
    let inputs: Vec<&Path> = shard_paths.iter().map(|p| p.as_path()).collect();
    assert_eq!(Store::merge(&merged_path, &inputs).unwrap(), 42);
    // Merging again (or a shard twice) adds nothing.
    assert_eq!(Store::merge(&merged_path, &inputs[..1]).unwrap(), 42);
    let merged = Store::open(&merged_path, &c, false).unwrap();
    assert_eq!(results(&merged), results(&whole));
    // A shard of another campaign is refused.
    let other = campaign(&CAMPAIGN.replace("seed = 7", "seed = 8"));
    let stranger = dir.path().join("stranger.sqlite");
    Store::open(&stranger, &other, false).unwrap();
    let error = Store::merge(&merged_path, &[stranger.as_path()]).unwrap_err();
    assert!(
        error.is_input_error() && !error.to_string().contains("--delete-store"),
        "{error}"
    );
    let error = Store::merge(
        &dir.path().join("m2.sqlite"),
        &[inputs[0], stranger.as_path()],
    )
    .unwrap_err();
    assert!(
        error
            .to_string()
            .contains("merge only shards of one campaign"),
        "{error}"
    );
    // Shards of one campaign run to different repetitions would claim one count: refused.
    let mut more = c.clone();
    more.repetitions = navfi_lab::Repetitions::Fixed(9);
    let longer = dir.path().join("longer.sqlite");
    Store::open(&longer, &more, false).unwrap();
    let error = Store::merge(
        &dir.path().join("m3.sqlite"),
        &[inputs[0], longer.as_path()],
    )
    .unwrap_err();
    assert!(
        error.to_string().contains("different repetitions"),
        "{error}"
    );
}

const DQN_CAMPAIGN: &str = r#"
[campaign]
name = "dqn"
seed = 11
repetitions = 3

[system]
env = "gridworld"
map = "small.txt"
agent = "dqn"
episodes = 300
hidden = 16

[evaluation]
stage = "STAGE"
MITIGATION

[[sweep]]
SWEEP
"#;

fn dqn_campaign(stage: &str, mitigation: &str, sweep: &str) -> Result<Campaign, String> {
    let text = DQN_CAMPAIGN
        .replace("STAGE", stage)
        .replace("MITIGATION", mitigation)
        .replace("SWEEP", sweep);
    Campaign::parse(&text, "dqn.toml", |path| {
        assert_eq!(path, "small.txt");
        Ok(b"S...\n.H..\n...H\nH..G\n".to_vec())
    })
    .map_err(|e| e.to_string())
}

/// A DQN inference campaign of `evaluation` and `sweep` run on 2 threads into a store `name`
/// in `dir`: the campaign and its records, durations zeroed (they differ run to run).
fn run_dqn_inference(
    dir: &Path,
    evaluation: &str,
    sweep: &str,
    name: &str,
) -> (Campaign, Vec<navfi_lab::TrialRecord>) {
    let c = dqn_campaign("inference", evaluation, sweep).unwrap();
    let mut store = Store::open(&dir.join(name), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let mut records = store.records().unwrap();
    for r in &mut records {
        r.duration_us = 0;
    }
    (c, records)
}

/// Checks that each (evaluation, sweep) is refused with an error naming `key` and its
/// message.
fn assert_dqn_refused(stage: &str, key: &str, cases: &[(&str, &str, &str)]) {
    for (evaluation, sweep, message) in cases {
        let error = dqn_campaign(stage, evaluation, sweep).unwrap_err();
        assert!(error.contains(key) && error.contains(message), "{error}");
    }
}

#[test]
fn a_dqn_training_campaign_is_reproducible_and_learns_without_faults() {
    let dir = tempfile::tempdir().unwrap();
    let c = dqn_campaign(
        "training",
        "",
        "model = \"flip\"\nber = 0.05\nepisode = 150\nsite = \"fc*.weights|fc*.bias\"\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.01\nsite = \"fc*.weights|fc*.bias\"\n\n[[sweep]]\nmodel = \"none\"",
    )
    .unwrap();
    let mut one = Store::open(&dir.path().join("one.sqlite"), &c, false).unwrap();
    run(&c, &mut one, &options(1), &mut Silent).unwrap();
    let mut two = Store::open(&dir.path().join("two.sqlite"), &c, false).unwrap();
    run(&c, &mut two, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&one), results(&two));
    let records = one.records().unwrap();
    assert_eq!(records.len(), 9);
    for record in &records {
        match record.point.as_str() {
            "none" => {
                assert!(record.metrics.success, "{record:?}");
                assert_eq!(record.faults_applied, 0);
            }
            // 0.01 of the 8-bit parameter bits: (16 x 16 + 16 + 4 x 16 + 4) x 8 = 2720 bits.
            point => assert!(record.faults_applied > 0, "{point}"),
        }
    }
}

#[test]
fn a_dqn_inference_campaign_pairs_the_guard_and_counts_alarms() {
    let dir = tempfile::tempdir().unwrap();
    let c = dqn_campaign(
        "inference",
        "mitigation = [\"none\", \"range-guard\"]",
        "model = \"flip\"\ncount = 2\nmode = \"transient-1\"\nbits = \"12,13,14,15\"\nsite = \"fc1.activation\"",
    )
    .unwrap();
    assert_eq!(c.points.len(), 2);
    let mut store = Store::open(&dir.path().join("guard.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    let guarded: Vec<_> = records
        .iter()
        .filter(|r| r.point.ends_with("|range-guard"))
        .collect();
    assert_eq!(guarded.len(), 3);
    assert!(guarded.iter().all(|r| r.metrics.alarms.unwrap() > 0));
    let plain: Vec<_> = records
        .iter()
        .filter(|r| !r.point.ends_with("|range-guard"))
        .collect();
    assert!(plain.iter().all(|r| r.metrics.alarms.is_none()));
    // Paired: the same seeds on both arms.
    let seeds = |rs: &[&navfi_lab::TrialRecord]| rs.iter().map(|r| r.seed).collect::<Vec<_>>();
    assert_eq!(seeds(&guarded), seeds(&plain));
}

/// `code_sites`: a code over the sites a pattern names leaves the others plain memory. A
/// pattern over every struck site is the whole code (the same records); over a site the
/// faults do not strike, the plain arm (the same strikes and outcome, alarms counted as
/// none); over one of two struck layers, in between. Refused: the key without a code in
/// the mitigation axis, a pattern matching no site, an empty one.
#[test]
fn a_code_over_some_sites_leaves_the_others_plain_memory() {
    let dir = tempfile::tempdir().unwrap();
    let records = |evaluation: &str, site: &str, name: &str| {
        let sweep = format!("model = \"flip\"\nber = 0.01\nsite = \"{site}\"");
        run_dqn_inference(dir.path(), evaluation, &sweep, name).1
    };
    let arm = |records: &[navfi_lab::TrialRecord], coded: bool| -> Vec<navfi_lab::TrialRecord> {
        records
            .iter()
            .filter(|r| r.point.ends_with("|secded") == coded)
            .cloned()
            .collect()
    };
    let json = |rs: &[navfi_lab::TrialRecord]| {
        rs.iter()
            .map(|r| serde_json::to_string(r).unwrap())
            .collect::<Vec<_>>()
    };
    let both = "mitigation = [\"none\", \"secded\"]";
    let whole = records(both, "fc*.weights", "whole.sqlite");
    let every_struck = records(
        &format!("{both}\ncode_sites = \"fc1.weights|fc2.weights\""),
        "fc*.weights",
        "every.sqlite",
    );
    assert_eq!(json(&whole), json(&every_struck));

    // The code on fc2 alone, the faults in fc1 alone: the coded arm is the plain arm.
    let elsewhere = records(
        &format!("{both}\ncode_sites = \"fc2.weights\""),
        "fc1.weights",
        "elsewhere.sqlite",
    );
    let (plain, coded) = (arm(&elsewhere, false), arm(&elsewhere, true));
    assert_eq!(coded.len(), 3);
    for (p, c) in plain.iter().zip(&coded) {
        assert_eq!(c.metrics.alarms, Some(0));
        let mut c = c.clone();
        c.point = p.point.clone();
        c.metrics.alarms = None;
        assert_eq!(
            serde_json::to_string(p).unwrap(),
            serde_json::to_string(&c).unwrap()
        );
    }

    // The code on fc2 alone, the faults in both layers: fewer bits wrong than plain, more
    // than under the whole code.
    let part = records(
        &format!("{both}\ncode_sites = \"fc2.weights\""),
        "fc*.weights",
        "part.sqlite",
    );
    let visible = |rs: &[navfi_lab::TrialRecord]| rs.iter().map(|r| r.faults_applied).sum::<u64>();
    let (none, partial, full) = (
        visible(&arm(&part, false)),
        visible(&arm(&part, true)),
        visible(&arm(&whole, true)),
    );
    assert_eq!(json(&arm(&part, false)), json(&arm(&whole, false)));
    assert!(
        full < partial && partial < none,
        "{full} < {partial} < {none}"
    );

    let flips = "model = \"flip\"\nber = 0.01";
    assert_dqn_refused(
        "inference",
        "evaluation.code_sites",
        &[
            (
                "code_sites = \"fc2.weights\"",
                flips,
                "the mitigation axis has no code",
            ),
            (
                "mitigation = [\"none\", \"range-guard\"]\ncode_sites = \"fc2.weights\"",
                flips,
                "the mitigation axis has no code",
            ),
            (
                "mitigation = [\"secded\"]\ncode_sites = \"fc9.*\"",
                flips,
                "`fc9.*` matches no site of this policy (fc1.weights",
            ),
            (
                "mitigation = [\"secded\"]\ncode_sites = \"\"",
                flips,
                "an empty pattern",
            ),
        ],
    );
}

/// `guard_compares = "whole-value"`: the guard compares every bit of a fixed-point value, so
/// in Q(1,0,7) (no integer bit above the sign) it flags flips the paper's guard cannot see;
/// the unguarded arm is unchanged; `"integer-bits"` is the campaign without the key, digest
/// included; a wrong name or no guard in the axis is refused.
#[test]
fn a_whole_value_guard_flags_what_the_integer_bits_miss() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = "model = \"flip\"\nber = 0.01\nsite = \"fc*.weights\"";
    let guarded = "mitigation = [\"none\", \"range-guard\"]";
    let run_records =
        |evaluation: &str, name: &str| run_dqn_inference(dir.path(), evaluation, sweep, name);
    let (plain, integer) = run_records(guarded, "integer.sqlite");
    let (whole_campaign, whole) = run_records(
        &format!("{guarded}\nguard_compares = \"whole-value\""),
        "whole.sqlite",
    );
    let named = dqn_campaign(
        "inference",
        &format!("{guarded}\nguard_compares = \"integer-bits\""),
        sweep,
    )
    .unwrap();
    assert_eq!(named.digest(), plain.digest());
    assert_ne!(whole_campaign.digest(), plain.digest());
    let arm = |records: &[navfi_lab::TrialRecord], guard: bool| -> Vec<String> {
        records
            .iter()
            .filter(|r| r.point.ends_with("|range-guard") == guard)
            .map(|r| serde_json::to_string(r).unwrap())
            .collect()
    };
    assert_eq!(arm(&integer, false), arm(&whole, false));
    let alarms = |records: &[navfi_lab::TrialRecord]| -> u64 {
        records.iter().filter_map(|r| r.metrics.alarms).sum()
    };
    // Flips below the binary point of 8-bit weights in [-1, 1): the integer-bits guard has
    // almost nothing to compare, the whole value a bound to leave.
    assert!(
        alarms(&whole) > alarms(&integer) + 10,
        "{} vs {}",
        alarms(&whole),
        alarms(&integer)
    );
    let unknown = format!("{guarded}\nguard_compares = \"every-bit\"");
    assert_dqn_refused(
        "inference",
        "evaluation.guard_compares",
        &[
            (&unknown, sweep, "`every-bit` is not integer-bits"),
            (
                "mitigation = [\"none\", \"secded\"]\nguard_compares = \"whole-value\"",
                sweep,
                "no range-guard or range-clip",
            ),
        ],
    );
}

/// `range-guard+secded`: the guard over a coded memory. The code's strikes are those of the
/// `secded` arm (the same faults applied, the same digests: the guard only overlays reads),
/// its alarms are the code's and the guard's together, and like any code it refuses faults
/// outside its model and the training stage.
#[test]
fn the_guard_over_a_code_takes_the_codes_strikes_and_adds_its_alarms() {
    let dir = tempfile::tempdir().unwrap();
    let (_, records) = run_dqn_inference(
        dir.path(),
        "mitigation = [\"none\", \"secded\", \"range-guard+secded\"]\nguard_compares = \"whole-value\"",
        "model = \"flip\"\nber = 0.01\nsite = \"fc*.weights\"",
        "guarded.sqlite",
    );
    let arm = |suffix: &str| -> Vec<&navfi_lab::TrialRecord> {
        records
            .iter()
            .filter(|r| r.point.starts_with("flip") && r.point.ends_with(suffix))
            .collect()
    };
    let (coded, guarded) = (arm("|secded"), arm("|range-guard+secded"));
    assert_eq!(coded.len(), 3);
    assert_eq!(guarded.len(), 3);
    for (c, g) in coded.iter().zip(&guarded) {
        assert_eq!(
            (c.seed, c.faults_applied, &c.faults_digest),
            (g.seed, g.faults_applied, &g.faults_digest)
        );
        assert!(g.metrics.alarms.unwrap() >= c.metrics.alarms.unwrap());
    }
    let alarms = |rs: &[&navfi_lab::TrialRecord]| -> u64 {
        rs.iter().filter_map(|r| r.metrics.alarms).sum()
    };
    assert!(alarms(&guarded) > alarms(&coded), "the guard flags too");
    let both = "mitigation = [\"none\", \"range-guard+secded\"]";
    assert_dqn_refused(
        "inference",
        "under evaluation.mitigation range-guard+secded",
        &[(both, "model = \"stuck1\"\nber = 0.01", "not modelled")],
    );
    assert_dqn_refused(
        "training",
        "evaluation.mitigation",
        &[(both, "model = \"flip\"\nber = 0.01", "acts in inference")],
    );
}

/// `trained_policies = N`: repetition r evaluates the fault-free policy number r mod N, so
/// repetitions 0 and 3 of N = 3 meet the same policy (the same stored bits) and 0 and 1
/// different ones; the records do not depend on the thread count; N = 1 is the campaign
/// without the key, digest and records; out of range or outside Grid World inference:
/// refused, naming the key.
#[test]
fn an_inference_campaign_evaluates_several_trained_policies_repetition_by_repetition() {
    let dir = tempfile::tempdir().unwrap();
    let sweep =
        "model = \"flip\"\ncount = 2\nsite = \"fc1.weights\"\n\n[[sweep]]\nmodel = \"none\"";
    let with = |key: &str| {
        dqn_campaign("inference", &format!("bit_statistics = true\n{key}"), sweep)
            .unwrap()
            .with_repetitions(6)
            .unwrap()
    };
    let three = with("trained_policies = 3");
    let mut one = Store::open(&dir.path().join("one.sqlite"), &three, false).unwrap();
    run(&three, &mut one, &options(1), &mut Silent).unwrap();
    let mut two = Store::open(&dir.path().join("two.sqlite"), &three, false).unwrap();
    run(&three, &mut two, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&one), results(&two));
    let records = one.records().unwrap();
    let stored = |repetition: u64| {
        let r = records
            .iter()
            .find(|r| r.point == "none" && r.repetition == repetition)
            .unwrap();
        (r.metrics.bits, r.metrics.histogram.clone())
    };
    assert!(stored(0).0.is_some());
    assert_eq!(stored(0), stored(3));
    assert_eq!(stored(2), stored(5));
    assert_ne!(stored(0), stored(1));
    assert_ne!(stored(1), stored(2));
    let report_dir = dir.path().join("report");
    report::write_report(&one, &report_dir).unwrap();
    let html = std::fs::read_to_string(report_dir.join("index.html")).unwrap();
    assert!(html.contains("trained policies"), "the settings say so");
    // One policy, named or not: the same campaign, records and digest as before the key.
    let plain = with("");
    let named = with("trained_policies = 1");
    assert_eq!(plain.digest(), named.digest());
    assert_ne!(plain.digest(), three.digest());
    let mut a = Store::open(&dir.path().join("a.sqlite"), &plain, false).unwrap();
    run(&plain, &mut a, &options(2), &mut Silent).unwrap();
    // Repetitions 0 and 3 of N = 3 evaluate policy 0, the one policy of N = 1.
    let bits_of = |store: &Store, repetition: u64| {
        store
            .records()
            .unwrap()
            .into_iter()
            .find(|r| r.point == "none" && r.repetition == repetition)
            .map(|r| (r.metrics.bits, r.metrics.histogram))
            .unwrap()
    };
    assert_eq!(bits_of(&a, 0), stored(0));
    assert_eq!(bits_of(&a, 1), stored(0), "one policy for every repetition");
    for (key, said) in [
        (
            "trained_policies = 0",
            "evaluation.trained_policies = 0: must be 1 to 1000",
        ),
        ("trained_policies = 1001", "must be 1 to 1000"),
    ] {
        let error = dqn_campaign("inference", key, sweep).unwrap_err();
        assert!(error.contains(said), "{error}");
    }
    let error = dqn_campaign("training", "trained_policies = 2", sweep).unwrap_err();
    assert!(
        error.contains("evaluation.trained_policies: only a Grid World inference campaign"),
        "{error}"
    );
}

#[test]
fn a_dqn_campaign_checks_sites_bits_and_settings() {
    for (mitigation, sweep, needle) in [
        (
            "",
            "model = \"stuck1\"\nber = 0.01\nsite = \"qtable\"",
            "matches no site",
        ),
        (
            "",
            "model = \"stuck1\"\nber = 0.01\nbits = \"12\"\nsite = \"fc1.weights\"",
            "sweep.bits",
        ),
    ] {
        let error = dqn_campaign("training", mitigation, sweep).unwrap_err();
        assert!(error.contains(needle), "{error}");
        assert!(error.contains("dqn.toml:"), "{error}");
    }
    // The same bits fit the 16-bit activations.
    assert!(
        dqn_campaign(
            "inference",
            "",
            "model = \"stuck1\"\nber = 0.01\nbits = \"12\"\nsite = \"fc1.activation\""
        )
        .is_ok()
    );
    let rounding = DQN_CAMPAIGN
        .replace("hidden = 16", "rounding = \"nearest\"")
        .replace("STAGE", "training")
        .replace("MITIGATION", "")
        .replace("SWEEP", "model = \"none\"");
    let error = Campaign::parse(&rounding, "dqn.toml", |_| Ok(b"S.\n.G\n".to_vec())).unwrap_err();
    assert!(error.to_string().contains("system.rounding"), "{error}");
    // The optimizer is named by its word; an unknown one is refused at its line.
    let with_optimizer = |word: &str| {
        let text = DQN_CAMPAIGN
            .replace("hidden = 16", &format!("optimizer = \"{word}\""))
            .replace("STAGE", "training")
            .replace("MITIGATION", "")
            .replace("SWEEP", "model = \"none\"");
        Campaign::parse(&text, "dqn.toml", |_| Ok(b"S.\n.G\n".to_vec()))
    };
    for (word, kind) in [
        ("adam", navfi_rl::OptimizerKind::Adam),
        ("lazy-adam", navfi_rl::OptimizerKind::LazyAdam),
        ("sgd", navfi_rl::OptimizerKind::Sgd),
    ] {
        let campaign = with_optimizer(word).unwrap();
        match &campaign.system {
            navfi_lab::campaign::System::GridWorld(g) => match &g.agent {
                navfi_lab::campaign::GridAgent::Dqn(settings) => {
                    assert_eq!(settings.optimizer, kind)
                }
                other => panic!("{other:?}"),
            },
            other => panic!("{other:?}"),
        }
    }
    let error = with_optimizer("adagrad").unwrap_err().to_string();
    assert!(
        error.contains("dqn.toml:12")
            && error.contains("system.optimizer")
            && error.contains("lazy-adam"),
        "{error}"
    );
    // A network too large to allocate is refused at its key, before any memory is taken.
    for hidden in ["0", "100000000"] {
        let huge = DQN_CAMPAIGN
            .replace("hidden = 16", &format!("hidden = {hidden}"))
            .replace("STAGE", "training")
            .replace("MITIGATION", "")
            .replace("SWEEP", "model = \"none\"");
        let line = 1 + huge[..huge.find("hidden =").unwrap()].matches('\n').count();
        let error = Campaign::parse(&huge, "dqn.toml", |_| Ok(b"S.\n.G\n".to_vec())).unwrap_err();
        let text = error.to_string();
        assert!(text.contains(&format!("dqn.toml:{line}:")), "{text}");
        assert!(
            text.contains("system.setting `hidden`") && text.contains("MAX_HIDDEN"),
            "{text}"
        );
    }
}

/// A drone campaign on a policy file of random weights (the flights are short: what is
/// tested is the machinery, not the policy).
fn drone_campaign(sweep: &str, mitigation: &str) -> Campaign {
    try_drone_campaign(sweep, mitigation, "inference").unwrap()
}

fn try_drone_campaign(sweep: &str, mitigation: &str, stage: &str) -> Result<Campaign, String> {
    try_drone_campaign_with("", sweep, mitigation, stage)
}

/// As [`try_drone_campaign`], with `system` lines added to `[system]`.
fn try_drone_campaign_with(
    system: &str,
    sweep: &str,
    mitigation: &str,
    stage: &str,
) -> Result<Campaign, String> {
    use navfi_rl::drone::agent::{DroneSettings, PolicyConfig, policy_bytes};
    let settings = DroneSettings::default();
    let network = navfi_nn::c3f2::C3f2::new(
        navfi_nn::Formats {
            weights: settings.weight_format,
            activations: settings.activation_format,
        },
        &mut navfi_core::TrialSeed::from_value(3).stream("init"),
    )
    .unwrap();
    let bytes = policy_bytes(
        &network,
        &PolicyConfig {
            settings,
            seed: 3,
            iterations: 0,
            navfi_version: "test".into(),
        },
        None,
    );
    let text = format!(
        "[campaign]\nname = \"drone\"\nseed = 5\nrepetitions = 3\n\n[system]\nenv = \"drone\"\nmap = \"vanleer\"\npolicy = \"random.navfi\"\neval_step_cap = 6\n{system}\n\n[evaluation]\nstage = \"{stage}\"\n{mitigation}\n\n[[sweep]]\n{sweep}\n"
    );
    Campaign::parse(&text, "drone.toml", |path| {
        assert_eq!(path, "random.navfi");
        Ok(bytes.clone())
    })
    .map_err(|e| e.to_string())
}

#[test]
fn a_drone_campaign_flies_the_policy_under_faults_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let c = drone_campaign(
        "model = \"flip\"\nber = 0.01\nmode = \"transient-1\"\nsite = \"conv1.activation|fc1.activation\"\n\n[[sweep]]\nmodel = \"stuck1\"\ncount = 3\nsite = \"fc2.weights\"\n\n[[sweep]]\nmodel = \"none\"",
        "mitigation = [\"none\", \"range-guard\"]",
    );
    assert_eq!(c.points.len(), 6);
    let mut one = Store::open(&dir.path().join("one.sqlite"), &c, false).unwrap();
    run(&c, &mut one, &options(1), &mut Silent).unwrap();
    let mut two = Store::open(&dir.path().join("two.sqlite"), &c, false).unwrap();
    run(&c, &mut two, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&one), results(&two));
    for record in one.records().unwrap() {
        let distance = record
            .metrics
            .distance
            .expect("a drone trial measures distance");
        assert!((0.0..=6.0 * 0.41).contains(&distance), "{record:?}");
        match record.point.as_str() {
            p if p.starts_with("none") => assert_eq!(record.faults_applied, 0),
            p if p.starts_with("stuck1") => assert_eq!(record.faults_applied, 3),
            p => assert!(record.faults_applied > 0, "{p}"),
        }
        assert_eq!(
            record.metrics.alarms.is_some(),
            record.point.ends_with("|range-guard")
        );
    }
    let report_dir = dir.path().join("report");
    let files = report::write_report(&one, &report_dir).unwrap();
    assert!(
        files
            .figures
            .iter()
            .any(|(title, _, _)| title.contains("Mean Safe Flight"))
    );
    let html = std::fs::read_to_string(report_dir.join("index.html")).unwrap();
    assert!(
        html.contains("random.navfi") && html.contains("MSF difference"),
        "settings and pairs shown"
    );
}

/// A policy file of random weights in `weights` (from init seed 3, as above).
fn random_policy(weights: navfi_core::Format) -> Vec<u8> {
    use navfi_rl::drone::agent::{DroneSettings, PolicyConfig, policy_bytes};
    let settings = DroneSettings {
        weight_format: weights,
        ..DroneSettings::default()
    };
    let network = navfi_nn::c3f2::C3f2::new(
        navfi_nn::Formats {
            weights,
            activations: settings.activation_format,
        },
        &mut navfi_core::TrialSeed::from_value(3).stream("init"),
    )
    .unwrap();
    let config = PolicyConfig {
        settings,
        seed: 3,
        iterations: 0,
        navfi_version: "test".into(),
    };
    policy_bytes(&network, &config, None)
}

#[test]
fn a_policies_axis_runs_every_point_on_each_policy_on_paired_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let files = [
        (
            "q4-11.navfi",
            random_policy(navfi_core::Format::fixed(1, 4, 11)),
        ),
        (
            "q10-5.navfi",
            random_policy(navfi_core::Format::fixed(1, 10, 5)),
        ),
    ];
    let text = |policies: &str| {
        format!(
            "[campaign]\nname = \"formats\"\nseed = 5\nrepetitions = 2\n\n[system]\nenv = \"drone\"\nmap = \"vanleer\"\n{policies}\neval_step_cap = 6\n\n[evaluation]\nstage = \"inference\"\n\n[[sweep]]\nmodel = \"flip\"\ncount = 30\nbits = \"14\"\nsite = \"fc1.weights\"\n\n[[sweep]]\nmodel = \"none\"\n"
        )
    };
    let parse = |policies: &str| {
        Campaign::parse(&text(policies), "formats.toml", |path| {
            files
                .iter()
                .find(|(name, _)| *name == path)
                .map(|(_, bytes)| bytes.clone())
                .ok_or_else(|| format!("no {path}"))
        })
        .map_err(|e| e.to_string())
    };
    let c = parse("policies = [\"q4-11.navfi\", \"q10-5.navfi\"]").unwrap();
    let keys: Vec<&str> = c.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "flip:count=30:bits=14:site=fc1.weights@q4-11",
            "flip:count=30:bits=14:site=fc1.weights@q10-5",
            "none@q4-11",
            "none@q10-5"
        ]
    );
    assert_eq!(
        c.points[0].seed_key, c.points[1].seed_key,
        "paired on seeds"
    );
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    let of = |key: &str, repetition: u64| {
        records
            .iter()
            .find(|r| r.point == key && r.repetition == repetition)
            .unwrap()
            .clone()
    };
    for repetition in 0..2 {
        let (a, b) = (of(keys[0], repetition), of(keys[1], repetition));
        assert_eq!((a.seed, a.faults_applied), (b.seed, b.faults_applied));
        // Bit 14 is an integer bit in Q(1,4,11) and in Q(1,10,5): the same positions,
        // other words (other formats), so other fault digests.
        assert_ne!(a.faults_digest, b.faults_digest);
    }
    // A trial of the second policy is the trial of a campaign of that policy alone.
    let alone = Campaign::parse(&text("policy = \"q10-5.navfi\""), "formats.toml", |_| {
        Ok(files[1].1.clone())
    })
    .unwrap();
    let single = navfi_lab::Experiment::new(&alone)
        .run(&alone.points[0], 1)
        .unwrap();
    let paired = of(keys[1], 1);
    assert_eq!(
        (single.metrics, single.faults_digest),
        (paired.metrics, paired.faults_digest)
    );
    // One report compares them: a series and a fault-free reference a policy.
    let out = dir.path().join("report");
    let files = report::write_report(&store, &out).unwrap();
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        html.contains("policies (an axis: every point on each)"),
        "{html}"
    );
    for policy in ["@q4-11", "@q10-5"] {
        let baseline = format!("fault-free {policy}: Mean Safe Flight");
        assert!(
            files.findings.iter().any(|f| f.starts_with(&baseline)),
            "{policy}: {:?}",
            files.findings
        );
    }
    // Refused: both keys, a one-file axis.
    let e = parse("policy = \"q4-11.navfi\"\npolicies = [\"q4-11.navfi\", \"q10-5.navfi\"]")
        .unwrap_err();
    assert!(e.contains("formats.toml:") && e.contains("not both"), "{e}");
    let e = parse("policies = [\"q4-11.navfi\"]").unwrap_err();
    assert!(e.contains("at least two"), "{e}");
    let e = parse("policies = [\"q4-11.navfi\", \"model.onnx\"]").unwrap_err();
    assert!(
        e.contains("`model.onnx`") && e.contains("C3F2 policy files"),
        "{e}"
    );
}

#[test]
fn a_drone_campaign_checks_its_policy_stage_and_sites() {
    let bad = |text: &str, bytes: Vec<u8>| {
        Campaign::parse(text, "drone.toml", move |_| Ok(bytes.clone()))
            .unwrap_err()
            .to_string()
    };
    let base = "[campaign]\nname = \"d\"\nseed = 1\nrepetitions = 2\n\n[system]\nenv = \"drone\"\nmap = \"long\"\npolicy = \"p.navfi\"\n\n[evaluation]\nstage = \"inference\"\n\n[[sweep]]\nmodel = \"none\"\n";
    let error = bad(base, b"not a policy".to_vec());
    assert!(
        error.contains("drone.toml:") && error.contains("system.policy"),
        "{error}"
    );
    let error = bad(
        &base.replace("map = \"long\"", "map = \"middle\""),
        Vec::new(),
    );
    assert!(error.contains("not a drone map"), "{error}");
    let error = bad(
        &base.replace("map = \"long\"", "map = \"long\"\nagent = \"dqn\""),
        Vec::new(),
    );
    assert!(error.contains("the drone's agent is c3f2"), "{error}");
    let error = bad(&base.replace("policy = \"p.navfi\"\n", ""), Vec::new());
    assert!(error.contains("needs the trained policy"), "{error}");
    let c = drone_campaign("model = \"none\"", "");
    assert_eq!(c.system.agent_name(), "c3f2");
    let error = try_drone_campaign(
        "model = \"none\"\nformat = [\"q1.4.11\", \"sm1.4.11\"]",
        "",
        "inference",
    )
    .unwrap_err();
    assert!(
        error.contains("sweep.format") && error.contains("only Grid World"),
        "{error}"
    );
    let error = try_drone_campaign(
        "model = \"flip\"\nber = 0.01\nsite = \"qtable\"",
        "",
        "inference",
    )
    .unwrap_err();
    assert!(
        error.contains("matches no site") && error.contains("conv1.weights"),
        "{error}"
    );
    let error = try_drone_campaign("model = \"none\"", "", "training").unwrap_err();
    assert!(error.contains("evaluation.stage"), "{error}");
    // A stored guard profile that is not one is refused when the campaign is read.
    let settings = navfi_rl::drone::agent::DroneSettings::default();
    let network = navfi_nn::c3f2::C3f2::new(
        navfi_nn::Formats {
            weights: settings.weight_format,
            activations: settings.activation_format,
        },
        &mut navfi_core::TrialSeed::from_value(3).stream("init"),
    )
    .unwrap();
    let config = navfi_rl::drone::agent::PolicyConfig {
        settings,
        seed: 3,
        iterations: 0,
        navfi_version: "test".into(),
    };
    let good = navfi_rl::drone::agent::policy_bytes(&network, &config, None);
    let mut file = navfi_nn::PolicyFile::from_bytes(&good).unwrap();
    file.sites.push((
        "guard.fc1.weights".into(),
        navfi_core::Format::fixed(1, 4, 11),
        vec![0; 3],
    ));
    let error = bad(base, file.to_bytes());
    assert!(
        error.contains("system.policy") && error.contains("guard profile"),
        "{error}"
    );
}

#[test]
fn a_drone_training_campaign_fine_tunes_under_the_faults_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let c = try_drone_campaign_with(
        "fine_tune_iterations = 60\nwarmup = 40\nramp_end = 50",
        "model = \"flip\"\ncount = 20\nstep = [45, 55]\nsite = \"fc1.weights\"\n\n[[sweep]]\nmodel = \"stuck1\"\ncount = 5\nsite = \"fc2.weights\"\n\n[[sweep]]\nmodel = \"none\"",
        "rollouts = 2",
        "training",
    )
    .unwrap();
    assert_eq!(c.points.len(), 4);
    assert_eq!(c.points[0].axes.step, Some(45));
    let mut one = Store::open(&dir.path().join("one.sqlite"), &c, false).unwrap();
    run(&c, &mut one, &options(1), &mut Silent).unwrap();
    let mut two = Store::open(&dir.path().join("two.sqlite"), &c, false).unwrap();
    run(&c, &mut two, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&one), results(&two));
    let records = one.records().unwrap();
    assert_eq!(records.len(), 12);
    for record in &records {
        let m = &record.metrics;
        assert!(
            m.distance.is_some() && m.mean_reward.is_some(),
            "{record:?}"
        );
        assert!(m.steps >= 60, "fine-tuning iterations count as steps");
        let expected = match record.point.as_str() {
            p if p.starts_with("flip") => 20,
            p if p.starts_with("stuck1") => 5,
            _ => 0,
        };
        assert_eq!(record.faults_applied, expected, "{}", record.point);
    }
    let digests = |prefix: &str| -> Vec<String> {
        records
            .iter()
            .filter(|r| r.point.starts_with(prefix))
            .map(|r| r.faults_digest.clone())
            .collect()
    };
    assert_ne!(digests("flip")[0], digests("none")[0]);
    let report_dir = dir.path().join("report");
    report::write_report(&one, &report_dir).unwrap();
    let html = std::fs::read_to_string(report_dir.join("index.html")).unwrap();
    assert!(html.contains("fine-tunes fc1 and fc2 (conv1-conv3 frozen) for 60 iterations"));
    // The settings table shows the drone's own settings, none of Grid World's.
    let settings =
        &html[html.find("<h2>Settings</h2>").unwrap()..html.find("<h2>Figures</h2>").unwrap()];
    for drone in [
        "flight step cap",
        "fine-tuning a trial",
        "flights a trial",
        "fnv1a64",
    ] {
        assert!(settings.contains(drone), "{drone}: {settings}");
    }
    for grid_world in ["null", "epsilon", "training episodes", "learning rate"] {
        assert!(!settings.contains(grid_world), "{grid_world}: {settings}");
    }
}

#[test]
fn a_random_step_is_drawn_by_each_trial_recorded_and_charted_by_step() {
    let dir = tempfile::tempdir().unwrap();
    let c = try_drone_campaign_with(
        "fine_tune_iterations = 50\nwarmup = 30\nramp_end = 40",
        "model = \"flip\"\ncount = [10, 20]\nstep = \"random\"\nsite = \"fc1.weights\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.001\nstep = \"30..50\"\nsite = \"fc2.weights\"",
        "rollouts = 1",
        "training",
    )
    .unwrap();
    let keys: Vec<&str> = c.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "flip:count=10:site=fc1.weights:step=random",
            "flip:count=20:site=fc1.weights:step=random",
            "flip:ber=0.001:site=fc2.weights:step=30..50"
        ]
    );
    assert_eq!(c.points[2].axes.random_step.as_deref(), Some("30..50"));
    let c = c.with_repetitions(6).unwrap();
    let mut one = Store::open(&dir.path().join("one.sqlite"), &c, false).unwrap();
    run(&c, &mut one, &options(2), &mut Silent).unwrap();
    let records = one.records().unwrap();
    let mut steps = Vec::new();
    for r in &records {
        let step = r.metrics.injection_step.expect("a drawn step is recorded");
        let range = if r.point.contains("30..50") {
            30..50
        } else {
            0..50
        };
        assert!(range.contains(&step), "{r:?}");
        if r.point.starts_with("flip:count=10") {
            assert_eq!(r.faults_applied, 10);
        }
        // injection_step, then the five golden-run columns (empty).
        assert!(navfi_lab::record::csv_row(r).ends_with(&format!(",{step},,,,,\n")));
        steps.push(step);
    }
    assert!(
        steps.iter().any(|&s| s != steps[0]),
        "trials draw their own steps"
    );
    // The same trial again draws the same step (a pure function of its seed).
    let again = navfi_lab::Experiment::new(&c).run(&c.points[0], 3).unwrap();
    let stored = records
        .iter()
        .find(|r| r.point == c.points[0].key && r.repetition == 3)
        .unwrap();
    assert_eq!(again.metrics, stored.metrics);
    // The report charts Mean Safe Flight by BER and the drawn step, binned.
    let report_dir = dir.path().join("report");
    report::write_report(&one, &report_dir).unwrap();
    let csv = std::fs::read_to_string(report_dir.join("random_step_0.csv")).unwrap();
    assert!(
        csv.starts_with("ber,first_step,last_step,trials,msf,low,high\n"),
        "{csv}"
    );
    let binned: usize = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().parse::<usize>().unwrap())
        .sum();
    assert_eq!(binned, 6, "every trial of the BER point in one bin: {csv}");
    // Grid World runs have no known length in steps, and `every` is no training time.
    let grid = "[campaign]\nname = \"g\"\nseed = 1\nrepetitions = 1\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\nagent = \"tabular\"\n\n[evaluation]\nstage = \"training\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nstep = \"random\"\n";
    let e = Campaign::parse(grid, "g.toml", |_| unreachable!())
        .unwrap_err()
        .to_string();
    assert!(e.contains("g.toml:") && e.contains("known length"), "{e}");
    let e = try_drone_campaign_with(
        "fine_tune_iterations = 50",
        "model = \"flip\"\ncount = 1\nstep = \"every\"",
        "",
        "training",
    )
    .unwrap_err();
    assert!(e.contains("sweep.step") && e.contains("`every`"), "{e}");
    let e = try_drone_campaign_with(
        "fine_tune_iterations = 50",
        "model = \"flip\"\ncount = 1\nstep = \"40..60\"",
        "",
        "training",
    )
    .unwrap_err();
    assert!(e.contains("step 59 is past"), "{e}");
}

#[test]
fn a_drone_training_campaign_checks_its_fine_tuning_keys() {
    let error = |system: &str, sweep: &str, mitigation: &str, stage: &str| {
        try_drone_campaign_with(system, sweep, mitigation, stage).unwrap_err()
    };
    let tuned = "fine_tune_iterations = 60";
    let e = error(tuned, "model = \"none\"", "", "inference");
    assert!(
        e.contains("system.fine_tune_iterations") && e.contains("drone.toml:"),
        "{e}"
    );
    let e = error("warmup = 5", "model = \"none\"", "", "inference");
    assert!(e.contains("system.warmup"), "{e}");
    let e = error(
        "fine_tune_iterations = 60\nwarmup = 30\nramp_end = 20",
        "model = \"none\"",
        "",
        "training",
    );
    assert!(e.contains("ramp_end"), "{e}");
    let e = error(
        tuned,
        "model = \"flip\"\ncount = 1\nstep = 3\nepisode = 1",
        "",
        "training",
    );
    assert!(e.contains("either episode or step"), "{e}");
    let e = error("", "model = \"flip\"\ncount = 1\nstep = 3", "", "inference");
    assert!(e.contains("sweep.step"), "{e}");
    let e = error(
        tuned,
        "model = \"none\"",
        "mitigation = [\"none\", \"adaptive-exploration\"]",
        "training",
    );
    assert!(e.contains("adaptive-exploration"), "{e}");
    // A flip timed past the fine-tuning's last iteration would strike nothing.
    let e = error(
        tuned,
        "model = \"flip\"\nber = 0.001\nstep = [30, 60]\nsite = \"fc2.bias\"",
        "",
        "training",
    );
    assert!(
        e.contains("sweep.step") && e.contains("step 60 is past"),
        "{e}"
    );
}

#[test]
fn a_drone_training_campaign_fine_tunes_robustly_where_asked_and_refuses_bad_settings() {
    let tuned = "fine_tune_iterations = 60\nrobust = { ber = 0.001, clip = 0.5 }";
    let campaign = try_drone_campaign_with(tuned, "model = \"none\"", "", "training").unwrap();
    let navfi_lab::campaign::System::Drone(drone) = &campaign.system else {
        panic!("a drone campaign")
    };
    let robust = Some(navfi_rl::learner::RobustTraining {
        ber: 0.001,
        clip: Some(0.5),
    });
    assert_eq!(drone.fine_tuning_settings(0).unwrap().robust, robust);
    // Without the key: as the policy file was trained (plain here), and no key stored.
    let plain = try_drone_campaign_with(
        "fine_tune_iterations = 60",
        "model = \"none\"",
        "",
        "training",
    )
    .unwrap();
    let navfi_lab::campaign::System::Drone(plain_drone) = &plain.system else {
        panic!("a drone campaign")
    };
    assert_eq!(plain_drone.fine_tuning_settings(0).unwrap().robust, None);
    assert!(!serde_json::to_string(&plain).unwrap().contains("robust"));
    assert_ne!(plain.digest(), campaign.digest());
    for (system, said) in [
        (
            "fine_tune_iterations = 60\nrobust = { ber = 0.7 }",
            "system.robust.ber = 0.7: must be in (0, 0.5]",
        ),
        (
            "fine_tune_iterations = 60\nrobust = { ber = 0.01, clip = 40.0 }",
            "system.robust.clip = 40: must be positive and at most the weight format's largest magnitude (Q(1,4,11))",
        ),
    ] {
        let e = try_drone_campaign_with(system, "model = \"none\"", "", "training").unwrap_err();
        assert!(e.contains(said) && e.contains("drone.toml:12:"), "{e}");
    }
    let e = try_drone_campaign_with(
        "robust = { ber = 0.01 }",
        "model = \"none\"",
        "",
        "inference",
    )
    .unwrap_err();
    assert!(
        e.contains("system.robust") && e.contains("give fine_tune_iterations too"),
        "{e}"
    );
}

#[test]
fn a_drone_fine_tuning_campaign_strikes_its_replay_and_moments_in_the_formats_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = "model = \"stuck1\"\ncount = 6\nsite = [\"replay.actions\", \"replay.states\", \"adam.v.fc1.weights\"]\n\n[[sweep]]\nmodel = \"none\"";
    let tuned = "fine_tune_iterations = 60\nwarmup = 40\nramp_end = 50";
    let c = try_drone_campaign_with(tuned, sweep, "rollouts = 1", "training").unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    assert_eq!(records.len(), 12);
    for record in &records {
        let expected = if record.point.starts_with("none") {
            0
        } else {
            6
        };
        assert_eq!(record.faults_applied, expected, "{}", record.point);
    }
    // The report sets the three sites side by side, one row for the one fault.
    report::write_report(&store, &dir.path().join("report")).unwrap();
    let html = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(html.contains("<h2>Fault sites side by side</h2>"));
    let csv = std::fs::read_to_string(dir.path().join("report/sites.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(
        rows.iter()
            .all(|r| r.starts_with("\"stuck1 permanent, 6 faults\",") && r.contains(",6,")),
        "{csv}"
    );
    // Formats named for the replay are its sites' formats, and change the digest.
    let sites = |system: &str| {
        let c = try_drone_campaign_with(system, sweep, "", "training").unwrap();
        let format_of = |name: &str| {
            c.system
                .learner_sites(navfi_lab::campaign::Stage::Training)
                .into_iter()
                .find(|(n, _)| n == name)
                .map(|(_, f)| f)
                .unwrap()
        };
        (
            format_of("replay.states"),
            format_of("replay.rewards"),
            c.digest(),
        )
    };
    use navfi_core::Format;
    let fp32 = Format::Float(navfi_core::FloatFormat::Fp32);
    let (states, rewards, plain) = sites(tuned);
    assert_eq!((states, rewards), (fp32, fp32));
    let (states, rewards, named) = sites(&format!(
        "{tuned}\nreplay_state_format = \"q1.7.8\"\nreplay_reward_format = \"q1.3.4\""
    ));
    assert_eq!(
        (states, rewards),
        (Format::fixed(1, 7, 8), Format::fixed(1, 3, 4))
    );
    assert_ne!(plain, named);
    // Fine-tuning settings without fine-tuning, and the drone's key in Grid World, refused.
    let e = try_drone_campaign_with(
        "replay_state_format = \"q1.7.8\"",
        "model = \"none\"",
        "",
        "inference",
    )
    .unwrap_err();
    assert!(
        e.contains("system.replay_state_format") && e.contains("fine_tune_iterations"),
        "{e}"
    );
    let text = DQN_CAMPAIGN
        .replace(
            "hidden = 16",
            "hidden = 16\nreplay_state_format = \"q1.7.8\"",
        )
        .replace("STAGE", "training")
        .replace("MITIGATION", "")
        .replace("SWEEP", "model = \"none\"");
    let e = Campaign::parse(&text, "dqn.toml", |_| Ok(b"S.\n.G\n".to_vec()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("system.replay_state_format") && e.contains("a drone setting"),
        "{e}"
    );
}

#[test]
fn the_guard_profile_is_a_fault_site_of_a_campaign_only_where_named_and_guarded() {
    let dir = tempfile::tempdir().unwrap();
    let c = drone_campaign(
        "model = \"flip\"\ncount = 2\nsite = \"guard.fc*\"\n\n[[sweep]]\nmodel = \"flip\"\ncount = 2\nsite = \"*\"",
        "mitigation = [\"none\", \"range-guard\"]",
    );
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    for record in store.records().unwrap() {
        let expected = match record.point.as_str() {
            p if p.contains("guard.fc*") && p.ends_with("|range-guard") => 2,
            p if p.contains("guard.fc*") => 0,
            _ => 2,
        };
        assert_eq!(record.faults_applied, expected, "{}", record.point);
    }
    for (mitigation, stage) in [("", "inference"), ("mitigation = \"none\"", "inference")] {
        let error = try_drone_campaign(
            "model = \"flip\"\ncount = 1\nsite = \"guard.*\"",
            mitigation,
            stage,
        )
        .unwrap_err();
        assert!(
            error.contains("sweep.site") && error.contains("range guard"),
            "{error}"
        );
    }
    let error = try_drone_campaign(
        "model = \"flip\"\ncount = 1\nsite = \"guard.qtable\"",
        "mitigation = \"range-guard\"",
        "inference",
    )
    .unwrap_err();
    assert!(error.contains("guard.fc2.weights"), "{error}");
    let error = try_drone_campaign(
        "model = \"flip\"\ncount = 1\nsite = \"guard.qtable|*\"",
        "mitigation = \"range-guard\"",
        "inference",
    )
    .unwrap_err();
    assert!(error.contains("none of the guard's profile"), "{error}");
}

/// A drone campaign flying an ONNX model built outside navfi (the navfi-nn fixtures).
fn onnx_drone_campaign(system: &str, model: &str) -> Result<Campaign, String> {
    let path = format!(
        "{}/../navfi-nn/tests/onnx/{model}",
        env!("CARGO_MANIFEST_DIR")
    );
    let bytes = std::fs::read(path).unwrap();
    let text = format!(
        "[campaign]\nname = \"onnx drone\"\nseed = 5\nrepetitions = 3\n\n[system]\nenv = \"drone\"\nmap = \"vanleer\"\npolicy = \"{model}\"\neval_step_cap = 30\n{system}\n\n[evaluation]\nstage = \"inference\"\nmitigation = [\"none\", \"range-guard\"]\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.01\nbits = \"14\"\nsite = \"*.weight\"\n\n[[sweep]]\nmodel = \"none\"\n"
    );
    Campaign::parse(&text, "onnx.toml", |_| Ok(bytes.clone())).map_err(|e| e.to_string())
}

#[test]
fn a_drone_campaign_flies_an_onnx_policy_with_faults_and_the_guard() {
    let c = onnx_drone_campaign(
        "format = \"q1.4.11\"\nactivation_format = \"q1.7.8\"",
        "drone.onnx",
    )
    .unwrap();
    let sites: Vec<String> = c.system.sites().into_iter().map(|(n, _)| n).collect();
    assert_eq!(sites[0], "conv1.weight");
    assert!(
        c.system.storage().starts_with("ONNX policy drone.onnx"),
        "{}",
        c.system.storage()
    );
    let dir = tempfile::tempdir().unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    assert_eq!(records.len(), 12);
    for r in &records {
        let faulted = r.point.starts_with("stuck1");
        assert_eq!(r.faults_applied > 0, faulted, "{r:?}");
        assert!(r.metrics.distance.is_some());
        if r.point.contains("range-guard") && faulted {
            assert!(r.metrics.alarms.unwrap() > 0, "{r:?}");
        }
    }
    report::write_report(&store, &dir.path().join("report")).unwrap();
    let html = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(
        html.contains("an ONNX model") && html.contains("ONNX policy drone.onnx"),
        "{html}"
    );
    // The same campaign on one thread: the same records.
    let mut again = Store::open(&dir.path().join("t.sqlite"), &c, false).unwrap();
    run(&c, &mut again, &options(1), &mut Silent).unwrap();
    assert_eq!(results(&store), results(&again));
    // Another format is another campaign; fine-tuning and other shapes are refused.
    let other = onnx_drone_campaign("format = \"q1.10.5\"", "drone.onnx").unwrap();
    assert_ne!(other.digest(), c.digest());
    let error = onnx_drone_campaign("fine_tune_iterations = 100", "drone.onnx").unwrap_err();
    assert!(
        error.contains("system.fine_tune_iterations") && error.contains("ONNX"),
        "{error}"
    );
    let error = onnx_drone_campaign("", "mlp.onnx").unwrap_err();
    assert!(error.contains("1 x 3 x 103 x 103"), "{error}");
    let error = onnx_drone_campaign("", "unsupported.onnx").unwrap_err();
    assert!(error.contains("Erf"), "{error}");
}

#[test]
fn a_format_axis_trains_each_point_in_its_format_on_paired_seeds() {
    use navfi_lab::campaign::{GridAgent, System};
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
[campaign]
name = "encodings"
seed = 5
repetitions = 3

[system]
env = "gridworld"
map = "low"
episodes = 200

[evaluation]
bit_statistics = true
mitigation = ["none", "adaptive-exploration"]

[[sweep]]
model = ["none", "stuck0"]
ber = 0.01
bits = "sign"
format = ["q1.0.7", "sm1.0.7"]
"#;
    let c = campaign(text);
    let keys: Vec<&str> = c.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(keys.len(), 8, "{keys:?}");
    let sm: navfi_core::Format = "sm1.0.7".parse().unwrap();
    for point in &c.points {
        let format = point.format.expect("every point has the axis's format");
        let suffix = format!("@{format}");
        let base = point.key.split('|').next().unwrap();
        assert!(base.ends_with(&suffix), "{}", point.key);
        assert_eq!(
            point.seed_key,
            base.trim_end_matches(&suffix),
            "paired seeds"
        );
        assert_eq!(point.axes.format.as_deref(), Some(&*format.to_string()));
    }
    assert!(keys.contains(&"none@Q(1,0,7,sm)|adaptive-exploration"));
    let path = dir.path().join("f.sqlite");
    let mut store = Store::open(&path, &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    let find = |key: &str, repetition: u64| {
        records
            .iter()
            .find(|r| r.point == key && r.repetition == repetition)
            .unwrap()
    };
    let System::GridWorld(grid) = &c.system else {
        unreachable!()
    };
    let GridAgent::Tabular(settings) = grid.agent.with_format(Some(sm)) else {
        unreachable!()
    };
    let settings = navfi_rl::TabularSettings {
        track_greedy: true,
        ..settings
    };
    let world = navfi_rl::GridWorld::new(grid.map.clone());
    for repetition in 0..3 {
        let (tc, sm_record) = (
            find("none@Q(1,0,7)", repetition),
            find("none@Q(1,0,7,sm)", repetition),
        );
        assert_eq!(tc.seed, sm_record.seed);
        // The trial trained a sign-magnitude table: the same bits as training one directly.
        let seed = navfi_core::TrialSeed::from_value(sm_record.seed);
        let direct =
            navfi_rl::train(&world, &settings, &navfi_rl::FaultSchedule::default(), seed).unwrap();
        let statistics = navfi_rl::BitStatistics::of(direct.table.buffer(), 32);
        assert_eq!(
            sm_record.metrics.bits,
            Some((statistics.zeros, statistics.ones))
        );
        assert_ne!(
            tc.metrics.bits, sm_record.metrics.bits,
            "the encodings store other bits"
        );
    }
    drop(store);
    let store = Store::open_read_only(&path).unwrap();
    let files = report::write_report(&store, &dir.path().join("r")).unwrap();
    let html = std::fs::read_to_string(files.index).unwrap();
    assert!(html.contains("Q(1,0,7,sm)"));
    // Keys with commas are quoted in the report's CSV, so each row keeps its five fields.
    let csv = std::fs::read_to_string(dir.path().join("r/histogram.csv")).unwrap();
    let row = csv
        .lines()
        .find(|l| l.contains("none@Q(1,0,7,sm)"))
        .unwrap();
    assert!(row.starts_with("\"none@Q(1,0,7,sm)\","), "{row}");
    assert_eq!(
        row.rsplit("\",").next().unwrap().split(',').count(),
        4,
        "{row}"
    );
    // A drone policy's format is its file's; a bad format names its key.
    let bad = Campaign::parse(&text.replace("sm1.0.7", "sm0.4.4"), "test.toml", |p| {
        Err(format!("no {p}"))
    })
    .unwrap_err()
    .to_string();
    assert!(
        bad.contains("sweep.format") && bad.contains("sign bit"),
        "{bad}"
    );
    assert!(bad.contains("test.toml:"), "{bad}");
}

const CODED: &str = r#"
[campaign]
name = "coded"
seed = 11
repetitions = 120

[system]
env = "gridworld"
map = "low"
episodes = 300
format = "q1.7.8"

[evaluation]
stage = "inference"
mitigation = MITIGATIONS

[[sweep]]
model = "flip"
ber = 0.01
"#;

#[test]
fn redundancy_codes_pair_with_the_unprotected_trials_and_tmr_masks_what_fails_them() {
    let dir = tempfile::tempdir().unwrap();
    let records = |mitigations: &str, name: &str| {
        let c = campaign(&CODED.replace("MITIGATIONS", mitigations));
        let mut store = Store::open(&dir.path().join(name), &c, false).unwrap();
        run(&c, &mut store, &options(2), &mut Silent).unwrap();
        store.records().unwrap()
    };
    let plain = records("[\"none\"]", "plain.sqlite");
    let coded = records(
        "[\"none\", \"secded\", \"parity\", \"tmr\"]",
        "coded.sqlite",
    );
    let arm = |suffix: &str| -> Vec<&navfi_lab::TrialRecord> {
        coded
            .iter()
            .filter(|r| match suffix {
                "" => !r.point.contains('|'),
                s => r.point.ends_with(s),
            })
            .collect()
    };
    // The unprotected arm's records are those of a campaign without the codes.
    let json = |r: &navfi_lab::TrialRecord| {
        let mut r = r.clone();
        r.duration_us = 0;
        serde_json::to_string(&r).unwrap()
    };
    assert_eq!(
        arm("").into_iter().map(json).collect::<Vec<_>>(),
        plain.iter().map(json).collect::<Vec<_>>()
    );
    let successes =
        |rs: &[&navfi_lab::TrialRecord]| rs.iter().filter(|r| r.metrics.success).count();
    let none = arm("");
    assert!(none.iter().all(|r| r.metrics.alarms.is_none()));
    for code in ["|secded", "|parity", "|tmr"] {
        let records = arm(code);
        assert_eq!(records.len(), 120, "{code}");
        assert!(records.iter().all(|r| r.metrics.alarms.is_some()), "{code}");
        let seeds = |rs: &[&navfi_lab::TrialRecord]| rs.iter().map(|r| r.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&records), seeds(&none), "{code}: paired on seeds");
    }
    // 0.01 of a 16-bit table's bits: TMR leaves a bit wrong only where two of its three
    // copies took a strike, SEC-DED a group only where two or more bits did; both detect or
    // hide most of what fails an unprotected table.
    let tmr = arm("|tmr");
    assert!(
        successes(&tmr) > successes(&none) + 30,
        "{} vs {}",
        successes(&tmr),
        successes(&none)
    );
    assert!(successes(&arm("|secded")) > successes(&none));
    let visible = |rs: &[&navfi_lab::TrialRecord]| rs.iter().map(|r| r.faults_applied).sum::<u64>();
    assert!(
        visible(&tmr) * 10 < visible(&none),
        "{} vs {}",
        visible(&tmr),
        visible(&none)
    );
    assert!(arm("|secded").iter().any(|r| r.metrics.alarms.unwrap() > 0));
}

#[test]
fn a_drone_campaign_decodes_activation_strikes_at_their_read_and_weight_strikes_each_flight() {
    let dir = tempfile::tempdir().unwrap();
    let c = drone_campaign(
        "model = \"flip\"\nber = 0.001\nmode = \"transient-1\"\nsite = \"conv1.activation\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.0001\nsite = \"fc1.weights\"",
        "mitigation = [\"none\", \"secded\", \"tmr\"]",
    );
    let mut one = Store::open(&dir.path().join("one.sqlite"), &c, false).unwrap();
    run(&c, &mut one, &options(1), &mut Silent).unwrap();
    let mut two = Store::open(&dir.path().join("two.sqlite"), &c, false).unwrap();
    run(&c, &mut two, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&one), results(&two));
    let records = one.records().unwrap();
    let visible = |site: &str, suffix: &str| -> u64 {
        records
            .iter()
            .filter(|r| r.point.contains(site))
            .filter(|r| match suffix {
                "" => !r.point.ends_with("|secded") && !r.point.ends_with("|tmr"),
                s => r.point.ends_with(s),
            })
            .map(|r| r.faults_applied)
            .sum()
    };
    for site in ["conv1.activation", "fc1.weights"] {
        let (none, secded, tmr) = (
            visible(site, ""),
            visible(site, "|secded"),
            visible(site, "|tmr"),
        );
        // A BER of 1e-3 or 1e-4 leaves two strikes in one 64-bit group (or one bit of two
        // copies) rare: the codes hide nearly every strike the unprotected memory shows.
        assert!(none > 20, "{site}: {none}");
        assert!(secded * 5 < none, "{site}: secded {secded} vs {none}");
        assert!(tmr * 20 < none, "{site}: tmr {tmr} vs {none}");
    }
}

#[test]
fn golden_runs_class_every_inference_trial_and_change_no_other_metric() {
    let dir = tempfile::tempdir().unwrap();
    let records = |golden: &str, name: &str| {
        let text = CODED
            .replace("MITIGATIONS", "[\"none\", \"range-guard\"]")
            .replace("[[sweep]]", &format!("{golden}\n[[sweep]]"))
            .replacen("ber = 0.01", "ber = [0.001, 0.01]", 1)
            + "\n[[sweep]]\nmodel = \"none\"\n";
        let c = campaign(&text);
        let mut store = Store::open(&dir.path().join(name), &c, false).unwrap();
        run(&c, &mut store, &options(2), &mut Silent).unwrap();
        store.records().unwrap()
    };
    let plain = records("", "plain.sqlite");
    let golden = records("golden = true", "golden.sqlite");
    assert_eq!(plain.len(), golden.len());
    for (p, g) in plain.iter().zip(&golden) {
        assert!(p.metrics.golden.is_none());
        let class = g
            .metrics
            .golden
            .as_ref()
            .expect("every inference trial compared")
            .class;
        let mut g = g.clone();
        g.metrics.golden = None;
        g.duration_us = 0;
        let mut p = p.clone();
        p.duration_us = 0;
        assert_eq!(p, g, "golden runs change nothing else");
        use navfi_lab::record::OutcomeClass::*;
        match (p.point.as_str(), class) {
            ("none", c) => assert_eq!(c, Masked),
            ("none|range-guard", c) => assert_eq!(c, Masked, "fault-free: no alarm"),
            (point, c) if !p.metrics.success => assert_eq!(c, Failed, "{point}"),
            (point, c) if point.ends_with("|range-guard") && p.metrics.alarms > Some(0) => {
                assert_eq!(c, Detected, "{point}")
            }
            (point, c) => assert!(matches!(c, Masked | Degraded), "{point}: {c:?}"),
        }
    }
    let class_of = |point: &str, class| {
        golden
            .iter()
            .filter(|r| r.point == point && r.metrics.golden.as_ref().unwrap().class == class)
            .count()
    };
    use navfi_lab::record::OutcomeClass::*;
    // At 1% of the table's bits most trials leave the golden path; at 0.1% most do not.
    assert!(class_of("flip:ber=0.01", Failed) > 60);
    assert!(class_of("flip:ber=0.001", Masked) > 60);
    assert!(class_of("flip:ber=0.01|range-guard", Detected) > 20);
    // A masked trial took the fault-free action in every state it was in.
    for r in &golden {
        let g = r.metrics.golden.as_ref().unwrap();
        let quiet = r.metrics.alarms.unwrap_or(0) == 0;
        assert_eq!(
            g.class == Masked,
            g.first_divergence.is_none() && quiet,
            "{}",
            r.point
        );
        if g.first_divergence.is_none() {
            assert_eq!(g.differing_fraction, 0.0);
        }
    }
}

#[test]
fn a_drone_trial_flies_its_twin_in_lockstep_and_changes_no_other_metric() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = "model = \"flip\"\nber = 0.01\nmode = \"transient-1\"\nsite = \"fc1.activation|output\"\n\n[[sweep]]\nmodel = \"none\"";
    let records = |golden: &str, name: &str| {
        let c = drone_campaign(
            sweep,
            &format!("mitigation = [\"none\", \"range-guard\"]\n{golden}"),
        );
        let mut store = Store::open(&dir.path().join(name), &c, false).unwrap();
        run(&c, &mut store, &options(2), &mut Silent).unwrap();
        store.records().unwrap()
    };
    let plain = records("", "plain.sqlite");
    let golden = records("golden = true", "golden.sqlite");
    use navfi_lab::record::OutcomeClass::*;
    let mut diverged = 0;
    for (p, g) in plain.iter().zip(&golden) {
        let comparison = g
            .metrics
            .golden
            .clone()
            .expect("every inference trial compared");
        let (mut p, mut g) = (p.clone(), g.clone());
        (p.duration_us, g.duration_us, g.metrics.golden) = (0, 0, None);
        assert_eq!(p, g, "the twin changes nothing else");
        if p.point == "none" {
            assert_eq!(comparison.class, Masked);
            assert_eq!(comparison.first_divergence, None);
        }
        if comparison.first_divergence.is_some() {
            diverged += 1;
            assert!(comparison.differing_fraction > 0.0);
            assert_ne!(comparison.class, Masked);
        }
    }
    assert!(
        diverged > 0,
        "1% of the fc1 and output bits each step moves some flight"
    );
}

#[test]
fn single_bit_golden_trials_fill_the_vulnerability_table_by_site_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let text = CODED
        .replace("MITIGATIONS", "[\"none\"]\ngolden = true")
        .replace("ber = 0.01", "count = 1\nbits = [\"sign\", \"fraction\"]");
    let c = campaign(&text);
    let mut store = Store::open(&dir.path().join("v.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    for record in store.records().unwrap() {
        let golden = record.metrics.golden.unwrap();
        let field = if record.point.contains("sign") {
            "sign"
        } else {
            "fraction"
        };
        // One flip a trial, and a flip always changes its bit.
        assert_eq!(
            golden.struck.into_iter().collect::<Vec<_>>(),
            [(format!("qtable:{field}"), 1)]
        );
    }
    let out = dir.path().join("report");
    report::write_report(&store, &out).unwrap();
    let csv = std::fs::read_to_string(out.join("vulnerability.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 2, "{csv}");
    for (row, field) in rows.iter().zip(["fraction", "sign"]) {
        assert_eq!(row[1], format!("\"qtable:{field}\""));
        assert_eq!((row[2], row[9]), ("120", "120"), "{csv}");
    }
    let not_masked = |row: &[&str]| row[3].parse::<f64>().unwrap();
    // A sign flip turns a Q-value around; a fraction flip moves it by at most 0.5.
    assert!(not_masked(&rows[1]) > not_masked(&rows[0]), "{csv}");
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("Vulnerability by site and bit field"));
    assert!(page.contains("Outcomes against the golden run"));
}

#[test]
fn a_decision_on_non_finite_q_values_makes_a_golden_trial_crashed() {
    // Every exponent bit of the fp16 table stuck at 1: every Q-value NaN or infinite.
    let text = CODED
        .replace("format = \"q1.7.8\"", "format = \"fp16\"")
        .replace("MITIGATIONS", "[\"none\"]\ngolden = true")
        .replace(
            "model = \"flip\"\nber = 0.01",
            "model = \"stuck1\"\nber = 1.0\nbits = \"exponent\"\n\n[[sweep]]\nmodel = \"none\"",
        )
        .replace("repetitions = 120", "repetitions = 3");
    let dir = tempfile::tempdir().unwrap();
    let c = campaign(&text);
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(1), &mut Silent).unwrap();
    use navfi_lab::record::OutcomeClass::*;
    for r in store.records().unwrap() {
        let golden = r.metrics.golden.as_ref().unwrap();
        if r.point == "none" {
            assert_eq!((golden.class, golden.non_finite_decisions), (Masked, 0));
        } else {
            assert_eq!(golden.class, Crashed, "{r:?}");
            assert_eq!(
                golden.non_finite_decisions, r.metrics.steps,
                "every step decided on NaN"
            );
            assert!(navfi_lab::record::csv_row(&r).contains(",crashed,"));
        }
    }
}

#[test]
fn a_dqn_training_campaign_strikes_the_target_network_and_epsilon_where_named() {
    let dir = tempfile::tempdir().unwrap();
    let c = dqn_campaign(
        "training",
        "",
        "model = \"stuck1\"\ncount = 3\nsite = [\"target.*\", \"epsilon\", \"replay.states\", \"*\"]",
    )
    .unwrap();
    assert_eq!(c.points.len(), 4);
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    assert_eq!(records.len(), 12);
    // A stuck-at-1 on a bit already 1 changes nothing, so at most 3 change a word.
    assert!(records.iter().all(|r| r.faults_applied <= 3));
    // `site = "*"` is the default, left out of its point's key.
    let digests = |key: &str| -> Vec<&str> {
        records
            .iter()
            .filter(|r| r.point == key)
            .map(|r| r.faults_digest.as_str())
            .collect()
    };
    for key in [
        "stuck1:count=3:site=target.*",
        "stuck1:count=3:site=epsilon",
        "stuck1:count=3:site=replay.states",
        "stuck1:count=3",
    ] {
        assert_eq!(digests(key).len(), 3, "{key}");
    }
    // Three stuck bits of the replay's state indices (on 0 bits mostly, so they change
    // words): the record says what they did to learning's reads, when any was read bad.
    for r in records.iter().filter(|r| r.point.contains("replay")) {
        assert!(r.faults_applied >= 1, "{r:?}");
    }
    for r in records.iter().filter(|r| !r.point.contains("replay")) {
        assert_eq!(r.metrics.replay_rejected, 0, "{r:?}");
    }
    assert_ne!(
        digests("stuck1:count=3:site=target.*"),
        digests("stuck1:count=3"),
        "different sites struck"
    );
    // No such sites in inference: the target network and the rate are a learner's.
    for site in ["target.*", "epsilon", "replay.*"] {
        let error = dqn_campaign(
            "inference",
            "",
            &format!("model = \"flip\"\ncount = 1\nsite = \"{site}\""),
        )
        .unwrap_err();
        assert!(error.contains("matches no site"), "{error}");
    }
    // `*` never names them: a training campaign's `*` points are as before.
    let error = dqn_campaign(
        "training",
        "",
        "model = \"flip\"\ncount = 1\nsite = \"t*.weights\"",
    )
    .unwrap_err();
    assert!(
        error.contains("matches no site") && error.contains("target.fc1.weights"),
        "{error}"
    );
}

/// A fixture of navfi-nn's ONNX tests.
fn onnx_fixture(model: &str) -> Vec<u8> {
    std::fs::read(format!(
        "{}/../navfi-nn/tests/onnx/{model}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn a_drone_campaign_flies_an_imported_policy_file_as_its_model() {
    use navfi_nn::{Formats, OnnxNetwork};
    let formats = Formats {
        weights: navfi_core::Format::fixed(1, 4, 11),
        activations: navfi_core::Format::fixed(1, 7, 8),
    };
    let network = OnnxNetwork::from_bytes(&onnx_fixture("drone.onnx"), formats).unwrap();
    let file = network.policy_file("drone.onnx", None).to_bytes();
    let text = |policy: &str, formats: &str| {
        format!(
            "[campaign]\nname = \"imported\"\nseed = 5\nrepetitions = 2\n\n[system]\nenv = \"drone\"\nmap = \"vanleer\"\npolicy = \"{policy}\"\neval_step_cap = 30\n{formats}\n\n[evaluation]\nstage = \"inference\"\nmitigation = [\"none\", \"range-guard\"]\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.01\nbits = \"14\"\nsite = \"*.weight\"\n"
        )
    };
    let read = |path: &str| {
        Ok(if path.ends_with(".onnx") {
            onnx_fixture("drone.onnx")
        } else {
            file.clone()
        })
    };
    let model = Campaign::parse(
        &text(
            "drone.onnx",
            "format = \"q1.4.11\"\nactivation_format = \"q1.7.8\"",
        ),
        "a.toml",
        read,
    )
    .unwrap();
    let imported = Campaign::parse(&text("drone.navfi", ""), "b.toml", read).unwrap();
    assert_eq!(imported.system.sites(), model.system.sites());
    let dir = tempfile::tempdir().unwrap();
    let stores = [(&model, "a.sqlite"), (&imported, "b.sqlite")].map(|(c, name)| {
        let mut store = Store::open(&dir.path().join(name), c, false).unwrap();
        run(c, &mut store, &options(2), &mut Silent).unwrap();
        store
    });
    // Same words, same profile (taken from the model's passes: the file stores none).
    assert_eq!(results(&stores[0]), results(&stores[1]));
    assert!(
        stores[1]
            .records()
            .unwrap()
            .iter()
            .all(|r| r.faults_applied > 0)
    );
    // The file's formats are its own: the campaign may not name others.
    let error = Campaign::parse(&text("drone.navfi", "format = \"q1.7.8\""), "c.toml", read)
        .unwrap_err()
        .to_string();
    assert!(error.contains("system.format"), "{error}");
}

/// A Grid World inference campaign on a user's network (`agent = "onnx"`, the default with a
/// `policy`), `system` and `evaluation` lines added, each file read by `read`.
fn own_network_campaign(
    system: &str,
    evaluation: &str,
    read: impl Fn(&str) -> Result<Vec<u8>, String>,
) -> Result<Campaign, String> {
    let text = format!(
        "[campaign]\nname = \"own network\"\nseed = 11\nrepetitions = 20\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\n{system}\n\n[evaluation]\n{evaluation}\nmitigation = [\"none\", \"range-guard\"]\ngolden = true\n\n[[sweep]]\nmodel = \"none\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.01\nsite = \"fc2.*\"\n"
    );
    Campaign::parse(&text, "own.toml", read).map_err(|e| e.to_string())
}

#[test]
fn a_grid_world_campaign_evaluates_a_users_network_and_refuses_to_train_it() {
    use navfi_lab::campaign::{GridAgent, System};
    let read = |path: &str| Ok(onnx_fixture(path));
    let c = own_network_campaign(
        "policy = \"grid.onnx\"\nformat = \"q1.4.11\"\nactivation_format = \"q1.7.8\"",
        "stage = \"inference\"",
        read,
    )
    .unwrap();
    let System::GridWorld(grid) = &c.system else {
        panic!("a Grid World system")
    };
    let GridAgent::Imported(agent) = &grid.agent else {
        panic!("agent onnx by default with a policy: {:?}", grid.agent)
    };
    assert_eq!(agent.input, navfi_rl::GridInput::OneHot);
    let sites: Vec<String> = c.system.sites().into_iter().map(|(n, _)| n).collect();
    assert_eq!(
        sites,
        [
            "fc1.weight",
            "fc1.bias",
            "fc2.weight",
            "fc2.bias",
            "state",
            "fc1",
            "relu1",
            "q"
        ]
    );
    let dir = tempfile::tempdir().unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    assert_eq!(records.len(), 80);
    for r in &records {
        let golden = r.metrics.golden.as_ref().unwrap();
        if r.point.starts_with("none") {
            // The model holds the map's Q-values: its greedy path is a shortest one, 8 moves.
            assert!(r.metrics.success, "{r:?}");
            assert_eq!(r.metrics.steps_to_goal, Some(8));
            assert_eq!(golden.class, navfi_lab::record::OutcomeClass::Masked);
            assert_eq!(r.faults_applied, 0);
        } else {
            // 104 words of 16 bits in fc2 at BER 1%: some flips, and only there.
            assert!(r.faults_applied > 0, "{r:?}");
            assert!(
                golden.struck.keys().all(|k| k.starts_with("fc2.")),
                "{golden:?}"
            );
        }
    }
    assert!(
        records
            .iter()
            .any(|r| r.point.starts_with("flip") && !r.metrics.success),
        "BER 1% in the output layer fails some rollouts"
    );
    // One thread gives the same records.
    let mut again = Store::open(&dir.path().join("t.sqlite"), &c, false).unwrap();
    run(&c, &mut again, &options(1), &mut Silent).unwrap();
    assert_eq!(results(&store), results(&again));
    report::write_report(&store, &dir.path().join("report")).unwrap();
    let settings = std::fs::read_to_string(dir.path().join("report/settings.csv")).unwrap();
    assert!(
        settings.contains("a user's network grid.onnx") && !settings.contains("training episodes"),
        "{settings}"
    );

    // The same network imported (navfi import) in the same formats: the same records.
    let network = navfi_nn::OnnxNetwork::from_bytes(
        &onnx_fixture("grid.onnx"),
        navfi_nn::Formats {
            weights: navfi_core::Format::fixed(1, 4, 11),
            activations: navfi_core::Format::fixed(1, 7, 8),
        },
    )
    .unwrap();
    let file = network.policy_file("grid.onnx", None).to_bytes();
    let imported = own_network_campaign("policy = \"grid.navfi\"", "stage = \"inference\"", |_| {
        Ok(file.clone())
    })
    .unwrap();
    let mut from_file = Store::open(&dir.path().join("f.sqlite"), &imported, false).unwrap();
    run(&imported, &mut from_file, &options(2), &mut Silent).unwrap();
    assert_eq!(results(&store), results(&from_file));

    // Its stage defaults to inference.
    let default = own_network_campaign("policy = \"grid.onnx\"", "", read).unwrap();
    assert_eq!(default.evaluation.stage, navfi_lab::Stage::Inference);
    // Refusals, each naming its key.
    for (system, evaluation, says) in [
        (
            "policy = \"grid.onnx\"",
            "stage = \"training\"",
            "mitigation: range-guard acts in inference",
        ),
        (
            "agent = \"tabular\"\npolicy = \"grid.onnx\"",
            "stage = \"inference\"",
            "system.policy",
        ),
        ("agent = \"onnx\"", "stage = \"inference\"", "system.policy"),
        (
            "policy = \"grid.onnx\"\nepisodes = 100",
            "stage = \"inference\"",
            "system.episodes",
        ),
        ("policy = \"mlp.onnx\"", "stage = \"inference\"", "6 inputs"),
        (
            "policy = \"unsupported.onnx\"",
            "stage = \"inference\"",
            "Erf",
        ),
    ] {
        let Err(error) = own_network_campaign(system, evaluation, read) else {
            panic!("{system} / {evaluation}: parsed")
        };
        assert!(error.contains(says), "{system} / {evaluation}: {error}");
    }
    let text = "[campaign]\nname = \"t\"\nseed = 1\nrepetitions = 1\n\n[system]\nenv = \"gridworld\"\nmap = \"middle\"\npolicy = \"grid.onnx\"\n\n[evaluation]\nstage = \"training\"\n\n[[sweep]]\nmodel = \"none\"\n";
    let Err(error) = Campaign::parse(text, "t.toml", read) else {
        panic!("a user's network is not trained")
    };
    let error = error.to_string();
    assert!(
        error.contains("evaluation.stage") && error.contains("not trained"),
        "{error}"
    );
    let Err(error) = own_network_campaign(
        "policy = \"grid.navfi\"\nformat = \"q1.7.8\"",
        "stage = \"inference\"",
        |_| Ok(file.clone()),
    ) else {
        panic!("a policy file's formats are its own")
    };
    assert!(error.contains("system.format"), "{error}");
}

#[test]
fn a_coordinate_network_is_fed_row_and_column() {
    let world = navfi_rl::GridWorld::new(navfi_rl::gridworld::shipped_map("low").unwrap());
    let network = navfi_nn::OnnxNetwork::from_bytes(
        &onnx_fixture("grid_coordinates.onnx"),
        navfi_nn::Formats::uniform(navfi_core::Format::Float(navfi_core::FloatFormat::Fp32)),
    )
    .unwrap();
    let mut policy = navfi_rl::ImportedGridPolicy::new(network, &world).unwrap();
    assert_eq!(policy.input(), navfi_rl::GridInput::Coordinates);
    // Q(down) = 4 - row, Q(right) = 0.5: down to row 4, then right along it.
    let rollout = navfi_rl::greedy_rollout_network(&world, &mut policy, 50);
    let expected: Vec<[usize; 2]> = (0..5)
        .map(|r| [r, 0])
        .chain((1..5).map(|c| [4, c]))
        .collect();
    assert_eq!(rollout.path, expected, "rows are fed first, then columns");
    assert!(rollout.success);
    assert_eq!(rollout.actions, [1, 1, 1, 1, 3, 3, 3, 3]);
    // A model of another width is refused, naming it.
    let mlp = navfi_nn::OnnxNetwork::from_bytes(
        &onnx_fixture("mlp.onnx"),
        navfi_nn::Formats::uniform(navfi_core::Format::fixed(1, 7, 8)),
    )
    .unwrap();
    let error = navfi_rl::ImportedGridPolicy::new(mlp, &world).unwrap_err();
    assert!(error.to_string().contains("6 inputs"), "{error}");
}

#[test]
fn a_golden_training_trial_names_the_bit_fields_struck_in_the_learners_memory() {
    let dir = tempfile::tempdir().unwrap();
    let c = dqn_campaign(
        "training",
        "golden = true",
        "model = \"stuck1\"\ncount = 3\nsite = [\"replay.states\", \"adam.m.fc2.weights\"]",
    )
    .unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    for record in store.records().unwrap() {
        let struck = record.metrics.golden.expect("compared").struck;
        let (site, fields): (&str, &[&str]) = if record.point.contains("replay") {
            ("replay.states", &["integer"])
        } else {
            ("adam.m.fc2.weights", &["sign", "exponent", "mantissa"])
        };
        assert!(!struck.is_empty(), "{}", record.point);
        for key in struck.keys() {
            let (name, field) = key.split_once(':').expect("site:field");
            assert!(name == site && fields.contains(&field), "{key}");
        }
    }
}

#[test]
fn a_training_trial_is_compared_with_the_same_training_without_faults() {
    let dir = tempfile::tempdir().unwrap();
    let text = |golden: &str| {
        format!(
            "[campaign]\nname = \"golden training\"\nseed = 3\nrepetitions = 30\n\n[system]\nenv = \"gridworld\"\nmap = \"low\"\nepisodes = 150\nformat = \"q1.7.8\"\n\n[evaluation]\n{golden}\n\n[[sweep]]\nmodel = \"none\"\n\n[[sweep]]\nmodel = \"flip\"\nber = 0.2\nepisode = 100\n\n[[sweep]]\nmodel = \"stuck1\"\nber = 0.01\n"
        )
    };
    let records = |golden: &str, name: &str| {
        let c = campaign(&text(golden));
        let mut store = Store::open(&dir.path().join(name), &c, false).unwrap();
        run(&c, &mut store, &options(2), &mut Silent).unwrap();
        store.records().unwrap()
    };
    let plain = records("", "plain.sqlite");
    let golden = records("golden = true", "golden.sqlite");
    use navfi_lab::record::OutcomeClass::*;
    let mut stuck_not_masked = 0;
    for (p, g) in plain.iter().zip(&golden) {
        let comparison = g
            .metrics
            .golden
            .clone()
            .expect("every training trial compared");
        let (mut p, mut g) = (p.clone(), g.clone());
        g.metrics.golden = None;
        (p.duration_us, g.duration_us) = (0, 0);
        assert_eq!(p, g, "golden runs change nothing else");
        match p.point.as_str() {
            "none" => {
                assert_eq!(comparison.class, Masked);
                assert_eq!(comparison.first_divergence, None);
                assert_eq!(comparison.differing_fraction, 0.0);
            }
            // Learning is its twin's until the flips land at episode 100.
            point if point.starts_with("flip") => {
                assert!(
                    comparison.first_divergence.is_none_or(|e| e >= 100),
                    "{comparison:?}"
                );
                assert!(comparison.struck.keys().all(|k| k.starts_with("qtable:")));
            }
            _ => {
                stuck_not_masked += u32::from(comparison.class != Masked);
                if !p.metrics.success {
                    assert_eq!(comparison.class, Failed);
                }
            }
        }
    }
    assert!(
        stuck_not_masked > 0,
        "stuck-at-1 bits at 1% change some final policies"
    );
}

#[test]
fn a_fine_tuned_drone_trial_flies_beside_its_fault_free_fine_tuning() {
    let dir = tempfile::tempdir().unwrap();
    let c = try_drone_campaign_with(
        "fine_tune_iterations = 60\nwarmup = 40\nramp_end = 50",
        "model = \"stuck1\"\ncount = 5\nbits = \"14\"\nsite = \"fc2.weights\"\n\n[[sweep]]\nmodel = \"none\"",
        "rollouts = 2\ngolden = true",
        "training",
    )
    .unwrap();
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    use navfi_lab::record::OutcomeClass::*;
    for r in store.records().unwrap() {
        let comparison = r.metrics.golden.expect("compared");
        if r.point == "none" {
            assert_eq!(comparison.class, Masked, "the twin is the same fine-tuning");
            assert_eq!(comparison.first_divergence, None);
        } else {
            // Five stuck bits, of which those that were 0 changed a word.
            let changed: u64 = comparison.struck.values().sum();
            assert!((1..=5).contains(&changed), "{comparison:?}");
            assert!(comparison.struck.keys().all(|k| k == "fc2.weights:integer"));
        }
    }
}

#[test]
fn a_drone_fine_tuning_campaign_strikes_its_learners_memory_where_named() {
    let dir = tempfile::tempdir().unwrap();
    let c = try_drone_campaign_with(
        "fine_tune_iterations = 30\nwarmup = 10\nramp_end = 20",
        "model = \"stuck1\"\ncount = 2\nsite = [\"target.fc1.weights\", \"epsilon\"]",
        "rollouts = 1",
        "training",
    )
    .unwrap();
    assert_eq!(c.points.len(), 2);
    let mut store = Store::open(&dir.path().join("s.sqlite"), &c, false).unwrap();
    run(&c, &mut store, &options(2), &mut Silent).unwrap();
    let records = store.records().unwrap();
    assert_eq!(records.len(), 6);
    assert!(records.iter().all(|r| (1..=2).contains(&r.faults_applied)));
    // Flights have no learner: inference campaigns do not know these sites.
    for site in ["target.*", "epsilon"] {
        let error = try_drone_campaign(
            &format!("model = \"flip\"\ncount = 1\nsite = \"{site}\""),
            "",
            "inference",
        )
        .unwrap_err();
        assert!(error.contains("matches no site"), "{error}");
    }
}

#[test]
fn a_voltage_sweep_gives_each_repetition_its_own_chip_nested_across_voltages_for_any_policy() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = "model = \"stuck1\"\nvoltage = [0.50, 0.55]\nsite = \"fc*.weights|fc*.bias\"";
    let first = dqn_campaign("inference", "", sweep).unwrap();
    let keys: Vec<&str> = first.points.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "stuck1:voltage=0.5:chip=each:site=fc*.weights|fc*.bias",
            "stuck1:voltage=0.55:chip=each:site=fc*.weights|fc*.bias"
        ]
    );
    assert_eq!(first.points[0].axes.voltage, Some(0.5));
    assert_eq!(first.points[0].axes.ber, Some(0.0156));
    assert_eq!(first.points[0].axes.chip, None);
    // Another seed trains another policy; the chips are the same.
    let other_policy = Campaign::parse(
        &first_text(sweep).replace("seed = 11", "seed = 12"),
        "dqn.toml",
        |_| Ok(b"S...\n.H..\n...H\nH..G\n".to_vec()),
    )
    .unwrap();
    let faults = |c: &Campaign, name: &str| {
        let mut store = Store::open(&dir.path().join(name), c, false).unwrap();
        run(c, &mut store, &options(2), &mut Silent).unwrap();
        let mut by_point: std::collections::BTreeMap<String, Vec<(u64, u64, String)>> =
            Default::default();
        for r in store.records().unwrap() {
            by_point.entry(r.point.clone()).or_default().push((
                r.repetition,
                r.faults_applied,
                r.faults_digest,
            ));
        }
        by_point
    };
    let one = faults(&first, "one.sqlite");
    let two = faults(&other_policy, "two.sqlite");
    // The report charts the points against voltage and against V^2 energy (and not BER).
    let store = Store::open(&dir.path().join("one.sqlite"), &first, false).unwrap();
    let files = report::write_report(&store, &dir.path().join("report")).unwrap();
    let names: Vec<String> = files
        .figures
        .iter()
        .map(|(_, svg, _)| svg.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["success_vs_voltage.svg", "success_vs_energy.svg"]);
    let energy = std::fs::read_to_string(dir.path().join("report/success_vs_energy.csv")).unwrap();
    assert!(energy.starts_with("series,relative_energy,"), "{energy}");
    let xs: Vec<f64> = energy
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(xs, [0.25, 0.30250000000000005], "{energy}");
    let settings = std::fs::read_to_string(dir.path().join("report/settings.csv")).unwrap();
    assert!(settings.contains("voltage model,") && settings.contains("Sun et al."));
    let low = &one["stuck1:voltage=0.5:chip=each:site=fc*.weights|fc*.bias"];
    let high = &one["stuck1:voltage=0.55:chip=each:site=fc*.weights|fc*.bias"];
    // (16 x 16 + 16 + 4 x 16 + 4) words x 8 bits = 2,720 cells; 1.56% of them is 42.
    for ((repetition, at_low, _), (_, at_high, _)) in low.iter().zip(high) {
        assert!(at_low > at_high && *at_high > 0, "repetition {repetition}");
    }
    // Each repetition its own chip...
    assert!(low[0].1 != low[1].1 || low[1].1 != low[2].1, "{low:?}");
    // ... the same cells whatever the policy (the words they meet differ: another policy).
    for (point, records) in &one {
        let counts = |rs: &[(u64, u64, String)]| rs.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>();
        assert_eq!(counts(records), counts(&two[point]), "{point}");
        let digests =
            |rs: &[(u64, u64, String)]| rs.iter().map(|r| r.2.clone()).collect::<Vec<_>>();
        assert_ne!(digests(records), digests(&two[point]), "{point}");
    }
    // A named chip is the same map in every repetition.
    let named = dqn_campaign("inference", "", &format!("{sweep}\nchip = [4]")).unwrap();
    assert_eq!(
        named.points[0].key,
        "stuck1:voltage=0.5:chip=4:site=fc*.weights|fc*.bias"
    );
    let named = faults(&named, "named.sqlite");
    for records in named.values() {
        assert!(
            records
                .iter()
                .all(|r| (r.1, &r.2) == (records[0].1, &records[0].2))
        );
    }
}

fn first_text(sweep: &str) -> String {
    DQN_CAMPAIGN
        .replace("STAGE", "inference")
        .replace("MITIGATION", "")
        .replace("SWEEP", sweep)
}
