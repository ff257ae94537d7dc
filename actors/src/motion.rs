//! The reactive motion module (docs/architecture.md §2 "motion"): executes [`MotionGoal`]s,
//! avoids what the map does not model, wanders when it has nothing else to
//! do, and stops the robot when its inputs go stale (the deadman).
//!
//! The logic is [`ReactiveController`], a pure synchronous core: it is given
//! frames, goals and the current time (a [`Duration`] on any monotonic
//! clock, so tests use fake time) and answers with a [`Decision`]. It reads
//! only raw readings, odometry and bump flags — never ground truth.
//! [`run`] is the thin async shell the supervisor restarts: it selects on the
//! frame broadcast, the goal mpsc, a control interval and cancellation, and
//! sends the decided velocity to the driver actor.
//!
//! Avoidance is Braitenberg-style: every proximity sensor gets an activation
//! in `[0, 1]` from its raw reading (IR counts: higher = closer, mapped on a
//! log scale because the response is roughly exponential in distance; sonar
//! metres: lower = closer, mapped linearly), and a bearing derived from its
//! heading and position on the body. Activations on one side turn the robot
//! to the other side; activations ahead slow it down; a bump or a nearly
//! touching frontal reading triggers a short escape (back off while turning).

use std::sync::Arc;
use std::time::Duration;

use cogmap_config::geom::normalize_angle;
use cogmap_config::robot::IrModel;
use cogmap_config::sections::motion::MotionSection;
use cogmap_config::{RobotModel, SensorKind};
use tokio::sync::{broadcast, mpsc, Mutex};
use tokio_util::sync::CancellationToken;

use crate::msg::{
    DriverHandle, HandleError, MotionGoal, SensorFrame, StopReason, VelocityCmd, WallSide,
};
use crate::wall_tracker::{WallTracker, LOOK_AHEAD_BODY_RADII};

/// How one proximity reading is turned into an activation.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ResponseScale {
    /// IR counts, higher = closer: `ln(r / react) / ln(contact / react)`.
    IrCounts { react: f64, contact: f64 },
    /// Sonar metres, lower = closer: `(react - r) / (react - contact)`.
    SonarMetres { react: f64, contact: f64 },
}

impl ResponseScale {
    fn activation(&self, reading: f64) -> f64 {
        if !reading.is_finite() {
            // A garbled reading carries no evidence of an obstacle.
            return 0.0;
        }
        let a = match *self {
            ResponseScale::IrCounts { react, contact } => {
                if reading <= react {
                    0.0
                } else {
                    (reading / react).ln() / (contact / react).ln()
                }
            }
            ResponseScale::SonarMetres { react, contact } => (react - reading) / (react - contact),
        };
        a.clamp(0.0, 1.0)
    }
}

/// Whether the robot is touching something, as motion's own scales say: a
/// bump, or a proximity reading at which motion escapes (`escape_activation`;
/// the sensors sit at discrete headings, so a body pressed against a wall
/// between two of them reads less than the contact level). Explore
/// uses it to give up a crossing the robot is pressed against sooner than
/// its progress timeout, the time in which a robot held against an obstacle
/// the map does not hold touched it again and again.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactSense {
    /// One scale per reading of a frame, in the frame's order; `None` for a
    /// sonar whose contact distance is 0 (it cannot tell a contact).
    scales: Vec<Option<ResponseScale>>,
    /// The activation that counts as touching.
    level: f64,
}

impl ContactSense {
    /// The contact levels of this robot under these motion settings.
    pub fn new(model: &RobotModel, params: &MotionSection) -> Self {
        let scales = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .map(|s| {
                let sonar_blind =
                    s.kind == SensorKind::Sonar && params.sonar_contact_distance <= 0.0;
                (!sonar_blind).then(|| sensor_scale(s.kind, model, params))
            })
            .collect();
        ContactSense {
            scales,
            level: params.escape_activation,
        }
    }

    /// Whether `frame` shows a contact.
    pub fn touching(&self, frame: &SensorFrame) -> bool {
        frame.bumps.iter().any(|&b| b)
            || frame
                .readings
                .iter()
                .zip(&self.scales)
                .any(|(&r, scale)| scale.is_some_and(|s| s.activation(r) >= self.level))
    }
}

/// The activation scale of one (non-bump) sensor of `model`: sonar metres
/// or IR counts, as `params` sets them (the controller and
/// [`ContactSense`] read readings the same way).
fn sensor_scale(kind: SensorKind, model: &RobotModel, params: &MotionSection) -> ResponseScale {
    match kind {
        SensorKind::Sonar => ResponseScale::SonarMetres {
            react: params.sonar_react_distance,
            contact: params.sonar_contact_distance,
        },
        _ => ir_scale(&model.ir, params),
    }
}

/// The IR activation scale of a model: the counts it reads at the react
/// and contact ranges. A degenerate table (no rise towards contact) falls
/// back to the noise floor and the largest value.
fn ir_scale(ir: &IrModel, params: &MotionSection) -> ResponseScale {
    let react = ir.response_at(params.ir_react_range * ir.range_max);
    let contact = ir.response_at(params.ir_contact_range * ir.range_max);
    if react > 0.0 && contact > react {
        ResponseScale::IrCounts { react, contact }
    } else {
        ResponseScale::IrCounts {
            react: ir.noise_floor.max(1.0),
            contact: ir.max_value.max(ir.noise_floor.max(1.0) * 2.0),
        }
    }
}

/// The stand-off on `side` as a distance from the robot's centre: where the
/// side's most square proximity sensor reads `wall_follow_activation`.
/// `None` if that side has no proximity sensor or the level maps to no range.
fn stand_off(model: &RobotModel, params: &MotionSection, side: WallSide) -> Option<f64> {
    let square = match side {
        WallSide::Left => 90.0,
        WallSide::Right => -90.0,
    };
    let sensor = model
        .sensors
        .iter()
        .filter(|s| s.kind != SensorKind::Bump)
        .min_by(|a, b| {
            (a.heading_deg - square)
                .abs()
                .total_cmp(&(b.heading_deg - square).abs())
        })?;
    if (sensor.heading_deg - square).abs() > 45.0 {
        return None;
    }
    let a = params.wall_follow_activation;
    let range = match sensor.kind {
        SensorKind::Sonar => {
            let (react, contact) = (params.sonar_react_distance, params.sonar_contact_distance);
            react - a * (react - contact)
        }
        _ => match ir_scale(&model.ir, params) {
            ResponseScale::IrCounts { react, contact } => {
                model.ir.distance_at(react * (contact / react).powf(a))?
            }
            ResponseScale::SonarMetres { .. } => return None,
        },
    };
    Some(sensor.y.abs() + range)
}

/// One proximity sensor as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ProximitySensor {
    /// How its raw reading becomes an activation (its kind's units).
    scale: ResponseScale,
    /// Sine and cosine of the sensor's bearing in the body frame (x forward, y left):
    /// the mean of the direction it faces and the direction of its position,
    /// so that two forward-facing sensors left and right of the axis still
    /// tell the two sides apart.
    sin: f64,
    cos: f64,
    /// The sensor's calibration (robot file): a raw IR reading is
    /// `gain × response + offset`, so `(raw − offset) / gain` reads on the
    /// nominal table the scale was made from. Sonars: 1 and 0.
    gain: f64,
    offset: f64,
}

/// What the controller is doing; the shell logs every change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    /// No usable sensor frame within the deadline: standing still.
    DeadmanStaleFrame,
    /// A held velocity goal was not refreshed within the deadline: standing still.
    DeadmanStaleGoal,
    /// Wandering: straight ahead, turning away from obstacles.
    Wandering,
    /// Backing off and turning after a bump or a near contact.
    Escaping,
    /// Holding a velocity goal (with avoidance).
    HoldingVelocity,
    /// Driving to the next waypoint.
    FollowingWaypoints,
    /// The last waypoint was reached: standing still.
    Arrived,
    /// Following a wall.
    FollowingWall,
    /// Standing still on request.
    Stopped,
}

impl Activity {
    /// Whether the deadman is what holds the robot still.
    pub fn is_deadman(self) -> bool {
        matches!(
            self,
            Activity::DeadmanStaleFrame | Activity::DeadmanStaleGoal
        )
    }
}

/// The controller's answer for one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The velocity to command (already within the model's limits).
    pub cmd: VelocityCmd,
    /// Why.
    pub activity: Activity,
}

