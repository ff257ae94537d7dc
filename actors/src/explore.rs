//! The explore actor (paper §III-D, §III-E, Fig. 5): while the mode is
//! *exploring*, picks the next target partition, plans the way there on the
//! topological graph, sends the axis-parallel waypoints to motion and, on
//! arrival, covers the target; then selects again.
//!
//! - Before any free partition exists it drives straight in a random
//!   (seeded) direction; once that run is blocked it hands over to the
//!   reactive wander (straight on, turning away from obstacles) until map-update
//!   has a partition (each mode change starts a new straight run).
//! - Active exploration selects with [`ExplorationUtility::select_target_by`]
//!   (decay λ, K): argmax U_e, and a tie (usually many partitions at K) to
//!   the target whose planned path enters the partitions of most utility —
//!   each entry is a visit map-update counts, so it is the trip that lowers
//!   U_m most; `random` with [`ExplorationUtility::select_random`] (the
//!   Fig. 14 baseline).
//!   U_m is recorded after every selection (the report's `utility_curve`).
//! - P and its counters belong to map-update: the selection runs on a copy
//!   of the latest snapshot and the decay is sent back as
//!   [`MapFeedback::TargetSelected`], a covered target as
//!   [`MapFeedback::TargetCovered`] (one visit); a crossing that makes no progress
//!   within a timeout is sent as [`MapFeedback::FailedCrossing`] (map-update
//!   puts it into D, or raises an incoherency where the robot saw what held it).
//! - Two guards keep the counters meaningful: selections are at least
//!   `min_selection_interval` apart (each one decays every counter), and a
//!   target the robot never got into (a sliver, a failed crossing) is not
//!   selected again for `unreached_tabu`.
//! - Three recoveries keep the robot exploring for days: a waypoint inside
//!   the target it gets no nearer to within `progress_timeout` is skipped
//!   (the rest of the coverage goes on); a robot whose partition has no arc
//!   to any other heads straight for another partition; and one that has
//!   not moved for `stuck_timeout` with a trip under way gets the reactive
//!   wander for `recovery`, then a new selection.
//!
//! [`Explorer`] is the pure core (time is given, never read); [`run`] is
//! the thin async shell.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use cogmap_config::Pose;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use tokio::sync::{broadcast, mpsc, watch};
use tokio_util::sync::CancellationToken;

use crate::map::planner::{shortest_path, shortest_paths, start_partition, waypoints};
use crate::map::{ExplorationUtility, PartitionId, Partitioning, Plan, Point, Selection};
use crate::msg::{MapFeedback, MapSnapshot, Mode, ModeReceiver, MotionGoal, SensorFrame};

/// How targets are chosen (paper Fig. 14 compares the two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Strategy {
    /// Counter-based active exploration: argmax U_e.
    #[default]
    Active,
    /// A uniformly random free partition.
    Random,
    /// Frontier-based (Yamauchi 1997, as ROS explore_lite does it): the
    /// nearest reachable free partition the robot has never been in — the
    /// boundary between explored and unexplored free space of P. With no
    /// frontier left it picks as `Active` does. Counters decay as for the
    /// others, so U_m stays comparable.
    Frontier,
}

/// The explore actor's constants.
#[derive(Debug, Clone, PartialEq)]
pub struct ExploreParams {
    /// λ and K.
    pub utility: ExplorationUtility,
    /// Active, random or frontier.
    pub strategy: Strategy,
    /// How far into a partition a crossing goes, and how far from the
    /// walls the coverage of a target stays, metres (about a diameter).
    pub clearance: f64,
    /// A waypoint closer than this is reached, metres (at least motion's tolerance).
    pub arrive_tolerance: f64,
    /// Progress smaller than this does not count, metres.
    pub min_progress: f64,
    /// No progress for this long: the crossing failed.
    pub progress_timeout: Duration,
    /// No progress for this long since the robot first touched something
    /// (see [`crate::motion::ContactSense`]): the trip is given up as at the
    /// progress timeout, but no failed crossing goes to D (one contact at
    /// a doorway's jamb would cut a room off for ever). A robot held
    /// against an obstacle the map does not hold touched it again at every
    /// escape for the whole progress timeout (a hundred contacts in one
    /// run); a few escapes tell as much.
    pub contact_patience: Duration,
    /// Inside the target, no progress towards a coverage waypoint for this
    /// long: that waypoint is skipped. Coverage is best effort and nothing
    /// goes to D from inside a target, so the long `progress_timeout` (the
    /// evidence a crossing cannot be made) is not needed there. A corner
    /// of the inset rectangle often lies nearer a wall than the reactive
    /// module lets the robot go; waiting the full timeout at each such
    /// corner cost a Khepera a sixth of its exploring time and pressed it
    /// against the wall over and over.
    pub coverage_patience: Duration,
    /// No progress for this long: the straight run is blocked, wander on.
    pub straight_timeout: Duration,
    /// How far ahead the straight run's goal lies, metres.
    pub straight_distance: f64,
    /// At least this long between two selections: every selection decays
    /// every counter, so selecting faster than the robot can visit would
    /// drive the counters (and U_m) to nonsense.
    pub min_selection_interval: Duration,
    /// A target whose route ended (or failed) without the robot ever being
    /// in it is not selected again for this long (a sliver the robot's
    /// centre cannot reach, a passage the map got wrong).
    pub unreached_tabu: Duration,
    /// No movement beyond `min_progress` for this long with a goal pending:
    /// the robot is stuck; the reactive wander frees it (`recovery`).
    pub stuck_timeout: Duration,
    /// How long that wander lasts.
    pub recovery: Duration,
    /// Seeds the random directions and the random strategy.
    pub seed: u64,
}

