//! Benchmark suites of `cogmap bench`: a list of worlds × seeds ×
//! variations, a run length and the criteria a run passes by.
//!
//! ```toml
//! name = "smoke"
//! robot = "khepera"            # the suite's robot (default: the config's)
//! duration = 300.0             # simulated seconds per run
//! seeds = 2                    # seeds 1..=N unless --seeds says otherwise
//! worlds = ["lab", "khepera-maze", "generated:khepera:1"]
//!
//! [criteria]                   # a run passes when every criterion given holds
//! min_coverage = 0.9
//! max_error = 0.15
//!
//! [[variation]]                # none: one variation, `base`
//! name = "scale-1.5"
//! worlds = ["lab"]             # the worlds it runs on (default: the suite's)
//! scale = 1.5                  # bounds, obstacles and start scaled about the origin
//! ```
//!
//! A variation may also set `start = [x, y, theta]` (after scaling),
//! `heading` (the start heading alone), `[variation.odometry]` (any of the
//! `[sim.odometry]` keys: `wheel_diameter_ratio`, `wheel_base_ratio`,
//! `slip`), `robot` (a preset or robot file, with its own shipped network
//! unless `network` names a file). Shipped suites are
//! [`crate::builtin::SUITES`].

use serde::{Deserialize, Serialize};

use crate::geom::Pose;
use crate::validate::{ensure, FieldError};

/// A benchmark suite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// Shown in the table and the report.
    pub name: String,
    /// What the suite is for, for people.
    #[serde(default)]
    pub description: String,
    /// The robot (preset or robot file) unless a variation names another;
    /// without it, the configuration's `robot.model`.
    #[serde(default)]
    pub robot: Option<String>,
    /// Simulated seconds per run: the criteria must hold by then.
    pub duration: f64,
    /// Seeds 1..=N per world and variation, unless `--seeds` is given.
    #[serde(default)]
    pub seeds: Option<u32>,
    /// Built-in world names, world files (relative to the suite file) or
    /// `generated:ROBOT:SEED`.
    pub worlds: Vec<String>,
    /// When a run passes.
    #[serde(default)]
    pub criteria: Criteria,
    /// The variations; none means one, `base`, over every world.
    #[serde(default, rename = "variation")]
    pub variations: Vec<Variation>,
}

/// When a run passes: every criterion that is set holds at the end of the
/// run, and the run did not escalate.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// Coverage of the world's bounds at least this.
    #[serde(default)]
    pub min_coverage: Option<f64>,
    /// e at most this.
    #[serde(default)]
    pub max_error: Option<f64>,
    /// P / P_min at most this.
    #[serde(default)]
    pub max_p_over_p_min: Option<f64>,
    /// True contacts at most this many.
    #[serde(default)]
    pub max_collisions: Option<u64>,
}

/// One variation of the worlds or the robot.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variation {
    /// Shown in the table and the report.
    pub name: String,
    /// The worlds it runs on (any world reference); default: the suite's.
    #[serde(default)]
    pub worlds: Option<Vec<String>>,
    /// Scale factor of the world (bounds, obstacles, start) about the origin.
    #[serde(default)]
    pub scale: Option<f64>,
    /// Another start pose `[x, y, theta]` (in the scaled world).
    #[serde(default)]
    pub start: Option<Pose>,
    /// Another start heading, radians.
    #[serde(default)]
    pub heading: Option<f64>,
    /// Other odometry errors (each key optional).
    #[serde(default)]
    pub odometry: Option<OdometryChange>,
    /// Another robot: a preset or a robot file (relative to the suite file).
    #[serde(default)]
    pub robot: Option<String>,
    /// The network for that robot (a file, relative to the suite file);
    /// default: the one shipped for the robot's name.
    #[serde(default)]
    pub network: Option<String>,
}

/// Odometry errors that replace the configured ones (`[sim.odometry]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryChange {
    /// E_d: true right wheel diameter over true left one.
    #[serde(default)]
    pub wheel_diameter_ratio: Option<f64>,
    /// E_b: true effective wheel base over the nominal one.
    #[serde(default)]
    pub wheel_base_ratio: Option<f64>,
    /// Standard deviation of random slip, relative to each wheel's travel.
    #[serde(default)]
    pub slip: Option<f64>,
}

/// The longest run a suite may ask for, simulated seconds (30 days).
pub const MAX_DURATION: f64 = 30.0 * 86_400.0;

impl Suite {
    /// The variations, `base` when none is listed.
    pub fn variations(&self) -> Vec<Variation> {
        if self.variations.is_empty() {
            vec![Variation {
                name: "base".into(),
                ..Variation::default()
            }]
        } else {
            self.variations.clone()
        }
    }

    /// The worlds a variation runs on.
    pub fn worlds_of<'a>(&'a self, variation: &'a Variation) -> &'a [String] {
        variation.worlds.as_deref().unwrap_or(&self.worlds)
    }

