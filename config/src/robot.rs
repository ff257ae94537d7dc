//! Robot files: body, drive and sensors (docs/architecture.md, "Robots and
//! sensors").
//!
//! A robot file is a shipped preset (`khepera`, `nomad200`, files in
//! `config/robots/`) or a file of the same format. Every figure is a default
//! taken from the robots' documentation, not a constant in code. A file
//! holds two things, kept apart in two types:
//!
//! - [`RobotModel`], the description of the robot that its owner knows or
//!   measures: body, drive, sensor poses and apertures, the nominal IR
//!   response table and sonar range, each sensor's calibrated gain and
//!   offset (what `cogmap calibrate` would measure on a real robot). The
//!   learner, the drivers and the neural interpretation read only this.
//! - [`SensorPhysics`], what only a simulator needs to fake the sensors:
//!   noise figures, rays cast per beam, specular sonar physics. It is
//!   handed to the simulator and never to the actors.
//!
//! [`RobotFile`] is both, as read from one file.

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// A robot model: the learner's description of the robot (the part of a
/// robot file without the simulator's [`SensorPhysics`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotModel {
    /// The preset name (`khepera`, `nomad200`); networks record it so that a
    /// network trained for one robot is refused on another.
    pub name: String,
    /// Radius of the round body, metres. Collisions and the topological
    /// graph's minimum door width use it.
    pub body_radius: f64,
    /// How the robot moves: kinematics, wheel geometry and limits.
    pub drive: Drive,
    /// The response model shared by the IR sensors (used when any sensor has `kind = "ir"`).
    pub ir: IrModel,
    /// The echo model shared by the sonars (used when any sensor has `kind = "sonar"`).
    pub sonar: SonarModel,
    /// Every sensor in read-out order. Readings come in this order (bumps apart).
    #[serde(rename = "sensor")]
    pub sensors: Vec<SensorSpec>,
    /// The local occupancy grid the neural interpretation builds around the robot.
    pub local_grid: LocalGridSpec,
}

/// How the robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveKind {
    /// Two independently driven wheels (Khepera).
    Differential,
    /// All wheels translate and steer together (Nomad 200).
    Synchro,
}

/// Drive parameters. Fields that a drive kind does not use are ignored by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// Differential (Khepera) or synchro (Nomad 200): decides the kinematics used.
    pub kind: DriveKind,
    /// Distance between the wheels' contact points, metres (differential).
    #[serde(default)]
    pub wheel_base: f64,
    /// Nominal wheel diameter, metres: what odometry assumes.
    #[serde(default)]
    pub wheel_diameter: f64,
    /// Distance travelled per encoder pulse, metres (Khepera: 0.08 mm).
    #[serde(default)]
    pub encoder_resolution: f64,
    /// Speed of one command unit, m/s (Khepera: 8 mm/s per pulse/10 ms); 0 = continuous.
    #[serde(default)]
    pub speed_unit: f64,
    /// Largest forward speed, m/s.
    pub max_speed: f64,
    /// Largest turn (differential) or steering (synchro) rate, rad/s.
    pub max_turn_rate: f64,
}

/// What a sensor measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorKind {
    /// Infrared proximity: a raw value, higher = closer (Khepera 0–1023).
    Ir,
    /// Ultrasonic range: metres to the first echo, or the maximum range.
    Sonar,
    /// Bump switch: true while the covered arc of the body touches something.
    Bump,
}

/// One sensor on the body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// IR, sonar or bump: decides the sensor model and the unit of its reading.
    pub kind: SensorKind,
    /// Position on the body, metres, x forward and y left.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Direction the sensor faces, degrees counter-clockwise from forward.
    pub heading_deg: f64,
    /// Full opening angle of the beam (or of the bumper's arc), degrees.
    pub aperture_deg: f64,
    /// Per-sensor gain applied to the model's response (real IR sensors
    /// differ strongly): the robot's calibration, which the learner reads to
    /// convert readings and the simulator applies to make them.
    #[serde(default = "one")]
    pub gain: f64,
    /// Per-sensor offset added to the response, in the sensor's units (the
    /// robot's calibration, as `gain`).
    #[serde(default)]
    pub offset: f64,
}

fn one() -> f64 {
    1.0
}

