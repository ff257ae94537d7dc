//! Geometry of the map: axis-parallel segments (shared boundaries, lines),
//! closed rectilinear polygons (modelled obstacle outlines) and the relations
//! between rectangles that the partitioning and the graph rely on.
//!
//! All coordinates are world metres. Exact comparisons are intentional:
//! every coordinate of the partitioning is copied from a polygon vertex or
//! an existing partition, never recomputed, so equal edges are bit-equal.

use cogmap_config::Rect;
use serde::{Deserialize, Serialize};

use super::MapError;

/// A point in the plane, metres.
pub type Point = (f64, f64);

/// The orientation of an axis-parallel line or segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Orientation {
    /// Constant y; runs along x.
    Horizontal,
    /// Constant x; runs along y.
    Vertical,
}

impl Orientation {
    /// The other orientation.
    pub fn perpendicular(self) -> Orientation {
        match self {
            Orientation::Horizontal => Orientation::Vertical,
            Orientation::Vertical => Orientation::Horizontal,
        }
    }
}

/// An axis-parallel segment: `at` is the constant coordinate (y of a
/// horizontal segment, x of a vertical one), `[from, to]` the extent along it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSegment {
    /// Which axis the segment runs along.
    pub orientation: Orientation,
    /// The constant coordinate (y of a horizontal segment, x of a vertical one).
    pub at: f64,
    /// Lower end along the segment.
    pub from: f64,
    /// Upper end along the segment (`from < to`).
    pub to: f64,
}

impl AxisSegment {
    /// Length of the segment.
    pub fn length(&self) -> f64 {
        self.to - self.from
    }

    /// The middle point.
    pub fn midpoint(&self) -> Point {
        let along = 0.5 * (self.from + self.to);
        match self.orientation {
            Orientation::Horizontal => (along, self.at),
            Orientation::Vertical => (self.at, along),
        }
    }

    /// The end points.
    pub fn endpoints(&self) -> (Point, Point) {
        match self.orientation {
            Orientation::Horizontal => ((self.from, self.at), (self.to, self.at)),
            Orientation::Vertical => ((self.at, self.from), (self.at, self.to)),
        }
    }

    /// The distance from `pt` to the segment.
    pub fn distance_to(&self, pt: Point) -> f64 {
        let (along, across) = match self.orientation {
            Orientation::Horizontal => (pt.0, pt.1),
            Orientation::Vertical => (pt.1, pt.0),
        };
        let beyond = (self.from - along).max(along - self.to).max(0.0);
        beyond.hypot(across - self.at)
    }

    /// The common part of two collinear segments, if it has positive length.
    pub fn overlap(&self, other: &AxisSegment) -> Option<AxisSegment> {
        if self.orientation != other.orientation || self.at != other.at {
            return None;
        }
        let from = self.from.max(other.from);
        let to = self.to.min(other.to);
        (from < to).then_some(AxisSegment {
            orientation: self.orientation,
            at: self.at,
            from,
            to,
        })
    }

    /// The smallest collinear segment covering both (same line assumed).
    pub fn hull(&self, other: &AxisSegment) -> AxisSegment {
        AxisSegment {
            orientation: self.orientation,
            at: self.at,
            from: self.from.min(other.from),
            to: self.to.max(other.to),
        }
    }
}

/// The boundary two rectangles share, if they touch along a segment of
/// positive length (touching at a corner only does not count).
pub fn shared_boundary(a: &Rect, b: &Rect) -> Option<AxisSegment> {
    if a.x1 == b.x0 || b.x1 == a.x0 {
        let at = if a.x1 == b.x0 { a.x1 } else { a.x0 };
        let from = a.y0.max(b.y0);
        let to = a.y1.min(b.y1);
        if from < to {
            return Some(AxisSegment {
                orientation: Orientation::Vertical,
                at,
                from,
                to,
            });
        }
    }
    if a.y1 == b.y0 || b.y1 == a.y0 {
        let at = if a.y1 == b.y0 { a.y1 } else { a.y0 };
        let from = a.x0.max(b.x0);
        let to = a.x1.min(b.x1);
        if from < to {
            return Some(AxisSegment {
                orientation: Orientation::Horizontal,
                at,
                from,
                to,
            });
        }
    }
    None
}

