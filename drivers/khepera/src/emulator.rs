//! [`KheperaEmulator`]: a Khepera on the other end of a byte stream (a
//! pseudo-terminal master, an in-memory duplex), backed by the pure
//! [`Simulator`] of a Khepera in a world.
//!
//! It answers every command of the protocol from the simulator's state:
//! `N` from the IR readings (rounded, 0–1023), `H` from the encoder counts
//! of the simulated wheels (32-bit, wrapping, offset by `G`), `D` sets the
//! wheel speeds, `C` moves the wheels to counter targets with a 100 Hz
//! position controller, `L` switches LEDs, `B` gives versions, `O` gives
//! ambient light (the simulator has no light model: a constant dark-room
//! level). A malformed command gets `z,Protocol error`.
//!
//! `E` reports the wheels' *measured* speed over the last physics step, not
//! the commanded one: driven into a wall the wheels stall and `E` says
//! `e,0,0` while `H` stands still. `K` follows the actual motion too: in
//! speed mode its error field is commanded − measured speed and the target
//! flag is clear while they differ (a stall); in position mode it is the
//! remaining counter distance. `K`'s mode flag is 1 = position mode, 0 =
//! speed mode, after Player's REB driver (see [`ControlMode`]).
//!
//! The emulated robot obeys the hardware's limits only: `D` accepts up to
//! ±127 units (the parser refuses more, with `z`) and the wheels turn at
//! that speed. The model's working `max_speed`/`max_turn_rate` are the
//! host's business: [`super::KheperaDriver`] limits its velocity commands.
//!
//! Wire time is modelled: after a request line arrives the emulator waits
//! the time its characters took on the line (11 bits each at the baud rate,
//! one terminator counted), answers from the simulator's state at that
//! instant, then waits the reply's own wire time before writing it. So at
//! 9600 baud an `N`+`H`+`D` cycle takes ≈ 90 ms of tokio time, and the
//! link, not the CPU, sets the control rate as on the real robot.
//!
//! Simulated time follows the tokio clock (paused or real) from the moment
//! the emulator is spawned, on from the simulator's own time. The `C`
//! position controller reaches its targets exactly with the default 10 ms
//! physics step (`sim.step_ms`); with a longer step it may overshoot.
//!
//! **Fault injection** through the [`EmulatorHandle`]: the robot can go
//! silent (it reads but never answers), answer late (an extra delay before
//! every reply), [`reset`](EmulatorHandle::reset) (motors off, counters
//! zeroed, a [`RESET_BANNER`] printed, as a real Khepera does on reset),
//! write arbitrary bytes onto the line ([`inject`](EmulatorHandle::inject):
//! stray lines, garbage, a partial line that corrupts the next reply),
//! precede every n-th reply with such noise
//! ([`set_noise`](EmulatorHandle::set_noise)), and hang the line up. It
//! records every request line it receives, in order
//! ([`received`](EmulatorHandle::received)), so tests can check what
//! reached the robot and in which order (the stop first after a
//! reconnection). Ground truth stays here; the driver sees only the protocol.
//!
//! **A mis-calibrated robot** ([`EmulatorHandle::set_ir_calibration`]):
//! the emulated IR sensors can be given a true gain and offset of their own
//! that differ from the robot file's (real Khepera sensors differ from one
//! another by tens of counts). Each simulated reading is turned back into
//! the nominal response (`(reading − file offset) / file gain`) and out
//! again with the emulator's figures (`gain × nominal + offset`), noise
//! included, then rounded and clamped to 0–1023 as always. So a host that
//! knows only the robot file sees a robot whose calibration it must
//! measure: what `cogmap calibrate` is tested against.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_util::bytes::BytesMut;
use tokio_util::codec::Framed;
use tokio_util::sync::CancellationToken;

use crate::codec::KheperaCodec;
use crate::protocol::{
    wire_time, Command, ControlMode, LedAction, Reply, WheelStatus, MAX_SENSOR_VALUE, MAX_SPEED,
    SENSOR_COUNT,
};
use cogmap_sim::kinematics::Drive;
use cogmap_sim::Simulator;

