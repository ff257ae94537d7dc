//! [`KheperaDriver`]: the [`RobotDriver`] of a real Khepera on a serial line
//! (or of anything that speaks its protocol over a byte stream, such as the
//! emulator on a pseudo-terminal).
//!
//! Every call is a short sequence of request/reply exchanges on a
//! `Framed` link with [`KheperaCodec`]: `read_frame` sends `N` (proximity)
//! and `H` (encoder counters), `command` sends `D,l,r`. Each exchange gets
//! the configured timeout as a whole (sending and waiting for the reply);
//! silence gives [`DriverError::Timeout`], a reply with the wrong letter or
//! a `z` gives [`DriverError::Protocol`], an I/O failure or a closed line
//! gives [`DriverError::Link`]. The link is cancel-safe: the `Framed` buffers
//! keep partial lines across a cancelled exchange, nothing is read or
//! written with `read_exact`/`write_all`.
//!
//! After a timeout the late reply may still arrive. The driver counts such
//! outstanding replies and discards, while waiting for the next reply, as
//! many lines that do not answer the current command, so one slow answer
//! does not desynchronise every later exchange. As the robot answers in
//! order, the first genuine answer clears the count. (A late reply with the
//! very letter of the next command is taken for its answer: one frame of
//! stale data, and the next exchange reports a protocol error.)
//!
//! Odometry is integrated on the host from the counter deltas with the
//! model's nominal `encoder_resolution` and `wheel_base` (the robot knows
//! only pulses); deltas use wrapping 32-bit arithmetic, so the counters may
//! wrap around. It starts at the origin when the driver opens (and zeroes
//! the counters with `G,0,0`).

use std::time::Duration;

use cogmap_config::robot::DriveKind;
use cogmap_config::schema::DriverSection;
use cogmap_config::{Pose, RobotModel, SensorKind};
use futures::{FutureExt, SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::time::Instant;
use tokio_serial::SerialPortBuilderExt;
use tokio_util::codec::Framed;

use super::codec::KheperaCodec;
use super::protocol::{Command, Reply, SENSOR_COUNT};
use crate::robot::{BoxFuture, DriverError, RobotDriver, SensorFrame, VelocityCmd};
use crate::sim::kinematics::{integrate_arc, quantize_speed, Arc};

/// Any byte stream the driver can talk over.
pub trait ByteLink: AsyncRead + AsyncWrite + Send + Unpin {}
impl<T: AsyncRead + AsyncWrite + Send + Unpin> ByteLink for T {}

/// The drive figures the host needs to turn speeds into wheel units and
/// counter deltas into motion. Validated once when the driver opens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelGeometry {
    /// Ground travel per encoder pulse, metres (Khepera: 0.08 mm).
    pub encoder_resolution: f64,
    /// Distance between the wheels, metres (Khepera: 53 mm).
    pub wheel_base: f64,
    /// Speed of one command unit, m/s (Khepera: 8 mm/s).
    pub speed_unit: f64,
    /// Forward-speed limit of the model, m/s: the driver never commands more.
    pub max_speed: f64,
    /// Turn-rate limit of the model, rad/s.
    pub max_turn_rate: f64,
}

