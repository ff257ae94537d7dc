//! World files: the bounds, the robot's start pose and the axis-aligned
//! obstacles of a simulated environment (docs/architecture.md, "World files").
//!
//! A world is ground truth. Only the simulator and evaluation read it; the
//! learner never does.

use serde::{Deserialize, Serialize};

use std::path::Path;

use cogmap_config::load::{field_error, locate, parse, read, with_key, Target, WorldFault};
use cogmap_config::validate::{ensure, FieldError};
use cogmap_config::{Config, ConfigError, Pose, Rect, RobotModel};

use crate::builtin;

/// A world as written in a world file.
///
/// ```toml
/// name = "lab"
/// bounds = [0.0, 0.0, 1.0, 0.6]
/// start = [0.10, 0.10, 0.0]
/// [[obstacle]]
/// rect = [0.30, 0.20, 0.45, 0.35]
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Shown in reports and pictures.
    pub name: String,
    /// Outside the bounds is solid: the enclosing walls.
    pub bounds: Rect,
    /// Where the simulated robot starts (x, y, heading).
    pub start: Pose,
    /// Solid axis-aligned obstacles; they may touch the bounds and each other.
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
}

/// One solid rectangle of a world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// `[x0, y0, x1, y1]`, metres; inside or touching the bounds.
    pub rect: Rect,
}

impl World {
    /// A world from its parts (not validated: see [`World::validate`]), for
    /// generated worlds and tests.
    pub fn from_rects(
        name: &str,
        bounds: Rect,
        start: Pose,
        obstacles: impl IntoIterator<Item = Rect>,
    ) -> World {
        World {
            name: name.to_string(),
            bounds,
            start,
            obstacles: obstacles
                .into_iter()
                .map(|rect| Obstacle { rect })
                .collect(),
        }
    }

    /// The world as world-file text (docs/architecture.md, "World files"). Numbers print in their
    /// shortest exact form, so the file loads back to the same world.
    pub fn to_toml(&self) -> String {
        let f = |v: f64| {
            let t = format!("{v}");
            if t.contains('.') || t.contains('e') || t.contains("inf") || t.contains("NaN") {
                t
            } else {
                format!("{t}.0")
            }
        };
        let b = self.bounds;
        // The name as a TOML basic string: quotes and backslashes escaped.
        let name: String = self
            .name
            .chars()
            .flat_map(|c| match c {
                '"' | '\\' => vec!['\\', c],
                c if c.is_control() => format!("\\u{:04X}", c as u32).chars().collect(),
                c => vec![c],
            })
            .collect();
        let mut out = format!(
            "name = \"{name}\"\nbounds = [{}, {}, {}, {}]\nstart = [{}, {}, {}]\n",
            f(b.x0),
            f(b.y0),
            f(b.x1),
            f(b.y1),
            f(self.start.x),
            f(self.start.y),
            f(self.start.theta)
        );
        for r in self.obstacle_rects() {
            out.push_str(&format!(
                "\n[[obstacle]]\nrect = [{}, {}, {}, {}]\n",
                f(r.x0),
                f(r.y0),
                f(r.x1),
                f(r.y1)
            ));
        }
        out
    }

    /// The world scaled by `factor` about the origin: bounds, obstacles and
    /// the start position (not its heading).
    pub fn scaled(&self, factor: f64) -> World {
        let r = |r: Rect| Rect::from([r.x0 * factor, r.y0 * factor, r.x1 * factor, r.y1 * factor]);
        World {
            name: self.name.clone(),
            bounds: r(self.bounds),
            start: Pose::new(
                self.start.x * factor,
                self.start.y * factor,
                self.start.theta,
            ),
            obstacles: self
                .obstacles
                .iter()
                .map(|o| Obstacle { rect: r(o.rect) })
                .collect(),
        }
    }

    /// The obstacle rectangles.
    pub fn obstacle_rects(&self) -> impl Iterator<Item = Rect> + '_ {
        self.obstacles.iter().map(|o| o.rect)
    }

    /// Whether a point is inside an obstacle or outside the bounds.
    pub fn is_solid(&self, x: f64, y: f64) -> bool {
        !self.bounds.contains(x, y) || self.obstacles.iter().any(|o| o.rect.contains(x, y))
    }
}

/// Largest side of a world's bounds, metres. Indoor worlds are far smaller;
/// the limit keeps areas and the simulator's index finite (bounds of 1e308 m
/// would make every area, and so the error `e`, infinite or NaN).
pub const MAX_WORLD_SIDE: f64 = 10_000.0;

fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn show(r: &Rect) -> String {
    format!("[{}, {}, {}, {}]", r.x0, r.y0, r.x1, r.y1)
}

