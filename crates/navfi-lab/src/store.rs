//! The store: one SQLite file per campaign run (or shard), one row per trial.
//!
//! WAL journal, trials written in batched transactions, `PRIMARY KEY (point, repetition)`:
//! a trial is written once, so a resumed run skips what is there and a merge of shards is a
//! union. The campaign (as JSON, with its digest) is kept in the store, so reports and
//! exports need nothing else, and a store refuses trials of another campaign.
//!
//! Runs that write a store at the same time share it through two more tables: `runs` (each
//! writing run's id, host, process id and a heartbeat) and `claims` (the trials a run has
//! started). A run claims a trial before it starts it, so two runs together compute each
//! trial once; a claim whose run is gone (its process ended on this host, or its heartbeat
//! is older than [`STALE_AFTER`]) is taken over. The same tables say whether a store is in
//! use, so that deleting it ([`Store::open`] with `delete_existing`) is refused while another
//! run writes it.

use crate::campaign::{Campaign, StoredCampaign};
use crate::error::{Error, Result};
use crate::record::{Metrics, TrialRecord};
use rusqlite::{Connection, OpenFlags, OptionalExtension, params};
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const FORMAT: &str = "navfi-store-1";

/// How long a run on another host may go without a heartbeat before its claims are taken
/// over (a run beats every [`HEARTBEAT`]; on its own host a run is gone when its process is).
pub const STALE_AFTER: Duration = Duration::from_secs(60);

/// How often a writing run records that it is alive.
const HEARTBEAT: Duration = Duration::from_secs(5);

/// An open store.
pub struct Store {
    connection: Connection,
    path: String,
    /// Whether trials may be written (false: opened read-only, see [`Store::open`]).
    writable: bool,
    /// The digest of the campaign this connection writes (a writable store's): every batch
    /// checks that the store still holds it.
    digest: Option<String>,
    /// This process's run on the store while it runs trials ([`Store::begin_run`]).
    run: Option<ActiveRun>,
}

/// What a claim found for a trial ([`Store::claim`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClaimState {
    /// Claimed by this run: it is this run's to compute.
    Claimed,
    /// Already stored (by this run before, or another).
    Stored,
    /// Claimed by another run that is alive: wait for it, or for its claim to go stale.
    Held,
}

/// Another run writing a store: what [`Error::StoreInUse`] names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunHolder {
    /// Its host name.
    pub host: String,
    /// Its process id there.
    pub pid: u32,
}

/// A run registered in a store: its row in `runs`, kept alive by a heartbeat thread with a
/// connection of its own, removed (with its claims) when dropped.
struct ActiveRun {
    id: String,
    stop: Arc<AtomicBool>,
    heart: Option<std::thread::JoinHandle<()>>,
}

impl Drop for ActiveRun {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(heart) = self.heart.take() {
            heart.thread().unpark();
            let _ = heart.join();
        }
    }
}

/// This process's identity in `runs`: host name, process id and the process's start time
/// (so that a process id the system reuses is not taken for the run); read once.
fn this_process() -> &'static (String, u32, i64) {
    static THIS: std::sync::OnceLock<(String, u32, i64)> = std::sync::OnceLock::new();
    THIS.get_or_init(|| {
        let pid = std::process::id();
        (host_name(), pid, process_start(pid).unwrap_or(0))
    })
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// The start time of process `pid` (clock ticks since boot, Linux's `/proc/PID/stat`), or
/// `None` where there is no such process or no `/proc`.
fn process_start(pid: u32) -> Option<i64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces and parentheses: fields count from the last `)`.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

fn now_seconds() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64)
}

/// Whether the run of a `runs` row is alive, seen from this process at `now` (seconds).
fn run_is_alive(host: &str, pid: u32, started: i64, heartbeat: i64, now: i64) -> bool {
    let (this_host, _, this_start) = this_process();
    // Where this process's own start time could be read, so can the other's.
    if host == this_host && *this_start != 0 {
        return process_start(pid).is_some_and(|start| start == started);
    }
    now - heartbeat < STALE_AFTER.as_secs() as i64
}

