//! The boundary-follow actor (paper §III-B, §III-C, Fig. 5 step 5): models
//! one obstacle by following its boundary, fitting one straight line per
//! edge, until the outline closes.
//!
//! [`ObstacleModeller`] is the pure core. It is fed every [`SensorFrame`]
//! (raw readings and encoder odometry only — never ground truth) together
//! with the local grid the [`crate::interpret::Interpreter`] integrated from
//! that same frame, and answers with a [`Step`]: a new [`MotionGoal`] for the
//! reactive module, a request to reset the grid, or the final
//! [`ModellingOutcome`]. The episode, in the paper's order:
//!
//! 1. **Approach / choose the side.** Standing still for
//!    [`SETTLE_FRAMES`] frames lets the grid integrate; while the
//!    incoherency's point lies behind the robot's sides it turns on the
//!    spot towards it (a follower started with its obstacle behind drives
//!    away from it); then the side of the
//!    boundary cell nearest to the robot becomes the wall side, and the
//!    reactive module is asked to follow the wall on it
//!    ([`MotionGoal::FollowWall`]). While the grid shows no boundary at all
//!    the robot drives straight ahead (a held [`MotionGoal::Velocity`]) —
//!    the obstacle that started the episode was seen, so it is near.
//! 2. **Seek a line.** While the robot's heading stays within
//!    [`STEADY_HEADING`] of an axis, the sampling window (`sampling_window`
//!    cells along the heading, centred on the robot) is searched across,
//!    towards the wall side, for the boundary cell closest to the robot
//!    (P > 1 − ε); those points of the last [`FIT_FRAMES`] frames are fitted
//!    with the χ² method and tested with [`LineAcceptance`].
//! 3. **Follow to the edge's end on raw sensors.** Once a line is accepted
//!    the grid is no longer read; the reactive module keeps following the
//!    wall, and the edge ends when the heading leaves the line's axis by more
//!    than [`EDGE_END_TURN`] (the wall on that side disappeared, or one
//!    appeared ahead, and the robot turned), or — with wall tracking — when
//!    the wall the side sensors range steps off the line by more than
//!    `max_jog` over the travel a line needs (a step the robot passed
//!    turning less: a cabinet along a corridor wall); the next line is then
//!    bridged where the step began. On every frame along it the
//!    wall the side sensors range ([`WallTracker`]) is that axis-parallel
//!    line, so its direction in the odometry frame measures the heading's
//!    drift, followed with the time constant of map-matching (without it a
//!    lap of the lab's walls ended 4° off). The grid is reset and a new
//!    line is sought. Each line is aligned (d_ε) with the map's lines and
//!    this obstacle's — but not with a thin wall's other face (the line
//!    before the last, parallel and facing the other way; kept at least a
//!    cell off); the corner is where consecutive lines meet, and a
//!    corner far from where the robot ended the previous edge is refused
//!    (the robot drifted to another obstacle: abort rather than a wrong
//!    outline). A new line parallel to the previous one continues it when
//!    within `max_jog` (a detail too small to model); farther, it is joined
//!    to it by a bridging edge: a short edge (a thin obstacle's end, a short
//!    wall between two corners) the robot ran along without a steady
//!    heading, located on the robot's transit path moved by its measured
//!    stand-off towards the wall. With no transit between the two lines the
//!    episode aborts (the robot jumped to another boundary), as it does
//!    when two lines face each other across the robot and it got between
//!    them by a half turn towards the wall side with no wall ahead — not
//!    a dead end's end but a passage it turned round in.
//! 4. **Closing test.** A line that aligns with the *first* line passes the
//!    first test; the next line must then align with the *second* one, and
//!    the outline is closed: [`polygon_from_lines`] builds it. Otherwise the
//!    trace goes on. A candidate that only came within reach of the first
//!    line (a wall beside it) gives way to the first line itself met after
//!    it, the edge between them bridged. The closed outline is accepted
//!    only if the robot's own odometry path lies on one side of it (but
//!    for a swing across shorter than a line) and near its boundary (it was following that boundary;
//!    an outline chained across several obstacles fails this). Budgets on
//!    time, lines, travel, travel without a line, travel without any
//!    boundary in the window and travel over ground the trace has covered
//!    ([`MAX_STALE_LAPS`]) give [`ModellingOutcome::Aborted`].
//!
//! The same loop models an obstacle (robot outside) and an enclosing wall
//! (robot inside); the side the path ran on goes with the outline, and
//! map-update classifies by it (by the latest pose,
//! `BoundaryKind::classify`, only without one).
//!
//! [`run`] is the thin async shell: it runs only while the mode is
//! [`Mode::ModellingObstacle`], owns an [`crate::interpret::Interpreter`] (see
//! that module for why interpret is not a separate actor), and sends goals to
//! motion and the outcome to the supervisor/map-update.

use std::collections::VecDeque;
use std::time::Duration;

use cogmap_config::geom::normalize_angle;
use cogmap_config::schema::{MapSection, MotionSection};
use cogmap_config::{Pose, RobotModel};
use tokio::sync::{broadcast, mpsc, watch};
use tokio_util::sync::CancellationToken;

use crate::interpret::{InterpretError, Interpreter};
use crate::map::lines::{align, corner, fit_boundary, polygon_from_lines};
use crate::map::{AxisLine, BoundaryKind, LineAcceptance, Orientation, Point, RectilinearPolygon};
use crate::msg::{
    AbortReason, MapSnapshot, Mode, ModeReceiver, ModellingOutcome, MotionGoal, ObstacleModelled,
    PoseCorrection, SensorFrame, VelocityCmd, WallSide,
};
use crate::neural::grid::OccupancyGrid;
use crate::wall_tracker::{fit_wall_run, WallFrame, WallTracker};

/// Boundary points are only taken while the heading is within this angle of
/// an axis (radians): the world is orthogonal, so a robot following an edge
/// runs parallel to an axis, and one turning around a corner sees two edges.
pub const STEADY_HEADING: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// The edge is over when the heading has left the line's axis by more than
/// this (radians): the reactive module turned the robot around a corner.
/// Large enough that wall-following oscillations along one edge do not count.
pub const EDGE_END_TURN: f64 = 50.0 * std::f64::consts::PI / 180.0;

/// A wall fitted beside the robot along an accepted line is taken for that
/// line only within this of its axis (10°, as map-matching's heading).
pub const MAX_WALL_HEADING_RESIDUAL: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// An edge's wall fits register the heading only after this many frames
/// of them, and only if their residuals scatter by at most
/// [`MAX_WALL_HEADING_SPREAD`] (standard deviation): sensors whose response
/// is flat at the stand-off (a low-sensitivity Khepera ranges a wall to
/// a centimetre) fit walls too poorly to tell drift from noise, and the
/// edge's path measures it instead.
pub const MIN_WALL_HEADING_SAMPLES: usize = 10;

/// The wall points that measure the heading are the last this many body
/// radii of the edge's travel: long enough that a range quantum tilts the
/// line by a fraction of a degree, short against the drift's growth.
pub const HEADING_WINDOW_BODY_RADII: f64 = 16.0;

/// ... and they measure it once they span this many body radii (a
/// diameter on either side of the robot's sensors).
pub const HEADING_MIN_BASELINE_BODY_RADII: f64 = 4.0;

/// See [`MIN_WALL_HEADING_SAMPLES`]: half the gate (5°; residuals spread evenly over the gate, pure noise, scatter by 5.8°).
pub const MAX_WALL_HEADING_SPREAD: f64 = MAX_WALL_HEADING_RESIDUAL / 2.0;

/// How many recent frames' sampling windows are fitted together: one window
/// alone holds `sampling_window` points; a few frames of motion spread them
/// along the edge and outvote one badly integrated frame.
pub const FIT_FRAMES: usize = 4;

/// A sensor whose cone lies within this of the heading looks ahead: the
/// steady heading, so the Khepera's and the Nomad's forward sensors do,
/// and not the Nomad's IR at 22.5°, which ranges the followed wall itself
/// once the follower yaws towards it.
pub const AHEAD_CONE: f64 = STEADY_HEADING;

/// Frames standing still at the start, for the grid to integrate before the
/// wall side is chosen.
pub const SETTLE_FRAMES: usize = 5;

/// How far across the sampling window is searched, in body radii (capped by
/// half the local grid): far enough for the distance wall following keeps,
/// not so far that a second, farther boundary (a room wall behind the
/// obstacle, for the Nomad's 3.6 m grid) is taken for this one.
pub const REACH_BODY_RADII: f64 = 4.0;

/// Lines an outline may have before modelling gives up.
const MAX_LINES: usize = 128;

/// Edges of three grid widths each the travel budget allows: a room's
/// walls with the obstacles against them have a few dozen.
const BUDGET_EDGES: f64 = 64.0;

/// Stand-off samples kept (frames of `Following`): enough for a stable
/// median over a few edges.
const STAND_OFF_SAMPLES: usize = 256;

/// Path points (frames) over which the way the robot travels along a line
/// is taken, for which way the line's face looks: about a second, a few
/// centimetres along a Khepera's wall, past the wobble of a turn.
const FACE_FRAMES: usize = 10;

/// March step across the sampling window, as a fraction of a grid cell:
/// finer than a cell so the first boundary cell is found at its near edge.
const MARCH_STEP_CELLS: f64 = 0.25;

/// What the modeller needs to know, from the robot model and `[map]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModellerParams {
    /// A grid cell is a boundary cell when P(occ) > 1 − epsilon (`[map] epsilon`).
    pub epsilon: f64,
    /// Cells along the heading searched for boundary points (`[map] sampling_window`).
    pub sampling_window: usize,
    /// σ of one boundary point in the χ² fit, metres (`[map] point_sigma`).
    pub point_sigma: f64,
    /// When a fit becomes a line (`[map]` min_line_points, min_goodness, max_slope).
    pub acceptance: LineAcceptance,
    /// Lines closer than this are merged (`[map] d_epsilon`).
    pub d_epsilon: f64,
    /// Side of a local-grid cell, metres (robot model).
    pub cell_size: f64,
    /// How far across from the robot's centre the window is searched
    /// ([`REACH_BODY_RADII`], at most half the local grid: nothing beyond it
    /// is interpreted).
    pub reach: f64,
    /// Forward speed while approaching an obstacle not yet in the grid, m/s
    /// (the `[motion]` cruise speed).
    pub approach_speed: f64,
    /// Turn rate while turning to face the incoherency, rad/s (the
    /// `[motion]` turn rate).
    pub approach_turn_rate: f64,
    /// The side kept on the wall when the grid shows nothing at the start.
    pub default_side: WallSide,
    /// A corner farther than this from where the robot ended the previous
    /// edge is refused (metres): the new line belongs to another boundary
    /// (the robot drifted from one obstacle to the next). The robot turns
    /// within about its following distance of a real corner, a concave one
    /// seen ahead a little farther: `reach` plus two body diameters.
    pub max_corner_distance: f64,
    /// A new line parallel to the previous one and at most this far from
    /// it (metres) continues the previous edge: a step that small is a
    /// detail the map does not model (the paper's "small protuberances"),
    /// or the same edge re-fitted after the heading wobbled. One body radius.
    pub max_jog: f64,
    /// Modelling gives up after this much travel (metres of odometry):
    /// the budget that scales with the boundary, whatever the speed the
    /// follower manages along it.
    pub max_travel: f64,
    /// Modelling gives up after this much frame time: the backstop for a
    /// robot that does not get round (held in a corner, slowed to a crawl).
    pub max_duration: Duration,
    /// Modelling gives up after this many lines without closing.
    pub max_lines: usize,
    /// Travel (metres) while seeking a line, without accepting one, before
    /// giving up: `NoLine` if boundary cells were seen, `LostContact` if not.
    pub max_seek_travel: f64,
    /// Travel (metres) while seeking with no boundary point in the window
    /// before giving up with `LostContact`: the reactive module left the
    /// boundary. Four grid widths, at most 20 body radii.
    pub max_unseen_travel: f64,
    /// The wall beside the robot from its raw readings (the robot's own
    /// response inverted): along an accepted line its direction measures
    /// odometry's heading drift on every frame.
    pub wall_tracker: WallTracker,
    /// Whether a step of the wall beside (raw readings) ends the edge
    /// (see `ObstacleModeller::wall_stepped`): with `[motion] wall_tracking`,
    /// on by default for robots with sonars, which range a wall across the
    /// whole reach. A Khepera's IR ranges only the first centimetres
    /// reliably, less than its stand-off and a step together: with steps
    /// detected, the `khepera` suite went from 376 to 370 of 380.
    pub detect_steps: bool,
    /// Whether the heading is registered on the run of wall points the
    /// edge saw ([`fit_wall_run`]) rather than on each frame's wall fit:
    /// with `[motion] wall_tracking`, on by default for robots with
    /// sonars. A sonar ranges a wall across the whole reach, so the run
    /// spans metres, and its echoes are quantized (25 mm), so one frame's
    /// fit is biased for as long as the robot holds its distance (by up to
    /// 0.09 rad on the Nomad 200); a Khepera's IR ranges the first
    /// centimetres, a run spans little more than a frame, and with runs
    /// the `khepera` suite went from 377 to 373 of 380.
    pub heading_from_wall_runs: bool,
    /// Whether any earlier line of the trace that faces the other way is a
    /// wall's other face ([`ObstacleModeller::alignable`]), not only the
    /// line before the last: with `[motion] wall_tracking`, on by default
    /// for robots with sonars. A Nomad's trace of a building goes into
    /// every room and meets a wall's second face many lines after its
    /// first (the wall between two rooms, a corridor's wall and the rooms'
    /// walls behind it); snapped together they had no thickness (`office`
    /// e median 0.113 → 0.092 with it). On for the Khepera too, the
    /// `khepera` suite went from 379 to 376 of 380 (`khepera-low` worse).
    pub far_faces_anywhere: bool,
    /// Whether a corner with a line the map already holds is refused when
    /// the robot's path lies inside the edge run on to it
    /// ([`ObstacleModeller::path_inside_edge`]): with `[motion]
    /// wall_tracking`, on by default for robots with sonars, whose forward
    /// sonars range the next boundary across a passage. On for the
    /// Khepera, `khepera` kept its 379 of 380 (19 runs changed) but the
    /// worst map went 1.47 → 1.53 P_min (the lab with three times the
    /// odometry error: two drifted traces aborted, and the run went
    /// another way).
    pub refuse_corners_inside_edges: bool,
    /// How fast that drift is followed, seconds (`[map]
    /// localization_time_constant_s`, as map-matching while exploring);
    /// `None` with `[map] localization = false`.
    pub heading_time_constant: Option<f64>,
}

impl ModellerParams {
    /// The least travel along an edge that makes a line: half a sampling
    /// window (the seek's condition; a step of the wall beside must hold
    /// as long, and a swing across an outline shorter than it is no
    /// stretch along another boundary).
    pub fn line_travel(&self) -> f64 {
        self.sampling_window as f64 * self.cell_size / 2.0
    }

    /// The parameters for `model` with the `[map]` and `[motion]` sections.
    /// Budgets (no config key exists for them): 128 lines (a room's walls
    /// with the obstacles against them have a few dozen edges; rooms off
    /// a corridor, with doorways, sixty), the travel along 64 edges of
    /// three grid widths each (27 m for the
    /// Khepera, 699 m for the Nomad 200), three times the time to run it at
    /// the approach speed (the follower averages about a third of it:
    /// corners, the turns of the reactive module), and 20 grid widths of
    /// travel in search of one line.
    pub fn new(model: &RobotModel, map: &MapSection, motion: &MotionSection) -> ModellerParams {
        let cell_size = model.local_grid.cell_size;
        let extent = model.local_grid.cells as f64 * cell_size;
        ModellerParams {
            epsilon: map.epsilon,
            sampling_window: map.sampling_window,
            point_sigma: map.point_sigma_for(cell_size),
            acceptance: LineAcceptance::from_config(map),
            d_epsilon: map.d_epsilon_for(cell_size),
            cell_size,
            reach: (extent / 2.0).min(REACH_BODY_RADII * model.body_radius),
            approach_speed: model.drive.max_speed * motion.cruise_speed_fraction,
            approach_turn_rate: model.drive.max_turn_rate * motion.turn_rate_fraction,
            max_corner_distance: (extent / 2.0).min(REACH_BODY_RADII * model.body_radius)
                + 4.0 * model.body_radius,
            max_jog: model.body_radius,
            default_side: WallSide::Right,
            max_travel: BUDGET_EDGES * 3.0 * extent,
            max_duration: {
                let travel = BUDGET_EDGES * 3.0 * extent;
                let speed = model.drive.max_speed * motion.cruise_speed_fraction;
                Duration::try_from_secs_f64(3.0 * travel / speed)
                    .unwrap_or(Duration::from_secs(1800))
            },
            max_lines: MAX_LINES,
            max_seek_travel: 20.0 * extent,
            max_unseen_travel: (4.0 * extent).min(20.0 * model.body_radius),
            wall_tracker: WallTracker::new(model),
            detect_steps: motion.wall_tracking_for(model),
            heading_from_wall_runs: motion.wall_tracking_for(model),
            far_faces_anywhere: motion.wall_tracking_for(model),
            refuse_corners_inside_edges: motion.wall_tracking_for(model),
            heading_time_constant: map.localization.then_some(map.localization_time_constant_s),
        }
    }
}

/// Walls of aborted episodes kept for alignment (the oldest dropped
/// first): two traces' worth of the line budget.
const MAX_LANDMARKS: usize = 2 * MAX_LINES;

/// The walls fitted in episodes aborted since the last modelled one, for
/// the next episode to align with. A trace round a building's walls that
/// aborted after twenty metres saw its first walls with the least drift;
/// the next trace aligns with them (and corrects the odometry on them)
/// instead of starting afresh in a frame that drifted since. Cleared once
/// an obstacle is modelled: the map's lines then hold what was learnt.
#[derive(Debug, Clone, Default)]
pub struct Landmarks {
    lines: Vec<AxisLine>,
}

impl Landmarks {
    /// The walls kept.
    pub fn lines(&self) -> &[AxisLine] {
        &self.lines
    }

    /// An episode ended with `outcome` after fitting `fitted`.
    pub fn record(&mut self, outcome: &ModellingOutcome, fitted: &[AxisLine]) {
        match outcome {
            ModellingOutcome::Modelled(_) => self.lines.clear(),
            ModellingOutcome::Aborted(_) => {
                self.lines.extend_from_slice(fitted);
                let excess = self.lines.len().saturating_sub(MAX_LANDMARKS);
                self.lines.drain(..excess);
            }
        }
    }
}

/// What the caller should do after a frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Modelling goes on.
    Continue {
        /// A new goal for the motion actor: when it changes, and with every
        /// frame while a held velocity must be refreshed.
        goal: Option<MotionGoal>,
        /// Clear the local grid before the next frame: a new boundary starts.
        reset_grid: bool,
    },
    /// The episode is over.
    Done(ModellingOutcome),
}

impl Step {
    const NOTHING: Step = Step::Continue {
        goal: None,
        reset_grid: false,
    };
}

/// Where the modeller is in the episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Standing still while the grid integrates; the count of frames seen.
    Settling(usize),
    /// Driving straight ahead until the grid shows a boundary.
    Approaching {
        /// Travel so far, metres (budget: `max_seek_travel`).
        travel: f64,
    },
    /// Seeking the line of the current edge.
    Seeking,
    /// A line was accepted; following it on raw sensors to its end.
    Following {
        /// The axis direction (a multiple of π/2) the robot runs along.
        axis: f64,
    },
}

/// The drive towards the incoherency's point before the boundary is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TargetDrive {
    NotStarted,
    /// Since when, and the distance to the point then (metres).
    Driving {
        since: Duration,
        from: f64,
    },
    /// The point is within reach, or the drive gave up: not again this episode.
    Ended,
}