impl World {
    /// Checks the world on its own (docs/architecture.md, "World files"): bounds of positive size,
    /// obstacles of positive size inside or touching the bounds, the start
    /// point inside the bounds and in free space. Room for a given robot's
    /// body is [`World::check_start_clearance`]'s job: a world knows no robot.
    pub fn validate(&self) -> Result<(), FieldError> {
        ensure(!self.name.trim().is_empty(), "name", "must not be empty")?;
        let b = self.bounds;
        ensure(
            finite(&[b.x0, b.y0, b.x1, b.y1]),
            "bounds",
            "coordinates must be finite numbers",
        )?;
        ensure(
            b.width() > 0.0 && b.height() > 0.0,
            "bounds",
            format!(
                "must have positive size (x0 < x1, y0 < y1), got {}",
                show(&b)
            ),
        )?;
        ensure(
            b.width() <= MAX_WORLD_SIDE && b.height() <= MAX_WORLD_SIDE,
            "bounds",
            format!(
                "sides of at most {MAX_WORLD_SIDE} m expected, got {:e} × {:e} m",
                b.width(),
                b.height()
            ),
        )?;
        for (i, obstacle) in self.obstacles.iter().enumerate() {
            let r = obstacle.rect;
            let key = format!("obstacle[{i}].rect");
            ensure(
                finite(&[r.x0, r.y0, r.x1, r.y1]),
                &key,
                format!("obstacle[{i}]: coordinates must be finite numbers"),
            )?;
            ensure(
                r.width() > 0.0 && r.height() > 0.0,
                &key,
                format!(
                    "obstacle[{i}] {} has zero or negative size (x0 < x1, y0 < y1 needed)",
                    show(&r)
                ),
            )?;
            ensure(
                b.contains_rect(&r),
                &key,
                format!(
                    "obstacle[{i}] {} reaches outside the bounds {}",
                    show(&r),
                    show(&b)
                ),
            )?;
        }
        let s = self.start;
        ensure(
            finite(&[s.x, s.y, s.theta]),
            "start",
            "must be finite numbers",
        )?;
        ensure(
            s.x > b.x0 && s.x < b.x1 && s.y > b.y0 && s.y < b.y1,
            "start",
            format!("({}, {}) is not inside the bounds {}", s.x, s.y, show(&b)),
        )?;
        if let Some(i) = self
            .obstacles
            .iter()
            .position(|o| o.rect.contains(s.x, s.y))
        {
            return Err(FieldError::new(
                "start",
                format!(
                    "({}, {}) lies inside obstacle[{i}] {}",
                    s.x,
                    s.y,
                    show(&self.obstacles[i].rect)
                ),
            ));
        }
        Ok(())
    }

    /// Distance from `(x, y)` to the nearest obstacle or wall (0 when solid).
    pub fn clearance_at(&self, x: f64, y: f64) -> f64 {
        if self.is_solid(x, y) {
            return 0.0;
        }
        let b = self.bounds;
        let walls = (x - b.x0).min(b.x1 - x).min(y - b.y0).min(b.y1 - y);
        self.obstacles
            .iter()
            .map(|o| o.rect.distance_to(x, y))
            .fold(walls, f64::min)
    }

    /// Why a round robot of `radius` does not fit at the start pose, if it does not.
    pub fn start_clearance_problem(&self, radius: f64) -> Option<String> {
        let (x, y) = (self.start.x, self.start.y);
        let clearance = self.clearance_at(x, y);
        (clearance < radius).then(|| {
            format!(
                "start ({x}, {y}) of world `{}` is {clearance:.4} m from the nearest wall or obstacle, \
                 less than the robot's body radius {radius} m",
                self.name
            )
        })
    }

    /// Whether a round robot of `radius` fits at the start pose without
    /// touching anything; the simulator calls this before placing the robot.
    pub fn check_start_clearance(&self, radius: f64) -> Result<(), ConfigError> {
        match self.start_clearance_problem(radius) {
            None => Ok(()),
            Some(message) => Err(ConfigError::Mismatch {
                origin: format!("world {}", self.name),
                key: "start".into(),
                message,
            }),
        }
    }
}

