//! `cogmap calibrate --config FILE [--out ROBOT.toml]`: measures a real
//! robot's IR calibration against a flat wall and writes a robot file
//! (docs/architecture.md §1, "The robot description"; README, "Onboarding a
//! real Khepera").
//!
//! **Procedure.** The robot stands squarely facing a flat wall, `--start-gap`
//! metres between its front (the body's rim) and the wall (0, the default:
//! touching it). It drives straight in `--step` steps at `--speed`, backwards
//! away from the wall (`--direction away`, the default) or towards it
//! (`towards`), `--travel` metres at most. After each step it stops, waits
//! `--settle-ms` and reads every sensor `--samples` times; the step's
//! distance is the odometry displacement from the start, projected on the
//! start heading.
//!
//! **The fit.** Each IR sensor's reading is modelled as
//! `reading = gain × response(d) + offset`, with `response` the robot
//! file's nominal table and `d` the distance along the sensor's axis to the
//! wall (`(body_radius + gap − x) / cos(heading)`). Only the sensors that
//! *face* the wall — axis within [`FACING_DEG`] of straight ahead, on the
//! Khepera sensors 2 and 3 (or 6 and 7 when backing onto a wall with
//! `--facing back`) — are fitted: weighted least squares over
//! the steps, each step's mean weighted by the inverse variance of its
//! samples, saturated readings (at the table's first value or within
//! [`SATURATION_MARGIN`] of `max_value`) left out. A sensor that sees the
//! wall at an angle is not fitted: its response to an oblique wall is not
//! the table's. Every other IR sensor keeps gain 1 and gets as offset its
//! *floor*: the mean reading over the steps where its beam cannot reach the
//! wall, minus the table's `noise_floor` (so that it reads the nominal
//! floor with nothing in range). A sensor whose beam reached the wall at
//! every step keeps the base file's figures, and the report says so.
//!
//! **Output.** The config's robot file with each sensor's `gain` and
//! `offset` replaced and `name` set to `--name` (default
//! `<robot>-calibrated`): the format of `config/robots/*.toml`, checked by
//! reading it back through the loader before it is written. `cogmap train`
//! then trains the network for it (its config's `robot.model` = the file).
//!
//! **Safety.** The robot is driven only through the driver actor, whose
//! stop overtakes anything in flight; the procedure runs in a task of its
//! own, and whatever ends it — its end, an error, a panic, SIGINT, SIGTERM,
//! SIGHUP, SIGQUIT or SIGUSR1 — the robot is stopped before the command
//! returns (exit 130/143/… on a signal, and no file is written). Travel is
//! bounded by `--travel` (at most [`MAX_TRAVEL`]; overshooting it by a step
//! is an error), speed by [`MAX_SPEED`] and the robot's `max_speed`, each
//! step by a timeout (a robot that does not move is an error), and the
//! heading by [`MAX_TURN_DEG`] (a robot that turns is slipping or not
//! square to the wall). Driving towards the wall stops `MIN_GAP` short of
//! it, and early when a facing sensor saturates.

use std::path::PathBuf;
use std::time::Duration;

use cogmap_actors::msg::{DriverHandle, HandleError, StopReason};
use cogmap_config::robot::{DriveKind, SensorKind};
use cogmap_config::{Pose, RobotFile, RobotModel};
use cogmap_robot::VelocityCmd;
use tokio::time::Instant;

use crate::error::CommandError;
use crate::journal::Journal;

/// A sensor faces the wall when its axis is within this many degrees of
/// straight ahead (or straight behind, with `--facing back`).
pub const FACING_DEG: f64 = 10.0;
/// Readings this close to `max_value` (relative) are saturated, not fitted.
pub const SATURATION_MARGIN: f64 = 0.02;
/// The longest travel a calibration may ask for, metres.
pub const MAX_TRAVEL: f64 = 0.25;
/// The fastest a calibration may drive, m/s.
pub const MAX_SPEED: f64 = 0.05;
/// The heading may not change more than this during a calibration, degrees.
pub const MAX_TURN_DEG: f64 = 10.0;
/// Driving towards the wall ends this far from it, metres.
pub const MIN_GAP: f64 = 0.002;
/// Fewest unsaturated steps a fitted sensor needs.
pub const MIN_POINTS: usize = 4;
/// Pause between two frames read while driving or sampling: the robot (or
/// the simulator's clock, in paused time) moves on between them.
pub const POLL: Duration = Duration::from_millis(10);
/// A step's mean counts as known at least this well (counts²): readings are
/// integers, so identical samples do not make a step infinitely certain.
const MIN_VARIANCE: f64 = 0.25;

/// Which way the robot drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Direction {
    /// Away from the wall (the safe default: start touching it).
    #[default]
    Away,
    /// Towards the wall, stopping short of it.
    Towards,
}

