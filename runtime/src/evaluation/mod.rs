//! Evaluation against a true world — the only place besides the simulator
//! where ground truth is read: the paper's error e, coverage, P against the
//! lower bound p_min ([`mod@evaluate`]), the map perfect perception would build
//! ([`ideal`]), and SVG pictures of a map over the true world ([`picture`]).
//! `cogmap sim`, `ideal`, `bench` and `render` use it; the learner
//! (`cogmap-actors`) cannot, since it depends on neither this crate nor the
//! simulator (docs/architecture.md, "Crates").

pub mod evaluate;
pub mod ideal;
pub mod picture;

pub use evaluate::{evaluate, p_min, Evaluation};

#[cfg(test)]
pub(crate) mod tests {
    use cogmap_actors::map::{BoundaryKind, PartitionParams, Partitioning, RectilinearPolygon};
    use cogmap_config::Rect;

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
}
