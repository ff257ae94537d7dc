//! The explore core on hand-made maps: the straight run while P = ∅, the
//! target selection order, axis-parallel waypoints, failed crossings, and a
//! closed loop with the map-update core on the ideal lab map (a virtual
//! robot that drives the waypoints exactly) where active exploration visits
//! every free partition and its U_m falls, and lies below a random walk's
//! (paper Fig. 14).

use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::explore::{coverage_route, ExploreOutput, ExploreParams, Explorer, Strategy};
use cogmap_actors::map::planner::shortest_path;
use cogmap_actors::map::{
    ExplorationUtility, Label, MapState, PartitionParams, Partitioning, Point, TopologicalGraph,
};
use cogmap_actors::map_update::{IncoherencyDetector, IncoherencyParams, MapUpdater};
use cogmap_actors::msg::{MapFeedback, MapSnapshot, MotionGoal, SensorFrame};
use cogmap_config::{Pose, Rect, RobotModel};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;

const MIN_PASSAGE: f64 = 0.065;
const RADIUS: f64 = 0.0275;

fn params(strategy: Strategy, seed: u64) -> ExploreParams {
    ExploreParams::for_robot(
        ExplorationUtility {
            lambda: 0.95,
            k: 2.0,
        },
        strategy,
        RADIUS,
        seed,
    )
}

fn lab() -> Partitioning {
    let world = World::resolve("lab").expect("built-in");
    ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 0)
        .expect("ideal map")
        .0
}

fn snapshot(p: &Partitioning) -> MapSnapshot {
    MapSnapshot {
        incoherency: None,
        applied: None,
        revision: 1,
        partitioning: Arc::new(p.clone()),
        graph: Arc::new(TopologicalGraph::build(p, MIN_PASSAGE)),
        lines: Arc::new(Vec::new()),
    }
}

