//! `cogmap run [--config FILE]`: the daemon (DESIGN §5). Loads the config
//! (or the embedded default: a simulated Khepera in `lab`, in real time),
//! sets up logging, builds a current-thread runtime (real clock, or paused
//! time when `sim.real_time = false`) and runs [`crate::daemon::run`] until
//! SIGINT or SIGTERM; then the robot is stopped, state persisted, exit 0.

use std::path::{Path, PathBuf};

use cogmap_config::Config;
use tokio::signal::unix::{signal, Signal, SignalKind};

use crate::error::CommandError;
use crate::{daemon, logging};

/// Arguments of `cogmap run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RunArgs {
    /// The configuration file; without it, the embedded default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// The configuration of a command: the file given, or the embedded default.
pub fn load_config(path: Option<&Path>) -> Result<Config, CommandError> {
    match path {
        Some(p) => Ok(Config::load(p)?),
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

/// SIGINT and SIGTERM, registered up front so a signal that comes early is not lost.
pub struct Termination {
    interrupt: Signal,
    terminate: Signal,
}

impl Termination {
    /// Installs the handlers (inside a runtime).
    pub fn install() -> Result<Self, CommandError> {
        let install = |kind, name| {
            signal(kind).map_err(|e| {
                CommandError::Runtime(format!("cannot install the {name} handler: {e}"))
            })
        };
        Ok(Termination {
            interrupt: install(SignalKind::interrupt(), "SIGINT")?,
            terminate: install(SignalKind::terminate(), "SIGTERM")?,
        })
    }

    /// Completes at the first SIGINT or SIGTERM.
    pub async fn wait(mut self) {
        let name = tokio::select! {
            _ = self.interrupt.recv() => "SIGINT",
            _ = self.terminate.recv() => "SIGTERM",
        };
        tracing::info!(signal = name, "termination signal received");
    }
}

/// Runs `cogmap run`.
pub fn execute(args: &RunArgs) -> Result<(), CommandError> {
    let config = load_config(args.config.as_deref())?;
    logging::init(&config.log)?;
    let runtime = build_runtime(config.sim.real_time)?;
    runtime.block_on(async {
        let termination = Termination::install()?;
        let summary = daemon::run(config, termination.wait()).await?;
        tracing::info!(
            run_time_s = summary.run_time.as_secs_f64(),
            actor_restarts = summary.actor_restarts(),
            commands = summary.driver.commands,
            stops = summary.driver.stops,
            "cogmap run finished"
        );
        Ok(())
    })
}
