//! Scenario tests of the partitioning: identities and visit counters
//! through splits and merges, D surviving splits and merges and blocking
//! merges and arcs, the universe growing and an enclosure fixing it, and
//! the paper's rule against p_min on the built-in worlds.

use cogmap_actors::map::{
    BoundaryKind, Label, PartitionParams, Partitioning, RectilinearPolygon, TopologicalGraph,
};
use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::Rect;
use cogmap_runtime::evaluation::evaluate;
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;

fn rect(r: [f64; 4]) -> RectilinearPolygon {
    RectilinearPolygon::from_rect(&Rect::from(r))
}

/// A room with no margin of wall beyond its walls: the counts below are
/// the room's own partitions.
fn room(r: [f64; 4]) -> Partitioning {
    let mut p = Partitioning::new(PartitionParams {
        strategy: PartitionStrategy::Paper,
        universe_margin: 0.0,
    });
    p.insert_obstacle(&rect(r), BoundaryKind::Enclosure)
        .unwrap();
    p
}

#[test]
fn counters_and_identity_carried_through_a_split() {
    let mut p = room([0.0, 0.0, 3.0, 4.0]);
    let whole = p.partitions().next().unwrap().id;
    for _ in 0..3 {
        p.record_visit(whole).unwrap();
    }
    let report = p
        .insert_obstacle(&rect([1.0, 1.0, 2.0, 2.0]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(report.splits, 1);
    assert_eq!(p.len(), 5);
    let free: Vec<_> = p.free_partitions().collect();
    assert_eq!(free.len(), 4);
    assert!(free.iter().all(|q| q.visits == 3.0));
    // The largest piece keeps the old identity.
    let largest = free
        .iter()
        .max_by(|a, b| a.rect.area().total_cmp(&b.rect.area()))
        .unwrap();
    assert_eq!(largest.id, whole);
    // D: the obstacle against each of its four free neighbours.
    let obstacle = *p.partition_at(1.5, 1.5).unwrap();
    assert_eq!(obstacle.label, Label::Occupied);
    assert_eq!(p.negative().len(), 4);
    assert!(free
        .iter()
        .all(|q| p.negative().contains(obstacle.id, q.id)));
}

#[test]
fn negative_experiences_survive_splits_and_merges() {
    // Room 4×2 with a block on the floor at x ∈ [1, 2]: pieces
    // A = [0,1]×[0,1], B = [0,2]×[1,2], C = [2,4]×[0,2].
    let mut p = room([0.0, 0.0, 4.0, 2.0]);
    p.insert_obstacle(&rect([1.0, 0.0, 2.0, 1.0]), BoundaryKind::Obstacle)
        .unwrap();
    let b = p.partition_at(0.5, 1.5).unwrap().id;
    let c = p.partition_at(3.0, 0.5).unwrap().id;
    assert_eq!(p.get(b).unwrap().rect, Rect::from([0.0, 1.0, 2.0, 2.0]));
    assert_eq!(p.get(c).unwrap().rect, Rect::from([2.0, 0.0, 4.0, 2.0]));
    p.record_failed_crossing(b, c).unwrap();
    assert!(p
        .record_failed_crossing(b, p.partition_at(0.5, 0.5).unwrap().id)
        .is_ok());

    // A block in C's lower right corner splits C; C2 = [2,4]×[1,2] is what
    // now lies across the failed boundary, and the entry follows it. B and
    // C2 would merge into [0,4]×[1,2], but D forbids it.
    p.insert_obstacle(&rect([3.0, 0.0, 4.0, 1.0]), BoundaryKind::Obstacle)
        .unwrap();
    let c2 = *p.partition_at(3.0, 1.5).unwrap();
    assert_eq!(c2.rect, Rect::from([2.0, 1.0, 4.0, 2.0]));
    assert_eq!(c2.id, c, "the larger piece keeps C's id");
    assert!(p.negative().contains(b, c2.id));
    assert_eq!(p.get(b).unwrap().rect, Rect::from([0.0, 1.0, 2.0, 2.0]));
    let graph = TopologicalGraph::build(&p, 0.1);
    assert!(!graph.has_arc(b, c2.id));

    // Fill the floor between the blocks: the three occupied pieces merge into
    // one [1,4]×[0,1] whose counter is the area-weighted mean (the middle
    // one was visited twice while free), and their entries against B and C2
    // move onto it.
    let c1 = p.partition_at(2.5, 0.5).unwrap().id;
    p.record_visit(c1).unwrap();
    p.record_visit(c1).unwrap();
    let report = p
        .insert_obstacle(&rect([2.0, 0.0, 3.0, 1.0]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(report.merges, 2);
    let wall = *p.partition_at(2.5, 0.5).unwrap();
    assert_eq!(wall.rect, Rect::from([1.0, 0.0, 4.0, 1.0]));
    assert_eq!(wall.label, Label::Occupied);
    assert!((wall.visits - 2.0 / 3.0).abs() < 1e-12);
    assert!(p.negative().contains(wall.id, b));
    assert!(p.negative().contains(wall.id, c2.id));
    assert!(p.negative().contains(b, c2.id));
    for e in p.negative().iter() {
        assert!(
            p.get(e.a).is_some() && p.get(e.b).is_some(),
            "stale entry {e:?}"
        );
    }
}

#[test]
fn universe_grows_for_obstacles_then_an_enclosure_fixes_it() {
    let mut p = Partitioning::new(PartitionParams {
        strategy: PartitionStrategy::Paper,
        universe_margin: 0.5,
    });
    p.insert_obstacle(&rect([1.0, 1.0, 2.0, 2.0]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(p.universe(), Some(Rect::from([0.5, 0.5, 2.5, 2.5])));
    p.insert_obstacle(&rect([4.0, 1.0, 5.0, 1.5]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(p.universe(), Some(Rect::from([0.5, 0.5, 5.5, 2.5])));
    let area: f64 = p.partitions().map(|q| q.rect.area()).sum();
    assert!((area - 10.0).abs() < 1e-12);
    // The room's walls: an L-shaped perimeter inside the universe.
    let walls = RectilinearPolygon::new(vec![
        (0.0, 0.0),
        (6.0, 0.0),
        (6.0, 1.8),
        (3.0, 1.8),
        (3.0, 3.0),
        (0.0, 3.0),
    ])
    .unwrap();
    assert_eq!(
        BoundaryKind::classify(&walls, (0.6, 0.6)),
        BoundaryKind::Enclosure
    );
    p.insert_obstacle(&walls, BoundaryKind::Enclosure).unwrap();
    assert!(p.is_enclosed());
    // The walls' bounding box, and beyond it the margin of wall, occupied.
    assert_eq!(p.walls(), Some(Rect::from([0.0, 0.0, 6.0, 3.0])));
    assert_eq!(p.universe(), Some(Rect::from([-0.5, -0.5, 6.5, 3.5])));
    assert_eq!(p.partition_at(4.5, 2.5).unwrap().label, Label::Occupied);
    assert_eq!(p.partition_at(1.5, 1.5).unwrap().label, Label::Occupied);
    assert_eq!(p.partition_at(0.25, 0.25).unwrap().label, Label::Free);
    for (x, y) in [(-0.25, 1.0), (6.25, 1.0), (3.0, -0.25), (1.0, 3.25)] {
        assert_eq!(p.partition_at(x, y).unwrap().label, Label::Occupied);
    }
    let area: f64 = p.partitions().map(|q| q.rect.area()).sum();
    assert!((area - 28.0).abs() < 1e-12);
    // A later obstacle outside the room does not grow the universe again.
    p.insert_obstacle(&rect([7.0, 0.0, 8.0, 1.0]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(p.universe(), Some(Rect::from([-0.5, -0.5, 6.5, 3.5])));
}

#[test]
fn bad_requests_are_errors() {
    use cogmap_actors::map::{MapError, PartitionId};
    let mut p = room([0.0, 0.0, 4.0, 2.0]);
    assert_eq!(
        p.record_visit(PartitionId(999)),
        Err(MapError::UnknownPartition(PartitionId(999)))
    );
    p.insert_obstacle(&rect([1.0, 0.0, 2.0, 2.0]), BoundaryKind::Obstacle)
        .unwrap();
    let left = p.partition_at(0.5, 1.0).unwrap().id;
    let right = p.partition_at(3.0, 1.0).unwrap().id;
    assert_eq!(
        p.record_failed_crossing(left, right),
        Err(MapError::NotAdjacent(left, right))
    );
    let bent = RectilinearPolygon::new(vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]);
    assert!(matches!(bent, Err(MapError::BadPolygon(_))));
    // A figure of eight whose two lobes cancel out.
    let eight = RectilinearPolygon::new(vec![
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 2.0),
        (2.0, 2.0),
        (2.0, 1.0),
        (0.0, 1.0),
    ])
    .unwrap();
    let before = p.len();
    assert!(matches!(
        p.insert_obstacle(&eight, BoundaryKind::Obstacle),
        Err(MapError::BadPolygon(_))
    ));
    assert_eq!(p.len(), before);
}

#[test]
fn minimal_strategy_carries_identities_counters_and_d() {
    // No margin of wall: the counts are the room's.
    let mut p = Partitioning::new(PartitionParams {
        strategy: PartitionStrategy::Minimal,
        universe_margin: 0.0,
    });
    p.insert_obstacle(&rect([0.0, 0.0, 4.0, 3.0]), BoundaryKind::Enclosure)
        .unwrap();
    let whole = p.partitions().next().unwrap().id;
    p.record_visit(whole).unwrap();
    p.record_visit(whole).unwrap();
    // A block on the floor and one hanging from the ceiling in line with it:
    // the paper's rule may leave extra pieces, the minimal one needs 3 free + 2.
    p.insert_obstacle(&rect([1.0, 0.0, 2.0, 1.0]), BoundaryKind::Obstacle)
        .unwrap();
    p.insert_obstacle(&rect([1.0, 2.0, 2.0, 3.0]), BoundaryKind::Obstacle)
        .unwrap();
    assert_eq!(p.len(), 5);
    assert_eq!(p.free_partitions().count(), 3);
    // The room's id survives on the piece that overlaps it most; every free
    // piece overlapped only the visited room, so it keeps its counter.
    assert!(p.get(whole).is_some());
    assert!(p.free_partitions().all(|q| q.visits == 2.0));
    // D: each block against the free pieces it touches, nothing stale.
    for e in p.negative().iter() {
        let (a, b) = (p.get(e.a).unwrap(), p.get(e.b).unwrap());
        assert_ne!(a.label, b.label, "{e:?}");
        let shared = cogmap_actors::map::geom::shared_boundary(&a.rect, &b.rect).unwrap();
        assert!(shared.overlap(&e.boundary).is_some(), "{e:?}");
    }
    let middle = p.partition_at(1.5, 1.5).unwrap().id;
    let block = p.partition_at(1.5, 0.5).unwrap().id;
    assert!(p.negative().contains(middle, block));
}

/// The goal of issue 4 on the built-in worlds: P ≤ 1.25·p_min with the
/// paper's rule, ≤ 1.1·p_min with `local` (issue 9), P = p_min with
/// `minimal`, error 0 with each.
#[test]
fn builtin_worlds_meet_the_partition_goals() {
    for name in ["lab", "office", "corridor"] {
        let world = World::resolve(name).unwrap();
        for strategy in [
            PartitionStrategy::Paper,
            PartitionStrategy::Local,
            PartitionStrategy::Minimal,
        ] {
            let params = PartitionParams {
                strategy,
                universe_margin: 0.1,
            };
            let (map, outlines) = ideal_map(&world, params, InsertionOrder::Given, 0).unwrap();
            let e = evaluate(&map, &world);
            assert_eq!(outlines.unreachable_free_area, 0.0, "{name}");
            assert_eq!(e.error, 0.0, "{name} {strategy:?}");
            match strategy {
                PartitionStrategy::Paper => {
                    assert!(
                        e.partitions as f64 <= 1.25 * e.p_min as f64,
                        "{name}: P = {} p_min = {}",
                        e.partitions,
                        e.p_min
                    )
                }
                PartitionStrategy::Local => {
                    assert!(
                        e.partitions as f64 <= 1.1 * e.p_min as f64,
                        "{name}: P = {} p_min = {}",
                        e.partitions,
                        e.p_min
                    )
                }
                PartitionStrategy::Minimal => assert_eq!(e.partitions, e.p_min, "{name}"),
            }
        }
    }
}
