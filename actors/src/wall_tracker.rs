//! Geometric wall tracking (paper §III-B, "follows the boundary"): turns
//! one frame's raw proximity readings into ranges through the robot's own
//! response (the IR table inverted, through each sensor's calibration;
//! sonar ranges as they are), places them in the body frame, and fits the
//! wall on one side: its distance from the robot's centre and its direction
//! relative to the heading. The motion actor regulates both while it follows
//! a wall ([`WallTracker::steer`]: a pursuit law whose gain is the speed over
//! a look-ahead).
//!
//! Pure and synchronous: no tokio, no I/O. Everything it knows comes from the
//! robot description (sensor poses, response table, calibration) — never
//! from the world.

use cogmap_config::robot::IrModel;
use cogmap_config::{RobotModel, SensorKind};

use crate::msg::{SensorFrame, WallSide};

/// A sensor whose facing is within this of square to a side (±50°) sees
/// the wall beside the robot; beyond it, what it sees is ahead or behind.
const SIDE_CONE: f64 = 50.0 * std::f64::consts::PI / 180.0;

/// Of the IR response, only readings from within this fraction of the
/// range are trusted as ranges: near the floor, noise is most of the reading.
const IR_TRUSTED_RANGE: f64 = 0.8;

/// The Lambertian correction of an IR reading is capped at this cosine of
/// the incidence (60°): more oblique, the reading is mostly noise.
const MIN_INCIDENCE_COS: f64 = 0.5;

/// Refits of a wall for the normal of the previous fit, at most.
const NORMAL_REFITS: usize = 4;

/// Of the sonar range, only echoes within this fraction are trusted.
const SONAR_TRUSTED_RANGE: f64 = 0.9;

/// The look-ahead of the pursuit law, in body radii: the robot aims to be
/// on its stand-off line this far ahead, so its turn-rate gain is
/// speed / look-ahead (a short look-ahead oscillates, a long one cuts corners).
pub const LOOK_AHEAD_BODY_RADII: f64 = 4.0;

/// One proximity sensor as the tracker sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RangeSensor {
    /// Index in the frame's readings.
    index: usize,
    /// Position on the body (x forward, y left), metres.
    x: f64,
    y: f64,
    /// Facing, radians (0 = forward, positive = left).
    facing: f64,
    /// IR: the reading is `gain × response + offset`. Sonar: unused.
    ir: bool,
    /// Half the sonar's cone, radians (0 for IR): a sonar reads the nearest
    /// echo in its cone, so its range lies along the cone's edge nearest to
    /// the wall's normal, not along its axis.
    half_cone: f64,
    gain: f64,
    offset: f64,
}

/// The wall on one side, as one frame shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallEstimate {
    /// Perpendicular distance from the robot's centre to the wall, metres.
    pub distance: f64,
    /// The wall's direction relative to the heading, radians in (−π/2, π/2]:
    /// positive when the wall turns to the left of straight ahead.
    pub angle: f64,
    /// How many sensors' ranges it was fitted to (1: the angle is unknown
    /// and reported as 0).
    pub points: usize,
}

/// One trusted range reading, in the body frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// The sensor's position on the body, metres.
    pub x: f64,
    /// The sensor's position on the body, metres.
    pub y: f64,
    /// The sensor's facing, radians (0 = forward, positive = left).
    pub facing: f64,
    /// Half the sensor's cone, radians (0 for IR): a sonar's echo comes
    /// from the direction in its cone nearest to the surface's normal.
    pub half_cone: f64,
    /// The range the reading means, metres from the sensor.
    pub range: f64,
}

/// The tracker for one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct WallTracker {
    sensors: Vec<RangeSensor>,
    ir: IrModel,
    /// The IR reading (nominal counts) below which a range is not trusted.
    ir_trusted_counts: f64,
    /// The farthest sonar range trusted, metres.
    sonar_trusted_range: f64,
    /// The body radius, metres (the look-ahead's unit).
    body_radius: f64,
}