/// The pure boundary-follow state machine for one obstacle.
#[derive(Debug, Clone)]
pub struct ObstacleModeller {
    /// Thresholds and budgets, fixed for the episode.
    params: ModellerParams,
    /// The map's lines when the episode started (and the walls fitted in
    /// episodes aborted since the last modelled one), for alignment.
    existing: Vec<AxisLine>,
    /// The lines fitted in this episode (after alignment; not the bridges,
    /// which are placed from the robot's path): walls seen, whatever the
    /// outcome, for the next episode to align with if this one aborts.
    fitted: Vec<AxisLine>,
    /// Where the incoherency that started the episode was seen (odometry
    /// frame): the boundary to follow is the one nearest to it, and a
    /// closed outline must explain it (pass within `reach` of it).
    target: Option<Point>,
    /// The wall side, once chosen.
    side: Option<WallSide>,
    /// Where the episode is; decides what each frame is used for.
    phase: Phase,
    /// This obstacle's lines in tracing order.
    lines: Vec<AxisLine>,
    /// For each of `lines`, the side of it the robot was on (±1 across
    /// the line, 0 unknown): which way the face looks. The two faces of a
    /// thin wall lie within d_ε, but look opposite ways; aligned onto one
    /// another they made a wall of no thickness, whose end the outline then
    /// dropped (a 2 cm wall between two rooms: every trace refused, the map
    /// empty for an hour).
    faces: Vec<f64>,
    /// The face of the line about to be added when it is a bridge (the
    /// robot's travel across the step tells it; the path now runs along
    /// the next line).
    next_face: Option<f64>,
    /// The face of `closing`.
    closing_face: f64,
    /// A line that aligned with the first one: the first closing test passed
    /// and the next line decides.
    closing: Option<AxisLine>,
    /// The last frames while seeking: what a line is fitted to.
    windows: Vec<SeekFrame>,
    /// Whether any boundary point was seen since seeking started.
    seen_boundary: bool,
    /// Travel since the episode started, metres (the travel budget).
    travel: f64,
    /// Travel since seeking started, metres.
    seek_travel: f64,
    /// Travel since a boundary point was last in the window while seeking, metres.
    unseen_travel: f64,
    /// The robot's odometry path since the side was chosen, one point per
    /// cell of travel: a closed outline must have it all on one side, near
    /// its boundary (the robot followed it), or it chains other boundaries.
    path: Vec<Point>,
    /// Where the robot was when the previous edge ended (odometry frame):
    /// the next corner must lie near it.
    edge_end: Option<Point>,
    /// `path.len()` when the previous edge ended: the path from there on is
    /// the robot's transit to the next line (a bridged short edge is located
    /// from it).
    edge_end_path: usize,
    /// `path.len()` when the current edge's line was accepted: the path from
    /// there to the edge's end ran parallel to an axis-parallel wall, so its
    /// direction measures odometry's heading drift.
    follow_path_start: usize,
    /// `follow_path_start` of the edge before the current one: the path
    /// from there on ran along the previous edge and round its corner, and
    /// must lie outside it extended to the next corner
    /// ([`ObstacleModeller::path_inside_edge`]).
    previous_follow_start: usize,
    /// `path.len()` when the first line was accepted: the outline's check
    /// starts there (before it the robot was still approaching the wall).
    trace_path_start: usize,
    /// A heading correction measured along the edge (or at its end), for
    /// the shell to apply (see [`ObstacleModeller::take_heading_correction`]).
    heading_correction: Option<f64>,
    /// Frames of the current edge whose wall beside the robot registered
    /// the heading: the edge's path then measures nothing more.
    edge_registrations: usize,
    /// While following: where the wall beside the robot (raw readings)
    /// began to lie off the followed line by more than `max_jog`, and the
    /// travel since — a step the robot took without turning far enough to
    /// end the edge (see [`ObstacleModeller::wall_stepped`]).
    step_run: Option<StepRun>,
    /// The last edge ended at a step of the wall (raw readings): the
    /// wall's offset after it and where it began. A parallel line there is
    /// that step's next face, however little the robot's track moved
    /// across (its stand-off is not the same on both faces).
    stepped: Option<(f64, Point)>,
    /// The ground the trace covered since its first line ([`MAX_STALE_LAPS`]).
    ground: NewGround,
    /// When the robot began to turn to face the incoherency
    /// ([`ObstacleModeller::turn_to_face_target`]).
    facing_since: Option<Duration>,
    /// The drive towards the incoherency's point
    /// ([`ObstacleModeller::drive_towards_target`]): when it began and the
    /// distance then; `Ended` once the point is within reach or the
    /// drive's patience ran out.
    target_drive: TargetDrive,
    /// The wall beside the robot along the current edge: every point the
    /// side sensors ranged on it (map frame), with the edge's travel when
    /// it was seen. One line fitted to metres of them measures the
    /// heading; one frame's few points tilt by degrees at a door's recess
    /// or a range quantum.
    edge_wall: VecDeque<WallFrame>,
    /// How far the robot has travelled along the current edge, metres.
    edge_travel: f64,
    /// Frames of the current edge whose wall fit lay along its axis.
    edge_wall_frames: usize,
    /// Time since the heading was last registered on the edge's wall,
    /// seconds: the filter's step.
    edge_wall_dt: f64,
    /// Without wall runs: the heading residuals of the current edge's
    /// per-frame wall fits (count, mean, sum of squared deviations), how
    /// precise the side sensors range.
    edge_residuals: (usize, f64, f64),
    /// Without wall runs: whether the last edge whose wall fits were
    /// judged ([`MIN_WALL_HEADING_SAMPLES`] of them) found them within
    /// [`MAX_WALL_HEADING_SPREAD`] — side sensors that range a wall well
    /// enough to register the heading range it well enough to place a
    /// line ([`ObstacleModeller::places_lines_on_ranges`]). `None` until an edge is judged.
    ranges_precise: Option<bool>,
    /// A position correction (metres, x and y, to add to the belief)
    /// measured when a fitted line snapped onto a known one, for the shell
    /// to apply (see [`ObstacleModeller::take_position_correction`]).
    position_correction: Option<(f64, f64)>,
    /// The robot's distance from the line it was following, measured on
    /// every frame of a `Following` phase (bounded, most recent last): the
    /// robot's own stand-off, which locates an edge it passed without
    /// fitting it.
    stand_off: Vec<f64>,
    /// Time of the first frame.
    started: Option<Duration>,
    /// Time of the previous frame (the heading registration's gain).
    last_frame_t: Option<Duration>,
    /// Pose of the previous frame, for travel.
    last_pose: Option<Pose>,
    /// The direction the robot travelled along the last accepted line.
    edge_axis: Option<f64>,
    /// Whether, heading along `edge_axis` since that line was accepted, the
    /// robot ranged a wall ahead of it within the reach: the end wall
    /// of a dead end (see [`ObstacleModeller::turned_round_in_the_open`]).
    wall_ahead_seen: bool,
    /// The robot's heading change since the episode began, unwrapped
    /// (radians, positive = left): which way it turned between two edges,
    /// which a heading alone cannot tell after a half turn.
    turned: f64,
    /// The unwrapped direction (on `turned`'s scale) of the axis the last
    /// accepted line was followed along.
    edge_heading: Option<f64>,
}

/// The axis direction (multiple of π/2) nearest to `theta`, and how far off it is.
fn nearest_axis(theta: f64) -> (f64, f64) {
    let quarter = std::f64::consts::FRAC_PI_2;
    let axis = normalize_angle((theta / quarter).round() * quarter);
    (axis, normalize_angle(theta - axis))
}

impl ObstacleModeller {
    /// A modeller for a new episode; `existing` are the map's lines so far.
    pub fn new(params: ModellerParams, existing: Vec<AxisLine>) -> ObstacleModeller {
        ObstacleModeller {
            params,
            existing,
            fitted: Vec::new(),
            target: None,
            side: None,
            phase: Phase::Settling(0),
            lines: Vec::new(),
            faces: Vec::new(),
            next_face: None,
            closing_face: 0.0,
            closing: None,
            windows: Vec::new(),
            seen_boundary: false,
            travel: 0.0,
            seek_travel: 0.0,
            unseen_travel: 0.0,
            path: Vec::new(),
            edge_end: None,
            edge_end_path: 0,
            step_run: None,
            stepped: None,
            ground: NewGround::default(),
            facing_since: None,
            target_drive: TargetDrive::NotStarted,
            follow_path_start: 0,
            previous_follow_start: 0,
            trace_path_start: 0,
            heading_correction: None,
            edge_registrations: 0,
            edge_wall: VecDeque::new(),
            edge_travel: 0.0,
            edge_wall_frames: 0,
            edge_wall_dt: 0.0,
            edge_residuals: (0, 0.0, 0.0),
            ranges_precise: None,
            position_correction: None,
            stand_off: Vec::new(),
            started: None,
            last_frame_t: None,
            last_pose: None,
            edge_axis: None,
            wall_ahead_seen: false,
            turned: 0.0,
            edge_heading: None,
        }
    }

    /// The modeller, knowing what earlier episodes found of the side
    /// sensors' precision (see `ranges_precise`), so the first line of
    /// this one is placed as well as the rest.
    pub fn with_ranges_precise(mut self, precise: Option<bool>) -> ObstacleModeller {
        self.ranges_precise = precise;
        self
    }

    /// What this episode found of the side sensors' precision so far:
    /// `Some(true)` if the last judged edge's wall fits agreed.
    pub fn ranges_precise(&self) -> Option<bool> {
        self.ranges_precise
    }

    /// The episode models the obstacle seen at `target` (the incoherency's
    /// point): the wall side is chosen towards it, and an outline that does
    /// not pass near it is refused.
    pub fn with_target(mut self, target: Option<Point>) -> ObstacleModeller {
        self.target = target;
        self
    }

    /// The heading correction (radians, to add to odometry's heading) that
    /// the last edge measured, once: the shell rotates the odometry frame by
    /// it about the robot (see [`crate::msg::PoseCorrection`]).
    pub fn take_heading_correction(&mut self) -> Option<f64> {
        self.heading_correction.take()
    }

    /// The position correction (x, y metres, to add to the belief) that
    /// the last accepted line measured, once: the shell translates the
    /// odometry frame by it (see [`crate::msg::PoseCorrection`]).
    pub fn take_position_correction(&mut self) -> Option<(f64, f64)> {
        self.position_correction.take()
    }

    /// Along an accepted line the wall beside the robot is that line,
    /// parallel to `axis` (the world is orthogonal): the wall the side
    /// sensors range, in the odometry frame, is off the axis by odometry's
    /// heading drift. A fraction `dt / τ` of the drift measured is added
    /// to the heading correction (a first-order filter, as map-matching
    /// while exploring: the drift is slow). Not while a bump switch is
    /// pressed, nor from a frame whose own fit is more than
    /// [`MAX_WALL_HEADING_RESIDUAL`] off (a corner, another wall).
    ///
    /// - Per frame (IR robots): each frame's fit measures it, once the
    ///   edge has [`MIN_WALL_HEADING_SAMPLES`] fits scattering by at most
    ///   [`MAX_WALL_HEADING_SPREAD`].
    /// - On wall runs ([`ModellerParams::heading_from_wall_runs`], sonar
    ///   robots): every half cell of travel a frame's points join the
    ///   edge's ([`HEADING_WINDOW_BODY_RADII`] of travel, the most recent);
    ///   the line of the wall beside the robot now, what lies off it left
    ///   out ([`fit_wall_run`]), measures it once it spans
    ///   [`HEADING_MIN_BASELINE_BODY_RADII`] and its angle is known to the
    ///   precision of [`MIN_WALL_HEADING_SAMPLES`] frames within the
    ///   spread. The points turn with each correction.
    fn register_heading(&mut self, frame: &SensorFrame, axis: f64, dt: Duration) {
        let (Some(side), Some(tau)) = (self.side, self.params.heading_time_constant) else {
            return;
        };
        if frame.bumps.iter().any(|&b| b) || tau <= 0.0 || dt.is_zero() {
            return;
        }
        let tracker = &self.params.wall_tracker;
        let Some(wall) = tracker.estimate(frame, side) else {
            return;
        };
        let off = off_axis(frame.odometry.theta + wall.angle, axis);
        if wall.points < 2 || off.abs() > MAX_WALL_HEADING_RESIDUAL {
            return;
        }
        if !self.params.heading_from_wall_runs {
            // Welford's running variance of this edge's residuals.
            let (n, mean, m2) = &mut self.edge_residuals;
            *n += 1;
            let delta = off - *mean;
            *mean += delta / *n as f64;
            *m2 += delta * (off - *mean);
            if *n < MIN_WALL_HEADING_SAMPLES {
                return;
            }
            let precise = (*m2 / (*n - 1) as f64).sqrt() <= MAX_WALL_HEADING_SPREAD;
            self.ranges_precise = Some(precise);
            if !precise {
                return;
            }
            let gain = (dt.as_secs_f64() / tau).min(1.0);
            self.edge_registrations += 1;
            self.heading_correction = Some(self.heading_correction.unwrap_or(0.0) - gain * off);
            return;
        }
        let square = match side {
            WallSide::Left => std::f64::consts::FRAC_PI_2,
            WallSide::Right => -std::f64::consts::FRAC_PI_2,
        };
        self.edge_wall_frames += 1;
        self.edge_wall_dt += dt.as_secs_f64();
        // A frame joins every half cell of travel: more of them, standing
        // still, add no baseline (and cost the fit).
        let cell = self.params.cell_size;
        if self
            .edge_wall
            .back()
            .is_some_and(|seen| self.edge_travel - seen.travel < cell / 2.0)
        {
            return;
        }
        let pose = frame.odometry;
        let (sin, cos) = pose.theta.sin_cos();
        let points = tracker
            .side_points(frame, side, square + wall.angle)
            .into_iter()
            .map(|(bx, by)| (pose.x + cos * bx - sin * by, pose.y + sin * bx + cos * by))
            .collect();
        self.edge_wall.push_back(WallFrame {
            travel: self.edge_travel,
            points,
        });
        let body = tracker.body_radius();
        let window = HEADING_WINDOW_BODY_RADII * body;
        while self
            .edge_wall
            .front()
            .is_some_and(|seen| seen.travel < self.edge_travel - window)
        {
            self.edge_wall.pop_front();
        }
        // The filter's step: the time since the last frame that joined.
        let step = std::mem::take(&mut self.edge_wall_dt);
        if self.edge_wall_frames < MIN_WALL_HEADING_SAMPLES {
            return;
        }
        let frames = self.edge_wall.make_contiguous();
        let Some((fit, first)) = fit_wall_run(frames, cell / 2.0, body) else {
            return;
        };
        // What the robot saw before the run was another surface.
        self.edge_wall.drain(..first);
        // As precise as the mean of the minimum of frames each within the
        // spread gate, over a baseline of a body diameter and more.
        let precise = MAX_WALL_HEADING_SPREAD / (MIN_WALL_HEADING_SAMPLES as f64).sqrt();
        let off = off_axis(fit.angle, axis);
        if fit.baseline < HEADING_MIN_BASELINE_BODY_RADII * body
            || fit.angle_se > precise
            || off.abs() > MAX_WALL_HEADING_RESIDUAL
        {
            return;
        }
        let gain = (step / tau).min(1.0);
        let delta = -gain * off;
        self.edge_registrations += 1;
        self.heading_correction = Some(self.heading_correction.unwrap_or(0.0) + delta);
        // The belief turns by `delta` about the robot: so do the points
        // gathered in it.
        let (sin, cos) = delta.sin_cos();
        for (x, y) in self.edge_wall.iter_mut().flat_map(|f| f.points.iter_mut()) {
            let (dx, dy) = (*x - pose.x, *y - pose.y);
            *x = pose.x + cos * dx - sin * dy;
            *y = pose.y + sin * dx + cos * dy;
        }
    }

    /// The axis-parallel wall the side sensors range on this frame
    /// ([`WallTracker::estimate`], at least two sensors, within the reach and
    /// within [`MAX_WALL_HEADING_RESIDUAL`] of an axis): its orientation
    /// and offset in the odometry frame.
    fn ranged_wall(&self, frame: &SensorFrame) -> Option<(Orientation, f64)> {
        let side = self.side?;
        let wall = self.params.wall_tracker.estimate(frame, side)?;
        if wall.points < 2 || wall.distance > self.params.reach {
            return None;
        }
        let pose = frame.odometry;
        // The wall's normal, from the robot towards it (world frame).
        let normal = pose.theta
            + wall.angle
            + match side {
                WallSide::Left => std::f64::consts::FRAC_PI_2,
                WallSide::Right => -std::f64::consts::FRAC_PI_2,
            };
        let (axis, residual) = nearest_axis(pose.theta + wall.angle);
        if residual.abs() > MAX_WALL_HEADING_RESIDUAL {
            return None;
        }
        Some(if axis.sin().abs() < 0.5 {
            (
                Orientation::Horizontal,
                pose.y + wall.distance * normal.sin(),
            )
        } else {
            (Orientation::Vertical, pose.x + wall.distance * normal.cos())
        })
    }

    /// Whether the wall beside the robot, as its raw readings show it
    /// ([`WallTracker::estimate`]), has stepped off the followed line: parallel to it
    /// (within [`MAX_WALL_HEADING_RESIDUAL`]), within the reach, more than
    /// `max_jog` off it, over the travel a line needs (half a sampling
    /// window). A step towards the robot or away from it (a cabinet along
    /// a corridor's wall) turns the reactive module by less than
    /// [`EDGE_END_TURN`] when it is shallow next to the stand-off; without
    /// this the new face is taken for the old line and the step is lost.
    /// Frames that show no parallel wall neither count nor reset the run.
    fn wall_stepped(&mut self, frame: &SensorFrame, moved: f64) -> Option<StepRun> {
        if !self.params.detect_steps {
            return None;
        }
        let line = *self.closing.as_ref().or(self.lines.last())?;
        let (orientation, offset) = self.ranged_wall(frame)?;
        if orientation != line.orientation {
            return None;
        }
        let pose = frame.odometry;
        if (offset - line.offset).abs() <= self.params.max_jog {
            self.step_run = None;
            return None;
        }
        let run = self.step_run.get_or_insert(StepRun {
            at: (pose.x, pose.y),
            path_index: self.path.len(),
            travel: 0.0,
            wall: offset,
        });
        run.travel += moved;
        run.wall = offset;
        if run.travel < self.params.line_travel() {
            return None;
        }
        tracing::debug!(
            line_mm = (line.offset * 1000.0).round(),
            wall_mm = (offset * 1000.0).round(),
            "the wall beside stepped off the followed line"
        );
        self.step_run.take()
    }

    /// Odometry's heading drift measured on the edge just followed along
    /// `axis`: the direction of the robot's path from the line's acceptance
    /// to the edge's end (an orthogonal regression; the robot kept its
    /// stand-off from a wall the world makes axis-parallel), leaving out a
    /// reach at each end where it was still settling or already turning.
    /// `None` on an edge too short (under six body radii of clean path) to
    /// tell drift from the follower's weave, or a direction off the axis by
    /// more than [`STEADY_HEADING`] (not a straight run along the wall).
    /// Half the measured angle is corrected: one edge's estimate is noisy.
    fn measure_heading_drift(&self, axis: f64) -> Option<f64> {
        let run = self.path.get(self.follow_path_start..)?;
        let (&first, &last) = (run.first()?, run.last()?);
        let trim = self.params.reach;
        let clean: Vec<Point> = run
            .iter()
            .copied()
            .filter(|&(x, y)| {
                (x - first.0).hypot(y - first.1) > trim && (x - last.0).hypot(y - last.1) > trim
            })
            .collect();
        let (&a, &b) = (clean.first()?, clean.last()?);
        if (b.0 - a.0).hypot(b.1 - a.1) < 6.0 * self.params.max_jog {
            return None;
        }
        let n = clean.len() as f64;
        let (mx, my) = clean
            .iter()
            .fold((0.0, 0.0), |(sx, sy), p| (sx + p.0 / n, sy + p.1 / n));
        let (sxx, syy, sxy) = clean.iter().fold((0.0, 0.0, 0.0), |(xx, yy, xy), p| {
            let (dx, dy) = (p.0 - mx, p.1 - my);
            (xx + dx * dx, yy + dy * dy, xy + dx * dy)
        });
        let direction = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        // The path's direction is an undirected line: compare modulo π.
        let drift = off_axis(direction, axis);
        (drift.abs() <= STEADY_HEADING).then_some(-0.5 * drift)
    }

    /// The phase, for logs and tests.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The lines accepted so far, in tracing order.
    pub fn lines(&self) -> &[AxisLine] {
        &self.lines
    }

    /// The walls fitted in this episode (see the field).
    pub fn fitted_lines(&self) -> &[AxisLine] {
        &self.fitted
    }

    /// The wall side, once chosen.
    pub fn side(&self) -> Option<WallSide> {
        self.side
    }

    /// Boundary points of the sampling window: for each of `sampling_window`
    /// positions along `axis` (cell spacing, centred on the robot), the
    /// nearest point across towards `side` with P > 1 − ε, within `reach`.
    pub fn window_points(
        &self,
        grid: &OccupancyGrid,
        pose: Pose,
        axis: f64,
        side: WallSide,
    ) -> Vec<Point> {
        let (ay, ax) = axis.sin_cos();
        // Across: the axis turned by −90° (right) or +90° (left).
        let (cx, cy) = match side {
            WallSide::Right => (ay, -ax),
            WallSide::Left => (-ay, ax),
        };
        let cell = self.params.cell_size;
        let w = self.params.sampling_window.max(1);
        let step = cell * MARCH_STEP_CELLS;
        let steps = (self.params.reach / step).floor() as usize;
        let mut points = Vec::with_capacity(w);
        for k in 0..w {
            let along = (k as f64 - (w as f64 - 1.0) / 2.0) * cell;
            let (ox, oy) = (pose.x + along * ax, pose.y + along * ay);
            let hit = (1..=steps).map(|s| s as f64 * step).find_map(|d| {
                let (x, y) = (ox + d * cx, oy + d * cy);
                (grid.probability_at(x, y) > 1.0 - self.params.epsilon).then_some((x, y))
            });
            if let Some(p) = hit {
                points.push(p);
            }
        }
        points
    }

    /// One frame and the grid integrated from it.
    pub fn on_frame(&mut self, frame: &SensorFrame, grid: &OccupancyGrid) -> Step {
        let pose = frame.odometry;
        let dt = self
            .last_frame_t
            .map_or(Duration::ZERO, |t| frame.t.saturating_sub(t));
        self.last_frame_t = Some(frame.t);
        let started = *self.started.get_or_insert(frame.t);
        if frame.t.saturating_sub(started) > self.params.max_duration {
            return Step::Done(ModellingOutcome::Aborted(AbortReason::Budget));
        }
        let moved = self
            .last_pose
            .map_or(0.0, |p| (pose.x - p.x).hypot(pose.y - p.y));
        if let Some(p) = self.last_pose {
            self.turned += normalize_angle(pose.theta - p.theta);
        }
        self.last_pose = Some(pose);
        if let Some(axis) = self.edge_axis {
            if !self.wall_ahead_seen && normalize_angle(pose.theta - axis).abs() <= STEADY_HEADING {
                self.wall_ahead_seen = self.ranges_a_wall_ahead(frame);
            }
        }
        self.travel += moved;
        if self.travel > self.params.max_travel {
            return Step::Done(ModellingOutcome::Aborted(AbortReason::Budget));
        }

        if matches!(self.phase, Phase::Seeking | Phase::Following { .. })
            && self
                .path
                .last()
                .is_none_or(|&(x, y)| (pose.x - x).hypot(pose.y - y) >= self.params.cell_size)
        {
            self.path.push((pose.x, pose.y));
        }
        if !self.lines.is_empty() && self.ground.stale_after((pose.x, pose.y), moved) {
            tracing::debug!(
                travel_m = self.ground.travel,
                new_ground_until_m = self.ground.fresh,
                "the trace goes round ground it covered without closing"
            );
            return Step::Done(ModellingOutcome::Aborted(AbortReason::Budget));
        }
        match self.phase.clone() {
            Phase::Settling(seen) => self.settle(seen, grid),
            Phase::Approaching { travel } => self.approach(travel + moved, grid),
            Phase::Seeking => {
                self.seek_travel += moved;
                self.unseen_travel += moved;
                self.seek(frame, grid)
            }
            Phase::Following { axis } => {
                self.edge_travel += moved;
                let off = normalize_angle(pose.theta - axis).abs();
                // The line followed: the closing candidate while one is
                // pending (the trace's last line is then the edge before).
                if let Some(line) = self.closing.as_ref().or(self.lines.last()) {
                    let across = match line.orientation {
                        Orientation::Horizontal => pose.y,
                        Orientation::Vertical => pose.x,
                    };
                    if self.stand_off.len() >= STAND_OFF_SAMPLES {
                        self.stand_off.remove(0);
                    }
                    self.stand_off.push((across - line.offset).abs());
                }
                if off <= STEADY_HEADING {
                    self.register_heading(frame, axis, dt);
                }
                let stepped = self.wall_stepped(frame, moved);
                if off > EDGE_END_TURN || stepped.is_some() {
                    if self.edge_registrations == 0 {
                        self.heading_correction = self.measure_heading_drift(axis);
                    }
                    // A step ends the edge where the wall left the line,
                    // so the bridge is placed on the robot's transit.
                    let (end, end_path) = stepped
                        .map_or(((pose.x, pose.y), self.path.len()), |run| {
                            (run.at, run.path_index)
                        });
                    self.start_seeking();
                    self.edge_end = Some(end);
                    self.edge_end_path = end_path;
                    self.stepped = stepped.map(|run| (run.wall, run.at));
                    Step::Continue {
                        goal: None,
                        reset_grid: true,
                    }
                } else {
                    Step::NOTHING
                }
            }
        }
    }