impl ExploreParams {
    /// Defaults for a robot of this radius.
    pub fn for_robot(
        utility: ExplorationUtility,
        strategy: Strategy,
        body_radius: f64,
        seed: u64,
    ) -> Self {
        ExploreParams {
            utility,
            strategy,
            clearance: 2.0 * body_radius,
            arrive_tolerance: body_radius,
            min_progress: 0.2 * body_radius,
            progress_timeout: Duration::from_secs(20),
            contact_patience: Duration::from_secs(4),
            coverage_patience: Duration::from_secs(6),
            straight_timeout: Duration::from_secs(4),
            straight_distance: 1000.0 * body_radius,
            min_selection_interval: Duration::from_secs(2),
            unreached_tabu: Duration::from_secs(120),
            stuck_timeout: Duration::from_secs(60),
            recovery: Duration::from_secs(10),
            seed,
        }
    }
}

/// What the core asks the shell to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ExploreOutput {
    /// Send this goal to motion.
    Goal(MotionGoal),
    /// Send this to map-update.
    Feedback(MapFeedback),
    /// A target was selected (its U_m is on the curve).
    Selected(Selection),
}

impl ExploreOutput {
    /// The selection, if this is one (for finding it among a step's outputs).
    pub fn selection(&self) -> Option<&Selection> {
        match self {
            ExploreOutput::Selected(s) => Some(s),
            _ => None,
        }
    }
}

/// What the core is doing.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Nothing under way: select (or start a straight run) at the next step.
    Idle,
    /// P has no free partition yet: straight ahead from `origin`.
    Straight {
        /// Where the run started.
        origin: Point,
        /// The farthest the robot got from `origin`.
        best: f64,
        /// When it last got farther.
        last_progress: Duration,
    },
    /// P has no free partition yet and the straight run was blocked: the
    /// reactive module's wander (straight on, turning away from obstacles).
    Wandering,
    /// The robot stood still with a goal pending (held in a local minimum
    /// of the reactive module, or wedged): the reactive wander frees it
    /// until `until`, then a new selection.
    Recovering {
        /// When the wander ends.
        until: Duration,
    },
    /// A trip to `target` was interrupted: replan it at the next step.
    Resume {
        /// The target of the interrupted trip.
        target: PartitionId,
    },
    /// On the way to (and then around) a target.
    Travelling {
        /// The target partition.
        target: PartitionId,
        /// The graph path (for naming a failed crossing).
        plan: Option<Plan>,
        /// The waypoints still ahead, the coverage of the target included.
        route: VecDeque<Point>,
        /// The nearest the robot got to the first waypoint of `route`.
        best: f64,
        /// When it last got nearer.
        last_progress: Duration,
        /// When the robot first touched something since `last_progress`.
        pressed_since: Option<Duration>,
        /// P's shape when planned: (partitions, next id); a change means replan.
        shape: (usize, u64),
        /// Whether the robot has been in the target partition on this trip.
        reached: bool,
    },
}

