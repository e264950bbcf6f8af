//! Exit codes: 0 on success, 2 for usage and input errors, 1 for anything else.

use std::fmt;
use std::process::ExitCode;

/// Marks an error as the user's input being wrong (exit code 2). Wrap with
/// `anyhow::Error::new(InputError(..))` or [`input`].
#[derive(Debug)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        out.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// An input error with this message.
pub fn input(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(InputError(message.into()))
}

/// An error with its causes, each said once: a cause whose words the message already holds
/// (a library error that prints its source, then that source) is not said again.
pub fn message(error: &anyhow::Error) -> String {
    let mut message = error.to_string();
    for cause in error.chain().skip(1) {
        let text = cause.to_string();
        if !message.contains(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
    }
    message
}

/// Prints an error with its causes to stderr and picks the exit code.
pub fn report(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("navfi: error: {}", message(&error));
            if error.chain().any(|cause| cause.is::<InputError>()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Wrapped(std::io::Error);

    impl fmt::Display for Wrapped {
        fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(out, "store s.sqlite: {}", self.0)
        }
    }

    impl std::error::Error for Wrapped {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn each_cause_is_said_once() {
        let io = std::io::Error::other("disk I/O error");
        let error = anyhow::Error::new(Wrapped(io)).context("running quickstart");
        assert_eq!(
            message(&error),
            "running quickstart: store s.sqlite: disk I/O error"
        );
        let plain = anyhow::Error::new(std::io::Error::other("gone")).context("reading a.toml");
        assert_eq!(message(&plain), "reading a.toml: gone");
    }
}
