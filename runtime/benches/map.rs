//! Benchmarks of the map core (issue 4 goals), one `cargo bench -p
//! cogmap-runtime --bench map` run:
//! - `ideal/<world>/<strategy>`: building the ideal map of a built-in world
//!   (P and p_min are printed once per world);
//! - `insert/one_into_1000_obstacles/<strategy>`: inserting one obstacle
//!   into a map of 1,000 obstacles (goal ≤ 1 ms), with the default `local`
//!   strategy (the paper's rule plus re-partitioning of the touched region)
//!   and the paper's rule alone; `insert/repartition_in_1000_obstacles`: an
//!   insertion there that the local re-partitioning improves (a block
//!   covering several lattice boxes, whose cuts it no longer needs);
//! - `path/partition_graph` vs `path/grid_astar_5cm`: shortest-path queries
//!   from the start to every reachable partition of the office, on the
//!   partition graph against A* on a 5 cm uniform grid of the same world
//!   (goal: the graph ≥ 100× faster). The grid A* lives only here.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::hint::black_box;

use cogmap_actors::map::planner::shortest_path;
use cogmap_actors::map::{
    BoundaryKind, PartitionParams, Partitioning, RectilinearPolygon, TopologicalGraph,
};
use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::{Rect, RobotModel};
use cogmap_runtime::evaluation::evaluate;
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::{Rng, SeedableRng};

fn params(strategy: PartitionStrategy) -> PartitionParams {
    PartitionParams {
        strategy,
        universe_margin: 0.1,
    }
}

fn bench_ideal(c: &mut Criterion) {
    for name in ["lab", "office", "corridor"] {
        let world = World::resolve(name).expect("built-in world");
        for (label, strategy) in [
            ("paper", PartitionStrategy::Paper),
            ("local", PartitionStrategy::Local),
            ("minimal", PartitionStrategy::Minimal),
        ] {
            let (map, _) =
                ideal_map(&world, params(strategy), InsertionOrder::Given, 0).expect("ideal map");
            let e = evaluate(&map, &world);
            println!(
                "ideal {name} {label}: P = {}, p_min = {}, P/p_min = {:.3}, error = {}",
                e.partitions, e.p_min, e.p_over_p_min, e.error
            );
            c.bench_function(&format!("ideal/{name}/{label}"), |b| {
                b.iter(|| {
                    ideal_map(
                        black_box(&world),
                        params(strategy),
                        InsertionOrder::Given,
                        0,
                    )
                    .map(|(m, _)| m.len())
                })
            });
        }
    }
}

/// A 50 × 20 m hall with 1,000 boxes (0.2–0.4 m) jittered on a
/// 1.25 × 0.8 m lattice (seeded), so that few edges line up.
fn thousand_obstacle_map(strategy: PartitionStrategy) -> Partitioning {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let mut map = Partitioning::new(params(strategy));
    let hall = Rect::from([0.0, 0.0, 50.0, 20.0]);
    map.insert_obstacle(
        &RectilinearPolygon::from_rect(&hall),
        BoundaryKind::Enclosure,
    )
    .expect("hall");
    for k in 0..1000 {
        let (i, j) = ((k % 40) as f64, (k / 40) as f64);
        let (w, h) = (rng.random_range(0.2..0.4), rng.random_range(0.2..0.4));
        let x = 0.3 + 1.25 * i + rng.random_range(0.0..(0.8 - w));
        let y = 0.2 + 0.8 * j + rng.random_range(0.0..(0.6 - h));
        let r = Rect::from([x, y, x + w, y + h]);
        map.insert_obstacle(&RectilinearPolygon::from_rect(&r), BoundaryKind::Obstacle)
            .expect("box");
    }
    map
}

