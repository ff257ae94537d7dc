//! The variable-resolution partitioning P (paper §III-C): axis-aligned
//! rectangles labelled free or occupied that tile a universe.
//!
//! The universe starts empty. Inserting an obstacle outline grows it to take
//! the obstacle in (the new area is free until proven otherwise); inserting
//! an *enclosure* (an outline around the robot: a room's walls) makes the
//! universe that outline's bounding box and everything outside the outline
//! occupied. Insertion follows the paper: every free partition the outline
//! cuts is split along the outline, and each corner of the outline inside it
//! is connected to the closest perpendicular edge (a wall of the partition,
//! the outline, or an earlier cut), which always leaves rectangles. One
//! refinement of the paper's rule: when one of the corner's two possible
//! cuts ends on another corner it settles too (a chord), that cut is taken
//! even if longer — it saves a partition (P/p_min on the built-in worlds
//! drops from up to 1.32 to at most 1.07). The
//! pieces are labelled, D records the obstacle's transitions to its
//! neighbours, and redundant partitions (same label, union a rectangle,
//! and for free ones a transition not forbidden in D) are merged over all of P.
//!
//! The paper's rule depends on the order the obstacles are met in (up to
//! 1.64·p_min over random orders of the built-in worlds). The `local`
//! strategy (the default) then re-partitions the region the insertion
//! touched — its partitions plus two rings of neighbours, at most 48 —
//! into the fewest rectangles its walls allow (the region's outline, label
//! boundaries, and D's boundaries between free partitions, so a failed
//! crossing stays where it was recorded), whenever that saves a partition;
//! a saving round starts another around the reshaped pieces. A region
//! that saves nothing is left exactly as it was. `minimal` does the same
//! over all of P.
//!
//! **Identities and visit counters** (the documented rule):
//! - `paper`, split: the largest piece keeps the id (ties: the first piece
//!   in row-major order from the lower left), the others get new ids; every
//!   piece inherits the counter (the robot visited that whole area);
//! - `paper`, merge: the larger partition's id survives (ties: the smaller
//!   id); the counter is the area-weighted mean of the two;
//! - `local` and `minimal`: settled once per insertion between P before and
//!   after it. Every partition the insertion produced or changed takes the
//!   id of the pre-insertion partition it overlaps most (greedy, largest
//!   overlap first, ties to the smaller old id, each old id used once; one
//!   that gets none has a fresh id) and the area-weighted mean of the
//!   pre-insertion counters under it (area the universe gained counts 0;
//!   inside a single old partition, exactly its counter — the split rule;
//!   over several, the merge rule). So an id never moves to where it was
//!   not, a partition left as it was keeps id and counter, and Σ c·A is
//!   conserved while the universe stays put.
//!
//! **D** follows geometry, not ids: an entry keeps the boundary segment
//! where the transition failed; when partitions change, it is carried to
//! every pair of new partitions on the two sides of that segment whose
//! shared boundary overlaps it (clipped to the overlap), and a renaming
//! only relabels its pair.
//!
//! Merging only after an update is equivalent to a pass over all of P: P
//! had no redundant pair before, so every redundant pair involves a
//! partition created by this update (a worklist of them is enough).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;

use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::Rect;
use serde::{Deserialize, Serialize};

use super::geom::{shared_boundary, union_is_rect, AxisSegment, Orientation, RectilinearPolygon};
use super::grid::{coord_index, sorted_unique, CellGrid};
use super::negative::NegativeExperiences;
use super::{minimal, MapError};

/// Rings of neighbours around the touched partitions that the `local`
/// strategy re-partitions with them.
const LOCAL_RINGS: usize = 2;
/// Rounds of `local` re-partitioning one update may take.
const LOCAL_ROUNDS: usize = 8;
/// Rings stop growing once the region holds this many partitions (the
/// grid of a region of n partitions has up to (2n)² cells).
const LOCAL_MAX_REGION: usize = 48;

/// A partition's stable identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PartitionId(pub u64);

impl fmt::Display for PartitionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "p{}", self.0)
    }
}

/// What a partition models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Label {
    /// The robot can move there: a node of the graph.
    Free,
    /// An obstacle (or the outside of the room).
    Occupied,
}

/// One rectangle of P.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    /// Stable identity (see the module's rule), what D and the explorer refer to.
    pub id: PartitionId,
    /// The area it models.
    pub rect: Rect,
    /// Free or occupied.
    pub label: Label,
    /// The explorer's visit counter c(p) (decayed, so fractional).
    pub visits: f64,
}

/// Which side of an outline is solid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryKind {
    /// The inside is solid: an obstacle the robot went around.
    Obstacle,
    /// The outside is solid: the walls of the room the robot is in.
    Enclosure,
}

impl BoundaryKind {
    /// An outline that encloses the robot is the room's walls.
    pub fn classify(outline: &RectilinearPolygon, robot: (f64, f64)) -> BoundaryKind {
        if outline.contains(robot.0, robot.1) {
            BoundaryKind::Enclosure
        } else {
            BoundaryKind::Obstacle
        }
    }
}

/// The least fraction of the known free area a new enclosure must have
/// inside it once the map is enclosed: walls traced again after some drift
/// keep nearly all of it; a region traced from inside keeps a part.
pub const ENCLOSED_FREE_FRACTION: f64 = 0.9;

/// Parameters of the partitioning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartitionParams {
    /// The paper's rule or the `minimal` re-partitioning.
    pub strategy: PartitionStrategy,
    /// Margin around an obstacle when the universe grows to take it in
    /// (free), and around the walls once they are modelled (occupied: the
    /// walls' thickness), metres.
    pub universe_margin: f64,
}

impl PartitionParams {
    /// From a `[map]` config section.
    pub fn from_config(c: &cogmap_config::schema::MapSection) -> Self {
        PartitionParams {
            strategy: c.strategy,
            universe_margin: c.universe_margin,
        }
    }
}

impl Default for PartitionParams {
    fn default() -> Self {
        PartitionParams::from_config(&cogmap_config::schema::MapSection::default())
    }
}