/// The pure core of the explore actor.
#[derive(Debug, Clone)]
pub struct Explorer {
    params: ExploreParams,
    rng: Pcg64,
    /// The partitions the robot has been in (by odometry), for the
    /// frontier strategy: the others are unexplored.
    entered: std::collections::BTreeSet<PartitionId>,
    phase: Phase,
    /// U_m after each selection: `[t_s, U_m]` (bounded, see [`push_bounded`]).
    curve: Vec<[f64; 2]>,
    /// When the last selection was made.
    last_selection: Option<Duration>,
    /// Targets not to select again before the given time.
    tabu: std::collections::BTreeMap<PartitionId, Duration>,
    /// The cut-off partition the last selection escaped from (so the
    /// warning is logged once per escape, not on every selection).
    escaping_from: Option<PartitionId>,
    /// Where the robot last moved to (beyond `min_progress`) and when.
    last_moved: Option<(Point, Duration)>,
    /// Whether the latest frame showed a contact ([`Explorer::note_touching`]).
    touching: bool,
}

/// The most points a utility curve keeps: a daemon selects targets for
/// months, and its curve must not grow with them.
pub const CURVE_CAPACITY: usize = 2048;

/// Appends `point` to `curve`, keeping it within [`CURVE_CAPACITY`]: when
/// full, every other point is dropped (the first is kept), so the curve
/// still spans the whole run, at a coarser step for its older part.
pub fn push_bounded(curve: &mut Vec<[f64; 2]>, point: [f64; 2]) {
    if curve.len() >= CURVE_CAPACITY {
        let mut k = 0;
        curve.retain(|_| {
            k += 1;
            k % 2 == 1
        });
    }
    curve.push(point);
}

fn shape(p: &Partitioning) -> (usize, u64) {
    (p.len(), p.next_id())
}

fn dist(a: Point, b: Point) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Waypoints that cover `rect` from `entry`: to the nearest corner of the
/// rectangle inset by `clearance` (axis-parallel), then around the other
/// three corners. Every move is parallel to an axis.
pub fn coverage_route(rect: &cogmap_config::Rect, entry: Point, clearance: f64) -> Vec<Point> {
    let cx = clearance.min(0.5 * rect.width());
    let cy = clearance.min(0.5 * rect.height());
    let corners = [
        (rect.x0 + cx, rect.y0 + cy),
        (rect.x1 - cx, rect.y0 + cy),
        (rect.x1 - cx, rect.y1 - cy),
        (rect.x0 + cx, rect.y1 - cy),
    ];
    let first = (0..4)
        .min_by(|&a, &b| dist(corners[a], entry).total_cmp(&dist(corners[b], entry)))
        .unwrap_or(0);
    let mut out = vec![(corners[first].0, entry.1)];
    out.extend((0..4).map(|k| corners[(first + k) % 4]));
    out.dedup();
    out.retain(|&p| p != entry);
    out
}

impl Explorer {
    /// A core with nothing under way.
    pub fn new(params: ExploreParams) -> Self {
        let rng = Pcg64::seed_from_u64(params.seed);
        Explorer {
            params,
            rng,
            entered: std::collections::BTreeSet::new(),
            phase: Phase::Idle,
            curve: Vec::new(),
            last_selection: None,
            tabu: std::collections::BTreeMap::new(),
            escaping_from: None,
            last_moved: None,
            touching: false,
        }
    }

    /// Notes whether the latest frame shows a contact (the shell calls it
    /// before [`Explorer::step`] with [`crate::motion::ContactSense`]'s answer).
    pub fn note_touching(&mut self, touching: bool) {
        self.touching = touching;
    }

    /// U_m after each selection so far, `[t_s, U_m]`.
    pub fn utility_curve(&self) -> &[[f64; 2]] {
        &self.curve
    }

    /// The mode changed: what is under way stops. A trip to a target is
    /// resumed (replanned from wherever the robot is then) rather than
    /// replaced by a new selection: a modelling episode is an interruption,
    /// and every selection decays every counter.
    pub fn reset(&mut self) {
        self.phase = match std::mem::replace(&mut self.phase, Phase::Idle) {
            Phase::Travelling { target, .. } | Phase::Resume { target } => Phase::Resume { target },
            _ => Phase::Idle,
        };
        // Standing still while modelling was modelling's business.
        self.last_moved = None;
    }

    /// Whether the robot has stood still (within `min_progress`) for
    /// `stuck_timeout` while a trip was under way; notes its movement.
    fn stuck(&mut self, t: Duration, here: Point) -> bool {
        let travelling = matches!(self.phase, Phase::Travelling { .. });
        match self.last_moved {
            Some((at, _)) if dist(at, here) > self.params.min_progress => {
                self.last_moved = Some((here, t));
                false
            }
            Some((_, since)) => travelling && t.saturating_sub(since) > self.params.stuck_timeout,
            None => {
                self.last_moved = Some((here, t));
                false
            }
        }
    }

