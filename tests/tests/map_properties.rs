//! Property tests of the map core over random axis-aligned worlds and
//! insertion orders (fixed proptest seed, modest case counts): tiling,
//! labels against the truth, no redundant pair left, graph connectivity
//! against a brute-force robot search, p_min against a brute-force minimum,
//! the `minimal` strategy reaching p_min, and the `local` strategy staying
//! within 1.1·p_min in any insertion order while carrying identities,
//! visit counters and D.

use cogmap_actors::map::geom::{shared_boundary, union_is_rect};
use cogmap_actors::map::{
    BoundaryKind, Label, Orientation, Partition, PartitionId, PartitionParams, Partitioning,
    RectilinearPolygon, TopologicalGraph,
};
use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::{Pose, Rect};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_runtime::evaluation::{evaluate, p_min};
use cogmap_sim::Obstacle;
use cogmap_sim::World;
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};
use rand::{Rng, SeedableRng};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x00c0_ffee),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A world of `w × h` unit cells with integer-cornered obstacles (they may
/// overlap and touch the walls); the start is the first free unit cell at
/// or after `start_cell` in row-major order.
fn make_world(w: u32, h: u32, rects: &[(u32, u32, u32, u32)], start_cell: u32) -> Option<World> {
    let obstacles: Vec<Obstacle> = rects
        .iter()
        .map(|&(x, y, rw, rh)| {
            let (x, y) = (x % w, y % h);
            let x1 = (x + 1 + rw % 3).min(w);
            let y1 = (y + 1 + rh % 3).min(h);
            Obstacle {
                rect: Rect::from([x as f64, y as f64, x1 as f64, y1 as f64]),
            }
        })
        .collect();
    let solid = |cx: f64, cy: f64| obstacles.iter().any(|o| o.rect.contains(cx, cy));
    let n = w * h;
    let start = (0..n).map(|k| (start_cell + k) % n).find(|&k| {
        let (cx, cy) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
        !solid(cx, cy)
    })?;
    Some(World {
        name: "random".into(),
        bounds: Rect::from([0.0, 0.0, w as f64, h as f64]),
        start: Pose::new((start % w) as f64 + 0.5, (start / w) as f64 + 0.5, 0.0),
        obstacles,
    })
}

fn world_strategy(max_w: u32, max_h: u32, max_obstacles: usize) -> impl Strategy<Value = World> {
    (
        3..=max_w,
        2..=max_h,
        prop::collection::vec((0u32..100, 0u32..100, 0u32..3, 0u32..3), 0..=max_obstacles),
        0u32..1000,
    )
        .prop_filter_map("no free cell", |(w, h, rects, s)| {
            make_world(w, h, &rects, s)
        })
}

fn params(strategy: PartitionStrategy) -> PartitionParams {
    PartitionParams {
        strategy,
        universe_margin: 1.0,
    }
}

/// The partitions tile the universe: inside it, no overlap, areas sum up.
fn assert_tiles(map: &Partitioning) {
    let u = map.universe().expect("a universe");
    let parts: Vec<_> = map.partitions().collect();
    let mut area = 0.0;
    for (k, a) in parts.iter().enumerate() {
        assert!(u.contains_rect(&a.rect), "{} outside the universe", a.id);
        for b in &parts[k + 1..] {
            assert!(!a.rect.overlaps(&b.rect), "{} and {} overlap", a.id, b.id);
        }
        area += a.rect.area();
    }
    assert!(
        (area - u.area()).abs() < 1e-9 * u.area().max(1.0),
        "areas {area} vs universe {}",
        u.area()
    );
}

/// No two partitions could still be merged (same label, union a rectangle,
/// for free ones not forbidden in D).
fn assert_no_redundant_pair(map: &Partitioning) {
    let parts: Vec<_> = map.partitions().collect();
    for (k, a) in parts.iter().enumerate() {
        for b in &parts[k + 1..] {
            let forbidden = a.label == Label::Free && map.negative().contains(a.id, b.id);
            let redundant = a.label == b.label && union_is_rect(&a.rect, &b.rect) && !forbidden;
            assert!(!redundant, "{} and {} are redundant", a.id, b.id);
        }
    }
}

/// Brute force: can a square robot of side `side` move with axis-parallel
/// steps of `step` from `a` to `b` without overlapping a solid?
fn robot_path_exists(world: &World, side: f64, step: f64, a: (f64, f64), b: (f64, f64)) -> bool {
    let bw = world.bounds;
    let nx = (bw.width() / step).round() as i64;
    let ny = (bw.height() / step).round() as i64;
    let half = 0.5 * side;
    let fits = |i: i64, j: i64| {
        let (cx, cy) = (bw.x0 + i as f64 * step, bw.y0 + j as f64 * step);
        cx - half >= bw.x0
            && cx + half <= bw.x1
            && cy - half >= bw.y0
            && cy + half <= bw.y1
            && !world.obstacle_rects().any(|r| {
                cx - half < r.x1 && cx + half > r.x0 && cy - half < r.y1 && cy + half > r.y0
            })
    };
    let idx = |p: (f64, f64)| {
        (
            ((p.0 - bw.x0) / step).round() as i64,
            ((p.1 - bw.y0) / step).round() as i64,
        )
    };
    let (s, t) = (idx(a), idx(b));
    if !fits(s.0, s.1) || !fits(t.0, t.1) {
        return false;
    }
    let mut seen = vec![false; ((nx + 1) * (ny + 1)) as usize];
    let mut stack = vec![s];
    seen[(s.1 * (nx + 1) + s.0) as usize] = true;
    while let Some((i, j)) = stack.pop() {
        if (i, j) == t {
            return true;
        }
        for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (ni, nj) = (i + di, j + dj);
            if ni < 0 || nj < 0 || ni > nx || nj > ny {
                continue;
            }
            let k = (nj * (nx + 1) + ni) as usize;
            if !seen[k] && fits(ni, nj) {
                seen[k] = true;
                stack.push((ni, nj));
            }
        }
    }
    false
}