/// What an insertion changed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InsertReport {
    /// Partitions labelled occupied by this outline (before merging).
    pub obstacle_pieces: usize,
    /// Partitions split.
    pub splits: usize,
    /// Merges of redundant partitions.
    pub merges: usize,
    /// Partitions saved by re-partitioning afterwards (`local`, `minimal`).
    pub saved: usize,
}

/// Lookup of partitions by the coordinate of each of their four edges, so
/// neighbours and merge partners are found without scanning all of P.
#[derive(Debug, Clone, Default)]
struct EdgeIndex {
    by_x0: HashMap<u64, Vec<PartitionId>>,
    by_x1: HashMap<u64, Vec<PartitionId>>,
    by_y0: HashMap<u64, Vec<PartitionId>>,
    by_y1: HashMap<u64, Vec<PartitionId>>,
}

fn bits(v: f64) -> u64 {
    // +0.0 and −0.0 must meet.
    (v + 0.0).to_bits()
}

impl EdgeIndex {
    fn add(&mut self, id: PartitionId, r: &Rect) {
        self.by_x0.entry(bits(r.x0)).or_default().push(id);
        self.by_x1.entry(bits(r.x1)).or_default().push(id);
        self.by_y0.entry(bits(r.y0)).or_default().push(id);
        self.by_y1.entry(bits(r.y1)).or_default().push(id);
    }

    fn remove(&mut self, id: PartitionId, r: &Rect) {
        for (map, v) in [
            (&mut self.by_x0, r.x0),
            (&mut self.by_x1, r.x1),
            (&mut self.by_y0, r.y0),
            (&mut self.by_y1, r.y1),
        ] {
            if let Some(list) = map.get_mut(&bits(v)) {
                list.retain(|&x| x != id);
                if list.is_empty() {
                    map.remove(&bits(v));
                }
            }
        }
    }
}

/// The partitioning P with its database D of negative experiences.
#[derive(Debug, Clone)]
pub struct Partitioning {
    params: PartitionParams,
    universe: Option<Rect>,
    /// Set once an enclosure fixed the universe: it no longer grows.
    enclosed: bool,
    /// The enclosure's bounding box (the walls' inner faces) once enclosed.
    /// The universe extends `universe_margin` beyond it, occupied: the
    /// walls' own thickness, which the robot cannot see but which is
    /// obstacle, as in the paper's maps (Fig. 8: walls drawn as
    /// rectangles); without it the corridor's 0.1 m walls were 8 % of its
    /// area covered by no partition, all of it counted in e.
    walls: Option<Rect>,
    parts: BTreeMap<PartitionId, Partition>,
    next_id: u64,
    negative: NegativeExperiences,
    index: EdgeIndex,
    /// While an insertion runs under `local` or `minimal`: every partition
    /// it removed or changed, as it was before (see [`Journal`]).
    journal: Option<Journal>,
}

/// The partitions an insertion touched, as they were before it, so that
/// identities and counters can be settled against them at its end rather
/// than through the split/merge/re-partition steps in between.
#[derive(Debug, Clone)]
struct Journal {
    /// `next_id` when the insertion began: ids from here on are its own.
    start_next: u64,
    /// The pre-insertion state of each partition removed or changed.
    before: BTreeMap<PartitionId, Partition>,
}

impl Partitioning {
    /// An empty partitioning (P = ∅).
    pub fn new(params: PartitionParams) -> Self {
        Partitioning {
            params,
            universe: None,
            enclosed: false,
            walls: None,
            parts: BTreeMap::new(),
            next_id: 0,
            negative: NegativeExperiences::new(),
            index: EdgeIndex::default(),
            journal: None,
        }
    }

    /// Rebuilds a partitioning from persisted parts (see [`super::MapState`]).
    /// Checks that ids are unique and below `next_id`, rectangles are finite
    /// with positive area and do not overlap, and that they tile the universe
    /// (each inside it, their areas summing to its area): a state that breaks
    /// the tiling would break every later split, merge and evaluation.
    pub fn from_parts(
        params: PartitionParams,
        universe: Option<Rect>,
        enclosed: bool,
        walls: Option<Rect>,
        partitions: Vec<Partition>,
        next_id: u64,
        negative: NegativeExperiences,
    ) -> Result<Self, MapError> {
        if !params.universe_margin.is_finite() || params.universe_margin < 0.0 {
            return Err(MapError::State(format!(
                "universe margin {} is not a finite non-negative number",
                params.universe_margin
            )));
        }
        let universe_area = match universe {
            None if partitions.is_empty() => 0.0,
            None => {
                return Err(MapError::State(
                    "partitions without a universe to tile".into(),
                ))
            }
            Some(u) => {
                let finite = [u.x0, u.y0, u.x1, u.y1].iter().all(|v| v.is_finite());
                if !finite || u.x0 >= u.x1 || u.y0 >= u.y1 || !u.area().is_finite() {
                    return Err(MapError::State(format!("bad universe {u:?}")));
                }
                u.area()
            }
        };
        let mut p = Partitioning::new(params);
        p.universe = universe;
        p.enclosed = enclosed;
        // A state written before the walls were kept apart: its universe
        // was the enclosure's bounding box.
        p.walls = if enclosed { walls.or(universe) } else { None };
        if let (Some(w), Some(u)) = (p.walls, universe) {
            if !u.contains_rect(&w) {
                return Err(MapError::State(format!(
                    "walls {w:?} are not inside the universe {u:?}"
                )));
            }
        }
        p.next_id = next_id;
        for part in partitions {
            let r = part.rect;
            let finite = [r.x0, r.y0, r.x1, r.y1].iter().all(|v| v.is_finite());
            if !finite || r.x0 >= r.x1 || r.y0 >= r.y1 {
                return Err(MapError::State(format!(
                    "partition {} has a bad rectangle {r:?}",
                    part.id
                )));
            }
            if part.id.0 >= next_id {
                return Err(MapError::State(format!(
                    "partition {} is not below next_id {next_id}",
                    part.id
                )));
            }
            if !part.visits.is_finite() || part.visits < 0.0 {
                return Err(MapError::State(format!(
                    "partition {} has a bad visit counter",
                    part.id
                )));
            }
            if p.parts.contains_key(&part.id) {
                return Err(MapError::State(format!(
                    "partition {} appears twice",
                    part.id
                )));
            }
            if let Some(u) = universe {
                if !u.contains_rect(&r) {
                    return Err(MapError::State(format!(
                        "partition {} {r:?} reaches outside the universe {u:?}",
                        part.id
                    )));
                }
            }
            p.insert_part(part);
        }
        // Overlaps: sweep in x so that only partitions whose x-ranges meet are compared.
        let mut by_x0: Vec<&Partition> = p.parts.values().collect();
        by_x0.sort_by(|a, b| a.rect.x0.total_cmp(&b.rect.x0));
        for (i, a) in by_x0.iter().enumerate() {
            let overlapping = by_x0[i + 1..]
                .iter()
                .take_while(|b| b.rect.x0 < a.rect.x1)
                .find(|b| a.rect.overlaps(&b.rect));
            if let Some(b) = overlapping {
                return Err(MapError::State(format!(
                    "partitions {} and {} overlap",
                    a.id, b.id
                )));
            }
        }
        // Inside the universe and not overlapping: they tile it iff the areas add up.
        let covered: f64 = p.parts.values().map(|part| part.rect.area()).sum();
        if (covered - universe_area).abs() > 1e-9 * universe_area.max(1.0) {
            return Err(MapError::State(format!(
                "the partitions cover {covered} m² of a universe of {universe_area} m²"
            )));
        }
        p.negative = negative;
        Ok(p)
    }