    /// One step at time `t` with the robot at `pose` (odometry) and the latest map.
    pub fn step(&mut self, t: Duration, pose: Pose, map: &MapSnapshot) -> Vec<ExploreOutput> {
        let here = (pose.x, pose.y);
        let p = &*map.partitioning;
        if p.free_partitions().next().is_none() {
            return self.straight(t, here);
        }
        if let Some(q) = p.partition_at(here.0, here.1) {
            self.entered.insert(q.id);
        }
        if let Phase::Recovering { until } = self.phase {
            if t < until {
                return Vec::new();
            }
            self.phase = Phase::Idle;
        }
        if self.stuck(t, here) {
            tracing::warn!(
                at_mm = ?((here.0 * 1000.0).round(), (here.1 * 1000.0).round()),
                still_s = self.params.stuck_timeout.as_secs_f64(),
                "the robot has not moved with a goal pending: wandering to get free"
            );
            self.phase = Phase::Recovering {
                until: t + self.params.recovery,
            };
            self.last_moved = Some((here, t + self.params.recovery));
            return vec![ExploreOutput::Goal(MotionGoal::Wander)];
        }
        let mut out = Vec::new();
        let mut failed = false;
        let mut unreached = None;
        // A trip inside its target that made no progress for the timeout:
        // the waypoint it was held off is skipped and the coverage goes on
        // (neither a new selection — each one decays every counter, and
        // re-selecting every few seconds drove U_m to K — nor the same
        // route again, which held the robot against a wall for hours).
        let mut stuck_inside = None;
        if let Phase::Travelling {
            plan,
            route,
            best,
            last_progress,
            pressed_since,
            shape: planned,
            target,
            reached,
        } = &mut self.phase
        {
            if *planned != shape(p) || p.get(*target).is_none() {
                // P changed under the plan: its ids and passages may be gone.
                self.phase = Phase::Idle;
            } else {
                *reached |= p
                    .partition_at(here.0, here.1)
                    .is_some_and(|q| q.id == *target);
                if !*reached {
                    unreached = Some(*target);
                }
                while route
                    .front()
                    .is_some_and(|&w| dist(w, here) <= self.params.arrive_tolerance)
                {
                    route.pop_front();
                    *best = f64::INFINITY;
                    *last_progress = t;
                    *pressed_since = None;
                }
                if self.touching && pressed_since.is_none() {
                    *pressed_since = Some(t);
                }
                let pressed_too_long = pressed_since
                    .is_some_and(|at| t.saturating_sub(at) > self.params.contact_patience);
                match route.front() {
                    None => {
                        if *reached {
                            out.push(ExploreOutput::Feedback(MapFeedback::TargetCovered {
                                target: *target,
                            }));
                        }
                        failed = true;
                    }
                    Some(&w) => {
                        let d = dist(w, here);
                        if d < *best - self.params.min_progress {
                            *best = d;
                            *last_progress = t;
                            *pressed_since = None;
                        } else if pressed_too_long
                            || t.saturating_sub(*last_progress) > self.params.progress_timeout
                            || (*reached
                                && t.saturating_sub(*last_progress) > self.params.coverage_patience)
                        {
                            // Only the full timeout is evidence that the
                            // crossing cannot be made: a robot pressed
                            // against something gives the trip up, but D
                            // (for ever) is not told — a contact at a
                            // doorway's jamb is not a wall across it.
                            let timed_out =
                                t.saturating_sub(*last_progress) > self.params.progress_timeout;
                            let from = start_partition(p, here).ok().filter(|_| timed_out);
                            let next = plan.as_ref().zip(from).and_then(|(plan, from)| {
                                let k = plan.partitions.iter().position(|&q| q == from)?;
                                plan.partitions.get(k + 1).copied()
                            });
                            if let (Some(from), Some(to)) = (from, next) {
                                out.push(ExploreOutput::Feedback(MapFeedback::FailedCrossing {
                                    from,
                                    to,
                                }));
                            }
                            if *reached {
                                // Held off this waypoint inside the target
                                // (an obstacle the map does not hold, a
                                // corner too near a wall): skip it and cover
                                // the rest; the trip ends when none is left.
                                stuck_inside = Some((*target, w));
                                route.pop_front();
                                *best = f64::INFINITY;
                                *last_progress = t;
                                *pressed_since = None;
                            } else {
                                failed = true;
                            }
                        }
                    }
                }
            }
        }
        if failed {
            // Finished or given up; a target never entered is left alone a while.
            if let Some(target) = unreached {
                self.tabu.insert(target, t + self.params.unreached_tabu);
            }
            self.phase = Phase::Idle;
        }
        if let Some((target, skipped)) = stuck_inside {
            tracing::warn!(
                target = %target,
                at_mm = ?((here.0 * 1000.0).round(), (here.1 * 1000.0).round()),
                skipped_mm = ?((skipped.0 * 1000.0).round(), (skipped.1 * 1000.0).round()),
                "no progress inside the target: skipping that waypoint"
            );
            let rest: Vec<Point> = match &self.phase {
                Phase::Travelling { route, .. } => route.iter().copied().collect(),
                _ => Vec::new(),
            };
            if rest.is_empty() {
                self.phase = Phase::Idle;
            } else {
                out.push(ExploreOutput::Goal(MotionGoal::Waypoints(rest)));
                return out;
            }
        }
        if let Phase::Resume { target } = self.phase {
            self.phase = Phase::Idle;
            if let Some(goal) = self.travel_to(t, here, p, &map.graph, target) {
                out.push(goal);
                return out;
            }
        }
        if matches!(
            self.phase,
            Phase::Idle | Phase::Straight { .. } | Phase::Wandering
        ) {
            out.extend(self.select(t, here, map));
        }
        out
    }

