//! Plane geometry shared by every crate: axis-aligned rectangles (world
//! obstacles, map partitions) and planar poses.
//!
//! Units are metres and radians throughout; the frame is the world's, x to
//! the right and y up, headings counter-clockwise from +x.

use serde::{Deserialize, Serialize};

/// An axis-aligned rectangle `[x0, x1] × [y0, y1]` with `x0 <= x1`, `y0 <= y1`.
///
/// Serialized as the array `[x0, y0, x1, y1]`, as in world files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 4]", into = "[f64; 4]")]
pub struct Rect {
    /// Left edge, metres.
    pub x0: f64,
    /// Bottom edge, metres.
    pub y0: f64,
    /// Right edge, metres (> x0 for a non-empty rectangle).
    pub x1: f64,
    /// Top edge, metres (> y0 for a non-empty rectangle).
    pub y1: f64,
}

impl From<[f64; 4]> for Rect {
    fn from([x0, y0, x1, y1]: [f64; 4]) -> Self {
        Rect { x0, y0, x1, y1 }
    }
}

impl From<Rect> for [f64; 4] {
    fn from(r: Rect) -> Self {
        [r.x0, r.y0, r.x1, r.y1]
    }
}

impl Rect {
    /// A rectangle from its corners in any order.
    pub fn from_corners(ax: f64, ay: f64, bx: f64, by: f64) -> Self {
        Rect {
            x0: ax.min(bx),
            y0: ay.min(by),
            x1: ax.max(bx),
            y1: ay.max(by),
        }
    }

    /// Extent along x, metres (negative if inverted).
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }

    /// Extent along y, metres (negative if inverted).
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }

    /// Area in m²; 0 for an empty or inverted rectangle.
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }

    /// The centre point.
    pub fn center(&self) -> (f64, f64) {
        (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }

    /// Whether `(x, y)` lies in the closed rectangle.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }

    /// Whether `other` lies inside `self` (boundaries may touch).
    pub fn contains_rect(&self, other: &Rect) -> bool {
        other.x0 >= self.x0 && other.x1 <= self.x1 && other.y0 >= self.y0 && other.y1 <= self.y1
    }

    /// The overlap of two rectangles, if it has positive area.
    pub fn intersection(&self, other: &Rect) -> Option<Rect> {
        let r = Rect {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    /// Whether the interiors overlap (touching edges do not count).
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.intersection(other).is_some()
    }

    /// The smallest rectangle holding both.
    pub fn union_bounds(&self, other: &Rect) -> Rect {
        Rect {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// Shortest distance between two rectangles (0 when they touch or overlap).
    pub fn gap_to(&self, other: &Rect) -> f64 {
        let dx = (other.x0 - self.x1).max(self.x0 - other.x1).max(0.0);
        let dy = (other.y0 - self.y1).max(self.y0 - other.y1).max(0.0);
        dx.hypot(dy)
    }

    /// Distance from `(x, y)` to the rectangle (0 inside).
    pub fn distance_to(&self, x: f64, y: f64) -> f64 {
        box_distance((x, y), (self.x0, self.y0), (self.x1, self.y1))
    }
}

/// The distance from `p` to the axis-aligned box with opposite corners `a`
/// and `b` (in any order): to the segment from `a` to `b` when it is
/// axis-parallel (every edge and boundary line of the rectilinear map is),
/// to the rectangle otherwise (0 inside). cogmap's one point-to-segment
/// distance: the map's lines, obstacle outlines and world rectangles all
/// use it.
pub fn box_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    // `max`/`min` rather than `clamp`: no panic on a NaN corner.
    let cx = p.0.max(a.0.min(b.0)).min(a.0.max(b.0));
    let cy = p.1.max(a.1.min(b.1)).min(a.1.max(b.1));
    (p.0 - cx).hypot(p.1 - cy)
}

/// A planar pose: position in metres, heading in radians (counter-clockwise from +x).
///
/// Serialized as `[x, y, theta]`, as a world file's `start`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 3]", into = "[f64; 3]")]
pub struct Pose {
    /// Position along the world x axis, metres.
    pub x: f64,
    /// Position along the world y axis, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from the world x axis.
    pub theta: f64,
}

impl From<[f64; 3]> for Pose {
    fn from([x, y, theta]: [f64; 3]) -> Self {
        Pose { x, y, theta }
    }
}

impl From<Pose> for [f64; 3] {
    fn from(p: Pose) -> Self {
        [p.x, p.y, p.theta]
    }
}

impl Pose {
    /// A pose at `(x, y)` facing `theta`.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose { x, y, theta }
    }

    /// A point given in this pose's body frame (x forward, y left), in the world frame.
    pub fn transform_point(&self, bx: f64, by: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (self.x + c * bx - s * by, self.y + s * bx + c * by)
    }

    /// A world point in this pose's body frame.
    pub fn inverse_transform_point(&self, wx: f64, wy: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (wx - self.x, wy - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// Euclidean distance between the two positions (headings ignored).
    pub fn distance_to(&self, other: &Pose) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Wraps an angle into `(-π, π]`.
pub fn normalize_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    #[test]
    fn box_distance_is_to_a_segment_or_a_rectangle() {
        use super::box_distance;
        // A horizontal segment, its ends given in either order.
        assert_eq!(box_distance((0.5, 1.0), (0.0, 0.0), (1.0, 0.0)), 1.0);
        assert_eq!(box_distance((2.0, 0.0), (1.0, 0.0), (0.0, 0.0)), 1.0);
        assert_eq!(box_distance((4.0, 4.0), (0.0, 0.0), (1.0, 0.0)), 5.0);
        // A vertical one.
        assert_eq!(box_distance((-3.0, 0.5), (0.0, 0.0), (0.0, 1.0)), 3.0);
        // A rectangle: 0 inside.
        assert_eq!(box_distance((0.5, 0.5), (0.0, 0.0), (1.0, 1.0)), 0.0);
        assert_eq!(Rect::from([0.0, 0.0, 1.0, 1.0]).distance_to(4.0, 5.0), 5.0);
        assert!(!box_distance((0.0, 0.0), (f64::NAN, 0.0), (1.0, 0.0)).is_nan());
    }

    use super::*;

    #[test]
    fn intersection_and_area() {
        let a = Rect::from([0.0, 0.0, 2.0, 1.0]);
        let b = Rect::from([1.0, 0.5, 3.0, 3.0]);
        assert_eq!(a.intersection(&b), Some(Rect::from([1.0, 0.5, 2.0, 1.0])));
        assert_eq!(a.area(), 2.0);
        let touching = Rect::from([2.0, 0.0, 3.0, 1.0]);
        assert!(!a.overlaps(&touching));
    }

    #[test]
    fn gap_between_rectangles() {
        let a = Rect::from([0.0, 0.0, 1.0, 1.0]);
        assert_eq!(a.gap_to(&Rect::from([1.0, 0.0, 2.0, 1.0])), 0.0);
        assert!((a.gap_to(&Rect::from([1.3, 0.2, 2.0, 0.4])) - 0.3).abs() < 1e-12);
        assert!((a.gap_to(&Rect::from([4.0, 5.0, 6.0, 6.0])) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn pose_round_trip() {
        let p = Pose::new(1.0, 2.0, 0.7);
        let (wx, wy) = p.transform_point(0.3, -0.2);
        let (bx, by) = p.inverse_transform_point(wx, wy);
        assert!((bx - 0.3).abs() < 1e-12 && (by + 0.2).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap() {
        assert!((normalize_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((normalize_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
