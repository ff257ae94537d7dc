//! `cogmap-config`: the typed configuration of the cogmap daemon.
//!
//! It holds the TOML schema of the daemon ([`Config`]), the robot models
//! ([`RobotModel`], with the shipped `khepera` and `nomad200` presets), the
//! world files ([`World`], with the built-in `lab`, `office` and `corridor`),
//! validation with file:line:column errors ([`ConfigError`]), and the shipped
//! trained networks. Every other crate takes its parameters from here.

#![warn(missing_docs)]

pub mod builtin;
pub mod error;
pub mod generate;
pub mod geom;
pub mod load;
pub mod networks;
pub mod robot;
pub mod schema;
pub mod sections;
pub mod span;
pub mod suite;
pub mod validate;
pub mod world;

pub use error::ConfigError;
pub use geom::{Pose, Rect};
pub use robot::{RobotModel, SensorKind, SensorSpec};
pub use schema::Config;
pub use suite::Suite;
pub use world::World;
