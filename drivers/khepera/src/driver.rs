//! [`KheperaDriver`]: the [`RobotDriver`] of a real Khepera on a serial line
//! (or of anything that speaks its protocol over a byte stream, such as the
//! emulator on a pseudo-terminal).
//!
//! Every call is a short sequence of request/reply exchanges on a
//! `Framed` link with [`KheperaCodec`]: `read_frame` sends `N` (proximity)
//! and `H` (encoder counters), `command` sends `D,l,r`. Each exchange gets
//! the configured timeout as a whole (sending and waiting for the reply),
//! twice that while the reply of an abandoned exchange is still owed (the
//! robot answers in order, so ours comes after it);
//! silence gives [`DriverError::Timeout`], a `z` or a malformed reply a
//! [`DriverError::Protocol`], an I/O failure or a closed line a
//! [`DriverError::Link`]. The link is cancel-safe: the `Framed` buffers
//! keep partial lines across a cancelled exchange, nothing is read or
//! written with `read_exact`/`write_all`, so the runtime may drop an
//! exchange half-way to let a stop overtake it.
//!
//! **Resynchronisation.** One unsolicited line must not desynchronise the
//! driver (a real Khepera prints a banner when it resets; noise on the line
//! makes garbage). So:
//! - before sending a command the driver flushes whatever already arrived;
//! - while waiting, it takes only a line with the command's reply letter
//!   (or `z`) for the answer, and discards and counts every other line
//!   ([`LinkStats::discarded`]); if the timeout passes with only unrelated
//!   lines, the error is a protocol error naming the last of them;
//! - an exchange that timed out or was abandoned (a stop overtook it) owes
//!   its reply: the driver remembers the owed letters and counts such a
//!   line as late ([`LinkStats::late`]) when it comes. A line with the
//!   pending command's own letter is always taken as its answer, so an
//!   owed reply that never comes (a robot that went silent) costs nothing;
//!   the price is that a *late* reply with the very letter of the next
//!   command is taken for that command's answer: one frame of stale data
//!   (or a stop confirmed by the `d` of the command it overtook — the robot
//!   still executes the `D,0,0`, which it received after it).
//!
//! `open` survives a reset banner and stale lines the same way, and every
//! fresh link starts with `D,0,0`: the robot is stopped before anything else.
//!
//! **Reconnection.** A driver opened from a `[driver]` section reopens its
//! port after a link failure (an unplugged USB adapter: the device
//! disappears, EIO, hang-up). No attempt is made before a backoff that
//! doubles from [`RECONNECT_INITIAL`] to [`RECONNECT_MAX`]; calls in between
//! fail at once with [`DriverError::Link`] (so the supervisor's restart
//! budget, not the driver, decides when to give up). A reconnection stops
//! the robot FIRST (`D,0,0`), checks `B`, and reads `H` as the new odometry
//! base, so odometry continues without a jump even if the robot was reset.
//!
//! Odometry is integrated on the host from the counter deltas with the
//! model's nominal `encoder_resolution` and `wheel_base` (the robot knows
//! only pulses); deltas use wrapping 32-bit arithmetic, so the counters may
//! wrap around. It starts at the origin when the driver opens (and zeroes
//! the counters with `G,0,0`).

use std::collections::VecDeque;
use std::time::Duration;

