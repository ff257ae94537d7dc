//! The persisted map ([`MapState`]): partitions with ids, labels and visit
//! counters, the boundary lines (for alignment), the database D and the
//! next id — everything the map-update actor needs to resume after a
//! restart, and what `cogmap render` draws. Serde JSON, versioned: a state
//! of another version is refused rather than misread.

use cogmap_config::sections::map::PartitionStrategy;
use cogmap_config::Rect;
use serde::{Deserialize, Serialize};

use super::lines::AxisLine;
use super::negative::{NegativeExperience, NegativeExperiences};
use super::partition::{Partition, PartitionParams, Partitioning};
use super::MapError;

/// The format version this code writes and reads.
pub const MAP_STATE_VERSION: u32 = 1;

/// A snapshot of the map, as persisted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapState {
    /// [`MAP_STATE_VERSION`]: another version is refused, not misread.
    pub version: u32,
    /// The strategy the map was built with (it keeps using it).
    pub strategy: PartitionStrategy,
    /// How far the universe grows around a new obstacle, metres.
    pub universe_margin: f64,
    /// The tiled universe (null while P = ∅).
    pub universe: Option<Rect>,
    /// Whether an enclosure fixed the universe.
    pub enclosed: bool,
    /// The modelled walls' inner faces once enclosed (the universe extends
    /// the universe margin beyond them). Absent in states written before
    /// it was kept: their universe is the walls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walls: Option<Rect>,
    /// Every partition with its id, label and visit counter.
    pub partitions: Vec<Partition>,
    /// The boundary lines, for aligning new lines (d_ε).
    pub lines: Vec<AxisLine>,
    /// The database D.
    pub negative: Vec<NegativeExperience>,
    /// The next id to give out, so ids stay unique after a restart.
    pub next_id: u64,
}

impl MapState {
    /// Captures a partitioning and its lines.
    pub fn capture(map: &Partitioning, lines: &[AxisLine]) -> Self {
        let params = map.params();
        MapState {
            version: MAP_STATE_VERSION,
            strategy: params.strategy,
            universe_margin: params.universe_margin,
            universe: map.universe(),
            enclosed: map.is_enclosed(),
            walls: map.walls(),
            partitions: map.partitions().copied().collect(),
            lines: lines.to_vec(),
            negative: map.negative().iter().collect(),
            next_id: map.next_id(),
        }
    }

    /// Rebuilds the partitioning and the lines, checking the state.
    pub fn restore(&self) -> Result<(Partitioning, Vec<AxisLine>), MapError> {
        if self.version != MAP_STATE_VERSION {
            return Err(MapError::State(format!(
                "version {} (this build reads version {MAP_STATE_VERSION})",
                self.version
            )));
        }
        let params = PartitionParams {
            strategy: self.strategy,
            universe_margin: self.universe_margin,
        };
        let negative: NegativeExperiences = self.negative.iter().copied().collect();
        let map = Partitioning::from_parts(
            params,
            self.universe,
            self.enclosed,
            self.walls,
            self.partitions.clone(),
            self.next_id,
            negative,
        )?;
        if let Some(e) = self
            .negative
            .iter()
            .find(|e| map.get(e.a).is_none() || map.get(e.b).is_none())
        {
            return Err(MapError::State(format!(
                "negative experience ({}, {}) names a missing partition",
                e.a, e.b
            )));
        }
        Ok((map, self.lines.clone()))
    }

