//! Drive kinematics: how a velocity command moves the robot truly, and what
//! its odometry believes, for the two drives of docs/architecture.md §7.
//!
//! Pure and synchronous. Each physics step is two phases so that the
//! simulator can resolve collisions in between: [`Drive::plan`] draws the
//! step's random slip and returns the *true* motion the wheels would make
//! over the whole step; the simulator shortens it to the collision-free
//! fraction `s`; [`Drive::commit`] then advances the wheels by that fraction
//! and returns the *odometry* motion. Both motions are arcs `(ds, dθ)`
//! integrated exactly by [`integrate_arc`].
//!
//! - **Differential** (Khepera): the command becomes two wheel speeds,
//!   quantized to whole `speed_unit` steps (rounded to nearest, half away
//!   from zero) and limited to ±127 units, as the real robot's speed command.
//!   The wheel controllers turn each wheel by the commanded number of encoder
//!   pulses; the encoders count that rotation. The true ground travel of a
//!   wheel is its rotation times its *true* diameter (UMBmark: the nominal
//!   one split by E_d between the wheels, D_R/D_L = E_d, mean nominal) times
//!   a random slip factor, and the true wheel base is E_b × nominal.
//!   Odometry integrates the encoder counts with the nominal figures.
//! - **Synchro** (Nomad 200): translation and steering rates limited to
//!   `max_speed`/`max_turn_rate`. As in the paper's Nomad simulator,
//!   odometry integrates the ideal commanded velocities and the true motion
//!   perturbed ones: translation × (1 + slip·N), rotation × E_b plus a drift
//!   of (E_d − 1)·ds / (2·body_radius) (the curvature bias unequal wheels
//!   would give over the body's track) and a random heading slip
//!   proportional to the motion.
//!
//! A blocked step (the body touching a wall) stalls the wheels for the
//! blocked part: encoders and odometry advance by the same fraction as the
//! true pose, so with zero noise (E_d = E_b = 1, slip = 0) odometry equals
//! the true pose.

use cogmap_config::geom::normalize_angle;
use cogmap_config::robot::{Drive as DriveSpec, DriveKind};
use cogmap_config::schema::OdometryErrors;
use cogmap_config::Pose;
use rand::Rng;
use rand_distr::StandardNormal;

use cogmap_robot::{DriverError, VelocityCmd};

/// Largest magnitude of a Khepera speed command, units.
pub const MAX_SPEED_UNITS: i32 = 127;

/// A motion over one step: an arc of length `ds` (metres, forward positive)
/// turning by `dtheta` (radians, counter-clockwise positive).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Arc {
    /// Path length, metres (negative backwards).
    pub ds: f64,
    /// Heading change, radians.
    pub dtheta: f64,
}

impl Arc {
    /// The same arc, shortened to the fraction `s`.
    pub fn scaled(self, s: f64) -> Arc {
        Arc {
            ds: self.ds * s,
            dtheta: self.dtheta * s,
        }
    }
}

/// Moves a pose along an arc (exact for a constant-curvature step).
pub fn integrate_arc(pose: Pose, arc: Arc) -> Pose {
    let Arc { ds, dtheta } = arc;
    let theta1 = pose.theta + dtheta;
    let (x, y) = if dtheta.abs() < 1e-12 {
        let mid = pose.theta + 0.5 * dtheta;
        (pose.x + ds * mid.cos(), pose.y + ds * mid.sin())
    } else {
        let radius = ds / dtheta;
        (
            pose.x + radius * (theta1.sin() - pose.theta.sin()),
            pose.y - radius * (theta1.cos() - pose.theta.cos()),
        )
    };
    Pose::new(x, y, normalize_angle(theta1))
}

/// Quantizes a wheel speed to whole command units: rounded to nearest (half
/// away from zero) and limited to ±[`MAX_SPEED_UNITS`]. 0.013 m/s at 8 mm/s
/// per unit is 1.625 units and gives 2 (16 mm/s).
pub fn quantize_speed(speed: f64, unit: f64) -> i32 {
    if unit <= 0.0 || !speed.is_finite() {
        return 0;
    }
    let units = (speed / unit).round();
    units.clamp(-(MAX_SPEED_UNITS as f64), MAX_SPEED_UNITS as f64) as i32
}

