//! The `[map]` section of the configuration: how boundary lines are
//! extracted and accepted (paper §III-B), how the partitioning grows and is
//! kept compact (§III-C) and how wide a passage must be to become an arc of
//! the topological graph (§III-E).

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// How the partitioning is kept compact after an update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PartitionStrategy {
    /// The paper's rule: each new corner is connected to the closest
    /// perpendicular edge, then redundant partitions are merged.
    Paper,
    /// After each update every label region is re-partitioned into the
    /// minimum number of rectangles (identities carried over by overlap).
    Minimal,
    /// The paper's rule, then the region the update touched (its
    /// partitions and their neighbours) re-partitioned into the fewest
    /// rectangles whenever that saves any, so that P stays near p_min
    /// whatever order the obstacles are met in (identities carried over
    /// by overlap). The default: the paper's rule alone depends on the
    /// order (up to 1.64·p_min on the built-in worlds).
    #[default]
    Local,
}

/// Parameters of the map subsystem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSection {
    /// A new line closer than this (metres) to an existing line of the same
    /// orientation is moved onto it (the paper's d_ε). Unset: 1.5 local-grid
    /// cells of the robot (1.5 cm for the Khepera, 20 cm for the Nomad 200):
    /// a fit is good to about a cell, and two faces of a wall thicker than
    /// this stay two lines.
    pub d_epsilon: Option<f64>,
    /// A local-grid cell is a boundary cell when P(occ) > 1 − epsilon.
    pub epsilon: f64,
    /// Width of the sampling window, in local-grid cells: how many columns
    /// along the boundary give one point each to the line fit.
    pub sampling_window: usize,
    /// Standard deviation of one boundary point across the line, metres
    /// (the σ_i of the χ² fit). Unset: half a local-grid cell of the robot.
    pub point_sigma: Option<f64>,
    /// A fit with fewer points is not accepted.
    pub min_line_points: usize,
    /// A fit whose goodness Q is below this is rejected (NR: Q < 0.001 reject).
    pub min_goodness: f64,
    /// A fit whose slope |b| against the nearest axis exceeds this is rejected:
    /// the map models an orthogonal world.
    pub max_slope: f64,
    /// Added to the robot's diameter: a shared boundary at least this much
    /// wider than the robot is a passage (an arc of the graph), metres.
    pub door_margin: f64,
    /// When an obstacle is modelled outside the known universe, the universe
    /// grows to its bounding box plus this margin, metres (free until proven
    /// otherwise). Once the walls are modelled, the universe is their
    /// bounding box plus this margin, occupied: the walls' thickness, which
    /// the robot cannot see.
    pub universe_margin: f64,
    /// `paper`, `minimal` or `local`.
    pub strategy: PartitionStrategy,
    /// Map-matching localization while exploring: range readings that fall
    /// near a wall face of the map shift odometry onto it, so encoder drift
    /// does not displace what is modelled hours later (docs/architecture.md,
    /// "Localization").
    pub localization: bool,
    /// How fast localization follows drift, seconds: each frame applies
    /// poll period / this of its mean residual (longer: smoother, slower).
    pub localization_time_constant_s: f64,
}

impl Default for MapSection {
    fn default() -> Self {
        MapSection {
            d_epsilon: None,
            epsilon: 0.1,
            sampling_window: 6,
            point_sigma: None,
            min_line_points: 4,
            min_goodness: 0.001,
            max_slope: 0.15,
            door_margin: 0.01,
            universe_margin: 0.1,
            strategy: PartitionStrategy::Local,
            localization: true,
            localization_time_constant_s: 20.0,
        }
    }
}

impl MapSection {
    /// d_ε for a robot whose local grid has cells of `cell_size` metres:
    /// the configured value, or 1.5 cells.
    pub fn d_epsilon_for(&self, cell_size: f64) -> f64 {
        self.d_epsilon.unwrap_or(1.5 * cell_size)
    }

    /// σ of a boundary point for cells of `cell_size` metres: the
    /// configured value, or half a cell.
    pub fn point_sigma_for(&self, cell_size: f64) -> f64 {
        self.point_sigma.unwrap_or(0.5 * cell_size)
    }

    /// Checks every value; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), FieldError> {
        let finite_non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if let Some(d) = self.d_epsilon {
            ensure(
                finite_non_negative(d),
                "d_epsilon",
                format!("must be a finite distance >= 0 m, got {d}"),
            )?;
        }
        ensure(
            self.epsilon > 0.0 && self.epsilon < 0.5,
            "epsilon",
            format!("must be in (0, 0.5), got {}", self.epsilon),
        )?;
        ensure(
            self.sampling_window >= 2,
            "sampling_window",
            format!("must be at least 2 cells, got {}", self.sampling_window),
        )?;
        if let Some(sigma) = self.point_sigma {
            ensure(
                sigma.is_finite() && sigma > 0.0,
                "point_sigma",
                format!("must be a finite distance > 0 m, got {sigma}"),
            )?;
        }
        ensure(
            self.min_line_points >= 3,
            "min_line_points",
            format!(
                "must be at least 3 (a χ² fit of a line needs N > 2), got {}",
                self.min_line_points
            ),
        )?;
        ensure(
            (0.0..1.0).contains(&self.min_goodness),
            "min_goodness",
            format!("must be in [0, 1), got {}", self.min_goodness),
        )?;
        ensure(
            self.localization_time_constant_s.is_finite()
                && self.localization_time_constant_s > 0.0,
            "localization_time_constant_s",
            format!(
                "must be a finite time > 0 s, got {}",
                self.localization_time_constant_s
            ),
        )?;
        ensure(
            self.max_slope.is_finite() && self.max_slope > 0.0 && self.max_slope <= 1.0,
            "max_slope",
            format!("must be in (0, 1], got {}", self.max_slope),
        )?;
        ensure(
            finite_non_negative(self.door_margin),
            "door_margin",
            format!("must be a finite distance >= 0 m, got {}", self.door_margin),
        )?;
        ensure(
            self.universe_margin.is_finite() && self.universe_margin > 0.0,
            "universe_margin",
            format!(
                "must be a finite distance > 0 m, got {}",
                self.universe_margin
            ),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(MapSection::default().validate(), Ok(()));
    }

    #[test]
    fn bad_values_name_their_key() {
        let s = MapSection {
            epsilon: 0.7,
            ..MapSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "epsilon");
        let s = MapSection {
            min_line_points: 2,
            ..MapSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "min_line_points");
        let s = MapSection {
            d_epsilon: Some(f64::NAN),
            ..MapSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "d_epsilon");
    }

    #[test]
    fn strategy_parses_from_toml() {
        let s: MapSection = toml::from_str("strategy = \"minimal\"\nd_epsilon = 0.2").unwrap();
        assert_eq!(s.strategy, PartitionStrategy::Minimal);
        assert_eq!(s.d_epsilon, Some(0.2));
        assert!(toml::from_str::<MapSection>("bogus = 1").is_err());
    }
}
