//! The store: one SQLite file per campaign run (or shard), one row per trial.
//!
//! WAL journal, trials written in batched transactions, `PRIMARY KEY (point, repetition)`:
//! a trial is written once, so a resumed run skips what is there and a merge of shards is a
//! union. The campaign (as JSON, with its digest) is kept in the store, so reports and
//! exports need nothing else, and a store refuses trials of another campaign.

use crate::campaign::{Campaign, StoredCampaign};
use crate::error::{Error, Result};
use crate::record::{Metrics, TrialRecord};
use rusqlite::{Connection, OpenFlags, params};
use std::collections::{HashMap, HashSet};
use std::path::Path;

const FORMAT: &str = "navfi-store-1";

/// An open store.
pub struct Store {
    connection: Connection,
    path: String,
    /// Whether trials may be written (false: opened read-only, see [`Store::open`]).
    writable: bool,
}

impl Store {
    /// Opens the store at `path` for `campaign`, creating it if there is none. An existing
    /// store of another campaign is [`Error::StoreMismatch`] unless `replace`, which deletes it
    /// first. The same campaign with other repetitions is the same store: running it adds
    /// only the trials the store lacks.
    ///
    /// A file at `path` that is not a navfi store (a campaign file, a CSV, anything else) is
    /// [`Error::NotAStore`] and is left as it is, `replace` or not: a store replaces only a
    /// store.
    ///
    /// A store of this campaign that navfi may not write here (a read-only file or folder) is
    /// opened read-only ([`is_writable`](Self::is_writable) false): a run whose trials are
    /// all in needs no writing, and [`run`](crate::run) refuses to start trials on it.
    pub fn open(path: &Path, campaign: &Campaign, replace: bool) -> Result<Self> {
        // Another run creating or writing the same store at this moment is waited for.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        loop {
            match Self::open_once(path, campaign, replace) {
                Err(Error::StoreBusy { .. }) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                other => return other,
            }
        }
    }

    fn open_once(path: &Path, campaign: &Campaign, replace: bool) -> Result<Self> {
        let shown = path.display().to_string();
        if path.exists() && !being_created(path) {
            // Checked read-only first, so that nothing is written to (or deleted from) a
            // file that is not ours.
            Self::open_read_only(path)?;
        }
        if replace {
            for suffix in ["", "-wal", "-shm"] {
                let file = format!("{}{suffix}", path.display());
                match std::fs::remove_file(&file) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(source) => return Err(Error::Io { path: file, source }),
                }
            }
        }
        let opened = (|| {
            let connection = Connection::open(path)?;
            connection.busy_timeout(std::time::Duration::from_secs(10))?;
            connection.pragma_update(None, "journal_mode", "WAL")?;
            connection.pragma_update(None, "synchronous", "NORMAL")?;
            Ok(connection)
        })();
        let connection = match opened {
            Ok(connection) => connection,
            Err(error) if !replace && cannot_write(&error) && path.exists() => {
                let store = Self::open_read_only(path)?;
                store.check_campaign(campaign)?;
                return Ok(store);
            }
            Err(error) => return Err(opening_error(&shown, error)),
        };
        let store = Self {
            connection,
            path: shown,
            writable: true,
        };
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
        Ok(store)
    }

    /// Errors unless the store was made from `campaign` ([`Error::StoreMismatch`]).
    fn check_campaign(&self, campaign: &Campaign) -> Result<()> {
        let (name, digest) = (self.meta("campaign_name")?, self.meta("campaign_digest")?);
        if digest != campaign.digest() {
            return Err(Error::StoreMismatch {
                store: self.path.clone(),
                stored: name,
                stored_digest: digest,
                given: campaign.name.clone(),
                given_digest: campaign.digest(),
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
        let existed = output.exists();
        let connection = Connection::open(output)?;
        connection.pragma_update(None, "journal_mode", "WAL")?;
        let store = Self {
            connection,
            path: output.display().to_string(),
            writable: true,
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

    /// A metadata value (`campaign_name`, `campaign_digest`, `campaign` JSON, `navfi_version`).
    pub fn meta(&self, key: &str) -> Result<String> {
        Ok(self
            .connection
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |row| {
                row.get(0)
            })?)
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

    /// Writes `records` in one transaction; a trial already stored is left as it is.
    pub fn insert(&mut self, records: &[TrialRecord]) -> Result<()> {
        let transaction = self.connection.transaction()?;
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

    /// SQLite's data version: it changes when another connection commits to the store.
    pub fn data_version(&self) -> Result<i64> {
        Ok(self
            .connection
            .query_row("PRAGMA data_version", [], |row| row.get(0))?)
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