    /// The parameters.
    pub fn params(&self) -> PartitionParams {
        self.params
    }

    /// The tiled universe (None while P = ∅).
    pub fn universe(&self) -> Option<Rect> {
        self.universe
    }

    /// Whether an enclosure fixed the universe.
    pub fn is_enclosed(&self) -> bool {
        self.enclosed
    }

    /// The modelled walls' inner faces (the enclosure's bounding box), once
    /// enclosed: the universe is this rectangle grown by the universe
    /// margin, the ring between them occupied.
    pub fn walls(&self) -> Option<Rect> {
        self.walls.filter(|_| self.enclosed)
    }

    /// The next id to be given out.
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Number of partitions P.
    pub fn len(&self) -> usize {
        self.parts.len()
    }

    /// Whether P = ∅.
    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }

    /// Every partition, by id.
    pub fn partitions(&self) -> impl Iterator<Item = &Partition> + '_ {
        self.parts.values()
    }

    /// The free partitions, by id.
    pub fn free_partitions(&self) -> impl Iterator<Item = &Partition> + '_ {
        self.parts.values().filter(|p| p.label == Label::Free)
    }

    /// One partition.
    pub fn get(&self, id: PartitionId) -> Option<&Partition> {
        self.parts.get(&id)
    }

    /// The partition holding a point (on a shared edge: the free one, then the smaller id).
    pub fn partition_at(&self, x: f64, y: f64) -> Option<&Partition> {
        let mut best: Option<&Partition> = None;
        for p in self.parts.values().filter(|p| p.rect.contains(x, y)) {
            if best.is_none_or(|b| b.label == Label::Occupied && p.label == Label::Free) {
                best = Some(p);
            }
        }
        best
    }

    /// The database D.
    pub fn negative(&self) -> &NegativeExperiences {
        &self.negative
    }

    /// The partitions sharing a boundary segment with `id`, with that
    /// segment, ordered by id.
    pub fn neighbours(&self, id: PartitionId) -> Vec<(PartitionId, AxisSegment)> {
        let Some(p) = self.parts.get(&id) else {
            return Vec::new();
        };
        let r = p.rect;
        let mut out = Vec::new();
        for list in [
            self.index.by_x0.get(&bits(r.x1)),
            self.index.by_x1.get(&bits(r.x0)),
            self.index.by_y0.get(&bits(r.y1)),
            self.index.by_y1.get(&bits(r.y0)),
        ]
        .into_iter()
        .flatten()
        {
            for &q in list {
                if let Some(seg) = shared_boundary(&r, &self.parts[&q].rect) {
                    out.push((q, seg));
                }
            }
        }
        out.sort_by_key(|(q, _)| *q);
        out.dedup_by_key(|(q, _)| *q);
        out
    }

    /// Counts a visit of partition `id` (c(p) += 1).
    pub fn record_visit(&mut self, id: PartitionId) -> Result<(), MapError> {
        let p = self
            .parts
            .get_mut(&id)
            .ok_or(MapError::UnknownPartition(id))?;
        p.visits += 1.0;
        Ok(())
    }

    /// Multiplies every visit counter by `lambda` (c(p) ← λ·c(p)).
    pub fn decay_visits(&mut self, lambda: f64) {
        for p in self.parts.values_mut() {
            p.visits *= lambda;
        }
    }

    /// Records that the robot failed to cross from `a` to `b`: (a, b, false)
    /// along their shared boundary. They must be adjacent.
    pub fn record_failed_crossing(
        &mut self,
        a: PartitionId,
        b: PartitionId,
    ) -> Result<(), MapError> {
        let ra = self
            .parts
            .get(&a)
            .ok_or(MapError::UnknownPartition(a))?
            .rect;
        let rb = self
            .parts
            .get(&b)
            .ok_or(MapError::UnknownPartition(b))?
            .rect;
        let seg = shared_boundary(&ra, &rb).ok_or(MapError::NotAdjacent(a, b))?;
        self.negative.insert(a, b, seg);
        Ok(())
    }

    fn fresh_id(&mut self) -> PartitionId {
        let id = PartitionId(self.next_id);
        self.next_id += 1;
        id
    }

    fn insert_part(&mut self, p: Partition) {
        self.index.add(p.id, &p.rect);
        self.parts.insert(p.id, p);
    }

    fn remove_part(&mut self, id: PartitionId) -> Option<Partition> {
        let p = self.parts.remove(&id)?;
        self.index.remove(id, &p.rect);
        if let Some(j) = &mut self.journal {
            if id.0 < j.start_next {
                j.before.entry(id).or_insert(p);
            }
        }
        Some(p)
    }

    fn add_free(&mut self, rect: Rect) -> PartitionId {
        let id = self.fresh_id();
        self.insert_part(Partition {
            id,
            rect,
            label: Label::Free,
            visits: 0.0,
        });
        id
    }

    /// Carries D's entries of a partition that no longer exists as it was
    /// over to the partitions that now cover it.
    fn remap_negative(&mut self, old: PartitionId, replacements: &[PartitionId]) {
        for (other, seg) in self.negative.take_involving(old) {
            let Some(ro) = self.parts.get(&other).map(|p| p.rect) else {
                continue;
            };
            for &new in replacements {
                if new == other {
                    continue;
                }
                let Some(rn) = self.parts.get(&new).map(|p| p.rect) else {
                    continue;
                };
                if let Some(ov) = shared_boundary(&rn, &ro).and_then(|s| s.overlap(&seg)) {
                    self.negative.insert(new, other, ov);
                }
            }
        }
    }

    /// Grows the universe to `target` (which holds it): the new area is free.
    fn grow_universe(&mut self, target: Rect, changed: &mut BTreeSet<PartitionId>) {
        let Some(u) = self.universe else {
            changed.insert(self.add_free(target));
            self.universe = Some(target);
            return;
        };
        let strips = [
            Rect {
                x0: target.x0,
                y0: target.y0,
                x1: u.x0,
                y1: target.y1,
            },
            Rect {
                x0: u.x1,
                y0: target.y0,
                x1: target.x1,
                y1: target.y1,
            },
            Rect {
                x0: u.x0,
                y0: target.y0,
                x1: u.x1,
                y1: u.y0,
            },
            Rect {
                x0: u.x0,
                y0: u.y1,
                x1: u.x1,
                y1: target.y1,
            },
        ];
        for s in strips {
            if s.x0 < s.x1 && s.y0 < s.y1 {
                changed.insert(self.add_free(s));
            }
        }
        self.universe = Some(target);
    }

    /// Shrinks the universe to `bounds`: partitions outside are dropped,
    /// those across are clipped (keeping id, label and counter).
    fn clip_universe(&mut self, bounds: Rect, changed: &mut BTreeSet<PartitionId>) {
        let ids: Vec<PartitionId> = self
            .parts
            .values()
            .filter(|p| !bounds.contains_rect(&p.rect))
            .map(|p| p.id)
            .collect();
        for id in ids {
            let Some(mut p) = self.remove_part(id) else {
                continue;
            };
            match p.rect.intersection(&bounds) {
                Some(r) => {
                    p.rect = r;
                    self.insert_part(p);
                    self.remap_negative(id, &[id]);
                    changed.insert(id);
                }
                None => {
                    self.remap_negative(id, &[]);
                }
            }
        }
        self.universe = Some(bounds);
    }

    /// Once the walls are modelled, another enclosure is only the walls
    /// traced again (after drift, or better): it must have nearly all the
    /// free space already known inside it ([`ENCLOSED_FREE_FRACTION`]).
    /// An outline the robot traced around itself inside the walls (a room
    /// whose doorway it passed by, a loop of obstacles) would otherwise
    /// clip the universe to it and turn the rest of the map solid.
    fn check_encloses_known_free_space(
        &self,
        outline: &RectilinearPolygon,
    ) -> Result<(), MapError> {
        match self.free_fraction_inside(outline) {
            Some(inside) if inside < ENCLOSED_FREE_FRACTION => {
                Err(MapError::EnclosureInsideWalls {
                    inside_percent: (100.0 * inside).round(),
                })
            }
            _ => Ok(()),
        }
    }

    /// The fraction of the map's free area that lies inside `outline`;
    /// `None` while the map has no free area.
    pub fn free_fraction_inside(&self, outline: &RectilinearPolygon) -> Option<f64> {
        let (mut total, mut inside) = (0.0, 0.0);
        for q in self.parts.values().filter(|q| q.label == Label::Free) {
            total += q.rect.area();
            inside += match split_by_outline(&q.rect, outline, BoundaryKind::Obstacle) {
                None => 0.0,
                Some(pieces) => pieces
                    .iter()
                    .filter(|(_, solid)| *solid)
                    .map(|(r, _)| r.area())
                    .sum(),
            };
        }
        (total > 0.0).then(|| inside / total)
    }

    /// Inserts a modelled outline: the learner's and `cogmap ideal`'s one
    /// code path (paper §III-C: split, label, update D, merge). Errors with
    /// [`MapError::BadPolygon`] if the outline encloses no area; P is then
    /// unchanged.
    pub fn insert_obstacle(
        &mut self,
        outline: &RectilinearPolygon,
        kind: BoundaryKind,
    ) -> Result<InsertReport, MapError> {
        if outline.signed_area() == 0.0 {
            // A figure-of-eight whose lobes cancel: no inside to label.
            return Err(MapError::BadPolygon("the outline encloses no area".into()));
        }
        let bbox = outline.bounds();
        if kind == BoundaryKind::Enclosure && self.enclosed {
            self.check_encloses_known_free_space(outline)?;
        }
        if self.params.strategy != PartitionStrategy::Paper {
            self.journal = Some(Journal {
                start_next: self.next_id,
                before: BTreeMap::new(),
            });
        }
        let mut changed = BTreeSet::new();
        // The bounding box and the universe margin round it: free round an
        // obstacle, occupied round the walls.
        let m = self.params.universe_margin;
        let grown = Rect {
            x0: bbox.x0 - m,
            y0: bbox.y0 - m,
            x1: bbox.x1 + m,
            y1: bbox.y1 + m,
        };
        match kind {
            BoundaryKind::Obstacle => match self.universe {
                None => self.grow_universe(grown, &mut changed),
                Some(u) if !self.enclosed && !u.contains_rect(&bbox) => {
                    self.grow_universe(u.union_bounds(&grown), &mut changed)
                }
                _ => {}
            },
            BoundaryKind::Enclosure => {
                match self.universe {
                    None => self.grow_universe(grown, &mut changed),
                    Some(u) if !u.contains_rect(&grown) => {
                        self.grow_universe(u.union_bounds(&grown), &mut changed)
                    }
                    _ => {}
                }
                if self.universe != Some(grown) {
                    self.clip_universe(grown, &mut changed);
                }
                self.enclosed = true;
                self.walls = Some(bbox);
            }
        }

        let mut report = InsertReport::default();
        let candidates: Vec<PartitionId> = self
            .parts
            .values()
            .filter(|p| {
                p.label == Label::Free
                    && (kind == BoundaryKind::Enclosure || p.rect.overlaps(&bbox))
            })
            .map(|p| p.id)
            .collect();
        let mut obstacle_pieces = Vec::new();
        for id in candidates {
            let q = self.parts[&id];
            let Some(pieces) = split_by_outline(&q.rect, outline, kind) else {
                continue;
            };
            self.remove_part(id);
            if pieces.len() == 1 {
                // Wholly solid: relabel in place.
                self.insert_part(Partition {
                    label: Label::Occupied,
                    ..q
                });
                self.remap_negative(id, &[id]);
                obstacle_pieces.push(id);
                changed.insert(id);
                continue;
            }
            report.splits += 1;
            let keeper = pieces.iter().enumerate().fold(0, |best, (k, p)| {
                if p.0.area() > pieces[best].0.area() {
                    k
                } else {
                    best
                }
            });
            let mut new_ids = Vec::with_capacity(pieces.len());
            for (k, (rect, solid)) in pieces.into_iter().enumerate() {
                let pid = if k == keeper { id } else { self.fresh_id() };
                let label = if solid { Label::Occupied } else { q.label };
                self.insert_part(Partition {
                    id: pid,
                    rect,
                    label,
                    visits: q.visits,
                });
                if solid {
                    obstacle_pieces.push(pid);
                }
                new_ids.push(pid);
                changed.insert(pid);
            }
            self.remap_negative(id, &new_ids);
        }
        report.obstacle_pieces = obstacle_pieces.len();

        // D: the transitions between the obstacle's partitions and their neighbours.
        let pieces: BTreeSet<PartitionId> = obstacle_pieces.iter().copied().collect();
        for &o in &obstacle_pieces {
            for (n, seg) in self.neighbours(o) {
                if !pieces.contains(&n) {
                    self.negative.insert(o, n, seg);
                }
            }
        }

        let mut touched = changed.clone();
        report.merges = self.merge_redundant(changed, &mut touched);
        let before = self.parts.len();
        match self.params.strategy {
            PartitionStrategy::Paper => {}
            PartitionStrategy::Minimal => self.repartition_minimal(),
            PartitionStrategy::Local => {
                self.repartition_local(touched);
            }
        }
        report.saved = before.saturating_sub(self.parts.len());
        if let Some(j) = self.journal.take() {
            self.settle_identities(j);
        }
        Ok(report)
    }

    /// The identity and counter rule of `local` and `minimal`, applied once
    /// per insertion between P before and after it: each partition the
    /// insertion produced or changed takes the id of the pre-insertion
    /// partition it overlaps most (greedy, largest overlap first, ties to
    /// the smaller old id, each old id used once; a piece that gets none
    /// keeps or gets a fresh id) and the area-weighted mean of the
    /// pre-insertion counters under it (area the universe gained counts 0;
    /// inside a single old partition, exactly its counter). D follows the
    /// renaming: its entries are by id, their segments do not move.
    fn settle_identities(&mut self, journal: Journal) {
        let Journal { start_next, before } = journal;
        if before.is_empty() {
            return;
        }
        // Produced or changed by this insertion: a fresh id, or an old one
        // that went through `remove_part`.
        // (Fresh ids are a range of the map: no scan of all of P.)
        let touched: Vec<Partition> = before
            .keys()
            .filter_map(|id| self.parts.get(id))
            .chain(self.parts.range(PartitionId(start_next)..).map(|(_, p)| p))
            .copied()
            .collect();
        let mut old: Vec<Partition> = before.into_values().collect();
        old.sort_by(|a, b| a.rect.x0.total_cmp(&b.rect.x0).then(a.id.cmp(&b.id)));
        // Overlaps, old partitions swept by x0.
        let mut pairs: Vec<(f64, PartitionId, usize)> = Vec::new();
        let mut visits = Vec::with_capacity(touched.len());
        for (f, p) in touched.iter().enumerate() {
            let end = old.partition_point(|o| o.rect.x0 < p.rect.x1);
            let mut weighted = 0.0;
            let mut under: Vec<&Partition> = Vec::new();
            for o in old[..end].iter().filter(|o| o.rect.x1 > p.rect.x0) {
                let Some(ov) = o.rect.intersection(&p.rect) else {
                    continue;
                };
                let a = ov.area();
                if a > 0.0 {
                    pairs.push((a, o.id, f));
                    weighted += o.visits * a;
                    under.push(o);
                }
            }
            visits.push(match under.as_slice() {
                [o] if o.rect.contains_rect(&p.rect) => o.visits,
                [] => p.visits,
                _ => weighted / p.rect.area(),
            });
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut assigned: Vec<Option<PartitionId>> = vec![None; touched.len()];
        let mut used = BTreeSet::new();
        for (_, id, f) in pairs {
            if assigned[f].is_none() && used.insert(id) {
                assigned[f] = Some(id);
            }
        }
        let mut rename: BTreeMap<PartitionId, PartitionId> = BTreeMap::new();
        for (f, p) in touched.iter().enumerate() {
            let id = match assigned[f] {
                Some(id) => id,
                None if p.id.0 >= start_next => p.id,
                None => self.fresh_id(),
            };
            if id != p.id {
                rename.insert(p.id, id);
            }
            if let Some(q) = self.parts.get_mut(&p.id) {
                q.visits = visits[f];
            }
        }
        if rename.is_empty() {
            return;
        }
        let mut entries = Vec::new();
        let mut moved = Vec::with_capacity(rename.len());
        for &from in rename.keys() {
            for (other, seg) in self.negative.take_involving(from) {
                entries.push((from, other, seg));
            }
            if let Some(p) = self.parts.remove(&from) {
                self.index.remove(from, &p.rect);
                moved.push(p);
            }
        }
        for mut p in moved {
            if let Some(&to) = rename.get(&p.id) {
                p.id = to;
            }
            self.insert_part(p);
        }
        let map = |id: PartitionId| rename.get(&id).copied().unwrap_or(id);
        for (a, b, seg) in entries {
            self.negative.insert(map(a), map(b), seg);
        }
    }

    /// A merge partner of `id`: same label, a whole common edge and, for
    /// free partitions, a transition not forbidden in D (a failed crossing
    /// means something unmodelled lies between them; between two occupied
    /// partitions D's entries are moot). Looks right, up, left, down.
    fn merge_partner(&self, id: PartitionId) -> Option<PartitionId> {
        let p = &self.parts[&id];
        let r = p.rect;
        for list in [
            self.index.by_x0.get(&bits(r.x1)),
            self.index.by_y0.get(&bits(r.y1)),
            self.index.by_x1.get(&bits(r.x0)),
            self.index.by_y1.get(&bits(r.y0)),
        ]
        .into_iter()
        .flatten()
        {
            let found = list.iter().copied().filter(|&q| {
                let o = &self.parts[&q];
                o.label == p.label
                    && union_is_rect(&r, &o.rect)
                    && !(p.label == Label::Free && self.negative.contains(id, q))
            });
            if let Some(q) = found.min() {
                return Some(q);
            }
        }
        None
    }

    /// Merges redundant partitions, starting from `worklist`; returns the
    /// count and adds every merged partition's id to `touched`.
    fn merge_redundant(
        &mut self,
        mut worklist: BTreeSet<PartitionId>,
        touched: &mut BTreeSet<PartitionId>,
    ) -> usize {
        let mut merges = 0;
        while let Some(id) = worklist.pop_first() {
            if !self.parts.contains_key(&id) {
                continue;
            }
            let Some(other) = self.merge_partner(id) else {
                continue;
            };
            let (Some(a), Some(b)) = (self.remove_part(id), self.remove_part(other)) else {
                continue;
            };
            let (aa, ab) = (a.rect.area(), b.rect.area());
            let keep = if aa > ab || (aa == ab && a.id < b.id) {
                a.id
            } else {
                b.id
            };
            let visits = (a.visits * aa + b.visits * ab) / (aa + ab);
            self.insert_part(Partition {
                id: keep,
                rect: a.rect.union_bounds(&b.rect),
                label: a.label,
                visits,
            });
            self.remap_negative(a.id, &[keep]);
            self.remap_negative(b.id, &[keep]);
            worklist.remove(&other);
            worklist.insert(keep);
            touched.insert(keep);
            merges += 1;
        }
        merges
    }

    /// The `local` strategy: rounds of [`Self::repartition_region`] over the
    /// partitions `seeds` touched by an update plus [`LOCAL_RINGS`] rings of
    /// their neighbours. A round that saves partitions seeds the next with
    /// the pieces whose rectangles are new (an improvement can open another
    /// next to it); a round that saves none ends it. Returns the partitions saved.
    fn repartition_local(&mut self, seeds: BTreeSet<PartitionId>) -> usize {
        let mut seeds: BTreeSet<PartitionId> = seeds
            .into_iter()
            .filter(|id| self.parts.contains_key(id))
            .collect();
        let mut saved = 0;
        for _ in 0..LOCAL_ROUNDS {
            if seeds.is_empty() {
                break;
            }
            let mut region = seeds.clone();
            let mut frontier = seeds;
            'rings: for _ in 0..LOCAL_RINGS {
                let mut next = BTreeSet::new();
                for &id in &frontier {
                    for (n, _) in self.neighbours(id) {
                        if region.len() >= LOCAL_MAX_REGION {
                            break 'rings;
                        }
                        if region.insert(n) {
                            next.insert(n);
                        }
                    }
                }
                frontier = next;
            }
            let before = self.parts.len();
            let Some(reshaped) = self.repartition_region(&region) else {
                break;
            };
            let mut touched = reshaped.iter().copied().collect::<BTreeSet<_>>();
            self.merge_redundant(touched.clone(), &mut touched);
            saved += before.saturating_sub(self.parts.len());
            seeds = touched
                .into_iter()
                .filter(|id| self.parts.contains_key(id))
                .collect();
        }
        saved
    }

    /// Re-partitions the union of the partitions `region` (any labels) into
    /// the fewest rectangles the walls allow — the region's outline, the
    /// boundaries between labels and D's boundaries between free partitions
    /// (a failed crossing stays where it was recorded) — if that saves at
    /// least one partition; otherwise P is left as it was, so a region that
    /// is already minimal keeps every rectangle and id. Identities, counters
    /// and D follow the module's rule. Returns the ids of the pieces whose
    /// rectangle is new (not an old partition's, unchanged), or `None`.
    fn repartition_region(&mut self, region: &BTreeSet<PartitionId>) -> Option<Vec<PartitionId>> {
        let members: Vec<Partition> = region
            .iter()
            .filter_map(|id| self.parts.get(id).copied())
            .collect();
        if members.len() < 2 {
            return None;
        }
        let index_of: BTreeMap<PartitionId, usize> =
            members.iter().enumerate().map(|(k, p)| (p.id, k)).collect();
        // D's boundaries between two free members: walls. Their ends need
        // not be partition corners (a failed crossing covers the boundary
        // as it was then), so they join the grid's coordinates.
        let mut d_walls = Vec::new();
        for p in members.iter().filter(|p| p.label == Label::Free) {
            for (q, seg) in self.negative.involving(p.id) {
                let Some(&kq) = index_of.get(&q) else {
                    continue;
                };
                let other = &members[kq];
                if q > p.id && other.label == Label::Free {
                    if let Some(s) =
                        shared_boundary(&p.rect, &other.rect).and_then(|b| b.overlap(&seg))
                    {
                        d_walls.push(s);
                    }
                }
            }
        }
        let mut xs: Vec<f64> = members
            .iter()
            .flat_map(|p| [p.rect.x0, p.rect.x1])
            .collect();
        let mut ys: Vec<f64> = members
            .iter()
            .flat_map(|p| [p.rect.y0, p.rect.y1])
            .collect();
        for s in &d_walls {
            match s.orientation {
                Orientation::Vertical => ys.extend([s.from, s.to]),
                Orientation::Horizontal => xs.extend([s.from, s.to]),
            }
        }
        let mut grid = CellGrid::new(sorted_unique(xs), sorted_unique(ys));
        // Cells of the grid's bounding box that no member covers belong to
        // partitions outside the region: walled on every side, so no face
        // or cut reaches them and they keep their partitions.
        const OUTSIDE: u32 = 2;
        let mut owner = vec![usize::MAX; grid.nx * grid.ny];
        let mut class = vec![OUTSIDE; grid.nx * grid.ny];
        for (k, p) in members.iter().enumerate() {
            let (Some(i0), Some(i1), Some(j0), Some(j1)) = (
                coord_index(&grid.xs, p.rect.x0),
                coord_index(&grid.xs, p.rect.x1),
                coord_index(&grid.ys, p.rect.y0),
                coord_index(&grid.ys, p.rect.y1),
            ) else {
                return None;
            };
            for j in j0..j1 {
                for i in i0..i1 {
                    let c = grid.cell(i, j);
                    owner[c] = k;
                    class[c] = match p.label {
                        Label::Free => 0,
                        Label::Occupied => 1,
                    };
                }
            }
        }
        grid.wall_between_classes(&class);
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                if class[grid.cell(i, j)] == OUTSIDE {
                    grid.set_vwall(i, j);
                    grid.set_vwall(i + 1, j);
                    grid.set_hwall(i, j);
                    grid.set_hwall(i, j + 1);
                }
            }
        }
        for s in &d_walls {
            wall_segment(&mut grid, s);
        }
        minimal::cut_optimally(&mut grid);
        let faces: Vec<(usize, usize, usize, usize)> = grid
            .face_rects()
            .into_iter()
            .filter(|&(i0, j0, _, _)| class[grid.cell(i0, j0)] != OUTSIDE)
            .collect();
        if faces.len() >= members.len() {
            return None;
        }

        // Overlaps between new rectangles and old partitions.
        let mut overlaps: Vec<(f64, usize, usize)> = Vec::new();
        let mut new_parts = Vec::with_capacity(faces.len());
        for (f, &(i0, j0, i1, j1)) in faces.iter().enumerate() {
            let rect = Rect {
                x0: grid.xs[i0],
                y0: grid.ys[j0],
                x1: grid.xs[i1],
                y1: grid.ys[j1],
            };
            let per_owner: Vec<(usize, f64)> = members
                .iter()
                .enumerate()
                .filter_map(|(k, m)| {
                    let a = m.rect.intersection(&rect)?.area();
                    (a > 0.0).then_some((k, a))
                })
                .collect();
            // Inside one old partition: its counter as it was (a split);
            // over several: their area-weighted mean (a merge). (Under
            // `local` and `minimal` the insertion's end settles counters
            // against P before it anyway.)
            let visits = match per_owner.as_slice() {
                [(k, _)] => members[*k].visits,
                _ => {
                    per_owner
                        .iter()
                        .map(|&(k, a)| members[k].visits * a)
                        .sum::<f64>()
                        / rect.area()
                }
            };
            let label = if class[grid.cell(i0, j0)] == 0 {
                Label::Free
            } else {
                Label::Occupied
            };
            new_parts.push((rect, label, visits));
            overlaps.extend(per_owner.into_iter().map(|(k, a)| (a, f, k)));
        }
        // Greedy, largest overlap first (ties: the smaller old id, then the
        // earlier piece), each old id used once.
        overlaps.sort_by(|a, b| {
            b.0.total_cmp(&a.0)
                .then(members[a.2].id.cmp(&members[b.2].id))
                .then(a.1.cmp(&b.1))
        });
        let mut assigned: Vec<Option<usize>> = vec![None; new_parts.len()];
        let mut used = vec![false; members.len()];
        for (_, f, k) in overlaps {
            if assigned[f].is_none() && !used[k] {
                assigned[f] = Some(k);
                used[k] = true;
            }
        }

        // D: every entry of a member, clipped to the boundary it was on.
        let mut entries: Vec<AxisSegment> = Vec::new();
        for p in &members {
            for (q, seg) in self.negative.take_involving(p.id) {
                let rq = match index_of.get(&q) {
                    Some(&kq) => members[kq].rect,
                    None => match self.parts.get(&q) {
                        Some(o) => o.rect,
                        None => continue,
                    },
                };
                if let Some(s) = shared_boundary(&p.rect, &rq).and_then(|b| b.overlap(&seg)) {
                    entries.push(s);
                }
            }
        }
        for p in &members {
            self.remove_part(p.id);
        }
        let mut reshaped = Vec::new();
        for (f, (rect, label, visits)) in new_parts.into_iter().enumerate() {
            let id = match assigned[f] {
                Some(k) => {
                    if members[k].rect != rect {
                        reshaped.push(members[k].id);
                    }
                    members[k].id
                }
                None => {
                    let id = self.fresh_id();
                    reshaped.push(id);
                    id
                }
            };
            self.insert_part(Partition {
                id,
                rect,
                label,
                visits,
            });
        }
        for seg in entries {
            self.reattach_negative(&seg);
        }
        Some(reshaped)
    }

    /// The `minimal` strategy: all of P as one region.
    fn repartition_minimal(&mut self) {
        let all: BTreeSet<PartitionId> = self.parts.keys().copied().collect();
        self.repartition_region(&all);
    }

    /// Records a forbidden transition for every pair of partitions now on
    /// the two sides of `seg` whose shared boundary overlaps it (D carried
    /// over a re-partitioning).
    fn reattach_negative(&mut self, seg: &AxisSegment) {
        let (lo_edges, hi_edges) = match seg.orientation {
            Orientation::Vertical => (&self.index.by_x1, &self.index.by_x0),
            Orientation::Horizontal => (&self.index.by_y1, &self.index.by_y0),
        };
        // Partitions ending at the boundary, and those starting at it.
        let on_edge = |edges: &HashMap<u64, Vec<PartitionId>>| -> Vec<&Partition> {
            edges
                .get(&bits(seg.at))
                .into_iter()
                .flatten()
                .map(|id| &self.parts[id])
                .collect()
        };
        let (lo_side, hi_side) = (on_edge(lo_edges), on_edge(hi_edges));
        let mut add = Vec::new();
        for a in &lo_side {
            for b in &hi_side {
                if let Some(ov) = shared_boundary(&a.rect, &b.rect).and_then(|s| s.overlap(seg)) {
                    add.push((a.id, b.id, ov));
                }
            }
        }
        for (a, b, ov) in add {
            self.negative.insert(a, b, ov);
        }
    }
}