/// Summary of what the proximity sensors see.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Surroundings {
    /// Σ activation·sin(bearing): positive when obstacles are mostly on the left.
    lateral: f64,
    /// Largest activation weighted by how much the sensor looks forward
    /// (full weight within ±45°, none from ±90°).
    front: f64,
    /// Largest activation of any sensor not looking backward: how close the
    /// nearest thing ahead or beside is.
    near: f64,
    /// Largest activation weighted by how much the sensor looks backward.
    rear: f64,
    /// Largest activation on the left (bearing sine > 0.5) and on the right.
    left: f64,
    right: f64,
    /// Like `left` and `right`, of the sensors not looking backward (bearing
    /// cosine above −0.1): whether the wall beside has ended, whatever the
    /// rear sensors still see of it.
    left_ahead: f64,
    right_ahead: f64,
    /// Like `front`, but only of the sensors looking ahead-left (bearing
    /// sine above [`AHEAD_SIDE_SINE`]) and ahead-right: wall following tells
    /// a wall ahead (turn away from the wall side) from something ahead on
    /// the free side (turning away from the wall side would drive into it).
    /// Sonars apart (`*_sonar`): see `square_*_sonar`.
    front_left: f64,
    front_right: f64,
    front_left_sonar: f64,
    front_right_sonar: f64,
    /// Like `front`, of the sensors looking straight ahead (neither side).
    front_centre: f64,
    /// Largest sonar activation looking square to the left (bearing sine
    /// above [`SQUARE_SIDE_SINE`]) and to the right. A sonar reads the first
    /// echo in its wide cone, so a forward sonar on the wall side reads the
    /// side wall itself nearly as near as the square one: only its excess
    /// over this level is something ahead. (An IR reading falls off with
    /// the angle to the wall, so IR needs no such correction.)
    square_left_sonar: f64,
    square_right_sonar: f64,
    /// Whether any bump switch is pressed.
    bumped: bool,
    /// Σ cos(heading) of the pressed bump switches: positive when the
    /// contact is ahead, negative when behind (the escape backs off from
    /// the one and drives off the other).
    bump_ahead: f64,
    /// Σ sin(heading) of the pressed switches: positive on the left.
    bump_lateral: f64,
}

/// A forward-looking sensor whose bearing sine exceeds this (about 20°) sees
/// ahead on its side rather than straight ahead.
const AHEAD_SIDE_SINE: f64 = 0.34;

/// While following a wall, the wall counts as seen while its side's
/// activation is at least this fraction of `wall_follow_activation`.
const WALL_SEEN_FRACTION: f64 = 0.05;

/// A wall estimate is steered on while the wall runs within this of the
/// heading (about 20°); beyond it the side sensors see a corner, not a
/// wall to keep, and the activation law turns the robot through it.
const TRACKED_WALL_ANGLE: f64 = 0.35;

/// Below this fraction of the cruise speed a wall follower is stopped by
/// what is ahead: it must turn on the spot, not hold still.
const BLOCKED_SPEED_FRACTION: f64 = 0.05;

/// A sensor whose bearing sine exceeds this (about 65°) looks square to its side.
const SQUARE_SIDE_SINE: f64 = 0.9;

/// The reactive controller: a pure function of the frames and goals it was
/// given and the time it is asked at.
#[derive(Debug, Clone)]
pub struct ReactiveController {
    /// The `[motion]` section: gains, thresholds, durations.
    params: MotionSection,
    /// `[motion] wall_tracking` resolved for this robot.
    wall_tracking: bool,
    /// One per reading of a frame, in the frame's order (bumps are apart).
    sensors: Vec<ProximitySensor>,
    /// (cos, sin) of each bump switch's heading, in the order of a frame's
    /// bumps: which way the contact lies, so the escape moves away from it.
    bumpers: Vec<(f64, f64)>,
    /// Forward speed when nothing is in the way, m/s.
    cruise_speed: f64,
    /// Largest commanded speed and turn rate, from the model.
    max_speed: f64,
    max_turn_rate: f64,
    /// The turn rate avoidance uses at full activation, rad/s.
    avoid_turn_rate: f64,
    waypoint_tolerance: f64,
    /// The deadman deadline.
    deadline: Duration,
    goal: MotionGoal,
    /// When the current goal arrived (for the held-velocity deadman).
    goal_at: Option<Duration>,
    frame: Option<SensorFrame>,
    /// When the latest frame arrived, on the controller's clock.
    frame_at: Option<Duration>,
    /// End of the running escape manoeuvre.
    escape_until: Option<Duration>,
    /// Direction of the last avoidance turn (+1 left, −1 right): reused when
    /// an obstacle is dead ahead so the robot does not dither in corners.
    turn_memory: f64,
    /// The way a wall follower stopped by what is ahead turns on the spot
    /// (+1 left, −1 right), kept until it can move again.
    blocked_turn: Option<f64>,
    /// The convex-corner manoeuvre of wall tracking (see
    /// [`ReactiveController::round_convex_corner`]).
    corner: CornerWatch,
    /// The wall's distance and angle from the readings, for wall following.
    tracker: WallTracker,
    /// The distance from the robot's centre at which the wall is kept, on
    /// the left and on the right: where the side's most square sensor reads
    /// `wall_follow_activation` (the configured stand-off, as a distance).
    stand_off: [Option<f64>; 2],
    /// Forward travel that must show in the odometry for the wheels to
    /// count as turning: one body radius. A robot held by what no sensor
    /// sees (a Khepera has no bump switches; a thin wall's end lies between
    /// its beams) shows it only as wheels that stop turning.
    stall_travel: f64,
    /// The stall watch's window: where it began (odometry), the forward
    /// travel commanded since, and the last command with its time.
    stall: StallWatch,
}

/// Where the tracked wall was last beside the robot, and the rounding of
/// its end under way (see [`ReactiveController::round_convex_corner`]).
#[derive(Debug, Clone, Default)]
struct CornerWatch {
    /// The wall's point beside the robot on the last frame it was tracked
    /// (odometry frame): where a wall that then vanishes ended.
    last_beside: Option<(f64, f64)>,
    /// Frames since, with nothing seen on the wall side.
    untracked_frames: usize,
    /// The frame last counted (decisions outnumber frames).
    last_frame_t: Option<Duration>,
    rounding: Option<Rounding>,
}

/// What a frame shows of the followed wall, for the corner manoeuvre.
#[derive(Debug, Clone, Copy)]
struct WallSides {
    /// The wall is tracked (two or more ranges on one line near the stand-off).
    tracked: bool,
    /// Something on the wall side, seen by a sensor not looking backward.
    beside: bool,
    /// Something dead ahead within the stand-off activation.
    ahead: bool,
}

/// A convex corner being rounded.
#[derive(Debug, Clone, Copy)]
struct Rounding {
    /// The point circled, odometry frame.
    corner: (f64, f64),
    /// The heading on the last decision, for the turn so far.
    last_heading: f64,
    /// The turn so far towards the wall side, radians.
    turned: f64,
}

/// Frames the tracked wall must be gone, with nothing seen on the wall
/// side, before its end is rounded: one frame's gap is a sonar's flicker
/// (4 frames, or ending a rounding that re-tracks the wall within a body
/// radius, passed fewer Nomad runs: 91 and 92 of 102, against 96).
const CORNER_FRAMES: usize = 2;

/// A wall farther than this many stand-offs is not the one followed (the
/// far wall of a room seen through a doorway): not tracked.
const TRACKED_WALL_STAND_OFFS: f64 = 2.0;

/// The stall watch's window (see [`ReactiveController::decide`]).
#[derive(Debug, Clone, Default)]
struct StallWatch {
    from: Option<(f64, f64)>,
    commanded: f64,
    last: Option<(Duration, f64)>,
    /// The escape under way began at a stall: back off (what holds the
    /// robot is ahead, where no sensor saw it).
    escaping: bool,
}

