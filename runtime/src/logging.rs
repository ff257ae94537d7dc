//! Logging setup (`tracing-subscriber`): human-readable or JSON lines on
//! stderr, filtered by `RUST_LOG` when it is set, otherwise by `log.filter`.
//!
//! Every actor generation runs inside an `actor` span carrying its name and
//! `generation` (restart count), so each event says which actor and which
//! restart it came from. "pretty" is the one-line human format (a daemon's
//! stderr goes to a journal line by line); "json" is one JSON object per
//! event with the span fields, for machines.
//!
//! Timestamps are the wall clock (RFC 3339, UTC), except in a run in
//! simulated time (`cogmap sim`, `cogmap run` with `sim.real_time =
//! false`), which calls [`start_sim_clock`]: every line then carries the
//! simulated time since the run began, `t=123.4s` (the paused tokio clock;
//! a line logged outside the runtime repeats the last simulated time).
//!
//! Logging never takes the process down: a failed write to stderr (a full
//! disk, a closed pipe after `| head -2`) is swallowed and counted
//! ([`failed_writes`]), so the daemon still stops the robot and persists.
//!
//! The panic hook puts the robot first: it logs the panic (one line) and
//! returns at once, so the unwinding reaches the supervisor, which stops
//! the robot. The slow part of a panic report, resolving a backtrace
//! (`RUST_BACKTRACE` set: 100+ ms and ~100 MB of debug info), is captured
//! unresolved and printed by another thread after the robot's stop is
//! journaled (or after [`BACKTRACE_WAIT`] when no stop follows).

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use cogmap_config::schema::{LogFormat, LogSection};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::time::{FormatTime, SystemTime};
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
        .log_internal_errors(false)
        .with_timer(LogClock)
        .with_writer(|| QuietStderr);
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

/// The start of the simulated run whose time the log shows (None: the wall clock).
static SIM_EPOCH: Mutex<Option<tokio::time::Instant>> = Mutex::new(None);
/// The last simulated time shown, ms (for lines logged outside the runtime).
static LAST_SIM_MS: AtomicU64 = AtomicU64::new(0);

/// From now on, log lines carry the simulated time since this moment of the
/// current runtime's (paused) clock. Call it inside the runtime of a run in
/// simulated time.
pub fn start_sim_clock() {
    if let Ok(mut epoch) = SIM_EPOCH.lock() {
        *epoch = Some(tokio::time::Instant::now());
    }
    LAST_SIM_MS.store(0, Ordering::Relaxed);
}

/// The simulated time a log line shows now, if the log shows simulated time.
pub fn sim_time() -> Option<Duration> {
    let epoch = (*SIM_EPOCH.lock().ok()?)?;
    if tokio::runtime::Handle::try_current().is_err() {
        // Outside the runtime its clock cannot be read: the last time shown.
        return Some(Duration::from_millis(LAST_SIM_MS.load(Ordering::Relaxed)));
    }
    let t = tokio::time::Instant::now().saturating_duration_since(epoch);
    LAST_SIM_MS.fetch_max(t.as_millis() as u64, Ordering::Relaxed);
    Some(t)
}

/// The log's timestamps: simulated time after [`start_sim_clock`], else the wall clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogClock;

impl FormatTime for LogClock {
    fn format_time(&self, w: &mut Writer<'_>) -> std::fmt::Result {
        match sim_time() {
            Some(t) => write!(w, "t={:.1}s", t.as_secs_f64()),
            None => SystemTime.format_time(w),
        }
    }
}

/// Log writes to stderr that failed (and were dropped).
static FAILED_WRITES: AtomicU64 = AtomicU64::new(0);

/// How many log writes to stderr failed since the start.
pub fn failed_writes() -> u64 {
    FAILED_WRITES.load(Ordering::Relaxed)
}

/// stderr for the log: a failed write is counted and reported as done, so
/// no caller (tracing-subscriber, the panic hook) ever sees an error to
/// panic about.
struct QuietStderr;

impl Write for QuietStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match std::io::stderr().write(buf) {
            Ok(n) => Ok(n),
            Err(_) => {
                FAILED_WRITES.fetch_add(1, Ordering::Relaxed);
                Ok(buf.len())
            }
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if std::io::stderr().flush().is_err() {
            FAILED_WRITES.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }
}

/// The longest a panic's backtrace waits for the robot's stop before it is printed anyway.
pub const BACKTRACE_WAIT: Duration = Duration::from_secs(1);

/// Robot stops journaled so far (a generation counter the backtrace printers wait on).
static STOPS: Mutex<u64> = Mutex::new(0);
/// Wakes the backtrace printers when a stop is journaled.
static STOPPED: Condvar = Condvar::new();
/// Backtrace printers still running (for [`finish_panic_reports`]).
static PRINTERS: Mutex<Vec<std::thread::JoinHandle<()>>> = Mutex::new(Vec::new());

/// Whether a supervised run (which stops the robot on a panic) exists in
/// this process; without one a panic's backtrace is printed at once.
static STOP_PATH: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Says that a supervised run exists, so panic backtraces wait for its
/// stop (the journal of a run calls this when it is created).
pub fn note_stop_path() {
    STOP_PATH.store(true, Ordering::Relaxed);
}

/// Tells waiting panic reports that the robot has been stopped (the
/// journal calls this for every executed stop).
pub fn note_robot_stopped() {
    if let Ok(mut stops) = STOPS.lock() {
        *stops += 1;
    }
    STOPPED.notify_all();
}

/// Waits for the panic reports still being printed (call before exiting).
pub fn finish_panic_reports() {
    let printers = PRINTERS
        .lock()
        .map(|mut p| std::mem::take(&mut *p))
        .unwrap_or_default();
    for printer in printers {
        let _ = printer.join();
    }
}

/// Routes panics (a failing actor's included) through tracing, so they come
/// out in the configured format, inside the panicking actor's span, and
/// returns at once so the robot is stopped first. With `RUST_BACKTRACE`
/// set, the backtrace follows once the robot's stop is journaled.
fn install_panic_hook() {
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
        if std::env::var_os("RUST_BACKTRACE").is_none_or(|v| v == "0") {
            return;
        }
        // Capturing walks the stack (cheap); resolving symbols is what is
        // slow, and happens in the printer, after the stop.
        let backtrace = std::backtrace::Backtrace::force_capture();
        let thread = std::thread::current()
            .name()
            .unwrap_or("<unnamed>")
            .to_string();
        let seen = STOPS.lock().map(|s| *s).unwrap_or(0);
        let wait = STOP_PATH.load(Ordering::Relaxed);
        let print = move || {
            if wait {
                if let Ok(stops) = STOPS.lock() {
                    let _ = STOPPED.wait_timeout_while(stops, BACKTRACE_WAIT, |s| *s == seen);
                }
            }
            let mut err = std::io::stderr().lock();
            let _ = writeln!(
                err,
                "thread '{thread}' panicked at {location}:\n{message}\nstack backtrace:\n{backtrace}"
            );
        };
        if !wait {
            // No robot to stop first: the report now (a panicking main
            // thread would end the process before a printer thread ran).
            print();
            return;
        }
        // Without a thread, the panic line above is the whole report.
        if let Ok(handle) = std::thread::Builder::new()
            .name("cogmap-panic-report".into())
            .spawn(print)
        {
            if let Ok(mut printers) = PRINTERS.lock() {
                printers.push(handle);
            }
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
