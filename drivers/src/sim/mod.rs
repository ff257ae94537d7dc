//! The simulator: world, ray casting, sensor models, drive kinematics with
//! slip and drift, encoder odometry beside the true pose.
//!
//! - [`scene`]: the indexed world (ray casts, collisions, corners);
//! - [`sensors`]: the IR, sonar and bump models ([`SensorSuite::read`]).

pub mod scene;
pub mod sensors;

pub use scene::{Corner, RayHit, Scene};
pub use sensors::SensorSuite;
