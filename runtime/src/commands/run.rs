//! `cogmap run [--config FILE]`: the daemon (DESIGN §5). Loads the config
//! (or the embedded default: a simulated Khepera in `lab`, in real time),
//! sets up logging, builds a current-thread runtime (real clock, or paused
//! time when `sim.real_time = false`) and runs [`crate::daemon::run`] until
//! SIGINT or SIGTERM; then the robot is stopped, state persisted, exit 0.
//! Under a systemd-style service manager it reports `READY=1` and
//! `STOPPING=1` on `NOTIFY_SOCKET`.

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
    /// SIGINT (Ctrl-C at a terminal).
    interrupt: Signal,
    /// SIGTERM (what service managers send).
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

/// Tells a systemd-style service manager about the daemon's state
/// (`READY=1`, `STOPPING=1`) on the datagram socket named by
/// `NOTIFY_SOCKET` (a path, or `@name` for an abstract socket). Without the
/// variable it does nothing; a failure is logged, never fatal.
pub fn notify_service_manager(state: &str) {
    let Some(target) = std::env::var_os("NOTIFY_SOCKET") else {
        return;
    };
    let result = (|| -> std::io::Result<()> {
        use std::os::unix::net::{SocketAddr, UnixDatagram};
        let socket = UnixDatagram::unbound()?;
        let target = target.to_string_lossy();
        let addr = match target.strip_prefix('@') {
            Some(name) => {
                use std::os::linux::net::SocketAddrExt;
                SocketAddr::from_abstract_name(name.as_bytes())?
            }
            None => SocketAddr::from_pathname(target.as_ref())?,
        };
        socket.send_to_addr(state.as_bytes(), &addr)?;
        Ok(())
    })();
    if let Err(e) = result {
        tracing::warn!(error = %e, state, "could not notify the service manager");
    }
}

/// Runs `cogmap run`.
pub fn execute(args: &RunArgs) -> Result<(), CommandError> {
    let config = load_config(args.config.as_deref())?;
    logging::init(&config.log)?;
    let runtime = build_runtime(config.sim.real_time)?;
    runtime.block_on(async {
        let termination = Termination::install()?;
        // Ready as soon as a stop request can be honoured.
        notify_service_manager("READY=1");
        let summary = daemon::run(config, async {
            termination.wait().await;
            notify_service_manager("STOPPING=1");
        })
        .await?;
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