/// Which side of the robot faces the wall.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Facing {
    /// The front (Khepera sensors 2 and 3 are fitted).
    #[default]
    Front,
    /// The back (Khepera sensors 6 and 7); "away" then drives forwards.
    Back,
}

/// Arguments of `cogmap calibrate`.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// The configuration: `[robot] model` (the nominal robot file) and `[driver]`.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Where to write the calibrated robot file (default `<name>.toml`).
    #[arg(long, value_name = "ROBOT.toml")]
    pub out: Option<PathBuf>,
    /// The calibrated robot's name (default `<robot>-calibrated`; letters, digits, `.`, `_`, `-`).
    #[arg(long)]
    pub name: Option<String>,
    /// Which side of the robot faces the wall.
    #[arg(long, value_enum, default_value_t = Facing::Front)]
    pub facing: Facing,
    /// Drive away from the wall or towards it.
    #[arg(long, value_enum, default_value_t = Direction::Away)]
    pub direction: Direction,
    /// Metres between the robot's rim and the wall at the start (0 = touching).
    #[arg(long, value_name = "M", default_value_t = 0.0)]
    pub start_gap: f64,
    /// Metres to travel at most (≤ 0.25).
    #[arg(long, value_name = "M", default_value_t = 0.09)]
    pub travel: f64,
    /// Metres per step.
    #[arg(long, value_name = "M", default_value_t = 0.002)]
    pub step: f64,
    /// Speed while stepping, m/s (≤ 0.05 and the robot's max_speed).
    #[arg(long, value_name = "M_PER_S", default_value_t = 0.02)]
    pub speed: f64,
    /// Readings of every sensor at each step.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub samples: u32,
    /// Wait after each stop before reading, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 100)]
    pub settle_ms: u64,
}

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// A bad argument: the flag and what is wrong.
    #[error("{flag}: {message}")]
    Argument {
        /// The flag.
        flag: &'static str,
        /// What is wrong with its value.
        message: String,
    },
    /// The robot file cannot be calibrated (no IR sensor facing the wall, …).
    #[error("robot {robot}: {message}")]
    Robot {
        /// The robot's name.
        robot: String,
        /// What is wrong.
        message: String,
    },
    /// The driver failed.
    #[error("the robot: {0}")]
    Driver(#[from] HandleError),
    /// The robot did not move as commanded.
    #[error("step {step}: {message}")]
    Motion {
        /// The step (1-based).
        step: u32,
        /// What happened.
        message: String,
    },
    /// A sensor's readings do not fit.
    #[error("sensor {sensor}: {message}")]
    Fit {
        /// The sensor's index in read-out order.
        sensor: usize,
        /// Why.
        message: String,
    },
}

impl From<CalibrationError> for CommandError {
    fn from(e: CalibrationError) -> Self {
        match e {
            CalibrationError::Argument { .. } | CalibrationError::Robot { .. } => {
                CommandError::Input(e.to_string())
            }
            _ => CommandError::Runtime(format!("calibration: {e}")),
        }
    }
}

/// How the robot is driven (validated [`CalibrateArgs`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Which side faces the wall.
    pub facing: Facing,
    /// Away from the wall or towards it.
    pub direction: Direction,
    /// Rim-to-wall distance at the start, metres.
    pub start_gap: f64,
    /// Longest travel, metres.
    pub travel: f64,
    /// Metres per step.
    pub step: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Readings per step.
    pub samples: u32,
    /// Wait after a stop.
    pub settle: Duration,
}