/// What the emulator answers to `B`.
pub const EMULATOR_BIOS: &str = "5.02";
/// The protocol version the emulator answers to `B`.
pub const EMULATOR_PROTOCOL: &str = "5.02";
/// Ambient-light value of every sensor (`O`): a dark room, as the
/// simulator models no light.
pub const AMBIENT_DARK: u16 = 500;
/// The position controller's period: the wheel controllers of the robot run
/// at 100 Hz, and a speed unit is one pulse per period.
pub const CONTROL_PERIOD: Duration = Duration::from_millis(10);
/// Largest wheel speed the position controller (`C`) uses, units.
pub const POSITION_MODE_SPEED: i64 = 20;
/// What the emulated robot prints when it resets (an approximation of the
/// BIOS's start-up text: lines that answer no command).
pub const RESET_BANNER: &str = "\r\nKhepera BIOS 5.02\r\nK-Team SA, serial protocol 5.02\r\n";
/// The noise [`EmulatorHandle::set_noise`] cycles through: a stray reply,
/// garbage, a non-ASCII line, a banner line, and a partial line without its
/// terminator that corrupts the reply it precedes.
pub const NOISE: [&[u8]; 5] = [
    b"b,5.02,5.02\r\n",
    b"#%&garbage%%\r\n",
    b"\xff\xfe\x00\r\n",
    b"Khepera BIOS 5.02\r\n",
    b"n,12,3",
];
/// Request lines the emulator keeps for [`EmulatorHandle::received`]; later
/// ones are counted but not kept.
pub const RECEIVED_KEPT: usize = 100_000;

/// Why the emulator cannot run or stopped.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The simulated robot is not a Khepera (differential drive, eight IR sensors).
    #[error("the emulated robot must be a Khepera: {0}")]
    NotAKhepera(String),
    /// Reading from or writing to the stream failed.
    #[error("emulator link: {0}")]
    Io(#[from] std::io::Error),
}

/// What the emulator did, returned when it stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EmulatorSummary {
    /// Request lines received.
    pub requests: u64,
    /// Of those, answered with `z,Protocol error`.
    pub protocol_errors: u64,
}

/// The robot's state that the simulator does not hold.
#[derive(Debug, Clone)]
struct RobotState {
    /// Reported counter = simulator count + offset (then wrapped to 32 bits);
    /// `G` sets it.
    counter_offset: [i64; 2],
    /// Speed (`D`) or position (`C`) control: what `sync` and `K` do.
    mode: ControlMode,
    /// Position targets in simulator-count space (position mode).
    target: [i64; 2],
    /// The speeds last asked for with `D`, units (speed mode).
    requested_units: [i32; 2],
    /// The two LEDs (`L`); nothing reads them but `L,led,2` toggles them.
    leds: [bool; 2],
}

/// Flags the handle shares with the running emulator.
#[derive(Debug, Default)]
struct Control {
    /// Fault injection: read requests but answer none.
    silent: AtomicBool,
    /// Fault injection: extra delay before every reply, microseconds.
    reply_delay_us: AtomicU64,
    /// Fault injection: every n-th reply is preceded by noise (0 = never).
    noise_every: AtomicU64,
    /// Fault injection: a reset is due (handled by the serving task).
    reset: AtomicBool,
    /// Request lines received, readable while the emulator runs.
    requests: AtomicU64,
    /// The first [`RECEIVED_KEPT`] request lines, as received (a line that
    /// was not text is kept as `<error>`).
    received: Mutex<Vec<String>>,
    /// The IR sensors' true (gain, offset), replacing the robot file's.
    ir_calibration: Mutex<Option<[(f64, f64); SENSOR_COUNT]>>,
}

/// Raw bytes to put on the line as they are (fault injection).
#[derive(Debug, Clone)]
struct Raw(Vec<u8>);

impl tokio_util::codec::Encoder<Raw> for KheperaCodec {
    type Error = std::io::Error;

    fn encode(&mut self, raw: Raw, dst: &mut BytesMut) -> Result<(), std::io::Error> {
        dst.extend_from_slice(&raw.0);
        Ok(())
    }
}

/// A Khepera emulated over a byte stream; see the module doc.
#[derive(Debug)]
pub struct KheperaEmulator {
    /// The simulated robot, shared with the handle for ground truth; locked
    /// only between awaits.
    sim: Arc<Mutex<Simulator>>,
    /// Line speed for the wire-time model; 0 = instantaneous.
    baud: u32,
    /// The tokio instant the emulator started at...
    start: Instant,
    /// ...and the simulator's time then (a simulator may come already run).
    epoch: Duration,
    /// What the robot holds beside the simulator (offsets, mode, LEDs).
    state: RobotState,
    /// Flags shared with the handle.
    control: Arc<Control>,
    /// Counts returned when the emulator stops.
    summary: EmulatorSummary,
    /// Simulated time the robot has been integrated to; the position
    /// controller steps from here.
    synced_to: Duration,
}