impl Store {
    /// Opens the store at `path` for `campaign`, creating it if there is none. The same
    /// campaign with other repetitions is the same store: running it adds only the trials
    /// the store lacks. An existing store of another campaign is [`Error::StoreMismatch`],
    /// naming how many trials it holds.
    ///
    /// `delete_existing` deletes a store at `path` first, whatever campaign it holds, with
    /// all its trials: the caller asks for that by name (`navfi run --delete-store`). It is
    /// refused with [`Error::StoreInUse`] while another run is writing the store (its
    /// trials, and that run's, are left whole). The store is emptied in place, in one
    /// transaction, so a run that had it open finds another campaign there, not a file
    /// deleted under it.
    ///
    /// A file at `path` that is not a navfi store (a campaign file, a CSV, anything else) is
    /// [`Error::NotAStore`] and is left as it is, deleting or not: nothing is written to a
    /// file (not even SQLite's journal mode) before it is known to be a navfi store.
    ///
    /// A store of this campaign that navfi may not write here (a read-only file or folder) is
    /// opened read-only ([`is_writable`](Self::is_writable) false): a run whose trials are
    /// all in needs no writing, and [`run`](crate::run) refuses to start trials on it.
    pub fn open(path: &Path, campaign: &Campaign, delete_existing: bool) -> Result<Self> {
        // Another run creating or writing the same store at this moment is waited for.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        let mut delete = delete_existing;
        loop {
            match Self::open_once(path, campaign, delete) {
                Err(Error::StoreBusy { .. }) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                // Emptied: what follows is an ordinary opening of an empty store.
                Ok(None) => delete = false,
                Ok(Some(store)) => return Ok(store),
                Err(error) => return Err(error),
            }
        }
    }