    fn straight(&mut self, t: Duration, here: Point) -> Vec<ExploreOutput> {
        if let Phase::Straight {
            origin,
            best,
            last_progress,
        } = &mut self.phase
        {
            let d = dist(*origin, here);
            if d > *best + self.params.min_progress {
                *best = d;
                *last_progress = t;
                return Vec::new();
            }
            if t.saturating_sub(*last_progress) <= self.params.straight_timeout {
                return Vec::new();
            }
            // Blocked: go on reactively until a partition exists.
            self.phase = Phase::Wandering;
            return vec![ExploreOutput::Goal(MotionGoal::Wander)];
        }
        if self.phase == Phase::Wandering {
            return Vec::new();
        }
        let heading = self.rng.random_range(0.0..std::f64::consts::TAU);
        let far = self.params.straight_distance;
        self.phase = Phase::Straight {
            origin: here,
            best: 0.0,
            last_progress: t,
        };
        vec![ExploreOutput::Goal(MotionGoal::Waypoints(vec![(
            here.0 + far * heading.cos(),
            here.1 + far * heading.sin(),
        )]))]
    }

    fn select(&mut self, t: Duration, here: Point, map: &MapSnapshot) -> Vec<ExploreOutput> {
        if self
            .last_selection
            .is_some_and(|last| t.saturating_sub(last) < self.params.min_selection_interval)
        {
            return Vec::new();
        }
        self.tabu.retain(|_, until| *until > t);
        let mut p: Partitioning = (*map.partitioning).clone();
        let graph = &map.graph;
        let from = start_partition(&p, here).ok();
        // Only targets on the robot's component of the graph can be reached.
        let components = graph.components();
        let component_of = |id: PartitionId| graph.index_of(id).map(|k| components[k]);
        let mine = from.and_then(component_of);
        let tabu = &self.tabu;
        // The robot's own partition may be cut off from the graph (a sliver
        // beside a wall, narrower passages than the robot): with no other
        // target in its component, every selection would pick that one
        // partition again, covered in an instant, and decay every counter
        // each time. Then any other free partition is a target, driven to
        // straight (the reactive module keeps the robot off the walls).
        let cut_off = from.is_some_and(|from| {
            !p.free_partitions()
                .any(|q| q.id != from && component_of(q.id) == mine && !tabu.contains_key(&q.id))
        }) && p.free_partitions().any(|q| Some(q.id) != from);
        if cut_off && self.escaping_from != from {
            tracing::warn!(
                partition = ?from.map(|id| id.to_string()),
                at_mm = ?((here.0 * 1000.0).round(), (here.1 * 1000.0).round()),
                "the robot's partition has no path to any other: heading for one directly"
            );
        }
        self.escaping_from = if cut_off { from } else { None };
        let eligible = |id: PartitionId| {
            if cut_off {
                return Some(id) != from && !tabu.contains_key(&id);
            }
            (mine.is_none() || component_of(id) == mine) && !tabu.contains_key(&id)
        };
        let selection = match self.params.strategy {
            Strategy::Active => {
                // Ties of utility go to the target whose trip visits the
                // most: the visits the planned path will count.
                let utility = self.params.utility;
                let paths: std::collections::BTreeMap<PartitionId, Vec<PartitionId>> =
                    shortest_paths(&p, graph, here)
                        .unwrap_or_default()
                        .into_iter()
                        .filter_map(|plan| Some((*plan.partitions.last()?, plan.partitions)))
                        .collect();
                let trip_gain = |p: &Partitioning, id: PartitionId| {
                    paths.get(&id).map_or(f64::NEG_INFINITY, |path| {
                        utility.visit_gain(p, path.get(1..).unwrap_or_default())
                    })
                };
                utility.select_target_by(&mut p, &eligible, &trip_gain)
            }
            Strategy::Random => self
                .params
                .utility
                .select_random(&mut p, &eligible, &mut self.rng),
            Strategy::Frontier => {
                let entered = &self.entered;
                let frontier = |id: PartitionId| eligible(id) && !entered.contains(&id);
                select_frontier(&self.params.utility, &mut p, graph, here, &frontier)
                    .or_else(|| self.params.utility.select_target(&mut p, &eligible))
            }
        };
        let Some(selection) = selection else {
            // Everything reachable is tabu: forget the tabu, try again next step.
            self.tabu.clear();
            return Vec::new();
        };
        self.last_selection = Some(t);
        push_bounded(&mut self.curve, [t.as_secs_f64(), selection.mean_utility]);
        let mut out = vec![
            ExploreOutput::Feedback(MapFeedback::TargetSelected {
                lambda: self.params.utility.lambda,
            }),
            ExploreOutput::Selected(selection),
        ];
        out.extend(self.travel_to(t, here, &p, graph, selection.target));
        out
    }

