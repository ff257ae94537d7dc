//! The daemon's configuration file: one typed section per concern.
//!
//! Every section denies unknown keys and has a default for every field, so
//! an empty file is the embedded default: a simulated Khepera in `lab`, in
//! real time. The keys of docs/architecture.md §5 (`robot.model`, `driver.kind`,
//! `sim.world`, `sim.seed`, `state.dir`, `log.format`) are fixed; other
//! tools rely on them.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

pub use crate::sections::explore::ExploreSection;
pub use crate::sections::map::MapSection;
pub use crate::sections::motion::MotionSection;
pub use crate::sections::neural::NeuralSection;
pub use crate::sections::view::ViewSection;

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[robot]`: which robot model (preset or file).
    pub robot: RobotSection,
    /// `[driver]`: simulator or Khepera serial link.
    pub driver: DriverSection,
    /// `[sim]`: world, seed, time mode and odometry errors of the simulator.
    pub sim: SimSection,
    /// `[rates]`: how often the actors run.
    pub rates: RatesSection,
    /// `[supervisor]`: restart policies, backoff and intensity.
    pub supervisor: SupervisorSection,
    /// `[state]`: where the map is persisted.
    pub state: StateSection,
    /// `[log]`: output format and filter.
    pub log: LogSection,
    /// `[motion]`: the reactive controller.
    pub motion: MotionSection,
    /// `[neural]`: the network, the local grid and training.
    pub neural: NeuralSection,
    /// `[map]`: partitioning, lines and the graph.
    pub map: MapSection,
    /// `[explore]`: the counter-based explorer.
    pub explore: ExploreSection,
    /// `[view]`: the opt-in live view (a Foxglove WebSocket server).
    pub view: ViewSection,
    /// The directory that relative robot and world paths are resolved
    /// against: the config file's directory when loaded from a file, `None`
    /// (the current directory) otherwise. Not a key of the file.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// Which robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// A shipped preset (`khepera` | `nomad200`) or a path to a robot file.
    pub model: String,
}

impl Default for RobotSection {
    fn default() -> Self {
        RobotSection {
            model: "khepera".into(),
        }
    }
}

/// Which driver talks to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DriverKind {
    /// The built-in simulator.
    #[default]
    Sim,
    /// A real Khepera on a serial port.
    KheperaSerial,
}

/// `[driver]`: which robot interface the daemon talks to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverSection {
    /// `sim` or `khepera-serial`.
    pub kind: DriverKind,
    /// Serial device of a `khepera-serial` driver.
    pub port: String,
    /// 9600 (the Khepera's default), 19200, 38400, 57600 or 115200.
    pub baud: u32,
    /// A request that gets no reply within this time fails the link, milliseconds.
    pub timeout_ms: u64,
}

impl Default for DriverSection {
    fn default() -> Self {
        DriverSection {
            kind: DriverKind::Sim,
            port: "/dev/ttyUSB0".into(),
            baud: 9600,
            timeout_ms: 500,
        }
    }
}

/// The simulator: world, randomness, clock and odometry errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// A built-in world name or a path to a world file.
    pub world: String,
    /// Seeds the one RNG every random draw of a run comes from.
    pub seed: u64,
    /// Real time (`cogmap run`) or paused time that jumps when every task is idle.
    pub real_time: bool,
    /// Physics integration step, milliseconds.
    pub step_ms: u64,
    /// `[sim.odometry]`: the systematic and random odometry errors (E_d, E_b, slip).
    pub odometry: OdometryErrors,
}

impl Default for SimSection {
    fn default() -> Self {
        SimSection {
            world: "lab".into(),
            seed: 1,
            real_time: true,
            step_ms: 10,
            odometry: OdometryErrors::default(),
        }
    }
}

/// Odometry error sources as in UMBmark and the paper's simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryErrors {
    /// E_d: true right wheel diameter over true left one (1 = equal).
    /// The defaults are the residual errors of a UMBmark-calibrated robot, as in the paper.
    pub wheel_diameter_ratio: f64,
    /// E_b: true effective wheel base over the nominal one (1 = exact).
    pub wheel_base_ratio: f64,
    /// Standard deviation of random slip, relative to each wheel's travel.
    pub slip: f64,
}

impl Default for OdometryErrors {
    fn default() -> Self {
        OdometryErrors {
            wheel_diameter_ratio: 1.0005,
            wheel_base_ratio: 1.003,
            slip: 0.005,
        }
    }
}

/// Control and polling rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RatesSection {
    /// How often sensor-poll reads the driver, Hz.
    pub sensor_poll_hz: f64,
    /// How often motion sends a velocity command, Hz.
    pub motion_hz: f64,
}

impl Default for RatesSection {
    fn default() -> Self {
        RatesSection {
            sensor_poll_hz: 10.0,
            motion_hz: 10.0,
        }
    }
}

/// When a failed actor is restarted (Erlang/OTP child specs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Always restart, even after a normal exit.
    Permanent,
    /// Restart after a failure (panic or `Err`) only.
    Transient,
    /// Never restart.
    Temporary,
}

/// `[supervisor]`: how failed actors are restarted and when to give up (docs/architecture.md §8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSection {
    /// First restart delay, milliseconds; doubles on each restart.
    pub backoff_initial_ms: u64,
    /// Cap of the restart delay, milliseconds.
    pub backoff_max_ms: u64,
    /// More than this many restarts of one actor within `intensity_period_s` escalates.
    pub intensity_restarts: u32,
    /// The window of the intensity limit, seconds.
    pub intensity_period_s: f64,
    /// Restart policy per actor name; actors not listed are `permanent`.
    pub policy: BTreeMap<String, RestartPolicy>,
}

impl Default for SupervisorSection {
    fn default() -> Self {
        SupervisorSection {
            backoff_initial_ms: 100,
            backoff_max_ms: 5_000,
            intensity_restarts: 5,
            intensity_period_s: 10.0,
            policy: BTreeMap::new(),
        }
    }
}

/// Where map state survives restarts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateSection {
    /// Directory of the persisted map; created when missing.
    pub dir: PathBuf,
    /// The name of the place a real robot maps (a lab, a floor): recorded
    /// in `map.json` as the map's frame, so a map is never resumed at
    /// another site. Unused in the simulator, whose frame is the world.
    pub site: Option<String>,
}

impl Default for StateSection {
    fn default() -> Self {
        StateSection {
            dir: PathBuf::from("./cogmap-state"),
            site: None,
        }
    }
}

/// How log events are written on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    /// One human-readable line per event.
    #[default]
    Pretty,
    /// One JSON object per event, with the span fields, for machines.
    Json,
}

/// `[log]`: tracing output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// `pretty` or `json`.
    pub format: LogFormat,
    /// A `tracing` filter (`info`, `cogmap=debug,warn`); `RUST_LOG` overrides it.
    pub filter: String,
    /// Seconds between the daemon's heartbeat lines (mode, partitions,
    /// distance, U_m, last event), which also refresh the service manager's
    /// `STATUS=`; simulated seconds in `cogmap sim`.
    pub status_interval_s: f64,
}

impl Default for LogSection {
    fn default() -> Self {
        LogSection {
            format: LogFormat::Pretty,
            filter: "info".into(),
            status_interval_s: DEFAULT_STATUS_INTERVAL_S,
        }
    }
}

/// The default of `log.status_interval_s`, seconds.
pub const DEFAULT_STATUS_INTERVAL_S: f64 = 10.0;
/// The range of `log.status_interval_s`, seconds: from a tenth of a second
/// (a test) to a day.
pub const STATUS_INTERVAL_RANGE_S: (f64, f64) = (0.1, 86_400.0);

/// The actor names a `[supervisor.policy]` table may name (docs/architecture.md §2).
pub const ACTOR_NAMES: &[&str] = &[
    "sensor-poll",
    "interpret",
    "boundary-follow",
    "map-update",
    "explore",
    "motion",
    "driver",
];

/// The baud rates of the Khepera's serial link (docs/architecture.md §7).
pub const BAUD_RATES: &[u32] = &[9600, 19200, 38400, 57600, 115200];

/// The levels a `tracing` filter directive may end in.
const LOG_LEVELS: &[&str] = &["trace", "debug", "info", "warn", "error", "off"];

/// The range of actor rates, Hz. Below it a period overflows a `Duration`
/// (1e-300 Hz panicked) and the deadman waits minutes; above it the period
/// is shorter than any driver can answer.
pub const RATE_RANGE_HZ: (f64, f64) = (0.1, 1000.0);

/// Longest physics step, ms: a coarser step is no simulation of motion.
pub const MAX_STEP_MS: u64 = 1000;

/// `Err` unless `value` (already known positive) lies in [`RATE_RANGE_HZ`].
fn rate(value: f64, key: &str) -> Result<(), FieldError> {
    let (lo, hi) = RATE_RANGE_HZ;
    ensure(
        (lo..=hi).contains(&value),
        key,
        format!("must be in [{lo}, {hi}] Hz, got {value}"),
    )
}

fn positive(value: f64, key: &str) -> Result<(), FieldError> {
    ensure(
        value.is_finite() && value > 0.0,
        key,
        format!("must be a positive number, got {value}"),
    )
}

/// A light syntax check of a `tracing` filter: comma-separated directives,
/// each a level, a target, or `target=level`. Span filters (`[span{..}]`)
/// are passed through for `tracing-subscriber` to judge.
fn check_log_filter(filter: &str) -> Result<(), String> {
    for directive in filter.split(',').map(str::trim) {
        if directive.is_empty() {
            return Err(format!("`{filter}` has an empty directive"));
        }
        if directive.contains('[') {
            continue;
        }
        if let Some((target, level)) = directive.rsplit_once('=') {
            if target.is_empty() || !LOG_LEVELS.contains(&level.to_ascii_lowercase().as_str()) {
                return Err(format!(
                    "directive `{directive}` is not `target=level` with a level among {}",
                    LOG_LEVELS.join(", ")
                ));
            }
        }
    }
    Ok(())
}

/// Prefixes a section's relative key with the section name.
fn in_section(section: &str, result: Result<(), FieldError>) -> Result<(), FieldError> {
    result.map_err(|e| FieldError::new(format!("{section}.{}", e.key), e.message))
}

impl Config {
    /// The embedded default: a simulated Khepera in the built-in `lab`, in
    /// real time. Equal to the configuration an empty file gives.
    pub fn embedded_default() -> Config {
        Config::default()
    }

    /// Checks every value of the file's own sections and of the sections of
    /// the other subsystems; keys in the error are dotted from the top
    /// (`supervisor.backoff_initial_ms`). Robot and world names are checked
    /// by the loader, which can read the files they point to.
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(
            !self.robot.model.trim().is_empty(),
            "robot.model",
            "must name a preset (khepera | nomad200) or a robot file",
        )?;
        self.validate_driver()?;
        self.validate_sim()?;
        positive(self.rates.sensor_poll_hz, "rates.sensor_poll_hz")?;
        positive(self.rates.motion_hz, "rates.motion_hz")?;
        rate(self.rates.sensor_poll_hz, "rates.sensor_poll_hz")?;
        rate(self.rates.motion_hz, "rates.motion_hz")?;
        self.validate_supervisor()?;
        ensure(
            !self.state.dir.as_os_str().is_empty(),
            "state.dir",
            "must name a directory",
        )?;
        if let Some(site) = &self.state.site {
            ensure(
                !site.trim().is_empty(),
                "state.site",
                "must name the site (or be left out)",
            )?;
        }
        check_log_filter(&self.log.filter).map_err(|m| FieldError::new("log.filter", m))?;
        let (lo, hi) = STATUS_INTERVAL_RANGE_S;
        let interval = self.log.status_interval_s;
        ensure(
            interval.is_finite() && (lo..=hi).contains(&interval),
            "log.status_interval_s",
            format!("must be between {lo} and {hi} seconds, got {interval}"),
        )?;
        in_section("motion", self.motion.validate())?;
        in_section("neural", self.neural.validate())?;
        in_section("map", self.map.validate())?;
        in_section("explore", self.explore.validate())?;
        in_section("view", self.view.validate())?;
        Ok(())
    }

    fn validate_driver(&self) -> Result<(), FieldError> {
        let d = &self.driver;
        ensure(
            BAUD_RATES.contains(&d.baud),
            "driver.baud",
            format!(
                "{} is not a Khepera baud rate; use one of {}",
                d.baud,
                BAUD_RATES
                    .iter()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )?;
        ensure(d.timeout_ms > 0, "driver.timeout_ms", "must be positive")?;
        ensure(
            d.kind != DriverKind::KheperaSerial || !d.port.trim().is_empty(),
            "driver.port",
            "a khepera-serial driver needs a serial device",
        )
    }

    fn validate_sim(&self) -> Result<(), FieldError> {
        let s = &self.sim;
        ensure(
            !s.world.trim().is_empty(),
            "sim.world",
            "must name a built-in world or a world file",
        )?;
        ensure(s.step_ms > 0, "sim.step_ms", "must be positive")?;
        ensure(
            s.step_ms <= MAX_STEP_MS,
            "sim.step_ms",
            format!("must be at most {MAX_STEP_MS} ms, got {}", s.step_ms),
        )?;
        let o = &s.odometry;
        // Ratios far from 1 are not odometry errors but a wrong robot model.
        ensure(
            o.wheel_diameter_ratio.is_finite() && (0.5..=2.0).contains(&o.wheel_diameter_ratio),
            "sim.odometry.wheel_diameter_ratio",
            format!(
                "must be in [0.5, 2] (1 = equal wheels), got {}",
                o.wheel_diameter_ratio
            ),
        )?;
        ensure(
            o.wheel_base_ratio.is_finite() && (0.5..=2.0).contains(&o.wheel_base_ratio),
            "sim.odometry.wheel_base_ratio",
            format!(
                "must be in [0.5, 2] (1 = exact), got {}",
                o.wheel_base_ratio
            ),
        )?;
        ensure(
            o.slip.is_finite() && (0.0..1.0).contains(&o.slip),
            "sim.odometry.slip",
            format!("must be in [0, 1), got {}", o.slip),
        )
    }

    fn validate_supervisor(&self) -> Result<(), FieldError> {
        let s = &self.supervisor;
        ensure(
            s.backoff_initial_ms > 0,
            "supervisor.backoff_initial_ms",
            "must be positive",
        )?;
        ensure(
            s.backoff_initial_ms <= s.backoff_max_ms,
            "supervisor.backoff_initial_ms",
            format!(
                "{} ms exceeds backoff_max_ms ({} ms)",
                s.backoff_initial_ms, s.backoff_max_ms
            ),
        )?;
        ensure(
            s.intensity_restarts > 0,
            "supervisor.intensity_restarts",
            "must be positive",
        )?;
        positive(s.intensity_period_s, "supervisor.intensity_period_s")?;
        for actor in s.policy.keys() {
            ensure(
                ACTOR_NAMES.contains(&actor.as_str()),
                &format!("supervisor.policy.{actor}"),
                format!(
                    "`{actor}` is not an actor; actors: {}",
                    ACTOR_NAMES.join(", ")
                ),
            )?;
        }
        Ok(())
    }
}
