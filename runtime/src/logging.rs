//! Logging setup (`tracing-subscriber`): human-readable or JSON lines on
//! stderr, filtered by `RUST_LOG` when it is set, otherwise by `log.filter`.
//!
//! Every actor generation runs inside an `actor` span carrying its name and
//! `generation` (restart count), so each event says which actor and which
//! restart it came from. "pretty" is the one-line human format (a daemon's
//! stderr goes to a journal line by line); "json" is one JSON object per
//! event with the span fields, for machines.

use std::io::IsTerminal;

use cogmap_config::schema::{LogFormat, LogSection};
use tracing_subscriber::EnvFilter;

use crate::error::CommandError;

/// The filter: `RUST_LOG` wins over the config's `log.filter`.
pub fn filter(log: &LogSection) -> Result<EnvFilter, CommandError> {
    match std::env::var("RUST_LOG") {
        Ok(env) if !env.trim().is_empty() => EnvFilter::try_new(&env)
            .map_err(|e| CommandError::Input(format!("RUST_LOG={env:?}: invalid filter: {e}"))),
        _ => EnvFilter::try_new(&log.filter).map_err(|e| {
            CommandError::Input(format!(
                "log.filter = {:?}: invalid tracing filter: {e}",
                log.filter
            ))
        }),
    }
}

/// Installs the global subscriber. A second call (tests running several
/// commands in one process) keeps the first subscriber and succeeds.
pub fn init(log: &LogSection) -> Result<(), CommandError> {
    let filter = filter(log)?;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let result = match log.format {
        LogFormat::Pretty => builder
            .with_ansi(std::io::stderr().is_terminal())
            .try_init(),
        LogFormat::Json => builder
            .json()
            .with_current_span(true)
            .with_span_list(true)
            .try_init(),
    };
    // Already installed: fine, the first one stays.
    if result.is_ok() {
        install_panic_hook();
    }
    Ok(())
}

/// Routes panics (a failing actor's included) through tracing, so they come
/// out in the configured format, inside the panicking actor's span. The
/// standard report (with a backtrace) follows only when `RUST_BACKTRACE` is set.
fn install_panic_hook() {
    let standard = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let location = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let payload = info.payload();
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "non-text panic payload".into());
        tracing::error!(%location, panic = %message, "panic");
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            standard(info);
        }
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_config_filter_names_the_key() {
        if std::env::var_os("RUST_LOG").is_some() {
            return; // the environment overrides the config; nothing to check here
        }
        let log = LogSection {
            filter: "cogmap=[".into(),
            ..LogSection::default()
        };
        let err = filter(&log).unwrap_err();
        assert!(err.to_string().contains("log.filter"), "{err}");
        assert_eq!(err.exit_code(), 2);
        assert!(filter(&LogSection::default()).is_ok());
    }
}
