//! Evaluation of a map against the true world (ground truth: only the
//! simulator and evaluation see it): the paper's error e = A_e / A_tot over
//! the world's bounds (area covered by no partition counts as
//! misclassified), false-free and false-occupied areas, coverage, P, free
//! partitions and the lower bound p_min — all exact from rectangles.

use cogmap_actors::map::{Label, Partitioning, SolidGrid};
use cogmap_sim::World;
use serde::{Deserialize, Serialize};

/// The world's bounds on a compressed grid, each cell solid or free.
pub(crate) fn world_grid(world: &World) -> SolidGrid {
    let solids: Vec<_> = world.obstacle_rects().collect();
    SolidGrid::new(world.bounds, &solids)
}

/// A map's figures against a world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// e = A_e / A_tot over the world's bounds.
    pub error: f64,
    /// Area the map calls free that is solid, m².
    pub false_free_area: f64,
    /// Area the map calls occupied that is free, m².
    pub false_occupied_area: f64,
    /// Area of the bounds covered by no partition, m² (counted in `error`).
    pub uncovered_area: f64,
    /// Fraction of the bounds covered by partitions.
    pub coverage: f64,
    /// P.
    pub partitions: usize,
    /// Free partitions (graph nodes).
    pub free_partitions: usize,
    /// The world's lower bound on P.
    pub p_min: usize,
    /// Partitions whose centre lies within the world's bounds: the P that
    /// P_min (counted inside the bounds) is compared with. The margin of
    /// wall the map keeps beyond the walls it modelled lies outside the
    /// bounds of a world whose bounds are its walls' faces.
    pub partitions_in_bounds: usize,
    /// `partitions_in_bounds` / p_min.
    pub p_over_p_min: f64,
}

/// Evaluates `map` against `world`.
pub fn evaluate(map: &Partitioning, world: &World) -> Evaluation {
    let wg = world_grid(world);
    let b = world.bounds;
    let total = b.area();
    let (mut covered, mut false_free, mut false_occ) = (0.0, 0.0, 0.0);
    for p in map.partitions() {
        let Some(r) = p.rect.intersection(&b) else {
            continue;
        };
        covered += r.area();
        let (solid, free) = wg.areas_in(&r);
        match p.label {
            Label::Free => false_free += solid,
            Label::Occupied => false_occ += free,
        }
    }
    // Partitions do not overlap, so covered ≤ total up to the round-off of
    // summing areas (~1e-15 relative); a shortfall below 1e-12 of the total
    // is that round-off, not a gap (a real gap is at least a sliver between
    // two distinct coordinates, many orders of magnitude larger).
    let covered = covered.min(total);
    let uncovered = if total - covered <= 1e-12 * total {
        0.0
    } else {
        total - covered
    };
    let covered = total - uncovered;
    let pm = wg.min_rectangles();
    let in_bounds = map
        .partitions()
        .filter(|p| {
            let (x, y) = p.rect.center();
            (b.x0..=b.x1).contains(&x) && (b.y0..=b.y1).contains(&y)
        })
        .count();
    Evaluation {
        error: if total > 0.0 {
            (false_free + false_occ + uncovered) / total
        } else {
            0.0
        },
        false_free_area: false_free,
        false_occupied_area: false_occ,
        uncovered_area: uncovered,
        coverage: if total > 0.0 { covered / total } else { 0.0 },
        partitions: map.len(),
        free_partitions: map.free_partitions().count(),
        p_min: pm,
        partitions_in_bounds: in_bounds,
        p_over_p_min: if pm > 0 {
            in_bounds as f64 / pm as f64
        } else {
            0.0
        },
    }
}

/// The exact lower bound on P for a world: the fewest rectangles that
/// partition its free space plus its occupied space inside the bounds.
pub fn p_min(world: &World) -> usize {
    world_grid(world).min_rectangles()
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_actors::map::{BoundaryKind, PartitionParams, RectilinearPolygon};
    use cogmap_config::{Pose, Rect};
    use cogmap_sim::Obstacle;

    fn world(obstacles: &[[f64; 4]]) -> World {
        World {
            name: "t".into(),
            bounds: Rect::from([0.0, 0.0, 4.0, 2.0]),
            start: Pose::new(0.1, 0.1, 0.0),
            obstacles: obstacles
                .iter()
                .map(|&r| Obstacle {
                    rect: Rect::from(r),
                })
                .collect(),
        }
    }

    #[test]
    fn error_counts_misclassified_and_uncovered_area() {
        let w = world(&[[1.0, 0.0, 2.0, 1.0], [1.5, 0.5, 2.5, 1.5]]);
        // Only the room, no obstacle modelled: the free map misses the
        // obstacles' union (1 + 1 − 0.25 = 1.75 m²).
        let bare = PartitionParams {
            universe_margin: 0.0,
            ..PartitionParams::default()
        };
        let room = RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 3.0, 2.0]));
        let mut p = Partitioning::new(bare);
        p.insert_obstacle(&room, BoundaryKind::Enclosure).unwrap();
        let e = evaluate(&p, &w);
        assert!((e.false_free_area - 1.75).abs() < 1e-12);
        assert_eq!(e.false_occupied_area, 0.0);
        assert!((e.uncovered_area - 2.0).abs() < 1e-12);
        assert!((e.coverage - 0.75).abs() < 1e-12);
        assert!((e.error - 3.75 / 8.0).abs() < 1e-12);
        assert_eq!(e.partitions, 1);

        // With the walls' 0.25 m margin (occupied): the margin inside the
        // world, x 3–3.25, is free there (0.5 m² false occupied) and no
        // longer uncovered; what lies beyond the world's bounds counts for
        // nothing.
        let mut p = Partitioning::new(PartitionParams {
            universe_margin: 0.25,
            ..bare
        });
        p.insert_obstacle(&room, BoundaryKind::Enclosure).unwrap();
        let e = evaluate(&p, &w);
        assert!((e.false_free_area - 1.75).abs() < 1e-12);
        assert!((e.false_occupied_area - 0.5).abs() < 1e-12);
        assert!((e.uncovered_area - 1.5).abs() < 1e-12);
        assert!((e.coverage - 6.5 / 8.0).abs() < 1e-12);
        assert!((e.error - 3.75 / 8.0).abs() < 1e-12);
        assert_eq!(e.partitions, p.len());
        assert!(p.len() > 1);
    }

    #[test]
    fn p_min_of_simple_worlds() {
        assert_eq!(p_min(&world(&[])), 1);
        // One obstacle in the middle: 4 free + 1.
        assert_eq!(p_min(&world(&[[1.0, 0.5, 2.0, 1.5]])), 5);
        // One touching the bottom wall: the free U needs 3 rectangles, plus 1.
        assert_eq!(p_min(&world(&[[1.0, 0.0, 2.0, 1.0]])), 4);
        // Two overlapping obstacles touching the bottom: their union has 2
        // reflex corners and no chord (3 rectangles); the free space around
        // it has 4 reflex corners and no chord (5).
        assert_eq!(
            p_min(&world(&[[1.0, 0.0, 2.0, 1.0], [1.5, 0.5, 2.5, 1.5]])),
            3 + 5
        );
    }
}