impl WallTracker {
    /// A tracker for `model`'s proximity sensors (bump switches apart).
    pub fn new(model: &RobotModel) -> WallTracker {
        let sensors = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .enumerate()
            .map(|(index, s)| {
                let ir = s.kind == SensorKind::Ir;
                let (gain, offset) = if ir && s.gain > 0.0 {
                    (s.gain, s.offset)
                } else {
                    (1.0, 0.0)
                };
                RangeSensor {
                    index,
                    x: s.x,
                    y: s.y,
                    facing: s.heading_deg.to_radians(),
                    ir,
                    half_cone: if ir {
                        0.0
                    } else {
                        0.5 * s.aperture_deg.max(0.0).to_radians()
                    },
                    gain,
                    offset,
                }
            })
            .collect();
        WallTracker {
            sensors,
            ir_trusted_counts: model.ir.response_at(IR_TRUSTED_RANGE * model.ir.range_max),
            ir: model.ir.clone(),
            sonar_trusted_range: SONAR_TRUSTED_RANGE * model.sonar.range_max,
            body_radius: model.body_radius,
        }
    }

    /// The range (metres, from the sensor along its facing) that `reading`
    /// of sensor `k` means, if it is one the tracker trusts, for a surface
    /// met square to the sensor's axis.
    fn range(&self, sensor: &RangeSensor, reading: f64) -> Option<f64> {
        self.range_at_incidence(sensor, reading, 1.0)
    }

    /// [`WallTracker::range`] for a surface whose normal makes an angle of
    /// cosine `incidence_cos` with an IR sensor's axis. The response table
    /// is measured square to a surface; a matte surface at an angle sends
    /// back `cos(incidence)` of the light above the ambient floor
    /// (Lambert), so the reading is lifted by that factor before the table
    /// is inverted. Taken square, the 45° sensor's reading of a wall
    /// beside the robot came out 30 % weak — the range long, the fitted
    /// wall turned away ahead by degrees, and every heading measured on
    /// walls biased by as much. Sonars: unchanged.
    fn range_at_incidence(
        &self,
        sensor: &RangeSensor,
        reading: f64,
        incidence_cos: f64,
    ) -> Option<f64> {
        if !reading.is_finite() {
            return None;
        }
        if sensor.ir {
            let counts = (reading - sensor.offset) / sensor.gain;
            if counts < self.ir_trusted_counts {
                return None;
            }
            let floor = self.ir.noise_floor;
            let square =
                floor + (counts - floor).max(0.0) / incidence_cos.clamp(MIN_INCIDENCE_COS, 1.0);
            self.ir.distance_at(square)
        } else if reading > 0.0 && reading <= self.sonar_trusted_range {
            Some(reading)
        } else {
            None
        }
    }

    /// Every proximity reading of `frame` the tracker trusts, as a range
    /// (the same inversion of the response as the wall fit uses).
    pub fn beams(&self, frame: &SensorFrame) -> Vec<Beam> {
        self.sensors
            .iter()
            .filter_map(|s| {
                Some(Beam {
                    x: s.x,
                    y: s.y,
                    facing: s.facing,
                    half_cone: s.half_cone,
                    range: self.range(s, *frame.readings.get(s.index)?)?,
                })
            })
            .collect()
    }

    /// The body-frame points where the sensors facing `side` see something,
    /// for a wall whose normal (from the robot towards it) points at
    /// `normal`: a sonar's echo lies along the direction in its cone
    /// nearest to the normal.
    pub fn side_points(&self, frame: &SensorFrame, side: WallSide, normal: f64) -> Vec<(f64, f64)> {
        let square = match side {
            WallSide::Left => std::f64::consts::FRAC_PI_2,
            WallSide::Right => -std::f64::consts::FRAC_PI_2,
        };
        self.sensors
            .iter()
            .filter(|s| angle_between(s.facing, square) <= SIDE_CONE)
            .filter_map(|s| {
                let off = cogmap_config::geom::normalize_angle(normal - s.facing);
                let r = self.range_at_incidence(s, *frame.readings.get(s.index)?, off.cos())?;
                let towards = s.facing + off.clamp(-s.half_cone, s.half_cone);
                Some((s.x + r * towards.cos(), s.y + r * towards.sin()))
            })
            .collect()
    }