    /// One try of [`open`](Self::open); `None` when it emptied the store (open it again).
    fn open_once(path: &Path, campaign: &Campaign, delete: bool) -> Result<Option<Self>> {
        let shown = path.display().to_string();
        refuse_folder(path)?;
        let existing = path.exists() && !being_created(path);
        if existing {
            // Checked read-only first, so that nothing is written to (or deleted from) a
            // file that is not ours.
            Self::open_read_only(path)?;
        }
        let opened = (|| {
            let connection = Connection::open(path)?;
            connection.busy_timeout(std::time::Duration::from_secs(10))?;
            connection.pragma_update(None, "journal_mode", "WAL")?;
            connection.pragma_update(None, "synchronous", "NORMAL")?;
            Ok(connection)
        })();
        // SQLite opens a file it may not write read-only without a word: that is a store
        // navfi may only read here too.
        let opened = opened.and_then(|connection: Connection| {
            match connection.is_readonly(rusqlite::MAIN_DB)? {
                true => Err(rusqlite::Error::SqliteFailure(
                    rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_READONLY),
                    Some("the store file is read-only".into()),
                )),
                false => Ok(connection),
            }
        });
        let connection = match opened {
            Ok(connection) => connection,
            Err(error) if !delete && cannot_write(&error) && path.exists() => {
                let store = Self::open_read_only(path)?;
                store.check_campaign(campaign)?;
                return Ok(Some(store));
            }
            Err(error) => return Err(opening_error(&shown, error)),
        };
        let store = Self {
            connection,
            path: shown,
            writable: true,
            digest: Some(campaign.digest()),
            run: None,
        };
        if delete && existing {
            store.empty()?;
            return Ok(None);
        }
        // Created here unless there is a store already, made before or by another process at
        // this moment (the creation holds the write lock, so one of them makes it).
        if !store.create_if_new(campaign)? {
            store.check_format()?;
            store.check_campaign(campaign)?;
            // The same campaign with other repetitions: the store keeps its trials and
            // records what was last asked (reports count the trials themselves).
            let campaign_json = serde_json::to_string(campaign).expect("campaigns serialize");
            if store.meta("campaign")? != campaign_json {
                store.connection.execute(
                    "UPDATE meta SET value = ?1 WHERE key = 'campaign'",
                    params![campaign_json],
                )?;
            }
        }
        Ok(Some(store))
    }

    /// Deletes every table of the store in one transaction, unless another run is writing
    /// it ([`Error::StoreInUse`]).
    fn empty(&self) -> Result<()> {
        self.connection.execute_batch("BEGIN IMMEDIATE;")?;
        let result = (|| {
            self.create_run_tables()?;
            if let Some(holder) = self.live_runs(None)?.into_iter().next() {
                return Err(Error::StoreInUse {
                    store: self.path.clone(),
                    host: holder.1.host,
                    pid: holder.1.pid,
                });
            }
            let tables: Vec<String> = self
                .connection
                .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")?
                .query_map([], |row| row.get(0))?
                .collect::<rusqlite::Result<_>>()?;
            for table in tables {
                self.connection
                    .execute_batch(&format!("DROP TABLE \"{}\";", table.replace('"', "\"\"")))?;
            }
            Ok(())
        })();
        match result {
            Ok(()) => self.connection.execute_batch("COMMIT;")?,
            Err(_) => self.connection.execute_batch("ROLLBACK;")?,
        }
        result
    }

    /// The `runs` and `claims` tables, where a store made before them lacks them.
    fn create_run_tables(&self) -> Result<()> {
        self.connection.execute_batch(
            "CREATE TABLE IF NOT EXISTS runs (
                 id TEXT PRIMARY KEY,
                 host TEXT NOT NULL,
                 pid INTEGER NOT NULL,
                 started INTEGER NOT NULL,
                 heartbeat INTEGER NOT NULL
             ) WITHOUT ROWID;
             CREATE TABLE IF NOT EXISTS claims (
                 point TEXT NOT NULL,
                 repetition INTEGER NOT NULL,
                 run TEXT NOT NULL,
                 PRIMARY KEY (point, repetition)
             ) WITHOUT ROWID;",
        )?;
        Ok(())
    }

    /// The runs registered in the store that are alive, other than `except`, by id; the
    /// rows (and claims) of runs that are gone are deleted on the way. Call inside a write
    /// transaction.
    fn live_runs(&self, except: Option<&str>) -> Result<Vec<(String, RunHolder)>> {
        let now = now_seconds();
        let rows: Vec<(String, String, i64, i64, i64)> = self
            .connection
            .prepare("SELECT id, host, pid, started, heartbeat FROM runs")?
            .query_map([], |row| {
                Ok((
                    row.get(0)?,
                    row.get(1)?,
                    row.get(2)?,
                    row.get(3)?,
                    row.get(4)?,
                ))
            })?
            .collect::<rusqlite::Result<_>>()?;
        let mut live = Vec::new();
        for (id, host, pid, started, heartbeat) in rows {
            if except == Some(id.as_str()) {
                continue;
            }
            if run_is_alive(&host, pid as u32, started, heartbeat, now) {
                let pid = pid as u32;
                live.push((id, RunHolder { host, pid }));
            } else {
                self.connection
                    .execute("DELETE FROM claims WHERE run = ?1", [&id])?;
                self.connection
                    .execute("DELETE FROM runs WHERE id = ?1", [&id])?;
            }
        }
        Ok(live)
    }

    /// Registers this process's run in the store (a writable one), so that other runs see
    /// it: its claims are its own while it lives, and the store is not deleted under it. A
    /// heartbeat thread keeps the registration fresh; [`end_run`](Self::end_run) (or
    /// dropping the store) removes it and its claims.
    pub fn begin_run(&mut self) -> Result<()> {
        if self.run.is_some() || !self.writable {
            return Ok(());
        }
        self.create_run_tables()?;
        let (host, pid, started) = this_process().clone();
        static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let id = format!(
            "{host}:{pid}:{started}:{}",
            RUNS.fetch_add(1, Ordering::Relaxed)
        );
        self.connection.execute(
            "INSERT OR REPLACE INTO runs (id, host, pid, started, heartbeat) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![id, host, pid as i64, started, now_seconds()],
        )?;
        let stop = Arc::new(AtomicBool::new(false));
        let heart = {
            let (stop, path, id) = (stop.clone(), self.path.clone(), id.clone());
            std::thread::spawn(move || {
                let Ok(connection) = Connection::open(&path) else {
                    return;
                };
                let _ = connection.busy_timeout(Duration::from_secs(10));
                while !stop.load(Ordering::Relaxed) {
                    std::thread::park_timeout(HEARTBEAT);
                    let _ = connection.execute(
                        "UPDATE runs SET heartbeat = ?1 WHERE id = ?2",
                        params![now_seconds(), id],
                    );
                }
                let _ = connection.execute("DELETE FROM claims WHERE run = ?1", [&id]);
                let _ = connection.execute("DELETE FROM runs WHERE id = ?1", [&id]);
            })
        };
        self.run = Some(ActiveRun {
            id,
            stop,
            heart: Some(heart),
        });
        Ok(())
    }

    /// Ends this process's run on the store (see [`begin_run`](Self::begin_run)): its
    /// registration and claims are removed.
    pub fn end_run(&mut self) {
        self.run = None;
    }

    /// Claims `trials` (point key, repetition) for this run, in one transaction: a trial
    /// stored is [`ClaimState::Stored`], one claimed by another live run
    /// [`ClaimState::Held`], any other (unclaimed, or claimed by a run that is gone) this
    /// run's from now ([`ClaimState::Claimed`]). Without [`begin_run`](Self::begin_run)
    /// every trial not stored is claimed, as a run alone would.
    pub fn claim(&mut self, trials: &[(&str, u64)]) -> Result<Vec<ClaimState>> {
        let Some(run) = self.run.as_ref().map(|r| r.id.clone()) else {
            return Ok(vec![ClaimState::Claimed; trials.len()]);
        };
        self.connection.execute_batch("BEGIN IMMEDIATE;")?;
        let result = self.claim_in_transaction(&run, trials);
        match result {
            Ok(_) => self.connection.execute_batch("COMMIT;")?,
            Err(_) => self.connection.execute_batch("ROLLBACK;")?,
        }
        result
    }

    fn claim_in_transaction(&self, run: &str, trials: &[(&str, u64)]) -> Result<Vec<ClaimState>> {
        let others: HashSet<String> = self
            .live_runs(Some(run))?
            .into_iter()
            .map(|(id, _)| id)
            .collect();
        let mut stored = self
            .connection
            .prepare_cached("SELECT 1 FROM trials WHERE point = ?1 AND repetition = ?2")?;
        let mut holder = self
            .connection
            .prepare_cached("SELECT run FROM claims WHERE point = ?1 AND repetition = ?2")?;
        let mut take = self.connection.prepare_cached(
            "INSERT OR REPLACE INTO claims (point, repetition, run) VALUES (?1, ?2, ?3)",
        )?;
        let mut states = Vec::with_capacity(trials.len());
        for &(point, repetition) in trials {
            let repetition = repetition as i64;
            if stored.exists(params![point, repetition])? {
                states.push(ClaimState::Stored);
                continue;
            }
            if !others.is_empty() {
                let held: Option<String> = holder
                    .query_row(params![point, repetition], |row| row.get(0))
                    .optional()?;
                if held.is_some_and(|h| others.contains(&h)) {
                    states.push(ClaimState::Held);
                    continue;
                }
            }
            take.execute(params![point, repetition, run])?;
            states.push(ClaimState::Claimed);
        }
        Ok(states)
    }

    /// Errors unless the store was made from `campaign` ([`Error::StoreMismatch`]).
    fn check_campaign(&self, campaign: &Campaign) -> Result<()> {
        let (name, digest) = (self.meta("campaign_name")?, self.meta("campaign_digest")?);
        if digest != campaign.digest() {
            return Err(Error::StoreMismatch {
                store: self.path.clone(),
                trials: self.count()?,
                stored: format!("`{name}` (digest {digest})"),
                given: format!("`{}` (digest {})", campaign.name, campaign.digest()),
            });
        }
        Ok(())
    }

    /// Opens an existing store to read (reports, exports). A store in a folder navfi may
    /// not write (where SQLite cannot make the shared-memory file a WAL store's readers
    /// need) is read as an immutable file, provided no write-ahead log is left beside it
    /// (its trials would be missed; then this is the error of the first attempt).
    pub fn open_read_only(path: &Path) -> Result<Self> {
        let shown = path.display().to_string();
        refuse_folder(path)?;
        if !path.exists() {
            return Err(Error::NotAStore {
                store: shown,
                reason: "no such file".into(),
            });
        }
        let connection = match connect_read_only(path, false) {
            Err(error) if cannot_write(&error) && !has_write_ahead_log(path) => {
                connect_read_only(path, true)
            }
            other => other,
        }
        .map_err(|e| opening_error(&shown, e))?;
        let store = Self {
            connection,
            path: shown,
            writable: false,
            digest: None,
            run: None,
        };
        store.check_format()?;
        Ok(store)
    }

    /// Every point's summary (estimates with intervals) from the stored trials, in the
    /// campaign's order.
    pub fn summaries(&self) -> Result<Vec<crate::summary::PointSummary>> {
        let points: Vec<(String, crate::campaign::Axes)> = self
            .campaign()?
            .points
            .into_iter()
            .map(|p| (p.key, p.axes))
            .collect();
        Ok(crate::summary::summarize(&points, &self.records()?))
    }

    /// Whether trials may be written to the store (false when opened read-only).
    pub fn is_writable(&self) -> bool {
        self.writable
    }

    /// Creates the tables and metadata unless the file has them; whether it created them.
    fn create_if_new(&self, campaign: &Campaign) -> Result<bool> {
        self.connection.execute_batch("BEGIN IMMEDIATE;")?;
        let exists: i64 = self.connection.query_row(
            "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'meta'",
            [],
            |row| row.get(0),
        )?;
        if exists > 0 {
            self.connection.execute_batch("ROLLBACK;")?;
            return Ok(false);
        }
        self.create_tables()?;
        let campaign_json = serde_json::to_string(campaign).expect("campaigns serialize");
        for (key, value) in [
            ("format", FORMAT.to_string()),
            ("campaign_name", campaign.name.clone()),
            ("campaign_digest", campaign.digest()),
            ("campaign", campaign_json),
            ("navfi_version", env!("CARGO_PKG_VERSION").to_string()),
        ] {
            self.connection.execute(
                "INSERT INTO meta (key, value) VALUES (?1, ?2)",
                params![key, value],
            )?;
        }
        for (ordinal, point) in campaign.points.iter().enumerate() {
            let axes = serde_json::to_string(&point.axes).expect("axes serialize");
            self.connection.execute(
                "INSERT INTO points (key, ordinal, axes) VALUES (?1, ?2, ?3)",
                params![point.key, ordinal as i64, axes],
            )?;
        }
        self.connection.execute_batch("COMMIT;")?;
        Ok(true)
    }

    /// Merges the stores at `inputs` (shards of one campaign: the same digest) into a store
    /// at `output`, created from the first input's campaign if it does not exist. A trial in
    /// several inputs is kept once (trials are pure functions of their keys, so the copies
    /// agree). Returns the number of trials in the output.
    pub fn merge(output: &Path, inputs: &[&Path]) -> Result<u64> {
        let Some(first) = inputs.first() else {
            return Err(Error::Usage("merge needs at least one input store".into()));
        };
        let sources = inputs
            .iter()
            .map(|p| Store::open_read_only(p))
            .collect::<Result<Vec<_>>>()?;
        let digest = sources[0].meta("campaign_digest")?;
        for source in &sources[1..] {
            let other = source.meta("campaign_digest")?;
            if other != digest {
                return Err(Error::Usage(format!(
                    "merge: {} holds campaign `{}` (digest {other}) and {} campaign `{}` (digest {digest}): merge only shards of one campaign",
                    source.path,
                    source.meta("campaign_name")?,
                    sources[0].path,
                    sources[0].meta("campaign_name")?,
                )));
            }
            if source.meta("campaign")? != sources[0].meta("campaign")? {
                return Err(Error::Usage(format!(
                    "merge: {} and {} were run with different repetitions; run both to the same count (navfi run FILE --repetitions N --store S) before merging, so the merged store says how many it holds",
                    source.path, sources[0].path
                )));
            }
        }
        drop(sources);
        let existed = output.exists() && !being_created(output);
        if existed {
            // Read first: a file that is not a navfi store is left exactly as it is.
            Store::open_read_only(output)?;
        }
        let shown = output.display().to_string();
        let connection = (|| {
            let connection = Connection::open(output)?;
            connection.busy_timeout(Duration::from_secs(10))?;
            connection.pragma_update(None, "journal_mode", "WAL")?;
            Ok(connection)
        })()
        .map_err(|e| opening_error(&shown, e))?;
        let store = Self {
            connection,
            path: shown,
            writable: true,
            digest: None,
            run: None,
        };
        if existed {
            store.check_format()?;
            let have = store.meta("campaign_digest")?;
            if have != digest {
                return Err(Error::Usage(format!(
                    "merge: the output {} holds campaign `{}` (digest {have}), not the shards' (from {}, digest {digest}): give another output store",
                    store.path,
                    store.meta("campaign_name")?,
                    first.display(),
                )));
            }
        }
        for (i, input) in inputs.iter().enumerate() {
            let name = input.to_str().ok_or_else(|| {
                Error::Usage(format!("store path {} is not UTF-8", input.display()))
            })?;
            store
                .connection
                .execute("ATTACH DATABASE ?1 AS source", [name])?;
            let copy = |sql: &str| store.connection.execute_batch(sql).map_err(Error::from);
            let result = (|| -> Result<()> {
                copy("BEGIN;")?;
                if i == 0 && !existed {
                    store.create_tables()?;
                    copy(
                        "INSERT INTO meta SELECT * FROM source.meta; INSERT INTO points SELECT * FROM source.points;",
                    )?;
                }
                copy("INSERT OR IGNORE INTO trials SELECT * FROM source.trials; COMMIT;")
            })();
            store.connection.execute_batch("DETACH DATABASE source;")?;
            result?;
        }
        store.count()
    }

    fn create_tables(&self) -> Result<()> {
        self.connection.execute_batch(
            "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
             CREATE TABLE points (key TEXT PRIMARY KEY, ordinal INTEGER NOT NULL, axes TEXT NOT NULL);
             CREATE TABLE trials (
                 point TEXT NOT NULL,
                 repetition INTEGER NOT NULL,
                 seed INTEGER NOT NULL,
                 success INTEGER NOT NULL,
                 metrics TEXT NOT NULL,
                 faults_applied INTEGER NOT NULL,
                 faults_digest TEXT NOT NULL,
                 duration_us INTEGER NOT NULL,
                 PRIMARY KEY (point, repetition)
             ) WITHOUT ROWID;",
        )?;
        Ok(())
    }

    fn check_format(&self) -> Result<()> {
        let format: std::result::Result<String, _> =
            self.connection
                .query_row("SELECT value FROM meta WHERE key = 'format'", [], |row| {
                    row.get(0)
                });
        match format {
            Ok(f) if f == FORMAT => Ok(()),
            Ok(other) => Err(Error::NotAStore {
                store: self.path.clone(),
                reason: format!("store format {other}, this navfi reads {FORMAT}"),
            }),
            Err(error) => Err(opening_error(&self.path, error)),
        }
    }

    /// The campaign the store was made from, as a type ([`Error::NotAStore`] if its
    /// metadata does not decode).
    pub fn campaign(&self) -> Result<StoredCampaign> {
        serde_json::from_str(&self.meta("campaign")?).map_err(|e| Error::NotAStore {
            store: self.path.clone(),
            reason: format!("campaign metadata: {e}"),
        })
    }

    /// A metadata value (`campaign_name`, `campaign_digest`, `campaign` JSON, `navfi_version`);
    /// one the store lacks is [`Error::NotAStore`] (a damaged store), naming the key.
    pub fn meta(&self, key: &str) -> Result<String> {
        self.connection
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |row| {
                row.get(0)
            })
            .optional()?
            .ok_or_else(|| Error::NotAStore {
                store: self.path.clone(),
                reason: format!(
                    "its metadata has no `{key}` (a damaged store: the trials are still in its `trials` table, `navfi merge` cannot restore them without it)"
                ),
            })
    }

    /// The path the store was opened at.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The repetitions already stored, by point key.
    pub fn finished(&self) -> Result<HashMap<String, HashSet<u64>>> {
        let mut statement = self
            .connection
            .prepare("SELECT point, repetition FROM trials")?;
        let mut done: HashMap<String, HashSet<u64>> = HashMap::new();
        let rows = statement.query_map([], |row| {
            Ok((row.get::<_, String>(0)?, row.get::<_, i64>(1)? as u64))
        })?;
        for row in rows {
            let (point, repetition) = row?;
            done.entry(point).or_default().insert(repetition);
        }
        Ok(done)
    }

    /// Writes `records` in one transaction; a trial already stored is left as it is. A
    /// store that no longer holds the campaign it was opened for (another run deleted it
    /// and made another campaign's there) is [`Error::StoreReplaced`], and nothing is
    /// written into it.
    pub fn insert(&mut self, records: &[TrialRecord]) -> Result<()> {
        let path = self.path.clone();
        self.insert_batch(records)
            .map_err(|e| writing_error(&path, records.len(), e))
    }

    fn insert_batch(&mut self, records: &[TrialRecord]) -> Result<()> {
        let transaction = self
            .connection
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        if let Some(digest) = &self.digest {
            let now: Option<String> = transaction
                .query_row(
                    "SELECT value FROM meta WHERE key = 'campaign_digest'",
                    [],
                    |row| row.get(0),
                )
                .optional()
                .or_else(|e| match e.to_string().contains("no such table") {
                    true => Ok(None),
                    false => Err(e),
                })?;
            if now.as_ref() != Some(digest) {
                return Err(Error::StoreReplaced {
                    store: self.path.clone(),
                    pending: records.len() as u64,
                });
            }
        }
        {
            let mut statement = transaction.prepare_cached(
                "INSERT OR IGNORE INTO trials
                 (point, repetition, seed, success, metrics, faults_applied, faults_digest, duration_us)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            )?;
            for record in records {
                let metrics = serde_json::to_string(&record.metrics).expect("metrics serialize");
                statement.execute(params![
                    record.point,
                    record.repetition as i64,
                    record.seed as i64,
                    record.metrics.success as i64,
                    metrics,
                    record.faults_applied as i64,
                    record.faults_digest,
                    record.duration_us as i64,
                ])?;
            }
        }
        transaction.commit()?;
        Ok(())
    }

    /// Every stored trial, in campaign point order, then repetition.
    pub fn records(&self) -> Result<Vec<TrialRecord>> {
        let mut statement = self.connection.prepare(
            "SELECT t.point, t.repetition, t.seed, t.metrics, t.faults_applied, t.faults_digest, t.duration_us
             FROM trials t LEFT JOIN points p ON p.key = t.point
             ORDER BY p.ordinal, t.point, t.repetition",
        )?;
        let rows = statement.query_map([], |row| {
            Ok((
                row.get::<_, String>(0)?,
                row.get::<_, i64>(1)? as u64,
                row.get::<_, i64>(2)? as u64,
                row.get::<_, String>(3)?,
                row.get::<_, i64>(4)? as u64,
                row.get::<_, String>(5)?,
                row.get::<_, i64>(6)? as u64,
            ))
        })?;
        let mut records = Vec::new();
        for row in rows {
            let (point, repetition, seed, metrics, faults_applied, faults_digest, duration_us) =
                row?;
            let metrics: Metrics =
                serde_json::from_str(&metrics).map_err(|e| Error::BadRecord {
                    point: point.clone(),
                    repetition,
                    message: e.to_string(),
                })?;
            records.push(TrialRecord {
                point,
                repetition,
                seed,
                metrics,
                faults_applied,
                faults_digest,
                duration_us,
            });
        }
        Ok(records)
    }

    /// Number of stored trials.
    pub fn count(&self) -> Result<u64> {
        Ok(self
            .connection
            .query_row("SELECT COUNT(*) FROM trials", [], |row| {
                row.get::<_, i64>(0)
            })? as u64)
    }
}