/// Brute force: centres of the free unit cells not 4-connected to the start's.
fn unreachable_unit_cells(world: &World) -> Vec<(f64, f64)> {
    let (w, h) = (world.bounds.x1 as usize, world.bounds.y1 as usize);
    let free = |i: usize, j: usize| {
        !world
            .obstacle_rects()
            .any(|r| r.contains(i as f64 + 0.5, j as f64 + 0.5))
    };
    let mut seen = vec![false; w * h];
    let s = (world.start.x as usize, world.start.y as usize);
    let mut stack = vec![s];
    seen[s.1 * w + s.0] = true;
    while let Some((i, j)) = stack.pop() {
        let mut next = vec![];
        if i > 0 {
            next.push((i - 1, j));
        }
        if j > 0 {
            next.push((i, j - 1));
        }
        if i + 1 < w {
            next.push((i + 1, j));
        }
        if j + 1 < h {
            next.push((i, j + 1));
        }
        for (a, b) in next {
            if !seen[b * w + a] && free(a, b) {
                seen[b * w + a] = true;
                stack.push((a, b));
            }
        }
    }
    (0..w * h)
        .filter(|&k| free(k % w, k / w) && !seen[k])
        .map(|k| ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5))
        .collect()
}

/// Brute force: the fewest rectangles partitioning every label region of
/// a unit-cell grid (exhaustive search with pruning).
fn brute_min_rectangles(w: usize, h: usize, solid: &[bool]) -> usize {
    fn search(
        w: usize,
        h: usize,
        solid: &[bool],
        covered: &mut Vec<bool>,
        used: usize,
        best: &mut usize,
    ) {
        if used >= *best {
            return;
        }
        let Some(first) = covered.iter().position(|c| !c) else {
            *best = used;
            return;
        };
        let (i0, j0) = (first % w, first / w);
        let label = solid[first];
        let mut max_i = w;
        for j in j0..h {
            let mut i = i0;
            while i < max_i && !covered[j * w + i] && solid[j * w + i] == label {
                i += 1;
            }
            max_i = i;
            if max_i == i0 {
                break;
            }
            for i1 in (i0 + 1..=max_i).rev() {
                for jj in j0..=j {
                    for ii in i0..i1 {
                        covered[jj * w + ii] = true;
                    }
                }
                search(w, h, solid, covered, used + 1, best);
                for jj in j0..=j {
                    for ii in i0..i1 {
                        covered[jj * w + ii] = false;
                    }
                }
            }
        }
    }
    let mut best = w * h;
    search(w, h, solid, &mut vec![false; w * h], 0, &mut best);
    best
}

