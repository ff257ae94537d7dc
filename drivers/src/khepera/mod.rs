//! The Khepera serial link (DESIGN §7 "Khepera serial protocol"): the
//! driver of a real robot and an emulator that puts a simulated robot on
//! the other end of a byte stream.
//!
//! - [`protocol`]: typed commands and replies, encoding and parsing (pure);
//! - [`codec`]: the line codec for `tokio_util::codec::Framed`;
//! - [`driver`]: [`KheperaDriver`], the [`crate::RobotDriver`] over
//!   tokio-serial or any byte stream;
//! - [`emulator`]: [`KheperaEmulator`], the robot's side, backed by
//!   [`crate::sim::Simulator`], with wire time at the baud rate;
//! - [`pty`]: a raw pseudo-terminal pair so the driver can open a real
//!   serial device with the emulator behind it.

pub mod codec;
pub mod driver;
pub mod emulator;
pub mod protocol;
pub mod pty;

pub use codec::{KheperaCodec, LineError};
pub use driver::{KheperaDriver, WheelGeometry};
pub use emulator::{EmulatorError, EmulatorHandle, EmulatorSummary, KheperaEmulator};
pub use protocol::{Command, ParseError, Reply};
pub use pty::{open_pty, PtyMaster};