impl Plan {
    /// Checks the arguments against the robot and its limits.
    pub fn new(args: &CalibrateArgs, model: &RobotModel) -> Result<Plan, CalibrationError> {
        let bad = |flag, message: String| CalibrationError::Argument { flag, message };
        let finite = |v: f64| v.is_finite();
        if !(finite(args.start_gap) && args.start_gap >= 0.0 && args.start_gap <= MAX_TRAVEL) {
            return Err(bad(
                "--start-gap",
                format!("must be in [0, {MAX_TRAVEL}] m, got {}", args.start_gap),
            ));
        }
        if !(finite(args.travel) && args.travel > 0.0 && args.travel <= MAX_TRAVEL) {
            return Err(bad(
                "--travel",
                format!("must be in (0, {MAX_TRAVEL}] m, got {}", args.travel),
            ));
        }
        if !(finite(args.step) && args.step >= 0.0005 && args.step <= args.travel) {
            return Err(bad(
                "--step",
                format!(
                    "must be in [0.0005, --travel = {}] m, got {}",
                    args.travel, args.step
                ),
            ));
        }
        let top = MAX_SPEED.min(model.drive.max_speed);
        let bottom = model.drive.speed_unit.max(0.001);
        if !(finite(args.speed) && args.speed >= bottom && args.speed <= top) {
            return Err(bad(
                "--speed",
                format!(
                    "must be in [{bottom}, {top}] m/s (one speed unit of {} up to the smaller of \
                     {MAX_SPEED} and its max_speed), got {}",
                    model.name, args.speed
                ),
            ));
        }
        if !(1..=1000).contains(&args.samples) {
            return Err(bad(
                "--samples",
                format!("must be in [1, 1000], got {}", args.samples),
            ));
        }
        if args.settle_ms > 10_000 {
            return Err(bad(
                "--settle-ms",
                format!("must be at most 10000, got {}", args.settle_ms),
            ));
        }
        if args.direction == Direction::Towards && args.travel > args.start_gap - MIN_GAP {
            return Err(bad(
                "--travel",
                format!(
                    "driving towards the wall from --start-gap {} m may travel at most {:.4} m \
                     (it stops {MIN_GAP} m short of the wall), got {}",
                    args.start_gap,
                    (args.start_gap - MIN_GAP).max(0.0),
                    args.travel
                ),
            ));
        }
        Ok(Plan {
            facing: args.facing,
            direction: args.direction,
            start_gap: args.start_gap,
            travel: args.travel,
            step: args.step,
            speed: args.speed,
            samples: args.samples,
            settle: Duration::from_millis(args.settle_ms),
        })
    }

    /// Steps after the first reading (at the start).
    pub fn steps(&self) -> u32 {
        // Bounded by MAX_TRAVEL / 0.0005 = 500.
        ((self.travel / self.step) + 1e-9).floor() as u32
    }

    /// The velocity of a step: "away" from a wall in front is backwards.
    fn velocity(&self) -> f64 {
        let away_is_forward = self.facing == Facing::Back;
        let forward = (self.direction == Direction::Away) == away_is_forward;
        if forward {
            self.speed
        } else {
            -self.speed
        }
    }

    /// The longest one step may take before the robot counts as not moving.
    fn step_timeout(&self) -> Duration {
        Duration::from_secs_f64(4.0 * self.step / self.speed + 2.0)
    }
}

/// What the robot read at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Rim-to-wall distance, metres (from odometry).
    pub gap: f64,
    /// Mean reading of every sensor (read-out order, bumps apart).
    pub mean: Vec<f64>,
    /// Variance of those readings over the step's samples.
    pub variance: Vec<f64>,
    /// Samples behind each mean.
    pub samples: u32,
}

/// One sensor's calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFit {
    /// Index in read-out order.
    pub sensor: usize,
    /// How it was found.
    pub method: FitMethod,
    /// The gain.
    pub gain: f64,
    /// The offset, counts.
    pub offset: f64,
    /// Steps used.
    pub points: usize,
    /// Root-mean-square residual over those steps, counts (fitted sensors).
    pub rms: f64,
}

/// How a sensor's calibration was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitMethod {
    /// Faces the wall: least squares against the response table.
    Fitted,
    /// Gain 1, offset from its floor reading.
    Floor,
    /// Saw the wall at every step: the base file's figures are kept.
    Kept,
    /// Not an IR sensor: unchanged.
    NotIr,
}

impl FitMethod {
    fn text(self) -> &'static str {
        match self {
            FitMethod::Fitted => "fitted against the wall",
            FitMethod::Floor => "gain 1, offset from its floor reading",
            FitMethod::Kept => "saw the wall at every step: base file's figures kept",
            FitMethod::NotIr => "not an IR sensor: unchanged",
        }
    }
}

/// The readings' sensors (bumps apart) with their index in the readings.
fn ranging(model: &RobotModel) -> Vec<(usize, &cogmap_config::SensorSpec)> {
    model
        .sensors
        .iter()
        .filter(|s| s.kind != SensorKind::Bump)
        .enumerate()
        .collect()
}

/// The sensor's axis relative to the wall's normal, radians: 0 is square
/// to the wall in front (or behind, facing back).
fn axis_to_wall(heading_deg: f64, facing: Facing) -> f64 {
    let towards = match facing {
        Facing::Front => 0.0,
        Facing::Back => 180.0,
    };
    cogmap_config::geom::normalize_angle((heading_deg - towards).to_radians())
}

/// The IR sensors that face the wall (fitted), in read-out order.
pub fn facing_sensors(model: &RobotModel, facing: Facing) -> Vec<usize> {
    ranging(model)
        .into_iter()
        .filter(|(_, s)| {
            s.kind == SensorKind::Ir
                && axis_to_wall(s.heading_deg, facing).abs() <= FACING_DEG.to_radians()
        })
        .map(|(i, _)| i)
        .collect()
}