/// The running emulator: fault injection, ground truth and its end.
#[derive(Debug)]
pub struct EmulatorHandle {
    /// The emulator task.
    task: JoinHandle<Result<EmulatorSummary, EmulatorError>>,
    /// Flags shared with the task.
    control: Arc<Control>,
    /// Cancelling it hangs the line up.
    cancel: CancellationToken,
    /// The simulated robot, for ground truth.
    sim: Arc<Mutex<Simulator>>,
    /// Bytes to write onto the line.
    inject: mpsc::UnboundedSender<Raw>,
}

fn lock(sim: &Mutex<Simulator>) -> MutexGuard<'_, Simulator> {
    // A panic while holding the lock leaves a usable simulator behind.
    sim.lock().unwrap_or_else(|e| e.into_inner())
}

impl EmulatorHandle {
    /// While `true`, the robot reads commands but answers none (a hung robot).
    pub fn set_silent(&self, silent: bool) {
        self.control.silent.store(silent, Ordering::SeqCst);
    }

    /// Request lines received so far.
    pub fn requests(&self) -> u64 {
        self.control.requests.load(Ordering::SeqCst)
    }

    /// The request lines received so far, in order (the first
    /// [`RECEIVED_KEPT`]), without terminators.
    pub fn received(&self) -> Vec<String> {
        self.control
            .received
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Every reply waits this much longer than its wire time (a slow robot).
    pub fn set_reply_delay(&self, delay: Duration) {
        let us = u64::try_from(delay.as_micros()).unwrap_or(u64::MAX);
        self.control.reply_delay_us.store(us, Ordering::SeqCst);
    }

    /// Every `n`-th reply is preceded by the next line of [`NOISE`]
    /// (0 = no noise).
    pub fn set_noise(&self, n: u64) {
        self.control.noise_every.store(n, Ordering::SeqCst);
    }

    /// Writes `bytes` onto the line as they are, between replies.
    pub fn inject(&self, bytes: &[u8]) {
        // A stopped emulator has nobody to write them: nothing to do.
        let _ = self.inject.send(Raw(bytes.to_vec()));
    }

    /// Gives the emulated IR sensors a true calibration of their own: one
    /// `(gain, offset)` per sensor in read-out order, replacing the robot
    /// file's (see the module doc); `None` goes back to the file's.
    pub fn set_ir_calibration(&self, calibration: Option<[(f64, f64); SENSOR_COUNT]>) {
        *self
            .control
            .ir_calibration
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = calibration;
    }

    /// Resets the robot as its reset button does: motors off, counters
    /// zeroed, speed mode, and the [`RESET_BANNER`] on the line.
    pub fn reset(&self) {
        self.control.reset.store(true, Ordering::SeqCst);
        self.inject(RESET_BANNER.as_bytes());
    }

    /// Runs `f` on the simulator (ground truth: evaluation and tests only).
    pub fn with_simulator<R>(&self, f: impl FnOnce(&Simulator) -> R) -> R {
        f(&lock(&self.sim))
    }

    /// Hangs the line up: the emulator stops and drops its stream.
    pub async fn close(self) -> Result<EmulatorSummary, EmulatorError> {
        self.cancel.cancel();
        self.join().await
    }

    /// Waits for the emulator to stop (the peer closed the stream, or an
    /// I/O error). A panic of the task is reported as an I/O error.
    pub async fn join(self) -> Result<EmulatorSummary, EmulatorError> {
        match self.task.await {
            Ok(result) => result,
            Err(e) => Err(EmulatorError::Io(std::io::Error::other(format!(
                "emulator task failed: {e}"
            )))),
        }
    }
}

impl KheperaEmulator {
    /// An emulator of the robot in `simulator` on a line at `baud` (0 = no
    /// wire time). Fails unless the robot has a differential drive and
    /// eight IR readings.
    pub fn new(simulator: Simulator, baud: u32) -> Result<KheperaEmulator, EmulatorError> {
        let model = simulator.model();
        if !matches!(simulator.drive(), Drive::Differential(_)) {
            return Err(EmulatorError::NotAKhepera(format!(
                "robot {} has no differential drive",
                model.name
            )));
        }
        let readings = simulator.sensors().reading_count();
        if readings != SENSOR_COUNT
            || model
                .sensors
                .iter()
                .any(|s| s.kind == cogmap_config::SensorKind::Sonar)
        {
            return Err(EmulatorError::NotAKhepera(format!(
                "robot {} has {readings} ranging sensors, not {SENSOR_COUNT} IR",
                model.name
            )));
        }
        if !(model.drive.speed_unit > 0.0 && model.drive.wheel_base > 0.0) {
            return Err(EmulatorError::NotAKhepera(format!(
                "robot {}: drive.speed_unit and drive.wheel_base must be positive",
                model.name
            )));
        }
        Ok(KheperaEmulator {
            baud,
            start: Instant::now(),
            state: RobotState {
                counter_offset: [0; 2],
                mode: ControlMode::Speed,
                target: [0; 2],
                requested_units: [0; 2],
                leds: [false; 2],
            },
            control: Arc::new(Control::default()),
            summary: EmulatorSummary::default(),
            synced_to: simulator.time(),
            epoch: simulator.time(),
            sim: Arc::new(Mutex::new(simulator)),
        })
    }

