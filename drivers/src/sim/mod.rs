//! The simulator: world, ray casting, sensor models, drive kinematics with
//! slip and drift, encoder odometry beside the true pose.
//!
//! Pure, synchronous cores and one thin async shell:
//! - [`scene`]: the indexed world (ray casts, collisions, corners);
//! - [`sensors`]: the IR, sonar and bump models ([`SensorSuite::read`]);
//! - [`kinematics`]: differential and synchro drives, true motion vs odometry;
//! - [`simulator`]: [`Simulator`], one robot in one world, stepped in time;
//! - [`driver`]: [`SimDriver`], the [`crate::RobotDriver`] on the tokio clock,
//!   with its evaluation-only [`GroundTruthProbe`].

pub mod driver;
pub mod kinematics;
pub mod scene;
pub mod sensors;
pub mod simulator;

pub use driver::{open_sim, GroundTruth, GroundTruthProbe, SimDriver};
pub use scene::{Corner, RayHit, Scene};
pub use sensors::SensorSuite;
pub use simulator::Simulator;
