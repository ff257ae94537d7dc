//! The `[motion]` section of the configuration: the reactive controller's
//! speeds, how raw proximity readings map to an avoidance activation, the
//! escape manoeuvre and the deadman deadline.
//!
//! Speeds are fractions of the robot model's limits so that one section
//! suits the 5 cm Khepera and the 53 cm Nomad 200 alike; proximity levels
//! are in each sensor kind's own raw units (IR counts, sonar metres), because
//! the controller works on raw readings, never on an interpreted map.

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// Parameters of the reactive motion module.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionSection {
    /// Wandering and path-following forward speed, as a fraction of the model's `max_speed`.
    pub cruise_speed_fraction: f64,
    /// Largest turn rate the controller asks for, as a fraction of the model's `max_turn_rate`.
    pub turn_rate_fraction: f64,
    /// IR: something at this fraction of the model's IR range (`ir.range_max`)
    /// or farther is "nothing near" (activation 0). Converted to counts through
    /// the model's response table, so one value suits every robot.
    pub ir_react_range: f64,
    /// IR: something at this fraction of the IR range or nearer is "touching" (activation 1).
    pub ir_contact_range: f64,
    /// A sonar range at or beyond this distance, metres, means "nothing near".
    pub sonar_react_distance: f64,
    /// A sonar range at or below this distance, metres, means "touching".
    /// 0 (the default): a sonar alone never reads touching. A Polaroid ring
    /// reads its minimum range (0.15 m) for anything nearer, so an echo
    /// there is "near", not contact — taken for contact, the jambs of a
    /// doorway 1.5 Nomad diameters wide started an escape every time the
    /// robot tried to pass. Contact is what the IR ring, the bumpers and
    /// the motion actor's stall watch report.
    pub sonar_contact_distance: f64,
    /// How hard obstacles on one side turn the robot away (Braitenberg cross weight).
    pub avoid_turn_gain: f64,
    /// How hard obstacles ahead slow the robot down.
    pub avoid_slow_gain: f64,
    /// A frontal activation at or above this starts the escape manoeuvre (as a bump does).
    pub escape_activation: f64,
    /// How long the escape manoeuvre (back off while turning) lasts, seconds.
    pub escape_duration_s: f64,
    /// Turn-rate gain on the heading error when driving to a waypoint, 1/s.
    pub heading_gain: f64,
    /// A waypoint is reached within this many body radii.
    pub waypoint_tolerance_radii: f64,
    /// Wall following keeps the wall-side activation near this level (0..1).
    pub wall_follow_activation: f64,
    /// Along straight walls, steer on the wall's distance and angle fitted
    /// from the side sensors' ranges (a pursuit law) instead of the side
    /// activation. Unset: on for a robot that has sonars (their ranges are
    /// direct; the activation law was designed on IR counts), off for an
    /// IR-only one — measured over both suites (README, Known limits).
    pub wall_tracking: Option<bool>,
    /// Deadman: no sensor frame (or, for a held velocity goal, no fresh goal)
    /// within this many control periods stops the robot.
    pub deadman_periods: f64,
}

impl Default for MotionSection {
    fn default() -> Self {
        MotionSection {
            cruise_speed_fraction: 0.5,
            turn_rate_fraction: 0.6,
            ir_react_range: 0.6,
            ir_contact_range: 0.1,
            sonar_react_distance: 0.6,
            sonar_contact_distance: 0.0,
            avoid_turn_gain: 3.0,
            avoid_slow_gain: 1.5,
            escape_activation: 0.85,
            escape_duration_s: 0.8,
            heading_gain: 2.0,
            waypoint_tolerance_radii: 0.5,
            wall_follow_activation: 0.4,
            wall_tracking: None,
            deadman_periods: 3.0,
        }
    }
}

fn fraction(value: f64, key: &str) -> Result<(), FieldError> {
    ensure(
        value.is_finite() && value > 0.0 && value <= 1.0,
        key,
        format!("must be in (0, 1], got {value}"),
    )
}

fn positive(value: f64, key: &str) -> Result<(), FieldError> {
    ensure(
        value.is_finite() && value > 0.0,
        key,
        format!("must be a positive number, got {value}"),
    )
}