proptest! {
    #![proptest_config(config(200))]

    /// The ideal map (traced outlines, random order) tiles its universe,
    /// calls nothing free that is solid, calls occupied exactly what the
    /// robot cannot reach, leaves no redundant pair and, for a robot that
    /// fits every passage, has one connected graph like the true free space.
    #[test]
    fn ideal_map_is_exact(world in world_strategy(9, 7, 9), seed in 0u64..1000) {
        let (map, outlines) = ideal_map(&world, params(PartitionStrategy::Paper), InsertionOrder::Random, seed).unwrap();
        assert_tiles(&map);
        assert_no_redundant_pair(&map);
        let e = evaluate(&map, &world);
        prop_assert_eq!(e.false_free_area, 0.0);
        let bbox = outlines.enclosure.bounds();
        prop_assert!((e.uncovered_area - (world.bounds.area() - bbox.area())).abs() < 1e-9);
        let unreachable = unreachable_unit_cells(&world);
        prop_assert!((outlines.unreachable_free_area - unreachable.len() as f64).abs() < 1e-9);
        let inside_bbox = unreachable.iter().filter(|c| bbox.contains(c.0, c.1)).count();
        prop_assert!((e.false_occupied_area - inside_bbox as f64).abs() < 1e-9);
        if outlines.unreachable_free_area == 0.0 && bbox == world.bounds {
            prop_assert_eq!(e.error, 0.0);
            prop_assert!(e.partitions >= e.p_min);
        }
        let graph = TopologicalGraph::build(&map, 0.6);
        let comps = graph.components();
        prop_assert!(comps.iter().all(|&c| c == 0), "ideal graph split in {:?}", comps);
        let start = (world.start.x, world.start.y);
        for (k, &id) in graph.nodes().iter().enumerate().take(6) {
            let c = map.get(id).unwrap().rect.center();
            prop_assert!(robot_path_exists(&world, 0.5, 0.25, start, c), "node {} ({:?}) not reachable", k, c);
        }
    }

    /// Every obstacle rectangle inserted on its own inside the room walls,
    /// in a random order: the map equals the truth (error exactly 0), and
    /// two free partitions are connected in the graph iff a robot-sized
    /// axis-parallel path joins their centres.
    #[test]
    fn graph_connectivity_matches_brute_force(world in world_strategy(7, 5, 6), seed in 0u64..1000) {
        let mut map = Partitioning::new(params(PartitionStrategy::Paper));
        map.insert_obstacle(&RectilinearPolygon::from_rect(&world.bounds), BoundaryKind::Enclosure).unwrap();
        let mut rects: Vec<Rect> = world.obstacle_rects().collect();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        for k in (1..rects.len()).rev() {
            rects.swap(k, rng.random_range(0..=k));
        }
        for r in &rects {
            map.insert_obstacle(&RectilinearPolygon::from_rect(r), BoundaryKind::Obstacle).unwrap();
        }
        assert_tiles(&map);
        assert_no_redundant_pair(&map);
        prop_assert_eq!(evaluate(&map, &world).error, 0.0);
        let graph = TopologicalGraph::build(&map, 0.6);
        let comps = graph.components();
        let centres: Vec<(f64, f64)> = graph.nodes().iter().map(|&id| map.get(id).unwrap().rect.center()).collect();
        for a in 0..centres.len().min(8) {
            for b in a + 1..centres.len().min(8) {
                let brute = robot_path_exists(&world, 0.5, 0.25, centres[a], centres[b]);
                prop_assert_eq!(comps[a] == comps[b], brute, "nodes {} and {}", a, b);
            }
        }
    }

    /// p_min equals an exhaustive minimum on small grids, and the minimal
    /// strategy reaches it whenever the ideal regions equal the world's.
    #[test]
    fn p_min_is_the_true_minimum(world in world_strategy(5, 4, 6)) {
        let (w, h) = (world.bounds.x1 as usize, world.bounds.y1 as usize);
        let solid: Vec<bool> = (0..w * h)
            .map(|k| world.obstacle_rects().any(|r| r.contains((k % w) as f64 + 0.5, (k / w) as f64 + 0.5)))
            .collect();
        let pm = p_min(&world);
        prop_assert_eq!(pm, brute_min_rectangles(w, h, &solid));
        let (map, outlines) = ideal_map(&world, params(PartitionStrategy::Minimal), InsertionOrder::Given, 0).unwrap();
        assert_tiles(&map);
        if outlines.unreachable_free_area == 0.0 && outlines.enclosure.bounds() == world.bounds {
            prop_assert_eq!(map.len(), pm);
            prop_assert_eq!(evaluate(&map, &world).error, 0.0);
        }
    }
}