    /// Starts an emulator of `simulator` at `baud` on `stream` as a tokio task.
    pub fn spawn<S>(
        stream: S,
        simulator: Simulator,
        baud: u32,
    ) -> Result<EmulatorHandle, EmulatorError>
    where
        S: AsyncRead + AsyncWrite + Send + Unpin + 'static,
    {
        let emulator = KheperaEmulator::new(simulator, baud)?;
        let cancel = CancellationToken::new();
        let control = emulator.control.clone();
        let sim = emulator.sim.clone();
        let token = cancel.clone();
        let (inject, injected) = mpsc::unbounded_channel();
        let task = tokio::spawn(async move { emulator.serve_with(stream, token, injected).await });
        Ok(EmulatorHandle {
            task,
            control,
            cancel,
            sim,
            inject,
        })
    }

    /// Starts an emulator of `simulator` at `baud` behind a fresh raw
    /// pseudo-terminal; returns it and the slave device path, which a
    /// [`super::KheperaDriver`] (or any serial program) opens as the robot's port.
    pub fn spawn_on_pty(
        simulator: Simulator,
        baud: u32,
    ) -> Result<(EmulatorHandle, std::path::PathBuf), EmulatorError> {
        let (master, slave) = crate::pty::open_pty()?;
        Ok((KheperaEmulator::spawn(master, simulator, baud)?, slave))
    }

    /// Serves the protocol on `stream` until the peer closes it, an I/O
    /// error, or `cancel`. Simulated time runs from the call on.
    pub async fn serve<S>(
        self,
        stream: S,
        cancel: CancellationToken,
    ) -> Result<EmulatorSummary, EmulatorError>
    where
        S: AsyncRead + AsyncWrite + Send + Unpin,
    {
        // Nobody can inject: the sender is dropped at once.
        let (_, injected) = mpsc::unbounded_channel();
        self.serve_with(stream, cancel, injected).await
    }