/// A read-only connection to the store at `path` that has read from it (a folder without
/// write access fails at the first read of a WAL store, not at opening); `immutable`: as a
/// file nothing changes (no locks, no shared memory), by SQLite's `immutable` URI flag.
fn connect_read_only(path: &Path, immutable: bool) -> rusqlite::Result<Connection> {
    let connection = if immutable {
        let mut uri = String::from("file:");
        for c in path.display().to_string().chars() {
            match c {
                '%' | '?' | '#' => uri.push_str(&format!("%{:02X}", c as u32)),
                c => uri.push(c),
            }
        }
        uri.push_str("?immutable=1");
        Connection::open_with_flags(
            uri,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI,
        )?
    } else {
        Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)?
    };
    // A store another process is creating or writing is waited for, not refused.
    connection.busy_timeout(std::time::Duration::from_secs(10))?;
    connection.query_row("SELECT COUNT(*) FROM sqlite_master", [], |row| {
        row.get::<_, i64>(0)
    })?;
    Ok(connection)
}

/// [`Error::Usage`] for a folder given as a store (SQLite would say only "disk I/O error").
fn refuse_folder(path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(Error::Usage(format!(
            "store {}: that is a folder; give a file in it, e.g. {}",
            path.display(),
            path.join("campaign.sqlite").display()
        )));
    }
    Ok(())
}

