//! The topological graph (paper §III-E): nodes are the free partitions; an
//! arc joins two adjacent free partitions whose shared boundary is wide
//! enough for the robot (its diameter plus a margin) and whose transition
//! is not forbidden in D. Derived afresh from P after each update.

use std::collections::HashMap;

use super::geom::AxisSegment;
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
}
