//! Solid rectangles inside bounds on a compressed cell grid: the exact
//! geometry behind comparing a map with a set of rectangles (areas, the
//! p_min lower bound) and behind outlining the free region around a point.
//!
//! It knows nothing of where the rectangles come from. Evaluation
//! (`cogmap-runtime`'s `evaluation` module) passes a true world's
//! obstacles; the learner itself never has such a set.

use cogmap_config::Rect;

use super::geom::RectilinearPolygon;
use super::grid::{coord_index, interval_of, sorted_unique, CellGrid};
use super::minimal;
use super::MapError;

/// Bounds on a compressed grid, each cell inside a solid rectangle or free.
#[derive(Debug, Clone)]
pub struct SolidGrid {
    grid: CellGrid,
    /// Per cell: inside a solid.
    solid: Vec<bool>,
}

/// The free region around a point: its perimeter and the outlines of the
/// solid clusters inside it.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeRegion {
    /// The perimeter of the free region holding the point.
    pub enclosure: RectilinearPolygon,
    /// The outline of every solid cluster inside the perimeter, in no
    /// particular order.
    pub holes: Vec<RectilinearPolygon>,
    /// Free area outside the region (not reachable from the point), m².
    pub unreachable_free_area: f64,
}

impl SolidGrid {
    /// The grid of `bounds` with `solids` (clipped to the bounds) solid.
    pub fn new(bounds: Rect, solids: &[Rect]) -> SolidGrid {
        let b = bounds;
        let clip = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi);
        let mut xs = vec![b.x0, b.x1];
        let mut ys = vec![b.y0, b.y1];
        for r in solids {
            xs.extend([clip(r.x0, b.x0, b.x1), clip(r.x1, b.x0, b.x1)]);
            ys.extend([clip(r.y0, b.y0, b.y1), clip(r.y1, b.y0, b.y1)]);
        }
        let grid = CellGrid::new(sorted_unique(xs), sorted_unique(ys));
        let mut solid = vec![false; grid.nx * grid.ny];
        for r in solids {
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
        SolidGrid { grid, solid }
    }

    /// Whether the bounds hold no cell (zero width or height).
    pub fn is_empty(&self) -> bool {
        self.grid.nx == 0 || self.grid.ny == 0
    }

    /// Solid and free areas inside a rectangle (clipped to the bounds),
    /// each summed from cell overlaps so that neither picks up round-off
    /// from a subtraction.
    pub fn areas_in(&self, r: &Rect) -> (f64, f64) {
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

    /// The fewest rectangles that partition the free space plus the solid
    /// space inside the bounds (the p_min lower bound on P).
    pub fn min_rectangles(&self) -> usize {
        let mut g = self.grid.clone();
        let class: Vec<u32> = self.solid.iter().map(|&s| u32::from(s)).collect();
        g.wall_between_classes(&class);
        minimal::min_rectangles(&g)
    }

    /// The free region (4-connected cells) holding `(x, y)`, which must be
    /// inside the bounds; an error if it is inside a solid.
    pub fn free_region(&self, x: f64, y: f64) -> Result<FreeRegion, MapError> {
        let g = &self.grid;
        let (si, sj) = (interval_of(&g.xs, x), interval_of(&g.ys, y));
        if self.solid[g.cell(si, sj)] {
            return Err(MapError::Region(format!(
                "start ({x}, {y}) is inside an obstacle"
            )));
        }
        let mut reach = vec![false; g.nx * g.ny];
        reach[g.cell(si, sj)] = true;
        let mut stack = vec![(si, sj)];
        while let Some((i, j)) = stack.pop() {
            let mut next = Vec::with_capacity(4);
            if i > 0 {
                next.push((i - 1, j));
            }
            if i + 1 < g.nx {
                next.push((i + 1, j));
            }
            if j > 0 {
                next.push((i, j - 1));
            }
            if j + 1 < g.ny {
                next.push((i, j + 1));
            }
            for (a, b) in next {
                let c = g.cell(a, b);
                if !reach[c] && !self.solid[c] {
                    reach[c] = true;
                    stack.push((a, b));
                }
            }
        }
        let unreachable_free_area = (0..g.ny)
            .flat_map(|j| (0..g.nx).map(move |i| (i, j)))
            .filter(|&(i, j)| !self.solid[g.cell(i, j)] && !reach[g.cell(i, j)])
            .map(|(i, j)| g.cell_area(i, j))
            .fold(0.0, |a, b| a + b);
        let loops = g.boundary_loops(&|i, j| reach[g.cell(i, j)]);
        let mut enclosure = None;
        let mut holes = Vec::new();
        for l in loops {
            let pts: Vec<(f64, f64)> = l.iter().map(|&(i, j)| (g.xs[i], g.ys[j])).collect();
            let poly = RectilinearPolygon::new(pts)?;
            if poly.signed_area() > 0.0 {
                if enclosure.is_some() {
                    return Err(MapError::Region(
                        "the start's free region has two perimeters".into(),
                    ));
                }
                enclosure = Some(poly);
            } else {
                holes.push(poly);
            }
        }
        let enclosure =
            enclosure.ok_or_else(|| MapError::Region("no perimeter around the start".into()))?;
        Ok(FreeRegion {
            enclosure,
            holes,
            unreachable_free_area,
        })
    }
}