/// What a failed write of `count` trials to the store at `path` says: the cause named
/// (read-only, disk full, I/O), and that the trials stored before are kept.
fn writing_error(path: &str, count: usize, error: Error) -> Error {
    use rusqlite::ErrorCode;
    let Error::Sqlite(rusqlite::Error::SqliteFailure(failure, _)) = &error else {
        return error;
    };
    let cause = match failure.code {
        ErrorCode::ReadOnly | ErrorCode::PermissionDenied => {
            "navfi may not write it here (a read-only file or folder)"
        }
        ErrorCode::DiskFull => "the disk is full",
        ErrorCode::SystemIoFailure => "the disk failed to write (full, gone or failing?)",
        _ => return error,
    };
    Error::Usage(format!(
        "store {path}: {cause}; {count} finished trials were not written (the trials stored before are kept): fix that and run again to resume"
    ))
}

/// Whether an SQLite error says navfi may not write the file or its folder here.
fn cannot_write(error: &rusqlite::Error) -> bool {
    use rusqlite::ErrorCode;
    matches!(
        error,
        rusqlite::Error::SqliteFailure(failure, _)
            if matches!(
                failure.code,
                ErrorCode::CannotOpen | ErrorCode::ReadOnly | ErrorCode::PermissionDenied
            )
    )
}

