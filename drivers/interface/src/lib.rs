//! `cogmap-robot`: the robot interface that every driver implements (the
//! simulator, the Khepera serial driver) and the description of the robot
//! that its owner knows. The learner (`cogmap-actors`) depends on this crate
//! and never on a driver: see docs/architecture.md, "Crates".
//!
//! The interface carries only what a real robot gives: raw sensor readings
//! in each sensor's own units, encoder odometry and bump flags. Ground truth
//! never crosses it. Every call may fail (a serial link can drop), so every
//! call returns a [`DriverError`].
//!
//! The description ([`RobotModel`]: body, drive, sensor poses, the nominal
//! IR and sonar response and each sensor's calibrated gain and offset) is
//! what a robot file holds for the learner. Its schema and its parsing live
//! in `cogmap-config` (robot files are configuration, validated with
//! file:line:column errors); this crate re-exports it as the learner's one
//! view of the robot. What only a simulator needs (sensor noise, ray counts,
//! specular sonar physics: the robot file's sensor physics in
//! `cogmap-config`) is not part of it.

#![warn(missing_docs)]

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

pub use cogmap_config::robot::{
    Drive, DriveKind, IrModel, LocalGridSpec, RobotModel, SensorKind, SensorSpec, SonarModel,
};
pub use cogmap_config::Pose;

/// A boxed, sendable future: the trait stays object-safe so the runtime can
/// hold any driver as `Box<dyn RobotDriver>`.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// One reading of every sensor, taken at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFrame {
    /// Time since the driver started.
    pub t: Duration,
    /// The pose integrated from the wheel encoders (drifts; never the true pose).
    pub odometry: Pose,
    /// One raw value per IR or sonar sensor, in the model's sensor order
    /// (bump sensors skipped): IR in counts (higher = closer), sonar in metres.
    pub readings: Vec<f64>,
    /// One flag per bump sensor, in the model's sensor order.
    pub bumps: Vec<bool>,
}

/// A velocity command in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityCmd {
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s, counter-clockwise positive.
    pub omega: f64,
}

impl VelocityCmd {
    /// Zero velocity.
    pub const STOP: VelocityCmd = VelocityCmd { v: 0.0, omega: 0.0 };
}

/// A driver failure.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The link to the robot failed (serial port closed, I/O error).
    #[error("link to the robot failed: {0}")]
    Link(String),
    /// The robot did not answer in time.
    #[error("the robot did not answer within {0:?}")]
    Timeout(Duration),
    /// The robot answered something that is not a valid reply.
    #[error("bad reply from the robot: {0}")]
    Protocol(String),
    /// The driver cannot be built from this configuration.
    #[error("driver configuration: {0}")]
    Config(String),
}

/// What a driver with a link (a serial line) has seen of the link's health
/// since it opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Lines discarded because they answered no pending command: stray or
    /// garbage lines, a reset banner, replies to nothing.
    pub discarded: u64,
    /// Late replies to exchanges that timed out or were abandoned, skipped.
    pub late: u64,
    /// Exchanges that timed out.
    pub timeouts: u64,
    /// Times the link failed (I/O error, hang-up, port gone, declared dead).
    pub link_failures: u64,
    /// Successful reconnections after a failure.
    pub reconnects: u64,
}

/// A robot: sensors, encoder odometry, velocity commands and stop.
pub trait RobotDriver: Send {
    /// The model this driver drives (sensor order, body size).
    fn model(&self) -> &RobotModel;

    /// Reads every sensor and the encoders.
    fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>>;

    /// Sets the velocity; it holds until the next command.
    fn command(&mut self, cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>>;

    /// Zero velocity, now. Called before any restart and on every exit path.
    fn stop(&mut self) -> BoxFuture<'_, Result<(), DriverError>> {
        self.command(VelocityCmd::STOP)
    }

    /// The longest one exchange with the robot may take (`driver.timeout_ms`
    /// on a serial link); `None` for a driver without a link (the
    /// simulator). The runtime bounds each stop attempt by it.
    fn request_timeout(&self) -> Option<Duration> {
        None
    }

    /// The link's health counters, for a driver with a link (`None`: the
    /// simulator).
    fn link_stats(&self) -> Option<LinkStats> {
        None
    }

    /// The runtime gave up on the link (a stop was not confirmed after all
    /// its attempts): a driver with a link drops it, so the next call
    /// reconnects from scratch (stopping the robot first) instead of
    /// waiting out more timeouts on a dead line. No-op by default.
    fn declare_link_dead(&mut self) {}
}