/// Distance from the sensor to the wall along its axis for a rim-to-wall
/// `gap` (the wall square to the robot's heading).
pub fn axis_distance(
    model: &RobotModel,
    spec: &cogmap_config::SensorSpec,
    facing: Facing,
    gap: f64,
) -> f64 {
    let along = match facing {
        Facing::Front => spec.x,
        Facing::Back => -spec.x,
    };
    (model.body_radius + gap - along) / axis_to_wall(spec.heading_deg, facing).cos()
}

/// Whether any ray of the sensor's beam can reach the wall within the IR range.
fn beam_reaches(
    model: &RobotModel,
    spec: &cogmap_config::SensorSpec,
    facing: Facing,
    gap: f64,
) -> bool {
    let half = 0.5 * spec.aperture_deg.to_radians().abs();
    let nearest = (axis_to_wall(spec.heading_deg, facing).abs() - half).max(0.0);
    if nearest >= std::f64::consts::FRAC_PI_2 {
        return false;
    }
    let along = match facing {
        Facing::Front => spec.x,
        Facing::Back => -spec.x,
    };
    (model.body_radius + gap - along) / nearest.cos() <= model.ir.range_max
}

/// Fits every sensor's calibration from the steps (the module doc's rules).
pub fn fit(
    model: &RobotModel,
    facing: Facing,
    steps: &[Step],
) -> Result<Vec<SensorFit>, CalibrationError> {
    let fitted = facing_sensors(model, facing);
    if fitted.is_empty() {
        return Err(CalibrationError::Robot {
            robot: model.name.clone(),
            message: format!(
                "no IR sensor faces the wall (axis within {FACING_DEG}° of {}): nothing to fit",
                match facing {
                    Facing::Front => "straight ahead",
                    Facing::Back => "straight behind",
                }
            ),
        });
    }
    let ir = &model.ir;
    let saturated_at = ir.max_value * (1.0 - SATURATION_MARGIN);
    let first_distance = ir.response.first().map_or(0.0, |p| p[0]);
    let mut fits = Vec::new();
    for (i, spec) in ranging(model) {
        if spec.kind != SensorKind::Ir {
            fits.push(SensorFit {
                sensor: i,
                method: FitMethod::NotIr,
                gain: spec.gain,
                offset: spec.offset,
                points: 0,
                rms: 0.0,
            });
            continue;
        }
        if fitted.contains(&i) {
            // (response, reading, weight)
            let points: Vec<(f64, f64, f64)> = steps
                .iter()
                .filter_map(|s| {
                    let d = axis_distance(model, spec, facing, s.gap);
                    let y = *s.mean.get(i)?;
                    let var = s.variance.get(i).copied().unwrap_or(0.0);
                    (d > first_distance && y < saturated_at && y.is_finite()).then(|| {
                        let var_mean = (var / f64::from(s.samples.max(1))).max(MIN_VARIANCE);
                        (ir.response_at(d), y, 1.0 / var_mean)
                    })
                })
                .collect();
            fits.push(least_squares(i, &points, ir.max_value - ir.noise_floor)?);
        } else {
            let floor: Vec<f64> = steps
                .iter()
                .filter(|s| !beam_reaches(model, spec, facing, s.gap))
                .filter_map(|s| s.mean.get(i).copied())
                .collect();
            fits.push(if floor.is_empty() {
                SensorFit {
                    sensor: i,
                    method: FitMethod::Kept,
                    gain: spec.gain,
                    offset: spec.offset,
                    points: 0,
                    rms: 0.0,
                }
            } else {
                let mean = floor.iter().sum::<f64>() / floor.len() as f64;
                SensorFit {
                    sensor: i,
                    method: FitMethod::Floor,
                    gain: 1.0,
                    offset: mean - ir.noise_floor,
                    points: floor.len(),
                    rms: 0.0,
                }
            });
        }
    }
    Ok(fits)
}

/// Weighted least squares of `reading = gain × response + offset`.
fn least_squares(
    sensor: usize,
    points: &[(f64, f64, f64)],
    table_span: f64,
) -> Result<SensorFit, CalibrationError> {
    let fail = |message: String| CalibrationError::Fit { sensor, message };
    if points.len() < MIN_POINTS {
        return Err(fail(format!(
            "only {} unsaturated steps in range (at least {MIN_POINTS} needed): start closer to \
             the wall, travel further or take smaller steps",
            points.len()
        )));
    }
    let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, w) in points {
        s += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.0), hi.max(p.0))
        });
    let delta = s * sxx - sx * sx;
    if hi - lo < 0.1 * table_span || delta <= 0.0 {
        return Err(fail(format!(
            "the steps span only {lo:.0}–{hi:.0} counts of the response table: start closer to \
             the wall or travel further"
        )));
    }
    let gain = (s * sxy - sx * sy) / delta;
    let offset = (sxx * sy - sx * sxy) / delta;
    if !(gain.is_finite() && gain > 0.0) {
        return Err(fail(format!(
            "fits a gain of {gain:.3}: does it face the wall, and is the wall flat and square to \
             the robot?"
        )));
    }
    let rms = (points
        .iter()
        .map(|&(x, y, _)| (y - gain * x - offset).powi(2))
        .sum::<f64>()
        / points.len() as f64)
        .sqrt();
    Ok(SensorFit {
        sensor,
        method: FitMethod::Fitted,
        gain,
        offset,
        points: points.len(),
        rms,
    })
}