/// A point on the recorded boundary of a failed crossing and the two
/// points just off it on either side.
#[derive(Debug, Clone, Copy)]
struct Spot {
    sides: [(f64, f64); 2],
}

impl Spot {
    fn on(seg: &cogmap_actors::map::AxisSegment) -> Spot {
        // Off the middle, so that on integer worlds it never falls on a corner.
        let along = seg.from + 0.37 * seg.length();
        let d = 1e-3;
        let sides = match seg.orientation {
            Orientation::Vertical => [(seg.at - d, along), (seg.at + d, along)],
            Orientation::Horizontal => [(along, seg.at - d), (along, seg.at + d)],
        };
        Spot { sides }
    }
}

/// The `local` strategy's rule for one insertion, checked against the
/// partitions before it (`old`, with the universe they tiled): fresh ids
/// only from `old_next`; a surviving id stays where it was (its new
/// rectangle overlaps its old one); a partition left exactly as it was
/// keeps its id and counter; a piece inside one old partition keeps that
/// partition's counter, one over several lies between their counters;
/// and while the universe stays put, Σ c·A is conserved (splits copy,
/// merges and re-partitions take area-weighted means).
fn check_carried(
    old: &[Partition],
    old_universe: Option<Rect>,
    old_next: u64,
    map: &Partitioning,
) -> Result<(), TestCaseError> {
    for p in map.partitions() {
        let before = old.iter().find(|o| o.id == p.id);
        match before {
            None => prop_assert!(p.id.0 >= old_next, "{} reused", p.id),
            Some(o) => prop_assert!(o.rect.overlaps(&p.rect), "{} moved away", p.id),
        }
        let over: Vec<&Partition> = old.iter().filter(|o| o.rect.overlaps(&p.rect)).collect();
        if let [o] = over.as_slice() {
            if o.rect.contains_rect(&p.rect) {
                prop_assert_eq!(p.visits, o.visits, "{} inside {}", p.id, o.id);
            }
        }
        if !over.is_empty() {
            let lo = over.iter().map(|o| o.visits).fold(f64::INFINITY, f64::min);
            let hi = over
                .iter()
                .map(|o| o.visits)
                .fold(f64::NEG_INFINITY, f64::max);
            // Area outside the old universe is new and unvisited.
            let lo = if old_universe.is_some_and(|u| u.contains_rect(&p.rect)) {
                lo
            } else {
                0.0
            };
            prop_assert!(
                p.visits >= lo - 1e-9 && p.visits <= hi + 1e-9,
                "{} counter {} outside [{}, {}]",
                p.id,
                p.visits,
                lo,
                hi
            );
        }
    }
    for o in old {
        if let Some(p) = map
            .partitions()
            .find(|p| p.rect == o.rect && p.label == o.label)
        {
            prop_assert_eq!(p.id, o.id, "unchanged {:?} renamed", o.rect);
            prop_assert_eq!(p.visits, o.visits);
        }
    }
    if old_universe.is_some() && old_universe == map.universe() {
        let mass = |it: &mut dyn Iterator<Item = &Partition>| {
            it.map(|p| p.visits * p.rect.area()).sum::<f64>()
        };
        let (a, b) = (mass(&mut old.iter()), mass(&mut map.partitions()));
        prop_assert!(
            (a - b).abs() <= 1e-9 * a.max(1.0),
            "Σ c·A {} became {}",
            a,
            b
        );
    }
    Ok(())
}

