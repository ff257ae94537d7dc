//! `cogmap-actors`: the typed messages ([`msg`]) and the actors of the
//! learning loop. Each actor's logic is a pure, synchronous core (no tokio,
//! no I/O, unit-testable and benchmarkable) with a thin async shell.
//!
//! - [`map`]: boundary lines, the variable-resolution partitioning, the
//!   database of negative experiences, the topological graph, the planner,
//!   the explorer utility, evaluation and pictures (paper §III-B to §III-E).
//! - [`neural`]: the sensor-interpretation network, its training and the
//!   local occupancy grid (paper §III-A).
//! - [`motion`]: the reactive module.

#![warn(missing_docs)]

pub mod boundary_follow;
pub mod explore;
pub mod interpret;
pub mod map;
pub mod map_update;
pub mod motion;
pub mod msg;
pub mod neural;
pub mod sensor_poll;
