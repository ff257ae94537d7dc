//! World files: the bounds, the robot's start pose and the axis-aligned
//! obstacles of a simulated environment (DESIGN §5).
//!
//! A world is ground truth. Only the simulator and evaluation read it; the
//! learner never does.

use serde::{Deserialize, Serialize};

use crate::geom::{Pose, Rect};

/// A world as written in a world file.
///
/// ```toml
/// name = "lab"
/// bounds = [0.0, 0.0, 1.0, 0.6]
/// start = [0.10, 0.10, 0.0]
/// [[obstacle]]
/// rect = [0.30, 0.20, 0.45, 0.35]
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Shown in reports and pictures.
    pub name: String,
    /// Outside the bounds is solid: the enclosing walls.
    pub bounds: Rect,
    /// Where the simulated robot starts (x, y, heading).
    pub start: Pose,
    /// Solid axis-aligned obstacles; they may touch the bounds and each other.
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
}

/// One solid rectangle of a world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub rect: Rect,
}

impl World {
    /// The obstacle rectangles.
    pub fn obstacle_rects(&self) -> impl Iterator<Item = Rect> + '_ {
        self.obstacles.iter().map(|o| o.rect)
    }

    /// Whether a point is inside an obstacle or outside the bounds.
    pub fn is_solid(&self, x: f64, y: f64) -> bool {
        !self.bounds.contains(x, y) || self.obstacles.iter().any(|o| o.rect.contains(x, y))
    }
}