/// Whether two rectangles can be merged into one: they share a whole edge.
pub fn union_is_rect(a: &Rect, b: &Rect) -> bool {
    let same_rows = a.y0 == b.y0 && a.y1 == b.y1 && (a.x1 == b.x0 || b.x1 == a.x0);
    let same_cols = a.x0 == b.x0 && a.x1 == b.x1 && (a.y1 == b.y0 || b.y1 == a.y0);
    same_rows || same_cols
}

/// Manhattan distance: the robot moves parallel to the axes (paper §III-E).
pub fn manhattan(a: Point, b: Point) -> f64 {
    (a.0 - b.0).abs() + (a.1 - b.1).abs()
}

/// A closed rectilinear polygon: consecutive vertices differ in exactly one
/// coordinate and the last vertex joins the first. Outlines of modelled
/// obstacles and of the room the robot is in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<Point>", into = "Vec<Point>")]
pub struct RectilinearPolygon {
    vertices: Vec<Point>,
}

impl TryFrom<Vec<Point>> for RectilinearPolygon {
    type Error = MapError;
    fn try_from(v: Vec<Point>) -> Result<Self, MapError> {
        RectilinearPolygon::new(v)
    }
}

impl From<RectilinearPolygon> for Vec<Point> {
    fn from(p: RectilinearPolygon) -> Self {
        p.vertices
    }
}

impl RectilinearPolygon {
    /// Checks that the corners form a closed rectilinear polygon: at least 4
    /// finite corners, every edge axis-parallel with positive length, edges
    /// alternating horizontal and vertical.
    pub fn new(vertices: Vec<Point>) -> Result<Self, MapError> {
        let n = vertices.len();
        if n < 4 || n % 2 == 1 {
            return Err(MapError::BadPolygon(format!(
                "a rectilinear polygon needs an even number >= 4 of corners, got {n}"
            )));
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| !v.0.is_finite() || !v.1.is_finite())
        {
            return Err(MapError::BadPolygon(format!(
                "corner {i} is not finite: {:?}",
                vertices[i]
            )));
        }
        let mut first_orientation = None;
        for i in 0..n {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            let orientation = if a.1 == b.1 && a.0 != b.0 {
                Orientation::Horizontal
            } else if a.0 == b.0 && a.1 != b.1 {
                Orientation::Vertical
            } else {
                return Err(MapError::BadPolygon(format!(
                    "edge {i} from {a:?} to {b:?} is not axis-parallel with positive length"
                )));
            };
            let expected = match first_orientation {
                None => {
                    first_orientation = Some(orientation);
                    orientation
                }
                Some(o) if i % 2 == 0 => o,
                Some(o) => o.perpendicular(),
            };
            if orientation != expected {
                return Err(MapError::BadPolygon(format!(
                    "edges {} and {i} are both {orientation:?}: edges must alternate",
                    (i + n - 1) % n
                )));
            }
        }
        Ok(RectilinearPolygon { vertices })
    }

    /// The outline of a rectangle, counter-clockwise from its lower-left corner.
    pub fn from_rect(r: &Rect) -> Self {
        RectilinearPolygon {
            vertices: vec![(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)],
        }
    }

    /// The corners, in tracing order.
    pub fn vertices(&self) -> &[Point] {
        &self.vertices
    }

