//! Evaluation of a map against the true world (ground truth: only the
//! simulator and evaluation see it): the paper's error e = A_e / A_tot over
//! the world's bounds (area covered by no partition counts as
//! misclassified), false-free and false-occupied areas, coverage, P, free
//! partitions and the lower bound p_min — all exact from rectangles.

use cogmap_config::{Rect, World};
use serde::{Deserialize, Serialize};

use super::grid::{coord_index, interval_of, sorted_unique, CellGrid};
use super::minimal;
use super::partition::{Label, Partitioning};

/// The world's bounds on a compressed grid, each cell solid or free.
pub(crate) struct WorldGrid {
    pub grid: CellGrid,
    /// Per cell: inside an obstacle.
    pub solid: Vec<bool>,
}

impl WorldGrid {
    pub(crate) fn new(world: &World) -> WorldGrid {
        let b = world.bounds;
        let clip = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi);
        let mut xs = vec![b.x0, b.x1];
        let mut ys = vec![b.y0, b.y1];
        for r in world.obstacle_rects() {
            xs.extend([clip(r.x0, b.x0, b.x1), clip(r.x1, b.x0, b.x1)]);
            ys.extend([clip(r.y0, b.y0, b.y1), clip(r.y1, b.y0, b.y1)]);
        }
        let grid = CellGrid::new(sorted_unique(xs), sorted_unique(ys));
        let mut solid = vec![false; grid.nx * grid.ny];
        for r in world.obstacle_rects() {
            let (Some(i0), Some(i1), Some(j0), Some(j1)) = (
                coord_index(&grid.xs, clip(r.x0, b.x0, b.x1)),
                coord_index(&grid.xs, clip(r.x1, b.x0, b.x1)),
                coord_index(&grid.ys, clip(r.y0, b.y0, b.y1)),
                coord_index(&grid.ys, clip(r.y1, b.y0, b.y1)),
            ) else {
                continue;
            };
            for j in j0..j1 {
                for i in i0..i1 {
                    solid[j * grid.nx + i] = true;
                }
            }
        }
        WorldGrid { grid, solid }
    }

    /// Solid and free areas inside a rectangle (clipped to the bounds),
    /// each summed from cell overlaps so that neither picks up round-off
    /// from a subtraction.
    fn areas_in(&self, r: &Rect) -> (f64, f64) {
        let g = &self.grid;
        let (x0, x1) = (r.x0.max(g.xs[0]), r.x1.min(g.xs[g.nx]));
        let (y0, y1) = (r.y0.max(g.ys[0]), r.y1.min(g.ys[g.ny]));
        if x0 >= x1 || y0 >= y1 {
            return (0.0, 0.0);
        }
        let (i0, i1) = (interval_of(&g.xs, x0), interval_of(&g.xs, x1));
        let (j0, j1) = (interval_of(&g.ys, y0), interval_of(&g.ys, y1));
        let (mut solid, mut free) = (0.0, 0.0);
        for j in j0..=j1 {
            let h = g.ys[j + 1].min(y1) - g.ys[j].max(y0);
            if h <= 0.0 {
                continue;
            }
            for i in i0..=i1 {
                let w = g.xs[i + 1].min(x1) - g.xs[i].max(x0);
                if w <= 0.0 {
                    continue;
                }
                if self.solid[j * g.nx + i] {
                    solid += w * h;
                } else {
                    free += w * h;
                }
            }
        }
        (solid, free)
    }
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
    /// P / p_min.
    pub p_over_p_min: f64,
}

/// Evaluates `map` against `world`.
pub fn evaluate(map: &Partitioning, world: &World) -> Evaluation {
    let wg = WorldGrid::new(world);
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
    let pm = p_min_of(&wg);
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
        p_over_p_min: if pm > 0 {
            map.len() as f64 / pm as f64
        } else {
            0.0
        },
    }
}

fn p_min_of(wg: &WorldGrid) -> usize {
    let mut g = wg.grid.clone();
    let class: Vec<u32> = wg.solid.iter().map(|&s| u32::from(s)).collect();
    g.wall_between_classes(&class);
    minimal::min_rectangles(&g)
}

/// The exact lower bound on P for a world: the fewest rectangles that
/// partition its free space plus its occupied space inside the bounds.
pub fn p_min(world: &World) -> usize {
    p_min_of(&WorldGrid::new(world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::RectilinearPolygon;
    use crate::map::partition::{BoundaryKind, PartitionParams};
    use cogmap_config::world::Obstacle;
    use cogmap_config::Pose;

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
        let mut p = Partitioning::new(PartitionParams::default());
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 3.0, 2.0])),
            BoundaryKind::Enclosure,
        )
        .unwrap();
        let e = evaluate(&p, &w);
        assert!((e.false_free_area - 1.75).abs() < 1e-12);
        assert_eq!(e.false_occupied_area, 0.0);
        assert!((e.uncovered_area - 2.0).abs() < 1e-12);
        assert!((e.coverage - 0.75).abs() < 1e-12);
        assert!((e.error - 3.75 / 8.0).abs() < 1e-12);
        assert_eq!(e.partitions, 1);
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