/// The IR response: a table from distance to raw value, interpolated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IrModel {
    /// `[distance_m, value]` pairs with increasing distance; beyond the last
    /// distance the value is the noise floor.
    pub response: Vec<[f64; 2]>,
    /// Largest raw value (Khepera: 1023).
    pub max_value: f64,
    /// The reading with nothing in range (ambient level).
    pub noise_floor: f64,
    /// Beyond this distance nothing is seen, metres.
    pub range_max: f64,
}

impl IrModel {
    /// The nominal reading at `distance` metres: the response table linearly
    /// interpolated, its first value closer than the table, the noise floor
    /// beyond the table or beyond `range_max`. No per-sensor gain, no noise.
    pub fn response_at(&self, distance: f64) -> f64 {
        if distance.is_nan() || distance > self.range_max {
            return self.noise_floor;
        }
        let Some(first) = self.response.first() else {
            return self.noise_floor;
        };
        if distance <= first[0] {
            return first[1];
        }
        for pair in self.response.windows(2) {
            let ([d0, v0], [d1, v1]) = (pair[0], pair[1]);
            if distance <= d1 {
                let f = if d1 > d0 {
                    (distance - d0) / (d1 - d0)
                } else {
                    1.0
                };
                return v0 + f * (v1 - v0);
            }
        }
        self.noise_floor
    }
}

impl IrModel {
    /// The distance at which the nominal response reads `counts`: the
    /// table inverted ([`IrModel::response_at`]'s inverse; values decrease
    /// with distance), the first distance for a value at or above the
    /// table's first. `None` below the table's last value (nothing seen).
    pub fn distance_at(&self, counts: f64) -> Option<f64> {
        let first = self.response.first()?;
        if counts >= first[1] {
            return Some(first[0]);
        }
        for pair in self.response.windows(2) {
            let ([d0, v0], [d1, v1]) = (pair[0], pair[1]);
            if counts >= v1 && v0 > v1 {
                return Some(d0 + (v0 - counts) / (v0 - v1) * (d1 - d0));
            }
        }
        None
    }
}

impl Default for IrModel {
    fn default() -> Self {
        // The published Khepera II calibration (docs/architecture.md).
        IrModel {
            response: vec![
                [0.008, 1023.0],
                [0.010, 1000.0],
                [0.020, 450.0],
                [0.030, 275.0],
                [0.040, 190.0],
                [0.050, 150.0],
                [0.060, 125.0],
                [0.070, 110.0],
                [0.080, 100.0],
                [0.090, 90.0],
                [0.100, 80.0],
            ],
            max_value: 1023.0,
            noise_floor: 80.0,
            range_max: 0.10,
        }
    }
}

/// The sonar echo model (Polaroid transducers on the Nomad 200).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SonarModel {
    /// Shortest measurable range, metres.
    pub range_min: f64,
    /// Longest range, metres; also the reading when no echo returns.
    pub range_max: f64,
    /// Readings are quantized to this step, metres.
    pub resolution: f64,
}

impl Default for SonarModel {
    fn default() -> Self {
        SonarModel {
            range_min: 0.15,
            range_max: 6.5,
            resolution: 0.025,
        }
    }
}

/// What only a simulator needs of a robot file's sensors: how noisy they
/// are, how many rays sample a beam, how sonar echoes behave on smooth
/// walls. Never handed to the learner.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SensorPhysics {
    /// The IR sensors' noise and beam sampling.
    pub ir: IrPhysics,
    /// The sonars' noise, specular reflection and beam sampling.
    pub sonar: SonarPhysics,
}

/// The simulator's IR figures (the `[ir]` table's `noise_rel`, `noise_abs`, `rays`).
#[derive(Debug, Clone, PartialEq)]
pub struct IrPhysics {
    /// Standard deviation of the multiplicative noise, relative.
    pub noise_rel: f64,
    /// Standard deviation of the additive noise, raw units.
    pub noise_abs: f64,
    /// Rays cast across the aperture.
    pub rays: u32,
}

impl Default for IrPhysics {
    fn default() -> Self {
        IrPhysics {
            noise_rel: 0.05,
            noise_abs: 5.0,
            rays: 5,
        }
    }
}

