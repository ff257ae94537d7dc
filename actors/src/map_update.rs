//! The map-update actor (paper §III-C, Fig. 5): owns the partitioning P and
//! its boundary lines, inserts every modelled obstacle, counts visits,
//! records failed crossings in D, detects *incoherency* (an obstacle where
//! the map says free space) and keeps the map persisted.
//!
//! - [`MapUpdater`] is the pure core: given modelling outcomes, sensor
//!   frames and explore's feedback it changes P and answers with what the
//!   shell must publish. It reads only raw readings, odometry and bumps.
//! - [`EpisodePolicy`] is the pure policy around modelling episodes: which
//!   mode cause each outcome, incoherency or elapsed budget sends to the
//!   supervisor, the modelling-budget watchdog, and the detector's cooldown
//!   after an episode.
//! - [`IncoherencyDetector`] (inside the core) turns raw range readings into
//!   obstacle points in the odometry frame and debounces them.
//! - [`MapStore`] is how the shell persists and resumes the map without
//!   knowing where it goes (the runtime writes it atomically under `state.dir`).
//! - [`run`] is the thin async shell the supervisor restarts: it waits on
//!   its inputs and the policy's deadline, persists, publishes and sends
//!   what the cores decide. Every generation resumes from the store, so a
//!   restart continues the same map.

use std::sync::Arc;
use std::time::Duration;

use cogmap_config::robot::IrModel;
use cogmap_config::{Pose, RobotModel, SensorKind};
use tokio::sync::{broadcast, mpsc, watch, Mutex};
use tokio_util::sync::CancellationToken;

use crate::map::partition::{InsertReport, ENCLOSED_FREE_FRACTION};
use crate::map::{
    AxisLine, BoundaryKind, Label, MapError, MapState, Orientation, PartitionId, PartitionParams,
    Partitioning, Point, TopologicalGraph,
};
use crate::msg::{
    FrameApplied, Incoherency, MapFeedback, MapSnapshot, Mode, ModeCause, ModeReceiver,
    ModellingOutcome, ObstacleModelled, SensorFrame,
};

/// Why the map-update actor failed.
#[derive(Debug, thiserror::Error)]
pub enum MapUpdateError {
    /// The store could not load or save the map.
    #[error("map store: {0}")]
    Store(String),
    /// A persisted map could not be restored.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The sensor frame channel closed (sensor-poll is gone for good).
    #[error("the sensor frame channel closed")]
    FramesClosed,
    /// The supervisor's mode channel closed.
    #[error("the mode channel closed")]
    ModeClosed,
}

/// Where the map lives between updates and across restarts.
pub trait MapStore: Send + Sync + std::fmt::Debug {
    /// The latest persisted map, if any.
    fn load(&self) -> Result<Option<MapState>, MapUpdateError>;
    /// Persists `state` (atomically: a crash never leaves a torn map).
    fn save(&self, state: &MapState) -> Result<(), MapUpdateError>;
}

/// A store that keeps the map in memory only (tests, and runs without a state directory).
#[derive(Debug, Default)]
pub struct MemoryStore {
    /// The latest saved map; a std mutex, held only to copy.
    latest: std::sync::Mutex<Option<MapState>>,
}

impl MapStore for MemoryStore {
    fn load(&self) -> Result<Option<MapState>, MapUpdateError> {
        Ok(self
            .latest
            .lock()
            .map_err(|_| MapUpdateError::Store("memory store poisoned".into()))?
            .clone())
    }

    fn save(&self, state: &MapState) -> Result<(), MapUpdateError> {
        *self
            .latest
            .lock()
            .map_err(|_| MapUpdateError::Store("memory store poisoned".into()))? =
            Some(state.clone());
        Ok(())
    }
}

/// The reach, as a fraction of the IR range, at which an obstacle is
/// seen once the map has stayed empty (the `[motion] ir_react_range` default).
pub const EMPTY_MAP_IR_REACH: f64 = 0.6;

/// What makes readings an incoherency.
#[derive(Debug, Clone, PartialEq)]
pub struct IncoherencyParams {
    /// The nominal IR response table, to turn counts into a distance.
    pub ir: IrModel,
    /// An IR reading above this many counts is an obstacle near the sensor.
    pub ir_near_counts: f64,
    /// While P is still empty after [`Self::empty_map_patience_m`] of
    /// travel without an incoherency, an IR reading above this many counts
    /// (the response at [`EMPTY_MAP_IR_REACH`] of the IR range, where the
    /// reactive module starts to turn away) is an obstacle too: a robot
    /// whose first episode aborted could otherwise wander an hour without
    /// another incoherency, its avoidance keeping it beyond `ir_near_counts`
    /// (`generated:khepera:6` seed 2).
    pub ir_seen_counts: f64,
    /// Travel (metres of odometry) with P empty and no incoherency before
    /// `ir_seen_counts` applies: twenty local-grid widths, the modeller's
    /// travel in search of a line.
    pub empty_map_patience_m: f64,
    /// A sonar reading below this many metres (and above its minimum range) is an obstacle.
    pub sonar_near_m: f64,
    /// Shortest valid sonar range, metres (below it a reading is noise).
    pub sonar_min_m: f64,
    /// An obstacle point closer than this to an occupied partition is the
    /// known obstacle seen with odometry error, not a new one, metres.
    pub margin: f64,
    /// Consecutive incoherent frames before the incoherency is reported
    /// (one noisy frame must not start a modelling episode).
    pub frames: u32,
    /// After an incoherency or the end of a modelling episode, frames are
    /// ignored this long, so the robot can turn away from an obstacle it
    /// could not model instead of starting over at once.
    pub cooldown: Duration,
}

impl IncoherencyParams {
    /// Defaults for a robot model: IR "near" is the model's response at
    /// 3 cm, sonar "near" is 1 m, the margin two body radii (at least 4 cm).
    pub fn for_model(model: &RobotModel) -> Self {
        IncoherencyParams {
            ir: model.ir.clone(),
            ir_near_counts: model.ir.response_at(0.03),
            ir_seen_counts: model
                .ir
                .response_at(EMPTY_MAP_IR_REACH * model.ir.range_max)
                .min(model.ir.response_at(0.03)),
            empty_map_patience_m: 20.0 * model.local_grid.cells as f64 * model.local_grid.cell_size,
            sonar_near_m: 1.0,
            sonar_min_m: model.sonar.range_min,
            margin: (2.0 * model.body_radius).max(0.04),
            frames: 3,
            cooldown: Duration::from_secs(10),
        }
    }
}

/// One range sensor as the detector needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RangeSensor {
    /// Index in the frame's readings vector.
    index: usize,
    kind: SensorKind,
    /// Body-frame position, metres, and heading, radians.
    x: f64,
    y: f64,
    heading: f64,
    /// Its calibration (robot file): a raw IR reading is `gain × response +
    /// offset`; undone before the nominal table is inverted, so a sensor
    /// with a high ambient floor does not read as an obstacle. Sonars: 1, 0.
    gain: f64,
    offset: f64,
}

/// Finds obstacle points in raw readings that the map does not explain.
#[derive(Debug, Clone)]
pub struct IncoherencyDetector {
    params: IncoherencyParams,
    /// The IR and sonar sensors, in reading order.
    sensors: Vec<RangeSensor>,
    /// Consecutive incoherent frames so far.
    streak: u32,
    /// Frames before this time are ignored (cooldown).
    quiet_until: Duration,
    /// Odometry travel since the last incoherency or cooldown, metres, and
    /// the position it was last measured from.
    travel_since_quiet: f64,
    last_position: Option<Point>,
}

impl IncoherencyDetector {
    /// A detector for `model`'s range sensors.
    pub fn new(model: &RobotModel, params: IncoherencyParams) -> Self {
        let sensors = model
            .sensors
            .iter()
            .filter(|s| s.kind != SensorKind::Bump)
            .enumerate()
            .map(|(index, s)| RangeSensor {
                index,
                kind: s.kind,
                x: s.x,
                y: s.y,
                heading: s.heading_deg.to_radians(),
                gain: if s.kind == SensorKind::Ir && s.gain > 0.0 {
                    s.gain
                } else {
                    1.0
                },
                offset: if s.kind == SensorKind::Ir {
                    s.offset
                } else {
                    0.0
                },
            })
            .collect();
        IncoherencyDetector {
            params,
            sensors,
            streak: 0,
            quiet_until: Duration::ZERO,
            travel_since_quiet: 0.0,
            last_position: None,
        }
    }