    fn settle(&mut self, seen: usize, grid: &OccupancyGrid) -> Step {
        if seen == 0 {
            return self.stay(Phase::Settling(1), Some(MotionGoal::Stop));
        }
        if seen < SETTLE_FRAMES {
            return self.stay(Phase::Settling(seen + 1), None);
        }
        self.approach(0.0, grid)
    }

    /// Chooses the side once the grid shows a boundary; until then drives
    /// straight ahead (the obstacle that started the episode was seen, so
    /// it is near), within the seek-travel budget.
    fn approach(&mut self, travel: f64, grid: &OccupancyGrid) -> Step {
        let pose = self.last_pose.unwrap_or_default();
        if let Some(omega) = self.turn_to_face_target(pose) {
            self.phase = Phase::Approaching { travel };
            return Step::Continue {
                goal: Some(MotionGoal::Velocity(VelocityCmd { v: 0.0, omega })),
                reset_grid: false,
            };
        }
        if let Some(cmd) = self.drive_towards_target(pose) {
            self.phase = Phase::Approaching { travel };
            return Step::Continue {
                goal: Some(MotionGoal::Velocity(cmd)),
                reset_grid: false,
            };
        }
        if let Some(side) = self.boundary_side(grid, pose) {
            self.side = Some(side);
            self.start_seeking();
            return Step::Continue {
                goal: Some(MotionGoal::FollowWall { side }),
                reset_grid: false,
            };
        }
        if travel > self.params.max_seek_travel {
            return Step::Done(ModellingOutcome::Aborted(AbortReason::LostContact));
        }
        self.phase = Phase::Approaching { travel };
        // A held velocity must be refreshed: send it with every frame.
        Step::Continue {
            goal: Some(MotionGoal::Velocity(VelocityCmd {
                v: self.params.approach_speed,
                omega: 0.0,
            })),
            reset_grid: false,
        }
    }

    /// While the incoherency's point lies behind the robot's sides
    /// (bearing beyond ±90°), the turn on the spot towards it: a wall
    /// follower started with its obstacle behind drives away from it (a
    /// Nomad starting 0.9 m in front of a wall it faced away from lost
    /// contact after 5 m of travel beside nothing). `None` once it is
    /// beside or ahead, or with no point (a resumed episode).
    /// The turn is given up after twice the time a half turn takes: what
    /// keeps the robot from turning (avoidance cancelling it beside a
    /// wall) held a Nomad turning on the spot for 2,650 s.
    fn turn_to_face_target(&mut self, pose: Pose) -> Option<f64> {
        let (x, y) = self.target?;
        let bearing = normalize_angle((y - pose.y).atan2(x - pose.x) - pose.theta);
        if bearing.abs() <= std::f64::consts::FRAC_PI_2 || self.params.approach_turn_rate <= 0.0 {
            return None;
        }
        let now = self.last_frame_t.unwrap_or_default();
        let started = *self.facing_since.get_or_insert(now);
        let patience = 2.0 * std::f64::consts::PI / self.params.approach_turn_rate;
        (now.saturating_sub(started).as_secs_f64() <= patience)
            .then(|| bearing.signum() * self.params.approach_turn_rate)
    }

    /// While the incoherency's point is farther than `reach` from the
    /// robot, the drive towards it (the reactive module keeps it off what
    /// is in the way). The follower fits lines from boundary points within
    /// `reach` across, so from farther off the boundary it would follow is
    /// whatever lies nearest the robot: a Nomad that saw a desk 1 m ahead
    /// with the room's wall 0.8 m behind it followed the wall round the
    /// building for 2,400 s, and the outline was refused for not passing
    /// near the desk. Given up (the episode goes on from where the robot
    /// is) after three times the time the straight drive takes plus a half
    /// turn: what is in the way may hold it off for good.
    fn drive_towards_target(&mut self, pose: Pose) -> Option<VelocityCmd> {
        let (x, y) = self.target?;
        let distance = (x - pose.x).hypot(y - pose.y);
        let now = self.last_frame_t.unwrap_or_default();
        let (speed, turn_rate) = (self.params.approach_speed, self.params.approach_turn_rate);
        let (since, from) = match self.target_drive {
            TargetDrive::Ended => return None,
            TargetDrive::Driving { since, from } => (since, from),
            TargetDrive::NotStarted => (now, distance),
        };
        let patience = 3.0 * from / speed.max(f64::EPSILON)
            + std::f64::consts::PI / turn_rate.max(f64::EPSILON);
        if distance <= self.params.reach
            || speed <= 0.0
            || now.saturating_sub(since).as_secs_f64() > patience
        {
            self.target_drive = TargetDrive::Ended;
            return None;
        }
        self.target_drive = TargetDrive::Driving { since, from };
        let bearing = normalize_angle((y - pose.y).atan2(x - pose.x) - pose.theta);
        // Full turn rate from 45° off; no forward speed beyond 90°.
        let omega = (bearing / std::f64::consts::FRAC_PI_4).clamp(-1.0, 1.0) * turn_rate;
        Some(VelocityCmd {
            v: speed * bearing.cos().max(0.0),
            omega,
        })
    }

    /// The side of the boundary cell (P > 1 − ε) nearest to the robot in the
    /// integrated grid, if any: that is the boundary to follow. One straight
    /// ahead gives the default side (the reactive module turns away from
    /// the wall side, which puts it there).
    pub fn nearest_boundary_side(&self, grid: &OccupancyGrid) -> Option<WallSide> {
        self.boundary_side_near(grid, (0.0, 0.0))
    }

    /// The side of the boundary to follow: the boundary cell nearest to the
    /// incoherency's point when it lies within the grid (that is the unknown
    /// obstacle, which need not be the nearest boundary), else the one
    /// nearest to the robot.
    fn boundary_side(&self, grid: &OccupancyGrid, pose: Pose) -> Option<WallSide> {
        let half_extent = grid.n() as f64 * grid.cell_size() / 2.0;
        let local = self.target.map(|(x, y)| {
            // Into the robot frame (x forward, y left).
            let (dx, dy) = (x - pose.x, y - pose.y);
            let (s, c) = pose.theta.sin_cos();
            (c * dx + s * dy, -s * dx + c * dy)
        });
        match local {
            Some(at) if at.0.abs() < half_extent && at.1.abs() < half_extent => {
                self.boundary_side_near(grid, at)
            }
            _ => self.nearest_boundary_side(grid),
        }
    }

    /// The side of the boundary cell nearest to `at` (robot frame).
    fn boundary_side_near(&self, grid: &OccupancyGrid, at: Point) -> Option<WallSide> {
        let n = grid.n();
        let cell = grid.cell_size();
        let half = n as f64 / 2.0;
        let probs = grid.robot_frame();
        let (_, lateral) = probs
            .iter()
            .enumerate()
            .filter(|(_, p)| **p > 1.0 - self.params.epsilon)
            .map(|(k, _)| {
                let bx = ((k % n) as f64 + 0.5 - half) * cell;
                let by = ((k / n) as f64 + 0.5 - half) * cell;
                ((bx - at.0).hypot(by - at.1), by)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        Some(if lateral.abs() < cell {
            self.params.default_side
        } else if lateral > 0.0 {
            WallSide::Left
        } else {
            WallSide::Right
        })
    }

    fn stay(&mut self, phase: Phase, goal: Option<MotionGoal>) -> Step {
        self.phase = phase;
        Step::Continue {
            goal,
            reset_grid: false,
        }
    }

    fn start_seeking(&mut self) {
        self.phase = Phase::Seeking;
        self.step_run = None;
        self.windows.clear();
        self.seen_boundary = false;
        self.seek_travel = 0.0;
        self.unseen_travel = 0.0;
        self.edge_end = None;
    }

    /// Whether an accepted line goes where the raw ranges put it
    /// ([`ObstacleModeller::at_ranged_offset`]): for a robot whose heading
    /// registers on wall runs (sonar: they range a wall across the whole
    /// reach), and otherwise once an edge has shown the side sensors
    /// precise (`ranges_precise`). For every IR robot alike, the `khepera`
    /// suite's maps over 1.5 P_min went 2 → 0 but the low-sensitivity
    /// calibration's e median 0.060 → 0.071 (`khepera-test-a` 9 → 8 of
    /// 10): its flat response ranges a wall worse than the grid places
    /// it. Gated as the heading's registration is, the suite went
    /// 377 → 379 of 380 and the low calibration kept its e.
    fn places_lines_on_ranges(&self) -> bool {
        self.params.heading_from_wall_runs || self.ranges_precise == Some(true)
    }

    /// `line`, fitted to the grid, at the offset the raw ranges of the fit's
    /// frames put it, when at least half of them ranged a wall parallel
    /// to it within `max_jog` (their median); otherwise `line` as fitted.
    /// The grid's first boundary cell lies on the robot's side of a wall
    /// the sensors range exactly (the interpretation blurs an echo across
    /// cells): by 3–13 cm on the Nomad 200's corridor walls, where its
    /// sonars range them within a centimetre.
    fn at_ranged_offset(&self, line: AxisLine) -> AxisLine {
        let mut ranged: Vec<f64> = self
            .windows
            .iter()
            .filter_map(|w| w.ranged)
            .filter(|(o, offset)| {
                *o == line.orientation && (offset - line.offset).abs() <= self.params.max_jog
            })
            .map(|(_, offset)| offset)
            .collect();
        if 2 * ranged.len() < self.windows.len().max(1) {
            return line;
        }
        ranged.sort_by(f64::total_cmp);
        let offset = ranged[ranged.len() / 2];
        tracing::debug!(
            fit_mm = (line.offset * 1000.0).round(),
            ranged_mm = (offset * 1000.0).round(),
            frames = ranged.len(),
            "line placed on the raw ranges"
        );
        AxisLine { offset, ..line }
    }

    fn seek(&mut self, frame: &SensorFrame, grid: &OccupancyGrid) -> Step {
        let pose = frame.odometry;
        if self.unseen_travel > self.params.max_unseen_travel {
            return Step::Done(ModellingOutcome::Aborted(AbortReason::LostContact));
        }
        if self.seek_travel > self.params.max_seek_travel {
            let reason = if self.seen_boundary {
                AbortReason::NoLine
            } else {
                AbortReason::LostContact
            };
            return Step::Done(ModellingOutcome::Aborted(reason));
        }
        let (axis, off) = nearest_axis(pose.theta);
        if off.abs() > STEADY_HEADING {
            // Turning: points now would mix two edges.
            self.windows.clear();
            return Step::NOTHING;
        }
        if self.windows.last().is_some_and(|w| w.axis != axis) {
            self.windows.clear();
        }
        let side = self.side.unwrap_or(self.params.default_side);
        let points = self.window_points(grid, pose, axis, side);
        if !points.is_empty() {
            self.seen_boundary = true;
            self.unseen_travel = 0.0;
        }
        // The verdict only changes while following, so it holds for the
        // whole seek: a robot that will not use the ranges does not read them.
        let ranged = if self.places_lines_on_ranges() {
            self.ranged_wall(frame)
        } else {
            None
        };
        self.windows.push(SeekFrame {
            axis,
            points,
            ranged,
        });
        if self.windows.len() > FIT_FRAMES {
            self.windows.remove(0);
        }
        // A line needs the robot to have run along the edge for half a
        // window's length: grids integrated while standing still, or just
        // after a turn, have seen the edge from one place only.
        let min_travel = self.params.line_travel();
        if self.windows.len() < FIT_FRAMES || self.seek_travel < min_travel {
            return Step::NOTHING;
        }
        let points: Vec<Point> = self
            .windows
            .iter()
            .flat_map(|w| w.points.iter().copied())
            .collect();
        let Ok(fit) = fit_boundary(&points, self.params.point_sigma) else {
            return Step::NOTHING;
        };
        let expected = if axis.sin().abs() < 0.5 {
            Orientation::Horizontal
        } else {
            Orientation::Vertical
        };
        if fit.orientation != expected {
            return Step::NOTHING;
        }
        let Ok(line) = self.params.acceptance.accept(&fit) else {
            return Step::NOTHING;
        };
        let line = if self.places_lines_on_ranges() {
            self.at_ranged_offset(line)
        } else {
            line
        };
        self.on_line(line, axis)
    }

    /// Whether the robot's path since the first line fits a closed outline
    /// (the approach before it was not yet following): every point within
    /// `max_corner_distance` of its boundary, and on one side of it
    /// (outside an obstacle, inside an enclosure) but for points within a
    /// body radius (at least a cell) of the boundary, where the lines' own
    /// error decides the side, and swings across it each shorter than any line.
    /// `Ok` says which side the path ran on (`Enclosure`: inside), `None`
    /// if no point of it was clear of the outline.
    fn path_fits(&self, polygon: &RectilinearPolygon) -> Result<Option<BoundaryKind>, String> {
        let distance_to_boundary = |p: Point| distance_to_outline(polygon, p);
        // Within a body radius of the outline the side is the lines' error
        // and the follower's swing at a corner: a path along a boundary on
        // the far side keeps a stand-off (more than a body radius) from it.
        // (The corner of `office`'s cabinet, its short top bridged, had the
        // path of a trace through every room 0.24 m out for 4 points.)
        let band = self.params.cell_size.max(self.params.max_jog);
        let (mut inside, mut outside) = (0usize, 0usize);
        // The run of consecutive points clear of the outline on one side
        // (points within the band neither count nor break it), and the
        // longest on each side (index: inside).
        let mut run: Option<(bool, Swing)> = None;
        let mut longest = [Swing::default(); 2];
        let trace = self.path.get(self.trace_path_start..).unwrap_or_default();
        for &p in trace {
            let d = distance_to_boundary(p);
            if d > self.params.max_corner_distance {
                return Err(format!(
                    "the robot passed ({:.3}, {:.3}), {d:.3} m from the outline it traced",
                    p.0, p.1
                ));
            }
            if d > band {
                let is_inside = polygon.contains(p.0, p.1);
                if is_inside {
                    inside += 1;
                } else {
                    outside += 1;
                }
                let swing = match run {
                    Some((side, mut swing)) if side == is_inside => {
                        swing.points += 1;
                        swing.depth = swing.depth.max(d);
                        swing
                    }
                    _ => Swing {
                        points: 1,
                        from: p,
                        depth: d,
                    },
                };
                run = Some((is_inside, swing));
                let k = usize::from(is_inside);
                if swing.points > longest[k].points {
                    longest[k] = swing;
                }
            }
        }
        // A swing across shorter than a line needs (half a sampling window
        // of travel, the path sampled a cell apart) is the follower's at a
        // corner or a doorway, not a stretch along another boundary: a
        // chained boundary puts at least a line's worth there in one run.
        // Counted per swing: a trace through the six rooms of `office`
        // swung 5 points out in all over 966 and was refused when the
        // points across were summed.
        let minority = longest[usize::from(inside < outside)];
        if minority.points >= (self.params.sampling_window / 2).max(1) {
            return Err(format!(
                "the robot's path crosses the outline ({inside} points inside, {outside} outside, {} in a row from ({:.3}, {:.3}), up to {:.3} m across): it chains other boundaries",
                minority.points, minority.from.0, minority.from.1, minority.depth
            ));
        }
        Ok(match inside.cmp(&outside) {
            std::cmp::Ordering::Greater => Some(BoundaryKind::Enclosure),
            std::cmp::Ordering::Less => Some(BoundaryKind::Obstacle),
            std::cmp::Ordering::Equal => None,
        })
    }

    /// Whether a closed outline explains the incoherency that started the
    /// episode: its point lies within `reach` of the outline (or inside an
    /// obstacle's). An outline of another boundary — the nearest one, an
    /// obstacle already in the map — leaves the unknown obstacle unmodelled.
    fn explains_target(&self, polygon: &RectilinearPolygon) -> Result<(), String> {
        let Some((x, y)) = self.target else {
            return Ok(());
        };
        let d = distance_to_outline(polygon, (x, y));
        let robot_inside = self
            .path
            .last()
            .is_some_and(|&(px, py)| polygon.contains(px, py));
        if d <= self.params.reach || (!robot_inside && polygon.contains(x, y)) {
            Ok(())
        } else {
            Err(format!(
                "the outline passes {d:.3} m from the incoherency at ({x:.3}, {y:.3}): another boundary"
            ))
        }
    }

    /// An accepted line: follow it to its end, and add it to the outline —
    /// after a bridging edge if it is parallel to the previous one.
    ///
    /// The previous edge is the last line, or the line that passed the
    /// first closing test: the same rules apply to a line parallel to that
    /// one, and the bridge between them takes the second closing test.
    fn on_line(&mut self, line: AxisLine, axis: f64) -> Step {
        self.phase = Phase::Following { axis };
        self.next_face = None;
        self.previous_follow_start =
            std::mem::replace(&mut self.follow_path_start, self.path.len());
        self.edge_registrations = 0;
        self.step_run = None;
        let stepped = self.stepped.take();
        self.edge_wall.clear();
        self.edge_travel = 0.0;
        self.edge_wall_frames = 0;
        self.edge_wall_dt = 0.0;
        self.edge_residuals = (0, 0.0, 0.0);
        self.windows.clear();
        let wall_ahead_seen = std::mem::replace(&mut self.wall_ahead_seen, false);
        self.edge_axis = Some(axis);
        // The turn from the last edge's axis to this one's.
        let heading = self.turned
            - self
                .last_pose
                .map_or(0.0, |p| normalize_angle(p.theta - axis));
        let turn = self.edge_heading.replace(heading).map(|h| heading - h);
        let known = self.alignable(&line);
        let (aligned, with) = align(line, &known, self.params.d_epsilon);
        self.fitted.push(aligned);
        let previous = match self.closing {
            Some(first_again) => Some((first_again, Some(0))),
            None => self.lines.last().map(|l| (*l, Some(self.lines.len() - 1))),
        };
        let last_index = previous.and_then(|(_, i)| i);
        if with.is_some() && with != last_index {
            // The wall fitted beside the robot is one met earlier (not the
            // edge just followed, whose re-fit measures only the fit's
            // noise): where the fit put it is odometry's drift across it
            // since. Half of it is corrected, as for the heading: one fit
            // is not exact.
            let drift = 0.5 * (aligned.offset - line.offset);
            self.position_correction = Some(match line.orientation {
                Orientation::Horizontal => (0.0, drift),
                Orientation::Vertical => (drift, 0.0),
            });
        }
        if let Some(j) = self.inner_lap_back_to(&aligned) {
            // Back on a wall of this trace after going round a loop of it
            // (a room whose doorway the follower passed): the lines since
            // are that loop, which the robot goes round again or leaves by
            // the doorway. Only the last time round is kept; with every lap,
            // the outline went round the room two or three times, each a
            // little different, and was refused (`office` seeds 8–10: a
            // building's 3,600 s trace thrown away).
            tracing::debug!(
                line = j + 1,
                dropped = self.lines.len() - j - 1,
                offset_mm = (aligned.offset * 1000.0).round(),
                "the trace came round a loop of its boundary: its lines since dropped"
            );
            self.lines.truncate(j + 1);
            self.faces.truncate(j + 1);
            return Step::NOTHING;
        }
        if let Some((last, last_index)) = previous {
            if last.orientation == aligned.orientation {
                // Round the end of a thin wall the robot ends up on the
                // other face: that is an edge (the wall's end), however
                // close the two faces are — and the far face is not
                // snapped onto the near one (they may lie within d_ε).
                let reversed = self.went_round(&last, &line);
                let next = if reversed { line } else { aligned };
                let step = (next.offset - last.offset).abs();
                let bridge = self
                    .bridge(&last, &next)
                    .or_else(|| self.stepped_bridge(stepped, &last, &next));
                tracing::debug!(
                    last_mm = (last.offset * 1000.0).round(),
                    next_mm = (next.offset * 1000.0).round(),
                    step_mm = (step * 1000.0).round(),
                    reversed,
                    turn_deg = turn.map(|t| t.to_degrees().round()),
                    wall_ahead_seen,
                    bridged = bridge.is_some(),
                    closing = self.closing.is_some(),
                    before = ?self.edge_end.map(|(x, y)| ((x * 1000.0).round(), (y * 1000.0).round())),
                    now = ?self.path.last().map(|&(x, y)| ((x * 1000.0).round(), (y * 1000.0).round())),
                    "parallel line"
                );
                if !reversed && self.turned_round_in_the_open(&last, &next, turn, wall_ahead_seen) {
                    return Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(
                        format!(
                            "the robot turned round towards the wall side between two facing walls at {:.3} and {:.3} m with no wall ahead: it left the boundary across a passage",
                            last.offset, next.offset
                        ),
                    )));
                }
                // A closing candidate that only lay within reach of the
                // first line (the wall a stub juts from, beside the stub's
                // end the trace began on) is not the first line: the first
                // line itself, met again after it, is a new edge, and the
                // one between them is bridged — taken for the candidate
                // re-fitted, it was ignored, and the trace circled the stub
                // until its budget ran out.
                let same_edge = with == last_index
                    && self
                        .closing
                        .is_none_or(|candidate| candidate.offset == aligned.offset);
                if !reversed && (same_edge || step <= self.params.max_jog) {
                    // The same edge again (the heading wobbled back), or one
                    // with a step too small to model: keep following it.
                    return Step::NOTHING;
                }
                let Some(bridge) = bridge else {
                    // The robot never crossed between them: the same wall,
                    // fitted again a few cells off (the grid's blur, the
                    // heading's wobble) — unless the step is beyond what
                    // the window can see, which is another boundary.
                    if !reversed && step <= self.params.reach {
                        return Step::NOTHING;
                    }
                    return self.add_line(line);
                };
                // A short edge (a step, the end of a thin obstacle, a short
                // wall between two corners) was passed without a steady
                // heading: bridge it where the robot ran along it. After a
                // first closing candidate the bridge is the second line met
                // again — the end of a thin wall the trace began beside —
                // or shows the candidate was a coincidence.
                self.next_face =
                    Some(self.face(bridge.orientation, (next.offset - last.offset).signum()));
                let added = self.add_line(bridge);
                self.next_face = None;
                if let done @ Step::Done(_) = added {
                    return done;
                }
                // The next corner is at the far end of the bridge, where the
                // robot met the new line.
                self.edge_end = self.path.last().copied();
                if reversed {
                    return self.push_line(line, None);
                }
            }
        }
        self.add_line(line)
    }