/// Snaps a pulse count within 1e-9 of a whole number onto it: the wheel
/// controllers deliver whole pulses per control period, and float round-off
/// must not make the encoder lag a pulse behind.
fn snap(pulses: f64) -> f64 {
    let r = pulses.round();
    if (pulses - r).abs() < 1e-9 {
        r
    } else {
        pulses
    }
}

/// The two-wheel drive of the Khepera.
#[derive(Debug, Clone, PartialEq)]
pub struct DifferentialDrive {
    /// Nominal wheel base, metres: what odometry assumes.
    nominal_base: f64,
    /// True wheel base (nominal × E_b), metres.
    true_base: f64,
    /// True diameter over nominal, left and right (UMBmark's E_d split).
    true_scale: [f64; 2],
    /// Ground travel per encoder pulse with the nominal diameter, metres.
    encoder_resolution: f64,
    /// Speed of one command unit, m/s; 0 = continuous speeds.
    speed_unit: f64,
    max_speed: f64,
    max_turn_rate: f64,
    slip: f64,
    /// Commanded wheel speeds in encoder pulses per second, left and right.
    pulse_rate: [f64; 2],
    /// Commanded wheel speeds in command units (quantized drives only).
    units: [i32; 2],
    /// The step planned by `plan`: pulses each wheel turns over the whole step.
    planned_pulses: [f64; 2],
    /// The planned step's length, seconds.
    planned_dt: f64,
    /// What the wheels really turned over the last step, pulses per second
    /// (0 when blocked by a wall): the measured speed a Khepera reports.
    measured_rate: [f64; 2],
    /// True wheel rotation since the start, in pulses (fractional).
    rotation: [f64; 2],
    /// Encoder counters: whole pulses of `rotation`.
    counts: [i64; 2],
}