    /// Ignores frames until `until` (and forgets the current streak).
    pub fn quiet_until(&mut self, until: Duration) {
        self.quiet_until = self.quiet_until.max(until);
        self.streak = 0;
        self.travel_since_quiet = 0.0;
    }

    /// The obstacle points this frame's readings show, odometry frame.
    pub fn obstacle_points(&self, frame: &SensorFrame) -> Vec<Point> {
        self.obstacle_points_above(frame, self.params.ir_near_counts)
    }

    /// The obstacle points this frame's readings show out to where the
    /// reactive module reacts (IR above [`IncoherencyParams::ir_seen_counts`]):
    /// what a robot held off something by avoidance sees of it.
    pub fn obstacle_points_seen(&self, frame: &SensorFrame) -> Vec<Point> {
        self.obstacle_points_above(frame, self.params.ir_seen_counts)
    }

    /// How near a known obstacle a point counts as that obstacle.
    pub fn margin(&self) -> f64 {
        self.params.margin
    }

    /// How long after it is seen an obstacle point still says what blocks the robot.
    pub fn cooldown(&self) -> Duration {
        self.params.cooldown
    }

    /// [`Self::obstacle_points`] with IR readings above `ir_counts`.
    fn obstacle_points_above(&self, frame: &SensorFrame, ir_counts: f64) -> Vec<Point> {
        let pose = frame.odometry;
        let mut out = Vec::new();
        for s in &self.sensors {
            let Some(&r) = frame.readings.get(s.index) else {
                continue;
            };
            if !r.is_finite() {
                continue;
            }
            let calibrated = (r - s.offset) / s.gain;
            let range = match s.kind {
                SensorKind::Ir if calibrated > ir_counts => self.params.ir.distance_at(calibrated),
                SensorKind::Sonar
                    if r < self.params.sonar_near_m && r >= self.params.sonar_min_m =>
                {
                    Some(r)
                }
                _ => None,
            };
            if let Some(range) = range {
                let bx = s.x + range * s.heading.cos();
                let by = s.y + range * s.heading.sin();
                out.push(pose.transform_point(bx, by));
            }
        }
        out
    }

    /// Whether an obstacle at `pt` contradicts `map`: P is empty; or the
    /// point is in a free partition farther than the margin from every
    /// occupied partition and line; or it is outside a universe that may still grow.
    pub fn contradicts(
        &self,
        map: &Partitioning,
        lines: &[AxisLine],
        pt: Point,
    ) -> Option<Option<PartitionId>> {
        if map.is_empty() {
            return Some(None);
        }
        match map.partition_at(pt.0, pt.1) {
            Some(p) if p.label == Label::Free => {
                let m = self.params.margin;
                let near_occupied = map
                    .partitions()
                    .filter(|q| q.label == Label::Occupied)
                    .any(|q| q.rect.distance_to(pt.0, pt.1) <= m);
                let near_line = lines.iter().any(|l| l.distance_to(pt) <= m);
                let near_edge_of_universe = map.walls().is_some_and(|w| edge_distance(&w, pt) <= m);
                (!near_occupied && !near_line && !near_edge_of_universe).then_some(Some(p.id))
            }
            Some(_) => None,
            None => (!map.is_enclosed()).then_some(None),
        }
    }

    /// Feeds one frame; `Some` when the incoherency is confirmed (after
    /// `frames` consecutive incoherent frames). The streak then restarts.
    pub fn on_frame(
        &mut self,
        map: &Partitioning,
        lines: &[AxisLine],
        frame: &SensorFrame,
    ) -> Option<Incoherency> {
        let here = (frame.odometry.x, frame.odometry.y);
        if let Some(last) = self.last_position.replace(here) {
            self.travel_since_quiet += (here.0 - last.0).hypot(here.1 - last.1);
        }
        if frame.t < self.quiet_until {
            return None;
        }
        let ir_counts =
            if map.is_empty() && self.travel_since_quiet >= self.params.empty_map_patience_m {
                self.params.ir_seen_counts
            } else {
                self.params.ir_near_counts
            };
        let hit = self
            .obstacle_points_above(frame, ir_counts)
            .into_iter()
            .find_map(|pt| self.contradicts(map, lines, pt).map(|p| (pt, p)));
        match hit {
            None => {
                self.streak = 0;
                None
            }
            Some((at, partition)) => {
                self.streak += 1;
                if self.streak < self.params.frames {
                    return None;
                }
                self.quiet_until(frame.t + self.params.cooldown);
                Some(Incoherency { at, partition })
            }
        }
    }
}

/// Distance from a point inside `r` to its nearest side.
fn edge_distance(r: &cogmap_config::Rect, pt: Point) -> f64 {
    (pt.0 - r.x0)
        .min(r.x1 - pt.0)
        .min(pt.1 - r.y0)
        .min(r.y1 - pt.1)
        .max(0.0)
}

/// What one frame changed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameEffect {
    /// The robot entered this free partition (its counter went up).
    pub visited: Option<PartitionId>,
    /// The readings contradict the map.
    pub incoherency: Option<Incoherency>,
}

/// The pure core of the map-update actor.
#[derive(Debug, Clone)]
pub struct MapUpdater {
    map: Partitioning,
    lines: Vec<AxisLine>,
    /// Derived from `map` after every change (arcs need this passage width).
    graph: Arc<TopologicalGraph>,
    /// A shared boundary must be at least this wide to be an arc, metres.
    min_passage: f64,
    /// Bumped on every change of P, D or the counters.
    revision: u64,
    /// The partition the odometry pose was in at the last frame (visits count entries).
    current: Option<PartitionId>,
    /// The latest odometry pose: where the robot is when an outline arrives.
    pose: Option<Pose>,
    detector: IncoherencyDetector,
    /// Obstacles inserted since this core started.
    obstacles_modelled: u32,
    /// Where the latest incoherency was seen, for the next modelling episode.
    incoherency: Option<Point>,
    /// The latest frame applied.
    applied: Option<FrameApplied>,
    /// The lines of walls traced again whose enclosure was refused as off
    /// them (drift), newest last. A refused re-trace shows the robot meets
    /// those walls where that trace put them, so readings there are the
    /// known walls seen with odometry error, not a new obstacle to model —
    /// without this the same drift starts the same re-trace again and
    /// again (sixteen an hour in the four-hour runs).
    retraced: Vec<AxisLine>,
    /// `lines` and `retraced`: what the incoherency detector takes as
    /// explained (derived after every change of either).
    explained: Vec<AxisLine>,
    /// The belief's drift measured by a known obstacle traced again (x, y
    /// metres, to add to the belief), for the shell to apply once (see
    /// [`MapUpdater::take_pose_shift`]).
    pose_shift: Option<(f64, f64)>,
    /// The obstacle points of the latest frame that showed any (out to the
    /// reactive module's reach, see
    /// [`IncoherencyDetector::obstacle_points_seen`]) and its time: what
    /// blocks the robot when explore reports a failed crossing.
    seen: Option<(Duration, Vec<Point>)>,
    /// Boundaries whose failed crossing raised an incoherency instead of
    /// going into D, newest last: a second failure there goes into D.
    blocked_once: Vec<crate::map::AxisSegment>,
    /// Where the robot has been (odometry poses half the narrowest passage
    /// apart) while the walls are not modelled yet: the walls enclose all
    /// of it, so a first enclosure that leaves some out by more than a
    /// passage is a room traced from inside (see
    /// [`MapError::EnclosureLeavesPathOut`]). Emptied once they are.
    travelled: Vec<Point>,
    /// A new outline's faces within this of a coordinate the map's
    /// partitions already have are put on it (metres; 0: never): the
    /// local grid's cell, finer than which no face is placed. Two traces of
    /// one wall put its faces a centimetre or two apart, and each such
    /// jog made a sliver partition (`generated:nomad200:8` seed 8: free
    /// and occupied strips 1–2 cm wide).
    face_resolution: f64,
}

