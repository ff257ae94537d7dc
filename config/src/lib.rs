//! `cogmap-config`: the typed configuration of the cogmap daemon.
//!
//! It holds the TOML schema of the daemon ([`Config`]), the robot files
//! ([`RobotModel`], with the shipped `khepera` and `nomad200` presets),
//! benchmark suites ([`Suite`]), validation with file:line:column errors
//! ([`ConfigError`]), and the shipped trained networks. Every other crate
//! takes its parameters from here. World files are not here: they are
//! ground truth and belong to the simulator (`cogmap-sim`); the config
//! holds only the world's name or path (`sim.world`).

#![warn(missing_docs)]

pub mod builtin;
pub mod error;
pub mod geom;
pub mod load;
pub mod networks;
pub mod robot;
pub mod schema;
pub mod sections;
pub mod span;
pub mod suite;
pub mod validate;

pub use error::ConfigError;
pub use geom::{Pose, Rect};
pub use robot::{RobotFile, RobotModel, SensorKind, SensorPhysics, SensorSpec};
pub use schema::Config;
pub use suite::Suite;
