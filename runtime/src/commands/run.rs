//! `cogmap run [--config FILE]`: the daemon (docs/architecture.md §5). Loads the config
//! (or the embedded default: a simulated Khepera in `lab`, in real time),
//! sets up logging, builds a current-thread runtime (real clock, or paused
//! time when `sim.real_time = false`) and runs [`crate::daemon::run`] until
//! SIGINT or SIGTERM; then the robot is stopped, state persisted, exit 0.
//! SIGHUP, SIGQUIT and SIGUSR1 do the same graceful stop (a daemon that
//! loses its terminal, or is poked by mistake, must not leave the robot
//! driving); there is no config reload.
//! Under a systemd-style service manager (`NOTIFY_SOCKET`, see
//! [`crate::service`]) it reports `READY=1` after the first sensor frame,
//! `STATUS=` with every heartbeat, `WATCHDOG=1` while every actor on duty
//! shows life (when `WATCHDOG_USEC` is set) and `STOPPING=1` on a
//! termination signal. With `sim.real_time = false` its log lines carry the
//! simulated time, as `cogmap sim`'s do.

use std::path::{Path, PathBuf};

use cogmap_config::Config;
use tokio::signal::unix::{signal, Signal, SignalKind};

use crate::error::CommandError;
use crate::service::Notifier;
use crate::{daemon, logging};

/// Arguments of `cogmap run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RunArgs {
    /// The configuration file; without it, the embedded default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Start a new map instead of resuming `map.json`; the old map is kept
    /// as `map.json.<unix seconds>.bak` in the state directory.
    #[arg(long)]
    pub fresh: bool,
    /// Make an actor panic at a time since the start (fault injection); repeatable.
    #[arg(long = "inject-panic", value_name = "ACTOR@SECONDS")]
    pub inject_panic: Vec<crate::fault::Injection>,
    /// Make an actor stop making progress at a time since the start (fault
    /// injection: only the service watchdog notices); repeatable.
    #[arg(long = "inject-stall", value_name = "ACTOR@SECONDS")]
    pub inject_stall: Vec<crate::fault::Injection>,
    /// `--record FILE.mcap` and its bounds.
    #[command(flatten)]
    pub record: crate::record::RecordArgs,
}

impl RunArgs {
    /// The arguments of a bare `cogmap` (no subcommand): exactly what
    /// `cogmap run` with no flags parses to, clap's defaults included (a
    /// derived `Default` would give `--record-max-mb 0`, which is refused).
    pub fn defaults() -> RunArgs {
        use clap::{Args, FromArgMatches};
        let matches = RunArgs::augment_args(clap::Command::new("run"))
            .try_get_matches_from(["run"])
            .ok();
        matches
            .and_then(|m| RunArgs::from_arg_matches(&m).ok())
            .unwrap_or_default()
    }
}

/// The configuration of a command: the file given, or the embedded default.
pub fn load_config(path: Option<&Path>) -> Result<Config, CommandError> {
    match path {
        Some(p) => Ok(cogmap_sim::load_config(p)?),
        None => Ok(Config::embedded_default()),
    }
}

/// A current-thread runtime with the real clock, or with paused time that
/// jumps whenever every task is idle.
pub fn build_runtime(real_time: bool) -> Result<tokio::runtime::Runtime, CommandError> {
    let mut builder = tokio::runtime::Builder::new_current_thread();
    builder.enable_all();
    if !real_time {
        builder.start_paused(true);
    }
    builder
        .build()
        .map_err(|e| CommandError::Runtime(format!("cannot start the async runtime: {e}")))
}

/// The termination signals, registered up front so a signal that comes
/// early is not lost: SIGINT, SIGTERM, and SIGHUP, SIGQUIT, SIGUSR1 (each a
/// graceful stop: the robot stops and state is persisted whatever killed us).
pub struct Termination {
    /// Each handler with its name and number.
    signals: Vec<(Signal, &'static str, i32)>,
}

impl Termination {
    /// Installs the handlers (inside a runtime).
    pub fn install() -> Result<Self, CommandError> {
        let kinds = [
            (SignalKind::interrupt(), "SIGINT", 2),
            (SignalKind::terminate(), "SIGTERM", 15),
            (SignalKind::hangup(), "SIGHUP", 1),
            (SignalKind::quit(), "SIGQUIT", 3),
            (SignalKind::user_defined1(), "SIGUSR1", 10),
        ];
        let mut signals = Vec::with_capacity(kinds.len());
        for (kind, name, number) in kinds {
            let handler = signal(kind).map_err(|e| {
                CommandError::Runtime(format!("cannot install the {name} handler: {e}"))
            })?;
            signals.push((handler, name, number));
        }
        Ok(Termination { signals })
    }

    /// Completes at the first of the signals; returns its name and number.
    pub async fn wait(mut self) -> (&'static str, i32) {
        let received =
            futures::future::select_all(self.signals.iter_mut().map(|(handler, name, number)| {
                let (name, number) = (*name, *number);
                Box::pin(async move {
                    handler.recv().await;
                    (name, number)
                })
            }))
            .await
            .0;
        tracing::info!(signal = received.0, "termination signal received");
        received
    }
}

/// Runs `cogmap run`.
pub fn execute(args: &RunArgs) -> Result<(), CommandError> {
    let config = load_config(args.config.as_deref())?;
    args.record.options()?;
    logging::init(&config.log)?;
    let runtime = build_runtime(config.sim.real_time)?;
    let paused = !config.sim.real_time;
    let recorder = args.record.start("run", &config, "active", !args.fresh)?;
    let record = recorder.as_ref().and_then(|r| r.handle());
    let result = runtime.block_on(async {
        if paused {
            logging::start_sim_clock();
        }
        let termination = Termination::install()?;
        // READY=1 comes from the daemon after the first sensor frame.
        let options = daemon::RunOptions {
            fresh: args.fresh,
            inject_panic: args.inject_panic.clone(),
            inject_stall: args.inject_stall.clone(),
            notify: true,
        };
        let notifier = Notifier::from_env();
        let summary = daemon::run_recorded(config, options, record, async {
            termination.wait().await;
            notifier.stopping();
        })
        .await?;
        tracing::info!(
            run_time_s = summary.run_time.as_secs_f64(),
            actor_restarts = summary.actor_restarts(),
            commands = summary.driver.commands,
            stops = summary.driver.stops,
            outcome = %summary.outcome_text(),
            "cogmap run finished"
        );
        Ok(())
    });
    // Closed on every way out of the run, a failure included.
    if let (Some(recorder), Some(path)) = (recorder, &args.record.record) {
        let stats = recorder.finish();
        tracing::info!("{}", crate::record::stats_line(path, &stats));
    }
    result
}

#[cfg(test)]
mod defaults_tests {
    use super::*;

    #[test]
    fn a_bare_cogmap_gets_the_flags_defaults() {
        let args = RunArgs::defaults();
        assert!(args.config.is_none() && !args.fresh && args.record.record.is_none());
        assert_eq!(args.record.record_max_mb, 512.0);
        assert_eq!(args.record.record_max_files, 8);
        assert!(args.record.options().is_ok());
    }
}