fn float(v: f64) -> String {
    format!("{v:?}")
}

/// The robot file's text: `base` with the fitted calibration and `name`.
pub fn robot_file_text(base: &RobotFile, name: &str, fits: &[SensorFit], header: &str) -> String {
    let m = &base.model;
    let p = &base.physics;
    let mut t = String::new();
    for line in header.lines() {
        t.push_str(&format!("# {line}\n"));
    }
    t.push_str(&format!(
        "name = \"{name}\"\nbody_radius = {}\n",
        float(m.body_radius)
    ));
    let d = &m.drive;
    let kind = match d.kind {
        DriveKind::Differential => "differential",
        DriveKind::Synchro => "synchro",
    };
    t.push_str(&format!(
        "\n[drive]\nkind = \"{kind}\"\nwheel_base = {}\nwheel_diameter = {}\n\
         encoder_resolution = {}\nspeed_unit = {}\nmax_speed = {}\nmax_turn_rate = {}\n",
        float(d.wheel_base),
        float(d.wheel_diameter),
        float(d.encoder_resolution),
        float(d.speed_unit),
        float(d.max_speed),
        float(d.max_turn_rate)
    ));
    let response: Vec<String> =
        m.ir.response
            .iter()
            .map(|[d, v]| format!("[{}, {}]", float(*d), float(*v)))
            .collect();
    t.push_str(&format!(
        "\n[ir]\nresponse = [{}]\nmax_value = {}\nnoise_floor = {}\nnoise_rel = {}\n\
         noise_abs = {}\nrange_max = {}\nrays = {}\n",
        response.join(", "),
        float(m.ir.max_value),
        float(m.ir.noise_floor),
        float(p.ir.noise_rel),
        float(p.ir.noise_abs),
        float(m.ir.range_max),
        p.ir.rays
    ));
    t.push_str(&format!(
        "\n[sonar]\nrange_min = {}\nrange_max = {}\nnoise_rel = {}\nresolution = {}\n\
         critical_angle_deg = {}\nphantom_probability = {}\nrays = {}\n",
        float(m.sonar.range_min),
        float(m.sonar.range_max),
        float(p.sonar.noise_rel),
        float(m.sonar.resolution),
        float(p.sonar.critical_angle_deg),
        float(p.sonar.phantom_probability),
        p.sonar.rays
    ));
    t.push_str(&format!(
        "\n[local_grid]\ncells = {}\ncell_size = {}\n",
        m.local_grid.cells,
        float(m.local_grid.cell_size)
    ));
    let mut reading = 0usize;
    for spec in &m.sensors {
        let (gain, offset, note) = if spec.kind == SensorKind::Bump {
            (spec.gain, spec.offset, None)
        } else {
            let i = reading;
            reading += 1;
            match fits.iter().find(|f| f.sensor == i) {
                Some(f) => (f.gain, f.offset, Some((i, f))),
                None => (spec.gain, spec.offset, None),
            }
        };
        let kind = match spec.kind {
            SensorKind::Ir => "ir",
            SensorKind::Sonar => "sonar",
            SensorKind::Bump => "bump",
        };
        t.push_str("\n[[sensor]]\n");
        if let Some((i, f)) = note {
            let detail = match f.method {
                FitMethod::Fitted => {
                    format!(", {} steps, rms {:.1} counts", f.points, f.rms)
                }
                FitMethod::Floor => format!(", {} steps", f.points),
                _ => String::new(),
            };
            t.push_str(&format!("# reading {i}: {}{detail}\n", f.method.text()));
        }
        t.push_str(&format!(
            "kind = \"{kind}\"\nx = {}\ny = {}\nheading_deg = {}\naperture_deg = {}\n\
             gain = {:.4}\noffset = {:.2}\n",
            float(spec.x),
            float(spec.y),
            float(spec.heading_deg),
            float(spec.aperture_deg),
            gain,
            offset
        ));
    }
    t
}

fn displacement(origin: Pose, now: Pose, forward: f64) -> f64 {
    let along = (now.x - origin.x) * origin.theta.cos() + (now.y - origin.y) * origin.theta.sin();
    along * forward.signum()
}

