//! `cogmap-runtime`: the supervisor, the mode machine, the wiring of the
//! actors' channels, map persistence and the `cogmap` command line.
//!
//! The binary (`src/main.rs`) only parses the command line and calls into
//! this library, so tests can run every command in-process.

pub mod cli;
pub mod commands;
pub mod error;
pub mod training;

pub use error::CommandError;
