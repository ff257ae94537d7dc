//! The topological graph (paper §III-E): nodes are the free partitions; an
//! arc joins two adjacent free partitions whose shared boundary is wide
//! enough for the robot (its diameter plus a margin) and whose transition
//! is not forbidden in D. Derived afresh from P after each update.
//!
//! Each arc also carries where the robot crosses its boundary. The paper
//! crosses at the boundary's middle; but a boundary is often longer than the
//! gap it stands for (a thin wall with a doorway, modelled as two slabs a
//! centimetre apart, leaves sliver partitions whose boundaries run along the
//! wall past the doorway), and its middle can lie against an obstacle of
//! the map itself. So the crossing is the middle of the longest part of the
//! boundary that is at least half the minimum passage (a body radius and
//! half the door margin) from every occupied partition, the boundary's
//! middle only where no part is that clear.

use std::collections::HashMap;

use cogmap_config::Rect;

use super::geom::{AxisSegment, Orientation, Point};
use super::partition::{Label, PartitionId, Partitioning};

/// One arc: the two partitions and the boundary the robot crosses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphArc {
    /// Node indices (into [`TopologicalGraph::nodes`]), `a < b`.
    pub a: usize,
    /// The other end (`a < b`).
    pub b: usize,
    /// The shared boundary segment.
    pub boundary: AxisSegment,
    /// Where on `boundary` the robot crosses (see the module doc).
    pub crossing: Point,
}

/// The graph abstracted from P.
#[derive(Debug, Clone, Default)]
pub struct TopologicalGraph {
    nodes: Vec<PartitionId>,
    node_index: HashMap<PartitionId, usize>,
    arcs: Vec<GraphArc>,
    /// Per node, the arcs that touch it (indices into `arcs`).
    incident: Vec<Vec<usize>>,
}

impl TopologicalGraph {
    /// Builds the graph; `min_passage` is the robot's diameter plus the door margin.
    pub fn build(p: &Partitioning, min_passage: f64) -> Self {
        let nodes: Vec<PartitionId> = p.free_partitions().map(|q| q.id).collect();
        let node_index: HashMap<PartitionId, usize> =
            nodes.iter().enumerate().map(|(k, &id)| (id, k)).collect();
        let occupied: Vec<Rect> = p
            .partitions()
            .filter(|q| q.label == Label::Occupied)
            .map(|q| q.rect)
            .collect();
        let mut arcs = Vec::new();
        let mut incident = vec![Vec::new(); nodes.len()];
        for (ka, &a) in nodes.iter().enumerate() {
            for (b, boundary) in p.neighbours(a) {
                let Some(&kb) = node_index.get(&b) else {
                    continue;
                };
                if kb <= ka || boundary.length() < min_passage || p.negative().contains(a, b) {
                    continue;
                }
                debug_assert!(p.get(b).map(|q| q.label) == Some(Label::Free));
                incident[ka].push(arcs.len());
                incident[kb].push(arcs.len());
                arcs.push(GraphArc {
                    a: ka,
                    b: kb,
                    boundary,
                    crossing: crossing_point(&boundary, &occupied, 0.5 * min_passage),
                });
            }
        }
        TopologicalGraph {
            nodes,
            node_index,
            arcs,
            incident,
        }
    }

    /// The nodes (free partition ids, ascending).
    pub fn nodes(&self) -> &[PartitionId] {
        &self.nodes
    }

    /// The arcs.
    pub fn arcs(&self) -> &[GraphArc] {
        &self.arcs
    }

    /// A node's index.
    pub fn index_of(&self, id: PartitionId) -> Option<usize> {
        self.node_index.get(&id).copied()
    }

    /// The arcs touching node `k`.
    pub fn incident(&self, k: usize) -> &[usize] {
        &self.incident[k]
    }

    /// Whether an arc joins the two partitions.
    pub fn has_arc(&self, a: PartitionId, b: PartitionId) -> bool {
        let (Some(ka), Some(kb)) = (self.index_of(a), self.index_of(b)) else {
            return false;
        };
        self.incident[ka].iter().any(|&e| {
            let arc = &self.arcs[e];
            (arc.a == ka && arc.b == kb) || (arc.a == kb && arc.b == ka)
        })
    }

    /// Connected components: a component number per node.
    pub fn components(&self) -> Vec<usize> {
        let mut comp = vec![usize::MAX; self.nodes.len()];
        let mut next = 0;
        for s in 0..self.nodes.len() {
            if comp[s] != usize::MAX {
                continue;
            }
            comp[s] = next;
            let mut stack = vec![s];
            while let Some(u) = stack.pop() {
                for &e in &self.incident[u] {
                    let arc = &self.arcs[e];
                    let v = if arc.a == u { arc.b } else { arc.a };
                    if comp[v] == usize::MAX {
                        comp[v] = next;
                        stack.push(v);
                    }
                }
            }
            next += 1;
        }
        comp
    }
}

