//! The exploration utility (paper §III-D): counter-based exploration with
//! decay, as the explore actor's core ([`crate::explore::Explorer`]) uses it. On
//! every target selection each counter decays, c(p) ← λ·c(p); the utility
//! is U_e(p) = 1/c(p), or K if c(p) = 0; the target is argmax U_e. The
//! paper leaves ties open; the explore actor breaks them by what the trip
//! will visit ([`ExplorationUtility::select_target_by`],
//! [`ExplorationUtility::visit_gain`]), then by the smallest id. U_m is
//! the mean utility, the paper's Fig. 14 measure; it is taken over the
//! free partitions, the only ones the robot can visit (the occupied ones
//! would sit at K for ever). Visits are counted on the partitioning
//! ([`Partitioning::record_visit`]) so that counters follow splits and
//! merges. A uniformly random choice is the Fig. 14 baseline.

use rand::Rng;

use super::partition::{Label, PartitionId, Partitioning};

/// The exploration utility's constants, and its target selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExplorationUtility {
    /// Decay λ ≤ 1.
    pub lambda: f64,
    /// Utility of a partition never visited, K > 1.
    pub k: f64,
}

/// A target choice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// The partition to explore next.
    pub target: PartitionId,
    /// U_e of the target at selection.
    pub utility: f64,
    /// U_m after the decay, over the free partitions.
    pub mean_utility: f64,
}

impl ExplorationUtility {
    /// From an `[explore]` config section.
    pub fn from_config(c: &cogmap_config::schema::ExploreSection) -> Self {
        ExplorationUtility {
            lambda: c.lambda,
            k: c.k,
        }
    }

    /// U_e of a counter.
    ///
    /// The paper's 1/c(p) is capped at K (the documented rule for the
    /// anomaly of unbounded decay): as its counter decays a visited
    /// partition's utility recovers up to that of a never-visited one, never
    /// beyond — an old visit comes to count as no visit, not as less than
    /// none. So a partition passed over for many selections does not outrank
    /// unvisited ones, and U_e and U_m stay within (0, K] for ever (the
    /// uncapped 1/c grew without bound as λ^n, up to inf).
    pub fn utility(&self, visits: f64) -> f64 {
        if visits > 0.0 {
            (1.0 / visits).min(self.k)
        } else {
            self.k
        }
    }

    /// U_m: the mean U_e over the free partitions (None while there are none).
    pub fn mean_utility(&self, p: &Partitioning) -> Option<f64> {
        let (sum, n) = p.free_partitions().fold((0.0, 0usize), |(s, n), q| {
            (s + self.utility(q.visits), n + 1)
        });
        (n > 0).then(|| sum / n as f64)
    }

    /// Decays every counter and picks the free partition of highest utility
    /// among those `eligible` accepts (e.g. reachable on the graph); ties
    /// go to the smallest id.
    pub fn select_target(
        &self,
        p: &mut Partitioning,
        eligible: &dyn Fn(PartitionId) -> bool,
    ) -> Option<Selection> {
        self.select_target_by(p, eligible, &|_, _| 0.0)
    }

    /// As [`ExplorationUtility::select_target`], with ties of utility
    /// broken by `gain` (evaluated on the decayed counters; the highest
    /// wins, then the smallest id). The paper's argmax leaves ties open,
    /// and they are the rule, not the exception: every partition never
    /// visited, and every one whose visit has decayed below 1/K, is at K.
    pub fn select_target_by(
        &self,
        p: &mut Partitioning,
        eligible: &dyn Fn(PartitionId) -> bool,
        gain: &dyn Fn(&Partitioning, PartitionId) -> f64,
    ) -> Option<Selection> {
        p.decay_visits(self.lambda);
        let best_utility = p
            .free_partitions()
            .filter(|q| eligible(q.id))
            .map(|q| self.utility(q.visits))
            .reduce(f64::max)?;
        let tied: Vec<PartitionId> = p
            .free_partitions()
            .filter(|q| eligible(q.id) && self.utility(q.visits) == best_utility)
            .map(|q| q.id)
            .collect();
        let target = match tied.as_slice() {
            [only] => *only,
            _ => {
                let mut best: Option<(PartitionId, f64)> = None;
                for &id in &tied {
                    let g = gain(p, id);
                    if best.is_none_or(|(_, bg)| g > bg) {
                        best = Some((id, g));
                    }
                }
                best?.0
            }
        };
        Some(Selection {
            target,
            utility: best_utility,
            mean_utility: self.mean_utility(p)?,
        })
    }

    /// What one visit to each partition of `path` lowers the sum of
    /// utilities by (the visits a trip along it will count).
    pub fn visit_gain(&self, p: &Partitioning, path: &[PartitionId]) -> f64 {
        path.iter()
            .filter_map(|&id| p.get(id))
            .map(|q| self.utility(q.visits) - self.utility(q.visits + 1.0))
            .sum()
    }