/// D stays meaningful: every entry lies on its pair's shared boundary, and
/// every recorded failed crossing still forbids crossing there while both
/// sides are free (a boundary with a failed crossing is never erased).
fn check_negative(map: &Partitioning, spots: &[Spot]) -> Result<(), TestCaseError> {
    for e in map.negative().iter() {
        let (a, b) = (map.get(e.a), map.get(e.b));
        prop_assert!(a.is_some() && b.is_some(), "stale entry {:?}", e);
        let (a, b) = (a.unwrap(), b.unwrap());
        let on = shared_boundary(&a.rect, &b.rect).and_then(|s| s.overlap(&e.boundary));
        prop_assert!(
            on.is_some(),
            "entry {:?} off the boundary of {:?} and {:?}",
            e,
            a.rect,
            b.rect
        );
    }
    for spot in spots {
        let [pa, pb] = spot.sides.map(|(x, y)| map.partition_at(x, y).copied());
        let (Some(pa), Some(pb)) = (pa, pb) else {
            continue;
        };
        if pa.label == Label::Free && pb.label == Label::Free {
            prop_assert_ne!(pa.id, pb.id, "the failed crossing at {:?} was erased", spot);
            prop_assert!(
                map.negative().contains(pa.id, pb.id),
                "the failed crossing at {:?} between {} and {} was lost",
                spot,
                pa.id,
                pb.id
            );
        }
    }
    Ok(())
}

