//! The planner (paper §III-E): the shortest path on the topological graph
//! from the robot's position to a target partition, then the low-level plan
//! of axis-parallel waypoints (move parallel to the next shared boundary
//! until in front of its crossing point, then cross it perpendicularly).
//! The paper crosses at a boundary's middle; the crossing point here is the
//! middle of the part of the boundary clear of the map's obstacles by half
//! the minimum passage, about a body radius ([`super::graph::crossing_point`]),
//! which is the same point wherever the whole boundary is clear.
//!
//! Path costs run along crossing points: start → each crossing point →
//! centre of the target, each leg measured in Manhattan distance
//! because the robot only moves parallel to the axes. Dijkstra runs over
//! (arc, side) states so that this cost is exact.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::geom::{manhattan, AxisSegment, Orientation, Point};
use super::graph::TopologicalGraph;
use super::partition::{Label, PartitionId, Partitioning};
use super::MapError;

/// A path on the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The partitions passed through, from the start's to the target.
    pub partitions: Vec<PartitionId>,
    /// The boundaries crossed, one fewer than `partitions`.
    pub crossings: Vec<Crossing>,
    /// Length along the crossing points to the target's centre, metres (Manhattan).
    pub cost: f64,
}

/// One boundary a path crosses, and where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The shared boundary.
    pub boundary: AxisSegment,
    /// The point of `boundary` the robot crosses at.
    pub at: Point,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Queued {
    cost: f64,
    state: usize,
}

impl Eq for Queued {}

impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on cost; ties by state for determinism.
        other
            .cost
            .total_cmp(&self.cost)
            .then(other.state.cmp(&self.state))
    }
}

impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The free partition holding `start`.
pub fn start_partition(p: &Partitioning, start: Point) -> Result<PartitionId, MapError> {
    p.partition_at(start.0, start.1)
        .filter(|q| q.label == Label::Free)
        .map(|q| q.id)
        .ok_or(MapError::NotInFreeSpace(start.0, start.1))
}

/// The shortest path from `start` to the centre of `target`.
pub fn shortest_path(
    p: &Partitioning,
    graph: &TopologicalGraph,
    start: Point,
    target: PartitionId,
) -> Result<Plan, MapError> {
    let from = start_partition(p, start)?;
    p.get(target).ok_or(MapError::UnknownPartition(target))?;
    let (Some(s), Some(t)) = (graph.index_of(from), graph.index_of(target)) else {
        return Err(MapError::NoPath(target));
    };
    let search = Search::run(p, graph, start, s, Some(t));
    search
        .plan_to(p, graph, from, t)
        .ok_or(MapError::NoPath(target))
}

/// The shortest path from `start` to every partition of the graph it can
/// reach (its own included), by the costs of [`shortest_path`], in one
/// search: for choosing among many targets by their paths. A path here
/// may pass through any partition on its way, so its cost is at most
/// [`shortest_path`]'s (which never passes through its target).
pub fn shortest_paths(
    p: &Partitioning,
    graph: &TopologicalGraph,
    start: Point,
) -> Result<Vec<Plan>, MapError> {
    let from = start_partition(p, start)?;
    let Some(s) = graph.index_of(from) else {
        return Err(MapError::NoPath(from));
    };
    let search = Search::run(p, graph, start, s, None);
    Ok((0..graph.nodes().len())
        .filter_map(|k| search.plan_to(p, graph, from, k))
        .collect())
}

/// Dijkstra over (arc, side) states from `start` (in node `s`).
struct Search {
    /// Where the robot is.
    start: Point,
    /// The start's node.
    s: usize,
    /// Cost to each state's crossing point.
    dist: Vec<f64>,
    /// Each state's predecessor (`usize::MAX`: the start).
    prev: Vec<usize>,
    /// Per node, the state that reaches its centre cheapest, with that total.
    best: Vec<Option<(f64, usize)>>,
}