impl World {
    /// A built-in world by name, a generated one (`generated:ROBOT:SEED`,
    /// see [`crate::generate`]), or else a world file by path, relative
    /// paths (of the file or of the generator's robot file) taken from
    /// `base_dir` (the current directory when `None`).
    pub fn resolve_in(name_or_path: &str, base_dir: Option<&Path>) -> Result<World, ConfigError> {
        if let Some(spec) = name_or_path.strip_prefix("generated:") {
            let unknown = |message: String| ConfigError::Unknown {
                origin: "config".into(),
                key: "sim.world".into(),
                message,
            };
            let (robot, seed) = spec.rsplit_once(':').ok_or_else(|| {
                unknown(format!(
                    "`{name_or_path}`: a generated world is `generated:ROBOT:SEED` (e.g. generated:khepera:3)"
                ))
            })?;
            let seed: u64 = seed.parse().map_err(|_| {
                unknown(format!(
                    "`{name_or_path}`: the seed `{seed}` is not a whole number"
                ))
            })?;
            let model = RobotModel::resolve_in(robot, base_dir)?;
            return Ok(crate::generate::generate(&model, seed));
        }
        match locate(
            name_or_path,
            base_dir,
            builtin::world(name_or_path),
            "world",
            &builtin::world_names(),
        )
        .map_err(|e| with_key(e, "sim.world"))?
        {
            Target::Builtin(text) => {
                World::from_toml_str(text, &format!("<built-in world {name_or_path}>"))
            }
            Target::File(path) => World::from_toml_str(&read(&path)?, &path.display().to_string()),
        }
    }

    /// Parses and validates world text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<World, ConfigError> {
        let world: World = parse(src, origin)?;
        world.validate().map_err(|e| field_error(src, origin, e))?;
        Ok(world)
    }

    /// A built-in world by name, or else a world file by path (relative to
    /// the current directory).
    pub fn resolve(name_or_path: &str) -> Result<World, ConfigError> {
        World::resolve_in(name_or_path, None)
    }

    /// The world `sim.world` of `config` names: a built-in world, else a
    /// world file (relative to the config file's directory).
    pub fn of_config(config: &Config) -> Result<World, ConfigError> {
        World::resolve_in(&config.sim.world, config.base_dir.as_deref())
    }
}

/// The config's world check ([`cogmap_config::load::WorldCheck`]): `sim.world`
/// resolves to a valid world and, with the simulated driver, `robot` fits
/// at its start pose. Give it to [`Config::load_with`] or
/// [`Config::from_toml_str_with`].
pub fn check_world(config: &Config, robot: &RobotModel) -> Result<(), WorldFault> {
    let world = World::of_config(config).map_err(WorldFault::World)?;
    if config.driver.kind == cogmap_config::schema::DriverKind::Sim {
        world
            .check_start_clearance(robot.body_radius)
            .map_err(WorldFault::Start)?;
    }
    Ok(())
}

/// Reads, parses and validates a configuration file as [`Config::load`]
/// does, and checks its world ([`check_world`]).
pub fn load_config(path: &Path) -> Result<Config, ConfigError> {
    Config::load_with(path, check_world)
}