impl WheelGeometry {
    /// The geometry of a model, if it is a Khepera-like robot: differential
    /// drive with positive figures and exactly eight IR sensors (bumps aside).
    pub fn of(model: &RobotModel) -> Result<WheelGeometry, DriverError> {
        let bad = |what: String| DriverError::Config(format!("robot {}: {what}", model.name));
        let drive = &model.drive;
        if drive.kind != DriveKind::Differential {
            return Err(bad(
                "the Khepera serial driver needs a differential drive".into()
            ));
        }
        for (key, value) in [
            ("drive.encoder_resolution", drive.encoder_resolution),
            ("drive.wheel_base", drive.wheel_base),
            ("drive.speed_unit", drive.speed_unit),
            ("drive.max_speed", drive.max_speed),
            ("drive.max_turn_rate", drive.max_turn_rate),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(format!("{key} must be positive, got {value}")));
            }
        }
        let ranging: Vec<_> = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .collect();
        if ranging.len() != SENSOR_COUNT || ranging.iter().any(|s| s.kind != SensorKind::Ir) {
            return Err(bad(format!(
                "the Khepera reports {SENSOR_COUNT} IR readings; the model lists {} ranging sensors",
                ranging.len()
            )));
        }
        Ok(WheelGeometry {
            encoder_resolution: drive.encoder_resolution,
            wheel_base: drive.wheel_base,
            speed_unit: drive.speed_unit,
            max_speed: drive.max_speed,
            max_turn_rate: drive.max_turn_rate,
        })
    }

    /// The wheel speeds of a body velocity, in command units (left, right):
    /// limited to the model's speed and turn rate, then rounded to whole
    /// units (half away from zero) and clamped to ±127. A non-finite
    /// component is no motion.
    pub fn wheel_units(&self, cmd: VelocityCmd) -> (i32, i32) {
        let limit = |x: f64, max: f64| {
            if x.is_finite() {
                x.clamp(-max, max)
            } else {
                0.0
            }
        };
        let v = limit(cmd.v, self.max_speed);
        let omega = limit(cmd.omega, self.max_turn_rate);
        let half = 0.5 * self.wheel_base;
        (
            quantize_speed(v - omega * half, self.speed_unit),
            quantize_speed(v + omega * half, self.speed_unit),
        )
    }

    /// Moves `pose` by the motion that counter changes from `before` to
    /// `after` (left, right) mean, with wrapping 32-bit deltas.
    pub fn integrate(&self, pose: Pose, before: (i32, i32), after: (i32, i32)) -> Pose {
        let left = f64::from(after.0.wrapping_sub(before.0)) * self.encoder_resolution;
        let right = f64::from(after.1.wrapping_sub(before.1)) * self.encoder_resolution;
        integrate_arc(
            pose,
            Arc {
                ds: 0.5 * (left + right),
                dtheta: (right - left) / self.wheel_base,
            },
        )
    }
}

/// A Khepera over a serial line.
pub struct KheperaDriver {
    /// The model the runtime and actors read (sensor order, body size).
    model: RobotModel,
    /// The model's drive figures, validated at open.
    geometry: WheelGeometry,
    /// The line, boxed so that one driver type serves a serial port, a pty
    /// or an in-memory stream.
    link: Framed<Box<dyn ByteLink>, KheperaCodec>,
    /// Per-exchange deadline.
    timeout: Duration,
    /// `SensorFrame::t` counts from here.
    start: Instant,
    /// Pose integrated from the counters since open.
    odometry: Pose,
    /// The counters at the last frame, to integrate the next delta.
    counters: (i32, i32),
    /// Replies still owed by exchanges that timed out; see the module doc.
    outstanding: u32,
    /// `(bios, protocol)` as the robot answered `B`.
    version: (String, String),
}

impl std::fmt::Debug for KheperaDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KheperaDriver")
            .field("model", &self.model.name)
            .field("timeout", &self.timeout)
            .field("odometry", &self.odometry)
            .field("counters", &self.counters)
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

impl KheperaDriver {
    /// Opens the serial port of `section` (8 data bits, no parity, 2 stop
    /// bits, no flow control), checks that a Khepera answers `B` and zeroes
    /// its counters.
    pub async fn open(
        section: &DriverSection,
        model: RobotModel,
    ) -> Result<KheperaDriver, DriverError> {
        if section.baud == 0 {
            return Err(DriverError::Config("driver.baud must be positive".into()));
        }
        let port = tokio_serial::new(&section.port, section.baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::Two)
            .flow_control(tokio_serial::FlowControl::None);
        let stream = port.open_native_async().map_err(|e| {
            DriverError::Link(format!(
                "cannot open serial port {} at {} baud: {e}",
                section.port, section.baud
            ))
        })?;
        KheperaDriver::from_stream(stream, model, Duration::from_millis(section.timeout_ms)).await
    }