use cogmap_config::robot::DriveKind;
use cogmap_config::schema::DriverSection;
use cogmap_config::{Pose, RobotModel, SensorKind};
use futures::{FutureExt, SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::time::Instant;
use tokio_serial::SerialPortBuilderExt;
use tokio_util::codec::Framed;

use crate::codec::{KheperaCodec, Line};
use crate::protocol::{Command, Reply, SENSOR_COUNT};
use cogmap_robot::{BoxFuture, DriverError, LinkStats, RobotDriver, SensorFrame, VelocityCmd};
use cogmap_sim::kinematics::{integrate_arc, quantize_speed, Arc};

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

/// Longest a reconnection waits after a failed attempt (the wait doubles
/// from [`RECONNECT_INITIAL`] up to this).
pub const RECONNECT_MAX: Duration = Duration::from_secs(2);
/// The wait before the first reconnection attempt after the link failed.
pub const RECONNECT_INITIAL: Duration = Duration::from_millis(50);
/// Replies owed by abandoned exchanges that the driver remembers; older
/// ones are forgotten (a robot that owes more is resynchronised by letter).
const MAX_OWED: usize = 8;

/// How to open the port again after it failed (only for a driver opened
/// from a `[driver]` section; one built on a stream cannot reconnect).
#[derive(Debug, Clone)]
struct Reopen {
    /// Device path.
    port: String,
    /// Line speed.
    baud: u32,
    /// No attempt before this instant (backoff).
    next_attempt: Instant,
    /// The wait after the next failed attempt.
    delay: Duration,
}

/// A Khepera over a serial line.
pub struct KheperaDriver {
    /// The model the runtime and actors read (sensor order, body size).
    model: RobotModel,
    /// The model's drive figures, validated at open.
    geometry: WheelGeometry,
    /// The line, boxed so that one driver type serves a serial port, a pty
    /// or an in-memory stream; `None` while the link is down.
    link: Option<Framed<Box<dyn ByteLink>, KheperaCodec>>,
    /// How to reconnect, if the driver can.
    reopen: Option<Reopen>,
    /// Per-exchange deadline.
    timeout: Duration,
    /// `SensorFrame::t` counts from here.
    start: Instant,
    /// Pose integrated from the counters since open.
    odometry: Pose,
    /// The counters at the last frame, to integrate the next delta.
    counters: (i32, i32),
    /// The reply letter of the exchange in progress, set once its command
    /// is handed to the link and cleared when it is answered: still set at
    /// the next exchange, it means that one was abandoned (timed out or
    /// cancelled by a stop) and its reply is owed.
    in_flight: Option<char>,
    /// Reply letters owed by abandoned exchanges, oldest first; see the module doc.
    owed: VecDeque<char>,
    /// Link health counters.
    stats: LinkStats,
    /// `(bios, protocol)` as the robot answered `B`.
    version: (String, String),
}

/// The last stop, on every way out that skips the supervisor's: a panic
/// unwinding the driver actor, the process ending while the robot drives.
/// A real Khepera keeps its last wheel speeds until told otherwise, so the
/// driver writes `D,0,0` once, without blocking (the OS takes seven bytes
/// at once on a live port) and without waiting for the reply. A link that
/// is down, or a write the OS refuses, is left as it is: there is nothing
/// more a destructor can do.
impl Drop for KheperaDriver {
    fn drop(&mut self) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let stop = Command::SetSpeed { left: 0, right: 0 }.encode();
        let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
        let port = std::pin::Pin::new(link.get_mut());
        if let std::task::Poll::Ready(Ok(_)) = port.poll_write(&mut cx, stop.as_bytes()) {
            let _ = std::pin::Pin::new(link.get_mut()).poll_flush(&mut cx);
        }
    }
}

impl std::fmt::Debug for KheperaDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KheperaDriver")
            .field("model", &self.model.name)
            .field("timeout", &self.timeout)
            .field("link_up", &self.link.is_some())
            .field("odometry", &self.odometry)
            .field("counters", &self.counters)
            .field("stats", &self.stats)
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

fn open_port(port: &str, baud: u32) -> Result<Box<dyn ByteLink>, DriverError> {
    let builder = tokio_serial::new(port, baud)
        .data_bits(tokio_serial::DataBits::Eight)
        .parity(tokio_serial::Parity::None)
        .stop_bits(tokio_serial::StopBits::Two)
        .flow_control(tokio_serial::FlowControl::None);
    let stream = builder.open_native_async().map_err(|e| {
        DriverError::Link(format!(
            "cannot open serial port {port} at {baud} baud: {e}"
        ))
    })?;
    Ok(Box::new(stream))
}

impl KheperaDriver {
    /// Opens the serial port of `section` (8 data bits, no parity, 2 stop
    /// bits, no flow control), stops the robot (`D,0,0`), checks that a
    /// Khepera answers `B` and zeroes its counters. If the link fails
    /// later, the driver reopens the same port (see the module doc).
    pub async fn open(
        section: &DriverSection,
        model: RobotModel,
    ) -> Result<KheperaDriver, DriverError> {
        if section.baud == 0 {
            return Err(DriverError::Config("driver.baud must be positive".into()));
        }
        let stream = open_port(&section.port, section.baud)?;
        let mut driver =
            KheperaDriver::from_stream(stream, model, Duration::from_millis(section.timeout_ms))
                .await?;
        driver.reopen = Some(Reopen {
            port: section.port.clone(),
            baud: section.baud,
            next_attempt: Instant::now(),
            delay: RECONNECT_INITIAL,
        });
        Ok(driver)
    }