/// Parses and validates configuration text as [`Config::from_toml_str`]
/// does, and checks its world ([`check_world`]).
pub fn config_from_toml_str(src: &str, origin: &str) -> Result<Config, ConfigError> {
    Config::from_toml_str_with(src, origin, check_world)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "name = \"w\"\nbounds = [0.0, 0.0, 1.0, 0.6]\nstart = [0.1, 0.1, 0.0]\n\n[[obstacle]]\nrect = [0.3, 0.2, 0.45, 0.35]\n\n[[obstacle]]\nrect = [0.6, 0.0, 0.7, 0.1]\n";

    fn invalid(src: &str) -> (usize, usize, String, String) {
        match World::from_toml_str(src, "w.toml") {
            Err(ConfigError::Invalid {
                origin,
                line,
                column,
                key,
                message,
            }) => {
                assert_eq!(origin, "w.toml");
                (line, column, key, message)
            }
            other => panic!("expected an Invalid error, got {other:?}"),
        }
    }

    #[test]
    fn a_good_world_loads() {
        let w = World::from_toml_str(GOOD, "w.toml").expect("valid world");
        assert_eq!(w.obstacles.len(), 2);
        assert_eq!(w.bounds, Rect::from([0.0, 0.0, 1.0, 0.6]));
        assert_eq!(w.start, Pose::new(0.1, 0.1, 0.0));
    }

    #[test]
    fn obstacle_outside_the_bounds_is_named() {
        let src = GOOD.replace("[0.6, 0.0, 0.7, 0.1]", "[0.6, 0.0, 1.2, 0.1]");
        let (line, column, key, message) = invalid(&src);
        assert_eq!((line, column), (9, 8));
        assert_eq!(key, "obstacle[1].rect");
        assert!(message.contains("obstacle[1]") && message.contains("outside the bounds"));
    }

    #[test]
    fn obstacle_of_zero_size_is_named() {
        let src = GOOD.replace("[0.3, 0.2, 0.45, 0.35]", "[0.3, 0.2, 0.3, 0.35]");
        let (line, _, key, message) = invalid(&src);
        assert_eq!(line, 6);
        assert_eq!(key, "obstacle[0].rect");
        assert!(message.contains("zero or negative size"), "{message}");
    }

    #[test]
    fn start_inside_an_obstacle_names_it() {
        let src = GOOD.replace("start = [0.1, 0.1, 0.0]", "start = [0.4, 0.3, 0.0]");
        let (line, column, key, message) = invalid(&src);
        assert_eq!((line, column, key.as_str()), (3, 9, "start"));
        assert!(message.contains("inside obstacle[0]"), "{message}");
    }

    #[test]
    fn start_outside_the_bounds_is_refused() {
        let src = GOOD.replace("start = [0.1, 0.1, 0.0]", "start = [1.5, 0.1, 0.0]");
        let (_, _, key, message) = invalid(&src);
        assert_eq!(key, "start");
        assert!(message.contains("not inside the bounds"), "{message}");
    }

    #[test]
    fn empty_bounds_are_refused() {
        let src = GOOD.replace(
            "bounds = [0.0, 0.0, 1.0, 0.6]",
            "bounds = [0.0, 0.0, 0.0, 0.6]",
        );
        let (line, _, key, _) = invalid(&src);
        assert_eq!((line, key.as_str()), (2, "bounds"));
    }

    #[test]
    fn huge_bounds_are_refused() {
        let src = GOOD.replace(
            "bounds = [0.0, 0.0, 1.0, 0.6]",
            "bounds = [-1e308, 0.0, 1e308, 0.6]",
        );
        let (line, _, key, message) = invalid(&src);
        assert_eq!((line, key.as_str()), (2, "bounds"));
        assert!(message.contains("at most 10000 m"), "{message}");
        let ok = GOOD.replace(
            "bounds = [0.0, 0.0, 1.0, 0.6]",
            "bounds = [0.0, 0.0, 10000.0, 0.6]",
        );
        assert!(World::from_toml_str(&ok, "w.toml").is_ok());
    }

    #[test]
    fn wrong_types_and_unknown_keys_name_their_key() {
        let (line, column, key, message) =
            invalid(&GOOD.replace("rect = [0.6, 0.0, 0.7, 0.1]", "rect = [0.6, 0.0, 0.7]"));
        assert_eq!((line, column, key.as_str()), (9, 8, "obstacle[1].rect"));
        assert!(message.contains("length 4"), "{message}");
        let (line, column, key, message) =
            invalid(&GOOD.replace("rect = [0.3", "colour = 1\nrect = [0.3"));
        assert_eq!((line, column, key.as_str()), (6, 1, "obstacle[0].colour"));
        assert!(message.contains("unknown field `colour`"), "{message}");
    }

    #[test]
    fn a_missing_field_is_named() {
        let (_, _, key, message) = invalid(&GOOD.replace("name = \"w\"\n", ""));
        assert_eq!(key, "name");
        assert!(message.contains("missing field"), "{message}");
        let (line, _, key, _) = invalid(&GOOD.replace("rect = [0.6, 0.0, 0.7, 0.1]", ""));
        assert_eq!((line, key.as_str()), (8, "obstacle[1].rect"));
    }

    #[test]
    fn start_clearance_depends_on_the_robot() {
        let w = World::from_toml_str(GOOD, "w.toml").expect("valid world");
        assert!((w.clearance_at(0.1, 0.1) - 0.1).abs() < 1e-12);
        assert!(w.check_start_clearance(0.0275).is_ok());
        match w.check_start_clearance(0.265) {
            Err(ConfigError::Mismatch { key, message, .. }) => {
                assert_eq!(key, "start");
                assert!(message.contains("0.265"), "{message}");
            }
            other => panic!("expected a Mismatch, got {other:?}"),
        }
    }

    #[test]
    fn a_world_prints_to_a_file_that_loads_back_the_same_and_scales() {
        let lab = World::resolve("lab").expect("built-in");
        let mut odd = lab.scaled(1.5);
        odd.name = "lab \"x1.5\" \\ test".into();
        let back = World::from_toml_str(&odd.to_toml(), "printed").expect("loads");
        assert_eq!(back, odd);
        assert_eq!(back.bounds, Rect::from([0.0, 0.0, 1.5, 0.6 * 1.5]));
        assert_eq!(back.obstacles.len(), lab.obstacles.len());
        assert_eq!(back.start.theta, lab.start.theta);
        assert!((back.start.x - 0.15).abs() < 1e-12);
    }
}
