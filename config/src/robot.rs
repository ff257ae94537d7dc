//! Robot models: body, drive and sensors (DESIGN §7).
//!
//! A model is loaded from a shipped preset (`khepera`, `nomad200`, files in
//! `config/robots/`) or from a robot file of the same format. Every figure is
//! a default taken from the robots' documentation, not a constant in code:
//! the simulator, the drivers and the neural interpretation all read them
//! from here.

use serde::{Deserialize, Serialize};

/// A robot model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotModel {
    /// The preset name (`khepera`, `nomad200`); networks record it so that a
    /// network trained for one robot is refused on another.
    pub name: String,
    /// Radius of the round body, metres. Collisions and the topological
    /// graph's minimum door width use it.
    pub body_radius: f64,
    pub drive: Drive,
    /// The response model shared by the IR sensors (used when any sensor has `kind = "ir"`).
    #[serde(default)]
    pub ir: IrModel,
    /// The echo model shared by the sonars (used when any sensor has `kind = "sonar"`).
    #[serde(default)]
    pub sonar: SonarModel,
    /// Every sensor in read-out order. Readings come in this order (bumps apart).
    #[serde(default, rename = "sensor")]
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
    pub kind: SensorKind,
    /// Position on the body, metres, x forward and y left.
    pub x: f64,
    pub y: f64,
    /// Direction the sensor faces, degrees counter-clockwise from forward.
    pub heading_deg: f64,
    /// Full opening angle of the beam (or of the bumper's arc), degrees.
    pub aperture_deg: f64,
    /// Per-sensor gain applied to the model's response (real IR sensors differ strongly).
    #[serde(default = "one")]
    pub gain: f64,
    /// Per-sensor offset added to the response, in the sensor's units.
    #[serde(default)]
    pub offset: f64,
}

fn one() -> f64 {
    1.0
}

/// The IR response: a table from distance to raw value, interpolated, with noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IrModel {
    /// `[distance_m, value]` pairs with increasing distance; beyond the last
    /// distance the value is the noise floor.
    pub response: Vec<[f64; 2]>,
    /// Largest raw value (Khepera: 1023).
    pub max_value: f64,
    /// The reading with nothing in range (ambient level).
    pub noise_floor: f64,
    /// Standard deviation of the multiplicative noise, relative.
    pub noise_rel: f64,
    /// Standard deviation of the additive noise, raw units.
    pub noise_abs: f64,
    /// Beyond this distance nothing is seen, metres.
    pub range_max: f64,
    /// Rays cast across the aperture.
    pub rays: u32,
}

impl Default for IrModel {
    fn default() -> Self {
        // The published Khepera II calibration of DESIGN §7.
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
            noise_rel: 0.05,
            noise_abs: 5.0,
            range_max: 0.10,
            rays: 5,
        }
    }
}

/// The sonar echo model (Polaroid transducers on the Nomad 200).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SonarModel {
    /// Shortest measurable range, metres.
    pub range_min: f64,
    /// Longest range, metres; also the reading when no echo returns.
    pub range_max: f64,
    /// Standard deviation of the range noise, relative (±1 %).
    pub noise_rel: f64,
    /// Readings are quantized to this step, metres.
    pub resolution: f64,
    /// Beyond this incidence angle a smooth wall reflects the ping away, degrees.
    pub critical_angle_deg: f64,
    /// Probability of a phantom long reading (multiple reflections).
    pub phantom_probability: f64,
    /// Rays cast across the aperture.
    pub rays: u32,
}

impl Default for SonarModel {
    fn default() -> Self {
        SonarModel {
            range_min: 0.15,
            range_max: 6.5,
            noise_rel: 0.01,
            resolution: 0.025,
            critical_angle_deg: 17.5,
            phantom_probability: 0.02,
            rays: 7,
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
