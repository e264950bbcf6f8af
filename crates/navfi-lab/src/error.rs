//! The one error type of navfi-lab.

use thiserror::Error;

/// Everything that can go wrong in navfi-lab.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// A campaign file that does not parse or holds a value out of range. `line` and
    /// `column` count from 1 (0: the whole file).
    #[error("{file}:{line}:{column}: {message}")]
    Campaign {
        /// The campaign file.
        file: String,
        /// Line of the problem.
        line: usize,
        /// Column of the problem.
        column: usize,
        /// What is wrong, naming the key.
        message: String,
    },
    /// A store made from another campaign (or another version of it).
    #[error(
        "store {store} was made from campaign {stored} and holds {trials} of its trials, not \
         from this one ({given}); use another --store, or --delete-store to delete that store \
         and its {trials} trials"
    )]
    StoreMismatch {
        /// The store's path.
        store: String,
        /// Trials it holds (that deleting it would lose).
        trials: u64,
        /// The campaign in the store: `` `name` (digest D) ``.
        stored: String,
        /// The campaign given, written the same way.
        given: String,
    },
    /// A request that cannot be carried out as asked (a shard of a target-margin campaign, a
    /// merge of nothing).
    #[error("{0}")]
    Usage(String),
    /// A file that is not a navfi store.
    #[error("{store} is not a navfi store: {reason}")]
    NotAStore {
        /// The path.
        store: String,
        /// Why.
        reason: String,
    },
    /// Another process holds the store (a run writing it, or creating it at this moment).
    #[error(
        "store {store} is locked by another process ({reason}); wait for it, or use another --store"
    )]
    StoreBusy {
        /// The path.
        store: String,
        /// What SQLite said.
        reason: String,
    },
    /// A store another run is writing now, which was asked to be deleted.
    #[error(
        "store {store} is in use by another run (process {pid} on {host}); it is not deleted while that run writes it: wait for it to end, or use another --store"
    )]
    StoreInUse {
        /// The path.
        store: String,
        /// The other run's host.
        host: String,
        /// Its process id.
        pid: u32,
    },
    /// A store deleted (and made anew for another campaign) by another run while this run
    /// was writing it.
    #[error(
        "store {store} was deleted by another run (navfi run --delete-store) while this run wrote it; {pending} finished trials were not written into the other campaign's store: run again with another --store"
    )]
    StoreReplaced {
        /// The path.
        store: String,
        /// Trials this run had finished and did not write.
        pending: u64,
    },
    /// A store navfi may only read here (the file or its folder is not writable) with
    /// trials still to run.
    #[error(
        "store {store}: {pending} trials still to run, but navfi may not write it here (the file or its folder is read-only); run it where it can be written, or copy it there"
    )]
    StoreReadOnly {
        /// The path.
        store: String,
        /// Trials the campaign still lacks.
        pending: u64,
    },
    /// The SQLite store failed. SQLite's words are the message; they are not kept as a
    /// source as well, which would print them twice.
    #[error("store: {0}")]
    Sqlite(rusqlite::Error),
    /// A trial failed (settings the system refused, a fault that does not fit it).
    #[error("trial {point} #{repetition}: {source}")]
    Trial {
        /// The point key.
        point: String,
        /// The repetition.
        repetition: u64,
        /// What the system said (boxed: it is large, and rare).
        source: Box<navfi_rl::Error>,
    },
    /// A Gymnasium trial the environment's side could not finish (an exception in the
    /// Python driver or the environment, a trial left incomplete).
    #[error("trial {point} #{repetition}: {message}")]
    Environment {
        /// The point key.
        point: String,
        /// The repetition.
        repetition: u64,
        /// What went wrong, as the driver said it.
        message: String,
    },
    /// A Gymnasium campaign asked of the binary: its environment is stepped from Python.
    #[error(
        "{file} steps the Gymnasium environment `{id}` from Python: run it with `python -m navfi run {file}` (the same flags; pip install ./python), not navfi run"
    )]
    NeedsPython {
        /// The campaign file.
        file: String,
        /// The environment id.
        id: String,
    },
    /// Writing a report or export failed.
    #[error("{path}: {source}")]
    Io {
        /// The path written.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Drawing a plot failed.
    #[error("plot {name}: {message}")]
    Plot {
        /// The plot's file name.
        name: String,
        /// What the plotting library said.
        message: String,
    },
    /// A stored record that does not decode (a damaged or foreign store).
    #[error("stored record {point} #{repetition}: {message}")]
    BadRecord {
        /// The point key.
        point: String,
        /// The repetition.
        repetition: u64,
        /// What is wrong.
        message: String,
    },
}

impl Error {
    /// Whether the user's input is at fault (a campaign file, a store that is not theirs to
    /// reuse), rather than the machine: commands exit with 2 for these.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            Self::Campaign { .. }
                | Self::StoreMismatch { .. }
                | Self::NotAStore { .. }
                | Self::StoreReadOnly { .. }
                | Self::StoreInUse { .. }
                | Self::NeedsPython { .. }
                | Self::Usage(_)
        )
    }
}

impl From<rusqlite::Error> for Error {
    fn from(error: rusqlite::Error) -> Self {
        Self::Sqlite(error)
    }
}

/// Shorthand for results of navfi-lab.
pub type Result<T, E = Error> = std::result::Result<T, E>;