fn at(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn goals(out: &[ExploreOutput]) -> Vec<&MotionGoal> {
    out.iter()
        .filter_map(|o| match o {
            ExploreOutput::Goal(g) => Some(g),
            _ => None,
        })
        .collect()
}

fn axis_parallel(from: Point, route: &[Point]) -> bool {
    let mut prev = from;
    route.iter().all(|&p| {
        let ok = (p.0 - prev.0).abs() < 1e-9 || (p.1 - prev.1).abs() < 1e-9;
        prev = p;
        ok
    })
}

/// The lowest id made the only partition never visited (every other one
/// visited once, so below K after the decay): a core stepped once from
/// its centre selects it. Its id, the centre, the map and the route sent.
fn first_trip_in_the_lowest_id(
    core: &mut Explorer,
    map: &Partitioning,
) -> (
    cogmap_actors::map::PartitionId,
    Point,
    Partitioning,
    Vec<Point>,
) {
    let here = map.free_partitions().map(|q| q.id).min().expect("free");
    let mut map = map.clone();
    let others: Vec<_> = map
        .free_partitions()
        .map(|q| q.id)
        .filter(|&id| id != here)
        .collect();
    for id in others {
        map.record_visit(id).expect("a known partition");
    }
    let snap = snapshot(&map);
    let c = map.get(here).expect("exists").rect.center();
    let out = core.step(at(0.0), Pose::new(c.0, c.1, 0.0), &snap);
    assert!(
        out.iter()
            .any(|o| matches!(o, ExploreOutput::Selected(s) if s.target == here)),
        "{out:?}"
    );
    let [MotionGoal::Waypoints(route)] = goals(&out)[..] else {
        panic!("a route: {out:?}")
    };
    (here, c, map, route.clone())
}

#[test]
fn with_p_empty_it_drives_straight_then_wanders_when_blocked() {
    let empty = snapshot(&Partitioning::new(PartitionParams::default()));
    let mut core = Explorer::new(params(Strategy::Active, 7));
    let pose = Pose::new(0.1, 0.1, 0.0);
    let out = core.step(at(0.0), pose, &empty);
    let [MotionGoal::Waypoints(w)] = goals(&out)[..] else {
        panic!("one straight goal: {out:?}")
    };
    assert_eq!(w.len(), 1);
    let far = (w[0].0 - 0.1).hypot(w[0].1 - 0.1);
    assert!(far > 10.0, "far ahead: {far}");
    // Moving: nothing new.
    for k in 1..30 {
        let p = Pose::new(0.1 + 0.005 * k as f64, 0.1, 0.0);
        assert!(core.step(at(0.1 * k as f64), p, &empty).is_empty());
    }
    // Blocked for longer than the timeout: the reactive wander takes over.
    let stuck = Pose::new(0.245, 0.1, 0.0);
    let mut handed_over = false;
    for k in 0..100 {
        let out = core.step(at(3.0 + 0.1 * k as f64), stuck, &empty);
        if goals(&out) == vec![&MotionGoal::Wander] {
            handed_over = true;
            break;
        }
        assert!(out.is_empty(), "{out:?}");
    }
    assert!(handed_over);
    // Another seed, another direction.
    let mut other = Explorer::new(params(Strategy::Active, 8));
    let out2 = other.step(at(0.0), pose, &empty);
    assert_ne!(goals(&out2), goals(&out));
}

#[test]
fn the_first_target_is_the_one_whose_trip_enters_most_partitions_with_axis_parallel_waypoints() {
    let map = lab();
    let snap = snapshot(&map);
    let mut core = Explorer::new(params(Strategy::Active, 1));
    let start = (0.1, 0.1);
    let out = core.step(at(0.0), Pose::new(start.0, start.1, 0.0), &snap);
    let selection = *out
        .iter()
        .find_map(ExploreOutput::selection)
        .expect("a selection");
    // Every counter is 0: U_e = K everywhere, and the tie goes to the
    // target whose planned path enters the most partitions (each entry
    // counts a visit worth K - 1 now); among those, the smallest id.
    let entered = |id| {
        shortest_path(&map, &snap.graph, start, id)
            .expect("planned")
            .partitions
            .len()
    };
    let most = map
        .free_partitions()
        .map(|q| entered(q.id))
        .max()
        .expect("free");
    let lowest = map
        .free_partitions()
        .map(|q| q.id)
        .filter(|&id| entered(id) == most)
        .min()
        .expect("free");
    assert!(most > 2, "a trip through the lab: {most} partitions");
    assert_eq!(selection.target, lowest);
    assert_eq!(selection.utility, 2.0);
    assert_eq!(selection.mean_utility, 2.0);
    assert!(
        out.contains(&ExploreOutput::Feedback(MapFeedback::TargetSelected {
            lambda: 0.95
        }))
    );
    let [MotionGoal::Waypoints(route)] = goals(&out)[..] else {
        panic!("one route: {out:?}")
    };
    assert!(!route.is_empty());
    assert!(axis_parallel(start, route), "{route:?}");
    // The route ends covering the target.
    let target = map.get(lowest).expect("exists").rect;
    assert!(route
        .iter()
        .rev()
        .take(4)
        .all(|&(x, y)| target.contains(x, y)));
    assert_eq!(core.utility_curve(), &[[0.0, 2.0]]);
}

#[test]
fn coverage_visits_the_inset_corners_axis_parallel() {
    let r = Rect::from([0.0, 0.0, 0.4, 0.2]);
    let entry = (0.2, 0.1);
    let route = coverage_route(&r, entry, 0.05);
    assert!(axis_parallel(entry, &route), "{route:?}");
    for corner in [(0.05, 0.05), (0.35, 0.05), (0.35, 0.15), (0.05, 0.15)] {
        assert!(
            route
                .iter()
                .any(|&p| (p.0 - corner.0).abs() < 1e-12 && (p.1 - corner.1).abs() < 1e-12),
            "{corner:?} missing from {route:?}"
        );
    }
    // A partition narrower than twice the clearance: its centre line.
    let thin = Rect::from([0.0, 0.0, 0.06, 0.5]);
    let route = coverage_route(&thin, (0.03, 0.25), 0.05);
    assert!(
        route.iter().all(|p| (p.0 - 0.03).abs() < 1e-12),
        "{route:?}"
    );
}

/// Steps `core` at `start` until it selects a target other than the start
/// partition; the time reached and that target.
fn select_a_trip_out(
    core: &mut Explorer,
    snap: &MapSnapshot,
    start: Pose,
    from: cogmap_actors::map::PartitionId,
) -> (f64, cogmap_actors::map::PartitionId) {
    let mut t = 0.0;
    let mut out = core.step(at(t), start, snap);
    let mut guard = 0;
    while out
        .iter()
        .any(|o| matches!(o, ExploreOutput::Selected(s) if s.target == from))
    {
        // The target is the start partition: finish it and select again.
        guard += 1;
        assert!(guard < 5);
        core.reset();
        t += 3.0;
        out = core.step(at(t), start, snap);
    }
    let target = out
        .iter()
        .find_map(ExploreOutput::selection)
        .expect("a selection")
        .target;
    (t, target)
}

/// Steps a robot that never moves from `start` (touching nothing) until a
/// crossing is reported failed: after how many 0.1 s steps, the feedback
/// and the target selected in the same step.
fn step_until_a_failed_crossing(
    core: &mut Explorer,
    snap: &MapSnapshot,
    start: Pose,
    t: f64,
) -> Option<(u32, MapFeedback, Option<cogmap_actors::map::PartitionId>)> {
    for k in 1..400 {
        let out = core.step(at(t + 0.1 * k as f64), start, snap);
        if let Some(fb) = out.iter().find_map(|o| match o {
            ExploreOutput::Feedback(f @ MapFeedback::FailedCrossing { .. }) => Some(*f),
            _ => None,
        }) {
            let reselected = out.iter().find_map(|o| match o {
                ExploreOutput::Selected(sel) => Some(sel.target),
                _ => None,
            });
            return Some((k, fb, reselected));
        }
    }
    None
}

#[test]
fn a_crossing_without_progress_is_reported_as_failed() {
    let map = lab();
    let snap = snapshot(&map);
    let mut core = Explorer::new(params(Strategy::Active, 1));
    let start = Pose::new(0.1, 0.1, 0.0);
    let from = map.partition_at(0.1, 0.1).expect("free").id;
    let (t, failed_target) = select_a_trip_out(&mut core, &snap, start, from);
    // The robot never moves: after the timeout the first crossing is failed.
    let (k, fb, reselected) =
        step_until_a_failed_crossing(&mut core, &snap, start, t).expect("a failed crossing");
    assert!(0.1 * k as f64 > 20.0, "not before the 20 s timeout: {k}");
    let MapFeedback::FailedCrossing { from: a, to: b } = fb else {
        unreachable!()
    };
    assert_eq!(a, from);
    assert!(snap.graph.has_arc(a, b), "the crossing was a planned arc");
    // The next selection (made in the same step) leaves the unreached
    // target alone, though its counter is still 0.
    let next = reselected.expect("selects again");
    assert_ne!(next, failed_target);
}

/// Steps a robot that never moves from `start` and touches something until
/// the trip is given up (a new selection, the target left alone): after how
/// many 0.1 s steps, and whether a failed crossing was reported on the way.
fn step_until_given_up(
    core: &mut Explorer,
    snap: &MapSnapshot,
    start: Pose,
    t: f64,
    target: cogmap_actors::map::PartitionId,
) -> Option<(u32, bool)> {
    let mut failed_crossing = false;
    for k in 1..400 {
        core.note_touching(true);
        let out = core.step(at(t + 0.1 * k as f64), start, snap);
        failed_crossing |= out.iter().any(|o| {
            matches!(
                o,
                ExploreOutput::Feedback(MapFeedback::FailedCrossing { .. })
            )
        });
        if let Some(next) = out.iter().find_map(|o| match o {
            ExploreOutput::Selected(sel) => Some(sel.target),
            _ => None,
        }) {
            assert_ne!(next, target, "the target given up is left alone");
            return Some((k, failed_crossing));
        }
    }
    None
}

#[test]
fn a_trip_the_robot_is_pressed_against_is_given_up_after_the_contact_patience() {
    let map = lab();
    let snap = snapshot(&map);
    let from = map.partition_at(0.1, 0.1).expect("free").id;
    let start = Pose::new(0.1, 0.1, 0.0);
    let p = params(Strategy::Active, 1);
    let (patience, timeout) = (p.contact_patience, p.progress_timeout);
    assert!(patience < timeout);
    let mut core = Explorer::new(p);
    let (t, target) = select_a_trip_out(&mut core, &snap, start, from);
    let (k, failed_crossing) =
        step_until_given_up(&mut core, &snap, start, t, target).expect("given up");
    let waited = Duration::from_secs_f64(0.1 * k as f64);
    assert!(
        waited > patience && waited < patience + Duration::from_millis(500),
        "given up after {waited:?}, patience {patience:?}"
    );
    // A contact is no evidence that the crossing cannot be made: D is not told.
    assert!(!failed_crossing);
}

#[test]
fn a_reset_resumes_the_trip_and_selections_are_rate_limited() {
    let snap = snapshot(&lab());
    let mut core = Explorer::new(params(Strategy::Active, 1));
    let start = Pose::new(0.1, 0.1, 0.0);
    let selected =
        |out: &[ExploreOutput]| out.iter().any(|o| matches!(o, ExploreOutput::Selected(_)));
    let out = core.step(at(0.0), start, &snap);
    assert!(selected(&out));
    let [MotionGoal::Waypoints(first)] = goals(&out)[..] else {
        panic!("a route: {out:?}")
    };
    let target_end = *first.last().expect("non-empty");
    // A modelling episode interrupts the trip: afterwards the same target
    // is replanned from where the robot is, without a new selection.
    core.reset();
    let moved = Pose::new(0.12, 0.1, 0.0);
    let out = core.step(at(0.5), moved, &snap);
    assert!(!selected(&out), "{out:?}");
    let [MotionGoal::Waypoints(resumed)] = goals(&out)[..] else {
        panic!("a replanned route: {out:?}")
    };
    assert_eq!(resumed.last(), Some(&target_end));
    assert!(axis_parallel((0.12, 0.1), resumed), "{resumed:?}");
    // Drive the route at once: arriving at 1.0 s does not select before 2 s.
    let mut t = 0.6;
    for &(x, y) in resumed {
        let out = core.step(at(t), Pose::new(x, y, 0.0), &snap);
        assert!(!selected(&out), "at {t}: {out:?}");
        t += 0.01;
    }
    let end = Pose::new(target_end.0, target_end.1, 0.0);
    assert!(!selected(&core.step(at(1.9), end, &snap)));
    assert!(selected(&core.step(at(2.1), end, &snap)));
    assert_eq!(core.utility_curve().len(), 2);
}

/// Drives the waypoints exactly (1 cm steps at 10 cm/s, nothing in range),
/// feeding frames to map-update and stepping explore; returns the U_m
/// curve and map-update's final map.
fn closed_loop(strategy: Strategy, selections: usize, seed: u64) -> (Vec<[f64; 2]>, Partitioning) {
    let model = RobotModel::resolve("khepera").expect("preset");
    let detector = IncoherencyDetector::new(&model, IncoherencyParams::for_model(&model));
    let state = MapState::capture(&lab(), &[]);
    let mut map = MapUpdater::resume(&state, MIN_PASSAGE, detector).expect("resumes");
    let mut core = Explorer::new(params(strategy, seed));
    let mut pos: Point = (0.1, 0.1);
    let mut route: Vec<Point> = Vec::new();
    let mut t = 0.0;
    let step_len = 0.01;
    while core.utility_curve().len() < selections {
        let snap = map.snapshot();
        let out = core.step(at(t), Pose::new(pos.0, pos.1, 0.0), &snap);
        for o in out {
            match o {
                ExploreOutput::Goal(MotionGoal::Waypoints(w)) => route = w,
                ExploreOutput::Goal(g) => panic!("unexpected goal {g:?}"),
                ExploreOutput::Feedback(fb) => {
                    map.on_feedback(fb, false).expect("applies");
                }
                ExploreOutput::Selected(_) => {}
            }
        }
        // One step along the route.
        if let Some(&next) = route.first() {
            let d = (next.0 - pos.0).hypot(next.1 - pos.1);
            if d <= step_len {
                pos = next;
                route.remove(0);
            } else {
                pos = (
                    pos.0 + step_len * (next.0 - pos.0) / d,
                    pos.1 + step_len * (next.1 - pos.1) / d,
                );
            }
        }
        t += 0.1;
        let frame = SensorFrame {
            t: at(t),
            odometry: Pose::new(pos.0, pos.1, 0.0),
            readings: vec![80.0; 8],
            bumps: Vec::new(),
        };
        let effect = map.on_frame(&frame, true);
        assert_eq!(effect.incoherency, None, "nothing in range");
        assert!(t < 1.0e5, "the loop makes progress");
    }
    (core.utility_curve().to_vec(), map.map().clone())
}

#[test]
fn active_exploration_visits_every_free_partition_and_its_utility_falls() {
    let free = lab().free_partitions().count();
    let (curve, map) = closed_loop(Strategy::Active, 3 * free, 1);
    // The partitions on the start's component of the graph (the lab has
    // two slots narrower than the robot's passage width: unreachable).
    let graph = TopologicalGraph::build(&map, MIN_PASSAGE);
    let comps = graph.components();
    let comp = |id| graph.index_of(id).map(|k| comps[k]);
    let home = comp(map.partition_at(0.1, 0.1).expect("free").id);
    let reachable: Vec<_> = map
        .free_partitions()
        .filter(|p| comp(p.id) == home)
        .collect();
    assert!(reachable.len() >= free - 2, "{} of {free}", reachable.len());
    let unvisited: Vec<_> = reachable
        .iter()
        .filter(|p| p.visits == 0.0)
        .map(|p| p.id)
        .collect();
    assert!(unvisited.is_empty(), "never visited: {unvisited:?}");
    // Time runs forward along the curve.
    assert!(curve.windows(2).all(|w| w[1][0] >= w[0][0]));
    // U_m starts at K and falls: the first selections see unvisited
    // partitions, the last ones a map visited all over.
    assert_eq!(curve[0][1], 2.0);
    let quarter = curve.len() / 4;
    let mean = |s: &[[f64; 2]]| s.iter().map(|p| p[1]).sum::<f64>() / s.len() as f64;
    let (early, late) = (
        mean(&curve[..quarter]),
        mean(&curve[curve.len() - quarter..]),
    );
    assert!(late < early, "U_m early {early:.3}, late {late:.3}");
    assert!(late < 1.5, "late U_m {late:.3}");
    // Only free partitions are ever selected, so occupied counters stay 0.
    assert!(map
        .partitions()
        .filter(|p| p.label == Label::Occupied)
        .all(|p| p.visits == 0.0));
}

#[test]
fn active_exploration_lies_below_a_random_choice_of_targets() {
    let free = lab().free_partitions().count();
    let (active, _) = closed_loop(Strategy::Active, 2 * free, 1);
    let (random, _) = closed_loop(Strategy::Random, 2 * free, 1);
    let mean = |s: &[[f64; 2]]| s.iter().map(|p| p[1]).sum::<f64>() / s.len() as f64;
    let (a, r) = (mean(&active), mean(&random));
    assert!(a < r, "mean U_m active {a:.3} vs random {r:.3}");
    // Same seed, same curve.
    let (again, _) = closed_loop(Strategy::Random, 2 * free, 1);
    assert_eq!(again, random);
}

/// A robot held inside its target (an obstacle the map does not hold, a
/// corner too near a wall) skips the waypoint it cannot reach and covers
/// the rest, one timeout per waypoint, then selects again — it is never
/// sent the same route for ever (a 24 h run stood still for hours so).
#[test]
fn a_robot_held_inside_its_target_skips_that_waypoint_then_selects_again() {
    let mut core = Explorer::new(params(Strategy::Active, 1));
    let (_, c, map, route) = first_trip_in_the_lowest_id(&mut core, &lab());
    let snap = snapshot(&map);
    let t = 0.0;
    assert!(route.len() >= 2, "a coverage route: {route:?}");
    // The robot jiggles on the spot (it moves, but gets no nearer to any
    // waypoint). Each timeout drops the waypoint ahead: the routes sent get
    // shorter, and a new selection follows the last one.
    let mut sent = vec![route.len()];
    let mut reselected_at = None;
    for k in 1..(400 * route.len()) {
        let now = t + 0.1 * k as f64;
        let jiggle = if (k / 10) % 2 == 0 { 0.004 } else { -0.004 };
        let out = core.step(at(now), Pose::new(c.0 + jiggle, c.1, 0.0), &snap);
        if out.iter().any(|o| matches!(o, ExploreOutput::Selected(_))) {
            reselected_at = Some(now - t);
            break;
        }
        if let [MotionGoal::Waypoints(w)] = goals(&out)[..] {
            sent.push(w.len());
        }
    }
    assert!(
        sent.windows(2).all(|w| w[1] < w[0]),
        "each route sent is shorter than the last: {sent:?}"
    );
    let after = reselected_at.expect("a new selection once every waypoint was skipped");
    let skips = sent.len();
    assert!(skips >= 2, "at least one waypoint skipped: {sent:?}");
    // Inside the target the coverage patience applies, not the crossing's
    // progress timeout: held off a corner, the robot is not kept there for
    // the time it takes to prove a passage blocked.
    let p = params(Strategy::Active, 1);
    let (patience, timeout) = (
        p.coverage_patience.as_secs_f64(),
        p.progress_timeout.as_secs_f64(),
    );
    assert!(patience < timeout);
    assert!(
        after > patience * skips as f64 && after < (patience + 1.0) * skips as f64,
        "one coverage patience ({patience} s) per skipped waypoint: {after} s for {skips} skips"
    );
}

/// The explorer's one search to every partition (for breaking ties)
/// plans what the per-target search plans, from every free partition of
/// the lab.
#[test]
fn the_paths_to_every_partition_of_the_lab_are_the_shortest_paths() {
    use cogmap_actors::map::planner::shortest_paths;
    let map = lab();
    let graph = TopologicalGraph::build(&map, MIN_PASSAGE);
    for q in map.free_partitions() {
        let start = q.rect.center();
        let all = shortest_paths(&map, &graph, start).expect("in free space");
        assert!(all.len() > 1, "the lab is connected");
        for plan in &all {
            let target = *plan.partitions.last().expect("a path");
            let one = shortest_path(&map, &graph, start, target).expect("planned");
            assert_eq!(
                plan.partitions, one.partitions,
                "to {target} from {start:?}"
            );
            assert!((plan.cost - one.cost).abs() < 1e-12);
        }
    }
}

/// A robot whose own partition has no arc to any other (a sliver beside a
/// wall, or passages narrower than the graph allows) heads for another
/// partition instead of selecting its own again every few seconds, each
/// selection decaying every counter (U_m went to K so).
#[test]
fn a_robot_cut_off_on_the_graph_heads_for_another_partition() {
    let map = lab();
    // No passage is wide enough: every partition is its own component.
    let cut_off = MapSnapshot {
        graph: Arc::new(TopologicalGraph::build(&map, 100.0)),
        ..snapshot(&map)
    };
    let first_target = |snap: &MapSnapshot, at_point: Point| {
        let mut core = Explorer::new(params(Strategy::Active, 1));
        let out = core.step(at(0.0), Pose::new(at_point.0, at_point.1, 0.0), snap);
        out.iter()
            .find_map(ExploreOutput::selection)
            .map(|s| s.target)
    };
    // With every other partition visited, the lowest id is the only one
    // at K: from inside it, the connected map selects it (the control).
    let lowest = map.free_partitions().map(|q| q.id).min().expect("free");
    let mut visited = map.clone();
    for q in map.free_partitions().filter(|q| q.id != lowest) {
        visited.record_visit(q.id).expect("a known partition");
    }
    let inside = map.get(lowest).expect("exists").rect.center();
    assert_eq!(first_target(&snapshot(&visited), inside), Some(lowest));
    // Cut off, the robot heads elsewhere, from every free partition.
    for q in map.free_partitions() {
        let c = q.rect.center();
        let target = first_target(&cut_off, c).expect("a target although cut off");
        assert_ne!(
            target, q.id,
            "selected its own cut-off partition from {c:?}"
        );
    }
}

/// A robot that stands still with a goal pending (the reactive module's
/// avoidance cancelling the turn towards the waypoint, in a corner) is
/// sent the reactive wander for a while, then a target is selected again;
/// while it moves, nothing of the kind happens.
#[test]
fn a_robot_standing_still_with_a_goal_wanders_free_then_selects_again() {
    let map = lab();
    let snap = snapshot(&map);
    let p = params(Strategy::Active, 1);
    let (stuck, recovery) = (p.stuck_timeout, p.recovery);
    let mut core = Explorer::new(p);
    let start = Pose::new(0.1, 0.1, 0.0);
    assert!(core
        .step(at(0.0), start, &snap)
        .iter()
        .any(|o| matches!(o, ExploreOutput::Selected(_))));
    let mut wander_at = None;
    let mut k = 1;
    while k < 2000 && wander_at.is_none() {
        let now = 0.1 * f64::from(k);
        let out = core.step(at(now), start, &snap);
        if goals(&out).contains(&&MotionGoal::Wander) {
            wander_at = Some(now);
        }
        k += 1;
    }
    let wander_at = wander_at.expect("the wander after standing still");
    assert!(
        wander_at > stuck.as_secs_f64(),
        "not before the stuck timeout: {wander_at}"
    );
    // During the recovery nothing is selected; after it, a target is.
    let mut selected_at = None;
    for j in 1..400 {
        let now = wander_at + 0.1 * f64::from(j);
        let out = core.step(at(now), start, &snap);
        if out.iter().any(|o| matches!(o, ExploreOutput::Selected(_))) {
            selected_at = Some(now);
            break;
        }
    }
    let selected_at = selected_at.expect("a selection after the recovery");
    assert!(selected_at - wander_at >= recovery.as_secs_f64() - 1e-9);
    // A robot that keeps moving is never sent the wander.
    let mut core = Explorer::new(params(Strategy::Active, 1));
    for k in 0..1500 {
        let x = 0.1 + 0.0005 * f64::from(k % 200);
        let out = core.step(at(0.1 * f64::from(k)), Pose::new(x, 0.1, 0.0), &snap);
        assert!(!goals(&out).contains(&&MotionGoal::Wander), "at step {k}");
    }
}

/// A trip that covers its target (the route done inside it) reports the
/// target covered — one visit more for map-update, also when the robot
/// began inside it, which no entry counts (paper Fig. 5, step 4).
#[test]
fn covering_the_target_is_reported_as_a_visit() {
    let mut core = Explorer::new(params(Strategy::Active, 1));
    let (here, _, map, route) = first_trip_in_the_lowest_id(&mut core, &lab());
    let snap = snapshot(&map);
    // Drive the route exactly; the step after the last waypoint reports it.
    let mut covered = Vec::new();
    let mut t = 0.1;
    for &(x, y) in route.iter().chain(route.last()) {
        for o in core.step(at(t), Pose::new(x, y, 0.0), &snap) {
            if let ExploreOutput::Feedback(MapFeedback::TargetCovered { target }) = o {
                covered.push(target);
            }
        }
        t += 0.1;
    }
    assert_eq!(covered, vec![here]);
    // Map-update counts it: the counter of a partition the robot never
    // entered (by frames) rises by one.
    let model = RobotModel::resolve("khepera").expect("preset");
    let detector = IncoherencyDetector::new(&model, IncoherencyParams::for_model(&model));
    let mut updater =
        MapUpdater::resume(&MapState::capture(&map, &[]), MIN_PASSAGE, detector).expect("resumes");
    let before = updater.map().get(here).expect("exists").visits;
    updater
        .on_feedback(MapFeedback::TargetCovered { target: here }, true)
        .expect("a known partition");
    assert_eq!(
        updater.map().get(here).expect("exists").visits,
        before + 1.0
    );
}
