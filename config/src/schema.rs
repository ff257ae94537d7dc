//! The daemon's configuration file: one typed section per concern.
//!
//! Every section denies unknown keys and has a default for every field, so
//! an empty file is the embedded default: a simulated Khepera in `lab`, in
//! real time. The keys of DESIGN §5 (`robot.model`, `driver.kind`,
//! `sim.world`, `sim.seed`, `state.dir`, `log.format`) are fixed; other
//! tools rely on them.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use crate::sections::explore::ExploreSection;
pub use crate::sections::map::MapSection;
pub use crate::sections::motion::MotionSection;
pub use crate::sections::neural::NeuralSection;

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub robot: RobotSection,
    pub driver: DriverSection,
    pub sim: SimSection,
    pub rates: RatesSection,
    pub supervisor: SupervisorSection,
    pub state: StateSection,
    pub log: LogSection,
    pub motion: MotionSection,
    pub neural: NeuralSection,
    pub map: MapSection,
    pub explore: ExploreSection,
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverSection {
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
    pub wheel_diameter_ratio: f64,
    /// E_b: true effective wheel base over the nominal one (1 = exact).
    pub wheel_base_ratio: f64,
    /// Standard deviation of random slip, relative to each wheel's travel.
    pub slip: f64,
}

impl Default for OdometryErrors {
    fn default() -> Self {
        OdometryErrors {
            wheel_diameter_ratio: 1.002,
            wheel_base_ratio: 1.01,
            slip: 0.01,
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSection {
    /// First restart delay, milliseconds; doubles on each restart.
    pub backoff_initial_ms: u64,
    /// Cap of the restart delay, milliseconds.
    pub backoff_max_ms: u64,
    /// More than this many restarts of one actor within `intensity_period_s` escalates.
    pub intensity_restarts: u32,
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
    pub dir: PathBuf,
}

impl Default for StateSection {
    fn default() -> Self {
        StateSection {
            dir: PathBuf::from("./cogmap-state"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    #[default]
    Pretty,
    Json,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    pub format: LogFormat,
    /// A `tracing` filter (`info`, `cogmap=debug,warn`); `RUST_LOG` overrides it.
    pub filter: String,
}

impl Default for LogSection {
    fn default() -> Self {
        LogSection {
            format: LogFormat::Pretty,
            filter: "info".into(),
        }
    }
}
