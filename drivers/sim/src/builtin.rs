//! The built-in worlds, compiled into the binary: the three worlds of the
//! paper ([`WORLDS`]) and two more sets for the neural sensor interpretation
//! (issue 3 §1): *training* worlds that the network learns in and *test*
//! worlds, distinct from both the training worlds and the paper's worlds,
//! that it is evaluated in. Each set comes at the Khepera's scale (about
//! 1 m) and at the Nomad 200's (about 10 m).

use cogmap_config::ConfigError;

use crate::World;

/// The built-in worlds that approximate the paper's environments: `(name, TOML text)`.
pub const WORLDS: &[(&str, &str)] = &[
    ("lab", include_str!("../worlds/lab.toml")),
    ("office", include_str!("../worlds/office.toml")),
    ("corridor", include_str!("../worlds/corridor.toml")),
];

/// Training worlds at the Khepera's scale (0.8–1.2 m), for `cogmap train`.
pub const TRAINING_WORLDS_KHEPERA: &[(&str, &str)] = &[
    (
        "khepera-rooms",
        include_str!("../worlds/train/khepera-rooms.toml"),
    ),
    (
        "khepera-blocks",
        include_str!("../worlds/train/khepera-blocks.toml"),
    ),
    (
        "khepera-maze",
        include_str!("../worlds/train/khepera-maze.toml"),
    ),
];

/// Training worlds at the Nomad 200's scale (10–15 m), for `cogmap train`.
pub const TRAINING_WORLDS_NOMAD: &[(&str, &str)] = &[
    (
        "nomad-hall",
        include_str!("../worlds/train/nomad-hall.toml"),
    ),
    (
        "nomad-rooms",
        include_str!("../worlds/train/nomad-rooms.toml"),
    ),
    (
        "nomad-warehouse",
        include_str!("../worlds/train/nomad-warehouse.toml"),
    ),
];

/// Test worlds at the Khepera's scale, for `cogmap eval-network`; never trained on.
pub const TEST_WORLDS_KHEPERA: &[(&str, &str)] = &[
    (
        "khepera-test-a",
        include_str!("../worlds/test/khepera-test-a.toml"),
    ),
    (
        "khepera-test-b",
        include_str!("../worlds/test/khepera-test-b.toml"),
    ),
];

/// Test worlds at the Nomad 200's scale, for `cogmap eval-network`; never trained on.
pub const TEST_WORLDS_NOMAD: &[(&str, &str)] = &[
    (
        "nomad-test-a",
        include_str!("../worlds/test/nomad-test-a.toml"),
    ),
    (
        "nomad-test-b",
        include_str!("../worlds/test/nomad-test-b.toml"),
    ),
];

/// Every world set in lookup order: the paper's, then training, then test.
const ALL_WORLD_SETS: &[&[(&str, &str)]] = &[
    WORLDS,
    TRAINING_WORLDS_KHEPERA,
    TRAINING_WORLDS_NOMAD,
    TEST_WORLDS_KHEPERA,
    TEST_WORLDS_NOMAD,
];

/// The TOML text of a built-in world of any set (paper, training or test).
pub fn world(name: &str) -> Option<&'static str> {
    ALL_WORLD_SETS
        .iter()
        .flat_map(|set| set.iter())
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}

/// The names of every built-in world, for error messages.
pub fn world_names() -> Vec<&'static str> {
    ALL_WORLD_SETS
        .iter()
        .flat_map(|set| set.iter().map(|(n, _)| *n))
        .collect()
}

/// Parses and validates every world of a set.
pub fn load_set(set: &[(&str, &str)]) -> Result<Vec<World>, ConfigError> {
    set.iter()
        .map(|(name, text)| World::from_toml_str(text, &format!("<built-in world {name}>")))
        .collect()
}

/// A set of built-in files: `(name, TOML text)`.
pub type FileSet = &'static [(&'static str, &'static str)];