/// Walls the grid edges along a segment whose ends are grid coordinates.
fn wall_segment(grid: &mut CellGrid, seg: &AxisSegment) {
    match seg.orientation {
        Orientation::Vertical => {
            let Some(i) = coord_index(&grid.xs, seg.at) else {
                return;
            };
            for j in 0..grid.ny {
                if grid.ys[j] >= seg.from && grid.ys[j + 1] <= seg.to {
                    grid.set_vwall(i, j);
                }
            }
        }
        Orientation::Horizontal => {
            let Some(j) = coord_index(&grid.ys, seg.at) else {
                return;
            };
            for i in 0..grid.nx {
                if grid.xs[i] >= seg.from && grid.xs[i + 1] <= seg.to {
                    grid.set_hwall(i, j);
                }
            }
        }
    }
}

/// Splits rectangle `q` by an outline: `None` if no part of `q` becomes
/// solid; otherwise the pieces (rectangle, solid?) in row-major order of
/// their lower-left cell — a single solid piece when all of `q` is solid.
/// Corners of the outline inside `q` are connected to the closest wall, in
/// tracing order.
pub(crate) fn split_by_outline(
    q: &Rect,
    outline: &RectilinearPolygon,
    kind: BoundaryKind,
) -> Option<Vec<(Rect, bool)>> {
    let inner = |v: f64, lo: f64, hi: f64| v > lo && v < hi;
    let mut xs = vec![q.x0, q.x1];
    let mut ys = vec![q.y0, q.y1];
    for &(x, y) in outline.vertices() {
        if inner(x, q.x0, q.x1) {
            xs.push(x);
        }
        if inner(y, q.y0, q.y1) {
            ys.push(y);
        }
    }
    let xs = sorted_unique(xs);
    let ys = sorted_unique(ys);
    let mut grid = CellGrid::new(xs, ys);
    let mut solid = vec![0u32; grid.nx * grid.ny];
    let mut count = 0;
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let (cx, cy) = grid.centre(i, j);
            let s = outline.contains(cx, cy) == (kind == BoundaryKind::Obstacle);
            if s {
                solid[grid.cell(i, j)] = 1;
                count += 1;
            }
        }
    }
    if count == 0 {
        return None;
    }
    if count == solid.len() {
        return Some(vec![(*q, true)]);
    }
    grid.wall_between_classes(&solid);
    let corners: Vec<(usize, usize)> = outline
        .vertices()
        .iter()
        .filter(|&&(x, y)| inner(x, q.x0, q.x1) && inner(y, q.y0, q.y1))
        .filter_map(|&(x, y)| Some((coord_index(&grid.xs, x)?, coord_index(&grid.ys, y)?)))
        .collect();
    grid.cut_all_reflex(&corners);
    Some(
        grid.face_rects()
            .into_iter()
            .map(|(i0, j0, i1, j1)| {
                (
                    Rect {
                        x0: grid.xs[i0],
                        y0: grid.ys[j0],
                        x1: grid.xs[i1],
                        y1: grid.ys[j1],
                    },
                    solid[grid.cell(i0, j0)] == 1,
                )
            })
            .collect(),
    )
}