    async fn serve_with<S>(
        mut self,
        stream: S,
        cancel: CancellationToken,
        mut injected: mpsc::UnboundedReceiver<Raw>,
    ) -> Result<EmulatorSummary, EmulatorError>
    where
        S: AsyncRead + AsyncWrite + Send + Unpin,
    {
        // Simulated time runs from here.
        self.start = Instant::now();
        let mut link = Framed::new(stream, KheperaCodec::default());
        let mut replies: u64 = 0;
        let mut injecting = true;
        loop {
            // Receiving a frame is cancel-safe: a partial line stays buffered.
            let line = tokio::select! {
                _ = cancel.cancelled() => return Ok(self.summary),
                raw = injected.recv(), if injecting => {
                    match raw {
                        Some(raw) => {
                            self.apply_reset();
                            tokio::select! {
                                _ = cancel.cancelled() => return Ok(self.summary),
                                sent = link.send(raw) => sent?,
                            }
                        }
                        None => injecting = false,
                    }
                    continue;
                }
                line = link.next() => line,
            };
            let line = match line {
                None => return Ok(self.summary),
                Some(Err(e)) => return Err(EmulatorError::Io(e)),
                Some(Ok(line)) => line,
            };
            self.summary.requests += 1;
            self.control.requests.fetch_add(1, Ordering::SeqCst);
            {
                let mut received = self
                    .control
                    .received
                    .lock()
                    .unwrap_or_else(|e| e.into_inner());
                if received.len() < RECEIVED_KEPT {
                    received.push(match &line {
                        Ok(text) => text.clone(),
                        Err(e) => format!("<{e}>"),
                    });
                }
            }
            let request_chars = match &line {
                Ok(text) => text.len() + 1,
                Err(_) => KheperaCodec::default().max_line() + 1,
            };
            // Deadlines from the moment the line arrived, so that timer
            // rounding does not add up over the request and the reply.
            let received = Instant::now();
            let request_done = received + wire_time(request_chars, self.baud);
            tokio::select! {
                _ = cancel.cancelled() => return Ok(self.summary),
                _ = tokio::time::sleep_until(request_done) => {}
            }
            if self.control.silent.load(Ordering::SeqCst) {
                continue;
            }
            let reply = match line.ok().map(|text| Command::parse(&text)) {
                Some(Ok(cmd)) => self.answer(cmd),
                _ => {
                    self.summary.protocol_errors += 1;
                    Reply::ProtocolError
                }
            };
            let delay = Duration::from_micros(self.control.reply_delay_us.load(Ordering::SeqCst));
            let reply_done = request_done + delay + wire_time(reply.encode().len(), self.baud);
            tokio::select! {
                _ = cancel.cancelled() => return Ok(self.summary),
                _ = tokio::time::sleep_until(reply_done) => {}
            }
            replies += 1;
            let every = self.control.noise_every.load(Ordering::SeqCst);
            if every > 0 && replies.is_multiple_of(every) {
                let noise = NOISE[((replies / every) % NOISE.len() as u64) as usize];
                tokio::select! {
                    _ = cancel.cancelled() => return Ok(self.summary),
                    sent = link.send(Raw(noise.to_vec())) => sent?,
                }
            }
            tokio::select! {
                _ = cancel.cancelled() => return Ok(self.summary),
                sent = link.send(&reply) => sent?,
            }
        }
    }

    /// A reset asked for by the handle: motors off, counters zeroed, speed mode.
    fn apply_reset(&mut self) {
        if !self.control.reset.swap(false, Ordering::SeqCst) {
            return;
        }
        let sim = self.sim.clone();
        let mut sim = lock(&sim);
        self.sync(&mut sim);
        sim.set_wheel_units(0, 0);
        let counts = counts(&sim);
        self.state.counter_offset = [-counts[0], -counts[1]];
        self.state.mode = ControlMode::Speed;
        self.state.requested_units = [0; 2];
        self.state.target = counts;
    }

    /// Integrates the simulator to the tokio clock's now, running the
    /// position controller every [`CONTROL_PERIOD`] in position mode.
    fn sync(&mut self, sim: &mut Simulator) -> Duration {
        let now = self.epoch + Instant::now().saturating_duration_since(self.start);
        if self.state.mode == ControlMode::Position {
            // Counted on its own clock: the simulator's physics step may be
            // longer than a control period.
            while self.synced_to + CONTROL_PERIOD <= now {
                self.synced_to += CONTROL_PERIOD;
                let counts = counts(sim);
                let units = [0, 1].map(|i| {
                    (self.state.target[i] - counts[i])
                        .clamp(-POSITION_MODE_SPEED, POSITION_MODE_SPEED)
                });
                // Within ±POSITION_MODE_SPEED by the clamp above.
                sim.set_wheel_units(units[0] as i32, units[1] as i32);
                sim.advance_to(self.synced_to);
            }
        }
        sim.advance_to(now);
        self.synced_to = now;
        now
    }

