//! `cogmap-khepera`: the Khepera serial link (docs/architecture.md,
//! "Khepera serial protocol"): the driver of a real robot and an emulator
//! that puts a simulated robot on the other end of a byte stream.
//!
//! - [`protocol`]: typed commands and replies, encoding and parsing (pure);
//! - [`codec`]: the line codec for `tokio_util::codec::Framed`;
//! - [`driver`]: [`KheperaDriver`], the [`cogmap_robot::RobotDriver`] over
//!   tokio-serial or any byte stream;
//! - [`emulator`]: [`KheperaEmulator`], the robot's side, backed by
//!   [`cogmap_sim::Simulator`], with wire time at the baud rate;
//! - [`pty`]: a raw pseudo-terminal pair so the driver can open a real
//!   serial device with the emulator behind it.
//!
//! On hardware the runtime opens the port of `[driver]`
//! (`KheperaDriver::open(&config.driver, model).await`); with no robot at
//! hand, an emulated one goes on a pty and the same call opens its slave:
//!
//! ```
//! use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
//! use cogmap_config::RobotFile;
//! use cogmap_khepera::{open_pty, KheperaDriver, KheperaEmulator};
//! use cogmap_robot::RobotDriver;
//! use cogmap_sim::{Simulator, World};
//!
//! # #[tokio::main(flavor = "current_thread")]
//! # async fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let robot = RobotFile::resolve("khepera")?;
//! let model = robot.model.clone();
//! let sim = Simulator::new(robot, World::resolve("lab")?, &SimSection::default())?;
//! let (master, slave) = open_pty()?;
//! let _robot = KheperaEmulator::spawn(master, sim, 115_200)?;
//! let section = DriverSection {
//!     kind: DriverKind::KheperaSerial,
//!     port: slave.display().to_string(),
//!     baud: 115_200,
//!     timeout_ms: 500,
//! };
//! let mut driver = KheperaDriver::open(&section, model).await?;
//! let frame = driver.read_frame().await?;
//! assert_eq!(frame.readings.len(), 8);
//! driver.stop().await?;
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod codec;
pub mod driver;
pub mod emulator;
pub mod protocol;
pub mod pty;

pub use codec::{KheperaCodec, LineError};
pub use cogmap_robot::LinkStats;
pub use driver::{KheperaDriver, WheelGeometry};
pub use emulator::{EmulatorError, EmulatorHandle, EmulatorSummary, KheperaEmulator};
pub use protocol::{Command, ParseError, Reply};
pub use pty::{open_pty, PtyMaster};