    /// Until the walls are modelled (P not enclosed) the least known region
    /// is what lies beyond the universe: a target on its edge is explored
    /// beyond that edge too. Two waypoints: the middle of one such side
    /// (chosen at random, seeded), then straight out until something blocks
    /// the robot, which the incoherency detector then reports (a point
    /// outside the universe contradicts P). `None` for an inner target or an
    /// enclosed map.
    fn outward_probe(
        &mut self,
        p: &Partitioning,
        rect: &cogmap_config::Rect,
    ) -> Option<[Point; 2]> {
        if p.is_enclosed() {
            return None;
        }
        let u = p.universe()?;
        let (cx, cy) = rect.center();
        let inset = self.params.clearance;
        let far = self.params.straight_distance;
        let sides: Vec<(Point, Point)> = [
            (rect.x0 <= u.x0, (rect.x0 + inset, cy), (-1.0, 0.0)),
            (rect.x1 >= u.x1, (rect.x1 - inset, cy), (1.0, 0.0)),
            (rect.y0 <= u.y0, (cx, rect.y0 + inset), (0.0, -1.0)),
            (rect.y1 >= u.y1, (cx, rect.y1 - inset), (0.0, 1.0)),
        ]
        .into_iter()
        .filter(|(border, _, _)| *border)
        .map(|(_, at, dir)| (at, dir))
        .collect();
        if sides.is_empty() {
            return None;
        }
        let (at, (dx, dy)) = sides[self.rng.random_range(0..sides.len())];
        Some([at, (at.0 + far * dx, at.1 + far * dy)])
    }

    /// Plans the way to `target` and its coverage; the goal for motion.
    fn travel_to(
        &mut self,
        t: Duration,
        here: Point,
        p: &Partitioning,
        graph: &crate::map::TopologicalGraph,
        target: PartitionId,
    ) -> Option<ExploreOutput> {
        let target_rect = p.get(target)?.rect;
        let planned = shortest_path(p, graph, here, target).ok().and_then(|plan| {
            let w = waypoints(p, here, &plan, self.params.clearance).ok()?;
            Some((plan, w))
        });
        let (plan, mut route) = match planned {
            Some((plan, w)) => (Some(plan), w),
            None => {
                // Off the graph (odometry outside free space): straight for
                // the target's centre, one axis at a time.
                let c = target_rect.center();
                (None, vec![(c.0, here.1), c])
            }
        };
        let entry = route.last().copied().unwrap_or(here);
        route.extend(coverage_route(&target_rect, entry, self.params.clearance));
        if let Some(probe) = self.outward_probe(p, &target_rect) {
            route.extend(probe);
        }
        self.phase = Phase::Travelling {
            target,
            plan,
            route: route.clone().into(),
            best: f64::INFINITY,
            last_progress: t,
            pressed_since: None,
            shape: shape(p),
            reached: false,
        };
        Some(ExploreOutput::Goal(MotionGoal::Waypoints(route)))
    }
}