    /// Talks to a Khepera over any byte stream: checks that it answers `B`
    /// and zeroes its counters (`G,0,0`). Each exchange may take `timeout`.
    pub async fn from_stream<S>(
        stream: S,
        model: RobotModel,
        timeout: Duration,
    ) -> Result<KheperaDriver, DriverError>
    where
        S: AsyncRead + AsyncWrite + Send + Unpin + 'static,
    {
        if timeout.is_zero() {
            return Err(DriverError::Config(
                "driver.timeout_ms must be positive".into(),
            ));
        }
        let geometry = WheelGeometry::of(&model)?;
        let boxed: Box<dyn ByteLink> = Box::new(stream);
        let mut driver = KheperaDriver {
            model,
            geometry,
            link: Framed::new(boxed, KheperaCodec::default()),
            timeout,
            start: Instant::now(),
            odometry: Pose::new(0.0, 0.0, 0.0),
            counters: (0, 0),
            outstanding: 0,
            version: (String::new(), String::new()),
        };
        match driver.request(Command::ReadVersion).await? {
            Reply::Version { bios, protocol } => driver.version = (bios, protocol),
            other => return Err(unexpected(Command::ReadVersion, &other)),
        }
        driver
            .request(Command::SetPosition { left: 0, right: 0 })
            .await?;
        driver.start = Instant::now();
        tracing::info!(
            robot = %driver.model.name,
            bios = %driver.version.0,
            protocol = %driver.version.1,
            "khepera link open"
        );
        Ok(driver)
    }

    /// The robot's `(bios, protocol)` versions, as it answered `B`.
    pub fn version(&self) -> (&str, &str) {
        (&self.version.0, &self.version.1)
    }

    /// The odometry integrated so far (origin at open).
    pub fn odometry(&self) -> Pose {
        self.odometry
    }

    /// One exchange: sends `cmd` and waits for its reply, all within the
    /// timeout. A successful `G,l,r` also resets the counters the next
    /// odometry delta counts from, so odometry stays continuous.
    pub async fn request(&mut self, cmd: Command) -> Result<Reply, DriverError> {
        match tokio::time::timeout(self.timeout, self.exchange(cmd)).await {
            Ok(Ok(reply)) => {
                if let Command::SetPosition { left, right } = cmd {
                    self.counters = (left, right);
                }
                Ok(reply)
            }
            Ok(Err(e)) => Err(e),
            Err(_elapsed) => {
                self.outstanding = self.outstanding.saturating_add(1);
                tracing::warn!(command = %cmd, timeout = ?self.timeout, "khepera did not answer");
                Err(DriverError::Timeout(self.timeout))
            }
        }
    }

    async fn exchange(&mut self, cmd: Command) -> Result<Reply, DriverError> {
        if self.outstanding > 0 {
            // Late replies that already arrived are no answer to `cmd`.
            while let Some(Some(Ok(_))) = self.link.next().now_or_never() {
                self.outstanding -= 1;
                if self.outstanding == 0 {
                    break;
                }
            }
        }
        self.link
            .send(cmd)
            .await
            .map_err(|e| DriverError::Link(format!("sending {cmd}: {e}")))?;
        loop {
            let line = match self.link.next().await {
                None => {
                    return Err(DriverError::Link(format!(
                        "line closed awaiting the reply to {cmd}"
                    )))
                }
                Some(Err(e)) => {
                    return Err(DriverError::Link(format!(
                        "reading the reply to {cmd}: {e}"
                    )))
                }
                Some(Ok(line)) => line,
            };
            let reply = match line {
                Ok(text) => Reply::parse(&text)
                    .map_err(|e| DriverError::Protocol(format!("reply to {cmd}: {text:?}: {e}"))),
                Err(e) => Err(DriverError::Protocol(format!("reply to {cmd}: {e}"))),
            };
            match reply {
                Ok(reply) if cmd.is_answered_by(&reply) => {
                    // The robot answers in order: whatever late replies were
                    // owed came before this one, or will never come.
                    self.outstanding = 0;
                    return Ok(reply);
                }
                // A late answer to an exchange that timed out: skip it.
                _ if self.outstanding > 0 => {
                    self.outstanding -= 1;
                    tracing::debug!(command = %cmd, "skipped a late reply");
                }
                Ok(Reply::ProtocolError) => {
                    return Err(DriverError::Protocol(format!(
                        "the robot did not understand {cmd} (z,Protocol error)"
                    )))
                }
                Ok(other) => return Err(unexpected(cmd, &other)),
                Err(e) => return Err(e),
            }
        }
    }