    /// The wall on `side`: a line fitted (total least squares) to the
    /// points of [`WallTracker::side_points`], first for a wall square to
    /// the side, then once more for the normal of that fit (sonar echoes
    /// move with it); one point gives its distance with the wall taken
    /// parallel. `None` if no sensor on that side sees anything it trusts.
    pub fn estimate(&self, frame: &SensorFrame, side: WallSide) -> Option<WallEstimate> {
        let square = match side {
            WallSide::Left => std::f64::consts::FRAC_PI_2,
            WallSide::Right => -std::f64::consts::FRAC_PI_2,
        };
        let mut wall = fit_wall(&self.side_points(frame, side, square))?;
        // The points depend on the wall's normal (a sonar's echo direction,
        // an IR reading's incidence): refit for the normal of the last fit
        // until it settles.
        for _ in 0..NORMAL_REFITS {
            if wall.points < 2 {
                break;
            }
            let Some(next) = fit_wall(&self.side_points(frame, side, square + wall.angle)) else {
                break;
            };
            let settled = (next.angle - wall.angle).abs() < 1e-3;
            wall = next;
            if settled {
                break;
            }
        }
        Some(wall)
    }

    /// The robot's body radius, metres (the look-ahead's unit).
    pub fn body_radius(&self) -> f64 {
        self.body_radius
    }

    /// The turn rate (rad/s, positive = left) that brings the robot onto
    /// the line `stand_off` metres from the wall on `side`, at forward speed
    /// `speed`: pure pursuit of the point of that line one look-ahead `L`
    /// ahead, ω = 2 v sin β / L, β the bearing of that point. The distance
    /// error is the proportional term and the wall's angle (the error's
    /// rate over speed) the derivative one; the gain v / L makes the law
    /// the same at any speed and robot size. With one point (no angle)
    /// only the distance is regulated.
    pub fn steer(&self, wall: &WallEstimate, side: WallSide, stand_off: f64, speed: f64) -> f64 {
        let toward = match side {
            WallSide::Left => 1.0,
            WallSide::Right => -1.0,
        };
        let look_ahead = LOOK_AHEAD_BODY_RADII * self.body_radius;
        // Too far (positive error): head towards the wall side.
        let error = wall.distance - stand_off;
        let wanted = toward * (error / look_ahead).atan();
        // The heading relative to the wall's direction is −angle.
        let heading = -wall.angle;
        2.0 * speed.max(0.0) * (wanted - heading).sin() / look_ahead
    }
}

/// The smallest angle between two directions.
fn angle_between(a: f64, b: f64) -> f64 {
    cogmap_config::geom::normalize_angle(a - b).abs()
}

/// The line through body-frame `points` (total least squares), as a wall
/// estimate; one point: the wall through it, parallel to the heading.
fn fit_wall(points: &[(f64, f64)]) -> Option<WallEstimate> {
    match points {
        [] => None,
        [(_, y)] => Some(WallEstimate {
            distance: y.abs(),
            angle: 0.0,
            points: 1,
        }),
        _ => {
            let Tls { mx, my, angle } = principal_line(points);
            // Distance from the origin (the robot's centre) to the line.
            let distance = (mx * angle.sin() - my * angle.cos()).abs();
            Some(WallEstimate {
                distance,
                angle,
                points: points.len(),
            })
        }
    }
}

/// A straight wall fitted to points gathered over many frames (map frame):
/// see [`fit_wall_run`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// The line's direction, radians in (−π/2, π/2].
    pub angle: f64,
    /// The standard error of `angle`, radians: the residuals' scatter over
    /// the spread of the points along the line.
    pub angle_se: f64,
    /// How far the kept points extend along the line, metres.
    pub baseline: f64,
    /// How many points were kept.
    pub points: usize,
}

/// Candidate lines [`fit_wall_run`] scores, at most.
const CONSENSUS_CANDIDATES: usize = 32;

/// One frame's points on the wall beside the robot (map frame), and how
/// far the robot had travelled along the edge when it saw them.
#[derive(Debug, Clone, PartialEq)]
pub struct WallFrame {
    /// The edge's travel, metres.
    pub travel: f64,
    /// The points, map frame.
    pub points: Vec<(f64, f64)>,
}