/// Reads `plan.samples` frames at one place.
async fn sample(
    driver: &DriverHandle,
    plan: &Plan,
    origin: Pose,
) -> Result<Step, CalibrationError> {
    let forward = plan.velocity();
    let mut sums: Vec<f64> = Vec::new();
    let mut squares: Vec<f64> = Vec::new();
    let mut moved = 0.0;
    for _ in 0..plan.samples {
        let frame = driver.read_frame().await?;
        if sums.is_empty() {
            sums = vec![0.0; frame.readings.len()];
            squares = vec![0.0; frame.readings.len()];
        }
        for (i, r) in frame.readings.iter().enumerate().take(sums.len()) {
            sums[i] += r;
            squares[i] += r * r;
        }
        moved += displacement(origin, frame.odometry, forward);
        tokio::time::sleep(POLL).await;
    }
    let n = f64::from(plan.samples);
    let mean: Vec<f64> = sums.iter().map(|s| s / n).collect();
    let variance = squares
        .iter()
        .zip(&mean)
        .map(|(q, m)| (q / n - m * m).max(0.0))
        .collect();
    let moved = moved / n;
    let gap = match plan.direction {
        Direction::Away => plan.start_gap + moved,
        Direction::Towards => plan.start_gap - moved,
    };
    Ok(Step {
        gap,
        mean,
        variance,
        samples: plan.samples,
    })
}

/// Drives the robot through the plan and records every step. The caller
/// stops the robot afterwards whatever this returns.
pub async fn measure(
    driver: DriverHandle,
    model: RobotModel,
    plan: Plan,
) -> Result<Vec<Step>, CalibrationError> {
    let facing = facing_sensors(&model, plan.facing);
    let saturated_at = model.ir.max_value * (1.0 - SATURATION_MARGIN);
    let first = driver.read_frame().await?;
    let origin = first.odometry;
    let forward = plan.velocity();
    let mut steps = vec![sample(&driver, &plan, origin).await?];
    tracing::info!(
        gap_mm = 1000.0 * steps[0].gap,
        "calibration: first step read"
    );
    'steps: for k in 1..=plan.steps() {
        let target = f64::from(k) * plan.step;
        let deadline = Instant::now() + plan.step_timeout();
        driver
            .command(VelocityCmd {
                v: forward,
                omega: 0.0,
            })
            .await?;
        loop {
            let frame = driver.read_frame().await?;
            let moved = displacement(origin, frame.odometry, forward);
            let turned = cogmap_config::geom::normalize_angle(frame.odometry.theta - origin.theta);
            let motion = |message: String| CalibrationError::Motion { step: k, message };
            if moved > plan.travel + plan.step {
                return Err(motion(format!(
                    "travelled {:.1} mm, beyond --travel {:.1} mm",
                    1000.0 * moved,
                    1000.0 * plan.travel
                )));
            }
            if turned.abs() > MAX_TURN_DEG.to_radians() {
                return Err(motion(format!(
                    "the robot turned {:.1}° (at most {MAX_TURN_DEG}°): a wheel slipping, or not \
                     square to the wall?",
                    turned.to_degrees()
                )));
            }
            if plan.direction == Direction::Towards
                && facing
                    .iter()
                    .any(|&i| frame.readings.get(i).is_some_and(|r| *r >= saturated_at))
            {
                tracing::info!(step = k, "calibration: a facing sensor saturated; done");
                break 'steps;
            }
            if moved >= target - 1e-4 {
                break;
            }
            tokio::time::sleep(POLL).await;
            if Instant::now() > deadline {
                return Err(motion(format!(
                    "the robot moved {:.1} mm of {:.1} mm in {:.1} s: is it blocked, or its \
                     wheels off the ground?",
                    1000.0 * moved,
                    1000.0 * target,
                    plan.step_timeout().as_secs_f64()
                )));
            }
        }
        driver.command(VelocityCmd::STOP).await?;
        tokio::time::sleep(plan.settle).await;
        let step = sample(&driver, &plan, origin).await?;
        tracing::debug!(step = k, gap_mm = 1000.0 * step.gap, readings = ?step.mean, "calibration step");
        steps.push(step);
    }
    driver.command(VelocityCmd::STOP).await?;
    Ok(steps)
}

