//! `cogmap-runtime`: the supervisor, the mode machine, the wiring of the
//! actors' channels, map persistence and the `cogmap` command line.
//!
//! The binary (`src/main.rs`) only parses the command line and calls into
//! this library, so tests can run every command in-process.
//!
//! - [`supervisor`]: restarts actors (bookkeeping in the pure [`restart`]),
//!   holds the [`mode`] machine, stops the robot first, escalates.
//! - [`daemon`]: the wiring of `cogmap run` and `cogmap sim`.
//! - [`evaluation`]: the learned map against the true world (e, coverage,
//!   p_min, the ideal map, pictures); ground truth is read only here and in
//!   the simulator.
//! - [`driver_actor`]: the one task owning the robot driver.
//! - [`journal`]: the ordered record of supervision events.
//! - [`persist`]: state written on every exit path.
//! - [`fault`]: scheduled panics for fault injection.
//! - [`logging`]: the tracing subscriber (sim time in `cogmap sim`) and the panic hook.
//! - [`service`]: sd-notify (READY, STATUS, WATCHDOG, STOPPING), the watchdog's
//!   liveness rule and the heartbeat line.
//! - [`output`]: stdout, stderr and output files, never panicking.
//! - [`record`]: `--record`'s taps on the runtime's channels (MCAP through `cogmap-replay`).

#![warn(missing_docs)]

pub mod cli;
pub mod commands;
pub mod daemon;
pub mod driver_actor;
pub mod error;
pub mod evaluation;
pub mod fault;
pub mod journal;
pub mod logging;
pub mod mode;
pub mod output;
pub mod persist;
pub mod record;
pub mod restart;
pub mod service;
pub mod supervisor;
pub mod training;
pub mod view;

pub use error::CommandError;