/// The training and test sets for a robot preset name.
fn sets_for(robot_name: &str) -> Result<(FileSet, FileSet), ConfigError> {
    match robot_name {
        "khepera" => Ok((TRAINING_WORLDS_KHEPERA, TEST_WORLDS_KHEPERA)),
        "nomad200" => Ok((TRAINING_WORLDS_NOMAD, TEST_WORLDS_NOMAD)),
        other => Err(ConfigError::Unknown {
            origin: "<built-in worlds>".into(),
            key: "robot.model".into(),
            message: format!(
                "no training or test worlds for robot `{other}`; known: khepera, nomad200 \
                 (a robot of another scale can use `training_worlds_for_radius`)"
            ),
        }),
    }
}

/// The training worlds of a robot preset (`khepera` or `nomad200`).
pub fn training_worlds(robot_name: &str) -> Result<Vec<World>, ConfigError> {
    load_set(sets_for(robot_name)?.0)
}

/// The test worlds of a robot preset (`khepera` or `nomad200`), distinct from its training worlds.
pub fn test_worlds(robot_name: &str) -> Result<Vec<World>, ConfigError> {
    load_set(sets_for(robot_name)?.1)
}

/// Body radius below which a robot is of the Khepera's scale (between the
/// Khepera's 2.75 cm and the Nomad 200's 26.5 cm).
const KHEPERA_SCALE_MAX_RADIUS: f64 = 0.1;

/// The training worlds for a robot of any name, chosen by the size of its body.
pub fn training_worlds_for_radius(body_radius: f64) -> Result<Vec<World>, ConfigError> {
    if body_radius < KHEPERA_SCALE_MAX_RADIUS {
        load_set(TRAINING_WORLDS_KHEPERA)
    } else {
        load_set(TRAINING_WORLDS_NOMAD)
    }
}