    async fn frame(&mut self) -> Result<SensorFrame, DriverError> {
        let readings = match self.request(Command::ReadProximity).await? {
            Reply::Proximity(values) => values.iter().map(|&v| f64::from(v)).collect(),
            other => return Err(unexpected(Command::ReadProximity, &other)),
        };
        let counters = match self.request(Command::ReadPosition).await? {
            Reply::Position { left, right } => (left, right),
            other => return Err(unexpected(Command::ReadPosition, &other)),
        };
        self.odometry = self
            .geometry
            .integrate(self.odometry, self.counters, counters);
        self.counters = counters;
        Ok(SensorFrame {
            t: self.start.elapsed(),
            odometry: self.odometry,
            readings,
            bumps: Vec::new(),
        })
    }

    async fn set_speed(&mut self, cmd: VelocityCmd) -> Result<(), DriverError> {
        let (left, right) = self.geometry.wheel_units(cmd);
        match self.request(Command::SetSpeed { left, right }).await? {
            Reply::SpeedSet => Ok(()),
            other => Err(unexpected(Command::SetSpeed { left, right }, &other)),
        }
    }
}

fn unexpected(cmd: Command, reply: &Reply) -> DriverError {
    DriverError::Protocol(format!(
        "expected a '{}' reply to {cmd}, got {reply}",
        cmd.letter().to_ascii_lowercase()
    ))
}

impl RobotDriver for KheperaDriver {
    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn read_frame(&mut self) -> BoxFuture<'_, Result<SensorFrame, DriverError>> {
        Box::pin(self.frame())
    }

    fn command(&mut self, cmd: VelocityCmd) -> BoxFuture<'_, Result<(), DriverError>> {
        Box::pin(self.set_speed(cmd))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn khepera() -> WheelGeometry {
        WheelGeometry::of(&RobotModel::resolve("khepera").expect("preset")).expect("khepera")
    }

    #[test]
    fn nomad_is_refused() {
        let nomad = RobotModel::resolve("nomad200").expect("preset");
        assert!(matches!(
            WheelGeometry::of(&nomad),
            Err(DriverError::Config(msg)) if msg.contains("differential")
        ));
    }

    #[test]
    fn wheel_units_round_and_limit() {
        let g = khepera();
        // 0.05 m/s = 6.25 units → 6.
        assert_eq!(
            g.wheel_units(VelocityCmd {
                v: 0.05,
                omega: 0.0
            }),
            (6, 6)
        );
        // Turning in place at 1 rad/s: ±26.5 mm/s = ±3.3125 units → ∓3.
        assert_eq!(g.wheel_units(VelocityCmd { v: 0.0, omega: 1.0 }), (-3, 3));
        // Beyond the model's 0.1 m/s: limited to 12.5 units → 13.
        assert_eq!(g.wheel_units(VelocityCmd { v: 5.0, omega: 0.0 }), (13, 13));
        assert_eq!(
            g.wheel_units(VelocityCmd {
                v: f64::NAN,
                omega: 0.0
            }),
            (0, 0)
        );
    }

    #[test]
    fn counter_deltas_integrate_with_wrap_around() {
        let g = khepera();
        let start = Pose::new(0.0, 0.0, 0.0);
        // 1000 pulses forward on both wheels = 8 cm, across the i32 wrap.
        let before = (i32::MAX - 499, i32::MAX - 499);
        let after = (before.0.wrapping_add(1000), before.1.wrapping_add(1000));
        assert!(after.0 < 0, "the counter wrapped");
        let pose = g.integrate(start, before, after);
        assert!((pose.x - 0.08).abs() < 1e-12, "{pose:?}");
        assert!(pose.y.abs() < 1e-12 && pose.theta.abs() < 1e-12);
        // Opposite wheels: turn in place by (2·d)/b.
        let pose = g.integrate(start, (0, 0), (-100, 100));
        assert!((pose.theta - 2.0 * 100.0 * 0.00008 / 0.053).abs() < 1e-12);
        assert!(pose.x.abs() < 1e-12);
    }
}