#[cfg(test)]
mod enclosure_tests {
    use super::*;
    use crate::map::fixtures;

    /// Once the room's walls are in P, an enclosure the robot traced around
    /// a part of the room from inside is refused (it would clip the map to
    /// that part and turn the rest solid), and P is unchanged; the walls
    /// traced again a little off (drift) are taken.
    #[test]
    fn an_enclosure_inside_the_walls_is_refused_the_walls_again_are_taken() {
        let mut p = fixtures::room();
        let before: Vec<Partition> = p.partitions().copied().collect();
        let corner_region = RectilinearPolygon::from_rect(&Rect::from([0.0, 0.0, 1.5, 3.0]));
        let refused = p.insert_obstacle(&corner_region, BoundaryKind::Enclosure);
        assert!(
            matches!(refused, Err(MapError::EnclosureInsideWalls { inside_percent }) if inside_percent < 90.0),
            "{refused:?}"
        );
        assert_eq!(p.partitions().copied().collect::<Vec<_>>(), before);
        let retraced = RectilinearPolygon::from_rect(&Rect::from([-0.02, 0.01, 3.01, 2.98]));
        p.insert_obstacle(&retraced, BoundaryKind::Enclosure)
            .expect("the walls traced again");
        assert!(p.is_enclosed());
    }
}