impl ReactiveController {
    /// A controller for this robot, commanding once per `control_period`.
    pub fn new(model: &RobotModel, params: &MotionSection, control_period: Duration) -> Self {
        let sensors = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .map(|s| {
                let scale = sensor_scale(s.kind, model, params);
                let facing = s.heading_deg.to_radians();
                let (mut sy, mut sx) = facing.sin_cos();
                let r = s.x.hypot(s.y);
                if r > 0.0 {
                    sx += s.x / r;
                    sy += s.y / r;
                }
                let bearing = sy.atan2(sx);
                let (gain, offset) = match s.kind {
                    SensorKind::Ir if s.gain > 0.0 => (s.gain, s.offset),
                    _ => (1.0, 0.0),
                };
                ProximitySensor {
                    gain,
                    offset,
                    scale,
                    sin: bearing.sin(),
                    cos: bearing.cos(),
                }
            })
            .collect();
        let bumpers = model
            .sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Bump)
            .map(|s| {
                let (sin, cos) = s.heading_deg.to_radians().sin_cos();
                (cos, sin)
            })
            .collect();
        let max_speed = model.drive.max_speed;
        let max_turn_rate = model.drive.max_turn_rate;
        ReactiveController {
            wall_tracking: params.wall_tracking_for(model),
            params: params.clone(),
            sensors,
            bumpers,
            cruise_speed: max_speed * params.cruise_speed_fraction,
            max_speed,
            max_turn_rate,
            avoid_turn_rate: max_turn_rate * params.turn_rate_fraction,
            waypoint_tolerance: model.body_radius * params.waypoint_tolerance_radii,
            deadline: control_period.mul_f64(params.deadman_periods),
            goal: MotionGoal::Wander,
            goal_at: None,
            frame: None,
            frame_at: None,
            escape_until: None,
            turn_memory: -1.0,
            blocked_turn: None,
            corner: CornerWatch::default(),
            tracker: WallTracker::new(model),
            stand_off: [WallSide::Left, WallSide::Right].map(|side| stand_off(model, params, side)),
            stall_travel: model.body_radius,
            stall: StallWatch::default(),
        }
    }

    /// The deadman deadline.
    pub fn deadline(&self) -> Duration {
        self.deadline
    }

    /// The goal being executed.
    pub fn goal(&self) -> &MotionGoal {
        &self.goal
    }

    /// A fresh sensor frame arrived at `now`.
    pub fn on_frame(&mut self, now: Duration, frame: SensorFrame) {
        self.frame = Some(frame);
        self.frame_at = Some(now);
    }

    /// A goal arrived at `now`; it replaces the current one.
    pub fn on_goal(&mut self, now: Duration, goal: MotionGoal) {
        self.goal = goal;
        self.blocked_turn = None;
        self.corner = CornerWatch::default();
        self.goal_at = Some(now);
    }

    fn surroundings(&self, frame: &SensorFrame) -> Surroundings {
        let mut s = Surroundings {
            bumped: frame.bumps.iter().any(|b| *b),
            ..Surroundings::default()
        };
        for (&(cos, sin), _) in self.bumpers.iter().zip(&frame.bumps).filter(|(_, b)| **b) {
            s.bump_ahead += cos;
            s.bump_lateral += sin;
        }
        for (sensor, reading) in self.sensors.iter().zip(&frame.readings) {
            let a = sensor
                .scale
                .activation((*reading - sensor.offset) / sensor.gain);
            s.lateral += a * sensor.sin;
            // Everything within ±45° of straight ahead is fully "in the way";
            // the weight falls to 0 at ±90°.
            let ahead = (sensor.cos / std::f64::consts::FRAC_1_SQRT_2).clamp(0.0, 1.0);
            s.front = s.front.max(a * ahead);
            let sonar = matches!(sensor.scale, ResponseScale::SonarMetres { .. });
            let (front_left, front_right) = if sonar {
                (&mut s.front_left_sonar, &mut s.front_right_sonar)
            } else {
                (&mut s.front_left, &mut s.front_right)
            };
            if sensor.sin > AHEAD_SIDE_SINE {
                *front_left = front_left.max(a * ahead);
            } else if sensor.sin < -AHEAD_SIDE_SINE {
                *front_right = front_right.max(a * ahead);
            } else {
                s.front_centre = s.front_centre.max(a * ahead);
            }
            if sonar && sensor.sin > SQUARE_SIDE_SINE {
                s.square_left_sonar = s.square_left_sonar.max(a);
            } else if sonar && sensor.sin < -SQUARE_SIDE_SINE {
                s.square_right_sonar = s.square_right_sonar.max(a);
            }
            if sensor.cos > -0.3 {
                s.near = s.near.max(a);
            }
            s.rear = s.rear.max(a * (-sensor.cos).max(0.0));
            if sensor.sin > 0.5 {
                s.left = s.left.max(a);
            } else if sensor.sin < -0.5 {
                s.right = s.right.max(a);
            }
            if sensor.sin > 0.5 && sensor.cos > -0.1 {
                s.left_ahead = s.left_ahead.max(a);
            } else if sensor.sin < -0.5 && sensor.cos > -0.1 {
                s.right_ahead = s.right_ahead.max(a);
            }
        }
        s
    }

    /// Avoidance: the turn rate away from obstacles and the speed limit they impose.
    fn avoidance(&mut self, s: &Surroundings) -> (f64, f64) {
        let gain = self.params.avoid_turn_gain;
        let mut turn = -gain * s.lateral;
        if s.front > 0.1 && turn.abs() < 0.5 * gain * s.front {
            // Something ahead and no clear side to prefer: keep turning the
            // way we last turned, hard enough to get clear.
            turn = self.turn_memory * gain * s.front;
        }
        if turn.abs() > 0.05 {
            self.turn_memory = turn.signum();
        }
        let turn = turn.clamp(-1.0, 1.0);
        let omega = self.avoid_turn_rate * turn;
        // Slow for what is ahead, and while turning hard (a corner can
        // sweep into a sensor's beam from between two beams).
        let speed_limit = self.cruise_speed
            * (1.0 - self.params.avoid_slow_gain * s.front).max(0.0)
            * (1.0 - 0.7 * turn.abs());
        (omega, speed_limit)
    }

    fn clamp(&self, v: f64, omega: f64) -> VelocityCmd {
        VelocityCmd {
            v: v.clamp(-self.max_speed, self.max_speed),
            omega: omega.clamp(-self.max_turn_rate, self.max_turn_rate),
        }
    }

    fn stale(&self, now: Duration, at: Option<Duration>) -> bool {
        at.is_none_or(|t| now.saturating_sub(t) > self.deadline)
    }

    /// The command for the control period starting at `now`.
    ///
    /// Beside the reactive rules, a stall watch: once the commands since
    /// the window began would have driven the robot one body radius
    /// forward and its odometry moved less than a quarter of that, the
    /// wheels are held — contact with something the sensors do not see —
    /// and the robot escapes (backing off) as from a bump.
    pub fn decide(&mut self, now: Duration) -> Decision {
        let stalled = self.watch_stall(now);
        let decision = self.react(now, stalled);
        let forward = match decision.activity {
            Activity::Escaping => 0.0,
            _ => decision.cmd.v.max(0.0),
        };
        self.stall.last = Some((now, forward));
        decision
    }

    /// Advances the stall watch to `now`: whether the wheels are held.
    fn watch_stall(&mut self, now: Duration) -> bool {
        let Some(pose) = self.frame.as_ref().map(|f| (f.odometry.x, f.odometry.y)) else {
            return false;
        };
        if let Some((at, v)) = self.stall.last {
            self.stall.commanded += v * now.saturating_sub(at).as_secs_f64();
        }
        let from = *self.stall.from.get_or_insert(pose);
        if self.stall.commanded < self.stall_travel {
            return false;
        }
        let moved = (pose.0 - from.0).hypot(pose.1 - from.1);
        let commanded = self.stall.commanded;
        self.stall.from = Some(pose);
        self.stall.commanded = 0.0;
        let stalled = moved < 0.25 * commanded;
        if stalled {
            tracing::debug!(
                commanded_mm = (commanded * 1000.0).round(),
                moved_mm = (moved * 1000.0).round(),
                "wheels held: escaping from an unseen contact"
            );
        }
        stalled
    }

    /// The convex-corner manoeuvre of wall tracking: once the tracked wall
    /// has been gone for [`CORNER_FRAMES`] frames with nothing seen by the
    /// wall side's sensors that do not look backward (`seen.beside`) and
    /// nothing dead ahead (`seen.ahead`), the wall ended at a convex corner (a
    /// doorway's jamb, a wall's end, an obstacle's corner), about where the
    /// robot last had it beside it. The robot then circles that point at
    /// the stand-off — the path the wall's own outline calls for — instead
    /// of curving by activation, which at a sonar's stand-off turned it
    /// away from a 1 m doorway. The turn rate: the circle's curvature plus
    /// the pursuit of the circle one look-ahead on. It ends when a wall is
    /// tracked again after an eighth of a turn, when something dead ahead
    /// lies on the circle the body sweeps (a concave corner: the normal
    /// law; see [`ReactiveController::blocks_rounding`]), after a quarter turn the
    /// wrong way, or after three quarters of a full turn (nothing to round).
    /// `None`: no rounding.
    fn round_convex_corner(
        &mut self,
        (frame_t, pose): (Duration, cogmap_config::Pose),
        side: WallSide,
        stand_off: f64,
        seen: WallSides,
        speed: f64,
    ) -> Option<f64> {
        let WallSides {
            tracked: wall_tracked,
            beside: wall_beside,
            ahead: wall_ahead,
        } = seen;
        let sign = match side {
            WallSide::Left => 1.0,
            WallSide::Right => -1.0,
        };
        let new_frame = self.corner.last_frame_t != Some(frame_t);
        self.corner.last_frame_t = Some(frame_t);
        if let Some(mut r) = self.corner.rounding {
            r.turned += sign * normalize_angle(pose.theta - r.last_heading);
            r.last_heading = pose.theta;
            let done = (wall_tracked && r.turned >= std::f64::consts::FRAC_PI_4)
                || (wall_ahead && self.blocks_rounding(r.corner, stand_off, pose))
                || r.turned >= 1.5 * std::f64::consts::PI
                || r.turned <= -std::f64::consts::FRAC_PI_2;
            if done {
                self.corner.rounding = None;
                self.corner.untracked_frames = 0;
                self.corner.last_beside = None;
            } else {
                self.corner.rounding = Some(r);
                let (dx, dy) = (pose.x - r.corner.0, pose.y - r.corner.1);
                let rho = dx.hypot(dy);
                let look_ahead = LOOK_AHEAD_BODY_RADII * self.tracker.body_radius();
                // The circle's tangent, turned towards the corner when too far.
                let tangent = dy.atan2(dx) + sign * std::f64::consts::FRAC_PI_2;
                let wanted = tangent + sign * ((rho - stand_off) / look_ahead).atan();
                let v = speed.max(0.0);
                return Some(
                    sign * v / stand_off
                        + 2.0 * v * normalize_angle(wanted - pose.theta).sin() / look_ahead,
                );
            }
            return None;
        }
        if wall_tracked {
            self.corner.untracked_frames = 0;
            // The wall's nearest point, beside the robot.
            let normal = pose.theta + sign * std::f64::consts::FRAC_PI_2;
            self.corner.last_beside = Some((
                pose.x + stand_off * normal.cos(),
                pose.y + stand_off * normal.sin(),
            ));
            return None;
        }
        if wall_ahead || wall_beside {
            self.corner.untracked_frames = 0;
            return None;
        }
        if new_frame {
            self.corner.untracked_frames += 1;
        }
        if self.corner.untracked_frames >= CORNER_FRAMES {
            // A wall last tracked far back is not the corner just passed.
            let recent = self.corner.last_beside.take().filter(|c| {
                (pose.x - c.0).hypot(pose.y - c.1) <= TRACKED_WALL_STAND_OFFS * stand_off
            });
            if let Some(corner) = recent {
                self.corner.rounding = Some(Rounding {
                    corner,
                    last_heading: pose.theta,
                    turned: 0.0,
                });
                tracing::debug!(
                    corner_mm = ?((corner.0 * 1000.0).round(), (corner.1 * 1000.0).round()),
                    "rounding a convex corner"
                );
                return self.round_convex_corner((frame_t, pose), side, stand_off, seen, speed);
            }
        }
        None
    }

    /// Whether something the latest frame ranges ahead lies where the body
    /// would sweep circling `corner` at `stand_off`: within a body radius of
    /// the circle. A sonar's echo may come from anywhere on the arc of its
    /// range across its cone, so the arc is tested, not only its axis. A
    /// doorway's far jamb, a doorway's width from the jamb being rounded, is
    /// seen dead ahead halfway round: it is the next wall to follow, not a
    /// concave corner that ends the rounding (`office` seed 5 passed a room
    /// by for it).
    fn blocks_rounding(
        &self,
        corner: (f64, f64),
        stand_off: f64,
        pose: cogmap_config::Pose,
    ) -> bool {
        /// Points tested on a sonar's arc, its edges and axis included.
        const ARC_POINTS: usize = 5;
        let Some(frame) = self.frame.as_ref() else {
            return false;
        };
        let body = self.tracker.body_radius();
        let (sin, cos) = pose.theta.sin_cos();
        self.tracker.beams(frame).iter().any(|b| {
            // Abeam is the corner being rounded (touching it is the escape's).
            let spread = b.range * b.half_cone.sin();
            if b.x + b.range * b.facing.cos() <= spread {
                return false;
            }
            (0..ARC_POINTS).any(|k| {
                let across = 2.0 * k as f64 / (ARC_POINTS - 1) as f64 - 1.0;
                let (fs, fc) = (b.facing + across * b.half_cone).sin_cos();
                let (hx, hy) = (b.x + b.range * fc, b.y + b.range * fs);
                let (qx, qy) = (pose.x + cos * hx - sin * hy, pose.y + sin * hx + cos * hy);
                let rho = (qx - corner.0).hypot(qy - corner.1);
                (stand_off - body..=stand_off + body).contains(&rho)
            })
        })
    }

    /// The reactive rules for the control period starting at `now`.
    fn react(&mut self, now: Duration, stalled: bool) -> Decision {
        let still = |activity| Decision {
            cmd: VelocityCmd::STOP,
            activity,
        };
        if self.stale(now, self.frame_at) {
            return still(Activity::DeadmanStaleFrame);
        }
        if matches!(self.goal, MotionGoal::Velocity(_)) && self.stale(now, self.goal_at) {
            return still(Activity::DeadmanStaleGoal);
        }
        let Some((s, pose)) = self
            .frame
            .as_ref()
            .map(|frame| (self.surroundings(frame), frame.odometry))
        else {
            return still(Activity::DeadmanStaleFrame);
        };
        if matches!(self.goal, MotionGoal::Stop) {
            return still(Activity::Stopped);
        }

        // Escape: a bump, a stall, or about to touch something ahead or beside.
        if stalled || s.bumped || s.near >= self.params.escape_activation {
            self.escape_until = Some(now + Duration::from_secs_f64(self.params.escape_duration_s));
            self.stall.escaping = stalled;
            if s.bump_lateral.abs() > 0.05 {
                self.turn_memory = -s.bump_lateral.signum();
            } else if s.lateral.abs() > 0.05 {
                self.turn_memory = -s.lateral.signum();
            }
        }
        if let Some(until) = self.escape_until {
            if now < until {
                // Turning on the spot cannot make a round body touch
                // anything; backing off (blind but for the rear sensors) is
                // only worth it while something is right ahead. A contact
                // behind (the bump switches say where) is left by driving
                // off it: a round body turning on the spot against a corner
                // behind it stays pressed against it for ever.
                let behind = s.bump_ahead < -0.05;
                let back = if behind {
                    if s.front < self.params.escape_activation {
                        0.3 * self.cruise_speed
                    } else {
                        0.0
                    }
                } else if (self.stall.escaping
                    || s.front >= self.params.escape_activation
                    || s.bump_ahead > 0.05)
                    && s.rear < 0.3
                {
                    -0.3 * self.cruise_speed
                } else {
                    0.0
                };
                return Decision {
                    cmd: self.clamp(back, self.turn_memory * self.avoid_turn_rate),
                    activity: Activity::Escaping,
                };
            }
            self.escape_until = None;
        }

        let (avoid_omega, speed_limit) = self.avoidance(&s);
        match self.goal.clone() {
            MotionGoal::Wander => Decision {
                cmd: self.clamp(speed_limit, avoid_omega),
                activity: Activity::Wandering,
            },
            MotionGoal::Velocity(cmd) => {
                let v = if cmd.v > 0.0 {
                    cmd.v
                        .min(speed_limit.max(0.0) * self.max_speed / self.cruise_speed)
                } else if s.rear > 0.5 {
                    // Reversing into something the rear sensors see: hold.
                    0.0
                } else {
                    cmd.v
                };
                // A turn on the spot sweeps nothing new for a round body:
                // avoidance added to it cancelled the turn beside a wall
                // and held a Nomad turning in place for 2,650 s.
                let omega = if cmd.v == 0.0 {
                    cmd.omega
                } else {
                    cmd.omega + avoid_omega
                };
                Decision {
                    cmd: self.clamp(v, omega),
                    activity: Activity::HoldingVelocity,
                }
            }
            MotionGoal::Waypoints(mut points) => {
                while let Some(&(x, y)) = points.first() {
                    if (x - pose.x).hypot(y - pose.y) <= self.waypoint_tolerance {
                        points.remove(0);
                    } else {
                        break;
                    }
                }
                let Some(&(x, y)) = points.first() else {
                    self.goal = MotionGoal::Waypoints(points);
                    return still(Activity::Arrived);
                };
                self.goal = MotionGoal::Waypoints(points);
                let error = normalize_angle((y - pose.y).atan2(x - pose.x) - pose.theta);
                let v = (self.cruise_speed * error.cos().max(0.0)).min(speed_limit);
                let omega = self.params.heading_gain * error + avoid_omega;
                Decision {
                    cmd: self.clamp(v, omega),
                    activity: Activity::FollowingWaypoints,
                }
            }
            MotionGoal::FollowWall { side } => {
                let (sign, seen, seen_ahead) = match side {
                    WallSide::Left => (1.0, s.left, s.left_ahead),
                    WallSide::Right => (-1.0, s.right, s.right_ahead),
                };
                let (wall_side, wall_side_sonar, wall_square, free_side) = match side {
                    WallSide::Left => (
                        s.front_left,
                        s.front_left_sonar,
                        s.square_left_sonar,
                        s.front_right.max(s.front_right_sonar),
                    ),
                    WallSide::Right => (
                        s.front_right,
                        s.front_right_sonar,
                        s.square_right_sonar,
                        s.front_left.max(s.front_left_sonar),
                    ),
                };
                // The wall's distance and angle, where two or more sensors
                // range it: regulated by the pursuit law. Otherwise (a
                // corner: the wall is leaving the side sensors) by its side
                // activation: too close → turn away; nothing seen → curve
                // towards it.
                let stand_off = self.stand_off[match side {
                    WallSide::Left => 0,
                    WallSide::Right => 1,
                }];
                let wall = stand_off.filter(|_| self.wall_tracking).and_then(|d| {
                    let frame = self.frame.as_ref()?;
                    self.tracker.estimate(frame, side).filter(|w| {
                        w.points >= 2
                            && w.angle.abs() <= TRACKED_WALL_ANGLE
                            && w.distance <= TRACKED_WALL_STAND_OFFS * d
                    })
                });
                let mut rounding = None;
                let tracked = stand_off
                    .zip(wall)
                    .map(|(d, wall)| self.tracker.steer(&wall, side, d, speed_limit));
                let wall_seen = seen >= WALL_SEEN_FRACTION * self.params.wall_follow_activation;
                let wall_ahead = s
                    .front_centre
                    .max(wall_side)
                    .max((wall_side_sonar - wall_square).max(0.0));
                let at = self.frame.as_ref().map(|f| (f.t, f.odometry));
                if let (Some(d), Some(at), true) = (stand_off, at, self.wall_tracking) {
                    let seen = WallSides {
                        tracked: wall.is_some(),
                        beside: seen_ahead
                            >= WALL_SEEN_FRACTION * self.params.wall_follow_activation,
                        ahead: s.front_centre >= self.params.wall_follow_activation,
                    };
                    if let Some(omega) = self.round_convex_corner(at, side, d, seen, speed_limit) {
                        rounding = Some(omega);
                    }
                }
                // Too close turns the robot away only for what its sensors
                // that do not look backward see: turning away from what it
                // has passed does not move it off anything ahead. In a 1 m
                // doorway a Nomad crawls beside the jamb it rounds, its
                // rear sensors still on the jamb; turned away for it, it
                // spun round on the spot to the far jamb and out again,
                // and the room was left out of the walls' outline (`office`
                // seed 4; see the test
                // `a_nomad_does_not_turn_away_from_a_wall_only_its_rear_sensors_see`).
                // Too far (curving towards the wall) still reads every
                // side sensor.
                let keep = match tracked {
                    Some(_) => 0.0,
                    None => {
                        let excess = seen - self.params.wall_follow_activation;
                        let excess_ahead = seen_ahead - self.params.wall_follow_activation;
                        -sign
                            * self.params.avoid_turn_gain
                            * if excess > 0.0 {
                                excess_ahead.max(0.0)
                            } else {
                                excess
                            }
                    }
                };
                // Something ahead → turn away from the wall side. Of the
                // forward sonars on the wall side only what the side wall
                // does not explain counts (see `square_left_sonar`). And
                // while the wall is there, something ahead only on the free
                // side (the far side of a passage, a corner met beside the
                // wall) is not a wall ahead: turning away from the wall would
                // drive into it, and slowing down (the speed limit) is the
                // answer; so then only what is ahead beyond it turns the robot.
                let front = s
                    .front_centre
                    .max(wall_side)
                    .max((wall_side_sonar - wall_square).max(0.0))
                    .max(free_side);
                let ahead_level = front - if wall_seen { free_side } else { 0.0 };
                let ahead = -sign * self.params.avoid_turn_gain * ahead_level;
                // Rounding a convex corner, what the sensors see ahead on the
                // wall side is the corner's next face or a doorway's far
                // jamb, not a wall to turn away from: the manoeuvre alone
                // steers (the escape guards against contact).
                let mut omega = rounding.unwrap_or_else(|| {
                    self.avoid_turn_rate * (keep + ahead).clamp(-1.0, 1.0) + tracked.unwrap_or(0.0)
                });
                // Stopped by what is ahead (the speed limit): the laws may
                // cancel or flip from frame to frame (the wall seen on one
                // frame, not on the next), a deadlock in which a Nomad past
                // a desk's end, the room's wall ahead on its free side, sat
                // for hours. Turn on the spot and keep turning the same way
                // until the robot can move: towards the wall side when what
                // stops it is on the free side (round the end into the
                // passage), else away from it (a corner ahead).
                if speed_limit <= BLOCKED_SPEED_FRACTION * self.cruise_speed {
                    let turn = *self.blocked_turn.get_or_insert(if free_side > wall_ahead {
                        sign
                    } else {
                        -sign
                    });
                    omega = turn * omega.abs().max(0.5 * self.avoid_turn_rate);
                } else {
                    self.blocked_turn = None;
                }
                // Every decision's terms, for tracing why the robot turned
                // where it did (a doorway it turned back from, a corner it
                // cut): `cogmap_actors::motion=trace` in `[log] filter`.
                tracing::trace!(
                    pose_mm = ?((pose.x * 1000.0).round(), (pose.y * 1000.0).round()),
                    heading_deg = (pose.theta.to_degrees() * 10.0).round() / 10.0,
                    seen,
                    seen_ahead,
                    tracked_wall = ?wall.map(|w| (w.distance, w.angle.to_degrees(), w.points)),
                    rounding = ?rounding,
                    keep,
                    ahead,
                    free_side,
                    wall_ahead,
                    speed_limit,
                    blocked_turn = ?self.blocked_turn,
                    omega,
                    "wall-following decision"
                );
                Decision {
                    cmd: self.clamp(speed_limit, omega),
                    activity: Activity::FollowingWall,
                }
            }
            MotionGoal::Stop => still(Activity::Stopped),
        }
    }
}