/// Places kept in [`MapUpdater`]'s `travelled`; past it, every other one is
/// dropped (the spacing doubles), so a long search for the walls stays small.
const TRAVELLED_KEPT: usize = 4096;

/// Boundaries kept in [`MapUpdater`]'s `blocked_once`; the oldest go first.
const BLOCKED_ONCE_KEPT: usize = 64;

/// Lines of refused re-traces kept as explained: a few laps of a room's
/// walls; the oldest go first.
const EXPLAINED_RETRACED_LINES: usize = 256;

impl MapUpdater {
    /// An empty map (P = ∅). `min_passage` is the robot's diameter plus the door margin.
    pub fn new(params: PartitionParams, min_passage: f64, detector: IncoherencyDetector) -> Self {
        Self::from_parts(Partitioning::new(params), Vec::new(), min_passage, detector)
    }

    /// Resumes a persisted map.
    pub fn resume(
        state: &MapState,
        min_passage: f64,
        detector: IncoherencyDetector,
    ) -> Result<Self, MapError> {
        let (map, lines) = state.restore()?;
        Ok(Self::from_parts(map, lines, min_passage, detector))
    }

    fn from_parts(
        map: Partitioning,
        lines: Vec<AxisLine>,
        min_passage: f64,
        detector: IncoherencyDetector,
    ) -> Self {
        let graph = Arc::new(TopologicalGraph::build(&map, min_passage));
        MapUpdater {
            map,
            graph,
            min_passage,
            revision: 0,
            current: None,
            pose: None,
            detector,
            obstacles_modelled: 0,
            incoherency: None,
            applied: None,
            retraced: Vec::new(),
            pose_shift: None,
            seen: None,
            blocked_once: Vec::new(),
            travelled: Vec::new(),
            face_resolution: 0.0,
            explained: lines.clone(),
            lines,
        }
    }

    /// Puts a new outline's faces within `resolution` of a coordinate the
    /// map's partitions have on it (see `face_resolution`).
    pub fn with_face_resolution(mut self, resolution: f64) -> Self {
        self.face_resolution = resolution;
        self
    }

    /// The partitioning P.
    pub fn map(&self) -> &Partitioning {
        &self.map
    }

    /// The boundary lines so far.
    pub fn lines(&self) -> &[AxisLine] {
        &self.lines
    }

    /// The latest frame applied (see [`MapSnapshot::applied`]).
    pub fn applied(&self) -> Option<FrameApplied> {
        self.applied
    }

    /// The revision of the latest change.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Obstacles inserted since this core started.
    pub fn obstacles_modelled(&self) -> u32 {
        self.obstacles_modelled
    }

    /// The incoherency detector (to quiet it around modelling episodes).
    pub fn detector_mut(&mut self) -> &mut IncoherencyDetector {
        &mut self.detector
    }

    fn changed(&mut self) {
        self.graph = Arc::new(TopologicalGraph::build(&self.map, self.min_passage));
        self.revision += 1;
        // If the partition holding the robot kept its id the robot is still
        // in it; otherwise (a new partition, a new map) it has just entered
        // the one that holds it now: counted here at once, so the count
        // does not depend on whether this change or the next frame came first.
        let holder = self
            .pose
            .and_then(|p| self.map.partition_at(p.x, p.y))
            .filter(|q| q.label == Label::Free)
            .map(|q| q.id);
        if holder != self.current {
            if let Some(id) = holder {
                // The id was just found in the map: the visit cannot fail.
                let _ = self.map.record_visit(id);
            }
            self.current = holder;
        }
    }

    /// Inserts a modelled obstacle: classified as an obstacle or the room's
    /// enclosure by the side of it the robot's path ran on while tracing
    /// it, or without one by whether it surrounds the robot's latest
    /// odometry pose (or holds 90 % of the map's free area: the walls,
    /// whatever side of their line the belief ended on), split into P, its
    /// lines recorded, the graph rebuilt.
    pub fn on_modelled(&mut self, modelled: &ObstacleModelled) -> Result<InsertReport, MapError> {
        let robot = self.pose.map(|p| (p.x, p.y)).unwrap_or_else(|| {
            // No frame yet: a point just outside the outline, so it is an obstacle.
            let b = modelled.polygon.bounds();
            (b.x0 - 1.0, b.y0 - 1.0)
        });
        // The trace says which side is free, however the belief ended:
        // generated:nomad200:8 seed 2 ended outside a re-trace of the
        // walls, which went in as an obstacle and turned the whole map
        // solid (e 0.08 → 0.75).
        let mut kind = modelled
            .side
            .unwrap_or_else(|| BoundaryKind::classify(&modelled.polygon, robot));
        // A trace of the walls can end with the belief a hair outside its
        // own outline (the robot stops on the line it closed on): taken for
        // an obstacle, the whole room turned solid (generated:khepera:14
        // seed 5, e 0.89). No obstacle holds most of the free space the
        // robot has been driving in; such an outline is the walls.
        if kind == BoundaryKind::Obstacle
            && self
                .map
                .free_fraction_inside(&modelled.polygon)
                .is_some_and(|inside| inside >= ENCLOSED_FREE_FRACTION)
        {
            kind = BoundaryKind::Enclosure;
        }
        let checked = match kind {
            BoundaryKind::Enclosure => self
                .check_enclosure_holds_the_travel(&modelled.polygon)
                .and_then(|()| self.check_enclosure_keeps_the_walls(&modelled.polygon)),
            BoundaryKind::Obstacle => self
                .check_obstacle_within_the_walls(&modelled.polygon)
                .and_then(|()| self.check_obstacle_is_new(&modelled.polygon)),
        };
        if let Err(e) = checked {
            self.explain_retraced_walls(&modelled.lines);
            return Err(e);
        }
        let polygon = match kind {
            BoundaryKind::Enclosure => self.register_retraced_enclosure(&modelled.polygon),
            BoundaryKind::Obstacle => None,
        };
        let polygon = polygon.as_ref().unwrap_or(&modelled.polygon);
        let polygon = self.on_known_faces(polygon);
        let report = self.map.insert_obstacle(&polygon, kind)?;
        self.lines.extend(modelled.lines.iter().copied());
        self.explained = [self.lines.as_slice(), &self.retraced].concat();
        self.obstacles_modelled += 1;
        self.changed();
        Ok(report)
    }

    /// `outline` with its faces put on one another and on the map's
    /// coordinates within the face resolution ([`RectilinearPolygon::put_on`]).
    fn on_known_faces(
        &self,
        outline: &crate::map::RectilinearPolygon,
    ) -> crate::map::RectilinearPolygon {
        if self.face_resolution <= 0.0 {
            return outline.clone();
        }
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for p in self.map.partitions() {
            xs.extend([p.rect.x0, p.rect.x1]);
            ys.extend([p.rect.y0, p.rect.y1]);
        }
        for v in [&mut xs, &mut ys] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        outline.put_on(&xs, &ys, self.face_resolution)
    }

    /// Adds where the robot is to `travelled` while the walls are not
    /// modelled; forgets it all once they are.
    fn record_travel(&mut self, at: Point) {
        if self.map.is_enclosed() {
            if !self.travelled.is_empty() {
                self.travelled = Vec::new();
            }
            return;
        }
        let spacing = self.min_passage / 2.0;
        let far_enough = self
            .travelled
            .last()
            .is_none_or(|&(x, y)| (at.0 - x).hypot(at.1 - y) >= spacing);
        if far_enough {
            if self.travelled.len() >= TRAVELLED_KEPT {
                let mut k = 0;
                self.travelled.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
            }
            self.travelled.push(at);
        }
    }