impl DifferentialDrive {
    fn new(spec: &DriveSpec, errors: &OdometryErrors) -> Result<Self, DriverError> {
        for (key, value) in [
            ("drive.wheel_base", spec.wheel_base),
            ("drive.encoder_resolution", spec.encoder_resolution),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DriverError::Config(format!(
                    "{key} must be positive for a differential drive, got {value}"
                )));
            }
        }
        let ed = errors.wheel_diameter_ratio;
        if !(ed.is_finite() && ed > 0.0) {
            return Err(DriverError::Config(format!(
                "sim.odometry.wheel_diameter_ratio must be positive, got {ed}"
            )));
        }
        Ok(DifferentialDrive {
            nominal_base: spec.wheel_base,
            true_base: spec.wheel_base * errors.wheel_base_ratio,
            true_scale: [2.0 / (ed + 1.0), 2.0 / (1.0 / ed + 1.0)],
            encoder_resolution: spec.encoder_resolution,
            speed_unit: spec.speed_unit.max(0.0),
            max_speed: spec.max_speed,
            max_turn_rate: spec.max_turn_rate,
            slip: errors.slip,
            pulse_rate: [0.0; 2],
            units: [0; 2],
            planned_pulses: [0.0; 2],
            planned_dt: 0.0,
            measured_rate: [0.0; 2],
            rotation: [0.0; 2],
            counts: [0; 2],
        })
    }

    fn set_command(&mut self, cmd: VelocityCmd) {
        let v = finite_clamp(cmd.v, self.max_speed);
        let omega = finite_clamp(cmd.omega, self.max_turn_rate);
        let half = 0.5 * self.nominal_base;
        let wheel = [v - omega * half, v + omega * half];
        for (i, speed) in wheel.into_iter().enumerate() {
            self.pulse_rate[i] = if self.speed_unit > 0.0 {
                self.units[i] = quantize_speed(speed, self.speed_unit);
                self.units[i] as f64 * snap(self.speed_unit / self.encoder_resolution)
            } else {
                speed / self.encoder_resolution
            };
        }
    }

    /// Sets the wheel speeds in command units directly, as the robot's own
    /// `D,l,r` does: limited only by the hardware's ±127 units, not by the
    /// model's working `max_speed` (which the host's driver enforces).
    pub fn set_wheel_units(&mut self, left: i32, right: i32) {
        for (i, units) in [left, right].into_iter().enumerate() {
            let units = units.clamp(-MAX_SPEED_UNITS, MAX_SPEED_UNITS);
            self.units[i] = units;
            self.pulse_rate[i] = if self.speed_unit > 0.0 {
                f64::from(units) * snap(self.speed_unit / self.encoder_resolution)
            } else {
                0.0
            };
        }
    }

    fn plan(&mut self, dt: f64, rng: &mut impl Rng) -> Arc {
        self.planned_dt = dt;
        let mut travel = [0.0; 2];
        for (i, travel) in travel.iter_mut().enumerate() {
            let pulses = snap(self.pulse_rate[i] * dt);
            self.planned_pulses[i] = pulses;
            let slip: f64 = rng.sample(StandardNormal);
            *travel =
                pulses * self.encoder_resolution * self.true_scale[i] * (1.0 + self.slip * slip);
        }
        wheels_to_arc(travel, self.true_base)
    }

    fn commit(&mut self, fraction: f64) -> Arc {
        let mut travel = [0.0; 2];
        for (i, travel) in travel.iter_mut().enumerate() {
            self.rotation[i] += self.planned_pulses[i] * fraction;
            self.measured_rate[i] = if self.planned_dt > 0.0 {
                self.planned_pulses[i] * fraction / self.planned_dt
            } else {
                0.0
            };
            let count = self.rotation[i].floor() as i64;
            *travel = (count - self.counts[i]) as f64 * self.encoder_resolution;
            self.counts[i] = count;
        }
        wheels_to_arc(travel, self.nominal_base)
    }

    /// The commanded wheel speeds in command units (left, right).
    pub fn wheel_units(&self) -> (i32, i32) {
        (self.units[0], self.units[1])
    }

    /// The wheels' measured speeds over the last physics step in command
    /// units (left, right), rounded: the commanded units while the wheels
    /// turn freely, less (0 when driven straight into a wall) when blocked.
    pub fn measured_units(&self) -> (i32, i32) {
        let unit = |i: usize| {
            if self.speed_unit > 0.0 {
                let units = self.measured_rate[i] * self.encoder_resolution / self.speed_unit;
                units
                    .round()
                    .clamp(f64::from(-MAX_SPEED_UNITS), f64::from(MAX_SPEED_UNITS))
                    as i32
            } else {
                0
            }
        };
        (unit(0), unit(1))
    }

    /// The encoder counters (left, right), pulses since the start.
    pub fn encoder_counts(&self) -> (i64, i64) {
        (self.counts[0], self.counts[1])
    }
}

fn wheels_to_arc([left, right]: [f64; 2], base: f64) -> Arc {
    Arc {
        ds: 0.5 * (left + right),
        dtheta: (right - left) / base,
    }
}

/// Limits `x` to `±limit`; a non-finite command is no motion.
fn finite_clamp(x: f64, limit: f64) -> f64 {
    if !x.is_finite() {
        return 0.0;
    }
    let limit = limit.abs();
    x.clamp(-limit, limit)
}

/// The synchro drive of the Nomad 200.
#[derive(Debug, Clone, PartialEq)]
pub struct SynchroDrive {
    max_speed: f64,
    max_turn_rate: f64,
    /// E_b: true rotation over commanded.
    rotation_scale: f64,
    /// Heading drift per metre travelled, rad/m: (E_d − 1) / (2·body_radius).
    drift_per_metre: f64,
    /// Heading slip scale per metre travelled, rad/m.
    track: f64,
    slip: f64,
    /// The commanded (limited) velocities.
    v: f64,
    omega: f64,
    /// The ideal motion of the planned step: what odometry integrates.
    planned_ideal: Arc,
}