fn bench_insert(c: &mut Criterion) {
    // A new box in the free band between lattice rows 12 and 13
    // (row j's boxes lie within y ∈ [0.2 + 0.8·j, 0.8 + 0.8·j]).
    let new_box = RectilinearPolygon::from_rect(&Rect::from([25.13, 10.43, 25.31, 10.57]));
    for (label, strategy) in [
        ("local", PartitionStrategy::Local),
        ("paper", PartitionStrategy::Paper),
    ] {
        let map = thousand_obstacle_map(strategy);
        println!(
            "insert ({label}): base map of 1000 obstacles has P = {}",
            map.len()
        );
        let report = map
            .clone()
            .insert_obstacle(&new_box, BoundaryKind::Obstacle)
            .expect("insert");
        println!("insert ({label}): {report:?}");
        c.bench_function(&format!("insert/one_into_1000_obstacles/{label}"), |b| {
            b.iter_batched(
                || map.clone(),
                |mut m| {
                    m.insert_obstacle(black_box(&new_box), BoundaryKind::Obstacle)
                        .expect("insert");
                    m
                },
                BatchSize::LargeInput,
            )
        });
    }
    let map = thousand_obstacle_map(PartitionStrategy::Local);
    let joining = repartitioning_box(&map);
    let report = map
        .clone()
        .insert_obstacle(&joining, BoundaryKind::Obstacle)
        .expect("insert");
    println!(
        "insert (local, re-partitioning): {:?} {report:?}",
        joining.bounds()
    );
    c.bench_function("insert/repartition_in_1000_obstacles", |b| {
        b.iter_batched(
            || map.clone(),
            |mut m| {
                m.insert_obstacle(black_box(&joining), BoundaryKind::Obstacle)
                    .expect("insert");
                m
            },
            BatchSize::LargeInput,
        )
    });
}

/// The first of a few blocks over the middle of the hall, each covering
/// several lattice boxes, whose insertion the local re-partitioning
/// improves (`saved > 0`: the cuts the covered boxes left around them are
/// no longer needed); the last candidate if none does.
fn repartitioning_box(map: &Partitioning) -> RectilinearPolygon {
    let mut last = RectilinearPolygon::from_rect(&Rect::from([25.13, 10.43, 25.31, 10.57]));
    for k in 0..24 {
        let (cx, cy) = (22.0 + 0.37 * k as f64, 9.7 + 0.11 * k as f64);
        let half = 0.9 + 0.07 * k as f64;
        let block = RectilinearPolygon::from_rect(&Rect::from([
            cx - half,
            cy - 0.6 * half,
            cx + half,
            cy + 0.6 * half,
        ]));
        let saved = map
            .clone()
            .insert_obstacle(&block, BoundaryKind::Obstacle)
            .map_or(0, |r| r.saved);
        last = block;
        if saved > 0 {
            break;
        }
    }
    last
}

/// A* on a uniform grid: 4-connected, Manhattan heuristic (the robot moves
/// parallel to the axes), cells free when their centre is free.
struct UniformGrid {
    nx: usize,
    ny: usize,
    cell: f64,
    x0: f64,
    y0: f64,
    free: Vec<bool>,
}