    /// The first enclosure holds every place the robot has been, within the
    /// narrowest passage (odometry drifts between a place and the trace):
    /// see [`MapError::EnclosureLeavesPathOut`]. Once the walls are
    /// modelled, [`Self::check_enclosure_keeps_the_walls`] judges instead.
    fn check_enclosure_holds_the_travel(
        &self,
        outline: &crate::map::RectilinearPolygon,
    ) -> Result<(), MapError> {
        if self.map.is_enclosed() {
            return Ok(());
        }
        let outside = self
            .travelled
            .iter()
            .filter(|&&(x, y)| !outline.contains(x, y))
            .map(|&p| {
                let d = outline
                    .edges()
                    .map(|e| e.distance_to(p))
                    .fold(f64::INFINITY, f64::min);
                (d, p)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match outside {
            Some((d, (x, y))) if d > self.min_passage => {
                Err(MapError::EnclosureLeavesPathOut { outside_m: d, x, y })
            }
            _ => Ok(()),
        }
    }

    /// Keeps the lines of a refused re-trace of the walls as explained (see
    /// `retraced`), at most [`EXPLAINED_RETRACED_LINES`] of them.
    fn explain_retraced_walls(&mut self, lines: &[AxisLine]) {
        self.retraced.extend(lines.iter().copied());
        let excess = self.retraced.len().saturating_sub(EXPLAINED_RETRACED_LINES);
        self.retraced.drain(..excess);
        self.explained = [self.lines.as_slice(), &self.retraced].concat();
    }

    /// Once the walls are modelled, an enclosure traced again may only
    /// confirm them: a side more than half the narrowest passage inside the
    /// universe means odometry drifted during the trace (the whole outline
    /// shifted) or a region was traced from inside, and inserting it would
    /// cut that strip of the map off and turn it solid; a side as far
    /// beyond it is the same drift the other way, and would make free a
    /// strip that is wall (the robot then meets the wall there, raises an
    /// incoherency, traces the walls again — and that true outline is
    /// refused as inside them: the khepera-long suite had such runs).
    fn check_enclosure_keeps_the_walls(
        &self,
        outline: &crate::map::RectilinearPolygon,
    ) -> Result<(), MapError> {
        let Some(moved) = self.sides_inside_the_walls(outline) else {
            return Ok(());
        };
        let farthest = moved
            .into_iter()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(0.0);
        if farthest.abs() > self.min_passage / 2.0 {
            return Err(MapError::EnclosureOffWalls {
                off_m: farthest.abs(),
                inward: farthest > 0.0,
            });
        }
        Ok(())
    }

    /// An enclosure traced again once the walls are modelled, within
    /// [`Self::check_enclosure_keeps_the_walls`]'s tolerance, is the same
    /// walls seen from a drifted belief: a loop closure. Where both sides
    /// of an axis moved the same way (within half the narrowest passage of
    /// each other) their mean offset is the belief's drift (handed out by
    /// [`Self::take_pose_shift`]). The outline returned has its outermost
    /// sides on the known walls: inserted as traced, a side a few
    /// centimetres inside them would cut a strip of free space off and turn
    /// it solid (lab seed 10: e 0.103 → 0.138 and coverage 0.98 → 0.94 at
    /// the second lap) — while what it adds within the walls (an obstacle
    /// against a wall the first lap bridged) is kept. `None`: insert the
    /// outline as it is (no walls yet, or snapping would break it).
    fn register_retraced_enclosure(
        &mut self,
        outline: &crate::map::RectilinearPolygon,
    ) -> Option<crate::map::RectilinearPolygon> {
        let [left, bottom, right, top] = self.sides_inside_the_walls(outline)?;
        let u = self.map.walls()?;
        // A side inside the walls by `d` says the belief is `-d` (left,
        // bottom) or `+d` (right, top) off along that axis.
        let axis = |low: f64, high: f64| self.shift_both_sides_agree_on(Some(-low), Some(high));
        let (dx, dy) = (axis(left, right), axis(bottom, top));
        if dx != 0.0 || dy != 0.0 {
            self.pose_shift = Some((dx, dy));
        }
        let b = outline.bounds();
        let snap = |c: f64, outer: f64, known: f64| if c == outer { known } else { c };
        let vertices = outline
            .vertices()
            .iter()
            .map(|&(x, y)| {
                (
                    snap(snap(x, b.x0, u.x0), b.x1, u.x1),
                    snap(snap(y, b.y0, u.y0), b.y1, u.y1),
                )
            })
            .collect();
        crate::map::RectilinearPolygon::new(vertices)
            .ok()
            .filter(|p| p.bounds() == u)
    }

    /// How far each side of `outline` (left, bottom, right, top) lies
    /// inside the modelled walls (negative: beyond them); `None` until the
    /// walls are modelled.
    fn sides_inside_the_walls(&self, outline: &crate::map::RectilinearPolygon) -> Option<[f64; 4]> {
        let u = self.map.walls()?;
        let b = outline.bounds();
        Some([b.x0 - u.x0, b.y0 - u.y0, u.x1 - b.x1, u.y1 - b.y1])
    }

    /// Once the walls are modelled, an obstacle lies within them: one that
    /// reaches more than half the narrowest passage beyond them is the
    /// walls traced again from a belief that drifted outside the trace
    /// (lab seed 9 at 5,600 s had the whole room turned solid so). An
    /// obstacle against a wall meets the wall's line within d_ε.
    fn check_obstacle_within_the_walls(
        &self,
        outline: &crate::map::RectilinearPolygon,
    ) -> Result<(), MapError> {
        let Some(inside) = self.sides_inside_the_walls(outline) else {
            return Ok(());
        };
        let beyond = inside.into_iter().map(|d| -d).fold(0.0, f64::max);
        if beyond > self.min_passage / 2.0 {
            return Err(MapError::ObstacleBeyondWalls { beyond_m: beyond });
        }
        Ok(())
    }

    /// An obstacle modelled is one the map does not hold yet: if the map's
    /// occupied partitions already cover half its bounding box or more, it
    /// is a known obstacle traced again from a drifted belief (real
    /// obstacles do not overlap). Inserting the offset copy would turn free
    /// space beside the true one solid; instead the trace is a loop
    /// closure: where both sides of an axis meet known lines, the offset
    /// between them is the belief's drift (see [`Self::take_pose_shift`]).
    fn check_obstacle_is_new(
        &mut self,
        outline: &crate::map::RectilinearPolygon,
    ) -> Result<(), MapError> {
        let b = outline.bounds();
        let area = b.area();
        if area <= 0.0 {
            return Ok(());
        }
        let held: f64 = self
            .map
            .partitions()
            .filter(|p| p.label == Label::Occupied)
            .filter_map(|p| p.rect.intersection(&b))
            .map(|r| r.area())
            .sum();
        if held < 0.5 * area {
            return Ok(());
        }
        // The known line nearest to a side of the outline, within the
        // width of the narrowest passage, and its offset from it.
        let nearest = |orientation: Orientation, offset: f64, from: f64, to: f64| {
            self.lines
                .iter()
                .filter(|l| l.orientation == orientation && l.from < to && l.to > from)
                .map(|l| l.offset - offset)
                .filter(|d| d.abs() <= self.min_passage)
                .min_by(|a, b| a.abs().total_cmp(&b.abs()))
        };
        let axis = |a, b| self.shift_both_sides_agree_on(a, b);
        let dx = axis(
            nearest(Orientation::Vertical, b.x0, b.y0, b.y1),
            nearest(Orientation::Vertical, b.x1, b.y0, b.y1),
        );
        let dy = axis(
            nearest(Orientation::Horizontal, b.y0, b.x0, b.x1),
            nearest(Orientation::Horizontal, b.y1, b.x0, b.x1),
        );
        if dx != 0.0 || dy != 0.0 {
            self.pose_shift = Some((dx, dy));
        }
        Err(MapError::ObstacleKnown {
            held_percent: 100.0 * held / area,
        })
    }

    /// The belief's drift along one axis that a loop closure measured on
    /// the two sides of an outline (`a` and `b`, metres, each `None` where
    /// that side met nothing known): their mean where they agree within
    /// half the narrowest passage — the whole outline shifted — else 0 (a
    /// side alone, or sides that disagree, is an outline of another size,
    /// not a drift).
    fn shift_both_sides_agree_on(&self, a: Option<f64>, b: Option<f64>) -> f64 {
        match (a, b) {
            (Some(a), Some(b)) if (a - b).abs() <= self.min_passage / 2.0 => 0.5 * (a + b),
            _ => 0.0,
        }
    }

    /// The belief's drift that the last refused re-trace of a known
    /// obstacle measured (x, y metres, to add to the belief), once.
    pub fn take_pose_shift(&mut self) -> Option<(f64, f64)> {
        self.pose_shift.take()
    }

    /// Feeds one frame: counts a visit when the robot enters a free
    /// partition, and runs the incoherency detector.
    pub fn on_frame(&mut self, frame: &SensorFrame, detect: bool) -> FrameEffect {
        self.pose = Some(frame.odometry);
        self.record_travel((frame.odometry.x, frame.odometry.y));
        let here = self
            .map
            .partition_at(frame.odometry.x, frame.odometry.y)
            .filter(|q| q.label == Label::Free)
            .map(|q| q.id);
        let mut effect = FrameEffect::default();
        if here.is_some() && here != self.current {
            if let Some(id) = here {
                if self.map.record_visit(id).is_ok() {
                    effect.visited = Some(id);
                    self.revision += 1;
                }
            }
        }
        self.current = here;
        let seen = self.detector.obstacle_points_seen(frame);
        if !seen.is_empty() {
            self.seen = Some((frame.t, seen));
        }
        if detect {
            effect.incoherency = self.detector.on_frame(&self.map, &self.explained, frame);
            if let Some(inc) = effect.incoherency {
                self.incoherency = Some(inc.at);
            }
        }
        self.applied = Some(FrameApplied {
            t: frame.t,
            incoherency: effect.incoherency.is_some(),
        });
        effect
    }

    /// Applies explore's feedback. A failed crossing where the robot saw
    /// what held it (see [`Self::blocking_point`]) is an incoherency: what
    /// blocks a passage the map holds free is an obstacle to model, and
    /// once it is modelled the map explains the block. Such a crossing goes
    /// into D only if it fails again there (the obstacle could not be
    /// modelled, or was not the blocker), as does one where nothing was
    /// seen, or when no episode can be started (`can_model` false: not
    /// exploring, or no boundary-follow runs). The incoherency is returned
    /// for the shell to report.
    pub fn on_feedback(
        &mut self,
        feedback: MapFeedback,
        can_model: bool,
    ) -> Result<Option<Incoherency>, MapError> {
        match feedback {
            MapFeedback::TargetSelected { lambda } => {
                self.map.decay_visits(lambda);
                self.revision += 1;
            }
            MapFeedback::TargetCovered { target } => {
                self.map.record_visit(target)?;
                self.revision += 1;
            }
            MapFeedback::FailedCrossing { from, to } => {
                let boundary = self.boundary_between(from, to)?;
                let near = self.detector.margin();
                let failed_before = self.blocked_once.iter().any(|b| {
                    b.orientation == boundary.orientation
                        && (b.at - boundary.at).abs() <= near
                        && b.from < boundary.to + near
                        && boundary.from < b.to + near
                });
                let blocking = (can_model && !failed_before)
                    .then(|| self.blocking_point(&boundary))
                    .flatten();
                match blocking {
                    Some(inc) => {
                        let excess =
                            (self.blocked_once.len() + 1).saturating_sub(BLOCKED_ONCE_KEPT);
                        self.blocked_once.drain(..excess);
                        self.blocked_once.push(boundary);
                        self.incoherency = Some(inc.at);
                        return Ok(Some(inc));
                    }
                    None => {
                        self.map.record_failed_crossing(from, to)?;
                        self.changed();
                    }
                }
            }
        }
        Ok(None)
    }

    fn boundary_between(
        &self,
        from: PartitionId,
        to: PartitionId,
    ) -> Result<crate::map::AxisSegment, MapError> {
        let rect = |id| {
            self.map
                .get(id)
                .map(|q| q.rect)
                .ok_or(MapError::UnknownPartition(id))
        };
        crate::map::geom::shared_boundary(&rect(from)?, &rect(to)?).ok_or(MapError::State(format!(
            "{from} and {to} share no boundary"
        )))
    }

    /// What held the robot at `boundary`: of the
    /// obstacle points it saw last (within the detector's cooldown of the
    /// latest frame), the one nearest that boundary that lies in a free
    /// partition farther than the detector's margin (two body radii: the
    /// odometry error a known obstacle is seen with) from every occupied
    /// one and from the modelled walls. Unlike the detector it reads as far as the reactive module
    /// reacts (avoidance holds a blocked robot beyond the detector's "near")
    /// and takes no line as explaining a point (an inserted outline's lines
    /// are its occupied partitions' sides; a refused re-trace's lie where
    /// the map has nothing). An unmodelled wall end
    /// beyond a modelled one (a doorway modelled wider than it is)
    /// otherwise never raised an incoherency: `generated:khepera:5` seed 8 had four rooms cut off by
    /// such crossings, in D for ever, U_m 2.0 at 3,600 s.
    pub fn blocking_point(&self, boundary: &crate::map::AxisSegment) -> Option<Incoherency> {
        let (t, points) = self.seen.as_ref()?;
        let latest = self.applied.map_or(*t, |a| a.t);
        if latest.saturating_sub(*t) > self.detector.cooldown() {
            return None;
        }
        let clear_of_known = self.detector.margin();
        // Once the walls are modelled, the universe's edge is a wall too.
        let walls = self.map.walls();
        points
            .iter()
            .filter_map(|&pt| {
                let p = self
                    .map
                    .partition_at(pt.0, pt.1)
                    .filter(|q| q.label == Label::Free)?;
                let off_the_walls = walls.is_none_or(|u| edge_distance(&u, pt) > clear_of_known);
                let unexplained = off_the_walls
                    && self
                        .map
                        .partitions()
                        .filter(|q| q.label == Label::Occupied)
                        .all(|q| q.rect.distance_to(pt.0, pt.1) > clear_of_known);
                unexplained.then_some((boundary.distance_to(pt), pt, p.id))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, at, partition)| Incoherency {
                at,
                partition: Some(partition),
            })
    }

    /// The latest map, cheap to share.
    pub fn snapshot(&self) -> MapSnapshot {
        MapSnapshot {
            revision: self.revision,
            partitioning: Arc::new(self.map.clone()),
            graph: self.graph.clone(),
            lines: Arc::new(self.lines.clone()),
            incoherency: self.incoherency,
            applied: self.applied,
        }
    }

    /// The map as persisted.
    pub fn state(&self) -> MapState {
        MapState::capture(&self.map, &self.lines)
    }
}

/// What the shell does with one modelling outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomeActions {
    /// The cause to send to the supervisor.
    pub cause: ModeCause,
    /// The obstacle went into the map (count it, save and publish the map),
    /// and what inserting it did.
    pub inserted: Option<InsertReport>,
    /// The map refused the outline (for the log).
    pub rejected: Option<MapError>,
}

/// What the shell does with one sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameActions {
    /// The robot entered a free partition: save and publish the map.
    pub visited: Option<PartitionId>,
    /// The readings contradict the map: publish it (the snapshot says where)
    /// and send [`ModeCause::Incoherency`] (`cause`).
    pub incoherency: Option<Incoherency>,
}