impl Search {
    /// State 2e + k: arc e crossed into its end k (0 → arc.a, 1 → arc.b).
    fn node_of(graph: &TopologicalGraph, state: usize) -> usize {
        let arc = &graph.arcs()[state / 2];
        if state & 1 == 0 {
            arc.a
        } else {
            arc.b
        }
    }

    /// Runs to `target` (stopping once nothing cheaper can reach it, and
    /// never passing through it), or to every node.
    fn run(
        p: &Partitioning,
        graph: &TopologicalGraph,
        start: Point,
        s: usize,
        target: Option<usize>,
    ) -> Search {
        let arcs = graph.arcs();
        let n_states = 2 * arcs.len();
        let mut search = Search {
            start,
            s,
            dist: vec![f64::INFINITY; n_states],
            prev: vec![usize::MAX; n_states],
            best: vec![None; graph.nodes().len()],
        };
        let centre = |node: usize| {
            p.get(graph.nodes()[node])
                .map_or((f64::NAN, f64::NAN), |q| q.rect.center())
        };
        if target == Some(s) {
            // The start's own partition: no crossing to search for.
            return search;
        }
        let mut heap = BinaryHeap::new();
        let push_from = |node: usize,
                         here: Point,
                         base: f64,
                         from_state: usize,
                         came: Option<usize>,
                         search: &mut Search,
                         heap: &mut BinaryHeap<Queued>| {
            for &e in graph.incident(node) {
                if Some(e) == came {
                    continue;
                }
                let arc = &arcs[e];
                let state = if arc.a == node { 2 * e + 1 } else { 2 * e };
                let c = base + manhattan(here, arc.crossing);
                if c < search.dist[state] {
                    search.dist[state] = c;
                    search.prev[state] = from_state;
                    heap.push(Queued { cost: c, state });
                }
            }
        };
        push_from(s, start, 0.0, usize::MAX, None, &mut search, &mut heap);
        while let Some(Queued { cost, state }) = heap.pop() {
            if cost > search.dist[state] {
                continue;
            }
            if let Some(t) = target {
                if search.best[t].is_some_and(|(b, _)| cost >= b) {
                    break;
                }
            }
            let node = Self::node_of(graph, state);
            let here = arcs[state / 2].crossing;
            if node != s {
                let total = cost + manhattan(here, centre(node));
                if search.best[node].is_none_or(|(b, _)| total < b) {
                    search.best[node] = Some((total, state));
                }
            }
            if target == Some(node) {
                continue;
            }
            push_from(
                node,
                here,
                cost,
                state,
                Some(state / 2),
                &mut search,
                &mut heap,
            );
        }
        search
    }

    /// The plan to `node`'s centre, if the search reached it.
    fn plan_to(
        &self,
        p: &Partitioning,
        graph: &TopologicalGraph,
        from: PartitionId,
        node: usize,
    ) -> Option<Plan> {
        if node == self.s {
            let goal = p.get(from)?.rect.center();
            return Some(Plan {
                partitions: vec![from],
                crossings: Vec::new(),
                cost: manhattan(self.start, goal),
            });
        }
        let (cost, mut state) = self.best[node]?;
        let arcs = graph.arcs();
        let mut crossings = Vec::new();
        let mut nodes = Vec::new();
        while state != usize::MAX {
            let arc = &arcs[state / 2];
            crossings.push(Crossing {
                boundary: arc.boundary,
                at: arc.crossing,
            });
            nodes.push(graph.nodes()[Self::node_of(graph, state)]);
            state = self.prev[state];
        }
        nodes.push(from);
        nodes.reverse();
        crossings.reverse();
        Some(Plan {
            partitions: nodes,
            crossings,
            cost,
        })
    }
}