    /// The random-walk baseline: decays the counters the same way (so U_m
    /// stays comparable) and picks an eligible free partition uniformly.
    pub fn select_random<R: Rng + ?Sized>(
        &self,
        p: &mut Partitioning,
        eligible: &dyn Fn(PartitionId) -> bool,
        rng: &mut R,
    ) -> Option<Selection> {
        p.decay_visits(self.lambda);
        let ids: Vec<(PartitionId, f64)> = p
            .partitions()
            .filter(|q| q.label == Label::Free && eligible(q.id))
            .map(|q| (q.id, q.visits))
            .collect();
        if ids.is_empty() {
            return None;
        }
        let (target, visits) = ids[rng.random_range(0..ids.len())];
        Some(Selection {
            target,
            utility: self.utility(visits),
            mean_utility: self.mean_utility(p)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn room() -> Partitioning {
        crate::map::fixtures::room()
    }

    /// The room, its free partitions' ids in order, and the utility with
    /// these constants.
    fn room_with(lambda: f64, k: f64) -> (Partitioning, Vec<PartitionId>, ExplorationUtility) {
        let p = room();
        let free = p.free_partitions().map(|q| q.id).collect();
        (p, free, ExplorationUtility { lambda, k })
    }

    #[test]
    fn utilities_stay_within_k_after_a_million_selections() {
        let (mut p, free, ex) = room_with(0.9, 2.0);
        // Visit one partition once, then select a million times without
        // visiting: its 1/c would reach 0.9^-1e6 (inf) uncapped.
        p.record_visit(free[0]).unwrap();
        let mut last = None;
        for _ in 0..1_000_000 {
            last = ex.select_target(&mut p, &|_| true);
            let s = last.expect("a target");
            assert!(s.utility.is_finite() && s.utility > 0.0 && s.utility <= 2.0);
            assert!(s.mean_utility.is_finite() && s.mean_utility <= 2.0);
        }
        assert_eq!(last.map(|s| s.utility), Some(2.0));
        // Visited and passed over for 14 selections (λ = 0.95): 1/c would
        // be 2.05 > K; capped, it ties with the never-visited partitions and
        // the smallest id among them wins, not it for being "more unknown".
        let mut p = room();
        let ex = ExplorationUtility {
            lambda: 0.95,
            k: 2.0,
        };
        let last_id = *free.last().expect("free");
        p.record_visit(last_id).unwrap();
        for _ in 0..14 {
            ex.select_target(&mut p, &|id| id == last_id);
        }
        assert_eq!(ex.utility(p.get(last_id).unwrap().visits), 2.0);
        let s = ex.select_target(&mut p, &|_| true).expect("a target");
        assert_eq!(s.target, free[0]);
    }

    #[test]
    fn decay_utilities_and_argmax() {
        let (mut p, free, ex) = room_with(0.5, 10.0);
        assert_eq!(free.len(), 4);
        // All unvisited: utility K, the smallest id wins, U_m = K.
        let s = ex.select_target(&mut p, &|_| true).unwrap();
        assert_eq!(s.target, free[0]);
        assert_eq!((s.utility, s.mean_utility), (10.0, 10.0));
        for &id in &free[..3] {
            p.record_visit(id).unwrap();
        }
        p.record_visit(free[0]).unwrap();
        // Counters 2,1,1,0 → after decay 1, 0.5, 0.5, 0 → U = 1, 2, 2, 10.
        let s = ex.select_target(&mut p, &|_| true).unwrap();
        assert_eq!(s.target, free[3]);
        assert!((s.mean_utility - 15.0 / 4.0).abs() < 1e-12);
        assert_eq!(p.get(free[0]).unwrap().visits, 1.0);
        // With the unvisited one excluded, the least recently/least often visited wins.
        let s = ex.select_target(&mut p, &|id| id != free[3]).unwrap();
        assert_eq!(s.target, free[1]);
        assert_eq!(s.utility, 4.0);
    }

    #[test]
    fn ties_of_utility_go_to_the_highest_gain_then_the_smallest_id() {
        let (mut p, free, ex) = room_with(0.9, 2.0);
        assert_eq!(free.len(), 4);
        // Every one at K: the gain decides.
        let favour = |id: PartitionId, g: f64| {
            move |_: &Partitioning, q: PartitionId| {
                if q == id {
                    g
                } else {
                    0.0
                }
            }
        };
        let s = ex
            .select_target_by(&mut p.clone(), &|_| true, &favour(free[2], 1.0))
            .expect("a target");
        assert_eq!((s.target, s.utility), (free[2], 2.0));
        // Equal gains: the smallest id.
        let s = ex
            .select_target_by(&mut p.clone(), &|_| true, &|_, _| 1.0)
            .expect("a target");
        assert_eq!(s.target, free[0]);
        // No gain makes up for a lower utility: three visited, the fourth
        // (at K) wins over a visited one however much its trip would gain.
        for &id in &free[..3] {
            p.record_visit(id).unwrap();
        }
        let s = ex
            .select_target_by(&mut p, &|_| true, &favour(free[0], 100.0))
            .expect("a target");
        assert_eq!(s.target, free[3]);
        assert_eq!(s.utility, 2.0);
    }

    #[test]
    fn a_visit_gains_the_fall_of_the_utility_it_causes() {
        let (mut p, free, ex) = room_with(0.5, 2.0);
        p.record_visit(free[1]).unwrap();
        // Never visited: K → 1. Visited once: 1 → 1/2.
        assert_eq!(ex.visit_gain(&p, &[free[0]]), 1.0);
        assert_eq!(ex.visit_gain(&p, &[free[1]]), 0.5);
        assert_eq!(ex.visit_gain(&p, &[free[0], free[1]]), 1.5);
        assert_eq!(ex.visit_gain(&p, &[]), 0.0);
    }

    #[test]
    fn random_choice_is_seeded() {
        let ex = ExplorationUtility {
            lambda: 1.0,
            k: 2.0,
        };
        let picks = |seed| {
            let mut p = room();
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            (0..8)
                .map(|_| {
                    ex.select_random(&mut p, &|_| true, &mut rng)
                        .unwrap()
                        .target
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(picks(3), picks(3));
        let all: std::collections::BTreeSet<_> = picks(3).into_iter().collect();
        assert!(all.len() > 1);
    }
}
