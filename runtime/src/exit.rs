//! How a touchplan binary ends: exit codes the supervisor can act on, and the process set-up
//! every binary does first (umask 077).
//!
//! A stage that cannot start because its configuration is wrong (a missing file, an unknown key,
//! a broken URDF, impossible parameters) exits with [`EX_CONFIG`] (78, sysexits.h): starting it
//! again cannot help, so the supervisor does not retry it and stops the start at once. A command
//! line it does not understand is [`EX_USAGE`] (64). Everything else is 1.
//!
//! ```no_run
//! use touchplan_runtime::exit::{ConfigContext, main_with};
//! fn run() -> anyhow::Result<()> {
//!     let text = std::fs::read_to_string("config/filter/default.toml").config_error()?;
//!     // ...
//!     Ok(())
//! }
//! fn main() -> std::process::ExitCode {
//!     main_with(run)
//! }
//! ```

use std::process::ExitCode;

/// Exit code of a configuration error (sysexits.h `EX_CONFIG`): not retried by the supervisor.
pub const EX_CONFIG: u8 = 78;
/// Exit code of a command line that cannot be parsed (sysexits.h `EX_USAGE`): not retried.
pub const EX_USAGE: u8 = 64;

/// Marks an error as a configuration error (exit code [`EX_CONFIG`]).
#[derive(Debug, thiserror::Error)]
#[error("configuration error")]
pub struct ConfigError;

/// `.config_error()` on a result: its error becomes a configuration error (with its own text
/// kept as the message).
pub trait ConfigContext<T> {
    /// The error, marked as a configuration error.
    fn config_error(self) -> anyhow::Result<T>;
}

impl<T, E> ConfigContext<T> for Result<T, E>
where
    E: Into<anyhow::Error>,
{
    fn config_error(self) -> anyhow::Result<T> {
        self.map_err(|e| {
            let e: anyhow::Error = e.into();
            // The marker is the root's context: `{:#}` prints "<the error>" first.
            anyhow::Error::new(Marked(format!("{e:#}"))).context(ConfigError)
        })
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Marked(String);

/// The exit code for an error: [`EX_CONFIG`] if it is (or wraps) a [`ConfigError`], else 1.
pub fn code_of(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<ConfigError>().is_some() {
        EX_CONFIG
    } else {
        1
    }
}

/// Restricts every file this process creates to its owner (umask 077): iceoryx2 creates some
/// of its shared-memory files world-accessible and tightens them afterwards, which leaves a
/// window; with this umask they are never accessible to anybody else, not even for a moment.
pub fn restrict_umask() {
    // SAFETY: umask cannot fail.
    unsafe { libc::umask(0o077) };
}

/// Runs a binary's `run`: umask 077 first, then the error (if any) printed with its causes and
/// the exit code of [`code_of`].
pub fn main_with(run: impl FnOnce() -> anyhow::Result<()>) -> ExitCode {
    restrict_umask();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = code_of(&e);
            let text = if code == EX_CONFIG {
                // "configuration error: <what>"
                let marker = ConfigError.to_string();
                let what: Vec<String> = e
                    .chain()
                    .map(|c| c.to_string())
                    .filter(|c| *c != marker)
                    .collect();
                format!("configuration error: {}", what.join(": "))
            } else {
                format!("{e:#}")
            };
            eprintln!("Error: {text}");
            ExitCode::from(code)
        }
    }
}

/// Parses the command line with clap; a bad one prints clap's message and exits with
/// [`EX_USAGE`] (`--help` and `--version` exit 0).
pub fn parse_args<P: clap::Parser>() -> P {
    match P::try_parse() {
        Ok(p) => p,
        Err(e) => {
            let code = if e.use_stderr() { EX_USAGE.into() } else { 0 };
            let _ = e.print();
            std::process::exit(code);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn a_config_error_keeps_its_text_and_its_code_through_context() {
        let e = std::fs::read_to_string("/nonexistent/touchplan.toml")
            .context("reading /nonexistent/touchplan.toml")
            .config_error()
            .context("starting the filter")
            .expect_err("the file does not exist");
        assert_eq!(code_of(&e), EX_CONFIG);
        let text = format!("{e:#}");
        assert!(text.contains("/nonexistent/touchplan.toml"), "{text}");
        let other = anyhow::anyhow!("socket gone");
        assert_eq!(code_of(&other), 1);
    }
}