impl MotionSection {
    /// Whether wall tracking is on for `model`: the configured value, or
    /// on exactly when the robot has sonar sensors.
    pub fn wall_tracking_for(&self, model: &crate::RobotModel) -> bool {
        self.wall_tracking.unwrap_or_else(|| {
            model
                .sensors
                .iter()
                .any(|s| s.kind == crate::SensorKind::Sonar)
        })
    }

    /// Checks every value; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), FieldError> {
        fraction(self.cruise_speed_fraction, "cruise_speed_fraction")?;
        fraction(self.turn_rate_fraction, "turn_rate_fraction")?;
        fraction(self.ir_react_range, "ir_react_range")?;
        ensure(
            self.ir_contact_range.is_finite()
                && self.ir_contact_range > 0.0
                && self.ir_contact_range < self.ir_react_range,
            "ir_contact_range",
            format!(
                "must be in (0, ir_react_range = {}), got {}",
                self.ir_react_range, self.ir_contact_range
            ),
        )?;
        ensure(
            self.sonar_contact_distance.is_finite() && self.sonar_contact_distance >= 0.0,
            "sonar_contact_distance",
            format!(
                "must be a distance ≥ 0, got {}",
                self.sonar_contact_distance
            ),
        )?;
        ensure(
            self.sonar_react_distance.is_finite()
                && self.sonar_react_distance > self.sonar_contact_distance,
            "sonar_react_distance",
            format!(
                "must be greater than sonar_contact_distance ({}), got {}",
                self.sonar_contact_distance, self.sonar_react_distance
            ),
        )?;
        positive(self.avoid_turn_gain, "avoid_turn_gain")?;
        positive(self.avoid_slow_gain, "avoid_slow_gain")?;
        fraction(self.escape_activation, "escape_activation")?;
        positive(self.escape_duration_s, "escape_duration_s")?;
        // Bounded so that `now + escape` and `period × deadman_periods`
        // stay representable (1e300 panicked in `Duration`).
        ensure(
            self.escape_duration_s <= 60.0,
            "escape_duration_s",
            format!("must be at most 60 s, got {}", self.escape_duration_s),
        )?;
        positive(self.heading_gain, "heading_gain")?;
        positive(self.waypoint_tolerance_radii, "waypoint_tolerance_radii")?;
        fraction(self.wall_follow_activation, "wall_follow_activation")?;
        ensure(
            self.deadman_periods.is_finite() && (1.0..=1000.0).contains(&self.deadman_periods),
            "deadman_periods",
            format!(
                "must be in [1, 1000] control periods, got {}",
                self.deadman_periods
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        assert_eq!(MotionSection::default().validate(), Ok(()));
    }

    #[test]
    fn bad_values_name_their_key() {
        let s = MotionSection {
            cruise_speed_fraction: 1.5,
            ..MotionSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "cruise_speed_fraction");
        let s = MotionSection {
            ir_contact_range: 0.7,
            ..MotionSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "ir_contact_range");
        let s = MotionSection {
            deadman_periods: 0.5,
            ..MotionSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "deadman_periods");
        let s = MotionSection {
            deadman_periods: 1e300,
            ..MotionSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "deadman_periods");
        let s = MotionSection {
            escape_duration_s: 1e300,
            ..MotionSection::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "escape_duration_s");
    }

    #[test]
    fn partial_section_keeps_defaults() {
        let s: MotionSection = toml::from_str("deadman_periods = 5.0").expect("parses");
        assert_eq!(s.deadman_periods, 5.0);
        assert_eq!(s.cruise_speed_fraction, 0.5);
        assert!(toml::from_str::<MotionSection>("speed = 1.0").is_err());
    }

    #[test]
    fn wall_tracking_is_on_for_sonar_robots_unless_configured() {
        let khepera = crate::RobotModel::resolve("khepera").expect("preset");
        let nomad = crate::RobotModel::resolve("nomad200").expect("preset");
        let unset = MotionSection::default();
        assert!(!unset.wall_tracking_for(&khepera));
        assert!(unset.wall_tracking_for(&nomad));
        let off: MotionSection = toml::from_str("wall_tracking = false").expect("parses");
        assert!(!off.wall_tracking_for(&nomad));
        let on: MotionSection = toml::from_str("wall_tracking = true").expect("parses");
        assert!(on.wall_tracking_for(&khepera));
    }
}