/// Whether a robot name is one a network file and a file name can carry.
fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// Runs `cogmap calibrate`.
pub fn execute(args: &CalibrateArgs) -> Result<(), CommandError> {
    let config = super::run::load_config(Some(&args.config))?;
    crate::logging::init(&config.log)?;
    let robot = config.robot_file()?;
    let model = robot.model.clone();
    let plan = Plan::new(args, &model)?;
    if facing_sensors(&model, plan.facing).is_empty() {
        // The fit's own error says why, before the robot moves.
        fit(&model, plan.facing, &[])?;
    }
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| format!("{}-calibrated", model.name));
    if !valid_name(&name) {
        return Err(CalibrationError::Argument {
            flag: "--name",
            message: format!(
                "{name:?}: use 1–64 letters, digits, '.', '_' or '-' (networks record the name)"
            ),
        }
        .into());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{name}.toml")));
    crate::output::check_writable(&out, "--out")?;
    let runtime = super::run::build_runtime(config.sim.real_time)?;
    let steps = runtime.block_on(drive(&config, &model, plan.clone()))?;
    let fits = fit(&model, plan.facing, &steps)?;
    let header = format!(
        "Written by `cogmap calibrate` from robot {} ({} steps, {:.1}–{:.1} mm from the wall, \
         {} facing).\nFitted: reading = gain × response(d) + offset, per sensor, against the \
         [ir] response table,\nfor the sensors facing the wall ({}); the others: gain 1, \
         offset = floor reading − noise_floor.",
        model.name,
        steps.len(),
        1000.0 * steps.iter().map(|s| s.gap).fold(f64::INFINITY, f64::min),
        1000.0
            * steps
                .iter()
                .map(|s| s.gap)
                .fold(f64::NEG_INFINITY, f64::max),
        match plan.facing {
            Facing::Front => "front",
            Facing::Back => "back",
        },
        facing_sensors(&model, plan.facing)
            .iter()
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let text = robot_file_text(&robot, &name, &fits, &header);
    // The file must read back through the loader as it will be used.
    let origin = out.display().to_string();
    RobotFile::from_toml_str(&text, &origin).map_err(|e| {
        CommandError::Runtime(format!(
            "calibration: the robot file made does not read back (a bug): {e}"
        ))
    })?;
    crate::output::write_file(&out, &text)?;
    let mut report = format!(
        "calibrated {} as {name} over {} steps -> {}\n",
        model.name,
        steps.len(),
        out.display()
    );
    for f in &fits {
        report.push_str(&format!(
            "  sensor {}: gain {:.3} offset {:+.1}  ({}{})\n",
            f.sensor,
            f.gain,
            f.offset,
            f.method.text(),
            if f.method == FitMethod::Fitted {
                format!(", {} steps, rms {:.1}", f.points, f.rms)
            } else {
                String::new()
            }
        ));
    }
    crate::output::stdout(&report)
}

/// Opens the driver, runs [`measure`] in a task of its own against the
/// termination signals, and stops the robot on every way out.
async fn drive(
    config: &cogmap_config::Config,
    model: &RobotModel,
    plan: Plan,
) -> Result<Vec<Step>, CommandError> {
    if !config.sim.real_time {
        crate::logging::start_sim_clock();
    }
    let termination = super::run::Termination::install()?;
    let driver = crate::daemon::open_driver(config, model).await?;
    let (handle, actor) = crate::driver_actor::spawn(driver, Journal::new());
    tracing::info!(
        robot = %model.name,
        steps = plan.steps(),
        step_mm = 1000.0 * plan.step,
        speed_mm_s = 1000.0 * plan.speed,
        "calibration starting"
    );
    let mut task = tokio::spawn(measure(handle.clone(), model.clone(), plan));
    let outcome = tokio::select! {
        joined = &mut task => match joined {
            Ok(result) => Ok(result),
            Err(e) => Err(format!("the calibration task failed: {e}")),
        },
        (signal, number) = termination.wait() => {
            task.abort();
            let _ = task.await;
            Err(format!("{signal}/{number}"))
        }
    };
    // Stop first, whatever happened.
    let stopped = handle.stop(StopReason::Shutdown).await.is_ok();
    drop(handle);
    let _ = actor.task.await;
    let stop_text = if stopped {
        "the robot's stop was confirmed"
    } else {
        "the robot's stop was NOT confirmed (check the robot)"
    };
    match outcome {
        Ok(Ok(steps)) if stopped => Ok(steps),
        Ok(Ok(_)) => Err(CommandError::Runtime(format!(
            "calibration: measured, but {stop_text}; no robot file written"
        ))),
        Ok(Err(e)) => Err(CommandError::Runtime(format!(
            "calibration: {e}; {stop_text}; no robot file written"
        ))),
        Err(why) => match why.split_once('/') {
            Some((signal, number)) => {
                let signal: &'static str = match signal {
                    "SIGINT" => "SIGINT",
                    "SIGTERM" => "SIGTERM",
                    "SIGHUP" => "SIGHUP",
                    "SIGQUIT" => "SIGQUIT",
                    _ => "SIGUSR1",
                };
                Err(CommandError::Interrupted {
                    signal,
                    number: number.parse().unwrap_or(2),
                    message: format!("calibration cancelled; {stop_text}; no robot file written"),
                })
            }
            None => Err(CommandError::Runtime(format!(
                "calibration: {why}; {stop_text}; no robot file written"
            ))),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn khepera() -> RobotModel {
        RobotFile::resolve("khepera").expect("preset").model
    }

    fn steps(model: &RobotModel, truth: &[(f64, f64)]) -> Vec<Step> {
        (0..45)
            .map(|k| {
                let gap = 0.002 * f64::from(k);
                let mean = ranging(model)
                    .iter()
                    .map(|(i, spec)| {
                        let (g, o) = truth[*i];
                        let d = axis_distance(model, spec, Facing::Front, gap);
                        let r = if facing_sensors(model, Facing::Front).contains(i) {
                            model.ir.response_at(d)
                        } else {
                            model.ir.noise_floor
                        };
                        (g * r + o).min(model.ir.max_value)
                    })
                    .collect::<Vec<_>>();
                Step {
                    gap,
                    variance: vec![4.0; mean.len()],
                    mean,
                    samples: 5,
                }
            })
            .collect()
    }

    #[test]
    fn the_khepera_fits_sensors_2_and_3_facing_front_and_6_7_facing_back() {
        let m = khepera();
        assert_eq!(facing_sensors(&m, Facing::Front), vec![2, 3]);
        assert_eq!(facing_sensors(&m, Facing::Back), vec![6, 7]);
    }

    #[test]
    fn exact_readings_give_back_the_gain_and_offset() {
        let m = khepera();
        let truth = [
            (0.5, 18.0),
            (1.5, -12.0),
            (0.8, 40.0),
            (1.3, -30.0),
            (1.3, 10.0),
            (0.6, 32.0),
            (1.2, -28.0),
            (0.7, 15.0),
        ];
        let fits = fit(&m, Facing::Front, &steps(&m, &truth)).expect("fit");
        for i in [2, 3] {
            assert_eq!(fits[i].method, FitMethod::Fitted);
            assert!((fits[i].gain - truth[i].0).abs() < 1e-6, "{:?}", fits[i]);
            assert!((fits[i].offset - truth[i].1).abs() < 1e-4, "{:?}", fits[i]);
        }
        // Side sensor 0 never sees the wall: its floor is g·80 + o.
        assert_eq!(fits[0].method, FitMethod::Floor);
        assert!((fits[0].offset - (0.5 * 80.0 + 18.0 - 80.0)).abs() < 1e-9);
        assert_eq!(fits[0].gain, 1.0);
    }

    #[test]
    fn too_few_steps_are_an_error_naming_the_sensor() {
        let m = khepera();
        let few = steps(&m, &[(1.0, 0.0); 8])[..3].to_vec();
        let e = fit(&m, Facing::Front, &few).expect_err("too few");
        assert!(e.to_string().starts_with("sensor 2:"), "{e}");
    }

    #[test]
    fn the_written_file_reads_back_with_the_new_calibration() {
        let base = RobotFile::resolve("khepera").expect("preset");
        let m = base.model.clone();
        let truth = [(1.1, 5.0); 8];
        let fits = fit(&m, Facing::Front, &steps(&m, &truth)).expect("fit");
        let text = robot_file_text(&base, "khepera-lab-7", &fits, "test\nheader");
        let back = RobotFile::from_toml_str(&text, "calibrated.toml").expect("reads back");
        assert_eq!(back.model.name, "khepera-lab-7");
        assert_eq!(back.physics, base.physics);
        assert_eq!(back.model.ir, base.model.ir);
        assert!((back.model.sensors[3].gain - 1.1).abs() < 1e-4);
        assert!((back.model.sensors[3].offset - 5.0).abs() < 0.01);
    }

    #[test]
    fn plans_outside_the_bounds_are_refused_by_flag() {
        let m = khepera();
        let args = CalibrateArgs {
            config: PathBuf::from("c.toml"),
            out: None,
            name: None,
            facing: Facing::Front,
            direction: Direction::Away,
            start_gap: 0.0,
            travel: 0.09,
            step: 0.002,
            speed: 0.02,
            samples: 10,
            settle_ms: 100,
        };
        assert_eq!(Plan::new(&args, &m).expect("default plan").steps(), 45);
        let e = Plan::new(
            &CalibrateArgs {
                travel: 1.0,
                ..args.clone()
            },
            &m,
        )
        .expect_err("far");
        assert!(e.to_string().starts_with("--travel:"), "{e}");
        let e = Plan::new(
            &CalibrateArgs {
                speed: 0.5,
                ..args.clone()
            },
            &m,
        )
        .expect_err("fast");
        assert!(e.to_string().starts_with("--speed:"), "{e}");
        let e = Plan::new(
            &CalibrateArgs {
                direction: Direction::Towards,
                start_gap: 0.05,
                ..args.clone()
            },
            &m,
        )
        .expect_err("into the wall");
        assert!(e.to_string().contains("short of the wall"), "{e}");
    }
}
