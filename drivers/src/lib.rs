//! `cogmap-drivers`: the robot interface ([`robot::RobotDriver`]) and its
//! implementations: the simulator ([`sim`]) and the Khepera serial driver
//! with its emulator ([`khepera`]).

#![warn(missing_docs)]

pub mod khepera;
pub mod robot;
pub mod sim;

pub use robot::{DriverError, LinkStats, RobotDriver, SensorFrame, VelocityCmd};
pub use sim::{open_sim, GroundTruthProbe, SimDriver};