/// Why the motion actor ended.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    /// The driver actor failed a command or is gone.
    #[error("motion could not command the robot: {0}")]
    Driver(#[from] HandleError),
    /// The frame broadcast closed: sensor-poll's sender is gone for good.
    #[error("the sensor frame channel closed")]
    FramesClosed,
}

/// The channel ends the motion actor works with. The supervisor keeps the
/// originals and hands every generation the same ends (a fresh broadcast
/// subscription, the shared goal receiver), so a restart loses no wiring.
#[derive(Debug)]
pub struct MotionEndpoints {
    /// Sensor frames from sensor-poll.
    pub frames: broadcast::Receiver<SensorFrame>,
    /// Goals from explore / boundary-follow; locked for the generation's lifetime.
    pub goals: Arc<Mutex<mpsc::Receiver<MotionGoal>>>,
    /// Where velocity commands go.
    pub driver: DriverHandle,
}

/// The motion actor's async shell: runs `controller` until `cancel` fires or
/// the driver fails. Commands once per `control_period`.
pub async fn run(
    mut controller: ReactiveController,
    control_period: Duration,
    endpoints: MotionEndpoints,
    cancel: CancellationToken,
) -> Result<(), MotionError> {
    let MotionEndpoints {
        frames,
        goals,
        driver,
    } = endpoints;
    // Start from the next frame: whatever queued up while this generation
    // waited out its backoff is history, not input.
    let mut frames = frames.resubscribe();
    let mut goals = goals.lock_owned().await;
    let start = tokio::time::Instant::now();
    // Decide on every frame, at once (the frame-to-command latency is the
    // controller's run time, not a tick's phase); the ticks only decide when
    // no frame came for one and a half control periods (the deadman, and a
    // motion rate above the poll rate), each frame pushing the next tick
    // that far out.
    let mut ticks = tokio::time::interval_at(start + control_period, control_period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut goals_open = true;
    let mut last_activity: Option<Activity> = None;
    tracing::info!(
        deadline_ms = controller.deadline().as_millis() as u64,
        "motion started"
    );
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => return Ok(()),
            frame = frames.recv() => match frame {
                Ok(frame) => {
                    controller.on_frame(start.elapsed(), frame);
                    act(&mut controller, start.elapsed(), &mut last_activity, &driver).await?;
                    // The next frame is due a period from now, a little
                    // after the tick would be (sensor-poll reads the driver
                    // first): the tick waits half a period more, so frames
                    // that keep coming are decided on exactly once.
                    ticks.reset_at(tokio::time::Instant::now() + control_period + control_period / 2);
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "motion lagged behind the sensor frames");
                }
                Err(broadcast::error::RecvError::Closed) => return Err(MotionError::FramesClosed),
            },
            goal = goals.recv(), if goals_open => match goal {
                Some(goal) => {
                    tracing::debug!(?goal, "new motion goal");
                    controller.on_goal(start.elapsed(), goal);
                }
                // Every goal sender is gone; wander on with the current goal.
                None => goals_open = false,
            },
            _ = ticks.tick() => {
                act(&mut controller, start.elapsed(), &mut last_activity, &driver).await?;
            }
        }
    }
}