/// The test worlds for a robot of any name, chosen by the size of its body.
pub fn test_worlds_for_radius(body_radius: f64) -> Result<Vec<World>, ConfigError> {
    if body_radius < KHEPERA_SCALE_MAX_RADIUS {
        load_set(TEST_WORLDS_KHEPERA)
    } else {
        load_set(TEST_WORLDS_NOMAD)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::{Rect, RobotModel};

    /// Checks that every gap between two solids (obstacles, walls) is either
    /// closed (they touch), a crack too narrow to matter (below `crack_max`),
    /// or a passage at least `passage_min` wide, so that the robot never
    /// meets a gap that it almost fits through.
    fn assert_passages(world: &World, crack_max: f64, passage_min: f64) {
        let b = world.bounds;
        let thick = 1.0;
        let walls = [
            Rect::from([b.x0 - thick, b.y0 - thick, b.x0, b.y1 + thick]),
            Rect::from([b.x1, b.y0 - thick, b.x1 + thick, b.y1 + thick]),
            Rect::from([b.x0 - thick, b.y0 - thick, b.x1 + thick, b.y0]),
            Rect::from([b.x0 - thick, b.y1, b.x1 + thick, b.y1 + thick]),
        ];
        let solids: Vec<(String, Rect)> = world
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| (format!("obstacle[{i}]"), o.rect))
            .chain(
                walls
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (format!("wall {i}"), *r)),
            )
            .collect();
        for (i, (name_a, a)) in solids.iter().enumerate() {
            for (name_b, c) in &solids[i + 1..] {
                let gap = a.gap_to(c);
                if gap > 0.0 && gap_is_filled(a, c, &solids) {
                    continue;
                }
                assert!(
                    gap <= crack_max + 1e-9 || gap >= passage_min - 1e-9,
                    "{}: {name_a} and {name_b} leave a {gap:.3} m gap, neither a crack (≤ {crack_max}) \
                     nor a passage (≥ {passage_min})",
                    world.name
                );
            }
        }
    }

    /// The closest points of two disjoint rectangles, along one axis: the
    /// middle of the overlap of their extents on the other axis.
    fn closest_points(a: &Rect, c: &Rect) -> ((f64, f64), (f64, f64)) {
        let axis = |a0: f64, a1: f64, c0: f64, c1: f64| {
            if a1 <= c0 {
                (a1, c0)
            } else if c1 <= a0 {
                (a0, c1)
            } else {
                let mid = 0.5 * (a0.max(c0) + a1.min(c1));
                (mid, mid)
            }
        };
        let (ax, cx) = axis(a.x0, a.x1, c.x0, c.x1);
        let (ay, cy) = axis(a.y0, a.y1, c.y0, c.y1);
        ((ax, ay), (cx, cy))
    }

    /// Whether another solid lies across the gap between `a` and `c` (then
    /// the gap is not a passage at all).
    fn gap_is_filled(a: &Rect, c: &Rect, solids: &[(String, Rect)]) -> bool {
        let ((ax, ay), (cx, cy)) = closest_points(a, c);
        (1..10).any(|k| {
            let t = f64::from(k) / 10.0;
            let (x, y) = (ax + t * (cx - ax), ay + t * (cy - ay));
            solids
                .iter()
                .any(|(_, r)| r != a && r != c && r.contains(x, y))
        })
    }

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("khepera preset")
    }

    fn nomad() -> RobotModel {
        RobotModel::resolve("nomad200").expect("nomad200 preset")
    }

    #[test]
    fn the_paper_worlds_load_with_their_sizes() {
        let worlds = load_set(WORLDS).expect("built-in worlds are valid");
        let sizes: Vec<(&str, f64, f64)> = worlds
            .iter()
            .map(|w| (w.name.as_str(), w.bounds.width(), w.bounds.height()))
            .collect();
        assert_eq!(
            sizes,
            vec![
                ("lab", 1.0, 0.6),
                ("office", 14.5, 10.5),
                ("corridor", 20.0, 2.5)
            ]
        );
        for (name, _) in WORLDS {
            let w = World::resolve(name).expect("resolves by name");
            assert_eq!(w.name, *name, "a world's file name and `name` agree");
            assert!(w.obstacles.len() >= 5, "{name} has structure");
        }
    }

    #[test]
    fn khepera_worlds_have_passages_for_a_khepera() {
        let radius = khepera().body_radius;
        let mut worlds = load_set(TRAINING_WORLDS_KHEPERA).expect("valid");
        worlds.extend(load_set(TEST_WORLDS_KHEPERA).expect("valid"));
        worlds.push(World::resolve("lab").expect("valid"));
        for w in &worlds {
            assert_passages(w, 0.01, 0.08);
            w.check_start_clearance(radius)
                .unwrap_or_else(|e| panic!("{}: {e}", w.name));
            assert!(
                w.bounds.width() >= 0.6 && w.bounds.width() <= 1.2,
                "{}",
                w.name
            );
        }
    }

    #[test]
    fn nomad_worlds_have_passages_for_a_nomad() {
        let radius = nomad().body_radius;
        let mut worlds = load_set(TRAINING_WORLDS_NOMAD).expect("valid");
        worlds.extend(load_set(TEST_WORLDS_NOMAD).expect("valid"));
        worlds.push(World::resolve("office").expect("valid"));
        worlds.push(World::resolve("corridor").expect("valid"));
        for w in &worlds {
            assert_passages(w, 0.06, 0.9);
            w.check_start_clearance(radius)
                .unwrap_or_else(|e| panic!("{}: {e}", w.name));
        }
    }

    #[test]
    fn training_and_test_worlds_are_distinct_sets() {
        for robot in ["khepera", "nomad200"] {
            let train = training_worlds(robot).expect("valid");
            let test = test_worlds(robot).expect("valid");
            assert!(train.len() >= 2 && test.len() >= 2, "{robot}");
            for t in &test {
                assert!(train
                    .iter()
                    .all(|w| w.name != t.name && w.obstacles != t.obstacles));
                assert!(WORLDS.iter().all(|(n, _)| *n != t.name));
            }
            for w in &train {
                assert!(WORLDS.iter().all(|(n, _)| *n != w.name));
            }
        }
        let by_radius = training_worlds_for_radius(0.03).expect("valid");
        assert_eq!(by_radius, training_worlds("khepera").expect("valid"));
        assert_eq!(
            test_worlds_for_radius(0.3).expect("valid"),
            test_worlds("nomad200").expect("valid")
        );
    }

    #[test]
    fn unknown_robot_has_no_training_worlds() {
        match training_worlds("roomba") {
            Err(ConfigError::Unknown { message, .. }) => {
                assert!(message.contains("roomba") && message.contains("khepera"))
            }
            other => panic!("expected Unknown, got {other:?}"),
        }
    }

    #[test]
    fn every_world_name_is_unique() {
        let mut names = world_names();
        let n = names.len();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), n);
    }
}