/// Whether a non-empty write-ahead log lies beside the store at `path`.
fn has_write_ahead_log(path: &Path) -> bool {
    std::fs::metadata(format!("{}-wal", path.display())).is_ok_and(|m| m.len() > 0)
}

/// What an SQLite error on opening the store at `path` says about it: the real cause,
/// named (not a database, corrupt, locked by another process, not openable here, not a
/// navfi store), rather than one message for all.
fn opening_error(path: &str, error: rusqlite::Error) -> Error {
    use rusqlite::ErrorCode;
    let store = path.to_string();
    let code = match &error {
        rusqlite::Error::SqliteFailure(failure, _) => Some(failure.code),
        _ => None,
    };
    match code {
        Some(ErrorCode::NotADatabase) => Error::NotAStore {
            store,
            reason: "not an SQLite database (another kind of file, or a damaged store)".into(),
        },
        Some(ErrorCode::DatabaseCorrupt) => Error::NotAStore {
            store,
            reason: "the SQLite file is corrupt (cut short or overwritten?)".into(),
        },
        Some(ErrorCode::DatabaseBusy | ErrorCode::DatabaseLocked) => Error::StoreBusy {
            store,
            reason: error.to_string(),
        },
        Some(ErrorCode::CannotOpen | ErrorCode::ReadOnly | ErrorCode::PermissionDenied) => {
            Error::Usage(format!(
                "store {store}: cannot open it here ({error}): does its folder exist, and may navfi write there?"
            ))
        }
        _ if error.to_string().contains("no such table") => Error::NotAStore {
            store,
            reason: "an SQLite database without navfi's tables (not a navfi store)".into(),
        },
        _ => Error::Sqlite(error),
    }
}

/// Whether the file at `path` is a store another run is creating right now: empty, or an
/// SQLite database without a single table yet (nothing in it to lose).
pub(crate) fn being_created(path: &Path) -> bool {
    if std::fs::metadata(path).is_ok_and(|m| m.len() == 0) {
        return true;
    }
    let Ok(connection) = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY) else {
        return false;
    };
    let _ = connection.busy_timeout(std::time::Duration::from_secs(10));
    connection
        .query_row("SELECT COUNT(*) FROM sqlite_master", [], |row| {
            row.get::<_, i64>(0)
        })
        .is_ok_and(|tables| tables == 0)
}
