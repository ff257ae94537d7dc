//! The database D of negative experiences (paper §III-C): triplets
//! (α, β, false) meaning "the robot cannot go from α to β".
//!
//! Filled when an obstacle is inserted (its partitions against their
//! neighbours) and when the robot fails to cross a boundary. Each entry also
//! keeps the boundary segment where the transition is forbidden: when
//! partitions are split or merged, an entry is carried over to every pair of
//! new partitions whose shared boundary overlaps that segment, so D survives
//! any change of identities.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::geom::AxisSegment;
use super::partition::PartitionId;

/// One negative experience: crossing between `a` and `b` along `boundary` fails.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NegativeExperience {
    /// The smaller id of the pair.
    pub a: PartitionId,
    /// The larger id of the pair.
    pub b: PartitionId,
    /// Where the transition is forbidden (part of the shared boundary).
    pub boundary: AxisSegment,
}

/// The database D, symmetric in its pair.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NegativeExperiences {
    entries: BTreeMap<(PartitionId, PartitionId), AxisSegment>,
    /// Per partition, the partners it has entries with (for fast remapping).
    partners: BTreeMap<PartitionId, BTreeSet<PartitionId>>,
}

fn key(a: PartitionId, b: PartitionId) -> (PartitionId, PartitionId) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

impl NegativeExperiences {
    /// An empty database.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records (a, b, false) along `boundary`; an existing entry of the pair
    /// grows to cover both segments (they lie on the pair's one shared boundary).
    pub fn insert(&mut self, a: PartitionId, b: PartitionId, boundary: AxisSegment) {
        if a == b {
            return;
        }
        let k = key(a, b);
        let seg = match self.entries.get(&k) {
            Some(old) => old.hull(&boundary),
            None => boundary,
        };
        self.entries.insert(k, seg);
        self.partners.entry(a).or_default().insert(b);
        self.partners.entry(b).or_default().insert(a);
    }

    /// Whether the transition between `a` and `b` is forbidden.
    pub fn contains(&self, a: PartitionId, b: PartitionId) -> bool {
        self.entries.contains_key(&key(a, b))
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether D is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Every entry, ordered by pair.
    pub fn iter(&self) -> impl Iterator<Item = NegativeExperience> + '_ {
        self.entries
            .iter()
            .map(|(&(a, b), &boundary)| NegativeExperience { a, b, boundary })
    }

    /// The entries involving `id`, as (partner, segment), ordered by partner.
    pub fn involving(
        &self,
        id: PartitionId,
    ) -> impl Iterator<Item = (PartitionId, AxisSegment)> + '_ {
        self.partners
            .get(&id)
            .into_iter()
            .flatten()
            .filter_map(move |&p| self.entries.get(&key(id, p)).map(|&seg| (p, seg)))
    }

    /// Removes and returns every entry involving `id`, as (partner, segment).
    pub fn take_involving(&mut self, id: PartitionId) -> Vec<(PartitionId, AxisSegment)> {
        let Some(partners) = self.partners.remove(&id) else {
            return Vec::new();
        };
        let mut out = Vec::with_capacity(partners.len());
        for p in partners {
            if let Some(seg) = self.entries.remove(&key(id, p)) {
                out.push((p, seg));
            }
            if let Some(set) = self.partners.get_mut(&p) {
                set.remove(&id);
                if set.is_empty() {
                    self.partners.remove(&p);
                }
            }
        }
        out
    }

    /// Removes everything (before a full re-partitioning re-inserts it).
    pub fn take_all(&mut self) -> Vec<NegativeExperience> {
        let all = self.iter().collect();
        self.entries.clear();
        self.partners.clear();
        all
    }
}

impl FromIterator<NegativeExperience> for NegativeExperiences {
    fn from_iter<T: IntoIterator<Item = NegativeExperience>>(iter: T) -> Self {
        let mut d = NegativeExperiences::new();
        for e in iter {
            d.insert(e.a, e.b, e.boundary);
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::Orientation;

    fn seg(from: f64, to: f64) -> AxisSegment {
        AxisSegment {
            orientation: Orientation::Vertical,
            at: 1.0,
            from,
            to,
        }
    }

    #[test]
    fn symmetric_and_removable() {
        let mut d = NegativeExperiences::new();
        d.insert(PartitionId(3), PartitionId(1), seg(0.0, 1.0));
        d.insert(PartitionId(1), PartitionId(3), seg(1.0, 2.0));
        d.insert(PartitionId(1), PartitionId(4), seg(0.0, 1.0));
        assert!(d.contains(PartitionId(1), PartitionId(3)));
        assert!(d.contains(PartitionId(3), PartitionId(1)));
        assert_eq!(d.len(), 2);
        assert_eq!(d.iter().next().unwrap().boundary, seg(0.0, 2.0));
        let taken = d.take_involving(PartitionId(1));
        assert_eq!(taken.len(), 2);
        assert!(d.is_empty());
        assert!(d.take_involving(PartitionId(4)).is_empty());
    }
}
