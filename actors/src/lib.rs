//! `cogmap-actors`: the typed messages ([`msg`]) and the actors of the
//! learning loop. Each actor's logic is a pure, synchronous core (no tokio,
//! no I/O, unit-testable and benchmarkable) with a thin async shell.
//!
//! - [`map`]: boundary lines, the variable-resolution partitioning, the
//!   database of negative experiences, the topological graph, the planner,
//!   the explorer utility (paper §III-B to §III-E).
//! - [`neural`]: the sensor-interpretation network, its training and the
//!   local occupancy grid (paper §III-A).
//! - [`motion`]: the reactive module.
//!
//! The learner never sees ground truth: this crate depends on the robot
//! interface (`cogmap-robot`) and the config, never on the simulator, so it
//! cannot name a world or a true pose (docs/architecture.md, "Crates").

#![warn(missing_docs)]

pub mod boundary_follow;
pub mod explore;
pub mod interpret;
pub mod localize;
pub mod map;
pub mod map_update;
pub mod motion;
pub mod msg;
pub mod neural;
pub mod sensor_poll;
pub mod wall_tracker;