impl SynchroDrive {
    fn new(
        spec: &DriveSpec,
        errors: &OdometryErrors,
        body_radius: f64,
    ) -> Result<Self, DriverError> {
        if !(body_radius.is_finite() && body_radius > 0.0) {
            return Err(DriverError::Config(format!(
                "body_radius must be positive, got {body_radius}"
            )));
        }
        let track = 2.0 * body_radius;
        Ok(SynchroDrive {
            max_speed: spec.max_speed,
            max_turn_rate: spec.max_turn_rate,
            rotation_scale: errors.wheel_base_ratio,
            drift_per_metre: (errors.wheel_diameter_ratio - 1.0) / track,
            track,
            slip: errors.slip,
            v: 0.0,
            omega: 0.0,
            planned_ideal: Arc::default(),
        })
    }

    fn set_command(&mut self, cmd: VelocityCmd) {
        self.v = finite_clamp(cmd.v, self.max_speed);
        self.omega = finite_clamp(cmd.omega, self.max_turn_rate);
    }

    fn plan(&mut self, dt: f64, rng: &mut impl Rng) -> Arc {
        let ideal = Arc {
            ds: self.v * dt,
            dtheta: self.omega * dt,
        };
        self.planned_ideal = ideal;
        let n_translation: f64 = rng.sample(StandardNormal);
        let n_heading: f64 = rng.sample(StandardNormal);
        Arc {
            ds: ideal.ds * (1.0 + self.slip * n_translation),
            dtheta: ideal.dtheta * self.rotation_scale
                + self.drift_per_metre * ideal.ds
                + self.slip * n_heading * (ideal.dtheta.abs() + ideal.ds.abs() / self.track),
        }
    }

    fn commit(&mut self, fraction: f64) -> Arc {
        self.planned_ideal.scaled(fraction)
    }
}

/// The drive of a robot model, with its wheels' state.
#[derive(Debug, Clone, PartialEq)]
pub enum Drive {
    /// Two driven wheels with encoders (Khepera).
    Differential(DifferentialDrive),
    /// Translation and steering (Nomad 200).
    Synchro(SynchroDrive),
}

impl Drive {
    /// The drive of a model with the simulator's odometry errors.
    pub fn new(
        spec: &DriveSpec,
        errors: &OdometryErrors,
        body_radius: f64,
    ) -> Result<Drive, DriverError> {
        for (key, value) in [
            ("drive.max_speed", spec.max_speed),
            ("drive.max_turn_rate", spec.max_turn_rate),
            ("sim.odometry.wheel_base_ratio", errors.wheel_base_ratio),
            ("sim.odometry.slip", errors.slip),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DriverError::Config(format!(
                    "{key} must be a non-negative number, got {value}"
                )));
            }
        }
        Ok(match spec.kind {
            DriveKind::Differential => Drive::Differential(DifferentialDrive::new(spec, errors)?),
            DriveKind::Synchro => Drive::Synchro(SynchroDrive::new(spec, errors, body_radius)?),
        })
    }

    /// Sets the velocity command (limited, and quantized on a Khepera).
    pub fn set_command(&mut self, cmd: VelocityCmd) {
        match self {
            Drive::Differential(d) => d.set_command(cmd),
            Drive::Synchro(d) => d.set_command(cmd),
        }
    }

    /// Plans one step of `dt` seconds: draws its slip (two normal draws,
    /// always) and returns the true motion of the whole step.
    pub fn plan(&mut self, dt: f64, rng: &mut impl Rng) -> Arc {
        match self {
            Drive::Differential(d) => d.plan(dt, rng),
            Drive::Synchro(d) => d.plan(dt, rng),
        }
    }

    /// Completes the planned step up to the collision-free `fraction` in
    /// `[0, 1]` and returns the odometry motion.
    pub fn commit(&mut self, fraction: f64) -> Arc {
        match self {
            Drive::Differential(d) => d.commit(fraction),
            Drive::Synchro(d) => d.commit(fraction),
        }
    }
}
