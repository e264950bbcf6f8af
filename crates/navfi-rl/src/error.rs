//! The one error type of navfi-rl.

use thiserror::Error;

/// Everything that can go wrong in navfi-rl.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A map that does not parse or cannot be played; `line` and `column` count from 1 and
    /// are 0 where the problem has no single place (e.g. no source at all).
    #[error("{}", map_message(origin, *line, *column, reason))]
    BadMap {
        /// Where the map came from (a file name, or `<text>`).
        origin: String,
        /// Line of the problem, from 1; 0 when it has no single place.
        line: usize,
        /// Column of the problem, from 1; 0 when it has no single place.
        column: usize,
        /// What is wrong.
        reason: String,
    },
    /// A setting outside its range.
    #[error("setting `{name}` = {value}: {reason}")]
    BadSetting {
        /// The setting's name.
        name: &'static str,
        /// Its value, as text.
        value: String,
        /// The range it must be in.
        reason: &'static str,
    },
    /// A checkpoint that does not fit the run it should resume.
    #[error("checkpoint: {reason}")]
    Checkpoint {
        /// What does not fit.
        reason: String,
    },
    /// A network could not be built, loaded or saved (navfi-nn said why).
    #[error(transparent)]
    Network(#[from] navfi_nn::Error),
    /// A fault could not be injected (a selector that does not fit the policy's format, or a
    /// count larger than its bits).
    #[error("fault `{spec}`: {source}")]
    Fault {
        /// The fault specification, as text.
        spec: String,
        /// What navfi-core said.
        source: navfi_core::Error,
    },
    /// A fault timed after the run ends (it would inject nothing, silently).
    #[error("fault `{spec}`: {when} is past the run, whose last is {last}")]
    PastTheRun {
        /// The fault specification, as text.
        spec: String,
        /// Its timing: `episode K` or `step K`.
        when: String,
        /// The run's last episode or step, as text (`episode N` or `step N`).
        last: String,
    },
    /// A fault timed at a random step that no run drew (it would inject nothing, silently):
    /// only a run of known length (drone fine-tuning) draws one.
    #[error(
        "fault `{spec}`: a random step is drawn by a trial of known length (a drone fine-tuning campaign); here give step=K"
    )]
    UndrawnStep {
        /// The fault specification, as text.
        spec: String,
    },
    /// A fault whose site pattern matches none of the policy's sites (it would inject
    /// nothing, silently).
    #[error("fault `{spec}`: site `{pattern}` matches none of the policy's sites ({sites})")]
    NoSuchSite {
        /// The fault specification, as text.
        spec: String,
        /// Its site pattern.
        pattern: String,
        /// The sites there are, comma-separated.
        sites: String,
    },
}

fn map_message(origin: &str, line: usize, column: usize, reason: &str) -> String {
    match (line, column) {
        (0, _) => format!("{origin}: {reason}"),
        (line, 0) => format!("{origin}:{line}: {reason}"),
        (line, column) => format!("{origin}:{line}:{column}: {reason}"),
    }
}

/// `Err(`[`Error::BadSetting`]`)`: what every settings type's `validate` returns.
pub(crate) fn bad_setting<T>(name: &'static str, value: String, reason: &'static str) -> Result<T> {
    Err(Error::BadSetting {
        name,
        value,
        reason,
    })
}

/// Shorthand for results of navfi-rl.
pub type Result<T, E = Error> = std::result::Result<T, E>;