/// The middle of the longest part of `boundary` whose points are at least
/// `clearance` from every rectangle of `occupied`; the boundary's middle if
/// no part is.
pub fn crossing_point(boundary: &AxisSegment, occupied: &[Rect], clearance: f64) -> Point {
    // Each rectangle closer than `clearance` to the boundary's line blocks
    // an interval of it: its extent along the line, widened by how far the
    // clearance circle reaches at that distance.
    let mut blocked: Vec<(f64, f64)> = occupied
        .iter()
        .filter_map(|r| {
            let (lo, hi, near, far) = match boundary.orientation {
                Orientation::Vertical => (r.y0, r.y1, r.x0, r.x1),
                Orientation::Horizontal => (r.x0, r.x1, r.y0, r.y1),
            };
            let d = (near - boundary.at).max(boundary.at - far).max(0.0);
            (d < clearance).then(|| {
                let reach = (clearance * clearance - d * d).sqrt();
                (lo - reach, hi + reach)
            })
        })
        .filter(|&(lo, hi)| hi > boundary.from && lo < boundary.to)
        .collect();
    blocked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Option<(f64, f64)> = None;
    let mut open_from = boundary.from;
    let mut consider = |lo: f64, hi: f64| {
        if hi > lo && best.is_none_or(|(b0, b1)| hi - lo > b1 - b0) {
            best = Some((lo, hi));
        }
    };
    for (lo, hi) in blocked {
        consider(open_from, lo.min(boundary.to));
        open_from = open_from.max(hi);
    }
    consider(open_from, boundary.to);
    let along = best.map_or(0.5 * (boundary.from + boundary.to), |(lo, hi)| {
        0.5 * (lo + hi)
    });
    match boundary.orientation {
        Orientation::Vertical => (boundary.at, along),
        Orientation::Horizontal => (along, boundary.at),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::RectilinearPolygon;
    use crate::map::partition::{BoundaryKind, PartitionParams};
    use cogmap_config::Rect;

    #[test]
    fn narrow_passages_and_negative_experiences_remove_arcs() {
        // A 10×4 room with a wall from the bottom up to y = 3.5: the gap
        // above it is 0.5 wide.
        let mut p = Partitioning::new(PartitionParams::default());
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 10.0, 4.0])),
            BoundaryKind::Enclosure,
        )
        .unwrap();
        p.insert_obstacle(
            &RectilinearPolygon::from_rect(&Rect::from([5.0, 0.0, 5.5, 3.5])),
            BoundaryKind::Obstacle,
        )
        .unwrap();
        let left = p.partition_at(1.0, 1.0).unwrap().id;
        let right = p.partition_at(9.0, 1.0).unwrap().id;
        let wide = TopologicalGraph::build(&p, 0.3);
        let c = wide.components();
        assert_eq!(
            c[wide.index_of(left).unwrap()],
            c[wide.index_of(right).unwrap()]
        );
        let narrow = TopologicalGraph::build(&p, 0.6);
        let c = narrow.components();
        assert_ne!(
            c[narrow.index_of(left).unwrap()],
            c[narrow.index_of(right).unwrap()]
        );
        // A failed crossing removes an arc even when it is wide enough.
        let top = p.partition_at(5.25, 3.75).unwrap().id;
        let (n, _) = p
            .neighbours(top)
            .into_iter()
            .find(|(n, _)| p.get(*n).unwrap().label == Label::Free)
            .unwrap();
        assert!(wide.has_arc(top, n));
        p.record_failed_crossing(top, n).unwrap();
        assert!(!TopologicalGraph::build(&p, 0.3).has_arc(top, n));
    }

    #[test]
    fn the_crossing_is_the_middle_of_the_boundarys_clear_part() {
        let vertical = AxisSegment {
            orientation: Orientation::Vertical,
            at: 1.0,
            from: 0.0,
            to: 1.0,
        };
        // Nothing near: the middle, as the paper has it.
        assert_eq!(crossing_point(&vertical, &[], 0.05), (1.0, 0.5));
        let far = Rect::from([1.2, 0.0, 1.5, 1.0]);
        assert_eq!(crossing_point(&vertical, &[far], 0.05), (1.0, 0.5));
        // A thin wall with a doorway at 0.30-0.45, modelled as two slabs a
        // centimetre apart: the lower one on the boundary's line up to
        // 0.30, the upper one 1 cm to the right from 0.45. The boundary's
        // middle (0.5) lies against the upper slab; the crossing is in the
        // doorway: above 0.30 + 0.05 and below 0.45 - sqrt(0.05² - 0.01²).
        let lower = Rect::from([0.98, 0.0, 1.0, 0.30]);
        let upper = Rect::from([1.01, 0.45, 1.03, 1.0]);
        let (x, y) = crossing_point(&vertical, &[upper, lower], 0.05);
        let top = 0.45 - (0.05f64 * 0.05 - 0.01 * 0.01).sqrt();
        assert_eq!(x, 1.0);
        assert!((y - 0.5 * (0.35 + top)).abs() < 1e-12, "{y}");
        // The longest clear part wins; a boundary blocked everywhere is
        // crossed at its middle.
        let horizontal = AxisSegment {
            orientation: Orientation::Horizontal,
            at: 0.0,
            from: 0.0,
            to: 2.0,
        };
        let post = Rect::from([0.4, -0.3, 0.5, -0.02]);
        let (x, y) = crossing_point(&horizontal, &[post], 0.05);
        assert_eq!(y, 0.0);
        let reach = (0.05f64 * 0.05 - 0.02 * 0.02).sqrt();
        assert!((x - 0.5 * (0.5 + reach + 2.0)).abs() < 1e-12, "{x}");
        let slab = Rect::from([-1.0, 0.01, 3.0, 0.2]);
        assert_eq!(crossing_point(&horizontal, &[slab], 0.05), (1.0, 0.0));
    }
}