/// The simulator's sonar figures (the `[sonar]` table's `noise_rel`,
/// `critical_angle_deg`, `phantom_probability`, `rays`).
#[derive(Debug, Clone, PartialEq)]
pub struct SonarPhysics {
    /// Standard deviation of the range noise, relative (±1 %).
    pub noise_rel: f64,
    /// Beyond this incidence angle a smooth wall reflects the ping away, degrees.
    pub critical_angle_deg: f64,
    /// Probability of a phantom long reading (multiple reflections).
    pub phantom_probability: f64,
    /// Rays cast across the aperture.
    pub rays: u32,
}

impl Default for SonarPhysics {
    fn default() -> Self {
        SonarPhysics {
            noise_rel: 0.01,
            critical_angle_deg: 17.5,
            phantom_probability: 0.02,
            rays: 7,
        }
    }
}

/// A robot file as read: the learner's [`RobotModel`] and the simulator's
/// [`SensorPhysics`].
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFile {
    /// The description the learner and the drivers receive.
    pub model: RobotModel,
    /// What only the simulator receives.
    pub physics: SensorPhysics,
}

/// A robot file's text, exactly as written: one `[ir]` and one `[sonar]`
/// table holding both the model's and the simulator's figures.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobotFile {
    name: String,
    body_radius: f64,
    drive: Drive,
    #[serde(default)]
    ir: RawIr,
    #[serde(default)]
    sonar: RawSonar,
    #[serde(default, rename = "sensor")]
    sensors: Vec<SensorSpec>,
    local_grid: LocalGridSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIr {
    response: Vec<[f64; 2]>,
    max_value: f64,
    noise_floor: f64,
    noise_rel: f64,
    noise_abs: f64,
    range_max: f64,
    rays: u32,
}