    /// The edge between `last` and a parallel `next` at the step the raw
    /// readings measured ([`ObstacleModeller::wall_stepped`]): where the
    /// side sensors first saw the wall off `last` (its end is abeam then),
    /// if `next` lies where they saw the wall after it (within `max_jog`).
    fn stepped_bridge(
        &self,
        stepped: Option<(f64, Point)>,
        last: &AxisLine,
        next: &AxisLine,
    ) -> Option<AxisLine> {
        let (wall, (x, y)) = stepped?;
        if (next.offset - wall).abs() > self.params.max_jog {
            return None;
        }
        Some(match last.orientation {
            Orientation::Horizontal => AxisLine {
                orientation: Orientation::Vertical,
                offset: x,
                from: last.offset.min(next.offset),
                to: last.offset.max(next.offset),
            },
            Orientation::Vertical => AxisLine {
                orientation: Orientation::Horizontal,
                offset: y,
                from: last.offset.min(next.offset),
                to: last.offset.max(next.offset),
            },
        })
    }

    /// Whether the robot, now between `last` and a parallel `next` that
    /// face each other, got there by a half turn towards the wall side
    /// (`turn`, radians, from `last`'s axis to `next`'s) with no wall ahead
    /// of it along `last` (`wall_ahead_seen`). Between two facing walls a
    /// trace turns round only at the end of a dead end: it meets the end
    /// wall ahead, and rounds it away from the wall side (two concave
    /// corners) or on the spot. A half turn towards the wall side with
    /// nothing ahead is no corner of any boundary: the follower lost its
    /// wall in the open (a sonar's echo lost at a yaw, taken for a convex
    /// corner), turned and took the far side of a passage for its wall.
    /// Every line after that chains another boundary: `generated:nomad200:10`
    /// traced the free-standing wall beyond for 5,000 s, until its budget
    /// ran out.
    fn turned_round_in_the_open(
        &self,
        last: &AxisLine,
        next: &AxisLine,
        turn: Option<f64>,
        wall_ahead_seen: bool,
    ) -> bool {
        let (Some(turn), Some(&(x, y))) = (turn, self.path.last()) else {
            return false;
        };
        let across = match last.orientation {
            Orientation::Horizontal => y,
            Orientation::Vertical => x,
        };
        let between = (across - last.offset) * (across - next.offset) < 0.0;
        let toward = match self.side.unwrap_or(self.params.default_side) {
            WallSide::Left => 1.0,
            WallSide::Right => -1.0,
        };
        // One half turn (a spin on the spot may add whole turns, which say
        // nothing of the way round).
        let half_turn = toward * turn;
        between
            && !wall_ahead_seen
            && half_turn > std::f64::consts::FRAC_PI_2
            && half_turn < 1.5 * std::f64::consts::PI
    }

    /// Whether `frame` ranges a wall ahead of the robot (heading along the
    /// edge) within the reach of its centre, by a sensor whose whole cone lies within [`AHEAD_CONE`] of
    /// the heading (a sonar's echo may come from anywhere in its cone: a
    /// forward-side sonar ranges the wall followed, a stand-off aside).
    fn ranges_a_wall_ahead(&self, frame: &SensorFrame) -> bool {
        let near = self.params.reach;
        self.params.wall_tracker.beams(frame).iter().any(|b| {
            b.facing.abs() + b.half_cone <= AHEAD_CONE
                && (b.x + b.range * b.facing.cos()).hypot(b.y + b.range * b.facing.sin()) <= near
        })
    }

    /// Whether the robot, between the end of the edge on `last` and now on
    /// `next` (parallel to it), changed sides: it went round the end of a
    /// thin obstacle rather than along a step.
    fn went_round(&self, last: &AxisLine, next: &AxisLine) -> bool {
        let normal = |&(x, y): &Point| match last.orientation {
            Orientation::Horizontal => y,
            Orientation::Vertical => x,
        };
        let (Some(before), Some(now)) = (self.edge_end.as_ref(), self.path.last()) else {
            return false;
        };
        let (lo, hi) = (last.offset.min(next.offset), last.offset.max(next.offset));
        let outside = |v: f64| v < lo || v > hi;
        let (before, now) = (normal(before), normal(now));
        // Between two facing walls (a dead end) the robot changes sides
        // too, but stays between them.
        outside(before) && outside(now) && (before - last.offset) * (now - next.offset) < 0.0
    }

    /// The robot's typical distance from the boundary it follows: the median
    /// of what it kept along accepted lines, or half the reach before any
    /// was measured.
    pub fn stand_off(&self) -> f64 {
        if self.stand_off.is_empty() {
            return self.params.reach / 2.0;
        }
        let mut d = self.stand_off.clone();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }

    /// The edge between two parallel lines `last` and `next` that the robot
    /// passed without fitting it: perpendicular to both, spanning them, at
    /// the robot's transit path (the path since the previous edge ended,
    /// where it lies between the two lines) moved by the stand-off towards
    /// the wall side. `None` if the path never ran between them (the robot
    /// jumped to another boundary rather than round a short edge).
    fn bridge(&self, last: &AxisLine, next: &AxisLine) -> Option<AxisLine> {
        // Across the parallel lines is the path's coordinate `normal`; along
        // them, `along` locates the bridge.
        let split = |&(x, y): &Point| match last.orientation {
            Orientation::Horizontal => (y, x),
            Orientation::Vertical => (x, y),
        };
        // The robot crosses from its track beside `last` (where that edge
        // ended) to its track beside `next` (where it is now): a step's
        // tracks lie a stand-off off the lines, on the same side, so the
        // lines themselves would bound the wrong band. Between two facing
        // walls (a dead end) both tracks lie between the lines, and the
        // robot turns wherever between them: the lines bound it. And a
        // track that did not move across by half the step is no step: the
        // same wall fitted again a few cells off.
        let (lo, hi) = (last.offset.min(next.offset), last.offset.max(next.offset));
        let between = |v: f64| v > lo && v < hi;
        let (from, to) = match (self.edge_end.as_ref(), self.path.last()) {
            (Some(end), Some(now))
                if !(between(split(end).0) && between(split(now).0))
                    && (split(now).0 - split(end).0).abs() >= 0.5 * (hi - lo) =>
            {
                (split(end).0, split(now).0)
            }
            _ => (last.offset, next.offset),
        };
        let (lo, hi) = (from.min(to), from.max(to));
        let span = hi - lo;
        let transit = self.path.get(self.edge_end_path.saturating_sub(1)..)?;
        let mut along: Vec<f64> = transit
            .iter()
            .map(split)
            .filter(|(normal, _)| *normal > lo + 0.25 * span && *normal < hi - 0.25 * span)
            .map(|(_, a)| a)
            .collect();
        if along.is_empty() {
            return None;
        }
        along.sort_by(f64::total_cmp);
        let at = along[along.len() / 2];
        // Travel across the lines is `towards` (±1 along the normal axis);
        // the wall is to its right or left.
        let towards = (to - from).signum();
        let side = self.side.unwrap_or(self.params.default_side);
        let wall = match (last.orientation, side) {
            // Travel (0, s): right is (s, 0), left is (−s, 0).
            (Orientation::Horizontal, WallSide::Right) => towards,
            (Orientation::Horizontal, WallSide::Left) => -towards,
            // Travel (s, 0): right is (0, −s), left is (0, s).
            (Orientation::Vertical, WallSide::Right) => -towards,
            (Orientation::Vertical, WallSide::Left) => towards,
        };
        let orientation = match last.orientation {
            Orientation::Horizontal => Orientation::Vertical,
            Orientation::Vertical => Orientation::Horizontal,
        };
        Some(AxisLine {
            orientation,
            offset: at + wall * self.stand_off(),
            from: last.offset.min(next.offset),
            to: last.offset.max(next.offset),
        })
    }

    /// Whether `line` is line `k` of this trace seen again: parallel and
    /// within 2 d_ε. The closing tests use it beside d_ε alignment: the
    /// first line, fitted from a grid integrated while the robot stood
    /// still, is the least accurate one, and a trace that came round to it
    /// just beyond d_ε would circle the obstacle again.
    fn meets_trace_line(&self, line: &AxisLine, k: usize) -> bool {
        self.lines.get(k).is_some_and(|l| {
            l.orientation == line.orientation
                && (l.offset - line.offset).abs() <= 2.0 * self.params.d_epsilon
        })
    }

    /// Whether `line` may be line `k` of this trace met again after a lap
    /// round the boundary: parallel and within the reach. Over a lap the
    /// odometry drifts by more than d_ε (centimetres over the ten metres
    /// of a Khepera room's walls), so alone this is a candidate, not a
    /// closing: the second line must also be back where the robot turned
    /// onto it ([`Self::back_at_first_corner`]).
    fn meets_after_a_lap(&self, line: &AxisLine, k: usize) -> bool {
        self.lines.get(k).is_some_and(|l| {
            l.orientation == line.orientation && (l.offset - line.offset).abs() <= self.params.reach
        })
    }

    /// The line of this trace that `line` meets again after going round a
    /// loop of the boundary (a room whose doorway the follower passed), if
    /// any: the latest line before the last three, not the first (that
    /// is the closing test's), of the same orientation and face, within d_ε
    /// across and fitted along the same stretch of wall (collinear walls of
    /// one face — a corridor's wall between doorways — lie apart along it).
    /// A loop that passes the trace's start is no inner loop: the trace is
    /// coming round to where it began (onto a line after its first, where
    /// the robot rounded the first corners without a fit).
    fn inner_lap_back_to(&self, line: &AxisLine) -> Option<usize> {
        if self.closing.is_some() {
            return None;
        }
        let side = self.face_now(line);
        let start = self.path.get(self.trace_path_start).copied()?;
        let j = (1..self.lines.len().saturating_sub(3)).rev().find(|&j| {
            let earlier = &self.lines[j];
            earlier.orientation == line.orientation
                && (earlier.offset - line.offset).abs() < self.params.d_epsilon
                && self.faces.get(j).is_some_and(|f| f * side > 0.0)
                && line.from.min(line.to) < earlier.from.max(earlier.to)
                && earlier.from.min(earlier.to) < line.from.max(line.to)
        })?;
        let passes_start = self.lines[j..]
            .iter()
            .any(|l| l.distance_to(start) <= self.params.max_corner_distance);
        (!passes_start).then_some(j)
    }

    /// Whether the robot is within the corner distance of the trace's first
    /// corner (where its first two lines meet): where a lap ends.
    fn back_at_first_corner(&self) -> bool {
        let (Some(first), Some(second)) = (self.lines.first(), self.lines.get(1)) else {
            return false;
        };
        let (Ok(at), Some(&(x, y))) = (corner(first, second), self.path.last()) else {
            return false;
        };
        (at.0 - x).hypot(at.1 - y) <= self.params.max_corner_distance
    }

    /// Aligns a line (d_ε), checks it against the previous one, applies the
    /// closing test and appends it.
    fn add_line(&mut self, line: AxisLine) -> Step {
        let known = self.alignable(&line);
        let (line, with) = align(line, &known, self.params.d_epsilon);
        let line = if with.is_none() {
            self.off_the_far_face(line)
        } else {
            line
        };
        self.push_line(line, with)
    }

    /// Which way a face looks (±1 across its line: the side the robot is
    /// on) when the robot travels along it in direction `travel` (±1 along
    /// the axis) with the wall on its side.
    fn face(&self, orientation: Orientation, travel: f64) -> f64 {
        let right = match self.side.unwrap_or(self.params.default_side) {
            WallSide::Right => 1.0,
            WallSide::Left => -1.0,
        };
        match orientation {
            // Heading +x the right hand is −y: a wall on the right lies
            // below the robot.
            Orientation::Horizontal => travel * right,
            // Heading +y the right hand is +x: a wall on the right lies
            // beyond the robot.
            Orientation::Vertical => -travel * right,
        }
    }

    /// The face of `line` as the robot follows it now: a bridge's, set by
    /// [`Self::on_line`]; otherwise the side of the line the robot is on,
    /// or, within a cell of the line, the way the path ran along it over
    /// the last frames (0 if it did not run along it).
    fn face_now(&self, line: &AxisLine) -> f64 {
        if let Some(face) = self.next_face {
            return face;
        }
        // The robot follows a face from the side it looks to: where it is
        // says which, once it is a cell off the line. The way it ran says so
        // only once it has run along the line: a line fitted just after a
        // corner, ahead of the robot, got the face of the edge before it
        // (`office` seed 4: the room side of the corridor's wall taken for
        // the corridor side, both faces snapped together and the wall
        // dropped from the outline).
        if let Some(&(x, y)) = self.path.last() {
            let across = match line.orientation {
                Orientation::Horizontal => y - line.offset,
                Orientation::Vertical => x - line.offset,
            };
            if across.abs() >= self.params.cell_size {
                return across.signum();
            }
        }
        let n = self.path.len();
        let (Some(&(x0, y0)), Some(&(x1, y1))) = (
            self.path.get(n.saturating_sub(FACE_FRAMES)),
            self.path.last(),
        ) else {
            return 0.0;
        };
        let along = match line.orientation {
            Orientation::Horizontal => x1 - x0,
            Orientation::Vertical => y1 - y0,
        };
        if along.abs() < 1e-9 {
            return 0.0;
        }
        self.face(line.orientation, along.signum())
    }

    /// The lines `line` may be aligned with: this trace's lines, then the
    /// map's, by index as [`align`] reports it. A line of this trace
    /// parallel to `line` with its face looking the other way (the robot
    /// was on its other side) is a thin wall's other face (the line before
    /// the last: the near face of a wall whose end the last line is), or
    /// another wall's, never this line fitted again: it is kept in place
    /// (for the indices) but can match nothing. A line's extent is only
    /// its fit's few frames, so no overlap is asked for.
    /// Snapped onto it, a wall between two rooms had no thickness: `office`
    /// seed 3's trace through every room put both faces of the 15 cm wall
    /// between its lower rooms, and the corridor's lower wall and the
    /// rooms' top walls, on one line each, and its outline dropped that
    /// wall and half the building with it.
    fn alignable(&self, line: &AxisLine) -> Vec<AxisLine> {
        let side = self.face_now(line);
        let far = self.far_faces(line, side);
        self.lines
            .iter()
            .enumerate()
            .map(|(k, l)| {
                if far.contains(&k) {
                    AxisLine {
                        offset: f64::NAN,
                        ..*l
                    }
                } else {
                    *l
                }
            })
            .chain(self.existing.iter().copied())
            .collect()
    }

    /// The indices of this trace's lines that are the other face of the
    /// wall `line` (whose face looks `side`) is a face of: see
    /// [`Self::alignable`].
    fn far_faces(&self, line: &AxisLine, side: f64) -> Vec<usize> {
        let before_last = self.lines.len().checked_sub(2);
        self.lines
            .iter()
            .enumerate()
            .filter(|&(k, l)| {
                let face = self.faces.get(k).copied().unwrap_or(0.0);
                l.orientation == line.orientation
                    && face * side < 0.0
                    && (self.params.far_faces_anywhere || Some(k) == before_last)
            })
            .map(|(k, _)| k)
            .collect()
    }

    /// A face of a thin wall is at least a cell (the grid's resolution)
    /// beyond the wall's other face, towards the robot: fitted within that
    /// of it, or behind it (the fit's noise is a few millimetres, a
    /// Khepera world's thin walls 2 cm), the outline would fold over itself.
    /// The other face: the nearest of [`Self::far_faces`] within d_ε.
    fn off_the_far_face(&self, line: AxisLine) -> AxisLine {
        let side = self.face_now(&line);
        let thin = self.params.cell_size;
        let near = self
            .far_faces(&line, side)
            .into_iter()
            .filter_map(|k| self.lines.get(k))
            .filter(|l| (line.offset - l.offset).abs() < self.params.d_epsilon)
            .min_by(|a, b| {
                (line.offset - a.offset)
                    .abs()
                    .total_cmp(&(line.offset - b.offset).abs())
            })
            .filter(|l| (line.offset - l.offset) * side < thin);
        match near {
            Some(l) => AxisLine {
                offset: l.offset + side * thin,
                ..line
            },
            None => line,
        }
    }

    /// [`Self::add_line`] for a line already aligned: `with` is the index
    /// (this trace's lines, then the map's) of the line it was aligned with.
    /// Where the path since the previous edge began went deepest inside
    /// that edge, `self.lines[i]`, run on to the corner `at` with the next
    /// line, if deeper than d_ε: how deep, and the point. The robot's
    /// centre never comes nearer a wall than its body radius, so a path on
    /// the wall's side of the edge between its two corners says the corner
    /// is not one: the robot lost the obstacle at its end and took the
    /// next boundary it met for the obstacle's next face. `office` seed 8
    /// lost a table's corner in the 1.25 m passage to the room's wall,
    /// and took that wall for the table's: 5,100 s round the building,
    /// for an outline that could never explain the table. A bridge is
    /// placed after the robot ran along the next line (the far face of a
    /// thin wall, inside the near face run on), so it is not checked.
    fn path_inside_edge(&self, i: usize, at: Point) -> Option<(f64, Point)> {
        if self.next_face.is_some() {
            return None;
        }
        let edge = self.lines.get(i)?;
        let face = *self.faces.get(i)?;
        if face == 0.0 {
            return None;
        }
        // The edge's other end: its corner with the line before, else the
        // end of its fit farther from `at`.
        let along_at = match edge.orientation {
            Orientation::Horizontal => at.0,
            Orientation::Vertical => at.1,
        };
        let start = match i.checked_sub(1).and_then(|j| self.lines.get(j)) {
            Some(before) => match (corner(before, edge), edge.orientation) {
                (Ok(c), Orientation::Horizontal) => c.0,
                (Ok(c), Orientation::Vertical) => c.1,
                (Err(_), _) => return None,
            },
            None if (edge.from - along_at).abs() > (edge.to - along_at).abs() => edge.from,
            None => edge.to,
        };
        let tolerance = self.params.d_epsilon;
        let (lo, hi) = if start < along_at {
            (start, along_at - tolerance)
        } else {
            (along_at + tolerance, start)
        };
        self.path
            .get(self.previous_follow_start..)?
            .iter()
            .filter_map(|&(x, y)| {
                let (along, across) = match edge.orientation {
                    Orientation::Horizontal => (x, y),
                    Orientation::Vertical => (y, x),
                };
                let depth = -face * (across - edge.offset);
                (along > lo && along < hi && depth > tolerance).then_some((depth, (x, y)))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }

    fn push_line(&mut self, line: AxisLine, with: Option<usize>) -> Step {
        // The previous edge: the line that passed the first closing test, if any.
        let previous = self
            .closing
            .map(|l| (l, Some(0)))
            .or_else(|| self.lines.last().map(|l| (*l, Some(self.lines.len() - 1))));
        if let Some((last, last_index)) = previous {
            if last.orientation == line.orientation {
                if with == last_index {
                    return Step::NOTHING;
                }
                return Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(format!(
                    "two consecutive parallel edges at {:.3} and {:.3} m with no corner between",
                    last.offset, line.offset
                ))));
            }
            if let (Ok(at), Some(end)) = (corner(&last, &line), self.edge_end) {
                let distance = (at.0 - end.0).hypot(at.1 - end.1);
                if distance > self.params.max_corner_distance {
                    return Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(
                        format!(
                            "corner ({:.3}, {:.3}) lies {distance:.3} m from where the edge ended: another boundary",
                            at.0, at.1
                        ),
                    )));
                }
            }
            // Only a line the map (or an aborted trace) already holds: the
            // trace can then only go round that boundary, to an outline
            // that does not explain the incoherency, for the rest of its
            // budget. A new line's outline is checked when it closes.
            let known = self.params.refuse_corners_inside_edges
                && with.is_some_and(|k| k >= self.lines.len());
            if let (Ok(at), None, Some(i), true) =
                (corner(&last, &line), self.closing, last_index, known)
            {
                if let Some((depth, (x, y))) = self.path_inside_edge(i, at) {
                    return Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(
                        format!(
                            "the robot was at ({x:.3}, {y:.3}), {depth:.3} m inside the edge at {:.3} m extended to the corner ({:.3}, {:.3}): the new line is another boundary's",
                            last.offset, at.0, at.1
                        ),
                    )));
                }
            }
        }
        if let Some(first_again) = self.closing.take() {
            if with == Some(1)
                || self.meets_trace_line(&line, 1)
                || (self.meets_after_a_lap(&line, 1) && self.back_at_first_corner())
            {
                return match polygon_from_lines(&self.lines) {
                    Ok(polygon) => match self
                        .path_fits(&polygon)
                        .and_then(|side| self.explains_target(&polygon).map(|()| side))
                    {
                        Ok(side) => Step::Done(ModellingOutcome::Modelled(ObstacleModelled {
                            polygon,
                            lines: self.lines.clone(),
                            side,
                        })),
                        Err(why) => {
                            // The corners say where the outline went wrong;
                            // the path (thousands of points on a building's
                            // trace) only how long it was.
                            tracing::debug!(
                                corners = ?polygon.vertices(),
                                path_points = self.path.len().saturating_sub(self.trace_path_start),
                                "outline refused"
                            );
                            Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(why)))
                        }
                    },
                    Err(e) => Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(
                        e.to_string(),
                    ))),
                };
            }
            // The first test passed by coincidence (a collinear edge): trace on.
            self.faces.push(self.closing_face);
            self.lines.push(first_again);
        }
        let back_at_start = self.path.get(self.trace_path_start).is_some_and(|&(x, y)| {
            self.path
                .last()
                .is_some_and(|&(px, py)| (px - x).hypot(py - y) <= self.params.max_corner_distance)
        });
        if self.lines.len() >= 4
            && (with == Some(0)
                || (back_at_start && self.meets_trace_line(&line, 0))
                || self.meets_after_a_lap(&line, 0))
        {
            self.closing_face = self.face_now(&line);
            self.next_face = None;
            self.closing = Some(line);
            return Step::NOTHING;
        }
        tracing::debug!(
            orientation = ?line.orientation,
            offset_mm = (line.offset * 1000.0).round(),
            aligned = with.is_some(),
            face = self.face_now(&line),
            from_mm = (line.from * 1000.0).round(),
            to_mm = (line.to * 1000.0).round(),
            lines = self.lines.len() + 1,
            "boundary line"
        );
        if self.lines.is_empty() {
            self.trace_path_start = self.path.len();
            self.ground = NewGround::new(self.params.reach);
        }
        self.faces.push(self.face_now(&line));
        self.next_face = None;
        self.lines.push(line);
        if self.lines.len() > self.params.max_lines {
            return Step::Done(ModellingOutcome::Aborted(AbortReason::Budget));
        }
        Step::NOTHING
    }
}