/// The low-level plan: axis-parallel waypoints from `start` through the
/// plan's boundaries to the target's centre. Each crossing is two moves:
/// parallel to the boundary until in front of its crossing point, then perpendicular
/// across it, `clearance` deep into the next partition (at most half its depth).
///
/// The paper makes the parallel move where the robot is. Where that line
/// passes within `clearance` of an obstacle (a table's corner beside the
/// partition's side), the robot first steps towards the boundary, to the
/// line of the same Manhattan length that keeps farthest from the map's
/// obstacles ([`approach_line`]): the reactive module otherwise holds the
/// robot off the corner until the trip times out and the crossing goes
/// into D (lab seed 2: a shelf's corner 2.4 cm from the turn cut the
/// room's right half off for the rest of the hour).
pub fn waypoints(
    p: &Partitioning,
    start: Point,
    plan: &Plan,
    clearance: f64,
) -> Result<Vec<Point>, MapError> {
    let obstacles = Obstacles::of(p);
    let mut out: Vec<Point> = Vec::new();
    let mut pos = start;
    let push = |pt: Point, out: &mut Vec<Point>, pos: &mut Point| {
        if pt != *pos {
            out.push(pt);
            *pos = pt;
        }
    };
    for (k, crossing) in plan.crossings.iter().enumerate() {
        let seg = &crossing.boundary;
        let next = p
            .get(plan.partitions[k + 1])
            .ok_or(MapError::UnknownPartition(plan.partitions[k + 1]))?
            .rect;
        let (mx, my) = crossing.at;
        match seg.orientation {
            Orientation::Vertical => {
                let x = approach_line(&obstacles, pos, seg, crossing.at, clearance);
                push((x, pos.1), &mut out, &mut pos);
                push((x, my), &mut out, &mut pos);
                let into_right = next.x0 == seg.at;
                let depth = clearance.min(0.5 * next.width());
                let x = if into_right {
                    seg.at + depth
                } else {
                    seg.at - depth
                };
                push((x, my), &mut out, &mut pos);
            }
            Orientation::Horizontal => {
                let y = approach_line(&obstacles, pos, seg, crossing.at, clearance);
                push((pos.0, y), &mut out, &mut pos);
                push((mx, y), &mut out, &mut pos);
                let into_top = next.y0 == seg.at;
                let depth = clearance.min(0.5 * next.height());
                let y = if into_top {
                    seg.at + depth
                } else {
                    seg.at - depth
                };
                push((mx, y), &mut out, &mut pos);
            }
        }
    }
    let target = plan
        .partitions
        .last()
        .copied()
        .ok_or(MapError::State("empty plan".into()))?;
    let (cx, cy) = p
        .get(target)
        .ok_or(MapError::UnknownPartition(target))?
        .rect
        .center();
    // Finish deeper along the last crossing's direction, then sideways.
    match plan.crossings.last().map(|c| c.boundary.orientation) {
        Some(Orientation::Horizontal) => {
            push((pos.0, cy), &mut out, &mut pos);
        }
        _ => {
            push((cx, pos.1), &mut out, &mut pos);
        }
    }
    push((cx, cy), &mut out, &mut pos);
    Ok(out)
}

/// Lines parallel to a boundary the approach may take, between the
/// robot's and the boundary's (the paper's line is the first).
const APPROACH_CANDIDATES: usize = 16;

/// What the approach to a crossing keeps clear of: the occupied
/// partitions and, once the walls are modelled, the universe's edges.
struct Obstacles {
    occupied: Vec<cogmap_config::Rect>,
    walls: Option<cogmap_config::Rect>,
}

impl Obstacles {
    fn of(p: &Partitioning) -> Obstacles {
        Obstacles {
            occupied: p
                .partitions()
                .filter(|q| q.label == Label::Occupied)
                .map(|q| q.rect)
                .collect(),
            walls: p.walls(),
        }
    }

