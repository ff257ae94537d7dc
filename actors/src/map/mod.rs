//! The variable-resolution cognitive map: pure code for paper §III-B to §III-E.
//!
//! - [`lines`]: χ² fit of boundary points, acceptance, axis snapping,
//!   alignment with d_ε, corners and the closed polygon of an obstacle.
//! - [`partition`]: the partitioning P (split, label, merge) with stable
//!   identities and visit counters; [`negative`]: the database D.
//! - `minimal` (crate-internal): minimum rectangle partitions, the p_min
//!   lower bound and the `minimal` strategy.
//! - [`graph`]: the topological graph; [`planner`]: Dijkstra on it and the
//!   low-level axis-parallel waypoints.
//! - [`explorer`]: counter-based exploration with decay.
//! - [`regions`]: solid rectangles on a compressed grid (areas, p_min,
//!   free-region outlines), the geometry that evaluation against a world
//!   uses; the evaluation itself (error, coverage, the ideal map, pictures
//!   over the truth) is not here but in `cogmap-runtime`, because the
//!   learner never sees a world.
//! - [`state`]: the serializable [`MapState`] the map-update actor persists.
//!
//! No tokio and no I/O here: the actors and commands do that around it.

pub mod explorer;
#[cfg(test)]
pub(crate) mod fixtures;
pub mod geom;
pub mod graph;
pub(crate) mod grid;
pub mod lines;
pub(crate) mod minimal;
pub mod negative;
pub mod partition;
pub mod planner;
pub mod regions;
pub mod state;

pub use explorer::{ExplorationUtility, Selection};
pub use geom::{AxisSegment, Orientation, Point, RectilinearPolygon};
pub use graph::TopologicalGraph;
pub use lines::{AxisLine, BoundaryFit, LineAcceptance, LineFit};
pub use negative::{NegativeExperience, NegativeExperiences};
pub use partition::{BoundaryKind, Label, Partition, PartitionId, PartitionParams, Partitioning};
pub use planner::Plan;
pub use regions::{FreeRegion, SolidGrid};
pub use state::MapState;

/// What can go wrong in the map core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// An outline that is not a closed rectilinear polygon.
    #[error("bad outline: {0}")]
    BadPolygon(String),
    /// A line fit that cannot be computed.
    #[error("line fit: {0}")]
    Fit(String),
    /// A fit that is not accepted as a boundary line.
    #[error("line rejected: {0}")]
    LineRejected(String),
    /// A partition id that is not in P.
    #[error("no partition {0}")]
    UnknownPartition(PartitionId),
    /// Two partitions that share no boundary.
    #[error("partitions {0} and {1} are not adjacent")]
    NotAdjacent(PartitionId, PartitionId),
    /// No free partition holds the point.
    #[error("({0}, {1}) is in no free partition")]
    NotInFreeSpace(f64, f64),
    /// The target cannot be reached on the graph.
    #[error("no path to {0}")]
    NoPath(PartitionId),
    /// A persisted map that cannot be used.
    #[error("bad map state: {0}")]
    State(String),
    /// An enclosure, once the walls are modelled, that leaves much of the
    /// known free space outside: a region the robot traced from inside.
    #[error(
        "an enclosure with only {inside_percent}% of the known free space inside: a region traced from within the walls, not the walls"
    )]
    EnclosureInsideWalls {
        /// How much of the known free area it holds, percent.
        inside_percent: f64,
    },
    /// An enclosure, once the walls are modelled, with a side well off
    /// them: drifted during its trace, or a region traced from inside.
    #[error(
        "an enclosure with a side {off_m:.3} m {}: odometry drifted during the trace{}",
        if *.inward { "inside the modelled walls" } else { "beyond the modelled walls" },
        if *.inward { ", or a region was traced from inside" } else { "" }
    )]
    EnclosureOffWalls {
        /// How far its side farthest off lies from the universe's, metres.
        off_m: f64,
        /// Whether that side lies inside the universe (else beyond it).
        inward: bool,
    },
    /// The first enclosure, with a place the robot has been outside it by
    /// more than the narrowest passage: a room traced from inside, its
    /// doorway passed, not the walls. Inserted, it would shut the robot in
    /// that room for good (the map never turns occupied space free).
    #[error(
        "an enclosure that leaves out where the robot has been, {outside_m:.3} m outside it at ({x:.3}, {y:.3}): a room traced from inside, not the walls"
    )]
    EnclosureLeavesPathOut {
        /// How far outside the outline the farthest such place lies, metres.
        outside_m: f64,
        /// Where that place is, x (odometry frame).
        x: f64,
        /// Where that place is, y (odometry frame).
        y: f64,
    },
    /// An outline classified as an obstacle (the robot's belief lies
    /// outside it), once the walls are modelled, that reaches beyond them:
    /// the walls traced again while odometry drifted so far that the robot
    /// believes itself outside its own trace. Inserted, it would turn the
    /// room solid.
    #[error(
        "an obstacle reaching {beyond_m:.3} m beyond the modelled walls: the walls traced again while odometry drifted"
    )]
    ObstacleBeyondWalls {
        /// How far its side farthest out lies beyond the universe's, metres.
        beyond_m: f64,
    },
    /// An obstacle outline at least half of whose area the map already
    /// holds as occupied: a known obstacle traced again from a belief that
    /// drifted, not a new one (inserted, its offset copy turns a strip of
    /// free space solid beside the true obstacle).
    #[error(
        "an obstacle {held_percent:.0}% of which the map already holds as occupied: a known obstacle traced again while odometry drifted"
    )]
    ObstacleKnown {
        /// How much of its bounding box the map's occupied partitions cover, percent.
        held_percent: f64,
    },
    /// A region (in evaluation, a true world) whose free space cannot be
    /// outlined ([`regions::SolidGrid::free_region`]).
    #[error("world: {0}")]
    Region(String),
}