    /// The reply to one well-formed command, from the simulator's state now.
    fn answer(&mut self, cmd: Command) -> Reply {
        let sim = self.sim.clone();
        let mut sim = lock(&sim);
        let now = self.sync(&mut sim);
        let state = &mut self.state;
        match cmd {
            Command::ReadVersion => Reply::Version {
                bios: EMULATOR_BIOS.into(),
                protocol: EMULATOR_PROTOCOL.into(),
            },
            Command::SetSpeed { left, right } => {
                state.mode = ControlMode::Speed;
                state.requested_units = [left, right];
                // The hardware's limit only (|D| ≤ 127, checked by the
                // parser): the daemon's working max speed is the driver's.
                sim.set_wheel_units(left, right);
                Reply::SpeedSet
            }
            Command::ReadSpeed => {
                let (left, right) = measured_units(&sim);
                Reply::Speed { left, right }
            }
            Command::SetPosition { left, right } => {
                let counts = counts(&sim);
                state.counter_offset = [i64::from(left) - counts[0], i64::from(right) - counts[1]];
                // A target in position mode keeps its place on the wheels.
                Reply::PositionSet
            }
            Command::ReadPosition => {
                let [left, right] = reported(&sim, state);
                Reply::Position { left, right }
            }
            Command::ReadMotionStatus => {
                let counts = counts(&sim);
                let actual = measured_units(&sim);
                let status = |i: usize, actual: i32| match state.mode {
                    ControlMode::Position => {
                        let error = state.target[i] - counts[i];
                        WheelStatus {
                            target_reached: error == 0,
                            mode: ControlMode::Position,
                            error: error.clamp(i32::MIN.into(), i32::MAX.into()) as i32,
                        }
                    }
                    ControlMode::Speed => {
                        // A stalled wheel (driven into a wall) shows as a
                        // speed error and an unreached target.
                        let error = state.requested_units[i] - actual;
                        WheelStatus {
                            target_reached: error == 0,
                            mode: ControlMode::Speed,
                            error,
                        }
                    }
                };
                Reply::MotionStatus {
                    left: status(0, actual.0),
                    right: status(1, actual.1),
                }
            }
            Command::SetLed { led, action } => {
                let on = &mut state.leds[usize::from(led.min(1))];
                *on = match action {
                    LedAction::Off => false,
                    LedAction::On => true,
                    LedAction::Toggle => !*on,
                };
                Reply::LedSet
            }
            Command::ReadProximity => {
                let frame = sim.sense(now);
                let true_calibration = *self
                    .control
                    .ir_calibration
                    .lock()
                    .unwrap_or_else(|e| e.into_inner());
                let file_calibration: Vec<(f64, f64)> = sim
                    .model()
                    .sensors
                    .iter()
                    .filter(|s| s.kind != cogmap_config::SensorKind::Bump)
                    .map(|s| (s.gain, s.offset))
                    .collect();
                let mut values = [0u16; SENSOR_COUNT];
                for (i, (value, reading)) in values.iter_mut().zip(frame.readings).enumerate() {
                    let reading = match (true_calibration, file_calibration.get(i)) {
                        (Some(truth), Some(&(file_gain, file_offset))) if file_gain > 0.0 => {
                            let (gain, offset) = truth[i];
                            gain * (reading - file_offset) / file_gain + offset
                        }
                        _ => reading,
                    };
                    let r = if reading.is_finite() {
                        reading.round()
                    } else {
                        0.0
                    };
                    *value = r.clamp(0.0, f64::from(MAX_SENSOR_VALUE)) as u16;
                }
                Reply::Proximity(values)
            }
            Command::ReadAmbient => Reply::Ambient([AMBIENT_DARK; SENSOR_COUNT]),
            Command::MoveTo { left, right } => {
                let now_reported = reported(&sim, state);
                let counts = counts(&sim);
                // The short way round the 32-bit counter.
                let delta = [
                    i64::from(left.wrapping_sub(now_reported[0])),
                    i64::from(right.wrapping_sub(now_reported[1])),
                ];
                state.target = [counts[0] + delta[0], counts[1] + delta[1]];
                state.mode = ControlMode::Position;
                Reply::MoveToSet
            }
        }
    }
}

/// The simulator's encoder counts (left, right).
fn counts(sim: &Simulator) -> [i64; 2] {
    match sim.drive() {
        Drive::Differential(d) => {
            let (l, r) = d.encoder_counts();
            [l, r]
        }
        // `new` admits differential drives only.
        Drive::Synchro(_) => [0, 0],
    }
}

/// The wheels' measured speeds over the last physics step, units.
fn measured_units(sim: &Simulator) -> (i32, i32) {
    match sim.drive() {
        Drive::Differential(d) => {
            let (l, r) = d.measured_units();
            (
                l.clamp(-MAX_SPEED, MAX_SPEED),
                r.clamp(-MAX_SPEED, MAX_SPEED),
            )
        }
        Drive::Synchro(_) => (0, 0),
    }
}

/// The counters as the robot reports them: offset, wrapped to 32 bits.
fn reported(sim: &Simulator, state: &RobotState) -> [i32; 2] {
    let counts = counts(sim);
    // Truncation to 32 bits is the counter's two's-complement wrap.
    [0, 1].map(|i| counts[i].wrapping_add(state.counter_offset[i]) as i32)
}