    /// JSON text.
    pub fn to_json(&self) -> String {
        // Serializing plain data with finite floats cannot fail; NaN would
        // become null, which `from_json` then refuses.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// Parses JSON text (`origin` names it in errors).
    pub fn from_json(text: &str, origin: &str) -> Result<Self, MapError> {
        serde_json::from_str(text)
            .map_err(|e| MapError::State(format!("{origin}:{}:{}: {e}", e.line(), e.column())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geom::Orientation;
    use crate::map::partition::{Label, PartitionId};

    #[test]
    fn round_trip_keeps_everything() {
        let mut p = crate::map::fixtures::room();
        let first = p.free_partitions().next().unwrap().id;
        p.record_visit(first).unwrap();
        let lines = [AxisLine {
            orientation: Orientation::Vertical,
            offset: 1.0,
            from: 1.0,
            to: 2.0,
        }];
        let s = MapState::capture(&p, &lines);
        let back = MapState::from_json(&s.to_json(), "t").unwrap();
        assert_eq!(back, s);
        let (q, l) = back.restore().unwrap();
        assert_eq!(l, lines);
        assert_eq!(
            q.partitions().copied().collect::<Vec<_>>(),
            p.partitions().copied().collect::<Vec<_>>()
        );
        assert_eq!(q.negative(), p.negative());
        assert_eq!(q.next_id(), p.next_id());
        assert_eq!(q.neighbours(first), p.neighbours(first));
    }

    /// The walls travel with the state; a state written before they were
    /// kept (no `walls` key) reads its universe as the walls, and walls
    /// outside the universe are refused.
    #[test]
    fn the_walls_are_kept_and_older_states_read_their_universe_as_the_walls() {
        let p = crate::map::fixtures::room();
        assert_eq!(p.walls(), Some(Rect::from([0.0, 0.0, 3.0, 3.0])));
        let s = MapState::capture(&p, &[]);
        assert!(s.to_json().contains("\"walls\""));
        let (q, _) = MapState::from_json(&s.to_json(), "t")
            .unwrap()
            .restore()
            .unwrap();
        assert_eq!(q.walls(), p.walls());
        assert_ne!(
            q.universe(),
            q.walls(),
            "the margin of wall lies beyond them"
        );

        // An older file: no `walls` key, its universe the walls' faces.
        let mut old = s.clone();
        old.walls = None;
        let text = old.to_json();
        assert!(!text.contains("\"walls\""));
        let (q, _) = MapState::from_json(&text, "old.json")
            .unwrap()
            .restore()
            .unwrap();
        assert_eq!(q.walls(), q.universe());

        let mut outside = s.clone();
        outside.walls = Some(Rect::from([-1.0, 0.0, 3.0, 3.0]));
        assert!(matches!(outside.restore(), Err(MapError::State(m)) if m.contains("walls")));
    }

    #[test]
    fn bad_states_are_refused() {
        let mut s = MapState::capture(&Partitioning::new(PartitionParams::default()), &[]);
        s.version = 99;
        assert!(matches!(s.restore(), Err(MapError::State(m)) if m.contains("version 99")));
        let mut overlapping =
            MapState::capture(&Partitioning::new(PartitionParams::default()), &[]);
        let part = |id, r: [f64; 4]| Partition {
            id: PartitionId(id),
            rect: Rect::from(r),
            label: Label::Free,
            visits: 0.0,
        };
        overlapping.universe = Some(Rect::from([0.0, 0.0, 3.0, 2.0]));
        overlapping.partitions = vec![
            part(0, [0.0, 0.0, 2.0, 1.0]),
            part(1, [1.5, 0.5, 3.0, 2.0]),
            part(2, [0.0, 1.0, 2.0, 2.0]),
        ];
        overlapping.next_id = 3;
        assert!(matches!(overlapping.restore(), Err(MapError::State(m)) if m.contains("overlap")));
        overlapping.partitions[1].rect = Rect::from([2.0, 0.0, 3.0, 2.0]);
        assert!(overlapping.restore().is_ok());
        overlapping.next_id = 2;
        assert!(matches!(overlapping.restore(), Err(MapError::State(m)) if m.contains("next_id")));
        overlapping.next_id = 3;

        // The partitions must tile the universe: no gap, nothing outside it.
        let mut gap = overlapping.clone();
        gap.partitions.pop();
        assert!(matches!(gap.restore(), Err(MapError::State(m)) if m.contains("cover")));
        let mut outside = overlapping.clone();
        outside.partitions[2].rect = Rect::from([0.0, 1.0, 2.0, 2.5]);
        assert!(
            matches!(outside.restore(), Err(MapError::State(m)) if m.contains("outside the universe"))
        );
        let mut no_universe = overlapping.clone();
        no_universe.universe = None;
        assert!(matches!(no_universe.restore(), Err(MapError::State(m)) if m.contains("universe")));
        let mut margin = overlapping.clone();
        margin.universe_margin = -1.0;
        assert!(matches!(margin.restore(), Err(MapError::State(m)) if m.contains("margin")));
        // Unknown fields are refused inside the partitions too, not ignored.
        let text = MapState::capture(&overlapping.restore().unwrap().0, &[])
            .to_json()
            .replacen("\"visits\"", "\"colour\": 1, \"visits\"", 1);
        let err = MapState::from_json(&text, "snap.json").unwrap_err();
        assert!(matches!(err, MapError::State(m) if m.contains("unknown field `colour`")));
        let err = MapState::from_json("{\"version\": 1,", "snap.json").unwrap_err();
        assert!(matches!(err, MapError::State(m) if m.starts_with("snap.json:1:")));
    }
}
