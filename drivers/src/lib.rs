//! `cogmap-drivers`: the robot interface ([`robot::RobotDriver`]) and its
//! implementations: the simulator ([`sim`]) and, later, the Khepera serial
//! driver and a log replay driver.

pub mod khepera;
pub mod robot;
pub mod sim;

pub use robot::{DriverError, RobotDriver, SensorFrame, VelocityCmd};
pub use sim::{open_sim, GroundTruthProbe, SimDriver};