/// The policy around modelling episodes, pure: times are durations since
/// the actor started (`now`) or frame times (`frame.t`).
///
/// - A modelling outcome becomes the mode cause that ends the episode; the
///   map inserts a modelled outline, or refuses it (then the episode ends
///   as aborted, "outline rejected").
/// - An episode that gets no outcome within `modelling_budget` (counted
///   from the switch to modelling) is aborted, so a lost boundary-follow
///   cannot hold the robot in modelling mode for ever.
/// - After an outcome and on every return to exploring the incoherency
///   detector keeps quiet for `incoherency.cooldown` of frame time, so the
///   obstacle just modelled does not trigger the next episode at once.
/// - Incoherencies are detected only while exploring, and only when
///   `report_incoherency` is set.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodePolicy {
    budget: Duration,
    cooldown: Duration,
    report_incoherency: bool,
    /// When the current modelling episode began, while modelling.
    modelling_since: Option<Duration>,
    /// The time of the latest frame: where a cooldown starts.
    last_frame: Duration,
}

impl EpisodePolicy {
    /// The policy of `params`, starting (at `now` = 0) in `mode`.
    pub fn new(params: &MapUpdateParams, mode: Mode) -> EpisodePolicy {
        EpisodePolicy {
            budget: params.modelling_budget,
            cooldown: params.incoherency.cooldown,
            report_incoherency: params.report_incoherency,
            modelling_since: match mode {
                Mode::ModellingObstacle => Some(Duration::ZERO),
                Mode::Exploring => None,
            },
            last_frame: Duration::ZERO,
        }
    }

