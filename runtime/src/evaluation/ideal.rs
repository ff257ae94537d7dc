//! The map perfect perception would build (`cogmap ideal`): the true free
//! space's boundaries — the enclosing perimeter the robot would trace
//! around the room it starts in (a rectilinear polygon, not a rectangle
//! once obstacles touch the walls) and the outline of each connected
//! obstacle cluster inside it — inserted through the learner's own code
//! path ([`Partitioning::insert_obstacle`]) in the given or a seeded random
//! order. Free space the robot cannot reach from its start lies outside
//! the perimeter or inside a cluster's outline and ends up occupied.

use cogmap_actors::map::{
    BoundaryKind, MapError, PartitionParams, Partitioning, RectilinearPolygon,
};
use cogmap_sim::World;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::evaluate::world_grid;

/// The boundaries of a world's free space, as the robot would model them.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldOutlines {
    /// The perimeter of the free region holding the start.
    pub enclosure: RectilinearPolygon,
    /// Each obstacle cluster's outline inside it, ordered by the first
    /// world obstacle that belongs to it (the "given" order).
    pub obstacles: Vec<RectilinearPolygon>,
    /// Free area the robot cannot reach from its start, m².
    pub unreachable_free_area: f64,
}

/// The order in which `cogmap ideal` inserts the outlines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InsertionOrder {
    /// The enclosure first, then the clusters in world-file order.
    Given,
    /// All outlines shuffled with a seeded generator.
    Random,
}

/// Traces the outlines of a world's free space.
pub fn world_outlines(world: &World) -> Result<WorldOutlines, MapError> {
    let wg = world_grid(world);
    if wg.is_empty() {
        return Err(MapError::Region(format!(
            "world {:?} has empty bounds",
            world.name
        )));
    }
    let (sx, sy) = (world.start.x, world.start.y);
    if !world.bounds.contains(sx, sy) {
        return Err(MapError::Region(format!(
            "start ({sx}, {sy}) is outside the bounds"
        )));
    }
    let region = wg.free_region(sx, sy)?;
    let (enclosure, holes, unreachable_free_area) =
        (region.enclosure, region.holes, region.unreachable_free_area);
    let first_obstacle = |h: &RectilinearPolygon| {
        world
            .obstacle_rects()
            .position(|r| {
                r.intersection(&world.bounds).is_some_and(|c| {
                    let (cx, cy) = c.center();
                    h.contains(cx, cy)
                })
            })
            .unwrap_or(usize::MAX)
    };
    let mut keyed: Vec<(usize, RectilinearPolygon)> =
        holes.into_iter().map(|h| (first_obstacle(&h), h)).collect();
    keyed.sort_by_key(|(k, _)| *k);
    Ok(WorldOutlines {
        enclosure,
        obstacles: keyed.into_iter().map(|(_, h)| h).collect(),
        unreachable_free_area,
    })
}

/// The ideal map: the outlines inserted in `order` (`seed` drives `Random`).
pub fn ideal_map(
    world: &World,
    params: PartitionParams,
    order: InsertionOrder,
    seed: u64,
) -> Result<(Partitioning, WorldOutlines), MapError> {
    let outlines = world_outlines(world)?;
    let mut items: Vec<(&RectilinearPolygon, BoundaryKind)> =
        std::iter::once((&outlines.enclosure, BoundaryKind::Enclosure))
            .chain(
                outlines
                    .obstacles
                    .iter()
                    .map(|o| (o, BoundaryKind::Obstacle)),
            )
            .collect();
    if order == InsertionOrder::Random {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        for k in (1..items.len()).rev() {
            let m = rng.random_range(0..=k);
            items.swap(k, m);
        }
    }
    // Perfect perception knows where the world ends: the walls are its
    // bounds, no margin of unseen wall thickness around the enclosure
    // (which the learner's maps carry, see `Partitioning::walls`).
    let mut map = Partitioning::new(PartitionParams {
        universe_margin: 0.0,
        ..params
    });
    for (poly, kind) in items {
        map.insert_obstacle(poly, kind)?;
    }
    Ok((map, outlines))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::{Pose, Rect};
    use cogmap_sim::Obstacle;

    #[test]
    fn wall_obstacles_join_the_perimeter() {
        let w = World {
            name: "t".into(),
            bounds: Rect::from([0.0, 0.0, 4.0, 2.0]),
            start: Pose::new(0.5, 0.5, 0.0),
            obstacles: vec![
                Obstacle {
                    rect: Rect::from([3.0, 0.0, 4.0, 1.0]),
                },
                Obstacle {
                    rect: Rect::from([1.0, 1.0, 1.5, 1.5]),
                },
            ],
        };
        let o = world_outlines(&w).unwrap();
        // The perimeter: the bounds minus the corner block, 6 corners.
        assert_eq!(o.enclosure.vertices().len(), 6);
        assert!((o.enclosure.signed_area() - 7.0).abs() < 1e-12);
        assert_eq!(o.obstacles.len(), 1);
        assert_eq!(o.obstacles[0].bounds(), Rect::from([1.0, 1.0, 1.5, 1.5]));
        assert_eq!(o.unreachable_free_area, 0.0);
    }

    #[test]
    fn start_in_an_obstacle_is_an_error() {
        let w = World {
            name: "t".into(),
            bounds: Rect::from([0.0, 0.0, 4.0, 2.0]),
            start: Pose::new(1.2, 1.2, 0.0),
            obstacles: vec![Obstacle {
                rect: Rect::from([1.0, 1.0, 1.5, 1.5]),
            }],
        };
        assert!(matches!(world_outlines(&w), Err(MapError::Region(_))));
    }
}