/// The frontier rule: decays the counters as the others do, then picks
/// the `frontier` partition with the shortest planned path from `here`
/// (ties: the lower id). `None` if no frontier partition can be planned to.
fn select_frontier(
    utility: &ExplorationUtility,
    p: &mut Partitioning,
    graph: &crate::map::TopologicalGraph,
    here: Point,
    frontier: &dyn Fn(PartitionId) -> bool,
) -> Option<Selection> {
    let candidates: Vec<PartitionId> = p
        .free_partitions()
        .map(|q| q.id)
        .filter(|&id| frontier(id))
        .collect();
    let (target, _) = candidates
        .into_iter()
        .filter_map(|id| Some((id, shortest_path(p, graph, here, id).ok()?.cost)))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))?;
    p.decay_visits(utility.lambda);
    let visits = p.get(target)?.visits;
    Some(Selection {
        target,
        utility: utility.utility(visits),
        mean_utility: utility.mean_utility(p)?,
    })
}

/// The explore actor's channel ends (the same for every generation).
#[derive(Debug)]
pub struct ExploreEndpoints {
    /// Sensor frames (for the odometry pose and the clock).
    pub frames: broadcast::Receiver<SensorFrame>,
    /// The latest map from map-update (None before its first).
    pub snapshots: watch::Receiver<Option<MapSnapshot>>,
    /// The supervisor's mode: explore acts only while exploring.
    pub mode: ModeReceiver,
    /// Goals for motion.
    pub goals: mpsc::Sender<MotionGoal>,
    /// Decay and failed crossings for map-update.
    pub feedback: mpsc::Sender<MapFeedback>,
    /// U_m after each selection, across generations (for the report).
    pub utility_curve: Arc<std::sync::Mutex<Vec<[f64; 2]>>>,
}

/// Why the explore actor stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExploreError {
    /// The sensor frame channel closed.
    #[error("the sensor frame channel closed")]
    FramesClosed,
    /// Motion or map-update is gone for good.
    #[error("the {0} channel closed")]
    Closed(&'static str),
}

/// The explore actor: steps the core on every frame while exploring.
pub async fn run(
    params: ExploreParams,
    contact: crate::motion::ContactSense,
    endpoints: ExploreEndpoints,
    cancel: CancellationToken,
) -> Result<(), ExploreError> {
    let ExploreEndpoints {
        frames,
        mut snapshots,
        mut mode,
        goals,
        feedback,
        utility_curve,
    } = endpoints;
    let mut frames = frames.resubscribe();
    let mut core = Explorer::new(params);
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => return Ok(()),
            changed = mode.changed() => {
                changed.map_err(|_| ExploreError::Closed("mode"))?;
                core.reset();
            }
            frame = frames.recv() => match frame {
                Ok(frame) => {
                    // Act once map-update has applied this frame (visits
                    // counted, incoherency checked), as its snapshot says:
                    // what explore then sees does not depend on which task
                    // the runtime happened to poll first, so a seed gives
                    // one run. A frame that raised an incoherency is left
                    // alone: the supervisor is switching to modelling.
                    let applied = |s: &Option<MapSnapshot>| {
                        s.as_ref().and_then(|s| s.applied).is_some_and(|a| a.t >= frame.t)
                    };
                    let map = tokio::select! {
                        biased;
                        _ = cancel.cancelled() => return Ok(()),
                        map = snapshots.wait_for(applied) => match map {
                            Ok(map) => map.clone(),
                            Err(_) => return Err(ExploreError::Closed("map snapshot")),
                        },
                    };
                    let Some(map) = map else { continue };
                    if map.applied.is_some_and(|a| a.incoherency) || mode.current() != Mode::Exploring {
                        continue;
                    }
                    core.note_touching(contact.touching(&frame));
                    for output in core.step(frame.t, frame.odometry, &map) {
                        match output {
                            ExploreOutput::Goal(goal) => {
                                tracing::debug!(?goal, "exploration goal");
                                goals.send(goal).await.map_err(|_| ExploreError::Closed("motion goal"))?;
                            }
                            ExploreOutput::Feedback(fb) => {
                                feedback.send(fb).await.map_err(|_| ExploreError::Closed("map feedback"))?;
                            }
                            ExploreOutput::Selected(s) => {
                                tracing::info!(target = %s.target, utility = s.utility, u_m = s.mean_utility, "exploration target selected");
                                if let Ok(mut curve) = utility_curve.lock() {
                                    push_bounded(&mut curve, [frame.t.as_secs_f64(), s.mean_utility]);
                                }
                            }
                        }
                    }
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "explore lagged behind the sensor frames");
                }
                Err(broadcast::error::RecvError::Closed) => return Err(ExploreError::FramesClosed),
            },
        }
    }
}