    /// When the current episode runs out of budget (None while exploring).
    pub fn deadline(&self) -> Option<Duration> {
        self.modelling_since.map(|s| s + self.budget)
    }

    /// The supervisor switched to `mode` at `now`.
    pub fn on_mode(&mut self, core: &mut MapUpdater, mode: Mode, now: Duration) {
        self.modelling_since = match mode {
            Mode::ModellingObstacle => Some(now),
            Mode::Exploring => {
                self.quiet(core);
                None
            }
        };
    }

    /// The deadline passed with no outcome: the episode is aborted.
    pub fn on_budget_elapsed(&mut self) -> ModeCause {
        self.modelling_since = None;
        ModeCause::ModellingAborted {
            reason: "no outcome within the modelling budget".into(),
        }
    }

    /// Boundary-follow's outcome: inserted into (or refused by) the map,
    /// and the cause that ends the episode.
    pub fn on_outcome(
        &mut self,
        core: &mut MapUpdater,
        outcome: &ModellingOutcome,
    ) -> OutcomeActions {
        let actions = match outcome {
            ModellingOutcome::Modelled(m) => match core.on_modelled(m) {
                Ok(report) => OutcomeActions {
                    cause: ModeCause::ObstacleModelled,
                    inserted: Some(report),
                    rejected: None,
                },
                Err(e) => OutcomeActions {
                    cause: ModeCause::ModellingAborted {
                        reason: format!("outline rejected: {e}"),
                    },
                    inserted: None,
                    rejected: Some(e),
                },
            },
            ModellingOutcome::Aborted(reason) => OutcomeActions {
                cause: ModeCause::ModellingAborted {
                    reason: format!("{reason:?}"),
                },
                inserted: None,
                rejected: None,
            },
        };
        self.quiet(core);
        actions
    }

    /// One sensor frame, in `mode` (the supervisor's current mode):
    /// visits counted, incoherency detected while exploring.
    pub fn on_frame(
        &mut self,
        core: &mut MapUpdater,
        frame: &SensorFrame,
        mode: Mode,
    ) -> FrameActions {
        self.last_frame = frame.t;
        let detect = self.report_incoherency && mode == Mode::Exploring;
        let effect = core.on_frame(frame, detect);
        FrameActions {
            visited: effect.visited,
            incoherency: effect.incoherency,
        }
    }

    /// The cause an incoherency sends.
    pub fn cause_of(incoherency: &Incoherency) -> ModeCause {
        ModeCause::Incoherency { at: incoherency.at }
    }

    fn quiet(&self, core: &mut MapUpdater) {
        core.detector_mut()
            .quiet_until(self.last_frame + self.cooldown);
    }
}

/// The map-update actor's constants.
#[derive(Debug, Clone)]
pub struct MapUpdateParams {
    /// How P is partitioned.
    pub partition: PartitionParams,
    /// Robot diameter plus door margin: the narrowest passage, metres.
    pub min_passage: f64,
    /// What counts as an incoherency.
    pub incoherency: IncoherencyParams,
    /// The robot model (sensor placement for the detector).
    pub model: RobotModel,
    /// A modelling episode with no outcome within this long is aborted, so a
    /// lost boundary-follow cannot hold the robot in modelling mode for ever.
    pub modelling_budget: Duration,
    /// Whether incoherencies are reported to the supervisor. Off when no
    /// boundary-follow actor runs: modelling mode would only idle the robot.
    pub report_incoherency: bool,
    /// Map-matching localization while exploring (see
    /// [`crate::localize`]): the sensor poll period and the time constant
    /// drift is followed with; `None` leaves odometry as it is.
    pub localization: Option<LocalizationParams>,
    /// A new outline's faces within this of one another or of the map's
    /// coordinates are put together (metres, 0: never; see
    /// [`MapUpdater::with_face_resolution`]): the local grid's cell for a
    /// robot with wall tracking (`[motion] wall_tracking`, the sonar
    /// robots by default). On for the Khepera, `khepera` went 379 → 378
    /// of 380 and `khepera-low`'s e median 0.059 → 0.069.
    pub face_resolution: f64,
}

/// How map-update keeps odometry registered to the map (`[map]
/// localization`, `localization_time_constant_s`, `[rates] sensor_poll_hz`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizationParams {
    /// The time between two sensor frames.
    pub poll_period: Duration,
    /// How fast drift is followed: a frame's residual is applied with the
    /// gain poll period / time constant.
    pub time_constant: Duration,
}

/// The channel ends of the map-update actor (the same for every generation).
#[derive(Debug)]
pub struct MapUpdateEndpoints {
    /// Sensor frames from sensor-poll.
    pub frames: broadcast::Receiver<SensorFrame>,
    /// Modelling outcomes from boundary-follow.
    pub outcomes: Arc<Mutex<mpsc::Receiver<ModellingOutcome>>>,
    /// Decay and failed crossings from explore.
    pub feedback: Arc<Mutex<mpsc::Receiver<MapFeedback>>>,
    /// Where the latest map is published (None until the first generation starts).
    pub snapshots: watch::Sender<Option<MapSnapshot>>,
    /// Incoherencies and modelling results for the supervisor's mode machine.
    pub causes: mpsc::Sender<ModeCause>,
    /// The current mode (detection runs only while exploring).
    pub mode: ModeReceiver,
    /// Where the map is persisted and resumed from.
    pub store: Arc<dyn MapStore>,
    /// Obstacles inserted in this run, across generations (for the report).
    pub obstacles_modelled: Arc<std::sync::atomic::AtomicU32>,
    /// Odometry's correction, shifted by map-matching localization
    /// (sensor-poll applies it; boundary-follow rotates it).
    pub correction: Arc<watch::Sender<crate::msg::PoseCorrection>>,
}