    /// Checks the values: a name, a positive duration, worlds, criteria in
    /// range, variations with distinct names and sane figures.
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(!self.name.trim().is_empty(), "name", "must not be empty")?;
        ensure(
            self.duration.is_finite() && self.duration > 0.0 && self.duration <= MAX_DURATION,
            "duration",
            format!(
                "must be a positive number of simulated seconds up to {MAX_DURATION}, got {}",
                self.duration
            ),
        )?;
        ensure(
            self.seeds.is_none_or(|n| n > 0),
            "seeds",
            "must be at least 1",
        )?;
        ensure(!self.worlds.is_empty(), "worlds", "list at least one world")?;
        let c = &self.criteria;
        for (key, v) in [
            ("criteria.min_coverage", c.min_coverage),
            ("criteria.max_error", c.max_error),
        ] {
            ensure(
                v.is_none_or(|v| (0.0..=1.0).contains(&v)),
                key,
                "must be in [0, 1]",
            )?;
        }
        ensure(
            c.max_p_over_p_min.is_none_or(|v| v.is_finite() && v >= 1.0),
            "criteria.max_p_over_p_min",
            "must be at least 1 (P cannot be below P_min)",
        )?;
        let mut names = std::collections::BTreeSet::new();
        for (i, v) in self.variations.iter().enumerate() {
            let key = |f: &str| format!("variation[{i}].{f}");
            ensure(!v.name.trim().is_empty(), &key("name"), "must not be empty")?;
            ensure(
                names.insert(v.name.as_str()),
                &key("name"),
                format!("`{}` names two variations", v.name),
            )?;
            ensure(
                v.worlds.as_ref().is_none_or(|w| !w.is_empty()),
                &key("worlds"),
                "list at least one world, or leave the key out for the suite's",
            )?;
            ensure(
                v.scale
                    .is_none_or(|s| s.is_finite() && s > 0.0 && s <= 100.0),
                &key("scale"),
                "must be a positive factor up to 100",
            )?;
            ensure(
                v.heading.is_none_or(f64::is_finite),
                &key("heading"),
                "must be a finite number of radians",
            )?;
            if let Some(p) = v.start {
                ensure(
                    p.x.is_finite() && p.y.is_finite() && p.theta.is_finite(),
                    &key("start"),
                    "must be finite numbers",
                )?;
            }
            if let Some(o) = v.odometry {
                for (f, x) in [
                    ("odometry.wheel_diameter_ratio", o.wheel_diameter_ratio),
                    ("odometry.wheel_base_ratio", o.wheel_base_ratio),
                ] {
                    ensure(
                        x.is_none_or(|x| x.is_finite() && x > 0.5 && x < 2.0),
                        &key(f),
                        "must be a ratio in (0.5, 2)",
                    )?;
                }
                ensure(
                    o.slip
                        .is_none_or(|s| s.is_finite() && (0.0..0.5).contains(&s)),
                    &key("odometry.slip"),
                    "must be in [0, 0.5)",
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin;

    #[test]
    fn the_shipped_suites_load_and_name_known_robots() {
        for (name, _) in builtin::SUITES {
            let (suite, dir) = Suite::resolve(name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(dir, None);
            assert_eq!(suite.name, *name);
            for v in suite.variations() {
                if let Some(robot) = &v.robot {
                    crate::RobotModel::resolve(robot).unwrap_or_else(|e| panic!("{e}"));
                    assert!(crate::networks::shipped(robot).is_some(), "{robot}");
                }
            }
        }
        let (khepera, _) = Suite::resolve("khepera").expect("shipped");
        let generated = khepera
            .worlds
            .iter()
            .filter(|w| w.starts_with("generated:khepera:"));
        assert_eq!(generated.count(), 20);
        assert_eq!(khepera.criteria.min_coverage, Some(0.9));
        assert_eq!(khepera.criteria.max_error, Some(0.15));
    }

    #[test]
    fn bad_suites_are_refused_at_their_key() {
        let base = "name = \"t\"\nduration = 10.0\nworlds = [\"lab\"]\n";
        let bad = [
            (
                "name = \"t\"\nduration = -1.0\nworlds = [\"lab\"]\n",
                "duration",
                2,
            ),
            ("name = \"t\"\nduration = 10.0\nworlds = []\n", "worlds", 3),
            (
                &format!("{base}[criteria]\nmin_coverage = 1.5\n") as &str,
                "criteria.min_coverage",
                5,
            ),
            (
                &format!("{base}[[variation]]\nname = \"a\"\nscale = 0.0\n"),
                "variation[0].scale",
                6,
            ),
            (
                &format!("{base}[[variation]]\nname = \"a\"\n[[variation]]\nname = \"a\"\n"),
                "variation[1].name",
                7,
            ),
            (&format!("{base}colour = 1\n"), "colour", 4),
        ];
        for (text, key, line) in bad {
            match Suite::from_toml_str(text, "s.toml") {
                Err(crate::ConfigError::Invalid {
                    key: k, line: l, ..
                }) => {
                    assert_eq!((k.as_str(), l), (key, line), "{text}")
                }
                other => panic!("{text}: {other:?}"),
            }
        }
        let ok = Suite::from_toml_str(base, "s.toml").expect("valid");
        assert_eq!(ok.variations().len(), 1);
        assert_eq!(ok.variations()[0].name, "base");
    }
}