/// One case of `local_carries_identities_counters_and_d` (failed
/// crossings recorded only if `crossings`).
fn carry_case(world: &World, seed: u64, crossings: bool) -> Result<(), TestCaseError> {
    let mut items: Vec<(RectilinearPolygon, BoundaryKind)> = std::iter::once((
        RectilinearPolygon::from_rect(&world.bounds),
        BoundaryKind::Enclosure,
    ))
    .chain(
        world
            .obstacle_rects()
            .map(|r| (RectilinearPolygon::from_rect(&r), BoundaryKind::Obstacle)),
    )
    .collect();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    for k in (1..items.len()).rev() {
        items.swap(k, rng.random_range(0..=k));
    }
    let mut map = Partitioning::new(params(PartitionStrategy::Local));
    let mut spots = Vec::new();
    for (poly, kind) in &items {
        // The robot's history since the last insertion: visits to a few
        // free partitions, a decay, perhaps a failed crossing.
        let free: Vec<PartitionId> = map.free_partitions().map(|p| p.id).collect();
        for _ in 0..free.len().min(4) {
            let id = free[rng.random_range(0..free.len())];
            for _ in 0..rng.random_range(1..4) {
                map.record_visit(id).unwrap();
            }
        }
        map.decay_visits(0.9);
        if crossings && !free.is_empty() && rng.random_bool(0.5) {
            let a = free[rng.random_range(0..free.len())];
            let pairs: Vec<_> = map
                .neighbours(a)
                .into_iter()
                .filter(|(b, _)| map.get(*b).is_some_and(|p| p.label == Label::Free))
                .collect();
            if !pairs.is_empty() {
                let (b, seg) = pairs[rng.random_range(0..pairs.len())];
                map.record_failed_crossing(a, b).unwrap();
                spots.push(Spot::on(&seg));
            }
        }
        let old: Vec<Partition> = map.partitions().copied().collect();
        let (old_universe, old_next) = (map.universe(), map.next_id());
        map.insert_obstacle(poly, *kind).unwrap();
        assert_tiles(&map);
        check_carried(&old, old_universe, old_next, &map)?;
        check_negative(&map, &spots)?;
    }
    let e = evaluate(&map, world);
    prop_assert_eq!(e.error, 0.0);
    if spots.is_empty() {
        // Failed crossings are walls the minimum does not know about.
        // Counted inside the world's bounds, as p_min is: the margin of
        // wall around the enclosure lies beyond them.
        prop_assert!(
            e.partitions_in_bounds as f64 <= 1.1 * e.p_min as f64,
            "P = {} inside the bounds for p_min {}",
            e.partitions_in_bounds,
            e.p_min
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(200))]

    /// The ideal map with `local` in a random order: exact labels, tiling,
    /// no redundant pair, and P ≤ 1.1·p_min — against the reports' p_min
    /// when the ideal regions are the world's, else against the minimum
    /// for the ideal labels (`minimal`, which reaches p_min in that case).
    #[test]
    fn local_ideal_map_is_near_minimal_in_any_order(world in world_strategy(9, 7, 9), seed in 0u64..1000) {
        let (map, outlines) = ideal_map(&world, params(PartitionStrategy::Local), InsertionOrder::Random, seed).unwrap();
        assert_tiles(&map);
        assert_no_redundant_pair(&map);
        let e = evaluate(&map, &world);
        prop_assert_eq!(e.false_free_area, 0.0);
        let bbox = outlines.enclosure.bounds();
        let unreachable = unreachable_unit_cells(&world);
        let inside_bbox = unreachable.iter().filter(|c| bbox.contains(c.0, c.1)).count();
        prop_assert!((e.false_occupied_area - inside_bbox as f64).abs() < 1e-9);
        let bound = if outlines.unreachable_free_area == 0.0 && bbox == world.bounds {
            prop_assert_eq!(e.error, 0.0);
            e.p_min
        } else {
            ideal_map(&world, params(PartitionStrategy::Minimal), InsertionOrder::Given, 0).unwrap().0.len()
        };
        prop_assert!(e.partitions as f64 <= 1.1 * bound as f64, "P = {} for a minimum of {}", e.partitions, bound);
    }

    /// The room and each obstacle rectangle inserted on its own, all in a
    /// random order, with visits and failed crossings recorded between
    /// insertions (or none): after every insertion P tiles the universe and the
    /// identity, counter and D rules hold; at the end the map is the truth
    /// (error 0) and, without failed crossings, P ≤ 1.1·p_min.
    #[test]
    fn local_carries_identities_counters_and_d(world in world_strategy(9, 7, 8), seed in 0u64..1000, crossings in any::<bool>()) {
        carry_case(&world, seed, crossings)?;
    }
}

/// Not random, but the same checks on grids with pinch points (obstacles
/// touching at a corner only), the hard case of the hole count.
#[test]
fn p_min_with_diagonal_contacts() {
    for layout in [
        vec![[1.0, 1.0, 2.0, 2.0], [2.0, 2.0, 3.0, 3.0]],
        vec![
            [0.0, 0.0, 1.0, 1.0],
            [1.0, 1.0, 2.0, 2.0],
            [2.0, 0.0, 3.0, 1.0],
        ],
        vec![
            [1.0, 0.0, 2.0, 1.0],
            [0.0, 1.0, 1.0, 2.0],
            [2.0, 1.0, 3.0, 2.0],
            [1.0, 2.0, 2.0, 3.0],
        ],
    ] {
        let world = World {
            name: "pinch".into(),
            bounds: Rect::from([0.0, 0.0, 4.0, 4.0]),
            start: Pose::new(3.5, 3.5, 0.0),
            obstacles: layout
                .iter()
                .map(|&r| Obstacle {
                    rect: Rect::from(r),
                })
                .collect(),
        };
        let solid: Vec<bool> = (0..16)
            .map(|k| {
                world
                    .obstacle_rects()
                    .any(|r| r.contains((k % 4) as f64 + 0.5, (k / 4) as f64 + 0.5))
            })
            .collect();
        assert_eq!(
            p_min(&world),
            brute_min_rectangles(4, 4, &solid),
            "{layout:?}"
        );
    }
}