/// The map-update actor: resumes the stored map, then applies outcomes,
/// frames and feedback until `cancel` fires. Persists after every change
/// (obstacle, visit, decay, failed crossing) and once more on the way out.
pub async fn run(
    params: MapUpdateParams,
    endpoints: MapUpdateEndpoints,
    cancel: CancellationToken,
) -> Result<(), MapUpdateError> {
    use std::sync::atomic::Ordering;
    let MapUpdateEndpoints {
        frames,
        outcomes,
        feedback,
        snapshots,
        causes,
        mut mode,
        store,
        obstacles_modelled,
        correction,
    } = endpoints;
    let mut localizer = params
        .localization
        .map(|l| crate::localize::MapLocalizer::new(&params.model, l.poll_period, l.time_constant));
    // The shift applied since it was last logged (debug), metres.
    let mut unlogged_shift = (0.0f64, 0.0f64);
    let detector = IncoherencyDetector::new(&params.model, params.incoherency.clone());
    let mut core = match store.load()? {
        Some(state) => {
            let core = MapUpdater::resume(&state, params.min_passage, detector)?
                .with_face_resolution(params.face_resolution);
            tracing::info!(partitions = core.map().len(), "map resumed from the store");
            core
        }
        None => MapUpdater::new(params.partition, params.min_passage, detector)
            .with_face_resolution(params.face_resolution),
    };
    // Readers can tell a resumed map from the last one they saw.
    // Saved at once: the store (and map.json) always holds the map in use.
    store.save(&core.state())?;
    let revision_base = snapshots.borrow().as_ref().map_or(0, |s| s.revision + 1);
    let publish = |core: &MapUpdater, base: u64| {
        let mut s = core.snapshot();
        s.revision += base;
        snapshots.send_replace(Some(s));
    };
    publish(&core, revision_base);
    let mut frames = frames.resubscribe();
    let mut outcomes = outcomes.lock_owned().await;
    let mut feedback = feedback.lock_owned().await;
    let start = tokio::time::Instant::now();
    let mut policy = EpisodePolicy::new(&params, mode.current());
    // A closed input (every sender gone) is simply not polled any more.
    let (mut outcomes_open, mut feedback_open) = (true, true);
    loop {
        let budget_end = policy.deadline().map(|d| start + d);
        tokio::select! {
            biased;
            _ = cancel.cancelled() => break,
            outcome = outcomes.recv(), if outcomes_open => {
                let Some(outcome) = outcome else { outcomes_open = false; continue };
                let actions = policy.on_outcome(&mut core, &outcome);
                if let Some(report) = actions.inserted {
                    obstacles_modelled.fetch_add(1, Ordering::Relaxed);
                    tracing::info!(
                        partitions = core.map().len(),
                        pieces = report.obstacle_pieces,
                        splits = report.splits,
                        merges = report.merges,
                        "obstacle inserted into the map"
                    );
                    store.save(&core.state())?;
                    publish(&core, revision_base);
                }
                if let Some(e) = &actions.rejected {
                    tracing::warn!(error = %e, "modelled outline rejected by the map");
                }
                if let Some((dx, dy)) = core.take_pose_shift() {
                    // A known obstacle or the walls traced again: a loop closure.
                    correction.send_modify(|c| *c = c.shifted((dx, dy)));
                    tracing::info!(
                        dx_mm = (dx * 1000.0).round(),
                        dy_mm = (dy * 1000.0).round(),
                        "odometry registered to a known obstacle or the walls traced again"
                    );
                }
                let _ = causes.send(actions.cause).await;
            }
            fb = feedback.recv(), if feedback_open => {
                let Some(fb) = fb else { feedback_open = false; continue };
                let can_model = params.report_incoherency && mode.current() == Mode::Exploring;
                match core.on_feedback(fb, can_model) {
                    Ok(blocking) => {
                        if let (MapFeedback::FailedCrossing { from, to }, None) = (fb, blocking) {
                            tracing::info!(%from, %to, "failed crossing recorded in D");
                        }
                        store.save(&core.state())?;
                        publish(&core, revision_base);
                        if let Some(inc) = blocking {
                            tracing::info!(
                                at_mm = %format!("({:.0}, {:.0})", inc.at.0 * 1000.0, inc.at.1 * 1000.0),
                                partition = %inc.partition.map_or_else(|| "none".to_string(), |p| p.to_string()),
                                "incoherency: an obstacle blocks a crossing the map holds free"
                            );
                            let _ = causes.send(EpisodePolicy::cause_of(&inc)).await;
                        }
                    }
                    Err(e) => tracing::debug!(error = %e, ?fb, "stale feedback ignored"),
                }
            }
            changed = mode.changed() => {
                let now_mode = changed.map_err(|_| MapUpdateError::ModeClosed)?;
                policy.on_mode(&mut core, now_mode, start.elapsed());
            }
            _ = async {
                match budget_end {
                    Some(at) => tokio::time::sleep_until(at).await,
                    None => std::future::pending().await,
                }
            } => {
                let cause = policy.on_budget_elapsed();
                tracing::warn!(
                    budget_s = params.modelling_budget.as_secs_f64(),
                    "no modelling outcome within the budget: aborting the episode"
                );
                let _ = causes.send(cause).await;
            }
            frame = frames.recv() => match frame {
                Ok(frame) => {
                    let actions = policy.on_frame(&mut core, &frame, mode.current());
                    if let (Some(localizer), Mode::Exploring) = (localizer.as_mut(), mode.current()) {
                        localizer.set_map(core.map(), core.revision());
                        if let Some(r) = localizer.on_frame(&frame) {
                            let at = (frame.odometry.x, frame.odometry.y);
                            correction.send_modify(|c| {
                                *c = c.rotated_about(at, r.dtheta);
                                c.tx += r.dx;
                                c.ty += r.dy;
                            });
                            unlogged_shift.0 += r.dx;
                            unlogged_shift.1 += r.dy;
                            if unlogged_shift.0.hypot(unlogged_shift.1) >= params.model.body_radius / 4.0 {
                                let c = *correction.borrow();
                                tracing::debug!(
                                    shift_mm = ?((unlogged_shift.0 * 1000.0).round(), (unlogged_shift.1 * 1000.0).round()),
                                    total_mm = ?((c.tx * 1000.0).round(), (c.ty * 1000.0).round()),
                                    heading_mrad = (c.dtheta * 1000.0).round(),
                                    "odometry registered to the map"
                                );
                                unlogged_shift = (0.0, 0.0);
                            }
                        }
                    }
                    if actions.visited.is_some() {
                        store.save(&core.state())?;
                        publish(&core, revision_base);
                    }
                    if let Some(inc) = actions.incoherency {
                        tracing::info!(
                            at_mm = %format!("({:.0}, {:.0})", inc.at.0 * 1000.0, inc.at.1 * 1000.0),
                            partition = %inc.partition.map_or_else(|| "none".to_string(), |p| p.to_string()),
                            "incoherency: an obstacle the map does not explain"
                        );
                        // Boundary-follow reads where it was seen from the snapshot.
                        publish(&core, revision_base);
                        let _ = causes.send(EpisodePolicy::cause_of(&inc)).await;
                    }
                    // Mark the frame applied (explore waits for it); the
                    // map itself is unchanged, so the revision stays.
                    let applied = core.applied();
                    snapshots.send_modify(|s| {
                        if let Some(s) = s {
                            s.applied = applied;
                        }
                    });
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "map-update lagged behind the sensor frames");
                }
                Err(broadcast::error::RecvError::Closed) => return Err(MapUpdateError::FramesClosed),
            },
        }
    }
    // The counters changed since the last save: the shutdown hook writes the
    // store's copy, so bring it up to date.
    store.save(&core.state())?;
    Ok(())
}

#[cfg(test)]
mod policy_tests {
    use super::*;
    use crate::map::geom::RectilinearPolygon;
    use crate::msg::AbortReason;
    use cogmap_config::Rect;