/// The straight wall beside the robot now, as `frames` (oldest first) saw
/// it: of the lines through a point of the newest frame and one of an
/// older frame, the one with the most points within `tolerance` over the
/// frames it runs through without a break, refitted (total least squares)
/// to those points, twice. A frame is on the line when half its points
/// are; the run back from the newest frame ends where the frames have
/// been off it for more than `max_gap` of travel. Returns the fit and the
/// index of the run's oldest frame: frames before it saw another surface.
///
/// A wall seen over metres of travel is one line; what lies off it — a
/// door's recess, the face a step back, the next wall ahead — is another
/// surface. One such surface among a frame's points tilted the frame's
/// fit by degrees, and a least-squares fit through two faces tilts by
/// their step over the baseline. `tolerance` is what the sensors cannot
/// resolve. `None` without three points on the best line.
pub fn fit_wall_run(
    frames: &[WallFrame],
    tolerance: f64,
    max_gap: f64,
) -> Option<(LineFit, usize)> {
    let (newest, older) = frames.split_last()?;
    // The run back from the newest frame: its frames' indices, oldest
    // first, and how many points on the line they hold.
    let run_of = |line: &Tls| -> (usize, usize) {
        let mut count = 0;
        let mut first = frames.len() - 1;
        let mut last_on = newest.travel;
        for (k, frame) in frames.iter().enumerate().rev() {
            let on = frame
                .points
                .iter()
                .filter(|&&p| line.residual(p).abs() <= tolerance)
                .count();
            if !frame.points.is_empty() && 2 * on >= frame.points.len() {
                count += on;
                first = k;
                last_on = frame.travel;
            } else if last_on - frame.travel > max_gap {
                break;
            }
        }
        (count, first)
    };
    // The points of the run's frames on the line.
    let kept_of = |line: &Tls, first: usize| -> Vec<(f64, f64)> {
        frames[first..]
            .iter()
            .filter(|f| {
                let on = f
                    .points
                    .iter()
                    .filter(|&&p| line.residual(p).abs() <= tolerance)
                    .count();
                !f.points.is_empty() && 2 * on >= f.points.len()
            })
            .flat_map(|f| f.points.iter().copied())
            .filter(|&p| line.residual(p).abs() <= tolerance)
            .collect()
    };
    let anchors: Vec<(f64, f64)> = match newest.points.as_slice() {
        [] => return None,
        [only] => vec![*only],
        [a, .., b] => vec![*a, *b],
    };
    let others: Vec<(f64, f64)> = older
        .iter()
        .flat_map(|f| f.points.iter().copied())
        .collect();
    let per_anchor = CONSENSUS_CANDIDATES / anchors.len();
    let stride = others.len().div_ceil(per_anchor).max(1);
    let mut best: Option<(Tls, usize, usize)> = None;
    for a in &anchors {
        for b in others.iter().step_by(stride) {
            if (b.0 - a.0).hypot(b.1 - a.1) <= f64::EPSILON {
                continue;
            }
            let candidate = Tls {
                mx: a.0,
                my: a.1,
                angle: (b.1 - a.1).atan2(b.0 - a.0),
            };
            let (count, first) = run_of(&candidate);
            if best.as_ref().is_none_or(|b| count > b.1) {
                best = Some((candidate, count, first));
            }
        }
    }
    let (line, _, mut first) = best?;
    let mut kept = kept_of(&line, first);
    let mut fit = tls(&kept)?;
    for _ in 0..2 {
        first = run_of(&fit).1;
        kept = kept_of(&fit, first);
        fit = tls(&kept)?;
    }
    let (dx, dy) = (fit.angle.cos(), fit.angle.sin());
    let (mut lo, mut hi, mut spread, mut squares) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
    for &(x, y) in &kept {
        let along = (x - fit.mx) * dx + (y - fit.my) * dy;
        lo = lo.min(along);
        hi = hi.max(along);
        spread += along * along;
        squares += fit.residual((x, y)).powi(2);
    }
    let n = kept.len() as f64;
    let scatter = (squares / (n - 2.0)).sqrt();
    Some((
        LineFit {
            angle: fit.angle,
            angle_se: if spread > 0.0 {
                scatter / spread.sqrt()
            } else {
                f64::INFINITY
            },
            baseline: hi - lo,
            points: kept.len(),
        },
        first,
    ))
}

