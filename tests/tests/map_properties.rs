//! Property tests of the map core over random axis-aligned worlds and
//! insertion orders (fixed proptest seed, modest case counts): tiling,
//! labels against the truth, no redundant pair left, graph connectivity
//! against a brute-force robot search, p_min against a brute-force minimum,
//! and the `minimal` strategy reaching p_min.

use cogmap_actors::map::geom::union_is_rect;
use cogmap_actors::map::{
    BoundaryKind, Label, PartitionParams, Partitioning, RectilinearPolygon, TopologicalGraph,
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