/// One frame of a seek ([`ObstacleModeller::seek`]).
#[derive(Debug, Clone)]
struct SeekFrame {
    /// The axis the robot ran along.
    axis: f64,
    /// The grid's boundary points across the sampling window (odometry frame).
    points: Vec<Point>,
    /// Where the side sensors' raw ranges put the wall beside
    /// ([`ObstacleModeller::ranged_wall`]).
    ranged: Option<(Orientation, f64)>,
}

/// A run of consecutive path points on one side of a closed outline
/// ([`ObstacleModeller::path_fits`]).
#[derive(Debug, Clone, Copy, Default)]
struct Swing {
    /// How many points.
    points: usize,
    /// Where it began.
    from: Point,
    /// The farthest of its points from the outline, metres.
    depth: f64,
}

/// The distance from `(x, y)` to the nearest edge of `polygon`.
fn distance_to_outline(polygon: &RectilinearPolygon, (x, y): Point) -> f64 {
    polygon
        .edges()
        .map(|e| {
            let (a, b) = e.endpoints();
            cogmap_config::geom::box_distance((x, y), a, b)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Travel without entering new ground, in multiples of the travel that
/// found the trace's ground, after which an episode that has not closed
/// gives up: one lap is the closing test's chance and a second its retry
/// after drift. A trace round the same figure again and again (two thin
/// walls a passage apart, the follower taken from one to the other at
/// their ends: a figure of eight that never closes) otherwise ran the
/// 699 m travel budget, 5,800 s of a Nomad's run.
pub const MAX_STALE_LAPS: f64 = 2.0;

/// The ground a trace has covered: cells of the reach's size its path
/// entered, and the travel when it last entered a new one.
#[derive(Debug, Clone, Default, PartialEq)]
struct NewGround {
    /// Side of a cell, metres (the reach: a wobble of the follower stays
    /// within one).
    cell: f64,
    cells: std::collections::HashSet<(i64, i64)>,
    /// Travel since the trace began, metres.
    travel: f64,
    /// `travel` when the path last entered a new cell.
    fresh: f64,
}

impl NewGround {
    fn new(cell: f64) -> NewGround {
        NewGround {
            cell,
            ..NewGround::default()
        }
    }

    /// The robot moved `moved` metres to `at`: whether the trace has run
    /// [`MAX_STALE_LAPS`] times the travel that found its ground (at least
    /// eight cells' worth) without entering new ground.
    fn stale_after(&mut self, at: Point, moved: f64) -> bool {
        if self.cell <= 0.0 {
            return false;
        }
        self.travel += moved;
        let key = (
            (at.0 / self.cell).floor() as i64,
            (at.1 / self.cell).floor() as i64,
        );
        if self.cells.insert(key) {
            self.fresh = self.travel;
        }
        self.travel - self.fresh > (MAX_STALE_LAPS * self.fresh).max(8.0 * self.cell)
    }
}

/// A run of frames whose wall lies off the followed line (see
/// [`ObstacleModeller::wall_stepped`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct StepRun {
    /// Where the robot was on the run's first frame: where the edge ended.
    at: Point,
    /// `path.len()` then: the transit to the next face starts there.
    path_index: usize,
    /// Travel since, metres.
    travel: f64,
    /// The wall's offset (the followed line's coordinate) on the last frame.
    wall: f64,
}

/// Why the boundary-follow actor ended.
#[derive(Debug, thiserror::Error)]
pub enum BoundaryFollowError {
    /// The frame broadcast closed: sensor-poll's sender is gone for good.
    #[error("the sensor frame channel closed")]
    FramesClosed,
    /// The mode watch closed: the supervisor is gone.
    #[error("the mode channel closed")]
    ModeClosed,
    /// The motion actor's goal channel closed.
    #[error("the motion goal channel closed")]
    GoalsClosed,
    /// Nobody receives modelling outcomes any more.
    #[error("the modelling outcome channel closed")]
    OutcomesClosed,
    /// A frame the interpreter cannot use (wrong reading count, NaN pose).
    #[error("interpret: {0}")]
    Interpret(#[from] InterpretError),
}

/// The channel ends of the boundary-follow actor; the supervisor keeps the
/// originals and hands each generation clones / fresh subscriptions.
#[derive(Debug)]
pub struct BoundaryFollowEndpoints {
    /// Sensor frames from sensor-poll.
    pub frames: broadcast::Receiver<SensorFrame>,
    /// The supervisor's mode: the actor works only while `ModellingObstacle`.
    pub mode: ModeReceiver,
    /// The latest map from map-update (None before the first one), for line alignment.
    pub map: watch::Receiver<Option<MapSnapshot>>,
    /// Goals to the motion actor.
    pub goals: mpsc::Sender<MotionGoal>,
    /// The end of each episode, to map-update / the supervisor.
    pub outcomes: mpsc::Sender<ModellingOutcome>,
    /// Odometry's correction (heading drift measured along walls), applied
    /// by sensor-poll; shared by every generation.
    pub correction: std::sync::Arc<watch::Sender<PoseCorrection>>,
}

/// The boundary-follow actor's shell. Idle while exploring; on each switch
/// to [`Mode::ModellingObstacle`] it starts a fresh episode (grid reset, the
/// map's lines and the [`Landmarks`] for alignment), feeds every frame to `interpreter` and the
/// modeller, forwards goals, and sends exactly one outcome per finished
/// episode. If the mode leaves modelling first, the episode is dropped
/// without an outcome (the supervisor already moved on). Returns when
/// `cancel` fires or a channel closes.
pub async fn run(
    params: ModellerParams,
    mut interpreter: Interpreter,
    endpoints: BoundaryFollowEndpoints,
    cancel: CancellationToken,
) -> Result<(), BoundaryFollowError> {
    let BoundaryFollowEndpoints {
        frames,
        mut mode,
        map,
        goals,
        outcomes,
        correction,
    } = endpoints;
    let mut frames = frames.resubscribe();
    tracing::info!("boundary-follow started");
    let mut landmarks = Landmarks::default();
    // What the episodes found of the side sensors' precision.
    let mut ranges_precise = None;
    loop {
        // Idle until the supervisor asks for modelling.
        tokio::select! {
            biased;
            _ = cancel.cancelled() => return Ok(()),
            waited = mode.wait_for(|m| m == Mode::ModellingObstacle) => {
                waited.map_err(|_| BoundaryFollowError::ModeClosed)?;
            }
        }
        let (mut existing, target) = map
            .borrow()
            .as_ref()
            .map(|s| (s.lines.as_ref().clone(), s.incoherency))
            .unwrap_or_default();
        existing.extend_from_slice(landmarks.lines());
        tracing::info!(
            known_lines = existing.len(),
            target_mm = %target.map_or_else(|| "none".into(), |(x, y)| format!("({:.0}, {:.0})", x * 1000.0, y * 1000.0)),
            "modelling an obstacle"
        );
        interpreter.reset();
        let mut modeller = ObstacleModeller::new(params.clone(), existing)
            .with_target(target)
            .with_ranges_precise(ranges_precise);
        // Frames from before the switch are not this episode's.
        frames = frames.resubscribe();
        let mut finished = false;
        while !finished {
            tokio::select! {
                biased;
                _ = cancel.cancelled() => return Ok(()),
                changed = mode.changed() => {
                    changed.map_err(|_| BoundaryFollowError::ModeClosed)?;
                    if mode.current() != Mode::ModellingObstacle {
                        tracing::info!("modelling interrupted by a mode change");
                        break;
                    }
                }
                frame = frames.recv() => match frame {
                    Ok(frame) => {
                        // Along an accepted line the edge is followed on raw
                        // readings and odometry (paper §III-B): the network is
                        // not run, and the grid starts afresh at the edge's end.
                        let grid = if matches!(modeller.phase(), Phase::Following { .. }) {
                            interpreter.grid()
                        } else {
                            interpreter.on_frame(&frame)?
                        };
                        let step = modeller.on_frame(&frame, grid);
                        if let Some((dx, dy)) = modeller.take_position_correction() {
                            correction.send_modify(|c| *c = c.shifted((dx, dy)));
                            tracing::debug!(
                                dx_mm = (dx * 1000.0).round(),
                                dy_mm = (dy * 1000.0).round(),
                                "odometry position corrected on a known wall"
                            );
                        }
                        if let Some(delta) = modeller.take_heading_correction() {
                            let at = (frame.odometry.x, frame.odometry.y);
                            correction.send_modify(|c| *c = c.rotated_about(at, delta));
                            tracing::debug!(
                                delta_mrad = (delta * 1000.0).round(),
                                total_mrad = (correction.borrow().dtheta * 1000.0).round(),
                                "odometry heading corrected along a wall"
                            );
                        }
                        match step {
                            Step::Continue { goal, reset_grid } => {
                                if reset_grid {
                                    interpreter.reset();
                                }
                                if let Some(goal) = goal {
                                    goals.send(goal).await.map_err(|_| BoundaryFollowError::GoalsClosed)?;
                                }
                            }
                            Step::Done(outcome) => {
                                tracing::info!(%outcome, lines = modeller.lines().len(), "modelling finished");
                                landmarks.record(&outcome, modeller.fitted_lines());
                                ranges_precise = modeller.ranges_precise();
                                outcomes.send(outcome).await.map_err(|_| BoundaryFollowError::OutcomesClosed)?;
                                finished = true;
                            }
                        }
                    }
                    Err(broadcast::error::RecvError::Lagged(missed)) => {
                        tracing::debug!(missed, "boundary-follow lagged behind the sensor frames");
                    }
                    Err(broadcast::error::RecvError::Closed) => return Err(BoundaryFollowError::FramesClosed),
                },
            }
        }
        if finished {
            // Wait for the supervisor to leave modelling before a new episode can start.
            tokio::select! {
                biased;
                _ = cancel.cancelled() => return Ok(()),
                waited = mode.wait_for(|m| m != Mode::ModellingObstacle) => {
                    waited.map_err(|_| BoundaryFollowError::ModeClosed)?;
                }
            }
        }
    }
}

/// How far direction `angle` is off `axis`, as undirected lines: in
/// (−π/2, π/2].
fn off_axis(angle: f64, axis: f64) -> f64 {
    let mut off = normalize_angle(angle - axis);
    if off > std::f64::consts::FRAC_PI_2 {
        off -= std::f64::consts::PI;
    } else if off <= -std::f64::consts::FRAC_PI_2 {
        off += std::f64::consts::PI;
    }
    off
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::Orientation;
    use crate::msg::{mode_channel, ModeSender};

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("preset")
    }

    fn params() -> ModellerParams {
        ModellerParams::new(
            &khepera(),
            &MapSection::default(),
            &MotionSection::default(),
        )
    }

    /// The obstacle of the hand-made scenes: x 0.40–0.60, y 0.40–0.55.
    fn in_block(x: f64, y: f64) -> bool {
        (0.40..0.60).contains(&x) && (0.40..0.55).contains(&y)
    }

    /// A hand-made world: a perfect interpretation of `solid` integrated
    /// into the grid at `pose`, and a frame (no readings: the modeller reads
    /// only the grid and the odometry) stamped `t`.
    struct Scene {
        grid: OccupancyGrid,
        t: Duration,
    }

    impl Scene {
        fn new() -> Scene {
            let model = khepera();
            Scene {
                grid: OccupancyGrid::new(
                    model.local_grid.cells as usize,
                    model.local_grid.cell_size,
                    4.6,
                ),
                t: Duration::ZERO,
            }
        }

        fn frame(&mut self, pose: Pose, solid: fn(f64, f64) -> bool) -> SensorFrame {
            let n = self.grid.n();
            let cell = self.grid.cell_size();
            let half = n as f64 / 2.0;
            let probabilities: Vec<f64> = (0..n * n)
                .map(|k| {
                    let bx = ((k % n) as f64 + 0.5 - half) * cell;
                    let by = ((k / n) as f64 + 0.5 - half) * cell;
                    let (x, y) = pose.transform_point(bx, by);
                    if solid(x, y) {
                        0.99
                    } else {
                        0.01
                    }
                })
                .collect();
            self.grid.update(pose, &probabilities).expect("grid update");
            self.t += Duration::from_millis(100);
            SensorFrame {
                t: self.t,
                odometry: pose,
                readings: vec![],
                bumps: vec![],
            }
        }

        fn step(
            &mut self,
            modeller: &mut ObstacleModeller,
            pose: Pose,
            solid: fn(f64, f64) -> bool,
        ) -> Step {
            let frame = self.frame(pose, solid);
            let step = modeller.on_frame(&frame, &self.grid);
            if let Step::Continue {
                reset_grid: true, ..
            } = step
            {
                self.grid.clear();
            }
            step
        }
    }

    fn pose(x: f64, y: f64, theta_deg: f64) -> Pose {
        Pose {
            x,
            y,
            theta: theta_deg.to_radians(),
        }
    }

    #[test]
    fn settles_then_follows_the_wall_on_the_side_it_is_seen() {
        let mut modeller = ObstacleModeller::new(params(), vec![]);
        let mut scene = Scene::new();
        // The block's bottom edge 5 cm to the left of a robot heading +x.
        let at = pose(0.45, 0.35, 0.0);
        assert_eq!(
            scene.step(&mut modeller, at, in_block),
            Step::Continue {
                goal: Some(MotionGoal::Stop),
                reset_grid: false
            }
        );
        for _ in 1..SETTLE_FRAMES {
            assert_eq!(scene.step(&mut modeller, at, in_block), Step::NOTHING);
        }
        assert_eq!(
            scene.step(&mut modeller, at, in_block),
            Step::Continue {
                goal: Some(MotionGoal::FollowWall {
                    side: WallSide::Left
                }),
                reset_grid: false
            }
        );
        assert_eq!(modeller.side(), Some(WallSide::Left));
        assert_eq!(modeller.phase(), &Phase::Seeking);

        // Heading −x instead, the same edge is on the right.
        let mut modeller = ObstacleModeller::new(params(), vec![]);
        let mut scene = Scene::new();
        for _ in 0..=SETTLE_FRAMES {
            scene.step(&mut modeller, pose(0.45, 0.35, 180.0), in_block);
        }
        assert_eq!(modeller.side(), Some(WallSide::Right));
    }

    /// The approach's step: straight ahead at `speed`, refreshed each frame.
    fn straight_ahead(speed: f64) -> Step {
        Step::Continue {
            goal: Some(MotionGoal::Velocity(VelocityCmd {
                v: speed,
                omega: 0.0,
            })),
            reset_grid: false,
        }
    }

    /// The incoherency was seen behind the robot (at its back left): it
    /// turns on the spot towards it — left — until the point is beside
    /// it, and only then approaches; a point ahead needs no turn.
    #[test]
    fn turns_to_face_an_incoherency_seen_behind_it() {
        let p = params();
        let rate = p.approach_turn_rate;
        let speed = p.approach_speed;
        let mut modeller = ObstacleModeller::new(p, vec![]).with_target(Some((0.0, 0.15)));
        let mut scene = Scene::new();
        let nothing = |_: f64, _: f64| false;
        for _ in 0..SETTLE_FRAMES {
            scene.step(&mut modeller, pose(0.1, 0.1, 0.0), nothing);
        }
        let turn = Step::Continue {
            goal: Some(MotionGoal::Velocity(VelocityCmd {
                v: 0.0,
                omega: rate,
            })),
            reset_grid: false,
        };
        // Bearing 153° at heading 0°, still 98° at heading 55°.
        for theta in [0.0, 30.0, 55.0] {
            assert_eq!(
                scene.step(&mut modeller, pose(0.1, 0.1, theta), nothing),
                turn
            );
        }
        // At heading 70° the point lies 83° off: beside, no more turning on
        // the spot; it is 0.112 m away, beyond the 0.11 m reach, so the
        // robot drives towards it, turning at the full rate (over 45° off).
        let step = scene.step(&mut modeller, pose(0.1, 0.1, 70.0), nothing);
        let bearing = (0.05f64).atan2(-0.1) - 70f64.to_radians();
        assert_drives(&step, speed * bearing.cos(), rate);
        // Seen ahead: straight on from the start.
        let mut ahead = ObstacleModeller::new(params(), vec![]).with_target(Some((0.3, 0.1)));
        let mut scene = Scene::new();
        for _ in 0..SETTLE_FRAMES {
            scene.step(&mut ahead, pose(0.1, 0.1, 0.0), nothing);
        }
        assert_eq!(
            scene.step(&mut ahead, pose(0.1, 0.1, 0.0), nothing),
            straight_ahead(speed)
        );
    }

    /// `step` is a velocity command of `v` and `omega` (to rounding).
    fn assert_drives(step: &Step, v: f64, omega: f64) {
        match step {
            Step::Continue {
                goal: Some(MotionGoal::Velocity(cmd)),
                reset_grid: false,
            } => assert!(
                (cmd.v - v).abs() < 1e-9 && (cmd.omega - omega).abs() < 1e-9,
                "{cmd:?}, wanted v {v}, omega {omega}"
            ),
            other => panic!("{other:?} is not a velocity command"),
        }
    }

    /// The block and, 5 cm to the right of a robot at y 0.35, a wall below y 0.30.
    fn block_and_wall(x: f64, y: f64) -> bool {
        in_block(x, y) || y < 0.30
    }

    /// The incoherency's point (the block's bottom edge) lies 0.35 m ahead,
    /// beyond the reach, with the wall on the right nearer: the robot drives
    /// towards the point, steering to it, and chooses the block's side once
    /// the point is within reach — not the wall that was nearest at the start.
    #[test]
    fn drives_towards_an_incoherency_out_of_reach_before_choosing_the_boundary() {
        let p = params();
        let (rate, speed, reach) = (p.approach_turn_rate, p.approach_speed, p.reach);
        let target = (0.45, 0.40);
        let mut modeller = ObstacleModeller::new(p, vec![]).with_target(Some(target));
        let mut scene = Scene::new();
        let start = pose(0.1, 0.35, 0.0);
        for _ in 0..SETTLE_FRAMES {
            scene.step(&mut modeller, start, block_and_wall);
        }
        let bearing = (0.05f64).atan2(0.35);
        assert_drives(
            &scene.step(&mut modeller, start, block_and_wall),
            speed * bearing.cos(),
            bearing / std::f64::consts::FRAC_PI_4 * rate,
        );
        assert!(matches!(modeller.phase(), Phase::Approaching { .. }));
        // Still out of reach: still driving.
        let near = pose(0.30, 0.35, 0.0);
        assert!((target.0 - near.x).hypot(target.1 - near.y) > reach);
        assert!(matches!(
            scene.step(&mut modeller, near, block_and_wall),
            Step::Continue {
                goal: Some(MotionGoal::Velocity(VelocityCmd { v, .. })),
                ..
            } if v > 0.0
        ));
        // Within reach: the block's edge, on the left, is the boundary.
        let there = pose(0.42, 0.36, 0.0);
        assert!((target.0 - there.x).hypot(target.1 - there.y) <= reach);
        assert_eq!(
            scene.step(&mut modeller, there, block_and_wall),
            Step::Continue {
                goal: Some(MotionGoal::FollowWall {
                    side: WallSide::Left
                }),
                reset_grid: false
            }
        );
    }

    /// Held where it is (something in the way), the drive gives up after
    /// three times the straight drive's time plus a half turn, and the
    /// episode goes on with the boundary nearest the robot.
    #[test]
    fn the_drive_towards_an_incoherency_gives_up_when_the_robot_is_held() {
        let p = params();
        let patience = 3.0 * 0.35f64.hypot(0.05) / p.approach_speed
            + std::f64::consts::PI / p.approach_turn_rate;
        let mut modeller = ObstacleModeller::new(p, vec![]).with_target(Some((0.45, 0.40)));
        let mut scene = Scene::new();
        let held = pose(0.1, 0.35, 0.0);
        let mut driving = Duration::ZERO;
        let side = loop {
            match scene.step(&mut modeller, held, block_and_wall) {
                Step::Continue {
                    goal: Some(MotionGoal::Velocity(_)),
                    ..
                } => driving += Duration::from_millis(100),
                Step::Continue {
                    goal: Some(MotionGoal::FollowWall { side }),
                    ..
                } => break side,
                _ => {}
            }
            assert!(
                driving.as_secs_f64() < 2.0 * patience,
                "the drive never gave up"
            );
        };
        assert!(
            (driving.as_secs_f64() - patience).abs() <= 0.25,
            "{driving:?} vs {patience}"
        );
        assert_eq!(side, WallSide::Right);
    }

    #[test]
    fn approaches_when_nothing_is_seen_and_gives_up_on_a_budget() {
        let mut p = params();
        p.max_seek_travel = 0.1;
        let speed = p.approach_speed;
        let mut modeller = ObstacleModeller::new(p, vec![]);
        let mut scene = Scene::new();
        let nothing = |_: f64, _: f64| false;
        for _ in 0..SETTLE_FRAMES {
            scene.step(&mut modeller, pose(0.1, 0.1, 0.0), nothing);
        }
        // Straight ahead at the cruise speed, refreshed with every frame.
        for k in 0..10 {
            let step = scene.step(
                &mut modeller,
                pose(0.1 + 0.01 * k as f64, 0.1, 0.0),
                nothing,
            );
            assert_eq!(step, straight_ahead(speed));
        }
        assert!(matches!(modeller.phase(), Phase::Approaching { .. }));
        let mut last = Step::NOTHING;
        for k in 10..14 {
            last = scene.step(
                &mut modeller,
                pose(0.1 + 0.01 * k as f64, 0.1, 0.0),
                nothing,
            );
        }
        assert_eq!(
            last,
            Step::Done(ModellingOutcome::Aborted(AbortReason::LostContact))
        );
    }

    #[test]
    fn losing_the_boundary_while_seeking_aborts_with_lost_contact() {
        let p = params();
        let budget = p.max_unseen_travel;
        let mut modeller = ObstacleModeller::new(p, vec![]);
        let mut scene = Scene::new();
        for _ in 0..=SETTLE_FRAMES {
            scene.step(&mut modeller, pose(0.45, 0.35, 0.0), in_block);
        }
        assert_eq!(modeller.phase(), &Phase::Seeking);
        // Driving straight away from the block (−y): nothing in the window.
        let mut travelled = 0.0;
        let outcome = loop {
            travelled += 0.005;
            let at = pose(0.45, 0.35 - travelled, -90.0);
            if let Step::Done(o) = scene.step(&mut modeller, at, in_block) {
                break o;
            }
            assert!(travelled < 2.0 * budget, "no abort after {travelled} m");
        };
        assert_eq!(outcome, ModellingOutcome::Aborted(AbortReason::LostContact));
        assert!(
            travelled > budget,
            "aborted after {travelled} m, budget {budget} m"
        );
    }

    #[test]
    fn time_budget_aborts() {
        let mut p = params();
        p.max_duration = Duration::from_millis(250);
        let mut modeller = ObstacleModeller::new(p, vec![]);
        let mut scene = Scene::new();
        let steps: Vec<Step> = (0..4)
            .map(|_| scene.step(&mut modeller, pose(0.45, 0.35, 0.0), in_block))
            .collect();
        assert_eq!(
            steps[3],
            Step::Done(ModellingOutcome::Aborted(AbortReason::Budget))
        );
        assert!(steps[..3]
            .iter()
            .all(|s| matches!(s, Step::Continue { .. })));
    }

    /// One straight leg of a hand-made trace: heading (degrees), start, end.
    type Leg = (f64, (f64, f64), (f64, f64));

    /// Drives a hand-made, noise-free trace (obstacle on the left, 5 cm off)
    /// along `legs` of (heading, from, to), turning on the spot between them.
    fn trace(
        modeller: &mut ObstacleModeller,
        scene: &mut Scene,
        legs: &[Leg],
    ) -> Option<ModellingOutcome> {
        trace_in(modeller, scene, legs, in_block)
    }

    /// [`trace`] round another solid.
    fn trace_in(
        modeller: &mut ObstacleModeller,
        scene: &mut Scene,
        legs: &[Leg],
        solid: fn(f64, f64) -> bool,
    ) -> Option<ModellingOutcome> {
        let mut heading: Option<f64> = None;
        for &(theta, (x0, y0), (x1, y1)) in legs {
            if let Some(h) = heading {
                // Turn on the spot in 10° steps.
                let turn = normalize_angle((theta - h).to_radians()).to_degrees();
                for k in 1..=9 {
                    let a = h + turn * k as f64 / 9.0;
                    if let Step::Done(o) = scene.step(modeller, pose(x0, y0, a), solid) {
                        return Some(o);
                    }
                }
            }
            heading = Some(theta);
            let steps = ((x1 - x0).hypot(y1 - y0) / 0.005).round() as usize;
            for k in 0..=steps {
                let f = k as f64 / steps as f64;
                let at = pose(x0 + f * (x1 - x0), y0 + f * (y1 - y0), theta);
                if let Step::Done(o) = scene.step(modeller, at, solid) {
                    return Some(o);
                }
            }
        }
        None
    }

    /// Counter-clockwise around the block, 5 cm off its edges.
    const AROUND: [Leg; 4] = [
        (0.0, (0.38, 0.35), (0.65, 0.35)),
        (90.0, (0.65, 0.35), (0.65, 0.60)),
        (180.0, (0.65, 0.60), (0.35, 0.60)),
        (270.0, (0.35, 0.60), (0.35, 0.35)),
    ];

    #[test]
    fn closes_the_outline_after_meeting_the_first_and_second_lines_again() {
        let mut modeller = ObstacleModeller::new(params(), vec![]);
        let mut scene = Scene::new();
        let once = trace(&mut modeller, &mut scene, &AROUND);
        assert_eq!(once, None, "one lap alone must not close the outline");
        assert_eq!(modeller.lines().len(), 4);
        // Back along the first edge: passes the first test, still open.
        let first_again = trace(&mut modeller, &mut scene, &AROUND[..1]);
        assert_eq!(first_again, None);
        let Some(ModellingOutcome::Modelled(modelled)) =
            trace(&mut modeller, &mut scene, &AROUND[1..2])
        else {
            panic!("not closed after meeting the second line");
        };
        let orientations: Vec<Orientation> = modelled.lines.iter().map(|l| l.orientation).collect();
        assert_eq!(
            orientations,
            [
                Orientation::Horizontal,
                Orientation::Vertical,
                Orientation::Horizontal,
                Orientation::Vertical
            ]
        );
        let truth = [(0.60, 0.40), (0.60, 0.55), (0.40, 0.55), (0.40, 0.40)];
        assert_eq!(modelled.polygon.vertices().len(), 4);
        for (corner, want) in modelled.polygon.vertices().iter().zip(truth) {
            // The march finds the first occupied cell at its near edge, to a
            // quarter cell (2.5 mm) — with a perfect grid.
            assert!(
                (corner.0 - want.0).abs() <= 0.003 && (corner.1 - want.1).abs() <= 0.003,
                "corner {corner:?} vs {want:?}"
            );
        }
    }

    /// The block as the odometry sees it after a lap that drifted 4 cm
    /// in x and in y.
    fn in_block_drifted(x: f64, y: f64) -> bool {
        in_block(x - 0.04, y - 0.04)
    }

    #[test]
    fn closes_after_a_lap_that_drifted_beyond_d_epsilon() {
        let p = params();
        assert!(0.04 > 2.0 * p.d_epsilon && 0.04 <= p.reach);
        let mut modeller = ObstacleModeller::new(p, vec![]);
        let mut scene = Scene::new();
        assert_eq!(trace(&mut modeller, &mut scene, &AROUND), None);
        assert_eq!(modeller.lines().len(), 4);
        let drifted: Vec<Leg> = AROUND
            .iter()
            .map(|&(theta, (x0, y0), (x1, y1))| {
                (theta, (x0 + 0.04, y0 + 0.04), (x1 + 0.04, y1 + 0.04))
            })
            .collect();
        // The first edge again, 4 cm off: a candidate only.
        assert_eq!(
            trace_in(&mut modeller, &mut scene, &drifted[..1], in_block_drifted),
            None
        );
        // The second, 4 cm off but where the robot turned onto it: closed,
        // the first lap's lines the outline.
        let Some(ModellingOutcome::Modelled(modelled)) =
            trace_in(&mut modeller, &mut scene, &drifted[1..2], in_block_drifted)
        else {
            panic!("not closed after a drifted lap");
        };
        assert_eq!(modelled.lines.len(), 4);
        assert!(
            (modelled.lines[0].offset - 0.40).abs() <= 0.003,
            "{:?}",
            modelled.lines
        );
    }

    #[test]
    fn a_line_near_the_first_far_from_the_first_corner_does_not_close() {
        // The same lap, then the first two edges 4 cm off but met 30 cm
        // along from where the trace began (another face collinear with
        // them): the trace goes on.
        let mut modeller = ObstacleModeller::new(params(), vec![]);
        let mut scene = Scene::new();
        assert_eq!(trace(&mut modeller, &mut scene, &AROUND), None);
        modeller.path.push((1.5, 1.5));
        // (No edge end: the corner-distance check is not what is tested.)
        modeller.edge_end = None;
        let first = modeller.lines()[0];
        let second = AxisLine {
            offset: modeller.lines()[1].offset + 0.04,
            ..modeller.lines()[1]
        };
        assert!(modeller.meets_after_a_lap(&second, 1));
        assert!(!modeller.back_at_first_corner());
        modeller.closing = Some(first);
        assert_eq!(modeller.push_line(second, None), Step::NOTHING);
        assert_eq!(modeller.lines().len(), 6);
    }

    #[test]
    fn new_lines_align_with_the_maps_lines_within_d_epsilon() {
        // The map already has the block's bottom edge 1 cm lower (< d_ε = 1.5 cm)
        // and a vertical line far from any edge.
        let known = vec![
            AxisLine {
                orientation: Orientation::Horizontal,
                offset: 0.39,
                from: 0.0,
                to: 1.0,
            },
            AxisLine {
                orientation: Orientation::Vertical,
                offset: 0.9,
                from: 0.0,
                to: 1.0,
            },
        ];
        let mut modeller = ObstacleModeller::new(params(), known);
        let mut scene = Scene::new();
        trace(&mut modeller, &mut scene, &AROUND[..2]);
        let lines = modeller.lines();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].offset, 0.39, "aligned with the map's line");
        assert!(
            (lines[1].offset - 0.60).abs() <= 0.003,
            "kept: {}",
            lines[1].offset
        );
    }

    #[test]
    fn following_ends_when_the_heading_leaves_the_line() {
        let mut modeller = ObstacleModeller::new(params(), vec![]);
        let mut scene = Scene::new();
        trace(&mut modeller, &mut scene, &AROUND[..1]);
        assert_eq!(modeller.phase(), &Phase::Following { axis: 0.0 });
        // Wobbling 30° off the line is still the same edge…
        assert_eq!(
            scene.step(&mut modeller, pose(0.65, 0.35, 30.0), in_block),
            Step::NOTHING
        );
        // …turning past 50° ends it: the grid is reset for the next edge.
        assert_eq!(
            scene.step(&mut modeller, pose(0.65, 0.35, 60.0), in_block),
            Step::Continue {
                goal: None,
                reset_grid: true
            }
        );
        assert_eq!(modeller.phase(), &Phase::Seeking);
    }

    /// A modeller that traced four edges round a block on the left:
    /// y 0.40, x 0.70, y 0.60, x 0.30.
    fn round_a_block() -> ObstacleModeller {
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Left);
        m.lines = vec![
            horizontal(0.40),
            vertical(0.70),
            horizontal(0.60),
            vertical(0.30),
        ];
        m
    }

    /// A modeller that followed `line` on the left at `stand_off` along
    /// `track`, whose edge ended at the track's last point.
    fn after_an_edge(line: AxisLine, stand_off: f64, track: Vec<Point>) -> ObstacleModeller {
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Left);
        m.lines.push(line);
        m.stand_off = vec![stand_off; 8];
        m.edge_end = track.last().copied();
        m.path = track;
        m.edge_end_path = m.path.len();
        m
    }

    /// A block (x 0.40–0.60, y 0.40–0.55) traced clockwise, the wall on the
    /// right: its top, right and bottom faces. Past the bottom face's end
    /// the robot swings north; a vertical line then closes the bottom face
    /// at a corner. The block's own left face (x 0.40) is its next edge.
    /// The wall of the room at x 0.30, already in the map, is not: the
    /// corner it makes runs the bottom face on to x 0.30, and the robot's
    /// swing north lies inside that — another boundary, taken for the
    /// block's face. A line the map does not hold is left to the closing
    /// tests (and every line, for a robot without wall tracking).
    #[test]
    fn a_corner_that_runs_the_edge_on_past_where_the_robot_went_is_refused() {
        let (h, v) = (horizontal, vertical);
        let room_wall = AxisLine {
            orientation: Orientation::Vertical,
            offset: 0.30,
            from: 0.0,
            to: 1.0,
        };
        let modeller_with = |refuse: bool| {
            let p = ModellerParams {
                refuse_corners_inside_edges: refuse,
                ..params()
            };
            let mut m = ObstacleModeller::new(p, vec![room_wall]);
            m.side = Some(WallSide::Right);
            m.lines = vec![h(0.55), v(0.60), h(0.40)];
            m.faces = vec![1.0, 1.0, -1.0];
            // Along the bottom face westward at the stand-off, then round
            // its end and north, 3 cm west of the block's left face.
            let along = (0..=10).map(|k| (0.58 - 0.02 * k as f64, 0.37));
            let swing = (0..=8).map(|k| (0.37, 0.37 + 0.01 * k as f64));
            m.path = along.chain(swing).collect();
            m.previous_follow_start = 0;
            m.edge_end = Some((0.38, 0.37));
            m
        };
        let modeller = || modeller_with(true);
        let block_face = AxisLine {
            orientation: Orientation::Vertical,
            offset: 0.40,
            from: 0.42,
            to: 0.46,
        };
        let step = modeller().push_line(block_face, None);
        assert!(!matches!(step, Step::Done(_)), "the block's face: {step:?}");
        // Aligned with the map's wall: index 3, after the trace's 3 lines.
        let known = Some(3);
        match modeller().push_line(room_wall, known) {
            Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(why))) => {
                assert!(why.contains("another boundary's"), "{why}");
            }
            step => panic!("the room's wall taken for the block's: {step:?}"),
        }
        // The same swing short of the bottom face's line (a concave corner
        // with that wall) is outside the edge: accepted.
        let mut m = modeller();
        for p in &mut m.path[11..] {
            p.1 = 0.37 - (p.1 - 0.37);
        }
        let step = m.push_line(room_wall, known);
        assert!(
            !matches!(step, Step::Done(_)),
            "south of the edge: {step:?}"
        );
        let step = modeller().push_line(room_wall, None);
        assert!(!matches!(step, Step::Done(_)), "a new line: {step:?}");
        // Off (robots without wall tracking), the corner is left to the
        // closing tests.
        let step = modeller_with(false).push_line(room_wall, known);
        assert!(!matches!(step, Step::Done(_)), "off: {step:?}");
    }

    /// A line fitted just after a concave corner lies ahead of the robot,
    /// whose last frames ran along the edge before it (up a room's left
    /// wall, swinging back left as it turned): its face is the side of the
    /// line the robot is on (below the room's top wall), not the one its
    /// travel along the new line would give.
    #[test]
    fn a_line_fitted_just_after_a_corner_takes_the_face_of_the_side_the_robot_is_on() {
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Left);
        m.path = (0..=10)
            .map(|k| {
                let f = k as f64 / 10.0;
                (0.77 - 0.17 * f, 3.3 + 0.72 * f)
            })
            .collect();
        let top_wall = AxisLine {
            orientation: Orientation::Horizontal,
            offset: 4.6,
            from: 0.3,
            to: 0.95,
        };
        assert_eq!(m.face_now(&top_wall), -1.0);
        // Along the wall's other face, above it, the other way.
        m.path = vec![(2.2, 5.2), (1.4, 5.2)];
        assert_eq!(m.face_now(&top_wall), 1.0);
    }

    /// A trace that came from a corridor (lines 0–1), went round a room
    /// (x 0–4, y 0–3: lines 2–5) and is back on the room's left wall: the
    /// lines since that wall are a loop, dropped for the next time round.
    /// Not so for a collinear wall of the same face apart along it, the
    /// wall's other face, or a loop that passes where the trace began.
    #[test]
    fn a_trace_back_on_a_wall_after_going_round_a_room_keeps_one_time_round() {
        let h = |y: f64, from: f64, to: f64| AxisLine {
            orientation: Orientation::Horizontal,
            offset: y,
            from,
            to,
        };
        let v = |x: f64, from: f64, to: f64| AxisLine {
            orientation: Orientation::Vertical,
            offset: x,
            from,
            to,
        };
        let modeller = |start: Point, x: f64| {
            let mut m = ObstacleModeller::new(params(), vec![]);
            m.side = Some(WallSide::Left);
            m.lines = vec![
                v(10.0, 0.0, 1.0),
                h(5.0, 9.0, 8.0),
                v(0.0, 1.0, 2.0),
                h(3.0, 1.0, 2.0),
                v(4.0, 2.0, 1.0),
                h(0.0, 3.0, 2.0),
            ];
            let travel = [1.0, -1.0, 1.0, 1.0, -1.0, -1.0];
            m.faces = m
                .lines
                .iter()
                .zip(travel)
                .map(|(l, t)| m.face(l.orientation, t))
                .collect();
            // Where the trace began, then the robot on the room's left wall.
            m.path = vec![start];
            m.path.extend((0..=10).map(|k| (x, 1.0 + 0.05 * k as f64)));
            m
        };
        let far = (10.5, 0.0);
        let m = modeller(far, 0.5);
        assert_eq!(m.inner_lap_back_to(&v(0.0, 1.1, 1.9)), Some(2));
        assert_eq!(
            m.inner_lap_back_to(&v(0.0, 5.0, 6.0)),
            None,
            "a collinear wall apart along the line"
        );
        // The robot beyond the line: on the wall's other face.
        let m = modeller(far, -0.5);
        assert_eq!(
            m.inner_lap_back_to(&v(0.0, 1.1, 1.9)),
            None,
            "the wall's other face"
        );
        let m = modeller((0.5 * params().max_corner_distance, 1.5), 0.5);
        assert_eq!(
            m.inner_lap_back_to(&v(0.0, 1.1, 1.9)),
            None,
            "a loop through the trace's start closes the trace"
        );
    }

    /// Along an accepted line (heading +x, the wall 4 cm to the left) the
    /// readings show the wall parallel to the robot while odometry believes
    /// the heading 0.05 rad left of the axis. Once the edge has
    /// [`MIN_WALL_HEADING_SAMPLES`] consistent fits, each frame adds
    /// `dt / τ` of the drift, turned back; nothing while a bump switch is
    /// pressed, for a wall 20° off the axis (a corner), for fits that
    /// scatter by ±7° (sensors too flat to range the wall), or with
    /// localization off.
    /// Round the same 4 m square again and again (cells of 0.5 m): the
    /// ground is all found in the first lap, so the trace is stale after
    /// about three — but a path that keeps entering new ground (a long
    /// wall, rooms off a corridor) never is.
    #[test]
    fn a_trace_going_round_covered_ground_goes_stale_after_two_more_laps() {
        let square = |s: f64| -> Point {
            let s = s.rem_euclid(16.0);
            match s {
                s if s < 4.0 => (s, 0.0),
                s if s < 8.0 => (4.0, s - 4.0),
                s if s < 12.0 => (12.0 - s, 4.0),
                s => (0.0, 16.0 - s),
            }
        };
        let mut ground = NewGround::new(0.5);
        let step = 0.05;
        let stale_at = (1..)
            .map(|k| k as f64 * step)
            .take_while(|&s| s < 100.0)
            .find(|&s| ground.stale_after(square(s), step))
            .expect("stale within 100 m");
        // The last new cell is entered just before the first lap ends
        // (15 m), then two laps' worth of travel more.
        assert!((16.0 * 2.75..=16.0 * 3.0).contains(&stale_at), "{stale_at}");

        let mut ground = NewGround::new(0.5);
        assert!((1..4000).all(|k| !ground.stale_after((k as f64 * step, 0.0), step)));
    }

    /// A Nomad follows a wall 0.9 m to its right (the line accepted);
    /// from x = 1 m its sonars see a face 0.45 m closer (a cabinet along a
    /// corridor's wall) while its heading stays on the axis. The edge ends
    /// once the face has been seen over the travel a line needs, where it
    /// began; the next line there is bridged at that point, though the
    /// robot's track never moved across. A face only 0.2 m closer (below
    /// `max_jog`) is the same edge.
    #[test]
    fn a_step_of_the_wall_beside_ends_the_edge_where_it_began() {
        let model = RobotModel::resolve("nomad200").expect("preset");
        let params = ModellerParams::new(&model, &MapSection::default(), &MotionSection::default());
        let grid = OccupancyGrid::new(
            model.local_grid.cells as usize,
            model.local_grid.cell_size,
            4.6,
        );
        let bumps = model
            .sensors
            .iter()
            .filter(|s| s.kind == cogmap_config::robot::SensorKind::Bump)
            .count();
        let run = |step_to: f64| {
            let mut m = ObstacleModeller::new(params.clone(), vec![]);
            m.side = Some(WallSide::Right);
            m.lines.push(horizontal(-0.9));
            m.phase = Phase::Following { axis: 0.0 };
            let mut ended_at = None;
            for k in 0..60u64 {
                let x = 0.05 * k as f64;
                let wall = if x < 1.0 { -0.9 } else { step_to };
                let frame = SensorFrame {
                    t: Duration::from_millis(100 * k),
                    odometry: Pose::new(x, 0.0, 0.0),
                    readings: crate::wall_tracker::readings_for_wall(&model, (0.0, wall), 0.0),
                    bumps: vec![false; bumps],
                };
                if let Step::Continue {
                    reset_grid: true, ..
                } = m.on_frame(&frame, &grid)
                {
                    ended_at = Some(x);
                    break;
                }
            }
            (m, ended_at)
        };
        let (mut m, ended_at) = run(-0.45);
        let needed =
            MapSection::default().sampling_window as f64 * model.local_grid.cell_size / 2.0;
        let ended_at = ended_at.expect("the step ends the edge");
        assert!(
            ended_at >= 1.0 + needed - 0.05 && ended_at <= 1.0 + needed + 0.1,
            "{ended_at}"
        );
        assert_eq!(m.phase(), &Phase::Seeking);
        let end = m.edge_end.expect("the edge's end");
        assert!((end.0 - 1.0).abs() < 0.06, "{end:?}");
        // The cabinet's face, fitted: bridged at the step.
        m.on_line(horizontal(-0.45), 0.0);
        let lines = m.lines();
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert_eq!(lines[1].orientation, Orientation::Vertical);
        assert!((lines[1].offset - 1.0).abs() < 0.06, "{lines:?}");
        assert!((lines[2].offset + 0.45).abs() < 1e-9, "{lines:?}");

        let (m, ended_at) = run(-0.7);
        assert_eq!(ended_at, None, "a 0.2 m step is the same edge");
        assert_eq!(m.phase(), &Phase::Following { axis: 0.0 });
    }

    #[test]
    fn along_a_line_the_wall_beside_registers_the_heading() {
        let model = khepera();
        let grid = OccupancyGrid::new(
            model.local_grid.cells as usize,
            model.local_grid.cell_size,
            4.6,
        );
        // The robot runs truly parallel to the wall 4 cm to its left, 1.5 cm
        // a frame; odometry believes it heads 0.05 rad left of the axis, so
        // its believed track (and the wall seen from it) climbs at 0.05.
        let drift: f64 = 0.05;
        let frame = |k: u64, step: f64, wall_angle: f64, bumped: bool| {
            let at = (-0.04 * wall_angle.sin(), 0.04 * wall_angle.cos());
            let s = step * k as f64;
            SensorFrame {
                t: Duration::from_millis(100 * k),
                odometry: Pose::new(0.5 + s * drift.cos(), 0.3 + s * drift.sin(), drift),
                readings: crate::wall_tracker::readings_for_wall(&model, at, wall_angle),
                bumps: vec![bumped; 1],
            }
        };
        let following = |params: ModellerParams| {
            let mut m = ObstacleModeller::new(params, vec![]);
            m.side = Some(WallSide::Left);
            m.lines.push(horizontal(0.34));
            m.phase = Phase::Following { axis: 0.0 };
            m
        };
        let runs = || ModellerParams {
            heading_from_wall_runs: true,
            ..params()
        };
        assert!(
            !params().heading_from_wall_runs,
            "the Khepera's default: per frame"
        );
        for (name, params) in [("per frame", params()), ("wall runs", runs())] {
            let mut m = following(params);
            // The first frame has no time step; then one fit per frame.
            for k in 0..MIN_WALL_HEADING_SAMPLES as u64 {
                m.on_frame(&frame(k, 0.015, 0.0, false), &grid);
                assert_eq!(
                    m.take_heading_correction(),
                    None,
                    "{name}, frame {k}: too few fits"
                );
            }
            m.on_frame(
                &frame(MIN_WALL_HEADING_SAMPLES as u64, 0.015, 0.0, false),
                &grid,
            );
            let tau = MapSection::default().localization_time_constant_s;
            let delta = m.take_heading_correction().expect("registered");
            let expected = -drift * 0.1 / tau;
            assert!(
                (delta - expected).abs() < 0.2 * expected.abs(),
                "{name}: {delta} vs {expected}"
            );
            m.on_frame(&frame(20, 0.015, 0.0, true), &grid);
            assert_eq!(m.take_heading_correction(), None, "{name}: bumped");
            m.on_frame(&frame(21, 0.015, -0.40, false), &grid);
            assert_eq!(
                m.take_heading_correction(),
                None,
                "{name}: 20° off: not the line"
            );
        }

        // Per frame, fits that scatter tell nothing.
        let mut noisy = following(params());
        for k in 0..40 {
            // Residuals of +0.12 and −0.12 rad in turn (belief 0.05 left).
            let wobble = if k % 2 == 0 { 0.07 } else { -0.17 };
            noisy.on_frame(&frame(k, 0.015, wobble, false), &grid);
            assert_eq!(
                noisy.take_heading_correction(),
                None,
                "frame {k}: scattered fits"
            );
        }
        // On wall runs, standing still, the points span no baseline: one
        // frame's sensors cannot tell a drift from a range error.
        let mut still = following(runs());
        for k in 0..40 {
            still.on_frame(&frame(k, 0.0, 0.0, false), &grid);
            assert_eq!(
                still.take_heading_correction(),
                None,
                "frame {k}: no baseline"
            );
        }

        let mut off = following(ModellerParams {
            heading_time_constant: None,
            ..params()
        });
        for k in 0..20 {
            off.on_frame(&frame(k, 0.015, 0.0, false), &grid);
        }
        assert_eq!(off.take_heading_correction(), None, "localization off");
    }

    fn horizontal(y: f64) -> AxisLine {
        AxisLine {
            orientation: Orientation::Horizontal,
            offset: y,
            from: 0.4,
            to: 0.5,
        }
    }

    #[test]
    fn parallel_lines_continue_bridge_or_abort_by_their_step() {
        // The first edge is the block's bottom (y 0.40), followed on the
        // left 3 cm below it heading +x; the robot turned away from it at
        // the block's right end (x 0.60).
        let with_first_line = || {
            let mut m = ObstacleModeller::new(params(), vec![]);
            m.side = Some(WallSide::Left);
            m.lines.push(horizontal(0.40));
            m.stand_off = vec![0.03; 8];
            m.edge_end = Some((0.63, 0.37));
            m.path = vec![(0.55, 0.37), (0.63, 0.37)];
            m.edge_end_path = m.path.len();
            m
        };
        let p = params();
        assert!(p.max_jog < 0.04);

        // 2 cm: within a body radius, the same edge.
        let mut m = with_first_line();
        assert_eq!(m.on_line(horizontal(0.42), 0.0), Step::NOTHING);
        assert_eq!(m.lines(), &[horizontal(0.40)]);

        // 8 cm (a short end wall): the robot ran up along it at x 0.63, so
        // it is bridged at its stand-off towards the wall side, x 0.60.
        let mut m = with_first_line();
        m.path
            .extend((0..=10).map(|k| (0.63, 0.37 + 0.01 * k as f64)));
        assert_eq!(
            m.on_line(horizontal(0.48), std::f64::consts::PI),
            Step::NOTHING
        );
        let lines = m.lines();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1].orientation, Orientation::Vertical);
        assert!((lines[1].offset - 0.60).abs() < 1e-9, "{:?}", lines[1]);
        assert_eq!((lines[1].from, lines[1].to), (0.40, 0.48));
        assert_eq!(lines[2], horizontal(0.48));

        // The same on the right side of the robot: the bridge is on the
        // other side of its path.
        let mut m = with_first_line();
        m.side = Some(WallSide::Right);
        m.path
            .extend((0..=10).map(|k| (0.57, 0.37 + 0.01 * k as f64)));
        m.on_line(horizontal(0.48), std::f64::consts::PI);
        assert!((m.lines()[1].offset - 0.60).abs() < 1e-9, "{:?}", m.lines());

        // 10 cm with no transit between the lines: another boundary, refused.
        let mut m = with_first_line();
        m.path.push((0.90, 0.80));
        assert!(matches!(
            m.on_line(horizontal(0.50), std::f64::consts::PI),
            Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(_)))
        ));
    }

    fn vertical(x: f64) -> AxisLine {
        AxisLine {
            orientation: Orientation::Vertical,
            offset: x,
            from: 0.4,
            to: 0.6,
        }
    }

    #[test]
    fn a_step_is_bridged_between_the_robots_tracks_not_the_lines() {
        // A wall at y 0.94 followed on the left 6.5 cm below it heading +x;
        // a block hangs from it down to y 0.85. The robot turns down the
        // block's side at x ≈ 0.64 and follows its bottom at y 0.785: it
        // never runs between the two lines (0.85–0.94), only between its
        // own tracks beside them (0.785–0.875) — a step of 9 cm, beyond the
        // reach, that used to be refused as two parallel edges.
        let mut m = after_an_edge(horizontal(0.94), 0.065, vec![(0.55, 0.875), (0.63, 0.875)]);
        m.path
            .extend((1..=9).map(|k| (0.64, 0.875 - 0.01 * k as f64)));
        m.path.push((0.66, 0.785));
        assert!(params().reach < 0.09);
        assert_eq!(m.on_line(horizontal(0.85), 0.0), Step::NOTHING);
        let lines = m.lines();
        assert_eq!(lines.len(), 3, "{lines:?}");
        // The block's side, a stand-off to the robot's left (+x) of where
        // it went down.
        assert_eq!(lines[1].orientation, Orientation::Vertical);
        assert!((lines[1].offset - (0.64 + 0.065)).abs() < 1e-9, "{lines:?}");
        assert_eq!((lines[1].from, lines[1].to), (0.85, 0.94));
        assert_eq!(lines[2], horizontal(0.85));
    }

    #[test]
    fn the_end_of_a_thin_wall_is_an_edge_however_thin_the_wall() {
        // A wall 1.2 cm thick (x 0.500–0.512: thinner than a body radius
        // and than d_ε) followed up its left face on the right at x 0.47;
        // the robot goes round its end (y 0.60) and down the right face.
        let p = params();
        assert!(p.max_jog > 0.012 && p.d_epsilon > 0.012);
        let mut m = ObstacleModeller::new(p, vec![]);
        m.side = Some(WallSide::Right);
        m.lines.push(vertical(0.50));
        m.stand_off = vec![0.03; 8];
        m.path = vec![(0.47, 0.50), (0.47, 0.60)];
        m.edge_end = Some((0.47, 0.60));
        m.edge_end_path = m.path.len();
        m.path
            .extend([(0.48, 0.625), (0.506, 0.63), (0.53, 0.625), (0.542, 0.60)]);
        let far_face = vertical(0.512);
        assert_eq!(
            m.on_line(far_face, -std::f64::consts::FRAC_PI_2),
            Step::NOTHING
        );
        let lines = m.lines();
        assert_eq!(lines.len(), 3, "{lines:?}");
        // The end, a stand-off below where the robot passed over it.
        assert_eq!(lines[1].orientation, Orientation::Horizontal);
        assert!((lines[1].offset - 0.60).abs() < 1e-9, "{lines:?}");
        // The far face stays where it was seen.
        assert_eq!(lines[2], far_face);

        // Between two facing walls (a dead end 10 cm wide) the robot
        // changes sides too, but that is no wall's end: bridged between
        // the lines as before, beyond the turn.
        let mut m = after_an_edge(vertical(0.40), 0.03, vec![(0.43, 0.50), (0.43, 0.60)]);
        m.path
            .extend([(0.44, 0.62), (0.45, 0.63), (0.46, 0.62), (0.47, 0.60)]);
        assert!(!m.went_round(&vertical(0.40), &vertical(0.50)));
        m.on_line(vertical(0.50), -std::f64::consts::FRAC_PI_2);
        let lines = m.lines();
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert!((lines[1].offset - 0.65).abs() < 1e-9, "{lines:?}");
    }

    #[test]
    fn the_far_face_of_a_thin_wall_is_not_aligned_onto_the_near_one() {
        // A wall 1.2 cm thick (x 0.500–0.512) followed up its left face
        // (the robot at x 0.47), round its end, fitted as a line (y 0.60,
        // the robot above it), and down its right face (the robot at
        // x 0.542). The far face lies within d_ε of the near one but faces
        // the other way: it is not snapped onto it (a wall of no thickness,
        // whose end the outline drops), and is kept at least a cell beyond it.
        let p = params();
        assert!(p.d_epsilon > 0.012 && p.cell_size < 0.012);
        let cell = p.cell_size;
        // Ten frames along each leg (the way the robot travels along a
        // line, with the wall on its right, tells which way its face looks).
        let leg = |from: Point, to: Point| {
            (0..10).map(move |k| {
                let f = f64::from(k) / 9.0;
                (from.0 + f * (to.0 - from.0), from.1 + f * (to.1 - from.1))
            })
        };
        let thin_wall = |far_face: f64| {
            let mut m = ObstacleModeller::new(params(), vec![]);
            m.side = Some(WallSide::Right);
            m.path.extend(leg((0.47, 0.40), (0.47, 0.55)));
            m.add_line(vertical(0.50));
            m.path.extend(leg((0.48, 0.63), (0.53, 0.63)));
            m.add_line(horizontal(0.60));
            m.path.extend(leg((0.542, 0.58), (0.542, 0.45)));
            m.add_line(vertical(far_face));
            m.lines().to_vec()
        };
        let lines = thin_wall(0.512);
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert_eq!(lines[2], vertical(0.512), "kept where it was seen");
        // Fitted within a cell of the near face, or behind it: a cell beyond.
        for seen in [0.503, 0.497] {
            let lines = thin_wall(seen);
            assert!((lines[2].offset - (0.50 + cell)).abs() < 1e-12, "{lines:?}");
        }
        // The same face met again from the same side still aligns.
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Right);
        m.path.extend(leg((0.47, 0.40), (0.47, 0.55)));
        m.add_line(vertical(0.50));
        m.path.extend(leg((0.47, 0.62), (0.47, 0.70)));
        assert_eq!(m.alignable(&vertical(0.505))[0], vertical(0.50));
        let (aligned, with) = align(
            vertical(0.505),
            &m.alignable(&vertical(0.505)),
            m.params.d_epsilon,
        );
        assert_eq!((aligned.offset, with), (0.50, Some(0)));
    }

    #[test]
    fn a_walls_far_face_met_many_lines_later_is_not_aligned_onto_its_near_face() {
        // Two rooms either side of a wall 1.2 cm thick at x 0.500–0.512:
        // the trace goes up the wall's right face (the robot at x 0.54, in
        // the right-hand room), round that room, along the corridor and
        // into the left-hand room, and meets the wall again from the left
        // (the robot at x 0.47), its fit at 0.505. Not the line before the
        // last this time, but still the wall's other face: not snapped
        // onto 0.512, and kept a cell beyond it.
        let p = params();
        let cell = p.cell_size;
        assert!(p.d_epsilon > 0.012 && p.cell_size < 0.012);
        let leg = |from: Point, to: Point| {
            (0..10).map(move |k| {
                let f = f64::from(k) / 9.0;
                (from.0 + f * (to.0 - from.0), from.1 + f * (to.1 - from.1))
            })
        };
        let trace = |far_faces_anywhere: bool| {
            let mut m = ObstacleModeller::new(
                ModellerParams {
                    far_faces_anywhere,
                    ..params()
                },
                vec![],
            );
            m.side = Some(WallSide::Left);
            // The right-hand room's floor, far from the wall, then up the
            // wall's right face, the wall on the robot's left.
            m.path.extend(leg((0.90, -0.27), (0.70, -0.27)));
            m.add_line(horizontal(-0.30));
            m.path.extend(leg((0.54, 0.10), (0.54, 0.30)));
            m.add_line(vertical(0.512));
            // The right-hand room's top, its far wall, the corridor beyond.
            m.path.extend(leg((0.60, 0.57), (0.80, 0.57)));
            m.add_line(horizontal(0.60));
            m.path.extend(leg((0.97, 0.60), (0.97, 0.90)));
            m.add_line(vertical(1.0));
            m.path.extend(leg((0.90, 0.97), (0.30, 0.97)));
            m.add_line(horizontal(1.0));
            // Down the left-hand room's right wall: the same wall's left face.
            m.path.extend(leg((0.47, 0.55), (0.47, 0.35)));
            m
        };
        let mut m = trace(true);
        let known = m.alignable(&vertical(0.505));
        assert!(known[1].offset.is_nan(), "the near face matches nothing");
        m.add_line(vertical(0.505));
        let lines = m.lines();
        assert_eq!(lines.len(), 6, "{lines:?}");
        assert!(
            (lines[5].offset - (0.512 - cell)).abs() < 1e-12,
            "a cell beyond the near face, towards the robot: {lines:?}"
        );
        // Off (the Khepera's default), only the line before the last is
        // a far face: this one is snapped onto the near face.
        assert!(!params().far_faces_anywhere);
        let mut m = trace(false);
        m.add_line(vertical(0.505));
        assert_eq!(m.lines()[5].offset, 0.512, "{:?}", m.lines());
    }

    #[test]
    fn the_first_line_met_after_a_candidate_beside_it_is_the_candidate() {
        // A stub (x 0.50–0.55, y 0.30–0.60) juts from a wall at x 0.55;
        // the trace began on the stub's end (line 0, x 0.50), its top
        // (line 1) and the wall above it (line 2). Coming back up the wall
        // below the stub (the robot at x 0.52, the wall on its right), that
        // wall passed the first closing test, being within reach of line 0.
        // Round the stub's bottom (y 0.30) the robot meets its end, line 0
        // itself: that is the closing candidate now, and the wall below the
        // stub and the stub's bottom are edges of the outline.
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Right);
        m.stand_off = vec![0.03; 8];
        m.lines = vec![
            vertical(0.50),
            horizontal(0.60),
            vertical(0.55),
            horizontal(0.90),
            vertical(0.10),
            horizontal(0.05),
        ];
        let candidate = vertical(0.55);
        m.closing = Some(candidate);
        m.path = vec![(0.52, 0.20), (0.52, 0.27)];
        m.edge_end = Some((0.52, 0.27));
        m.edge_end_path = m.path.len();
        m.path.extend(
            [0.51, 0.50, 0.49, 0.48, 0.47]
                .map(|x| (x, 0.27))
                .into_iter()
                .chain([(0.47, 0.29)]),
        );
        assert_eq!(
            m.on_line(vertical(0.50), std::f64::consts::FRAC_PI_2),
            Step::NOTHING
        );
        assert_eq!(m.closing.map(|c| c.offset), Some(0.50));
        let lines = m.lines();
        assert_eq!(lines.len(), 8, "{lines:?}");
        assert_eq!(lines[6], candidate);
        assert_eq!(lines[7].orientation, Orientation::Horizontal);
        assert!((lines[7].offset - 0.30).abs() < 1e-9, "{lines:?}");
    }

    #[test]
    fn a_trace_begun_beside_a_thin_wall_closes_on_the_bridge_round_its_end() {
        // A wall 1.2 cm thick (x 0.500–0.512, y 0.30–0.60) traced from its
        // left face (line 0), round its bottom end (line 1, a bridge), up
        // the right face and round the top: back down the left face the
        // first closing test passes; the second line met again is the
        // bridge round the bottom end, not a fitted line — it closes the
        // outline (it used to dismiss the candidate and lap again and
        // again, an outline of a hundred lines round one thin wall).
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Left);
        m.stand_off = vec![0.03; 8];
        let (left, right) = (vertical(0.50), vertical(0.512));
        m.lines = vec![left, horizontal(0.30), right, horizontal(0.60)];
        m.closing = Some(left);
        m.path = vec![(0.47, 0.55), (0.47, 0.32)];
        m.edge_end = Some((0.47, 0.32));
        m.edge_end_path = m.path.len();
        m.path
            .extend([(0.48, 0.285), (0.506, 0.27), (0.53, 0.285), (0.542, 0.30)]);
        let Step::Done(ModellingOutcome::Modelled(modelled)) =
            m.on_line(right, std::f64::consts::FRAC_PI_2)
        else {
            panic!("not closed: {:?}", m.lines());
        };
        assert_eq!(modelled.lines.len(), 4);
        let b = modelled.polygon.bounds();
        assert_eq!((b.x0, b.x1, b.y0, b.y1), (0.50, 0.512, 0.30, 0.60));
    }

    /// A left-wall trace west along the top face (y 0.20) of a block, the
    /// robot at y 0.23 having turned `turned` since; it meets the face at
    /// y 0.40 of what lies across the passage, heading east.
    fn across_a_passage(turned: f64, wall_ahead_seen: bool) -> Step {
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.side = Some(WallSide::Left);
        m.stand_off = vec![0.03; 8];
        let west = std::f64::consts::PI;
        m.lines = vec![vertical(0.90), horizontal(0.20)];
        m.faces = vec![-1.0, 1.0];
        m.edge_axis = Some(west);
        m.edge_heading = Some(west);
        m.turned = west + turned;
        m.wall_ahead_seen = wall_ahead_seen;
        m.last_pose = Some(pose(0.62, 0.37, 0.0));
        m.path = vec![(0.80, 0.23), (0.62, 0.23)];
        m.edge_end = Some((0.62, 0.23));
        m.edge_end_path = m.path.len();
        m.path.extend([(0.60, 0.30), (0.62, 0.37)]);
        m.on_line(horizontal(0.40), 0.0)
    }

    #[test]
    fn a_half_turn_towards_the_wall_side_between_facing_walls_with_nothing_ahead_aborts() {
        let pi = std::f64::consts::PI;
        // Lost the wall in the open: a half turn left, towards a left wall,
        // with nothing ranged ahead. The far side of the passage is
        // another boundary.
        match across_a_passage(pi, false) {
            Step::Done(ModellingOutcome::Aborted(AbortReason::BadOutline(why))) => {
                assert!(why.contains("across a passage"), "{why}");
            }
            other => panic!("traced on across the passage: {other:?}"),
        }
        // A dead end: its end wall was ranged ahead; or the robot turned
        // round away from the wall side (two concave corners); or it spun
        // whole turns on the spot besides, which say nothing of the way
        // round: the trace goes on, the end bridged.
        for (turned, ahead) in [(pi, true), (-pi, false), (3.0 * pi, false)] {
            let step = across_a_passage(turned, ahead);
            assert!(
                !matches!(step, Step::Done(_)),
                "turned {turned:.2}, wall ahead {ahead}: {step:?}"
            );
        }
    }

    #[test]
    fn only_a_forward_sensor_within_the_reach_ranges_a_wall_ahead() {
        for name in ["khepera", "nomad200"] {
            let model = RobotModel::resolve(name).expect("preset");
            let m = ObstacleModeller::new(
                ModellerParams::new(&model, &MapSection::default(), &MotionSection::default()),
                vec![],
            );
            let reach = m.params.reach;
            let r = model.body_radius;
            let frame = |at: (f64, f64), angle: f64| SensorFrame {
                t: Duration::ZERO,
                odometry: Pose::default(),
                readings: crate::wall_tracker::readings_for_wall(&model, at, angle),
                bumps: vec![],
            };
            let square = std::f64::consts::FRAC_PI_2;
            let near = r + 0.5 * (reach - r);
            assert!(
                m.ranges_a_wall_ahead(&frame((near, 0.0), square)),
                "{name}: a wall square ahead at {near:.3} m"
            );
            assert!(
                !m.ranges_a_wall_ahead(&frame((0.0, near), 0.0)),
                "{name}: the wall beside at {near:.3} m is not ahead"
            );
            assert!(
                !m.ranges_a_wall_ahead(&frame((2.0 * reach, 0.0), square)),
                "{name}: a wall ahead beyond the reach"
            );
        }
    }

    #[test]
    fn a_sonar_robots_line_lies_where_its_sonars_range_the_wall() {
        // A Nomad 200 runs along +x with a wall on its left 0.6 m off; the
        // grid's first boundary cell put the line 8 cm nearer.
        let model = RobotModel::resolve("nomad200").expect("preset");
        let params = ModellerParams::new(&model, &MapSection::default(), &MotionSection::default());
        let mut m = ObstacleModeller::new(params, vec![]);
        m.side = Some(WallSide::Left);
        let wall = 0.6;
        let fitted = AxisLine {
            orientation: Orientation::Horizontal,
            offset: wall - 0.08,
            from: 0.0,
            to: 1.0,
        };
        let seek_frame = |m: &ObstacleModeller, x: f64| {
            let frame = SensorFrame {
                t: Duration::ZERO,
                odometry: Pose::new(x, 0.0, 0.0),
                readings: crate::wall_tracker::readings_for_wall(&model, (0.0, wall), 0.0),
                bumps: vec![],
            };
            SeekFrame {
                axis: 0.0,
                points: vec![],
                ranged: m.ranged_wall(&frame),
            }
        };
        for k in 0..FIT_FRAMES {
            let f = seek_frame(&m, 0.1 * k as f64);
            m.windows.push(f);
        }
        let placed = m.at_ranged_offset(fitted);
        assert!(
            (placed.offset - wall).abs() < 0.02,
            "placed at {:.3} m, the wall is at {wall} m",
            placed.offset
        );
        assert_eq!((placed.from, placed.to), (fitted.from, fitted.to));
        // A wall ranged farther from the fit than a detail the map keeps
        // (`max_jog`) is another surface: the fit stays.
        let far = AxisLine {
            offset: wall - 2.0 * m.params.max_jog,
            ..fitted
        };
        assert_eq!(m.at_ranged_offset(far), far);
        // So it does when fewer than half the fit's frames ranged the wall.
        for w in m.windows.iter_mut().skip(1) {
            w.ranged = None;
        }
        assert_eq!(m.at_ranged_offset(fitted), fitted);
    }

    #[test]
    fn an_ir_robot_places_lines_on_its_ranges_once_its_wall_fits_prove_precise() {
        // A Khepera (no wall runs) beside a wall 4 cm to its left.
        let model = RobotModel::resolve("khepera").expect("preset");
        let params = ModellerParams::new(&model, &MapSection::default(), &MotionSection::default());
        assert!(!params.heading_from_wall_runs);
        let judge = |angles: &[f64]| {
            let mut m = ObstacleModeller::new(params.clone(), vec![]);
            m.side = Some(WallSide::Left);
            let before = m.places_lines_on_ranges();
            for (k, &angle) in angles.iter().enumerate() {
                let frame = SensorFrame {
                    t: Duration::from_millis(100 * k as u64),
                    odometry: Pose::default(),
                    readings: crate::wall_tracker::readings_for_wall(&model, (0.0, 0.04), angle),
                    bumps: vec![],
                };
                m.register_heading(&frame, 0.0, Duration::from_millis(100));
            }
            (before, m.places_lines_on_ranges())
        };
        let steady = vec![0.0; MIN_WALL_HEADING_SAMPLES];
        assert_eq!(judge(&steady), (false, true), "fits that agree");
        // Fits 8° either way of the axis scatter past the 5° gate.
        let scattered: Vec<f64> = (0..MIN_WALL_HEADING_SAMPLES)
            .map(|k| {
                if k % 2 == 0 {
                    8f64.to_radians()
                } else {
                    -8f64.to_radians()
                }
            })
            .collect();
        assert_eq!(judge(&scattered), (false, false), "fits that scatter");
        // A sonar robot ranges a wall across its reach: from the start.
        let nomad = RobotModel::resolve("nomad200").expect("preset");
        let m = ObstacleModeller::new(
            ModellerParams::new(&nomad, &MapSection::default(), &MotionSection::default()),
            vec![],
        );
        assert!(m.places_lines_on_ranges());
    }

    #[test]
    fn a_parallel_line_after_a_coincidental_first_closing_test_is_bridged() {
        // Four edges traced round a block, then a line collinear with the
        // first (the first closing test passes), then a step: the first
        // test passed by coincidence, so that line joins the outline and
        // the step is bridged, instead of aborting on two parallel edges.
        let mut m = round_a_block();
        m.stand_off = vec![0.03; 8];
        m.closing = Some(horizontal(0.405));
        m.path = vec![(0.80, 0.37), (0.90, 0.37)];
        m.edge_end = Some((0.90, 0.37));
        m.edge_end_path = m.path.len();
        m.path
            .extend((1..=8).map(|k| (0.93, 0.37 + 0.01 * k as f64)));
        assert_eq!(m.on_line(horizontal(0.48), 0.0), Step::NOTHING);
        let lines = m.lines();
        assert_eq!(lines.len(), 7, "{lines:?}");
        assert_eq!(lines[4], horizontal(0.405));
        assert_eq!(lines[5].orientation, Orientation::Vertical);
        assert_eq!(lines[6], horizontal(0.48));
    }

    #[test]
    fn a_known_wall_fitted_again_corrects_half_the_drift_across_it() {
        // Three edges of a block traced; the fourth line is fitted 10 mm
        // left of a map wall at x = 0.30 (within d_ε): odometry drifted
        // 10 mm in x, and half of that is handed to the shell, once.
        let mut m = ObstacleModeller::new(params(), vec![vertical(0.30)]);
        m.side = Some(WallSide::Left);
        m.lines = vec![horizontal(0.40), vertical(0.70), horizontal(0.60)];
        m.path = vec![(0.32, 0.63)];
        m.edge_end = Some((0.32, 0.63));
        m.edge_end_path = m.path.len();
        assert_eq!(
            m.on_line(vertical(0.29), -std::f64::consts::FRAC_PI_2),
            Step::NOTHING
        );
        assert_eq!(m.lines().last(), Some(&vertical(0.30)));
        let (dx, dy) = m.take_position_correction().expect("a correction");
        assert!((dx - 0.005).abs() < 1e-9 && dy == 0.0, "{dx} {dy}");
        assert_eq!(m.take_position_correction(), None);
        // A new wall, or the edge just followed fitted again, measures no
        // drift.
        m.edge_end = Some((0.32, 0.45));
        assert_eq!(
            m.on_line(horizontal(0.43), std::f64::consts::PI),
            Step::NOTHING
        );
        assert_eq!(m.take_position_correction(), None);
        assert_eq!(
            m.on_line(horizontal(0.435), std::f64::consts::PI),
            Step::NOTHING
        );
        assert_eq!(m.take_position_correction(), None);
    }

    #[test]
    fn the_stand_off_along_a_closing_candidate_is_measured_from_it() {
        // Round a block and back on its first line: the line followed is
        // the closing candidate, 3 cm below the robot — not the trace's
        // last line (the vertical 0.4 m away), which made a bridge after
        // the candidate land far off the wall and abort the lap.
        let mut m = round_a_block();
        m.closing = Some(horizontal(0.40));
        m.phase = Phase::Following { axis: 0.0 };
        let mut scene = Scene::new();
        for k in 0..STAND_OFF_SAMPLES {
            let x = 0.35 + 0.01 * k as f64;
            assert_eq!(
                scene.step(&mut m, pose(x, 0.37, 0.0), in_block),
                Step::NOTHING
            );
        }
        assert!((m.stand_off() - 0.03).abs() < 1e-9, "{}", m.stand_off());
    }

    #[test]
    fn landmarks_gather_over_aborts_and_clear_when_an_obstacle_is_modelled() {
        let mut landmarks = Landmarks::default();
        let aborted = ModellingOutcome::Aborted(AbortReason::Budget);
        landmarks.record(&aborted, &[horizontal(0.4), vertical(0.7)]);
        landmarks.record(&aborted, &[horizontal(0.6)]);
        assert_eq!(
            landmarks.lines(),
            &[horizontal(0.4), vertical(0.7), horizontal(0.6)]
        );
        // Bounded: the oldest go first.
        let many: Vec<AxisLine> = (0..MAX_LANDMARKS).map(|k| vertical(k as f64)).collect();
        landmarks.record(&aborted, &many);
        assert_eq!(landmarks.lines(), &many[..]);
        let square = RectilinearPolygon::new(vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
            .expect("a square");
        landmarks.record(
            &ModellingOutcome::Modelled(ObstacleModelled {
                polygon: square,
                lines: vec![],
                side: None,
            }),
            &[horizontal(0.5)],
        );
        assert!(landmarks.lines().is_empty());
    }

    #[test]
    fn the_walls_fitted_are_kept_apart_from_the_bridges() {
        // A step bridged between two fitted lines: the outline holds the
        // bridge, the fitted walls (what a later episode may align with if
        // this one aborts) do not; a wall within d_ε of a landmark snaps.
        let landmark = horizontal(0.60);
        let mut m = ObstacleModeller::new(params(), vec![landmark]);
        m.side = Some(WallSide::Left);
        m.stand_off = vec![0.03; 8];
        m.lines = vec![horizontal(0.40)];
        m.path = vec![(0.80, 0.37), (0.90, 0.37)];
        m.edge_end = Some((0.90, 0.37));
        m.edge_end_path = m.path.len();
        m.path
            .extend((1..=8).map(|k| (0.93, 0.37 + 0.01 * k as f64)));
        assert_eq!(m.on_line(horizontal(0.48), 0.0), Step::NOTHING);
        assert_eq!(m.lines().len(), 3, "{:?}", m.lines());
        assert_eq!(m.lines()[1].orientation, Orientation::Vertical);
        assert_eq!(m.fitted_lines(), &[horizontal(0.48)]);
        m.edge_end = Some((0.97, 0.46));
        m.edge_end_path = m.path.len();
        assert_eq!(
            m.on_line(vertical(1.00), std::f64::consts::FRAC_PI_2),
            Step::NOTHING
        );
        m.edge_end = Some((0.97, 0.58));
        assert_eq!(
            m.on_line(horizontal(0.595), std::f64::consts::PI),
            Step::NOTHING
        );
        assert_eq!(
            m.fitted_lines(),
            &[horizontal(0.48), vertical(1.00), landmark]
        );
    }

    #[test]
    fn a_wall_followed_at_an_angle_measures_the_heading_drift() {
        // The robot ran 40 cm along a wall the odometry sees 0.05 rad off +x
        // (its heading drifted): half of it is corrected, the other way.
        let drift: f64 = 0.05;
        let mut m = ObstacleModeller::new(params(), vec![]);
        m.path = (0..=40)
            .map(|k| {
                let d = 0.01 * k as f64;
                // A 2 mm weave on top, as the follower keeps its stand-off.
                let weave = 0.002 * (k as f64).sin();
                (0.1 + d * drift.cos(), 0.2 + d * drift.sin() + weave)
            })
            .collect();
        m.follow_path_start = 0;
        let delta = m.measure_heading_drift(0.0).expect("a long clean run");
        assert!((delta + 0.5 * drift).abs() < 0.005, "{delta}");
        // The same run seen heading −x (the axis is π): the same drift.
        let back = m.measure_heading_drift(std::f64::consts::PI).expect("run");
        assert!((back - delta).abs() < 1e-9, "{back} vs {delta}");
        // Too short an edge tells nothing.
        m.path.truncate(10);
        assert_eq!(m.measure_heading_drift(0.0), None);
    }

    #[test]
    fn a_pose_correction_turns_the_frame_about_the_robot() {
        let robot = Pose {
            x: 0.5,
            y: 0.2,
            theta: 0.1,
        };
        let c = PoseCorrection::default().rotated_about((0.5, 0.2), -0.1);
        // The robot stays where it is; its heading loses the drift.
        let now = c.apply(robot);
        assert!((now.x - 0.5).abs() < 1e-12 && (now.y - 0.2).abs() < 1e-12);
        assert!(now.theta.abs() < 1e-12);
        // Odometry that drives 10 cm on at the drifted heading lands 10 cm
        // along +x in the corrected frame.
        let on = Pose {
            x: robot.x + 0.1 * robot.theta.cos(),
            y: robot.y + 0.1 * robot.theta.sin(),
            theta: robot.theta,
        };
        let later = c.apply(on);
        assert!(
            (later.x - 0.6).abs() < 1e-12 && (later.y - 0.2).abs() < 1e-12,
            "{later:?}"
        );
        // Composing twice adds the rotations.
        let twice = c.rotated_about((0.6, 0.2), 0.05);
        assert!((twice.dtheta + 0.05).abs() < 1e-12);
    }

    #[test]
    fn an_outline_must_explain_the_incoherency_that_started_the_episode() {
        let block =
            RectilinearPolygon::new(vec![(0.40, 0.40), (0.60, 0.40), (0.60, 0.55), (0.40, 0.55)])
                .expect("a rectangle");
        let with = |target| {
            let mut m = ObstacleModeller::new(params(), vec![]).with_target(target);
            m.path = vec![(0.45, 0.35), (0.65, 0.35)];
            m
        };
        // No target (a resumed episode): nothing to explain.
        assert_eq!(with(None).explains_target(&block), Ok(()));
        // Seen 2 cm off the block's right side, or inside it: explained.
        assert_eq!(with(Some((0.62, 0.45))).explains_target(&block), Ok(()));
        assert_eq!(with(Some((0.50, 0.50))).explains_target(&block), Ok(()));
        // Seen 20 cm beyond it: the episode traced another boundary.
        let err = with(Some((0.80, 0.45)))
            .explains_target(&block)
            .expect_err("0.2 m off");
        assert!(err.contains("incoherency"), "{err}");
    }

    #[test]
    fn an_outline_must_have_the_robots_path_on_one_side_near_it() {
        let block =
            RectilinearPolygon::new(vec![(0.40, 0.40), (0.60, 0.40), (0.60, 0.55), (0.40, 0.55)])
                .expect("a rectangle");
        let mut m = ObstacleModeller::new(params(), vec![]);
        // Around the block, 5 cm off: fits.
        m.path = vec![
            (0.45, 0.35),
            (0.65, 0.35),
            (0.65, 0.60),
            (0.35, 0.60),
            (0.35, 0.45),
        ];
        assert_eq!(m.path_fits(&block), Ok(Some(BoundaryKind::Obstacle)));
        // One point across (a swing at a corner): shorter than any line.
        m.path.push((0.50, 0.47));
        assert_eq!(m.path_fits(&block), Ok(Some(BoundaryKind::Obstacle)));
        // Another swing, of two points, after the path came back out: each
        // is counted on its own (three across in all), and each is shorter
        // than any line.
        m.path.extend([(0.35, 0.60), (0.50, 0.50), (0.52, 0.50)]);
        assert_eq!(m.path_fits(&block), Ok(Some(BoundaryKind::Obstacle)));
        // A stretch inside the outline: the trace chained two boundaries.
        m.path.extend([(0.48, 0.47), (0.46, 0.47)]);
        let err = m
            .path_fits(&block)
            .expect_err("three points inside in a row");
        assert!(err.contains("crosses the outline"), "{err}");
        // Three points in a row 2 cm inside the block's bottom side: within
        // a body radius (2.75 cm) of the outline, where the lines' error
        // decides the side, so no swing (at 5 cm inside they are one).
        let around = m.path[..5].to_vec();
        m.path = around.clone();
        m.path
            .extend([(0.45, 0.42), (0.47, 0.42), (0.49, 0.42), (0.65, 0.35)]);
        assert_eq!(m.path_fits(&block), Ok(Some(BoundaryKind::Obstacle)));
        m.path = around;
        m.path
            .extend([(0.45, 0.45), (0.47, 0.45), (0.49, 0.45), (0.65, 0.35)]);
        assert!(m.path_fits(&block).is_err());
        // Far from the outline: not a boundary the robot followed.
        m.path = vec![(0.45, 0.35), (0.95, 0.35)];
        let err = m.path_fits(&block).expect_err("0.95 is 0.35 m off");
        assert!(err.contains("from the outline"), "{err}");
    }

    #[test]
    fn nearest_axis_rounds_to_quarter_turns() {
        let (axis, off) = nearest_axis(100f64.to_radians());
        assert!((axis - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((off - 10f64.to_radians()).abs() < 1e-12);
        let (axis, _) = nearest_axis(-170f64.to_radians());
        assert!((axis.abs() - std::f64::consts::PI).abs() < 1e-12);
    }

    /// The shell's channel ends, with the supervisor's sides.
    struct Harness {
        frames: broadcast::Sender<SensorFrame>,
        mode: ModeSender,
        goals: mpsc::Receiver<MotionGoal>,
        outcomes: mpsc::Receiver<ModellingOutcome>,
        cancel: CancellationToken,
        actor: tokio::task::JoinHandle<Result<(), BoundaryFollowError>>,
    }

    fn start_shell(p: ModellerParams) -> Harness {
        let model = khepera();
        let interpreter = Interpreter::shipped(&model, 4.6).expect("shipped network");
        let (frames, frames_rx) = broadcast::channel(16);
        let (mode, mode_rx) = mode_channel(Mode::Exploring);
        let (_map, map_rx) = watch::channel(None);
        let (goals_tx, goals) = mpsc::channel(16);
        let (outcomes_tx, outcomes) = mpsc::channel(4);
        let cancel = CancellationToken::new();
        let actor = tokio::spawn(run(
            p,
            interpreter,
            BoundaryFollowEndpoints {
                frames: frames_rx,
                mode: mode_rx,
                map: map_rx,
                goals: goals_tx,
                outcomes: outcomes_tx,
                correction: std::sync::Arc::new(watch::channel(PoseCorrection::default()).0),
            },
            cancel.clone(),
        ));
        Harness {
            frames,
            mode,
            goals,
            outcomes,
            cancel,
            actor,
        }
    }

    /// A Khepera frame seeing nothing (8 IR readings at the noise floor).
    fn quiet_frame(t_ms: u64) -> SensorFrame {
        SensorFrame {
            t: Duration::from_millis(t_ms),
            odometry: pose(0.1, 0.1, 0.0),
            readings: vec![0.0; 8],
            bumps: vec![false; 2],
        }
    }

    /// Sends a frame and lets the actor run.
    async fn feed(h: &Harness, t_ms: u64) {
        h.frames
            .send(quiet_frame(t_ms))
            .expect("the actor subscribes");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    #[tokio::test(start_paused = true)]
    async fn shell_works_only_while_modelling_and_reports_one_outcome() {
        let mut p = params();
        p.max_duration = Duration::from_millis(1000);
        let mut h = start_shell(p);
        tokio::time::sleep(Duration::from_millis(10)).await;
        // Exploring: frames are ignored.
        feed(&h, 0).await;
        assert!(h.goals.try_recv().is_err());
        h.mode.send(Mode::ModellingObstacle);
        tokio::time::sleep(Duration::from_millis(10)).await;
        feed(&h, 100).await;
        assert_eq!(h.goals.try_recv().ok(), Some(MotionGoal::Stop));
        // Frames up to 1.1 s after the episode's first one exceed the budget.
        for k in 2..=12 {
            feed(&h, 100 * k).await;
        }
        assert_eq!(
            h.outcomes.try_recv().ok(),
            Some(ModellingOutcome::Aborted(AbortReason::Budget))
        );
        // Still in modelling mode: no second episode, no second outcome.
        for k in 13..=30 {
            feed(&h, 100 * k).await;
        }
        assert!(h.outcomes.try_recv().is_err());
        // Back to exploring, then modelling again: a fresh episode starts.
        h.mode.send(Mode::Exploring);
        tokio::time::sleep(Duration::from_millis(10)).await;
        while h.goals.try_recv().is_ok() {}
        h.mode.send(Mode::ModellingObstacle);
        tokio::time::sleep(Duration::from_millis(10)).await;
        feed(&h, 5000).await;
        assert_eq!(h.goals.try_recv().ok(), Some(MotionGoal::Stop));
        // Interrupted by the supervisor: no outcome.
        h.mode.send(Mode::Exploring);
        tokio::time::sleep(Duration::from_millis(10)).await;
        assert!(h.outcomes.try_recv().is_err());
        h.cancel.cancel();
        let result = h.actor.await.expect("no panic");
        assert!(result.is_ok(), "{result:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn shell_fails_on_frames_that_do_not_fit_the_grid() {
        let h = start_shell(params());
        h.mode.send(Mode::ModellingObstacle);
        tokio::time::sleep(Duration::from_millis(10)).await;
        let mut bad = quiet_frame(0);
        bad.readings.pop();
        h.frames.send(bad).expect("the actor subscribes");
        let result = h.actor.await.expect("no panic");
        assert!(
            matches!(result, Err(BoundaryFollowError::Interpret(_))),
            "{result:?}"
        );
    }
}