impl UniformGrid {
    fn new(world: &World, cell: f64) -> Self {
        let b = world.bounds;
        let nx = (b.width() / cell).round() as usize;
        let ny = (b.height() / cell).round() as usize;
        let mut free = vec![true; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (
                    b.x0 + (i as f64 + 0.5) * cell,
                    b.y0 + (j as f64 + 0.5) * cell,
                );
                free[j * nx + i] = !world.is_solid(x, y);
            }
        }
        UniformGrid {
            nx,
            ny,
            cell,
            x0: b.x0,
            y0: b.y0,
            free,
        }
    }

    fn index(&self, p: (f64, f64)) -> usize {
        let i = (((p.0 - self.x0) / self.cell) as usize).min(self.nx - 1);
        let j = (((p.1 - self.y0) / self.cell) as usize).min(self.ny - 1);
        j * self.nx + i
    }

    /// Path length in cells, or None.
    fn astar(&self, start: usize, goal: usize) -> Option<u32> {
        let (gx, gy) = ((goal % self.nx) as i64, (goal / self.nx) as i64);
        let h = |k: usize| {
            ((k % self.nx) as i64 - gx).unsigned_abs() as u32
                + ((k / self.nx) as i64 - gy).unsigned_abs() as u32
        };
        let mut g = vec![u32::MAX; self.free.len()];
        let mut heap = BinaryHeap::new();
        g[start] = 0;
        heap.push(Reverse((h(start), start)));
        while let Some(Reverse((f, k))) = heap.pop() {
            if k == goal {
                return Some(g[k]);
            }
            if f > g[k] + h(k) {
                continue;
            }
            let (i, j) = (k % self.nx, k / self.nx);
            let mut next = [usize::MAX; 4];
            if i > 0 {
                next[0] = k - 1;
            }
            if i + 1 < self.nx {
                next[1] = k + 1;
            }
            if j > 0 {
                next[2] = k - self.nx;
            }
            if j + 1 < self.ny {
                next[3] = k + self.nx;
            }
            for n in next {
                if n == usize::MAX || !self.free[n] {
                    continue;
                }
                let cost = g[k] + 1;
                if cost < g[n] {
                    g[n] = cost;
                    heap.push(Reverse((cost + h(n), n)));
                }
            }
        }
        None
    }
}

fn bench_path(c: &mut Criterion) {
    let world = World::resolve("office").expect("office");
    let robot = RobotModel::resolve("nomad200").expect("nomad200");
    let (map, _) = ideal_map(
        &world,
        params(PartitionStrategy::Paper),
        InsertionOrder::Given,
        0,
    )
    .expect("ideal");
    let graph = TopologicalGraph::build(&map, 2.0 * robot.body_radius + 0.05);
    let start = (world.start.x, world.start.y);
    // Queries: from the start to the centre of every partition reachable from it.
    let comps = graph.components();
    let start_node = graph
        .index_of(
            map.partition_at(start.0, start.1)
                .expect("start partition")
                .id,
        )
        .expect("start node");
    let targets: Vec<_> = graph
        .nodes()
        .iter()
        .enumerate()
        .filter(|(k, _)| comps[*k] == comps[start_node] && *k != start_node)
        .map(|(_, &id)| id)
        .collect();
    let grid = UniformGrid::new(&world, 0.05);
    let s = grid.index(start);
    let goals: Vec<usize> = targets
        .iter()
        .map(|&id| grid.index(map.get(id).expect("target").rect.center()))
        .collect();
    let graph_total: f64 = targets
        .iter()
        .map(|&t| {
            shortest_path(&map, &graph, start, t)
                .expect("graph path")
                .cost
        })
        .sum();
    let grid_total: f64 = goals
        .iter()
        .map(|&t| grid.astar(s, t).expect("grid path") as f64 * grid.cell)
        .sum();
    println!(
        "path: office graph {} nodes / {} arcs, {} queries (start to every reachable partition), \
         total length {:.2} m on the graph, {:.2} m on the {}×{} grid",
        graph.nodes().len(),
        graph.arcs().len(),
        targets.len(),
        graph_total,
        grid_total,
        grid.nx,
        grid.ny
    );
    c.bench_function("path/partition_graph", |b| {
        b.iter(|| {
            targets
                .iter()
                .map(|&t| {
                    shortest_path(black_box(&map), black_box(&graph), start, t)
                        .map_or(0.0, |p| p.cost)
                })
                .sum::<f64>()
        })
    });
    c.bench_function("path/grid_astar_5cm", |b| {
        b.iter(|| {
            goals
                .iter()
                .map(|&t| grid.astar(black_box(s), t).unwrap_or(0))
                .sum::<u32>()
        })
    });
}

criterion_group!(benches, bench_ideal, bench_insert, bench_path);
criterion_main!(benches);