#[cfg(test)]
mod bounded_curve_tests {
    use super::*;

    #[test]
    fn the_utility_curve_stays_bounded_and_spans_the_run() {
        let mut curve = Vec::new();
        for k in 0..100_000 {
            push_bounded(&mut curve, [f64::from(k), 1.0]);
            assert!(curve.len() <= CURVE_CAPACITY);
        }
        assert_eq!(curve.first().map(|p| p[0]), Some(0.0));
        assert_eq!(curve.last().map(|p| p[0]), Some(99_999.0));
        assert!(curve.windows(2).all(|w| w[1][0] > w[0][0]));
    }
}

#[cfg(test)]
mod frontier_tests {
    use super::*;
    use crate::map::TopologicalGraph;

    /// In the room around the block, the frontier rule takes the nearest
    /// partition the robot has not been in, never one it has, and none
    /// once every partition was entered.
    #[test]
    fn the_frontier_is_the_nearest_partition_never_entered() {
        let mut p = crate::map::fixtures::room();
        let graph = TopologicalGraph::build(&p, 0.3);
        let utility = ExplorationUtility {
            lambda: 0.9,
            k: 2.0,
        };
        let here = (0.5, 0.5);
        let start = p.partition_at(here.0, here.1).expect("free").id;
        let free: Vec<PartitionId> = p.free_partitions().map(|q| q.id).collect();
        assert!(free.len() >= 4, "a ring of free partitions");
        // Only the robot's own partition entered: the target is another
        // one, and the nearest by plan among those.
        let entered = [start];
        let frontier = |id: PartitionId| !entered.contains(&id);
        let chosen =
            select_frontier(&utility, &mut p.clone(), &graph, here, &frontier).expect("a frontier");
        assert_ne!(chosen.target, start);
        let cost = |id| shortest_path(&p, &graph, here, id).expect("planned").cost;
        for &id in free.iter().filter(|&&id| id != start) {
            assert!(
                cost(chosen.target) <= cost(id),
                "{} is nearer than {}",
                id,
                chosen.target
            );
        }
        assert!(chosen.utility.is_finite() && chosen.mean_utility.is_finite());
        // Everything entered: no frontier.
        let none = |_: PartitionId| false;
        assert!(select_frontier(&utility, &mut p, &graph, here, &none).is_none());
    }

    /// Active exploration in the same room, every counter at 0: all tie at
    /// K, and the tie goes to the partition across the block, whose trip
    /// enters two partitions never visited, not to a neighbour (one).
    #[test]
    fn ties_go_to_the_target_whose_trip_visits_most() {
        let p = crate::map::fixtures::room();
        let graph = TopologicalGraph::build(&p, 0.3);
        let here = (0.5, 0.5);
        let hops = |id| {
            shortest_path(&p, &graph, here, id)
                .expect("planned")
                .partitions
                .len()
        };
        let free: Vec<PartitionId> = p.free_partitions().map(|q| q.id).collect();
        let farthest = free.iter().map(|&id| hops(id)).max().expect("free");
        assert_eq!(farthest, 3, "the ring around the block");
        let snap = MapSnapshot {
            revision: 1,
            partitioning: Arc::new(p.clone()),
            graph: Arc::new(graph.clone()),
            lines: Arc::new(Vec::new()),
            incoherency: None,
            applied: None,
        };
        let params = ExploreParams::for_robot(
            ExplorationUtility {
                lambda: 0.95,
                k: 2.0,
            },
            Strategy::Active,
            0.05,
            1,
        );
        let out = Explorer::new(params).step(Duration::ZERO, Pose::new(here.0, here.1, 0.0), &snap);
        let target = out
            .iter()
            .find_map(ExploreOutput::selection)
            .expect("a selection")
            .target;
        assert_eq!(hops(target), farthest, "{target} of {free:?}");
    }
}
