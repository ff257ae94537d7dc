//! `cogmap-sim`: the simulator — world files, ray casting, sensor models
//! with noise, drive kinematics with slip and drift, encoder odometry
//! beside the true pose, and the ground-truth probe for evaluation.
//!
//! A world is ground truth: this crate, evaluation (in `cogmap-runtime`)
//! and the Khepera emulator read it; the learner (`cogmap-actors`) cannot,
//! because it does not depend on this crate (see docs/architecture.md,
//! "Crates"; `tests/tests/crate_boundaries.rs` checks it).
//!
//! Pure, synchronous cores and one thin async shell:
//! - [`world`]: world files ([`World`]), their parsing and validation;
//! - [`builtin`]: the built-in worlds (the paper's, training and test sets);
//! - [`generate`]: random rectilinear worlds at a robot's scale;
//! - [`scene`]: the indexed world (ray casts, collisions, corners);
//! - [`sensors`]: the IR, sonar and bump models ([`SensorSuite::read`]);
//! - [`kinematics`]: differential and synchro drives, true motion vs odometry;
//! - [`simulator`]: [`Simulator`], one robot in one world, stepped in time;
//! - [`driver`]: [`SimDriver`], the [`cogmap_robot::RobotDriver`] on the
//!   tokio clock, with its evaluation-only [`GroundTruthProbe`].

#![warn(missing_docs)]

pub mod builtin;
pub mod driver;
pub mod generate;
pub mod kinematics;
pub mod scene;
pub mod sensors;
pub mod simulator;
pub mod world;

pub use driver::{open_sim, GroundTruth, GroundTruthProbe, SimDriver};
pub use scene::{Corner, RayHit, Scene};
pub use sensors::SensorSuite;
pub use simulator::Simulator;
pub use world::{check_world, config_from_toml_str, load_config, Obstacle, World};
