//! Maps shared by the map modules' unit tests.

use cogmap_config::Rect;

use super::{BoundaryKind, PartitionParams, Partitioning, RectilinearPolygon};

/// A 3 × 3 m room (an enclosure) with a 1 × 1 m block in its middle.
pub(crate) fn room() -> Partitioning {
    let mut p = Partitioning::new(PartitionParams::default());
    p.insert_obstacle(
        &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 3.0, 3.0])),
        BoundaryKind::Enclosure,
    )
    .expect("the room's walls");
    p.insert_obstacle(
        &RectilinearPolygon::from_rect(&Rect::from([1.0, 1.0, 2.0, 2.0])),
        BoundaryKind::Obstacle,
    )
    .expect("the block");
    p
}