    /// The edges, each as an axis-parallel segment.
    pub fn edges(&self) -> impl Iterator<Item = AxisSegment> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            if a.1 == b.1 {
                AxisSegment {
                    orientation: Orientation::Horizontal,
                    at: a.1,
                    from: a.0.min(b.0),
                    to: a.0.max(b.0),
                }
            } else {
                AxisSegment {
                    orientation: Orientation::Vertical,
                    at: a.0,
                    from: a.1.min(b.1),
                    to: a.1.max(b.1),
                }
            }
        })
    }

    /// The polygon with its faces put on one another and on the map's
    /// coordinates where they lie within `tolerance`: each x (y) value
    /// within it of one of `xs` (`ys`) is moved onto the nearest, then of
    /// two of its own values that close the one with less edge length on
    /// it is moved onto the other. A move that would collapse an edge,
    /// bring two edges together or turn the outline over is not made.
    pub fn put_on(&self, xs: &[f64], ys: &[f64], tolerance: f64) -> RectilinearPolygon {
        let mut current = self.clone();
        for (axis, targets) in [(0usize, xs), (1usize, ys)] {
            let coordinate = |p: &Point| if axis == 0 { p.0 } else { p.1 };
            let try_move = |polygon: &RectilinearPolygon, from: f64, to: f64| {
                let vertices = polygon
                    .vertices
                    .iter()
                    .map(|&p| match axis {
                        0 if p.0 == from => (to, p.1),
                        1 if p.1 == from => (p.0, to),
                        _ => p,
                    })
                    .collect();
                RectilinearPolygon::new(vertices).ok().filter(|moved| {
                    moved.is_simple()
                        && moved.signed_area().signum() == polygon.signed_area().signum()
                })
            };
            let mut values: Vec<f64> = current.vertices.iter().map(coordinate).collect();
            values.sort_by(f64::total_cmp);
            values.dedup();
            for v in values {
                let k = targets.partition_point(|&t| t < v);
                let nearest = [k.checked_sub(1), Some(k)]
                    .into_iter()
                    .flatten()
                    .filter_map(|j| targets.get(j).copied())
                    .filter(|t| (t - v).abs() <= tolerance && *t != v)
                    .min_by(|a, b| (a - v).abs().total_cmp(&(b - v).abs()));
                if let Some(moved) = nearest.and_then(|t| try_move(&current, v, t)) {
                    current = moved;
                }
            }
            // The edge length on each value: the better measured face.
            let weight = |polygon: &RectilinearPolygon, v: f64| -> f64 {
                polygon
                    .edges()
                    .filter(|e| {
                        let across = if axis == 0 {
                            Orientation::Vertical
                        } else {
                            Orientation::Horizontal
                        };
                        e.orientation == across && e.at == v
                    })
                    .map(|e| e.length())
                    .sum()
            };
            let mut values: Vec<f64> = current.vertices.iter().map(coordinate).collect();
            values.sort_by(f64::total_cmp);
            values.dedup();
            for pair in values.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                if b - a > tolerance {
                    continue;
                }
                let (from, to) = if weight(&current, a) < weight(&current, b) {
                    (a, b)
                } else {
                    (b, a)
                };
                if let Some(moved) = try_move(&current, from, to) {
                    current = moved;
                }
            }
        }
        current
    }

    /// Whether no two edges that are not neighbours touch or cross.
    fn is_simple(&self) -> bool {
        let edges: Vec<AxisSegment> = self.edges().collect();
        let n = edges.len();
        (0..n).all(|i| {
            (i + 2..n).all(|j| {
                if i == 0 && j == n - 1 {
                    return true;
                }
                let (a, b) = (&edges[i], &edges[j]);
                match (a.orientation, b.orientation) {
                    (oa, ob) if oa == ob => a.at != b.at || a.to < b.from || b.to < a.from,
                    _ => !((b.from..=b.to).contains(&a.at) && (a.from..=a.to).contains(&b.at)),
                }
            })
        })
    }

    /// The bounding box.
    pub fn bounds(&self) -> Rect {
        let mut r = Rect {
            x0: f64::INFINITY,
            y0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y1: f64::NEG_INFINITY,
        };
        for &(x, y) in &self.vertices {
            r.x0 = r.x0.min(x);
            r.y0 = r.y0.min(y);
            r.x1 = r.x1.max(x);
            r.y1 = r.y1.max(y);
        }
        r
    }

    /// Signed area (shoelace): positive when counter-clockwise.
    pub fn signed_area(&self) -> f64 {
        let n = self.vertices.len();
        0.5 * (0..n)
            .map(|i| {
                let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
    }

    /// Whether a point lies inside (even-odd rule). Points exactly on the
    /// outline are not used by the map code (it only tests cell centres).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let n = self.vertices.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            if a.0 == b.0 && a.0 > x {
                let (lo, hi) = (a.1.min(b.1), a.1.max(b.1));
                if y >= lo && y < hi {
                    inside = !inside;
                }
            }
        }
        inside
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A building's outline whose lower wall was fitted at y 2.00 left of a
    /// doorway and 2.01 right of it, beside a map that holds a wall face at
    /// x 0.995: the two faces go on one line (the longer one's), the left
    /// side onto the map's face; a 0.2 m step, beyond the tolerance, stays.
    #[test]
    fn faces_within_the_tolerance_are_put_on_one_line_and_on_the_map() {
        let outline = RectilinearPolygon::new(vec![
            (1.0, 2.0),
            (3.0, 2.0),
            (3.0, 1.0),
            (4.0, 1.0),
            (4.0, 2.01),
            (5.0, 2.01),
            (5.0, 2.21),
            (6.0, 2.21),
            (6.0, 5.0),
            (1.0, 5.0),
        ])
        .unwrap();
        let put = outline.put_on(&[0.995], &[], 0.05);
        let ys: Vec<f64> = put.vertices().iter().map(|v| v.1).collect();
        assert!(ys.iter().all(|&y| y != 2.01), "{ys:?}");
        assert_eq!(ys.iter().filter(|&&y| y == 2.21).count(), 2, "{ys:?}");
        let xs: Vec<f64> = put.vertices().iter().map(|v| v.0).collect();
        assert_eq!(xs.iter().filter(|&&x| x == 0.995).count(), 2, "{xs:?}");
        assert!((put.signed_area() - outline.signed_area()).abs() < 0.1);
    }

    /// A 1 cm step between two parallel faces is an edge: putting them on
    /// one line would collapse it, so both stay; a thin wall's two faces,
    /// closer than the tolerance but joined by its end, stay apart too.
    #[test]
    fn faces_joined_by_an_edge_are_not_put_together() {
        let step = RectilinearPolygon::new(vec![
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 0.01),
            (4.0, 0.01),
            (4.0, 3.0),
            (0.0, 3.0),
        ])
        .unwrap();
        assert_eq!(step.put_on(&[], &[], 0.05), step);
        let wall = RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 3.0, 0.02]));
        let put = wall.put_on(&[], &[0.01], 0.05);
        let b = put.bounds();
        assert!(b.y1 - b.y0 > 0.0, "the wall kept a thickness: {put:?}");
    }

    #[test]
    fn shared_boundary_of_neighbours() {
        let a = Rect::from([0.0, 0.0, 1.0, 1.0]);
        let b = Rect::from([1.0, 0.5, 2.0, 3.0]);
        let s = shared_boundary(&a, &b).unwrap();
        assert_eq!(s.orientation, Orientation::Vertical);
        assert_eq!((s.at, s.from, s.to), (1.0, 0.5, 1.0));
        let corner_only = Rect::from([1.0, 1.0, 2.0, 2.0]);
        assert!(shared_boundary(&a, &corner_only).is_none());
        assert!(!union_is_rect(&a, &b));
        assert!(union_is_rect(&a, &Rect::from([0.0, 1.0, 1.0, 4.0])));
    }

    #[test]
    fn polygon_validation_and_queries() {
        let l_shape = RectilinearPolygon::new(vec![
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ])
        .unwrap();
        assert_eq!(l_shape.signed_area(), 3.0);
        assert!(l_shape.contains(0.5, 1.5));
        assert!(!l_shape.contains(1.5, 1.5));
        assert_eq!(l_shape.bounds(), Rect::from([0.0, 0.0, 2.0, 2.0]));
        assert!(
            RectilinearPolygon::new(vec![(0.0, 0.0), (1.0, 1.0), (0.0, 1.0), (1.0, 0.0)]).is_err()
        );
        assert!(
            RectilinearPolygon::new(vec![(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, 1.0)]).is_err()
        );
    }
}