    /// Talks to a Khepera over any byte stream: stops it (`D,0,0`), checks
    /// that it answers `B` and zeroes its counters (`G,0,0`). Each exchange
    /// may take `timeout`.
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
            link: Some(Framed::new(boxed, KheperaCodec::default())),
            reopen: None,
            timeout,
            start: Instant::now(),
            odometry: Pose::new(0.0, 0.0, 0.0),
            counters: (0, 0),
            in_flight: None,
            owed: VecDeque::new(),
            stats: LinkStats::default(),
            version: (String::new(), String::new()),
        };
        driver.handshake().await?;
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

    /// The first exchanges on a fresh link: the stop before anything else,
    /// then the version check.
    async fn handshake(&mut self) -> Result<(), DriverError> {
        self.request_on_link(Command::SetSpeed { left: 0, right: 0 })
            .await?;
        match self.request_on_link(Command::ReadVersion).await? {
            Reply::Version { bios, protocol } => self.version = (bios, protocol),
            other => return Err(unexpected(Command::ReadVersion, &other)),
        }
        Ok(())
    }

    /// The robot's `(bios, protocol)` versions, as it answered `B`.
    pub fn version(&self) -> (&str, &str) {
        (&self.version.0, &self.version.1)
    }

    /// The odometry integrated so far (origin at open).
    pub fn odometry(&self) -> Pose {
        self.odometry
    }

    /// The link's health counters since open.
    pub fn link_stats(&self) -> LinkStats {
        self.stats
    }

    /// Whether the link is up (false after a failure until a reconnection).
    pub fn link_up(&self) -> bool {
        self.link.is_some()
    }

    /// One exchange: sends `cmd` and waits for its reply, all within the
    /// timeout. A successful `G,l,r` also resets the counters the next
    /// odometry delta counts from, so odometry stays continuous. While the
    /// link is down, first reconnects (when the backoff allows; a
    /// [`DriverError::Link`] otherwise).
    pub async fn request(&mut self, cmd: Command) -> Result<Reply, DriverError> {
        self.ensure_link().await?;
        self.request_on_link(cmd).await
    }

    async fn request_on_link(&mut self, cmd: Command) -> Result<Reply, DriverError> {
        let mut discarded_last = None;
        // The robot answers in order: with the reply of an abandoned
        // exchange still to come, ours may come one whole timeout later.
        let owing = self.in_flight.is_some() || !self.owed.is_empty();
        let deadline = if owing {
            self.timeout * 2
        } else {
            self.timeout
        };
        let result = tokio::time::timeout(deadline, self.exchange(cmd, &mut discarded_last)).await;
        match result {
            Ok(Ok(reply)) => {
                if let Command::SetPosition { left, right } = cmd {
                    self.counters = (left, right);
                }
                Ok(reply)
            }
            Ok(Err(e)) => {
                if matches!(e, DriverError::Link(_)) {
                    self.link_failed(&e);
                }
                Err(e)
            }
            Err(_elapsed) => {
                self.stats.timeouts += 1;
                tracing::warn!(command = %cmd, timeout = ?deadline, "khepera did not answer");
                // The exchange stays `in_flight`: its reply is owed.
                match discarded_last {
                    // Lines came, just none that answered: say what came.
                    Some(text) => Err(DriverError::Protocol(format!(
                        "no '{}' reply to {cmd} within {deadline:?}; the robot sent {text}",
                        cmd.letter().to_ascii_lowercase(),
                    ))),
                    None => Err(DriverError::Timeout(deadline)),
                }
            }
        }
    }

    fn link_failed(&mut self, e: &DriverError) {
        if self.link.take().is_some() {
            self.stats.link_failures += 1;
            tracing::error!(error = %e, "khepera link failed");
            if let Some(reopen) = &mut self.reopen {
                reopen.delay = RECONNECT_INITIAL;
                reopen.next_attempt = Instant::now() + RECONNECT_INITIAL;
            }
        }
        self.in_flight = None;
        self.owed.clear();
    }

    /// Reconnects a failed link: reopens the port, stops the robot FIRST,
    /// checks its version and takes its counters as the new odometry base
    /// (the robot may have been reset), so odometry goes on without a jump.
    async fn ensure_link(&mut self) -> Result<(), DriverError> {
        if self.link.is_some() {
            return Ok(());
        }
        let Some(reopen) = &mut self.reopen else {
            return Err(DriverError::Link("the link to the robot is closed".into()));
        };
        let now = Instant::now();
        if now < reopen.next_attempt {
            return Err(DriverError::Link(format!(
                "the link to the robot on {} is down; next reconnection attempt in {:?}",
                reopen.port,
                reopen.next_attempt - now
            )));
        }
        // Doubling backoff, counted from this attempt.
        let delay = reopen.delay;
        reopen.delay = (delay * 2).min(RECONNECT_MAX);
        reopen.next_attempt = now + delay;
        let (port, baud) = (reopen.port.clone(), reopen.baud);
        let stream = open_port(&port, baud)?;
        self.link = Some(Framed::new(stream, KheperaCodec::default()));
        let reconnect = async {
            self.handshake().await?;
            match self.request_on_link(Command::ReadPosition).await? {
                Reply::Position { left, right } => Ok((left, right)),
                other => Err(unexpected(Command::ReadPosition, &other)),
            }
        };
        match reconnect.await {
            Ok(counters) => {
                self.counters = counters;
                self.stats.reconnects += 1;
                if let Some(reopen) = &mut self.reopen {
                    reopen.delay = RECONNECT_INITIAL;
                }
                tracing::warn!(port = %port, "khepera link reconnected; robot stopped first");
                Ok(())
            }
            Err(e) => {
                // A half-open link (the port is back, the robot is not
                // answering yet) is closed again for the next attempt.
                self.link = None;
                self.in_flight = None;
                self.owed.clear();
                Err(e)
            }
        }
    }

    async fn exchange(
        &mut self,
        cmd: Command,
        discarded_last: &mut Option<String>,
    ) -> Result<Reply, DriverError> {
        let expected = cmd.letter().to_ascii_lowercase();
        if let Some(abandoned) = self.in_flight.take() {
            if self.owed.len() == MAX_OWED {
                self.owed.pop_front();
            }
            self.owed.push_back(abandoned);
        }
        let Some(link) = self.link.as_mut() else {
            return Err(DriverError::Link("the link to the robot is down".into()));
        };
        // Flush: whatever already arrived answers nothing we will ask now
        // (late replies, a reset banner, stray lines).
        while let Some(item) = link.next().now_or_never() {
            match item {
                Some(Ok(line)) => {
                    if !take_owed(&mut self.owed, &mut self.stats, line_letter(&line)) {
                        self.stats.discarded += 1;
                        tracing::debug!(line = ?line, "discarded an unsolicited line");
                    }
                }
                Some(Err(e)) => {
                    return Err(DriverError::Link(format!("reading before {cmd}: {e}")))
                }
                None => {
                    return Err(DriverError::Link(format!(
                        "line closed before sending {cmd}"
                    )))
                }
            }
        }
        link.feed(cmd)
            .await
            .map_err(|e| DriverError::Link(format!("sending {cmd}: {e}")))?;
        // From here on the robot may answer; if this exchange is abandoned
        // the reply is owed.
        self.in_flight = Some(expected);
        SinkExt::<Command>::flush(link)
            .await
            .map_err(|e| DriverError::Link(format!("sending {cmd}: {e}")))?;
        loop {
            let line = match link.next().await {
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
            let letter = line_letter(&line);
            let text = match &line {
                Ok(text) => text.clone(),
                Err(e) => format!("<{e}>"),
            };
            if letter == Some(expected) || letter == Some('z') {
                // Ours (or the robot's refusal of it): whatever late replies
                // were owed will never come.
                self.in_flight = None;
                self.owed.clear();
                let reply = match &line {
                    Ok(text) => Reply::parse(text).map_err(|e| {
                        DriverError::Protocol(format!("reply to {cmd}: {text:?}: {e}"))
                    })?,
                    Err(e) => return Err(DriverError::Protocol(format!("reply to {cmd}: {e}"))),
                };
                return match reply {
                    Reply::ProtocolError => Err(DriverError::Protocol(format!(
                        "the robot did not understand {cmd} (z,Protocol error)"
                    ))),
                    reply if cmd.is_answered_by(&reply) => Ok(reply),
                    other => Err(unexpected(cmd, &other)),
                };
            }
            if take_owed(&mut self.owed, &mut self.stats, letter) {
                tracing::debug!(command = %cmd, "skipped a late reply");
                continue;
            }
            // Not an answer to anything pending: a stray line, a reset
            // banner, garbage. Count it and wait on for ours.
            self.stats.discarded += 1;
            tracing::debug!(command = %cmd, line = %text, "discarded an unsolicited line");
            *discarded_last = Some(format!(
                "{} unrelated line(s), the last {text:?}",
                self.stats.discarded
            ));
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

/// Whether a line with `letter` is a late reply owed by an abandoned
/// exchange; if so it is crossed off (with any owed before it, which the
/// robot, answering in order, will not send any more).
fn take_owed(owed: &mut VecDeque<char>, stats: &mut LinkStats, letter: Option<char>) -> bool {
    let Some(at) = letter.and_then(|l| owed.iter().position(|&o| o == l)) else {
        return false;
    };
    owed.drain(..=at);
    stats.late += 1;
    true
}

/// The letter a line starts with, if it is a line of text.
fn line_letter(line: &Line) -> Option<char> {
    line.as_ref().ok().and_then(|text| text.chars().next())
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

    fn link_stats(&self) -> Option<LinkStats> {
        Some(self.stats)
    }

    fn declare_link_dead(&mut self) {
        self.link_failed(&DriverError::Link(
            "declared dead: the robot did not confirm a stop".into(),
        ));
    }

    fn request_timeout(&self) -> Option<Duration> {
        // An exchange behind one abandoned exchange may take two timeouts.
        Some(self.timeout * 2)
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