    const FLOOR: f64 = 80.0;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("the khepera preset")
    }

    fn params(report_incoherency: bool) -> MapUpdateParams {
        let model = khepera();
        MapUpdateParams {
            partition: PartitionParams::default(),
            min_passage: 0.065,
            incoherency: IncoherencyParams::for_model(&model),
            model,
            modelling_budget: Duration::from_secs(60),
            report_incoherency,
            localization: None,
            face_resolution: 0.0,
        }
    }

    fn updater(params: &MapUpdateParams) -> MapUpdater {
        let detector = IncoherencyDetector::new(&params.model, params.incoherency.clone());
        MapUpdater::new(params.partition, params.min_passage, detector)
    }

    /// A frame at `t_s` with the two front sensors reading `counts`.
    fn frame(t_s: f64, counts: f64) -> SensorFrame {
        let mut readings = vec![FLOOR; 8];
        readings[2] = counts;
        readings[3] = counts;
        SensorFrame {
            t: Duration::from_secs_f64(t_s),
            odometry: Pose::new(0.1, 0.1, 0.0),
            readings,
            bumps: Vec::new(),
        }
    }

    /// Frames every 0.1 s from `from_s` with an obstacle ahead; the first
    /// incoherency reported, if any.
    fn feed(
        policy: &mut EpisodePolicy,
        core: &mut MapUpdater,
        from_s: f64,
        n: u32,
        mode: Mode,
    ) -> Option<Incoherency> {
        (0..n)
            .filter_map(|k| {
                let f = frame(from_s + f64::from(k) * 0.1, 800.0);
                policy.on_frame(core, &f, mode).incoherency
            })
            .next()
    }

    fn room() -> ObstacleModelled {
        ObstacleModelled {
            polygon: RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 1.0, 0.6])),
            lines: Vec::new(),
            side: None,
        }
    }

    #[test]
    fn the_budget_runs_from_the_switch_to_modelling_and_ends_the_episode() {
        let p = params(true);
        let mut core = updater(&p);
        let mut policy = EpisodePolicy::new(&p, Mode::Exploring);
        assert_eq!(policy.deadline(), None);
        policy.on_mode(&mut core, Mode::ModellingObstacle, Duration::from_secs(5));
        assert_eq!(policy.deadline(), Some(Duration::from_secs(65)));
        assert_eq!(
            policy.on_budget_elapsed(),
            ModeCause::ModellingAborted {
                reason: "no outcome within the modelling budget".into()
            }
        );
        assert_eq!(policy.deadline(), None, "one abort per episode");
        // Starting in modelling mode, the budget runs from the start.
        let started = EpisodePolicy::new(&p, Mode::ModellingObstacle);
        assert_eq!(started.deadline(), Some(Duration::from_secs(60)));
    }

    /// A frame with nothing seen, the robot at `(x, y)`.
    fn quiet_at(t_s: f64, x: f64, y: f64) -> SensorFrame {
        SensorFrame {
            odometry: Pose::new(x, y, 0.0),
            ..frame(t_s, FLOOR)
        }
    }

    /// Two traces of one block put its lower face 5 mm apart (two
    /// obstacles side by side): within the face resolution the second
    /// goes on the first's face, and the partition the jog made is gone.
    #[test]
    fn faces_within_the_face_resolution_go_in_on_the_maps_faces() {
        let p = params(false);
        let obstacle = |r: [f64; 4]| ObstacleModelled {
            polygon: RectilinearPolygon::from_rect(&Rect::from(r)),
            lines: Vec::new(),
            side: Some(BoundaryKind::Obstacle),
        };
        let partitions = |resolution: f64| {
            let mut core = updater(&p).with_face_resolution(resolution);
            core.on_frame(&quiet_at(0.1, 0.1, 0.1), false);
            core.on_modelled(&ObstacleModelled {
                side: Some(BoundaryKind::Enclosure),
                ..room()
            })
            .expect("the walls");
            core.on_modelled(&obstacle([0.2, 0.2, 0.4, 0.4]))
                .expect("a block");
            core.on_modelled(&obstacle([0.4, 0.205, 0.6, 0.4]))
                .expect("its other half");
            core.map().partitions().map(|q| q.rect).collect::<Vec<_>>()
        };
        let jogged = partitions(0.0);
        let put = partitions(0.01);
        assert!(put.len() < jogged.len(), "{put:?} against {jogged:?}");
        assert!(
            put.iter().all(|r| r.y0 != 0.205 && r.y1 != 0.205),
            "the second block's face is on the first's: {put:?}"
        );
    }

    /// The first enclosure holds everywhere the robot has been: a room
    /// traced from inside after the robot drove well beyond it is
    /// refused, and the walls that hold the whole drive are accepted.
    #[test]
    fn a_first_enclosure_that_leaves_out_where_the_robot_drove_is_refused() {
        let p = params(false);
        let mut core = updater(&p);
        // A drive from x 0.1 to 2.0 along y 0.3, then back into the room.
        let mut t = 0.0;
        for k in 0..=190 {
            t += 0.1;
            core.on_frame(&quiet_at(t, 0.1 + 0.01 * f64::from(k), 0.3), false);
        }
        core.on_frame(&quiet_at(t + 0.1, 0.5, 0.3), false);
        let room = ObstacleModelled {
            side: Some(BoundaryKind::Enclosure),
            ..room()
        };
        match core.on_modelled(&room) {
            Err(MapError::EnclosureLeavesPathOut { outside_m, x, y }) => {
                assert!((outside_m - 1.0).abs() < 0.04, "{outside_m}");
                assert!(x > 1.9 && (y - 0.3).abs() < 1e-9, "({x}, {y})");
            }
            other => panic!("{other:?}"),
        }
        assert!(!core.map().is_enclosed(), "P unchanged");
        // Out by less than the narrowest passage is odometry's drift.
        let mut near = updater(&p);
        near.on_frame(&quiet_at(0.1, 1.05, 0.3), false);
        near.on_frame(&quiet_at(0.2, 0.5, 0.3), false);
        near.on_modelled(&room).expect("drift, not another room");
        assert!(near.map().is_enclosed());
        // The walls round the whole drive are accepted.
        let walls = ObstacleModelled {
            polygon: RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 2.2, 0.6])),
            ..room
        };
        core.on_modelled(&walls).expect("holds the drive");
        assert!(core.map().is_enclosed());
    }

    /// The side the trace ran on decides the kind, whatever the pose: the
    /// room's outline with no pose known (a point outside it) is an
    /// obstacle, but traced from inside it is the enclosure.
    #[test]
    fn the_side_the_trace_ran_on_classifies_the_outline() {
        let p = params(true);
        let mut by_pose = updater(&p);
        by_pose.on_modelled(&room()).expect("inserted");
        assert!(!by_pose.map().is_enclosed(), "outside it: an obstacle");
        let mut by_trace = updater(&p);
        by_trace
            .on_modelled(&ObstacleModelled {
                side: Some(BoundaryKind::Enclosure),
                ..room()
            })
            .expect("inserted");
        assert!(
            by_trace.map().is_enclosed(),
            "traced from inside: the walls"
        );
    }

    #[test]
    fn outcomes_map_to_the_causes_that_end_an_episode() {
        let p = params(true);
        let mut core = updater(&p);
        let mut policy = EpisodePolicy::new(&p, Mode::ModellingObstacle);
        let modelled = policy.on_outcome(&mut core, &ModellingOutcome::Modelled(room()));
        assert_eq!(modelled.cause, ModeCause::ObstacleModelled);
        assert!(modelled.inserted.is_some() && modelled.rejected.is_none());
        assert_eq!(core.obstacles_modelled(), 1);

        let aborted = policy.on_outcome(&mut core, &ModellingOutcome::Aborted(AbortReason::Budget));
        assert_eq!(
            aborted.cause,
            ModeCause::ModellingAborted {
                reason: format!("{:?}", AbortReason::Budget)
            }
        );
        assert!(aborted.inserted.is_none() && aborted.rejected.is_none());

        // A figure-of-eight whose lobes cancel encloses no area: refused,
        // and the episode ends as aborted with the map's reason.
        let eight = RectilinearPolygon::new(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 2.0),
            (2.0, 2.0),
            (2.0, 1.0),
            (0.0, 1.0),
        ])
        .expect("a closed rectilinear outline");
        let refused = policy.on_outcome(
            &mut core,
            &ModellingOutcome::Modelled(ObstacleModelled {
                polygon: eight,
                lines: Vec::new(),
                side: None,
            }),
        );
        match (&refused.cause, &refused.rejected) {
            (ModeCause::ModellingAborted { reason }, Some(e)) => {
                assert_eq!(reason, &format!("outline rejected: {e}"))
            }
            other => panic!("expected a rejected outline, got {other:?}"),
        }
        assert_eq!(core.obstacles_modelled(), 1);
    }

    #[test]
    fn incoherencies_are_detected_only_while_exploring_and_reported_with_their_point() {
        let p = params(true);
        let mut core = updater(&p);
        let mut policy = EpisodePolicy::new(&p, Mode::Exploring);
        assert_eq!(
            feed(&mut policy, &mut core, 0.0, 10, Mode::ModellingObstacle),
            None
        );
        let inc = feed(&mut policy, &mut core, 1.0, 10, Mode::Exploring).expect("reported");
        assert_eq!(
            EpisodePolicy::cause_of(&inc),
            ModeCause::Incoherency { at: inc.at }
        );
        assert_eq!(core.snapshot().incoherency, Some(inc.at));
        // Without a boundary-follow actor, nothing is reported.
        let quiet = params(false);
        let mut core = updater(&quiet);
        let mut policy = EpisodePolicy::new(&quiet, Mode::Exploring);
        assert_eq!(feed(&mut policy, &mut core, 0.0, 10, Mode::Exploring), None);
    }

    #[test]
    fn the_detector_keeps_quiet_for_the_cooldown_after_an_episode() {
        let p = params(true);
        let cooldown = p.incoherency.cooldown.as_secs_f64();
        let mut core = updater(&p);
        let mut policy = EpisodePolicy::new(&p, Mode::Exploring);
        // A frame at 100 s, then an aborted episode and back to exploring.
        assert_eq!(
            feed(&mut policy, &mut core, 100.0, 1, Mode::Exploring),
            None
        );
        policy.on_mode(&mut core, Mode::ModellingObstacle, Duration::from_secs(1));
        policy.on_outcome(&mut core, &ModellingOutcome::Aborted(AbortReason::Budget));
        policy.on_mode(&mut core, Mode::Exploring, Duration::from_secs(2));
        // Within the cooldown (of frame time after 100 s): quiet.
        assert_eq!(
            feed(&mut policy, &mut core, 100.2, 20, Mode::Exploring),
            None,
            "quiet within {cooldown} s"
        );
        // After it: reported again.
        assert!(feed(
            &mut policy,
            &mut core,
            100.0 + cooldown + 0.1,
            10,
            Mode::Exploring
        )
        .is_some());
    }
}