impl Default for RawIr {
    fn default() -> Self {
        let (m, p) = (IrModel::default(), IrPhysics::default());
        RawIr {
            response: m.response,
            max_value: m.max_value,
            noise_floor: m.noise_floor,
            noise_rel: p.noise_rel,
            noise_abs: p.noise_abs,
            range_max: m.range_max,
            rays: p.rays,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSonar {
    range_min: f64,
    range_max: f64,
    noise_rel: f64,
    resolution: f64,
    critical_angle_deg: f64,
    phantom_probability: f64,
    rays: u32,
}

impl Default for RawSonar {
    fn default() -> Self {
        let (m, p) = (SonarModel::default(), SonarPhysics::default());
        RawSonar {
            range_min: m.range_min,
            range_max: m.range_max,
            noise_rel: p.noise_rel,
            resolution: m.resolution,
            critical_angle_deg: p.critical_angle_deg,
            phantom_probability: p.phantom_probability,
            rays: p.rays,
        }
    }
}

impl From<RawRobotFile> for RobotFile {
    fn from(raw: RawRobotFile) -> RobotFile {
        RobotFile {
            model: RobotModel {
                name: raw.name,
                body_radius: raw.body_radius,
                drive: raw.drive,
                ir: IrModel {
                    response: raw.ir.response,
                    max_value: raw.ir.max_value,
                    noise_floor: raw.ir.noise_floor,
                    range_max: raw.ir.range_max,
                },
                sonar: SonarModel {
                    range_min: raw.sonar.range_min,
                    range_max: raw.sonar.range_max,
                    resolution: raw.sonar.resolution,
                },
                sensors: raw.sensors,
                local_grid: raw.local_grid,
            },
            physics: SensorPhysics {
                ir: IrPhysics {
                    noise_rel: raw.ir.noise_rel,
                    noise_abs: raw.ir.noise_abs,
                    rays: raw.ir.rays,
                },
                sonar: SonarPhysics {
                    noise_rel: raw.sonar.noise_rel,
                    critical_angle_deg: raw.sonar.critical_angle_deg,
                    phantom_probability: raw.sonar.phantom_probability,
                    rays: raw.sonar.rays,
                },
            },
        }
    }
}

/// The local grid of the neural interpretation (paper §III-A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalGridSpec {
    /// Cells per side (Nomad 200: 28; Khepera: 14).
    pub cells: u32,
    /// Side of one square cell, metres (Nomad 200: 0.13; Khepera: 0.01).
    pub cell_size: f64,
}

fn positive(value: f64, key: &str, what: &str) -> Result<(), FieldError> {
    ensure(
        value.is_finite() && value > 0.0,
        key,
        format!("{what} must be a positive number, got {value}"),
    )
}

fn non_negative(value: f64, key: &str, what: &str) -> Result<(), FieldError> {
    ensure(
        value.is_finite() && value >= 0.0,
        key,
        format!("{what} must be zero or positive, got {value}"),
    )
}

/// Sensors may sit on the body's rim but not beyond it; the slack absorbs
/// rounding in hand-written positions and catches millimetres typed as metres.
const SENSOR_RIM_SLACK: f64 = 1.05;

/// Most rays one IR or sonar reading may sample: every frame casts
/// `rays × sensors` rays, so an absurd count would stall the simulator.
pub const MAX_RAYS: u32 = 64;

/// Most cells per side of the local grid: the grid holds `cells²` log-odds
/// and one network activation per cell each frame.
pub const MAX_GRID_CELLS: u32 = 256;

impl RobotFile {
    /// Checks the file: a positive body, drive parameters consistent with
    /// the drive kind, a monotone IR response, sane sonar figures, sensors on
    /// the body with apertures in (0°, 360°), and a usable local grid.
    /// Keys are relative to the robot file (`sensor[3].aperture_deg`).
    pub fn validate(&self) -> Result<(), FieldError> {
        let m = &self.model;
        ensure(!m.name.trim().is_empty(), "name", "must not be empty")?;
        positive(m.body_radius, "body_radius", "the body radius")?;
        self.validate_drive()?;
        self.validate_ir()?;
        self.validate_sonar()?;
        ensure(
            m.sensors.iter().any(|s| s.kind != SensorKind::Bump),
            "sensor",
            "a robot needs at least one IR or sonar sensor",
        )?;
        for (i, s) in m.sensors.iter().enumerate() {
            let key = |field: &str| format!("sensor[{i}].{field}");
            ensure(s.x.is_finite(), &key("x"), "must be a finite number")?;
            ensure(s.y.is_finite(), &key("y"), "must be a finite number")?;
            let rim = s.x.hypot(s.y);
            ensure(
                rim <= m.body_radius * SENSOR_RIM_SLACK,
                &key("x"),
                format!(
                    "sensor[{i}] at ({}, {}) lies {rim:.4} m from the centre, outside the body \
                     (radius {} m; positions are in metres)",
                    s.x, s.y, m.body_radius
                ),
            )?;
            ensure(
                s.heading_deg.is_finite(),
                &key("heading_deg"),
                "must be a finite number",
            )?;
            ensure(
                s.aperture_deg > 0.0 && s.aperture_deg < 360.0,
                &key("aperture_deg"),
                format!("must be in (0, 360) degrees, got {}", s.aperture_deg),
            )?;
            positive(s.gain, &key("gain"), "the gain")?;
            ensure(
                s.offset.is_finite(),
                &key("offset"),
                "must be a finite number",
            )?;
        }
        ensure(
            (2..=MAX_GRID_CELLS).contains(&m.local_grid.cells),
            "local_grid.cells",
            format!(
                "must be in [2, {MAX_GRID_CELLS}], got {}",
                m.local_grid.cells
            ),
        )?;
        positive(
            m.local_grid.cell_size,
            "local_grid.cell_size",
            "the cell size",
        )?;
        Ok(())
    }

    fn validate_drive(&self) -> Result<(), FieldError> {
        let d = &self.model.drive;
        if d.kind == DriveKind::Differential {
            positive(
                d.wheel_base,
                "drive.wheel_base",
                "a differential drive's wheel base",
            )?;
            positive(
                d.encoder_resolution,
                "drive.encoder_resolution",
                "a differential drive's encoder resolution",
            )?;
        } else {
            non_negative(d.wheel_base, "drive.wheel_base", "the wheel base")?;
            non_negative(
                d.encoder_resolution,
                "drive.encoder_resolution",
                "the encoder resolution",
            )?;
        }
        positive(
            d.wheel_diameter,
            "drive.wheel_diameter",
            "the wheel diameter",
        )?;
        non_negative(d.speed_unit, "drive.speed_unit", "the speed unit")?;
        positive(d.max_speed, "drive.max_speed", "the largest speed")?;
        positive(
            d.max_turn_rate,
            "drive.max_turn_rate",
            "the largest turn rate",
        )?;
        ensure(
            d.speed_unit <= d.max_speed,
            "drive.speed_unit",
            format!(
                "one speed unit ({} m/s) exceeds max_speed ({} m/s)",
                d.speed_unit, d.max_speed
            ),
        )
    }

    fn validate_ir(&self) -> Result<(), FieldError> {
        let ir = &self.model.ir;
        let noise = &self.physics.ir;
        positive(ir.max_value, "ir.max_value", "the largest raw value")?;
        ensure(
            !ir.response.is_empty(),
            "ir.response",
            "needs at least one [distance, value] pair",
        )?;
        for (i, pair) in ir.response.iter().enumerate() {
            let [distance, value] = *pair;
            let key = format!("ir.response[{i}]");
            ensure(
                distance.is_finite() && distance >= 0.0,
                &key,
                format!("entry {i}: distance must be zero or positive, got {distance}"),
            )?;
            ensure(
                value.is_finite() && (0.0..=ir.max_value).contains(&value),
                &key,
                format!(
                    "entry {i}: value {value} is outside [0, max_value = {}]",
                    ir.max_value
                ),
            )?;
            if i > 0 {
                let [previous_distance, previous_value] = ir.response[i - 1];
                ensure(
                    distance > previous_distance,
                    &key,
                    format!(
                        "distances must increase: entry {i} ({distance} m) after {previous_distance} m"
                    ),
                )?;
                ensure(
                    value <= previous_value,
                    &key,
                    format!(
                        "values must not increase with distance: entry {i} ({value}) after {previous_value}"
                    ),
                )?;
            }
        }
        ensure(
            ir.noise_floor.is_finite() && (0.0..=ir.max_value).contains(&ir.noise_floor),
            "ir.noise_floor",
            format!(
                "must be in [0, max_value = {}], got {}",
                ir.max_value, ir.noise_floor
            ),
        )?;
        non_negative(noise.noise_rel, "ir.noise_rel", "the relative noise")?;
        non_negative(noise.noise_abs, "ir.noise_abs", "the absolute noise")?;
        positive(ir.range_max, "ir.range_max", "the range")?;
        ensure(
            (1..=MAX_RAYS).contains(&noise.rays),
            "ir.rays",
            format!("must be in [1, {MAX_RAYS}], got {}", noise.rays),
        )
    }

    fn validate_sonar(&self) -> Result<(), FieldError> {
        let s = &self.model.sonar;
        let p = &self.physics.sonar;
        non_negative(s.range_min, "sonar.range_min", "the shortest range")?;
        ensure(
            s.range_max.is_finite() && s.range_max > s.range_min,
            "sonar.range_max",
            format!(
                "must exceed range_min ({} m), got {}",
                s.range_min, s.range_max
            ),
        )?;
        non_negative(p.noise_rel, "sonar.noise_rel", "the relative noise")?;
        non_negative(s.resolution, "sonar.resolution", "the resolution")?;
        ensure(
            p.critical_angle_deg > 0.0 && p.critical_angle_deg <= 90.0,
            "sonar.critical_angle_deg",
            format!("must be in (0, 90] degrees, got {}", p.critical_angle_deg),
        )?;
        ensure(
            (0.0..=1.0).contains(&p.phantom_probability),
            "sonar.phantom_probability",
            format!("is a probability, in [0, 1]; got {}", p.phantom_probability),
        )?;
        ensure(
            (1..=MAX_RAYS).contains(&p.rays),
            "sonar.rays",
            format!("must be in [1, {MAX_RAYS}], got {}", p.rays),
        )
    }
}

impl RobotModel {
    /// The kind of range sensor the neural interpretation reads: the sonars
    /// when the robot has any (the Nomad 200's IR ring is short-range
    /// help for the reactive module), else the IR sensors (the Khepera).
    pub fn interpretation_kind(&self) -> SensorKind {
        if self.sensors.iter().any(|s| s.kind == SensorKind::Sonar) {
            SensorKind::Sonar
        } else {
            SensorKind::Ir
        }
    }

    /// The sensors whose readings feed the neural interpretation: pairs of
    /// (index in the readings vector, i.e. among non-bump sensors; spec).
    pub fn interpretation_sensors(&self) -> Vec<(usize, &SensorSpec)> {
        let kind = self.interpretation_kind();
        self.sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .enumerate()
            .filter(|(_, s)| s.kind == kind)
            .collect()
    }
}