/// A total-least-squares line: its centroid and direction.
struct Tls {
    mx: f64,
    my: f64,
    angle: f64,
}

impl Tls {
    /// Signed distance of `p` from the line.
    fn residual(&self, (x, y): (f64, f64)) -> f64 {
        -(x - self.mx) * self.angle.sin() + (y - self.my) * self.angle.cos()
    }
}

/// The total-least-squares line of three or more points.
fn tls(points: &[(f64, f64)]) -> Option<Tls> {
    (points.len() >= 3).then(|| principal_line(points))
}

/// The line through the centroid of two or more `points` along the
/// principal direction of their scatter (total least squares), its
/// direction in (−π/2, π/2].
fn principal_line(points: &[(f64, f64)]) -> Tls {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for (x, y) in points {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let mut angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    if angle > std::f64::consts::FRAC_PI_2 {
        angle -= std::f64::consts::PI;
    } else if angle <= -std::f64::consts::FRAC_PI_2 {
        angle += std::f64::consts::PI;
    }
    Tls { mx, my, angle }
}

/// The raw readings `model`'s proximity sensors give for a straight wall
/// alone: the line through body-frame point `at` with direction `angle`.
/// IR along each sensor's axis (through its calibration); sonar the
/// nearest echo within its cone. Nothing seen: the IR floor, a sonar's
/// range beyond its maximum.
#[cfg(test)]
pub(crate) fn readings_for_wall(model: &RobotModel, at: (f64, f64), angle: f64) -> Vec<f64> {
    let (dx, dy) = (angle.cos(), angle.sin());
    model
        .sensors
        .iter()
        .filter(|s| s.kind != SensorKind::Bump)
        .map(|s| {
            let facing = s.heading_deg.to_radians();
            let (fx, fy) = (facing.cos(), facing.sin());
            let (bx, by) = (at.0 - s.x, at.1 - s.y);
            // Along the axis: solve s + r f = at + u d for r.
            let det = fx * (-dy) - fy * (-dx);
            let axial = if det.abs() < 1e-9 {
                f64::INFINITY
            } else {
                (bx * (-dy) - by * (-dx)) / det
            };
            match s.kind {
                SensorKind::Sonar => {
                    // The normal from the sensor to the line, and how far.
                    let (mut nx, mut ny) = (-dy, dx);
                    let mut p = bx * nx + by * ny;
                    if p < 0.0 {
                        (nx, ny, p) = (-nx, -ny, -p);
                    }
                    let half = 0.5 * s.aperture_deg.to_radians();
                    let off = cogmap_config::geom::normalize_angle(ny.atan2(nx) - facing);
                    let beyond = off.abs() - half;
                    let r = if beyond <= 0.0 {
                        p
                    } else if beyond < std::f64::consts::FRAC_PI_2 {
                        p / beyond.cos()
                    } else {
                        f64::INFINITY
                    };
                    if r.is_finite() && r <= model.sonar.range_max {
                        r
                    } else {
                        model.sonar.range_max * 2.0
                    }
                }
                _ => {
                    // The table above the floor, times cos(incidence) (as the simulator).
                    let floor = model.ir.noise_floor;
                    let nominal = if axial > 0.0 && axial.is_finite() {
                        let incidence_cos = (fx * dy - fy * dx).abs();
                        floor + (model.ir.response_at(axial) - floor).max(0.0) * incidence_cos
                    } else {
                        model.ir.response_at(model.ir.range_max * 2.0)
                    };
                    let gain = if s.gain > 0.0 { s.gain } else { 1.0 };
                    gain * nominal + s.offset
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{fit_wall_run, tls, WallFrame};

    /// Frames of ten points each along x from `points`, the travel their x.
    fn frames_of(points: &[(f64, f64)]) -> Vec<WallFrame> {
        points
            .chunks(10)
            .map(|c| WallFrame {
                travel: c[0].0,
                points: c.to_vec(),
            })
            .collect()
    }

    #[test]
    fn a_recess_a_step_and_a_range_quantum_do_not_tilt_the_wall_run() {
        // A wall along x at 0.5 m seen over 3 m, ranges quantized to 25 mm
        // (a sonar), with a 0.6 m door recess 10 cm deep and an echo off
        // the next wall ahead.
        let quantum = 0.025;
        let wall = |k: usize, depth_at: &dyn Fn(f64) -> f64| {
            let x = k as f64 * 0.01;
            let noisy = depth_at(x) + 0.004 * ((k * 7919) % 13) as f64 / 13.0;
            (x, (noisy / quantum).round() * quantum)
        };
        let recess = |x: f64| if (1.8..2.4).contains(&x) { 0.6 } else { 0.5 };
        let mut points: Vec<(f64, f64)> = (0..300).map(|k| wall(k, &recess)).collect();
        points[295] = (3.2, 1.4);
        let frames = frames_of(&points);
        let plain = tls(&points).expect("a fit");
        assert!(
            plain.angle.abs() > 0.01,
            "least squares tilts: {}",
            plain.angle
        );
        let (fit, first) = fit_wall_run(&frames, quantum, 1.0).expect("a fit");
        assert!(fit.angle.abs() < 2e-3, "{fit:?}");
        assert_eq!(first, 0, "the run spans the recess");
        assert!(fit.baseline > 2.5, "{fit:?}");
        assert!(
            fit.points <= 240,
            "the recess's points are left out: {fit:?}"
        );
        assert!(fit.angle_se < 1e-3, "{fit:?}");
        // A gap shorter than the recess ends the run there.
        let (fit, first) = fit_wall_run(&frames, quantum, 0.3).expect("a fit");
        assert_eq!(first, 24, "{fit:?}");
        assert!(fit.angle.abs() < 1e-9, "{fit:?}");

        // A face a step back: the older half of the travel 0.25 m farther.
        // The run is the newer face alone, and the older frames are told.
        let step = |x: f64| if x < 1.5 { 0.75 } else { 0.5 };
        let points: Vec<(f64, f64)> = (0..300).map(|k| wall(k, &step)).collect();
        assert!(tls(&points).expect("a fit").angle.abs() > 0.1);
        let (fit, first) = fit_wall_run(&frames_of(&points), quantum, 0.3).expect("a fit");
        assert!(fit.angle.abs() < 2e-3, "{fit:?}");
        assert_eq!(first, 15, "{fit:?}");

        // A tilted wall is measured as tilted.
        let tilted: Vec<(f64, f64)> = (0..100)
            .map(|k| {
                let x = k as f64 * 0.02;
                (x, 0.5 + 0.03 * x)
            })
            .collect();
        let (fit, _) = fit_wall_run(&frames_of(&tilted), quantum, 0.3).expect("a fit");
        assert!((fit.angle - 0.03f64.atan()).abs() < 1e-9, "{fit:?}");
        assert!(fit_wall_run(&frames_of(&tilted[..2]), 0.01, 0.3).is_none());
    }

    use super::*;
    use cogmap_config::Pose;
    use std::time::Duration;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("preset")
    }

    fn frame_for_wall(model: &RobotModel, at: (f64, f64), angle: f64) -> SensorFrame {
        SensorFrame {
            t: Duration::ZERO,
            odometry: Pose::default(),
            readings: readings_for_wall(model, at, angle),
            bumps: vec![
                false;
                model
                    .sensors
                    .iter()
                    .filter(|s| s.kind == SensorKind::Bump)
                    .count()
            ],
        }
    }

    #[test]
    fn a_parallel_wall_beside_the_robot_is_found_at_its_distance() {
        let model = khepera();
        let tracker = WallTracker::new(&model);
        for d in [0.035, 0.045, 0.055] {
            let frame = frame_for_wall(&model, (0.0, -d), 0.0);
            let wall = tracker.estimate(&frame, WallSide::Right).expect("seen");
            assert!(wall.points >= 2, "{wall:?}");
            assert!((wall.distance - d).abs() < 0.004, "d {d}: {wall:?}");
            assert!(wall.angle.abs() < 0.01, "d {d}: {wall:?}");
            // Nothing on the other side.
            assert!(tracker.estimate(&frame, WallSide::Left).is_none());
        }
    }

    #[test]
    fn a_wall_at_an_angle_is_found_with_its_angle() {
        let model = khepera();
        let tracker = WallTracker::new(&model);
        for angle in [-0.25_f64, -0.1, 0.1, 0.25] {
            let d = 0.045;
            // The wall line at perpendicular distance d on the left.
            let at = (-d * angle.sin(), d * angle.cos());
            let frame = frame_for_wall(&model, at, angle);
            let wall = tracker.estimate(&frame, WallSide::Left).expect("seen");
            assert!(wall.points >= 2, "{wall:?}");
            assert!((wall.angle - angle).abs() < 0.02, "angle {angle}: {wall:?}");
            assert!((wall.distance - d).abs() < 0.006, "angle {angle}: {wall:?}");
        }
    }

    #[test]
    fn a_nomad_sees_a_wall_beside_it_with_its_sonars() {
        let model = RobotModel::resolve("nomad200").expect("preset");
        let tracker = WallTracker::new(&model);
        let frame = frame_for_wall(&model, (0.0, -0.6), 0.0);
        let wall = tracker.estimate(&frame, WallSide::Right).expect("seen");
        assert!(wall.points >= 3, "{wall:?}");
        assert!((wall.distance - 0.6).abs() < 0.02, "{wall:?}");
        assert!(wall.angle.abs() < 0.05, "{wall:?}");
    }

    #[test]
    fn a_nomad_finds_the_angle_of_a_wall_through_its_sonar_cones() {
        let model = RobotModel::resolve("nomad200").expect("preset");
        let tracker = WallTracker::new(&model);
        for angle in [-0.2_f64, -0.1, 0.1, 0.2] {
            let d = 0.7;
            let at = (d * angle.sin(), -d * angle.cos());
            let frame = frame_for_wall(&model, at, angle);
            let wall = tracker.estimate(&frame, WallSide::Right).expect("seen");
            assert!((wall.angle - angle).abs() < 0.02, "angle {angle}: {wall:?}");
            assert!((wall.distance - d).abs() < 0.05, "angle {angle}: {wall:?}");
        }
    }

    #[test]
    fn steering_turns_towards_a_far_wall_away_from_a_near_one_and_aligns() {
        let model = khepera();
        let tracker = WallTracker::new(&model);
        let v = 0.05;
        let at = |distance, angle| WallEstimate {
            distance,
            angle,
            points: 2,
        };
        // Right wall: towards it is clockwise (negative).
        assert!(tracker.steer(&at(0.08, 0.0), WallSide::Right, 0.045, v) < 0.0);
        assert!(tracker.steer(&at(0.03, 0.0), WallSide::Right, 0.045, v) > 0.0);
        assert_eq!(
            tracker.steer(&at(0.045, 0.0), WallSide::Right, 0.045, v),
            0.0
        );
        // On the line but heading into the wall (it turns left in view): turn left.
        assert!(tracker.steer(&at(0.045, 0.2), WallSide::Right, 0.045, v) > 0.0);
        // Left wall mirrors it.
        assert!(tracker.steer(&at(0.08, 0.0), WallSide::Left, 0.045, v) > 0.0);
        assert!(tracker.steer(&at(0.045, -0.2), WallSide::Left, 0.045, v) < 0.0);
        // The gain scales with speed.
        let slow = tracker.steer(&at(0.08, 0.0), WallSide::Right, 0.045, v / 2.0);
        let fast = tracker.steer(&at(0.08, 0.0), WallSide::Right, 0.045, v);
        assert!((fast - 2.0 * slow).abs() < 1e-12);
    }

    #[test]
    fn the_ir_table_inverts_its_own_response() {
        let model = khepera();
        for d in [0.01, 0.02, 0.03, 0.04] {
            let counts = model.ir.response_at(d);
            let back = model.ir.distance_at(counts).expect("in the table");
            assert!((back - d).abs() < 1e-6, "{d} → {counts} → {back}");
        }
    }
}