/// One decision at `now`, sent to the driver: the command, or the deadman's
/// stop (once, when a generation that was driving loses its inputs).
async fn act(
    controller: &mut ReactiveController,
    now: Duration,
    last_activity: &mut Option<Activity>,
    driver: &DriverHandle,
) -> Result<(), MotionError> {
    let decision = controller.decide(now);
    let previous = last_activity.replace(decision.activity);
    if previous != Some(decision.activity) {
        tracing::debug!(activity = ?decision.activity, "motion activity");
    }
    if decision.activity.is_deadman() {
        // Before its first frame a generation has not moved the robot (the
        // supervisor stopped it before restarting us): nothing to stop.
        let was_driving = previous.is_some_and(|a| !a.is_deadman());
        if was_driving {
            tracing::warn!(activity = ?decision.activity, "motion deadman: stopping the robot");
            driver.stop(StopReason::Deadman).await?;
        }
    } else {
        driver.command(decision.cmd).await?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::Pose;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("the khepera preset loads")
    }

    const PERIOD: Duration = Duration::from_millis(100);

    fn frame(readings: [f64; 8]) -> SensorFrame {
        SensorFrame {
            t: Duration::ZERO,
            odometry: Pose::default(),
            readings: readings.to_vec(),
            bumps: vec![],
        }
    }

    fn at(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    const FLOOR: f64 = 80.0;

    #[test]
    fn contact_is_a_bump_or_a_reading_at_the_escape_level() {
        let k = khepera();
        let params = MotionSection::default();
        let sense = ContactSense::new(&k, &params);
        assert!(!sense.touching(&frame([FLOOR; 8])));
        // Khepera IR: react 125 counts, contact 1000; the escape level 0.85
        // is 125·8^0.85 ≈ 732 counts, on any sensor (a rear one too).
        let level = 125.0 * 8f64.powf(params.escape_activation);
        let mut readings = [FLOOR; 8];
        readings[7] = level - 5.0;
        assert!(!sense.touching(&frame(readings)));
        readings[7] = level + 5.0;
        assert!(sense.touching(&frame(readings)));
        let mut bumped = frame([FLOOR; 8]);
        bumped.bumps = vec![false, true];
        assert!(sense.touching(&bumped));
    }

    fn controller() -> ReactiveController {
        ReactiveController::new(&khepera(), &MotionSection::default(), PERIOD)
    }

    #[test]
    fn ir_levels_come_from_the_model_response_table() {
        let k = khepera();
        // Khepera: range 10 cm; react at 6 cm (125 counts), contact at 1 cm (1000).
        let ResponseScale::IrCounts { react, contact } = ir_scale(&k.ir, &MotionSection::default())
        else {
            panic!("an IR scale for IR sensors");
        };
        assert!((react - 125.0).abs() < 1e-9, "{react}");
        assert!((contact - 1000.0).abs() < 1e-9, "{contact}");
        assert!((k.ir.response_at(0.015) - 725.0).abs() < 1e-9);
        assert_eq!(k.ir.response_at(0.5), k.ir.noise_floor);
        assert_eq!(k.ir.response_at(0.001), 1023.0);
    }

    #[test]
    fn wanders_straight_at_cruise_speed_in_the_open() {
        let mut c = controller();
        c.on_frame(at(0), frame([FLOOR; 8]));
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::Wandering);
        assert!(
            (d.cmd.v - 0.05).abs() < 1e-12,
            "cruise = 0.5 × 0.1 m/s, got {}",
            d.cmd.v
        );
        assert_eq!(d.cmd.omega, 0.0);
    }

    #[test]
    fn turns_away_from_an_obstacle_on_the_left_and_on_the_right() {
        let mut c = controller();
        let mut left = [FLOOR; 8];
        left[0] = 400.0; // sensor 0 faces +90°: something close on the left
        left[1] = 300.0;
        c.on_frame(at(0), frame(left));
        let d = c.decide(at(0));
        assert!(
            d.cmd.omega < -0.1,
            "must turn right (clockwise), got {}",
            d.cmd.omega
        );

        let mut c = controller();
        let mut right = [FLOOR; 8];
        right[5] = 400.0;
        right[4] = 300.0;
        c.on_frame(at(0), frame(right));
        let d = c.decide(at(0));
        assert!(d.cmd.omega > 0.1, "must turn left, got {}", d.cmd.omega);
    }

    #[test]
    fn slows_down_for_an_obstacle_ahead_and_turns_anyway() {
        let mut c = controller();
        let mut ahead = [FLOOR; 8];
        ahead[2] = 300.0;
        ahead[3] = 300.0;
        c.on_frame(at(0), frame(ahead));
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::Wandering);
        assert!(d.cmd.v < 0.05 * 0.6, "must slow down, got {}", d.cmd.v);
        assert!(
            d.cmd.omega.abs() > 0.5,
            "must turn to get clear, got {}",
            d.cmd.omega
        );
    }

    #[test]
    fn sonar_reacts_to_short_ranges_not_long_ones() {
        let nomad = RobotModel::resolve("nomad200").expect("the nomad200 preset loads");
        let mut c = ReactiveController::new(&nomad, &MotionSection::default(), PERIOD);
        let n = nomad.sensors.len();
        let mut readings = vec![6.5; n];
        c.on_frame(
            at(0),
            SensorFrame {
                readings: readings.clone(),
                ..frame([0.0; 8])
            },
        );
        let open = c.decide(at(0));
        assert_eq!(open.cmd.omega, 0.0);
        assert!((open.cmd.v - 0.25).abs() < 1e-12);
        // Sonar 4 faces +90° (16 evenly spaced): a wall 0.5 m to the left.
        readings[4] = 0.5;
        readings[3] = 0.6;
        readings[5] = 0.6;
        c.on_frame(
            at(10),
            SensorFrame {
                readings,
                ..frame([0.0; 8])
            },
        );
        let d = c.decide(at(10));
        assert!(d.cmd.omega < -0.05, "must turn right, got {}", d.cmd.omega);
    }

    #[test]
    fn a_bump_starts_an_escape_that_ends_after_its_duration() {
        let mut c = controller();
        c.on_frame(
            at(0),
            SensorFrame {
                bumps: vec![true],
                ..frame([FLOOR; 8])
            },
        );
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::Escaping);
        // Nothing ahead: turn on the spot (a round body cannot hit anything so).
        assert_eq!(d.cmd.v, 0.0);
        assert!(d.cmd.omega.abs() > 1.0);
        c.on_frame(at(500), frame([FLOOR; 8]));
        assert_eq!(c.decide(at(500)).activity, Activity::Escaping);
        c.on_frame(at(900), frame([FLOOR; 8]));
        assert_eq!(c.decide(at(900)).activity, Activity::Wandering);
    }

    #[test]
    fn a_nomad_escapes_away_from_the_bump_switches_pressed() {
        // A round body turning on the spot against a corner behind it
        // stays pressed against it: the escape drives off a contact behind,
        // backs off one ahead, and turns away from one beside.
        let nomad = RobotModel::resolve("nomad200").expect("the nomad200 preset loads");
        let bumpers: Vec<f64> = nomad
            .sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Bump)
            .map(|s| s.heading_deg)
            .collect();
        let escape_with = |pressed_deg: f64| {
            let mut c = ReactiveController::new(&nomad, &MotionSection::default(), PERIOD);
            let bumps = bumpers
                .iter()
                .map(|h| normalize_angle((h - pressed_deg).to_radians()).abs() < 0.01)
                .collect::<Vec<_>>();
            assert_eq!(bumps.iter().filter(|b| **b).count(), 1, "{pressed_deg}°");
            c.on_frame(
                at(0),
                SensorFrame {
                    readings: vec![6.5; nomad.sensors.len() - bumpers.len()],
                    bumps,
                    ..frame([0.0; 8])
                },
            );
            c.decide(at(0))
        };
        let behind = escape_with(180.0);
        assert_eq!(behind.activity, Activity::Escaping);
        assert!(
            behind.cmd.v > 0.0,
            "drives off a contact behind: {behind:?}"
        );
        let ahead = escape_with(0.0);
        assert!(ahead.cmd.v < 0.0, "backs off a contact ahead: {ahead:?}");
        let left = escape_with(90.0);
        assert!(
            left.cmd.omega < 0.0,
            "turns right, away from the left: {left:?}"
        );
        let right = escape_with(-90.0);
        assert!(
            right.cmd.omega > 0.0,
            "turns left, away from the right: {right:?}"
        );
    }

    #[test]
    fn a_wall_follower_stopped_by_what_is_ahead_turns_one_way_until_it_can_move() {
        // Khepera IR: 125 counts react, 1000 contact; 595 reads 0.75, which
        // stops the robot (speed limit 1 − 1.5 × 0.75 < 0) short of an escape.
        const STOPPING: f64 = 595.0;
        let mut c = controller();
        c.on_goal(
            at(0),
            MotionGoal::FollowWall {
                side: WallSide::Left,
            },
        );
        let mut decide = |t: u64, readings: [f64; 8]| {
            c.on_frame(at(t), frame(readings));
            c.decide(at(t))
        };
        // Something ahead-right (the free side), nothing on the left: round
        // towards the wall side, on the spot.
        let mut free_side = [FLOOR; 8];
        free_side[4] = STOPPING;
        let first = decide(0, free_side);
        assert_eq!(first.activity, Activity::FollowingWall);
        assert_eq!(first.cmd.v, 0.0, "{first:?}");
        assert!(first.cmd.omega > 0.0, "turns left: {first:?}");
        // Still stopped, now by what is dead ahead (which alone would turn
        // it right): it keeps turning the way it began.
        let mut dead_ahead = [FLOOR; 8];
        dead_ahead[2] = STOPPING;
        dead_ahead[3] = STOPPING;
        let held = decide(100, dead_ahead);
        assert_eq!(held.cmd.v, 0.0, "{held:?}");
        assert!(held.cmd.omega > 0.0, "keeps turning left: {held:?}");
        // Once it could move, the next stop chooses afresh.
        let free = decide(200, [FLOOR; 8]);
        assert!(free.cmd.v > 0.0, "{free:?}");
        let fresh = decide(300, dead_ahead);
        assert_eq!(fresh.cmd.v, 0.0, "{fresh:?}");
        assert!(
            fresh.cmd.omega < 0.0,
            "a corner ahead: turns right, away from the wall: {fresh:?}"
        );
    }

    #[test]
    fn wheels_that_stop_turning_start_an_escape_that_backs_off() {
        // A Khepera held by a thin wall's end its beams miss: every
        // reading at the floor, cruise commanded, the odometry still.
        let mut c = controller();
        let mut t = 0;
        let mut decisions = vec![];
        while t <= 3000 {
            c.on_frame(at(t), frame([FLOOR; 8]));
            decisions.push(c.decide(at(t)));
            t += 100;
        }
        let first = decisions
            .iter()
            .position(|d| d.activity == Activity::Escaping)
            .expect("a stall is noticed");
        // One body radius (27 mm) at cruise (0.05 m/s): about half a second.
        assert!((5..=7).contains(&first), "noticed after {first} periods");
        assert!(decisions[first].cmd.v < 0.0, "{:?}", decisions[first]);
        assert!(decisions[..first]
            .iter()
            .all(|d| d.activity == Activity::Wandering));
        // A robot that moves as commanded is never taken for held.
        let mut c = controller();
        for k in 0..=30u64 {
            let x = 0.005 * k as f64;
            let mut f = frame([FLOOR; 8]);
            f.odometry.x = x;
            c.on_frame(at(100 * k), f);
            assert_eq!(
                c.decide(at(100 * k)).activity,
                Activity::Wandering,
                "at {x}"
            );
        }
    }

    #[test]
    fn nearly_touching_ahead_backs_off_while_turning() {
        let mut c = controller();
        let mut touching = [FLOOR; 8];
        touching[2] = 1000.0;
        touching[3] = 950.0;
        c.on_frame(at(0), frame(touching));
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::Escaping);
        assert!(d.cmd.v < 0.0, "backs off, got {}", d.cmd.v);
        assert!(d.cmd.omega.abs() > 1.0);
        // Unless something is right behind too.
        touching[6] = 900.0;
        touching[7] = 900.0;
        c.on_frame(at(100), frame(touching));
        assert_eq!(c.decide(at(100)).cmd.v, 0.0);
    }

    #[test]
    fn a_reverse_velocity_goal_holds_when_something_is_behind() {
        let mut c = controller();
        let back = VelocityCmd {
            v: -0.03,
            omega: 0.0,
        };
        c.on_goal(at(0), MotionGoal::Velocity(back));
        c.on_frame(at(0), frame([FLOOR; 8]));
        assert_eq!(c.decide(at(0)).cmd, back);
        let mut behind = [FLOOR; 8];
        behind[6] = 700.0;
        behind[7] = 700.0;
        c.on_frame(at(100), frame(behind));
        assert_eq!(c.decide(at(100)).cmd.v, 0.0);
    }

    #[test]
    fn deadman_stops_when_frames_go_stale() {
        let mut c = controller();
        // No frame yet: stand still.
        assert_eq!(c.decide(at(0)).activity, Activity::DeadmanStaleFrame);
        c.on_frame(at(1000), frame([FLOOR; 8]));
        let fresh = c.decide(at(1300));
        assert_eq!(
            fresh.activity,
            Activity::Wandering,
            "3 periods = 300 ms is still fresh"
        );
        assert!(fresh.cmd.v > 0.0);
        let stale = c.decide(at(1301));
        assert_eq!(stale.activity, Activity::DeadmanStaleFrame);
        assert_eq!(stale.cmd, VelocityCmd::STOP);
        // A fresh frame revives it.
        c.on_frame(at(1400), frame([FLOOR; 8]));
        assert_eq!(c.decide(at(1400)).activity, Activity::Wandering);
    }

    /// Something on the left makes avoidance turn right: a held velocity
    /// that drives gets that turn added, but a held turn on the spot (the
    /// modeller facing the obstacle it saw) is kept as it is.
    #[test]
    fn a_held_turn_on_the_spot_is_not_cancelled_by_avoidance() {
        let mut left = [FLOOR; 8];
        left[0] = 400.0;
        left[1] = 300.0;
        let held = |cmd: VelocityCmd| {
            let mut c = controller();
            c.on_goal(at(0), MotionGoal::Velocity(cmd));
            c.on_frame(at(0), frame(left));
            c.decide(at(0))
        };
        let turn = VelocityCmd { v: 0.0, omega: 0.5 };
        let d = held(turn);
        assert_eq!(d.activity, Activity::HoldingVelocity);
        assert_eq!(d.cmd, turn);
        let drive = held(VelocityCmd {
            v: 0.03,
            omega: 0.5,
        });
        assert!(
            drive.cmd.omega < 0.5 - 0.1,
            "avoidance turns it right: {drive:?}"
        );
    }

    #[test]
    fn deadman_stops_a_held_velocity_that_is_not_refreshed() {
        let mut c = controller();
        let cmd = VelocityCmd {
            v: 0.03,
            omega: 0.2,
        };
        c.on_goal(at(0), MotionGoal::Velocity(cmd));
        c.on_frame(at(0), frame([FLOOR; 8]));
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::HoldingVelocity);
        assert_eq!(d.cmd, cmd);
        // Frames keep coming, the goal does not.
        c.on_frame(at(350), frame([FLOOR; 8]));
        let d = c.decide(at(350));
        assert_eq!(d.activity, Activity::DeadmanStaleGoal);
        assert_eq!(d.cmd, VelocityCmd::STOP);
        c.on_goal(at(400), MotionGoal::Velocity(cmd));
        assert_eq!(c.decide(at(400)).cmd, cmd);
    }

    #[test]
    fn drives_to_waypoints_and_stops_at_the_last() {
        let mut c = controller();
        c.on_goal(at(0), MotionGoal::Waypoints(vec![(0.0, 0.2), (0.3, 0.2)]));
        c.on_frame(at(0), frame([FLOOR; 8]));
        // The first point is 90° to the left: turn left, do not drive forward.
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::FollowingWaypoints);
        assert!(d.cmd.omega > 1.0);
        assert!(d.cmd.v.abs() < 1e-9);
        // At the first point facing +x: the second point is straight ahead.
        c.on_frame(
            at(100),
            SensorFrame {
                odometry: Pose::new(0.0, 0.2, 0.0),
                ..frame([FLOOR; 8])
            },
        );
        let d = c.decide(at(100));
        assert!((d.cmd.v - 0.05).abs() < 1e-9 && d.cmd.omega.abs() < 1e-9);
        assert_eq!(c.goal(), &MotionGoal::Waypoints(vec![(0.3, 0.2)]));
        c.on_frame(
            at(200),
            SensorFrame {
                odometry: Pose::new(0.295, 0.2, 0.0),
                ..frame([FLOOR; 8])
            },
        );
        let d = c.decide(at(200));
        assert_eq!(d.activity, Activity::Arrived);
        assert_eq!(d.cmd, VelocityCmd::STOP);
    }

    #[test]
    fn follows_a_wall_by_keeping_its_side_activation() {
        let mut c = controller();
        c.on_goal(
            at(0),
            MotionGoal::FollowWall {
                side: WallSide::Left,
            },
        );
        let mut close = [FLOOR; 8];
        close[0] = 600.0;
        c.on_frame(at(0), frame(close));
        assert!(
            c.decide(at(0)).cmd.omega < 0.0,
            "too close on the left: turn right"
        );
        c.on_frame(at(100), frame([FLOOR; 8]));
        let d = c.decide(at(100));
        assert_eq!(d.activity, Activity::FollowingWall);
        assert!(d.cmd.omega > 0.0, "lost the wall: curve left towards it");
    }

    /// The pure loop over the simulator core, with the worst latency the
    /// actors can see (each decision uses the frame of the period before).
    /// Ground truth is read here only to judge the result.
    #[test]
    fn following_a_wall_turns_away_from_a_wall_ahead_but_not_into_something_on_the_free_side() {
        let follow_left = || {
            let mut c = controller();
            c.on_goal(
                at(0),
                MotionGoal::FollowWall {
                    side: WallSide::Left,
                },
            );
            c
        };
        // The left wall at the kept level: 288 counts ≈ activation 0.4.
        let mut beside = [FLOOR; 8];
        beside[0] = 288.0;

        // Something ahead-right only (sensor 4 looks at −45°): turning away
        // from the wall (right) would drive into it; hold the heading, slowly.
        let mut c = follow_left();
        let mut passage = beside;
        passage[4] = 300.0;
        c.on_frame(at(0), frame(passage));
        let d = c.decide(at(0));
        assert_eq!(d.activity, Activity::FollowingWall);
        assert!(
            d.cmd.omega.abs() < 0.2,
            "must not turn into it, got {}",
            d.cmd.omega
        );
        assert!(d.cmd.v < 0.02, "must slow down for it, got {}", d.cmd.v);

        // A wall straight ahead (both front sensors): turn right, hard.
        let mut c = follow_left();
        let mut corner = beside;
        corner[2] = 300.0;
        corner[3] = 300.0;
        c.on_frame(at(0), frame(corner));
        let d = c.decide(at(0));
        assert!(
            d.cmd.omega < -1.0,
            "inner corner: turn right, got {}",
            d.cmd.omega
        );
    }

    /// The Nomad 200 with wall tracking on.
    fn tracking_nomad() -> (RobotModel, MotionSection) {
        let nomad = RobotModel::resolve("nomad200").expect("the nomad200 preset loads");
        let section = MotionSection {
            wall_tracking: Some(true),
            ..MotionSection::default()
        };
        (nomad, section)
    }

    /// A fresh controller following the wall on `side`, given one frame of
    /// `readings` (no bump pressed).
    fn wall_follower_with_frame(
        model: &RobotModel,
        section: &MotionSection,
        side: WallSide,
        readings: Vec<f64>,
    ) -> ReactiveController {
        let bumps = model
            .sensors
            .iter()
            .filter(|s| s.kind == SensorKind::Bump)
            .map(|_| false)
            .collect();
        let mut c = ReactiveController::new(model, section, PERIOD);
        c.on_goal(at(0), MotionGoal::FollowWall { side });
        c.on_frame(
            at(0),
            SensorFrame {
                t: Duration::ZERO,
                odometry: Pose::default(),
                readings,
                bumps,
            },
        );
        c
    }

    /// A fresh controller's first decision following the wall on `side`,
    /// from one frame of `readings` (no bump pressed).
    fn first_wall_following_decision(
        model: &RobotModel,
        section: &MotionSection,
        side: WallSide,
        readings: Vec<f64>,
    ) -> Decision {
        wall_follower_with_frame(model, section, side, readings).decide(at(0))
    }

    #[test]
    fn a_nomad_follows_a_wall_its_forward_sonars_see_beside_it() {
        // Sonar cones echo off the side wall: on the Nomad the −45° and
        // −67.5° sonars read it nearly as near as the −90° one. That is the
        // wall beside, not something ahead: keep the heading, do not turn
        // away from it; and a wall slightly too far is approached.
        let (nomad, section) = tracking_nomad();
        let keep = stand_off(&nomad, &section, WallSide::Right).expect("a stand-off");
        let decide_at = |distance: f64| {
            let readings = crate::wall_tracker::readings_for_wall(&nomad, (0.0, -distance), 0.0);
            first_wall_following_decision(&nomad, &section, WallSide::Right, readings)
        };
        let on_line = decide_at(keep);
        assert_eq!(on_line.activity, Activity::FollowingWall);
        assert!(
            on_line.cmd.omega.abs() < 0.05,
            "keeps its heading along the wall, got {}",
            on_line.cmd.omega
        );
        assert!(
            on_line.cmd.v > 0.03,
            "drives on along the wall, got {}",
            on_line.cmd.v
        );
        let far = decide_at(keep + 0.1);
        assert!(
            far.cmd.omega < 0.0 && far.cmd.omega > -0.3,
            "a slight turn towards the wall on the right, got {}",
            far.cmd.omega
        );
    }

    #[test]
    fn a_nomad_does_not_turn_away_from_a_wall_only_its_rear_sensors_see() {
        // Rounding a doorway's jamb, the jamb it has passed is seen only by
        // the Nomad's rear-left sensors (112.5°–157.5°), near. Turning away
        // from the wall side for it spun the robot on the spot, back out of
        // the doorway; a wall beside and ahead still turns it away.
        let (nomad, section) = tracking_nomad();
        let ranged: Vec<_> = nomad
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .collect();
        let decide_with = |seen_by: &dyn Fn(f64) -> bool, behind: bool| {
            let far = crate::wall_tracker::readings_for_wall(&nomad, (0.0, 50.0), 0.0);
            // Across the robot's path behind it, or beside it: a wall
            // no two sensors range as a line along the robot.
            let near = if behind {
                crate::wall_tracker::readings_for_wall(
                    &nomad,
                    (-0.30, 0.0),
                    std::f64::consts::FRAC_PI_2,
                )
            } else {
                crate::wall_tracker::readings_for_wall(&nomad, (0.0, 0.30), 0.0)
            };
            let readings = ranged
                .iter()
                .zip(far.iter().zip(&near))
                .map(|(s, (&f, &n))| if seen_by(s.heading_deg) { n } else { f })
                .collect();
            first_wall_following_decision(&nomad, &section, WallSide::Left, readings)
        };
        let rear_left = |h: f64| {
            let (sin, cos) = h.to_radians().sin_cos();
            sin > 0.5 && cos < -0.1
        };
        let behind = decide_with(&rear_left, true);
        assert_eq!(behind.activity, Activity::FollowingWall);
        assert!(
            behind.cmd.omega > -0.05,
            "no turn away from what lies behind, got {}",
            behind.cmd.omega
        );
        let beside = decide_with(
            &|h: f64| {
                let (sin, cos) = h.to_radians().sin_cos();
                sin > 0.5 && cos > -0.1 && cos < 0.5
            },
            false,
        );
        assert!(
            beside.cmd.omega < -0.1,
            "too close beside: turns away, got {}",
            beside.cmd.omega
        );
    }

    #[test]
    fn a_rounding_is_ended_by_what_lies_on_its_circle_not_by_a_far_jamb() {
        // A Nomad rounds a corner on its right at the stand-off. A wall
        // across its path half a metre ahead lies where its body would
        // sweep; one a doorway's width (1.2 m) on, the far jamb, does not.
        let (nomad, section) = tracking_nomad();
        let keep = stand_off(&nomad, &section, WallSide::Right).expect("a stand-off");
        let ahead_at =
            |distance: f64| {
                let readings = crate::wall_tracker::readings_for_wall(
                    &nomad,
                    (distance, 0.0),
                    std::f64::consts::FRAC_PI_2,
                );
                wall_follower_with_frame(&nomad, &section, WallSide::Right, readings)
                    .blocks_rounding((0.0, -keep), keep, Pose::default())
            };
        assert!(ahead_at(0.5), "a wall on the circle ends the rounding");
        assert!(!ahead_at(1.2), "the far jamb does not");
    }

    /// What the shell asked of a stand-in driver actor, with paused-clock times.
    #[derive(Debug, PartialEq)]
    enum Call {
        Command(VelocityCmd),
        Stop(StopReason),
    }

    async fn recording_driver(
        mut requests: mpsc::Receiver<crate::msg::DriverRequest>,
        calls: std::sync::Arc<std::sync::Mutex<Vec<(Duration, Call)>>>,
    ) {
        let start = tokio::time::Instant::now();
        while let Some(request) = requests.recv().await {
            let call = match request {
                crate::msg::DriverRequest::Command(cmd, reply) => {
                    let _ = reply.send(Ok(()));
                    Call::Command(cmd)
                }
                crate::msg::DriverRequest::Stop(reason, reply) => {
                    let _ = reply.send(Ok(()));
                    Call::Stop(reason)
                }
                crate::msg::DriverRequest::ReadFrame(_) => continue,
            };
            calls.lock().expect("lock").push((start.elapsed(), call));
        }
    }

    #[tokio::test(start_paused = true)]
    async fn the_shell_commands_on_each_frame_and_its_deadman_stops_once_when_frames_stop() {
        let (driver_tx, driver_rx) = mpsc::channel(8);
        let calls = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        tokio::spawn(recording_driver(driver_rx, calls.clone()));
        let (frames_tx, frames_rx) = broadcast::channel(4);
        let (_goals_tx, goals_rx) = mpsc::channel(4);
        let cancel = CancellationToken::new();
        let shell = tokio::spawn(run(
            controller(),
            PERIOD,
            MotionEndpoints {
                frames: frames_rx,
                goals: Arc::new(Mutex::new(goals_rx)),
                driver: DriverHandle::new(driver_tx),
            },
            cancel.clone(),
        ));
        // Frames every 100 ms for 1 s, then none; the odometry moves as
        // commanded (cruise, 0.05 m/s), so no stall is taken for contact.
        tokio::task::yield_now().await;
        for k in 0..10 {
            let mut f = frame([FLOOR; 8]);
            f.odometry.x = 0.005 * k as f64;
            frames_tx.send(f).expect("a subscriber");
            tokio::time::sleep(PERIOD).await;
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
        cancel.cancel();
        shell.await.expect("no panic").expect("a clean exit");
        let calls = calls.lock().expect("lock");
        let commands: Vec<Duration> = calls
            .iter()
            .filter(|(_, c)| matches!(c, Call::Command(cmd) if cmd.v > 0.0))
            .map(|(t, _)| *t)
            .collect();
        // One at each frame (no tick phase between frame and command), then
        // from the ticks, 1.5 periods after the last frame (0.9 s) and a
        // period apart, while it is within the 300 ms deadline.
        let mut expected: Vec<Duration> = (0..10).map(|k| Duration::from_millis(100 * k)).collect();
        expected.extend([1_050, 1_150].map(Duration::from_millis));
        assert_eq!(commands, expected, "{calls:?}");
        let stops: Vec<&(Duration, Call)> = calls
            .iter()
            .filter(|(_, c)| matches!(c, Call::Stop(_)))
            .collect();
        assert_eq!(stops.len(), 1, "{calls:?}");
        assert_eq!(stops[0].1, Call::Stop(StopReason::Deadman));
        // Last frame at 0.9 s; stale after 1.2 s; the tick at 1.25 s stops.
        assert_eq!(stops[0].0, Duration::from_millis(1_250));
        assert_eq!(
            calls.last().map(|(_, c)| c),
            Some(&Call::Stop(StopReason::Deadman))
        );
    }

    #[test]
    fn stop_goal_holds_still_and_commands_stay_within_limits() {
        let mut c = controller();
        c.on_frame(at(0), frame([FLOOR; 8]));
        c.on_goal(
            at(0),
            MotionGoal::Velocity(VelocityCmd {
                v: 5.0,
                omega: -50.0,
            }),
        );
        let d = c.decide(at(0));
        assert_eq!(
            d.cmd,
            VelocityCmd {
                v: 0.1,
                omega: -3.0
            }
        );
        c.on_goal(at(0), MotionGoal::Stop);
        assert_eq!(c.decide(at(0)).cmd, VelocityCmd::STOP);
    }
}