    /// The distance from the axis-parallel segment a–b to the nearest obstacle.
    fn clearance_of(&self, a: Point, b: Point) -> f64 {
        let (x0, x1) = (a.0.min(b.0), a.0.max(b.0));
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        let to_walls = self.walls.map_or(f64::INFINITY, |u| {
            (x0 - u.x0).min(u.x1 - x1).min(y0 - u.y0).min(u.y1 - y1)
        });
        self.occupied
            .iter()
            .map(|r| {
                let gx = (r.x0 - x1).max(x0 - r.x1).max(0.0);
                let gy = (r.y0 - y1).max(y0 - r.y1).max(0.0);
                gx.hypot(gy)
            })
            .fold(to_walls, f64::min)
    }
}

/// The coordinate across `seg` of the line the robot moves parallel to
/// `seg` on before it turns to cross at `at`: of the lines between the
/// robot's (`pos`) and the boundary's, which all give the same Manhattan
/// length, the first (from the robot's) whose three legs (the step towards
/// the boundary, the parallel move, the approach to `at`) keep `want` from
/// every obstacle, else the one that keeps farthest. The step's first
/// `want` is not counted: it starts where the robot already is.
fn approach_line(
    obstacles: &Obstacles,
    pos: Point,
    seg: &AxisSegment,
    at: Point,
    want: f64,
) -> f64 {
    // In the boundary's frame: u across it, v along it.
    let (u0, v0, v_at) = match seg.orientation {
        Orientation::Vertical => (pos.0, pos.1, at.1),
        Orientation::Horizontal => (pos.1, pos.0, at.0),
    };
    let point = |u: f64, v: f64| match seg.orientation {
        Orientation::Vertical => (u, v),
        Orientation::Horizontal => (v, u),
    };
    let score = |u: f64| {
        let step_from = u0 + (u - u0).clamp(-want, want);
        let step = if u == u0 {
            f64::INFINITY
        } else {
            obstacles.clearance_of(point(step_from, v0), point(u, v0))
        };
        let parallel = obstacles.clearance_of(point(u, v0), point(u, v_at));
        let approach = obstacles.clearance_of(point(u, v_at), point(seg.at, v_at));
        step.min(parallel).min(approach)
    };
    let mut best = (u0, score(u0));
    for k in 1..=APPROACH_CANDIDATES {
        if best.1 >= want {
            break;
        }
        let u = u0 + (seg.at - u0) * k as f64 / APPROACH_CANDIDATES as f64;
        let s = score(u);
        if s > best.1 {
            best = (u, s);
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::RectilinearPolygon;
    use crate::map::partition::{BoundaryKind, PartitionParams};
    use cogmap_config::Rect;

    fn two_rooms() -> Partitioning {
        // 4×2 room, wall x ∈ [2, 2.2] from y = 0 to 1.2: pass above it.
        let mut p = Partitioning::new(PartitionParams::default());
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 4.0, 2.0])),
            BoundaryKind::Enclosure,
        )
        .unwrap();
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([2.0, 0.0, 2.2, 1.2])),
            BoundaryKind::Obstacle,
        )
        .unwrap();
        p
    }

    /// One search to every partition gives the plans a search per target
    /// gives, from anywhere in the map, and the start's own.
    #[test]
    fn the_paths_to_every_partition_are_the_shortest_paths() {
        for p in [two_rooms(), crate::map::fixtures::room()] {
            let g = TopologicalGraph::build(&p, 0.1);
            for start in p.free_partitions().map(|q| q.rect.center()) {
                let start = (start.0 - 0.05, start.1 + 0.03);
                let all = shortest_paths(&p, &g, start).unwrap();
                assert_eq!(all.len(), p.free_partitions().count(), "all reachable");
                for plan in &all {
                    let target = *plan.partitions.last().unwrap();
                    assert_eq!(plan, &shortest_path(&p, &g, start, target).unwrap());
                }
            }
        }
    }

    #[test]
    fn path_goes_around_the_wall_and_waypoints_are_axis_parallel() {
        let p = two_rooms();
        let g = TopologicalGraph::build(&p, 0.1);
        let start = (0.5, 0.5);
        let target = p.partition_at(3.5, 0.5).unwrap().id;
        let plan = shortest_path(&p, &g, start, target).unwrap();
        assert!(plan.partitions.len() >= 2);
        assert_eq!(plan.crossings.len(), plan.partitions.len() - 1);
        let wps = waypoints(&p, start, &plan, 0.05).unwrap();
        let mut prev = start;
        for &w in &wps {
            assert!(
                w.0 == prev.0 || w.1 == prev.1,
                "{prev:?} → {w:?} is not axis-parallel"
            );
            assert!(
                p.partition_at(w.0, w.1)
                    .is_some_and(|q| q.label == Label::Free),
                "{w:?} not free"
            );
            prev = w;
        }
        assert_eq!(*wps.last().unwrap(), p.get(target).unwrap().rect.center());
        // Every boundary is crossed at its crossing point, perpendicular to it.
        for crossing in &plan.crossings {
            let (seg, m) = (&crossing.boundary, crossing.at);
            let crossed_there = wps.windows(2).any(|w| match seg.orientation {
                Orientation::Vertical => {
                    w[0].1 == m.1 && w[1].1 == m.1 && (w[0].0 - seg.at) * (w[1].0 - seg.at) <= 0.0
                }
                Orientation::Horizontal => {
                    w[0].0 == m.0 && w[1].0 == m.0 && (w[0].1 - seg.at) * (w[1].1 - seg.at) <= 0.0
                }
            });
            assert!(
                crossed_there || wps.first().is_some_and(|w| *w == m),
                "{seg:?} not crossed at {m:?}"
            );
        }
    }

    #[test]
    fn low_level_plan_of_one_crossing() {
        // Two free partitions side by side: [0,1]×[0,2] and [1,3]×[0,0.8]
        // (the corner (1, 0.8) is connected downwards: 0.8 < 1).
        let mut p = Partitioning::new(PartitionParams::default());
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 3.0, 2.0])),
            BoundaryKind::Enclosure,
        )
        .unwrap();
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([1.0, 0.8, 3.0, 2.0])),
            BoundaryKind::Obstacle,
        )
        .unwrap();
        let a = p.partition_at(0.5, 1.5).unwrap().id;
        let b = p.partition_at(2.0, 0.4).unwrap().id;
        assert_ne!(a, b);
        let g = TopologicalGraph::build(&p, 0.1);
        let plan = shortest_path(&p, &g, (0.5, 1.8), b).unwrap();
        assert_eq!(plan.partitions, vec![a, b]);
        let seg = plan.crossings[0].boundary;
        assert_eq!(
            (seg.orientation, seg.at, seg.from, seg.to),
            (Orientation::Vertical, 1.0, 0.0, 0.8)
        );
        let wps = waypoints(&p, (0.5, 1.8), &plan, 0.1).unwrap();
        // The obstacle's corner (1, 0.8) blocks the boundary's top 0.05
        // (half the minimum passage) and the wall below y = 0 (the
        // enclosure's occupied margin) its bottom 0.05, so the crossing is
        // the middle of [0.05, 0.75]: down to y = 0.4, across to x = 1.1,
        // on to the target's centre (2, 0.4).
        assert_eq!(wps, vec![(0.5, 0.4), (1.1, 0.4), (2.0, 0.4)]);
        assert!((plan.cost - (0.5 + 1.4 + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn the_approach_steps_off_an_obstacle_the_papers_line_would_graze() {
        // A vertical boundary at x = 1 crossed at (1, 0.5), the robot at
        // (0.2, 0.1), a shelf [0, 0.25] × [0.55, 1] whose corner lies 5 cm
        // from the paper's turn at (0.2, 0.5).
        let seg = AxisSegment {
            orientation: Orientation::Vertical,
            at: 1.0,
            from: 0.0,
            to: 1.0,
        };
        let shelf = Obstacles {
            occupied: vec![Rect::from([0.0, 0.55, 0.25, 1.0])],
            walls: Some(Rect::from([0.0, 0.0, 2.0, 1.0])),
        };
        let u = approach_line(&shelf, (0.2, 0.1), &seg, (1.0, 0.5), 0.1);
        // Lines every 5 cm towards the boundary: 0.25 and 0.30 still pass
        // within 0.1 of the corner; 0.35 is the first that keeps it.
        assert!((u - 0.35).abs() < 1e-12, "{u}");
        assert!(shelf.clearance_of((u, 0.1), (u, 0.5)) >= 0.1 - 1e-12);
        // Nothing near the paper's line: it is kept.
        let clear = Obstacles {
            occupied: vec![Rect::from([0.0, 0.9, 0.25, 1.0])],
            walls: Some(Rect::from([0.0, 0.0, 2.0, 1.0])),
        };
        assert_eq!(
            approach_line(&clear, (0.2, 0.1), &seg, (1.0, 0.5), 0.1),
            0.2
        );
        // Nowhere keeps `want` (a shelf along the whole approach, 5 cm
        // above the crossing): the paper's line, as good as any.
        let tight = Obstacles {
            occupied: vec![Rect::from([0.0, 0.55, 2.0, 1.0])],
            walls: Some(Rect::from([0.0, 0.0, 2.0, 1.0])),
        };
        let u = approach_line(&tight, (0.2, 0.1), &seg, (1.0, 0.5), 0.1);
        assert!(
            (u - 0.2).abs() < 1e-12,
            "every line is 5 cm off the shelf: {u}"
        );
    }

    #[test]
    fn waypoints_keep_off_a_corner_beside_the_turn() {
        // The room [0, 2] × [0, 1], a shelf [0, 0.3] × [0.55, 1] in its
        // top-left corner, a wall [1, 1.2] × [0, 0.6] up from the floor.
        // The robot, 3 cm right of the shelf's side, goes over the wall:
        // the paper's route would run up that side at 3 cm.
        let mut p = Partitioning::new(PartitionParams::default());
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 2.0, 1.0])),
            BoundaryKind::Enclosure,
        )
        .unwrap();
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.55, 0.3, 1.0])),
            BoundaryKind::Obstacle,
        )
        .unwrap();
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([1.0, 0.0, 1.2, 0.6])),
            BoundaryKind::Obstacle,
        )
        .unwrap();
        let g = TopologicalGraph::build(&p, 0.1);
        let start = (0.33, 0.1);
        let target = p.partition_at(1.6, 0.2).unwrap().id;
        let plan = shortest_path(&p, &g, start, target).unwrap();
        let wps = waypoints(&p, start, &plan, 0.1).unwrap();
        let obstacles = Obstacles::of(&p);
        let mut prev = start;
        for &w in &wps {
            assert!(w.0 == prev.0 || w.1 == prev.1, "{prev:?} → {w:?}");
            // Every leg but the crossings' own keeps 0.1 off the map's
            // obstacles (the crossing points here are all that clear).
            assert!(
                obstacles.clearance_of(prev, w) >= 0.1 - 1e-12,
                "{prev:?} → {w:?} passes within 0.1 of an obstacle: {wps:?}"
            );
            prev = w;
        }
    }

    #[test]
    fn unreachable_target_is_an_error() {
        let p = two_rooms();
        let g = TopologicalGraph::build(&p, 5.0);
        let target = p.partition_at(3.5, 0.5).unwrap().id;
        assert_eq!(
            shortest_path(&p, &g, (0.5, 0.5), target),
            Err(MapError::NoPath(target))
        );
        assert!(matches!(
            shortest_path(&p, &g, (2.1, 0.5), target),
            Err(MapError::NotInFreeSpace(..))
        ));
    }
}
